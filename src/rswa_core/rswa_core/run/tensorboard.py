"""TensorBoard scalars of a run, written with torch's SummaryWriter (the tensorboard package)."""

from __future__ import annotations

import math
from pathlib import Path


class ScalarWriter:
    """Scalars at an env step into `directory`; a NaN (no value yet, e.g. no update run) is no point."""

    def __init__(self, directory: str | Path, flush_secs: float = 5.0):
        from torch.utils.tensorboard import SummaryWriter

        self.writer = SummaryWriter(str(directory), flush_secs=flush_secs)

    def scalars(self, step: int, values: dict[str, float]) -> None:
        for tag, value in values.items():
            if not math.isnan(value):
                self.writer.add_scalar(tag, value, step)

    def close(self) -> None:
        self.writer.close()
