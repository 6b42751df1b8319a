"""Checkpoints: a learner's next update is identical after a round trip, and a checkpoint is never pickle."""

from __future__ import annotations

import pytest
import torch
from helpers import small_config
from rswa_core.data.buffers import synthetic_update_inputs
from rswa_core.run.checkpoint import STATE_FILE, TENSORS_FILE, load_checkpoint, save_checkpoint
from rswa_core.agents.factory import make_learner


@pytest.mark.parametrize("algo, weighting", [("td3", "rswa"), ("sac", "rswa"), ("ppo", "rswa"),
                                             ("td3", "bootstrapped")])
def test_checkpoint_round_trip_next_update_identical(algo, weighting, tmp_path):
    cfg = small_config(algo, weighting)
    first = make_learner(cfg, 4, 1, [-3.0], [3.0])
    for i in range(3):  # move optimisers, counters and RNGs off their initial state
        first.update(synthetic_update_inputs(cfg, 4, 1, seed=i)())
    save_checkpoint(tmp_path / "ckpt", first.state(), {"algo": algo})
    torch.manual_seed(123)  # a fresh process would have another global RNG state
    second = make_learner(cfg, 4, 1, [-3.0], [3.0])
    state, meta = load_checkpoint(tmp_path / "ckpt")
    second.load_state(state)
    assert meta == {"algo": algo} and second.update_step == first.update_step
    batch = synthetic_update_inputs(cfg, 4, 1, seed=99)()
    s1, s2 = first.update(batch), second.update(batch)
    assert s1["critic_loss"] == s2["critic_loss"] and torch.equal(s1["weights"], s2["weights"])
    for (name, a), b in zip(first.state()["actor"].items(), second.state()["actor"].values()):
        assert torch.equal(a, b), name


def test_checkpoint_is_not_pickle_and_rejects_garbage(tmp_path):
    learner = make_learner(small_config("td3", "rswa"), 4, 1, [-3.0], [3.0])
    path = save_checkpoint(tmp_path / "c", learner.state())
    assert sorted(p.name for p in path.iterdir()) == [STATE_FILE, TENSORS_FILE]
    (path / TENSORS_FILE).write_bytes(b"\x80\x04garbage")
    with pytest.raises(ValueError, match="corrupt checkpoint"):
        load_checkpoint(path)
    with pytest.raises(FileNotFoundError, match="not an rswa checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_interrupted_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    """A kill during a checkpoint write (simulated: the tensor write dies) leaves `latest` intact."""
    from rswa_core.run import checkpoint as ckpt

    cfg = small_config("td3", "rswa")
    learner = make_learner(cfg, 4, 1, [-3.0], [3.0])
    save_checkpoint(tmp_path / "latest", learner.state(), {"update_step": 1})
    learner.update(synthetic_update_inputs(cfg, 4, 1)())

    def dies(*args, **kwargs):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(ckpt, "save_file", dies)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path / "latest", learner.state(), {"update_step": 2})
    state, meta = load_checkpoint(tmp_path / "latest")
    assert meta == {"update_step": 1} and state["update_step"] == 0


def test_a_runs_cpu_seconds_add_up_over_its_resumes(tmp_path):
    """summary.json's cpu_s is the run's CPU time over every process: a resumed run adds to it."""
    import dataclasses
    import json

    from helpers import train
    from rswa_core.run.local import run_local
    from rswa_core.run.run_dir import CONFIG, SUMMARY
    from rswa_core.run.trainer import Trainer

    cfg = small_config("td3", "none", steps=300, eval_every=150, eval_episodes=1)
    first = train(cfg, tmp_path / "run")
    before = json.loads((tmp_path / "run" / SUMMARY).read_text())["cpu_s"]
    assert 0 < before == round(first.cpu_s(), 2)
    config = tmp_path / "run" / CONFIG
    config.write_text(config.read_text().replace("total_env_steps: 300", "total_env_steps: 450"))
    resumed = Trainer.resume(tmp_path / "run", "local", log=lambda _: None)
    assert resumed.cpu_s() >= first.cpu_s() and dataclasses.asdict(resumed.cfg)["total_env_steps"] == 450
    run_local(resumed, log=lambda _: None)
    assert json.loads((tmp_path / "run" / SUMMARY).read_text())["cpu_s"] > before
