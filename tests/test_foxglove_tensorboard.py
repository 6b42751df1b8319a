"""Foxglove WebSocket bridge (a protocol client over `websockets`) and TensorBoard files
(read back with TensorBoard's own EventAccumulator)."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time

import pytest

from helpers import finish, learner_params, read_until, rswa_train, start_node, stop, wait_for
from rswa_core.run.run_dir import STATS, TENSORBOARD, read_summary

pytestmark = pytest.mark.process  # real processes over real DDS


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def first_stats_message(port: int, timeout: float) -> dict:
    import websockets

    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                  open_timeout=10) as ws:
        deadline = time.monotonic() + timeout
        channel = None
        while time.monotonic() < deadline:
            frame = await asyncio.wait_for(ws.recv(), timeout=max(deadline - time.monotonic(), 0.1))
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    for ch in msg["channels"]:
                        if ch["topic"] == "/rswa/stats":
                            channel = ch
                            await ws.send(json.dumps({"op": "subscribe",
                                                      "subscriptions": [{"id": 7, "channelId": ch["id"]}]}))
            elif frame[0] == 1:  # MessageData: opcode, subscription id, log time, payload
                sub_id, _ = struct.unpack_from("<IQ", frame, 1)
                assert sub_id == 7 and channel["encoding"] == "json"
                return json.loads(frame[13:])
        raise AssertionError("no /rswa/stats message over the Foxglove WebSocket")


def test_foxglove_client_receives_stats(ros_env, tmp_path):
    port = free_port()
    bridge = subprocess.Popen([sys.executable, "-m", "rswa_tools.cli", "foxglove", "--port", str(port)],
                              env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    learner = start_node("rswa_learner.learner_node", learner_params(tmp_path / "run"), ros_env,
                         tmp_path / "learner.log")
    try:
        wait_for(lambda: "run dir" in (tmp_path / "learner.log").read_text(), 60, "the learner", learner)
        # The bridge may start listening after the learner is up (seen on a loaded machine).
        read_until(bridge, f"on ws://127.0.0.1:{port}", 60)
        stats = asyncio.run(first_stats_message(port, 30))
    finally:
        stop(learner, bridge)
    assert stats["algorithm"] == "td3" and stats["ensemble_size"] == 3
    assert stats["critic_loss"] is None, "NaN (no update yet) goes out as JSON null"
    assert "stamp" in stats["header"]


def test_tensorboard_reads_the_learner_curves(ros_env, tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    out = tmp_path / "run"
    finish(rswa_train(ros_env, out, steps=1200, actors=1, no_record=True,
                      extra=["eval_every=400", "eval_episodes=1"]))
    acc = EventAccumulator(str(out / TENSORBOARD))
    acc.Reload()
    tags = acc.Tags()["scalars"]
    assert {"loss/critic", "train/updates_per_s", "critics/td_error_mean", "eval/return"} <= set(tags)
    ours = [json.loads(line) for line in (out / STATS).read_text().splitlines()]
    # One TensorBoard point per stats record with a critic loss, in the same order and at its env step.
    expected = [(r["env_steps"], r["critic_loss"]) for r in ours if r["critic_loss"] == r["critic_loss"]]
    got = [(e.step, e.value) for e in acc.Scalars("loss/critic")]
    assert len(got) == len(expected) >= 2  # how many depends on the machine's speed: stats come every 1 s
    for (step, value), (want_step, want) in zip(got, expected):
        assert step == want_step and value == pytest.approx(want, rel=1e-6)
    evals = acc.Scalars("eval/return")
    summary = read_summary(out)
    assert evals and evals[-1].step <= summary["env_steps"]
