"""The JSON-lines files of a run directory (evaluations.jsonl, episodes.jsonl), shared by the
learner node, `rswa train --local`, `rswa plot` and `rswa report`."""

from __future__ import annotations

import json
from pathlib import Path

EVALUATIONS, EPISODES = "evaluations.jsonl", "episodes.jsonl"


def read_jsonl(path: Path) -> list[dict]:
    """Records of a JSON-lines file; a torn last line (a killed writer) is skipped."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def append_jsonl(path: Path, record: dict) -> None:
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")


def keep_until(path: Path, env_steps: int, key: str = "env_steps") -> None:
    """Drop records written after the checkpoint a resumed run continues from."""
    path = Path(path)
    if path.exists():
        kept = [r for r in read_jsonl(path) if r.get(key, 0) <= env_steps]
        path.write_text("".join(json.dumps(r) + "\n" for r in kept))
