"""`rswa bag transitions`: a rosbag2 bag of a robot's own topics (the ones a topic env config names)
as an rswa bag of transitions, which `--seed-from`, `rswa bag info`, `plot` and `verify` then read.

The bag is sampled at the config's control period. A sample is the newest message of every source
half a period after a tick of the period's clock: an observation up to half a period late still
counts for its period, and the command counts for the period it was sent in (the one the robot
holds until the next tick). The clock starts at the first observation of the bag, and again at each
reset and after each gap. A period in which the first observation source sent nothing new makes no
sample at its tick: the sample waits for that source's next message, as a live step waits for its
observation, and is taken when it comes (with the newest of every other source then). A robot
whose state comes late (a tick or its delivery delayed under load) so still makes one transition
per state. A step's observation, reward and termination are made by the code the
live topic env uses (rswa_core.acting.topic_spec), so a robot seen live and the same robot in a bag give
the same transitions.

An episode ends where
- `terminated`: the config's termination says so;
- `max_episode_steps`: the time limit (a truncation);
- `reset`: the bag holds the reset service's events (`<reset>/_service_event`, which rosbag2 and
  `rswa record` record) and a reset was called (its first event, the request, is the boundary);
- `gap`: a source had no message for the config's `timeout`;
- `nan`: a message held NaN or inf; the period is skipped and counted;
- `end`: the bag ends.
After a terminated or time-limited episode, a bag with reset events is read on from the next
reset: before it, the robot is not in a start state. The last transition of an episode cut by a
reset, a gap, a NaN or the end is marked truncated (its value is bootstrapped).

The episode after a reset starts as a live topic env starts it: from the newest observation when
the reset's response came (its first response event), of those received after the request, and its
first action is the first command after that observation (logged before the response or after:
the command and the response come from two writers, with no order between them). Where the
request event and the first observation source carry the robot's stamps (a header), a state
stamped before the robot took the request is not the reset's (rswa_core.acting.topic_spec.after_reset),
as live. The clock keeps the reset's phase (a tick half a
period after the request). A robot that answers late, as a service can on a client it has just
discovered, has run a period on its own by then: the episode starts from the state it reached, as
it did live. A reset with no response within the `timeout` starts no episode (the live env gave up
on it too); the bag is read on from the next reset. Times are the bag's log times, when the
recorder received each message; "after the request" is in the order the recorder received them.

It streams: memory holds one batch of transitions, whatever the bag's length.
"""

from __future__ import annotations

import json
import shutil
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message

from rswa_core.run import run_dir
from rswa_core.acting.topic_spec import (REWARD_TYPE, TERMINATED_TYPE, NonFinite, TopicEnvSpec, TopicTask,
                                         action_vector, after_reset, observation_vector, robot_topic, set_time_ns,
                                         stamp_ns, time_ns)
from rswa_core.data.transitions import Transitions
from rswa_msgs.msg import EpisodeReturn
from rswa_ros.convert import transitions_to_msg
from rswa_ros.topics import EPISODES, TELEMETRY_QOS, TRANSITIONS, TRANSITIONS_QOS, qualified, type_class

from .cdr import decoder
from .bag import BagError, BagWriter, bag_topics, qos_yaml, read_messages, ReadReport

BATCH_STEPS = 1000  # transitions per TransitionBatch written


class _Source:
    """A topic's newest message: kept raw, decoded only when a sample takes it."""

    def __init__(self, topic: str, msgtype: str, parse: Callable):
        self.topic, self.msgtype, self.parse = topic, msgtype, parse
        self.decode = decoder(msgtype, type_class(msgtype))
        self.raw: bytes | None = None
        self.time_ns = 0
        self._msg = self._value = None

    def update(self, data: bytes, time_ns: int) -> None:
        self.raw, self.time_ns, self._msg, self._value = data, time_ns, None, None

    def message(self):
        if self._msg is None:
            self._msg = self.decode(self.raw)
        return self._msg

    def value(self):
        if self._value is None:
            self._value = self.parse(self.message())
        return self._value


