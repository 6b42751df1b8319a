"""rswa experiment: a resumable grid of `rswa train --local` runs (rswa_runner.experiment)."""

from __future__ import annotations

import sys
from pathlib import Path

from rswa_core.config import ConfigError
from rswa_runner.experiment import SPEC_DIR, run_experiment


def add_parser(sub):
    names = ", ".join(sorted(p.stem for p in SPEC_DIR.glob("*.yaml")))
    p = sub.add_parser("experiment", help="run a grid of training runs (env x algo x weighting x seed)")
    p.add_argument("spec", help="experiment YAML, or a shipped spec name: " + names)
    p.add_argument("--out", help="experiment directory (default runs/experiments/NAME)")
    p.add_argument("--parallel", type=int, help="cells at a time on this machine (default: the spec's)")
    p.add_argument("--ray", nargs="?", const="", metavar="ADDRESS",
                   help="run each cell on a Ray cluster, with the spec's resources: the cluster at ADDRESS "
                        "(HOST:PORT or auto), or without one a local cluster (docs/cluster.md)")
    p.add_argument("--recorded", metavar="REPORT_DIR",
                   help="a report of this experiment (rswa report --out): its finished runs are not run again")
    return p


def run(args) -> int:
    try:
        return run_experiment(args.spec, Path(args.out) if args.out else None, args.parallel,
                              lambda line: print(line, flush=True), ray=args.ray,
                              recorded=Path(args.recorded) if args.recorded else None)
    except ConfigError as e:
        print(f"rswa experiment: {e}", file=sys.stderr)
        return 2
