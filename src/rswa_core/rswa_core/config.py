"""Run configuration: one dataclass tree is the single source for YAML files, CLI flags and ROS parameters.

Defaults are the paper's (sec. 4.2) where it gives them, else the standard ones of each algorithm.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Union, get_args, get_origin, get_type_hints

import yaml

# How the K critics are mixed (rswa_core.agents.weighting); a name the CLI offers without importing torch.
WEIGHTINGS = ("rswa", "rswu", "averaged", "bootstrapped", "none")

ALGORITHMS = ("td3", "sac", "ppo")
# How PPO's K value nets read eq. 4 (rswa_core.agents.ppo; docs/algorithm.md, "PPO").
PPO_VALUE_TARGETS = ("shared", "own")
PRECISIONS = ("fp32", "bf16")
DEVICES = ("auto", "cpu", "cuda")
CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def doc(help_text: str, default: Any = dataclasses.MISSING, **kw):
    """A config field with a one-line description (shown by `rswa train --help` and in errors)."""
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata={"help": help_text}, **kw)
    return field(default=default, metadata={"help": help_text}, **kw)


@dataclass
class EnsembleConfig:
    weighting: str = doc("rswa | rswu | averaged | bootstrapped | none (plain algorithm)", "rswa")
    k: int = doc("critics per ensemble (paper: 100 for RSWA, 10 for Averaged/Bootstrapped; 1 for none)", 100)
    allocation: str = doc("batch: one weight vector per update from minibatch-mean |TD| (eq. 1); "
                          "sample: one per transition", "batch")
    td_error_source: str = doc("target: |TD| from the target critics as eq. 1 writes it; "
                               "online: from the online critics (saves one forward)", "target")
    double_q: bool = doc("two ensembles of K with the min of their mixtures (eq. 5); false: one ensemble", True)
    bootstrap_p: float = doc("Bernoulli p of the bootstrapped masks (paper: 0.5)", 0.5)


@dataclass
class NetworkConfig:
    hidden: list = doc("hidden layer sizes of actor and critics (paper: two hidden layers)", [256, 256])
    critic_layer_norm: bool = doc("LayerNorm after each hidden layer of the critics (beyond the paper: RLPD, DroQ)",
                                  False)


@dataclass
class OffPolicyConfig:
    """What TD3 and SAC share."""
    actor_lr: float = doc("actor learning rate (paper: 3e-4)", 3e-4)
    critic_lr: float = doc("critic learning rate (paper: 3e-4)", 3e-4)
    batch_size: int = doc("minibatch size (paper: 256)", 256)
    gamma: float = doc("discount (paper: 0.99)", 0.99)
    tau: float = doc("Polyak rate of the target networks", 0.005)


@dataclass
class TD3Config(OffPolicyConfig):
    policy_delay: int = doc("critic updates per actor and target update", 2)
    policy_noise: float = doc("std of target policy smoothing noise, in normalised action units", 0.2)
    noise_clip: float = doc("clip of the target smoothing noise", 0.5)
    exploration_noise: float = doc("std of the actors' Gaussian exploration noise", 0.1)


@dataclass
class SACConfig(OffPolicyConfig):
    alpha_lr: float = doc("entropy temperature learning rate", 3e-4)
    init_alpha: float = doc("initial entropy temperature", 1.0)
    autotune_alpha: bool = doc("tune alpha to the target entropy -|A| (standard SAC)", True)


@dataclass
class PPOConfig:
    lr: float = doc("actor and value learning rate (paper: 3e-4)", 3e-4)
    rollout_steps: int = doc("on-policy transitions per policy iteration, over all actors", 2048)
    epochs: int = doc("passes over each rollout", 10)
    minibatch_size: int = doc("minibatch size", 64)
    gamma: float = doc("discount (paper: 0.99)", 0.99)
    gae_lambda: float = doc("GAE lambda", 0.95)
    clip_coef: float = doc("PPO ratio clip", 0.2)
    entropy_coef: float = doc("entropy bonus", 0.0)
    value_coef: float = doc("value loss coefficient", 0.5)
    max_grad_norm: float = doc("gradient norm clip", 0.5)
    normalize_advantages: bool = doc("normalise advantages per minibatch", True)
    clip_value_loss: bool = doc("clip each value net's change to +-clip_coef around its pre-update value, "
                                "as the policy's ratio (CleanRL, baselines)", True)
    anneal_lr: bool = doc("lr falls linearly to 0 over the run's policy iterations (CleanRL, baselines)", True)
    normalize_obs: bool = doc("observations normalised by their running mean and std, which travel with the "
                              "policy to actors and exported files (CleanRL, SB3 VecNormalize)", True)
    obs_clip: float = doc("clip of the normalised observations", 10.0)
    normalize_rewards: bool = doc("rewards divided by the running std of the discounted return (CleanRL, "
                                  "SB3 VecNormalize)", True)
    reward_clip: float = doc("clip of the scaled rewards", 10.0)
    value_targets: str = doc("how the K value nets read eq. 4. shared: all regress to the GAE return of the mixed "
                             "value, with one draw of weights per rollout. own: each net to its own GAE return, "
                             "the loss's weights redrawn every minibatch and of mean 1, and the ensemble's gradient "
                             "norm counted as one net's in the clip", "shared")


@dataclass
class TrainConfig:
    algo: str = doc("td3 | sac | ppo", "td3")
    env: str = doc("Gymnasium id (e.g. Hopper-v5), dmc:DOMAIN-TASK or ros:CONFIG.yaml (a robot's topics)",
                   "InvertedPendulum-v5")
    seed: int = doc("random seed", 0)
    total_env_steps: int = doc("env steps of the whole run", 1_000_000)
    warmup_steps: int = doc("uniform-random env steps before learning starts (off-policy)", 10_000)
    updates_per_step: float = doc("gradient updates per env step (paper: 1)", 1.0)
    replay_size: int = doc("replay buffer capacity (paper: 1e6)", 1_000_000)
    eval_every: int = doc("env steps between evaluations", 5000)
    eval_episodes: int = doc("deterministic evaluation episodes, return averaged", 10)
    stop_at_return: float | None = doc("end the run after the first evaluation whose return is >= this "
                                       "(null: run the whole budget)", None)
    seed_from: str | None = doc("an rswa bag of transitions (a recorded run's, or a robot's from `rswa bag "
                                "transitions`) that the run starts with; they count as no env steps", None)
    offline_ratio: float = doc("share of each minibatch drawn from the seed_from data, kept in its own buffer that "
                               "online data never evicts (RLPD); 0: the seed_from data joins the replay buffer", 0.0)
    device: str = doc("where the learner updates: auto | cpu | cuda", "auto")
    threads: int = doc("torch intra-op threads (0: torch's default)", 0)
    precision: str = doc("fp32 | bf16 (autocasts the critic ensembles' matmuls; weights, optimizer state and "
                         "targets stay fp32)", "fp32")
    ensemble: EnsembleConfig = field(default_factory=EnsembleConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    td3: TD3Config = field(default_factory=TD3Config)
    sac: SACConfig = field(default_factory=SACConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)

    def validate(self) -> "TrainConfig":
        e = self.ensemble
        checks = [
            (self.algo in ALGORITHMS, f"algo must be one of {ALGORITHMS}, not {self.algo!r}"),
            (e.weighting in WEIGHTINGS, f"ensemble.weighting must be one of {WEIGHTINGS}, not {e.weighting!r}"),
            (e.k >= 1, "ensemble.k must be >= 1"),
            (e.weighting != "none" or e.k == 1, "ensemble.weighting 'none' is the plain algorithm: set ensemble.k: 1"),
            (e.weighting == "none" or e.k >= 2, f"ensemble.weighting {e.weighting!r} needs ensemble.k >= 2"),
            (not (self.algo == "ppo" and e.weighting == "bootstrapped"),
             "bootstrapped does not apply to PPO (paper sec. 4.3)"),
            (e.allocation in ("batch", "sample"), "ensemble.allocation must be batch or sample"),
            (e.td_error_source in ("target", "online"), "ensemble.td_error_source must be target or online"),
            (0.0 < e.bootstrap_p <= 1.0, "ensemble.bootstrap_p must be in (0, 1]"),
            (self.total_env_steps > 0, "total_env_steps must be > 0"),
            (self.warmup_steps >= 0, "warmup_steps must be >= 0"),
            (self.updates_per_step > 0, "updates_per_step must be > 0"),
            (self.replay_size > 0, "replay_size must be > 0"),
            (self.eval_episodes >= 0 and self.eval_every > 0, "eval_every must be > 0 and eval_episodes >= 0"),
            (self.stop_at_return is None or math.isfinite(self.stop_at_return),
             f"stop_at_return must be a finite number or null, not {self.stop_at_return}"),
            (self.stop_at_return is None or self.eval_episodes > 0,
             "stop_at_return needs evaluations to stop on: set eval_episodes > 0, or stop_at_return=null"),
            (not (self.env.startswith("ros:") and self.eval_episodes), "a ros: env has no evaluation env at the "
             "learner: set eval_episodes=0 and stop_at_return=null, and evaluate on the robot with the policy "
             "node (docs/robots.md)"),
            (0.0 <= self.offline_ratio < 1.0, f"offline_ratio must be in [0, 1), not {self.offline_ratio}"),
            (not self.offline_ratio or self.seed_from,
             "offline_ratio draws from seed_from data: set seed_from to a bag"),
            (not self.seed_from or self.algo != "ppo", "seed_from needs an off-policy algorithm: PPO learns from its "
             "own policy only"),
            (self.device in DEVICES, f"device must be one of {DEVICES}, not {self.device!r}"),
            (self.precision in PRECISIONS, f"precision must be one of {PRECISIONS}, not {self.precision!r}"),
            (len(self.network.hidden) >= 1 and all(isinstance(h, int) and h > 0 for h in self.network.hidden),
             "network.hidden must be a list of positive ints"),
        ]
        for section in (self.td3, self.sac, self.ppo):
            for f in fields(section):
                v = getattr(section, f.name)
                if isinstance(v, float) and not v >= 0:
                    checks.append((False, f"{f.name} must be >= 0, not {v}"))
        for name in ("gamma",):
            for section in (self.td3, self.sac, self.ppo):
                checks.append((0.0 <= getattr(section, name) <= 1.0, f"{name} must be in [0, 1]"))
        checks += [
            (self.td3.batch_size > 0 and self.sac.batch_size > 0, "batch_size must be > 0"),
            (self.td3.policy_delay >= 1, "td3.policy_delay must be >= 1"),
            (self.ppo.rollout_steps >= self.ppo.minibatch_size > 0, "ppo.rollout_steps must be >= minibatch_size > 0"),
            (self.ppo.obs_clip > 0 and self.ppo.reward_clip > 0, "ppo.obs_clip and ppo.reward_clip must be > 0"),
            (self.ppo.value_targets in PPO_VALUE_TARGETS,
             f"ppo.value_targets must be one of {PPO_VALUE_TARGETS}, not {self.ppo.value_targets!r}"),
        ]
        for ok, message in checks:
            if not ok:
                raise ConfigError(message)
        return self

    def algo_params(self):
        return getattr(self, self.algo)


class ConfigError(ValueError):
    pass


def _yaml11_float(text: str) -> float | str:
    """'1e-3' as a float; any other string stays a string (and is refused)."""
    if re.fullmatch(r"[-+]?(\d+\.?\d*|\.\d+)[eE][-+]?\d+", text.strip()):
        return float(text)
    return text


def _coerce(value: Any, typ: Any, path: str) -> Any:
    if get_origin(typ) in (Union, types.UnionType) and type(None) in get_args(typ):  # X | None
        (inner,) = [t for t in get_args(typ) if t is not type(None)]
        return None if value is None else _coerce(value, inner, path)
    if dataclasses.is_dataclass(typ):
        if not isinstance(value, dict):
            raise ConfigError(f"{path} must be a mapping, not {type(value).__name__}")
        return from_dict(typ, value, path + ".")
    if typ is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path} must be true or false, not {value!r}")
        return value
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError(f"{path} must be an integer, not {value!r}")
        return value
    if typ is float:
        if isinstance(value, str):
            value = _yaml11_float(value)  # YAML 1.1 reads 1e-3 (no dot) as a string
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{path} must be a number, not {value!r}")
        return float(value)
    if typ is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path} must be a string, not {value!r}")
        return value
    if typ is list:
        if not isinstance(value, list):
            raise ConfigError(f"{path} must be a list, not {value!r}")
        return value
    raise ConfigError(f"{path}: unsupported type {typ}")


def config_field(dotted: str) -> tuple[dataclasses.Field, Any]:
    """The field of a dotted config key (e.g. ensemble.k) and its type."""
    cls, f = TrainConfig, None
    for part in dotted.split("."):
        if cls is None or not dataclasses.is_dataclass(cls):
            raise KeyError(dotted)
        f = next((x for x in fields(cls) if x.name == part), None)
        if f is None:
            raise KeyError(dotted)
        typ = get_type_hints(cls)[part]
        cls = typ if dataclasses.is_dataclass(typ) else None
    return f, typ


def config_help(dotted: str) -> str:
    """The one-line description a config key was declared with (doc())."""
    return config_field(dotted)[0].metadata["help"]


def from_dict(cls, data: dict, prefix: str = ""):
    hints = get_type_hints(cls)
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"unknown config key {prefix}{unknown[0]}; valid keys here: {', '.join(sorted(names))}")
    return cls(**{k: _coerce(v, hints[k], prefix + k) for k, v in data.items()})


def to_dict(cfg) -> dict:
    return dataclasses.asdict(cfg)


def resolve_shipped(name_or_path: str, directory: Path, what: str) -> Path:
    """A path, or the name of a YAML file shipped in directory (e.g. 'td3-rswa' -> configs/td3-rswa.yaml)."""
    path = Path(name_or_path)
    if path.exists():
        return path
    shipped = directory / f"{name_or_path.removesuffix('.yaml')}.yaml"
    if shipped.exists():
        return shipped
    names = ", ".join(sorted(p.stem for p in directory.glob("*.yaml")))
    raise ConfigError(f"no {what} {name_or_path!r}; shipped: {names}")


def resolve_config_path(name_or_path: str) -> Path:
    return resolve_shipped(name_or_path, CONFIG_DIR, "config file")


def load_config(name_or_path: str | None = None, overrides: dict | None = None) -> TrainConfig:
    data: dict = {}
    if name_or_path:
        path = resolve_config_path(name_or_path)
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as e:
            raise ConfigError(f"{path}: not valid YAML: {e}") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: the top level must be a mapping")
    data = merge(data, overrides or {})
    return from_dict(TrainConfig, data).validate()


def merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def set_dotted(data: dict, dotted: str, value: Any) -> dict:
    """set_dotted({}, 'ensemble.k', 10) -> {'ensemble': {'k': 10}}."""
    node = data
    *parents, leaf = dotted.split(".")
    for p in parents:
        node = node.setdefault(p, {})
    node[leaf] = value
    return data


def overrides_from_items(items) -> dict:
    """['ensemble.k=10', 'td3.tau=0.01'] -> {'ensemble': {'k': 10}, 'td3': {'tau': 0.01}}; values are YAML."""
    over: dict = {}
    for item in items:
        if not item:
            continue
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ConfigError(f"override {item!r} is not KEY=VALUE")
        try:
            set_dotted(over, key, yaml.safe_load(raw))
        except yaml.YAMLError as e:
            raise ConfigError(f"override {item!r}: not valid YAML: {e}") from None
    return over