@dataclass
class _ResetCall:
    """A reset between its request and its episode's first action."""
    key: tuple
    request_ns: int
    request_stamp: int | None  # the robot's time of taking the request (the event's stamp)
    response_ns: int | None = None
    start: np.ndarray | None = None  # the newest observation after the request; fixed once the response came
    start_ns: int = 0
    command: tuple | None = None  # (the first command after the start, when it came)


@dataclass
class ConversionReport:
    periods: int = 0
    transitions: int = 0
    episodes: int = 0
    boundaries: Counter = field(default_factory=Counter)
    skipped: Counter = field(default_factory=Counter)  # periods that made no transition, by why
    clipped_actions: int = 0
    late_samples: int = 0  # periods whose sample waited for the observation after its tick
    returns: list = field(default_factory=list)
    read: ReadReport = field(default_factory=ReadReport)
    seconds: float = 0.0

    def summary(self, bag, out, env_id: str) -> dict:
        r = self.returns
        return {"bag": str(bag), "out": str(out), "env_id": env_id, "periods": self.periods,
                "transitions": self.transitions, "episodes": self.episodes, "boundaries": dict(self.boundaries),
                "skipped_periods": dict(self.skipped), "clipped_actions": self.clipped_actions,
                "late_samples": self.late_samples,
                "messages": self.read.messages, "seconds": round(self.seconds, 3),
                "periods_per_s": round(self.periods / max(self.seconds, 1e-9)),
                "episode_return": {"mean": float(np.mean(r)), "min": float(np.min(r)), "max": float(np.max(r))}
                if r else None}


class _Episodes:
    """The transitions being made, written in batches to the out bag, and each episode's record."""

    def __init__(self, writer: BagWriter, out: Path, env_id: str, actor_id: str, report: ConversionReport):
        self.writer, self.env_id, self.actor_id, self.report = writer, env_id, actor_id, report
        self.log = open(out / run_dir.EPISODES, "w")  # each episode's span and the rule that ended it
        self.rows: list[tuple] = []
        self.sequence, self.episode_id = 0, 0
        self.steps, self.episode_return, self.start_ns = 0, 0.0, 0

    def add(self, obs, action, reward: float, next_obs, terminated: bool, truncated: bool, start_ns: int,
            time_ns: int) -> None:
        if self.steps == 0:
            self.start_ns = start_ns
        self.rows.append((obs, action, reward, next_obs, terminated, truncated, self.episode_id, time_ns))
        self.steps += 1
        self.episode_return += reward
        self.report.transitions += 1
        if len(self.rows) > BATCH_STEPS:
            self.flush(keep=1)

    def end(self, boundary: str, time_ns: int) -> None:
        """The open episode ends here, by this rule; nothing happens when it has no step."""
        if not self.steps:
            return
        if boundary not in ("terminated", "max_episode_steps"):
            self.rows[-1] = self.rows[-1][:5] + (True,) + self.rows[-1][6:]  # flush() keeps the newest row
        self.report.episodes += 1
        self.report.boundaries[boundary] += 1
        self.report.returns.append(self.episode_return)
        self.log.write(json.dumps({"episode": self.episode_id, "start_s": self.start_ns / 1e9,
                                   "end_s": time_ns / 1e9, "steps": self.steps, "return": self.episode_return,
                                   "boundary": boundary}) + "\n")
        msg = EpisodeReturn(actor_id=self.actor_id, env_id=self.env_id, episode_id=self.episode_id,
                            episode_return=self.episode_return, length=self.steps,
                            actor_env_steps=self.report.transitions)
        set_time_ns(msg.header.stamp, time_ns)
        self.writer.write(qualified(EPISODES), serialize_message(msg), time_ns)
        self.episode_id += 1
        self.steps, self.episode_return = 0, 0.0

    def flush(self, keep: int = 0) -> None:
        """Write the rows but the newest `keep` (an episode's end may still mark its last one truncated)."""
        rows, self.rows = self.rows[:len(self.rows) - keep], self.rows[len(self.rows) - keep:]
        if not rows:
            return
        obs, action, reward, next_obs, terminated, truncated, episode, stamps = zip(*rows)
        t = Transitions(obs=np.asarray(obs, np.float32), action=np.asarray(action, np.float32),
                        reward=np.asarray(reward, np.float32), next_obs=np.asarray(next_obs, np.float32),
                        terminated=np.asarray(terminated, bool), truncated=np.asarray(truncated, bool),
                        log_prob=np.zeros(0, np.float32), episode_id=np.asarray(episode, np.uint64))
        msg = transitions_to_msg(t, self.actor_id, self.sequence, 0, self.env_id)
        set_time_ns(msg.header.stamp, stamps[-1])
        self.writer.write(qualified(TRANSITIONS), serialize_message(msg), stamps[-1])
        self.sequence += 1

    def close(self) -> None:
        self.flush()
        self.log.close()


