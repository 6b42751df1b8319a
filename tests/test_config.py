"""Configs and env ids: the shipped configs, clear errors for bad ones, and every field reaching the code."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest
from rswa_core.config import CONFIG_DIR, ConfigError, load_config, overrides_from_items
from rswa_core.acting.envs import make_env
from rswa_core.errors import EnvError

from rswa_core import config as config_module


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
        hidden = [64, 64] if algo == "ppo" else [256, 256]  # PPO: CleanRL's recipe; off-policy: TD3's and SAC's
        assert cfg.ensemble.k == expect_k and cfg.network.hidden == hidden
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
    sections = [config_module.EnsembleConfig, config_module.NetworkConfig, config_module.OffPolicyConfig,
                config_module.TD3Config, config_module.SACConfig, config_module.PPOConfig, config_module.TrainConfig]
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
