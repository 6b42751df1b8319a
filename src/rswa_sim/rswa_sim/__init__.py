"""A MuJoCo robot behind ROS 2 topics: what the topic env trains against in place of real hardware."""

import sys as _sys
from pathlib import Path as _Path


def config_path(name: str) -> _Path:
    """A shipped topic env config (config/NAME.yaml): in the source tree, or where pip installed it."""
    for directory in (_Path(__file__).resolve().parents[1] / "config",
                      _Path(_sys.prefix) / "share" / "rswa_sim" / "config"):
        if (directory / f"{name}.yaml").exists():
            return directory / f"{name}.yaml"
    raise FileNotFoundError(f"rswa_sim ships no config {name}.yaml")
