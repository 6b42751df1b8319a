"""Real MuJoCo training loops, learning, determinism, checkpoints, configs."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from rswa_core.envs import EnvError, make_env
from rswa_core import config as config_module
from rswa_core.acting import PolicyActor
from rswa_core.buffers import ReplayBuffer
from rswa_core.checkpoint import load_checkpoint, save_checkpoint
from rswa_core.config import CONFIG_DIR, ConfigError, load_config, overrides_from_items
from rswa_core.factory import make_learner
from rswa_core.local import run_local
from rswa_core.trainer import Trainer, evaluate

ENV = "InvertedPendulum-v5"
COMBOS = [(a, w) for a in ("td3", "sac", "ppo") for w in ("rswa", "rswu", "averaged", "bootstrapped", "none")
          if not (a == "ppo" and w == "bootstrapped")]


def small_config(algo, weighting, steps=300, **extra):
    over = {"algo": algo, "env": ENV, "total_env_steps": steps, "warmup_steps": 100, "seed": 0,
            "ensemble": {"weighting": weighting, "k": 1 if weighting == "none" else 3},
            "network": {"hidden": [32, 32]}, "eval_every": 10**9, "eval_episodes": 0,
            "ppo": {"rollout_steps": 128, "minibatch_size": 32, "epochs": 2}}
    return load_config(None, config_module.merge(over, extra))


def train(cfg, run_dir: Path) -> Trainer:
    """A whole local run, quietly: the trainer as it ends."""
    trainer = Trainer.start(cfg, run_dir, "local", log=lambda _: None)
    run_local(trainer, log=lambda _: None)
    return trainer


@pytest.mark.parametrize("algo, weighting", COMBOS)
def test_every_algorithm_and_weighting_trains(algo, weighting, tmp_path):
    cfg = small_config(algo, weighting)
    trainer = train(cfg, tmp_path / "run")
    learner = trainer.learner
    assert learner.update_step > 0
    stats = trainer.last_stats
    for key in ("critic_loss", "actor_loss", "q_mean", "td_error_mean"):
        assert math.isfinite(stats[key]), f"{key} = {stats[key]}"
    w = stats["weights"]
    assert w.shape == (cfg.ensemble.k,) and torch.all(w > 0) and float(w.sum()) == pytest.approx(1.0, abs=1e-5)
    for p in learner.actor.parameters():
        assert torch.isfinite(p).all()


def random_policy_return(episodes=20):
    env = make_env(ENV, 0)
    actor = PolicyActor(make_learner(small_config("td3", "rswa"), 4, 1, env.action_space.low,
                                     env.action_space.high).spec, seed=0)
    returns = []
    for i in range(episodes):
        env.reset(seed=i)
        done, total = False, 0.0
        while not done:
            _, a, _ = actor.act(None, random=True)
            _, r, term, trunc, _ = env.step(a)
            total, done = total + r, term or trunc
        returns.append(total)
    return float(np.mean(returns))


@pytest.mark.slow
@pytest.mark.parametrize("algo, precision", [("td3", "fp32"), ("sac", "fp32"), ("td3", "bf16")])
def test_rswa_learns_inverted_pendulum(algo, precision, tmp_path):
    cfg = small_config(algo, "rswa", steps=3000, warmup_steps=500, ensemble={"k": 5},
                       network={"hidden": [64, 64]}, precision=precision)
    learner = train(cfg, tmp_path / "run").learner
    actor = PolicyActor(learner.spec, seed=0)
    actor.load_weights(learner.policy_state())
    trained = evaluate(actor, make_env(ENV, 1), episodes=5, seed=100)
    baseline = random_policy_return()
    print(f"{algo}+rswa ({precision}) after 3000 steps: eval return {trained:.1f}, random policy {baseline:.1f}")
    assert trained > max(4 * baseline, 25.0)


def test_same_seed_same_run(tmp_path):
    runs = [train(small_config("sac", "rswa"), tmp_path / f"run{i}").learner for i in range(2)]
    for a, b in zip(runs[0].actor.parameters(), runs[1].actor.parameters()):
        assert torch.equal(a, b)
    other = train(small_config("sac", "rswa", seed=1), tmp_path / "other").learner
    assert not torch.equal(next(other.actor.parameters()), next(runs[0].actor.parameters()))


def _batch(algo, learner, seed=0):
    rng = np.random.default_rng(seed)
    if algo == "ppo":
        n = 128
        end = np.zeros(n, np.float32)
        end[-1] = 1
        return {"obs": rng.standard_normal((n, 4), np.float32), "action": rng.standard_normal((n, 1), np.float32),
                "reward": rng.standard_normal(n, np.float32), "next_obs": rng.standard_normal((n, 4), np.float32),
                "terminated": np.zeros(n, np.float32), "truncated": np.zeros(n, np.float32),
                "log_prob": rng.standard_normal(n, np.float32) - 1, "segment_end": end}
    rb = ReplayBuffer(1000, 4, 1, seed=seed, bootstrap_k=3, bootstrap_p=0.5)
    rb.add(rng.standard_normal((500, 4), np.float32), rng.uniform(-1, 1, (500, 1)).astype(np.float32),
           rng.standard_normal(500, np.float32), rng.standard_normal((500, 4), np.float32), np.zeros(500, np.float32))
    return rb.sample(64)


@pytest.mark.parametrize("algo, weighting", [("td3", "rswa"), ("sac", "rswa"), ("ppo", "rswa"),
                                             ("td3", "bootstrapped")])
def test_checkpoint_round_trip_next_update_identical(algo, weighting, tmp_path):
    cfg = small_config(algo, weighting)
    first = make_learner(cfg, 4, 1, [-3.0], [3.0])
    for i in range(3):  # move optimisers, counters and RNGs off their initial state
        first.update(_batch(algo, first, i))
    save_checkpoint(tmp_path / "ckpt", first.state(), {"algo": algo})
    torch.manual_seed(123)  # a fresh process would have another global RNG state
    second = make_learner(cfg, 4, 1, [-3.0], [3.0])
    state, meta = load_checkpoint(tmp_path / "ckpt")
    second.load_state(state)
    assert meta == {"algo": algo} and second.update_step == first.update_step
    batch = _batch(algo, first, 99)
    s1, s2 = first.update(batch), second.update(batch)
    assert s1["critic_loss"] == s2["critic_loss"] and torch.equal(s1["weights"], s2["weights"])
    for (name, a), b in zip(first.state()["actor"].items(), second.state()["actor"].values()):
        assert torch.equal(a, b), name


def test_checkpoint_is_not_pickle_and_rejects_garbage(tmp_path):
    learner = make_learner(small_config("td3", "rswa"), 4, 1, [-3.0], [3.0])
    path = save_checkpoint(tmp_path / "c", learner.state())
    assert sorted(p.name for p in path.iterdir()) == ["state.json", "tensors.safetensors"]
    (path / "tensors.safetensors").write_bytes(b"\x80\x04garbage")
    with pytest.raises(ValueError, match="corrupt checkpoint"):
        load_checkpoint(path)
    with pytest.raises(FileNotFoundError, match="not an rswa checkpoint"):
        load_checkpoint(tmp_path / "missing")


def test_shipped_configs_load_with_paper_sizes():
    names = sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))
    assert len([n for n in names if n != "default"]) == 14
    for name in names:
        cfg = load_config(name)
        if name == "default":
            continue
        algo, weighting = name.split("-")
        assert (cfg.algo, cfg.ensemble.weighting) == (algo, weighting)
        expect_k = {"rswa": 100, "rswu": 100, "averaged": 10, "bootstrapped": 10, "none": 1}[weighting]
        assert cfg.ensemble.k == expect_k and cfg.network.hidden == [256, 256]
        assert cfg.algo_params().gamma == 0.99


@pytest.mark.parametrize("override, message", [
    ({"ensembel": {"k": 3}}, "unknown config key ensembel"),
    ({"ensemble": {"kk": 3}}, "unknown config key ensemble.kk"),
    ({"ensemble": {"k": "ten"}}, "ensemble.k must be an integer"),
    ({"ensemble": {"weighting": "magic"}}, "weighting must be one of"),
    ({"algo": "ppo", "ensemble": {"weighting": "bootstrapped", "k": 10}}, "bootstrapped does not apply to PPO"),
    ({"ensemble": {"weighting": "none", "k": 10}}, "set ensemble.k: 1"),
    ({"td3": {"gamma": 1.5}}, "gamma must be in"),
    ({"td3": {"tau": -0.1}}, "tau must be >= 0"),
])
def test_config_errors_are_clear(override, message):
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config("td3-rswa", override)


def test_exponent_numbers_without_a_dot_are_numbers():
    """YAML 1.1 reads `1e-3` as a string; `--set td3.actor_lr=1e-3` must still mean 0.001."""
    cfg = load_config("default", overrides_from_items(["td3.actor_lr=1e-3", "td3.critic_lr=5E-4"]))
    assert (cfg.td3.actor_lr, cfg.td3.critic_lr) == (1e-3, 5e-4)
    with pytest.raises(ConfigError, match="td3.tau must be a number, not 'fast'"):
        load_config("default", overrides_from_items(["td3.tau=fast"]))


def test_every_config_field_is_used_by_the_code():
    """Acme's drift (a config field that never reaches the code) cannot happen silently here."""
    package = Path(config_module.__file__).parent.parent  # rswa_learner/
    source = "\n".join(p.read_text() for p in package.rglob("*.py") if p.name != "config.py")
    sections = [config_module.EnsembleConfig, config_module.NetworkConfig, config_module.TD3Config,
                config_module.SACConfig, config_module.PPOConfig, config_module.TrainConfig]
    unused = [f"{cls.__name__}.{f.name}" for cls in sections for f in dataclasses.fields(cls)
              if not re.search(rf"\.{f.name}\b", source)]
    assert not unused, f"config fields no code reads: {unused}"