def _check_topics(bag, spec: TopicEnvSpec, wanted: dict[str, str]) -> dict[str, str]:
    """Every topic the config needs is in the bag with the config's type; else one line."""
    present = bag_topics(bag)
    for topic, msgtype in wanted.items():
        if topic not in present:
            raise BagError(f"{bag} has no topic {topic} (ros:{spec.path} needs it); it has "
                           f"{', '.join(sorted(present)) or 'none'}")
        if present[topic] != msgtype:
            raise BagError(f"{bag}: {topic} is {present[topic]}, ros:{spec.path} says {msgtype}")
    return present


def convert(bag, spec: TopicEnvSpec, out, env_id: str, namespace: str = "",
            progress: Callable[[ConversionReport], None] | None = None) -> ConversionReport:
    """Write the bag's transitions to the rswa bag `out`; the report says what was made and skipped.
    A bag that does not fit (BagError) or Ctrl-C leaves no partial `out` behind."""
    converter = _Converter(bag, spec, Path(out), env_id, namespace)
    started = time.perf_counter()
    try:
        converter.run(progress, started)
    except BaseException:
        converter.close()
        shutil.rmtree(out, ignore_errors=True)
        raise
    converter.close()
    converter.report.seconds = time.perf_counter() - started
    return converter.report


