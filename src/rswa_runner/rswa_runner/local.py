"""One run in this process, without DDS (`rswa train --local`, and each experiment cell):

    python -m rswa_runner.local RUN_DIR [--checkpoint-every STEPS]

It continues RUN_DIR from its latest checkpoint, or starts it from its config. Ctrl-C or SIGTERM
checkpoints, then exits 130; a finished run exits 0. "local" names this run in every layer: the
loop is rswa_core.run.local, this is its process, `rswa train --local` its flag.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rswa_core.options import add_option_flag, default
from rswa_core.signals import stop_on_signals


def train(run_dir: Path, checkpoint_every: int = default("checkpoint_every")) -> int:
    # Here, not at the top: the experiment runner imports this module for command() alone, and the
    # CLI answers --help and bad flags without loading torch.
    from rswa_core.run.local import run_local
    from rswa_core.run.run_dir import summary_line
    from rswa_core.run.trainer import Trainer

    def log(line):
        print(line, flush=True)

    trainer = Trainer.resume(run_dir, "local", _seed_from_bag, checkpoint_every=checkpoint_every, log=log)
    summary = run_local(trainer, log=log, stop=stop_on_signals())  # Ctrl-C: checkpoint, then exit
    print(f"rswa train --local: {summary_line(summary)}"
          + ("" if summary["finished"] else f"; continue with: rswa train --local --resume {run_dir}"), flush=True)
    return 0 if summary["finished"] else 130


def _seed_from_bag(trainer, bag, log):
    from rswa_recorder.bag_io import seed_trainer_from_bag  # rclpy only for a run that reads a bag

    return seed_trainer_from_bag(trainer, bag, log)


def command(run_dir: Path, checkpoint_every: int) -> list[str]:
    """The process that runs train(run_dir): what the experiment runner starts per cell."""
    return [sys.executable, "-m", __name__, str(run_dir), "--checkpoint-every", str(checkpoint_every)]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m rswa_runner.local", description=__doc__.split("\n\n")[0])
    p.add_argument("run_dir", type=Path)
    add_option_flag(p, "checkpoint_every", metavar="STEPS")
    args = p.parse_args(argv)
    try:
        return train(args.run_dir, args.checkpoint_every)
    except ValueError as e:  # ConfigError, EnvError, BagError: one line
        print(f"{p.prog}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