def test_bad_env_ids_are_clear_errors():
    with pytest.raises(EnvError, match="cannot make Gymnasium env"):
        make_env("NoSuchEnv-v5")
    with pytest.raises(EnvError, match="unknown DM Control task"):
        make_env("dmc:cheetah-fly")
    with pytest.raises(EnvError, match="continuous Box"):
        make_env("CartPole-v1")


def test_dm_control_task_steps():
    env = make_env("dmc:cartpole-swingup", seed=0)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
    assert math.isfinite(reward) and not terminated and not truncated


def test_interrupted_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch):
    """A kill during a checkpoint write (simulated: the tensor write dies) leaves `latest` intact."""
    from rswa_core import checkpoint as ckpt

    learner = make_learner(small_config("td3", "rswa"), 4, 1, [-3.0], [3.0])
    save_checkpoint(tmp_path / "latest", learner.state(), {"update_step": 1})
    learner.update(_batch("td3", learner))

    def dies(*args, **kwargs):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(ckpt, "save_file", dies)
    with pytest.raises(KeyboardInterrupt):
        save_checkpoint(tmp_path / "latest", learner.state(), {"update_step": 2})
    state, meta = load_checkpoint(tmp_path / "latest")
    assert meta == {"update_step": 1} and state["update_step"] == 0
