"""Shared-key signatures (HMAC-SHA256) on the messages a receiver acts on: PolicyWeights,
TransitionBatch, FlowControl and ActorStatus (which draws flow-control grants). The trust layer
for a domain without DDS security (SROS2).

The MAC covers the topic and every field of the message except `signature`, in declaration order:
the payload, the sender, the sequence or version, the run id and the nonce are all bound, and a
field appended to a message later is covered with no change here. A field declared after
`signature` (appended by a later schema) enters only when it is not at its default, so that what a
node of the older schema signed verifies, and an appended field set by the newer one is bound. A
receiver refuses what is not newer than the newest nonce it accepted from that sender on that topic
(a replay). No rclpy here.
"""

from __future__ import annotations

import hmac
import os
import secrets
import stat
import struct
import time
from collections import Counter
from pathlib import Path
from typing import Callable

KEY_BYTES = 32
EXPLAIN = {  # refusal reason -> what it means, for the one log line per sender and reason
    "unsigned": "unsigned, and this node has a key",
    "bad_signature": "its signature does not match (another key, or altered on the way)",
    "replayed": "validly signed but not newer than what this sender sent before (a replay)",
    "wrong_run": "validly signed for another run",
    "no_key": "signed, but this node has no key: give it the run's key file (key_file / --key)",
}


class KeyFileError(ValueError):
    pass


def write_key(path: str | Path) -> Path:
    """A new random key, hex, in a file only its owner can read; never overwrites one."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        raise KeyFileError(f"{path} exists; a key is never overwritten (remove it first)") from None
    except OSError as e:
        raise KeyFileError(f"cannot write {path}: {e.strerror}") from None
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(KEY_BYTES) + "\n")
    return path


def read_key(path: str | Path) -> bytes:
    path = Path(path)
    try:
        mode = path.stat().st_mode
        text = path.read_text().strip()
    except OSError as e:
        raise KeyFileError(f"cannot read key file {path}: {e.strerror}") from None
    except UnicodeDecodeError:
        text = ""
    if mode & (stat.S_IRWXG | stat.S_IRWXO):
        raise KeyFileError(f"key file {path} is open to others (mode {stat.S_IMODE(mode):o}): chmod 600 {path}")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        key = b""
    if len(key) != KEY_BYTES:
        raise KeyFileError(f"{path} is not an rswa key ({2 * KEY_BYTES} hex digits; `rswa keygen FILE` writes one)")
    return key


_SCALARS = {"boolean": "?", "octet": "B", "uint8": "B", "int8": "b", "char": "B", "uint16": "H", "int16": "h",
            "uint32": "I", "int32": "i", "uint64": "Q", "int64": "q", "float": "f", "double": "d"}
_plans: dict[type, list] = {}


def _plan(cls) -> list[tuple[str, str, bool]]:
    """Per message class, once: (field, how to feed it, appended after the signature), signature left out."""
    if cls not in _plans:
        plan, appended = [], False
        for name, kind in cls.get_fields_and_field_types().items():
            if name == "signature":
                appended = True
                continue
            if kind in _SCALARS:
                plan.append((name, "<" + _SCALARS[kind], appended))
            elif kind == "string":
                plan.append((name, "str", appended))
            elif kind == "sequence<string>":
                plan.append((name, "strs", appended))
            elif kind.startswith("sequence<") and kind[9:-1] in _SCALARS:
                plan.append((name, "array", appended))
            elif "/" in kind and not appended:
                plan.append((name, "msg", appended))
            else:
                raise TypeError(f"cannot sign {cls.__name__}.{name} of type {kind}")
        _plans[cls] = plan
    return _plans[cls]


_LENGTH = struct.Struct("<Q").pack


def _parts(msg, out: list) -> None:
    """Each field's bytes, with its length where it has one, so no two messages give the same bytes."""
    for name, how, appended in _plan(type(msg)):
        value = getattr(msg, name)
        if appended and not value:  # at its default: as an older schema signed it
            continue
        if how == "array":  # array.array: its buffer, not a copy
            out.append(_LENGTH(len(value) * value.itemsize))
            out.append(value)
        elif how == "str":
            data = value.encode()
            out.append(_LENGTH(len(data)))
            out.append(data)
        elif how == "strs":
            out.append(_LENGTH(len(value)))
            for item in value:
                data = item.encode()
                out.append(_LENGTH(len(data)))
                out.append(data)
        elif how == "msg":
            _parts(value, out)
        else:
            out.append(struct.pack(how, value))