class _Converter:
    """The period clock over the bag's messages, in log-time order (the module's docstring)."""

    def __init__(self, bag, spec: TopicEnvSpec, out: Path, env_id: str, namespace: str):
        def absolute(name: str) -> str:
            return "/" + robot_topic(name, namespace).lstrip("/")

        self.bag, self.task = bag, TopicTask(spec)
        self.observation = [_Source(absolute(s.topic), s.type, lambda m, s=s: observation_vector(m, s))
                            for s in spec.observation]
        sink = spec.action
        self.low, self.high = np.asarray(sink.low), np.asarray(sink.high)
        self.action = _Source(absolute(sink.topic), sink.type, lambda m: action_vector(m, sink))
        self.signals = {}
        if spec.reward.topic:
            self.signals["reward"] = _Source(absolute(spec.reward.topic), REWARD_TYPE, lambda m: float(m.data))
        if spec.terminated is not None and spec.terminated.topic:
            self.signals["terminated"] = _Source(absolute(spec.terminated.topic), TERMINATED_TYPE,
                                                 lambda m: bool(m.data))
        self.sources = self.observation + [self.action] + list(self.signals.values())
        present = _check_topics(bag, spec, {s.topic: s.msgtype for s in self.sources})
        self.reset_topic = absolute(spec.reset_service) + "/_service_event" if spec.reset_service else ""
        self.resets = self.reset_topic in present
        self.reset_cls = type_class(present[self.reset_topic]) if self.resets else None
        self.by_topic = {s.topic: s for s in self.sources}
        self.period, self.half = int(spec.period * 1e9), int(spec.period * 5e8)
        self.timeout = int(spec.timeout * 1e9)

        self.writer = BagWriter(out)
        self.writer.add_topic(qualified(TRANSITIONS), "rswa_msgs/msg/TransitionBatch",
                              qos_yaml(True, False, TRANSITIONS_QOS.depth))
        self.writer.add_topic(qualified(EPISODES), "rswa_msgs/msg/EpisodeReturn",
                              qos_yaml(True, False, TELEMETRY_QOS.depth))
        self.report = ConversionReport()
        self.episodes = _Episodes(self.writer, out, env_id, f"bag:{Path(bag).name}", self.report)
        self.next_sample: int | None = None  # ns; None: the clock waits for the next observation
        self.previous: tuple | None = None  # (obs, action, time) of the last sample, the next step's start
        self.waiting_reset = False
        self.late_sample = False  # a sample found nothing new: taken at the first observation's next message
        self.resets_seen: dict[tuple, None] = {}  # the calls seen (client, sequence number), the newest 100
        self.reset_call: _ResetCall | None = None  # the reset whose episode has not started yet

    def run(self, progress, started: float) -> None:
        topics, shown, last_ns = set(self.by_topic) | ({self.reset_topic} if self.resets else set()), 0, 0
        for m in read_messages(self.bag, topics, self.report.read):
            at = last_ns = m.log_time_ns
            while self.next_sample is not None and at > self.next_sample:
                due = self.next_sample
                self.next_sample += self.period
                self.sample(due)  # a gap sets next_sample to None
            if progress is not None and self.report.periods >= shown + 20000:
                shown, self.report.seconds = self.report.periods, time.perf_counter() - started
                progress(self.report)
            call = self.reset_call
            if call is not None and call.response_ns is None and at - call.request_ns > self.timeout:
                self.report.skipped["reset without a response"] += 1
                self.reset_call, self.waiting_reset = None, True
            if m.topic == self.reset_topic:
                self.reset_event(m.data, at)
                continue
            self.by_topic[m.topic].update(m.data, at)
            if self.reset_call is not None:
                self.start_episode(m.topic, at)
            elif self.late_sample and m.topic == self.observation[0].topic:
                self.sample(at, late=True)
            elif m.topic == self.action.topic and self.previous is not None and self.previous[1] is None:
                self.previous = (self.previous[0], self.command(at), self.previous[2])
            elif self.next_sample is None and m.topic == self.observation[0].topic and not self.waiting_reset:
                self.next_sample = at + self.half
        if self.next_sample is not None:  # the last period: every message up to its sample is in
            self.sample(self.next_sample)
        self.episodes.end("end", last_ns)

    def reset_event(self, data: bytes, at: int) -> None:
        event = deserialize_message(data, self.reset_cls).info
        key = (bytes(event.client_gid), event.sequence_number)
        if key in self.resets_seen:  # the call's first event is the boundary: the request, before its effects
            call = self.reset_call
            if _is_response(event) and call is not None and call.key == key and call.response_ns is None:
                call.response_ns = at
                self.start_episode(None, at)
            return
        self.resets_seen[key] = None
        if len(self.resets_seen) > 100:
            self.resets_seen.pop(next(iter(self.resets_seen)))
        # A controller resets as soon as it sees the state that ends the episode, within the period:
        # that state still makes the episode's last step.
        if self.next_sample is not None and self.previous is not None \
                and self.observation[0].time_ns > self.previous[2]:
            self.sample(at)
        self.episodes.end("reset", at)
        self.next_sample, self.previous, self.waiting_reset, self.late_sample = None, None, False, False
        self.reset_call = _ResetCall(key, at, _taken_at(event))
        if _is_response(event):  # a bag whose first event of the call is its response
            self.reset_call.response_ns = at
            self.start_episode(None, at)

    def start_episode(self, topic: str | None, at: int) -> None:
        """The reset's episode, as a live env starts it (the module's docstring): a message of `topic`
        at `at` came while the call was open, or (topic None) its response. Until the response, the
        newest observation after the request is the start, and the first command after it its
        action: the recorder can log a command, sent after the response, before the response."""
        call, first = self.reset_call, self.observation[0]
        fixed = call.response_ns is not None and call.start is not None
        if not fixed and topic == first.topic and first.time_ns > call.request_ns \
                and all(s.raw is not None for s in self.observation) and self.after_reset(first, call):
            try:
                call.start, call.start_ns, call.command = self.observation_vector(), at, None
            except NonFinite:
                self.report.skipped["nan"] += 1  # the next observation may start it
        if topic == self.action.topic and call.start is not None and call.command is None:
            call.command = (self.command(at), at)
        if call.response_ns is None or call.start is None or call.command is None:
            return
        action, command_ns = call.command
        self.previous = (call.start, action, command_ns)
        # The reset's clock: ticks half a period after the request; the first that may hold the next state.
        tick = call.request_ns + self.half
        after = max(command_ns, call.start_ns + self.half)
        self.next_sample = tick + ((after - tick) // self.period + 1) * self.period
        self.reset_call = None

    def command(self, at: int) -> np.ndarray:
        """The newest command, within the config's bounds; a clipped one is counted."""
        try:
            command = self.action.value()
        except ValueError as e:
            raise BagError(f"{self.action.topic} at {at / 1e9:.3f} s: {e}") from None
        return self.clipped(command)

    def clipped(self, command: np.ndarray) -> np.ndarray:
        """The command within the config's bounds; a clipped one is counted."""
        clipped = np.clip(command, self.low, self.high)
        self.report.clipped_actions += int(np.any(clipped != command))
        return clipped

    def after_reset(self, source: _Source, call: _ResetCall) -> bool:
        try:
            stamp = stamp_ns(source.message())
        except ValueError as e:
            raise BagError(f"{source.topic} at {source.time_ns / 1e9:.3f} s: {e}") from None
        return after_reset(stamp, call.request_stamp)

    def observation_vector(self) -> np.ndarray:
        return np.concatenate([s.value() for s in self.observation])

    def sample(self, at: int, late: bool = False) -> None:
        """The period's sample at `at`: its tick's, or (late) the observation's that came after it. A
        late sample's action is the first command after it (the controller answers the state it
        sees); until one comes, the one the robot holds."""
        report, episodes = self.report, self.episodes
        report.periods += not late
        previous, self.previous, self.late_sample = self.previous, None, False
        if self.waiting_reset:
            report.skipped["waiting for a reset"] += 1
            return
        if any(s.raw is None for s in self.sources):
            report.skipped["before every topic had a message"] += 1
            return
        if any(at - s.time_ns > self.timeout for s in self.sources):
            episodes.end("gap", at)
            report.skipped["gap"] += 1
            self.next_sample = None  # the clock starts again with the next observation
            return
        if previous is not None and self.observation[0].time_ns <= previous[2]:
            # Nothing new from the first observation source yet: the sample waits for its next
            # message, as a live step waits for its observation (until the timeout: a gap).
            self.previous, self.late_sample = previous, True
            report.late_samples += 1
            return
        try:
            obs = self.observation_vector()
            command = self.action.value()
            values = {name: s.value() for name, s in self.signals.items()}
        except NonFinite:
            episodes.end("nan", at)
            report.skipped["nan"] += 1
            return
        except ValueError as e:
            bad = next(s for s in self.sources if _fails(s))
            raise BagError(f"{bad.topic} at {bad.time_ns / 1e9:.3f} s: {e}") from None
        self.previous = (obs, None if late else self.clipped(command), at)
        if previous is None:
            return
        obs0, action0, at0 = previous
        if action0 is None:
            action0 = self.clipped(command)
        reward, terminated, truncated = self.task.outcome(obs0, action0, obs, episodes.steps + 1,
                                                          values.get("reward"), values.get("terminated", False))
        episodes.add(obs0, action0, reward, obs, terminated, truncated, at0, at)
        if terminated or truncated:
            episodes.end("terminated" if terminated else "max_episode_steps", at)
            if self.resets:
                self.waiting_reset, self.previous = True, None

    def close(self) -> None:
        self.episodes.close()
        self.writer.close()


def _taken_at(info) -> int | None:
    """The robot's time of taking the request, where this event is the service's taking it."""
    return time_ns(info.stamp) if info.event_type == type(info).REQUEST_RECEIVED else None


def _is_response(info) -> bool:
    """A service event of the response (the service's sending it or the client's receiving it)."""
    return info.event_type in (type(info).RESPONSE_SENT, type(info).RESPONSE_RECEIVED)


def _fails(source: _Source) -> bool:
    try:
        source.value()
        return False
    except ValueError:
        return True
