"""How a run is named in a report, a plot or a cell's path: ALGO+WEIGHTING, and the settings in which
it departs from the runs beside it."""

from __future__ import annotations

import json
from pathlib import Path


def label(algo: str, weighting: str) -> str:
    if weighting == "none":
        return algo.upper()
    return f"{algo.upper()}+{weighting.upper() if weighting in ('rswa', 'rswu') else weighting.capitalize()}"


ALGO_SECTIONS = ("td3", "sac", "ppo")
IN_BASE_LABEL = ("env", "seed", "algo", "ensemble.weighting")  # panels, seeds, and label()'s own words


def flat_settings(cfg: dict, prefix: str = "") -> dict:
    """A config as {dotted key: value}: {'ensemble': {'k': 5}} -> {'ensemble.k': 5}."""
    out = {}
    for key, value in cfg.items():
        if isinstance(value, dict):
            out.update(flat_settings(value, f"{prefix}{key}."))
        else:
            out[prefix + key] = value
    return out


def _applies(key: str, cfg: dict) -> bool:
    """Whether a setting reaches the run: another algorithm's section, or K of the plain algorithm, does not."""
    section = key.split(".", 1)[0]
    if section in ALGO_SECTIONS and section != cfg["algo"]:
        return False
    return not (section == "ensemble" and cfg["ensemble.weighting"] == "none")


def value_text(value) -> str:
    """A setting's value in a label or a path: [64, 64] -> 64x64, 0.001 -> 0.001, True -> true, None ->
    none, /data/robot-transitions -> robot-transitions (a file: its name)."""
    if isinstance(value, list):
        return "x".join(value_text(v) for v in value)
    if isinstance(value, bool) or value is None:
        return str(value).lower()
    if isinstance(value, str) and value.startswith("/"):
        return Path(value).name
    return f"{value:g}" if isinstance(value, float) else str(value)


def setting_text(key: str, value) -> str:
    """network.hidden, [64, 64] -> hidden=64x64; ensemble.k, 10 -> K=10."""
    return f"{'K' if key == 'ensemble.k' else key.rsplit('.', 1)[-1]}={value_text(value)}"


def run_labels(configs: list[dict]) -> list[str]:
    """Each run's label within this set of runs: ALGO+WEIGHTING, then every setting in which it departs
    from the rest. A setting's common value is the one more runs hold than any other (the base of a
    one-factor-at-a-time sweep), and a run that holds it does not name it; where no value leads, every
    run names its own. So a sweep reads "TD3+RSWA" and "TD3+RSWA hidden=64x64", and a 2x2 grid names
    both settings in every label. configs: whole TrainConfigs as dicts (to_dict(read_config(run)), so
    a run directory from before a key existed reads with its default)."""
    flat = [flat_settings(c) for c in configs]
    differing: dict[str, str | None] = {}  # key -> the common value (as JSON), None where no value leads
    for key in sorted({k for f in flat for k in f} - set(IN_BASE_LABEL)):
        values = [json.dumps(f.get(key), sort_keys=True) for f in flat if _applies(key, f)]
        counts = sorted(((values.count(v), v) for v in set(values)), reverse=True)
        if len(counts) > 1:
            differing[key] = counts[0][1] if counts[0][0] > counts[1][0] else None
    labels = []
    for f in flat:
        words = [setting_text(k, f.get(k)) for k, common in differing.items()
                 if _applies(k, f) and json.dumps(f.get(k), sort_keys=True) != common]
        labels.append(" ".join([label(f["algo"], f["ensemble.weighting"]), *words]))
    return labels
