"""docs/reference.md, made from the declarations: every config key (rswa_core/config.py) and run
option (rswa_core/options.py) with its default and help. tests/test_options.py fails when the page
and the declarations part.

    python -m rswa_tools.reference_doc > docs/reference.md
"""

from __future__ import annotations

import dataclasses
import json
import sys

from rswa_core.config import CONFIG_DIR, TrainConfig
from rswa_core.options import RUN_OPTIONS

HEADER = """# Reference: config keys and run options

Made by `python -m rswa_tools.reference_doc > docs/reference.md` from `rswa_core/config.py` and
`rswa_core/options.py`, the one place each is declared; `tests/test_options.py` fails when this page
and they part. Do not edit it by hand.
"""


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _config_rows(obj, prefix: str = "") -> list[str]:
    rows = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            rows += _config_rows(value, f"{prefix}{f.name}.")
        else:
            rows.append(f"| `{prefix}{f.name}` | `{json.dumps(value)}` | {_cell(f.metadata['help'])} |")
    return rows


def reference_markdown() -> str:
    shipped = ", ".join(f"`{p.stem}`" for p in sorted(CONFIG_DIR.glob("*.yaml")))
    lines = [HEADER, "## Config keys",
             "A run's config: a YAML file or a shipped config (" + shipped + "), then `--set KEY=VALUE` and the "
             "flags of `rswa train`. The defaults below are the keys' own, where a config does not set them; "
             "a run directory's `config.yaml` holds every key as the run had it.", "",
             "| key | default | meaning |", "| --- | --- | --- |", *_config_rows(TrainConfig()), "",
             "## Run options",
             "How a run is driven, beside what it learns: the learner's ROS parameters of these names, "
             "`rswa train`'s `--checkpoint-every` and `--save-replay`, and an experiment spec's "
             "`checkpoint_every`.", "",
             "| option | default | meaning |", "| --- | --- | --- |",
             *(f"| `{name}` | `{json.dumps(o.default)}` | {_cell(o.help)} |" for name, o in RUN_OPTIONS.items()), ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(reference_markdown())