def sender_of(msg) -> str:
    """Whose nonces a message continues: its actor's, or the run's one learner's."""
    return getattr(msg, "actor_id", "learner")


def mac(key: bytes, topic: str, msg) -> bytes:
    """HMAC-SHA256 over the topic and every field of msg but its signature."""
    parts = [topic.strip("/").encode(), b"\0"]
    _parts(msg, parts)
    return hmac.digest(key, b"".join(parts), "sha256")


class Signer:
    """Signs what one node sends. The nonce is strictly increasing and starts at the wall clock, so a
    restarted sender's messages are newer than anything it sent before."""

    def __init__(self, key: bytes, run_id: str):
        if not run_id:
            raise KeyFileError("signing needs a run id (run_id), the same on every node of the run")
        self.key, self.run_id, self.nonce = key, run_id, 0

    def sign(self, msg, topic: str):
        self.nonce = max(self.nonce + 1, time.time_ns())
        msg.run_id, msg.nonce = self.run_id, self.nonce
        msg.signature = mac(self.key, topic, msg)
        return msg


class Verifier:
    """Checks what one node receives; refusals are counted by reason. Without a key, unsigned
    messages pass (signing is off) and signed ones are refused: this node is missing the key."""

    def __init__(self, key: bytes | None = None, run_id: str = ""):
        if key is not None and not run_id:
            raise KeyFileError("signing needs a run id (run_id), the same on every node of the run")
        self.key, self.run_id = key, run_id
        self.newest: dict[tuple[str, str], int] = {}
        self.refused: Counter = Counter()
        self._told: set[tuple[str, str]] = set()

    def check(self, msg, topic: str) -> str | None:
        """None if msg may be acted on, else the reason it is refused (counted)."""
        reason = self._refusal(msg, topic, sender_of(msg))
        if reason is not None:
            self.refused[reason] += 1
        return reason

    def _refusal(self, msg, topic: str, sender: str) -> str | None:
        signed = len(msg.signature) > 0
        if self.key is None:
            return "no_key" if signed else None
        if not signed:
            return "unsigned"
        if not hmac.compare_digest(mac(self.key, topic, msg), bytes(msg.signature)):
            return "bad_signature"
        if msg.run_id != self.run_id:
            return "wrong_run"
        stream = (topic.strip("/"), sender)
        if msg.nonce <= self.newest.get(stream, 0):
            return "replayed"
        self.newest[stream] = msg.nonce
        return None

    def accept(self, msg, topic: str, log: Callable[[str], None], counted_in: str = "") -> bool:
        """check(), for a node's callback: True to act on msg. A refusal is counted always and logged
        once per sender and reason; counted_in names where a user sees the counts."""
        reason = self.check(msg, topic)
        if reason is None:
            return True
        told = (sender_of(msg), reason)
        if told not in self._told:
            self._told.add(told)
            counted = f"counted in {counted_in}; " if counted_in else ""
            log(f"refused {topic} from {sender_of(msg)!r}: {EXPLAIN[reason]} ({counted}logged once per sender and "
                "reason)")
        return False


def trust_from_params(key_file: str, run_id: str) -> tuple[Signer | None, Verifier]:
    """A node's signer (None when signing is off) and verifier, from its key_file and run_id."""
    if not key_file:
        return None, Verifier()
    key = read_key(key_file)
    return Signer(key, run_id), Verifier(key, run_id)
