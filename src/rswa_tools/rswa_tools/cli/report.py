"""rswa report: an experiment's tables, curves and rliable intervals (rswa_analysis.report)."""

from __future__ import annotations

import sys
from pathlib import Path

from rswa_analysis.report import write_report
from rswa_analysis.statistics import RESAMPLES
from rswa_core.config import ConfigError
from rswa_runner.experiment import planned_runs


def add_parser(sub):
    p = sub.add_parser("report", help="results of an experiment: Markdown tables, curves, IQM and "
                                      "probability-of-improvement intervals (rliable)")
    p.add_argument("experiment_dir")
    p.add_argument("--out", help="output directory (default EXPERIMENT_DIR/report)")
    p.add_argument("--no-figure", action="store_true", help="skip the curves")
    p.add_argument("--recorded", metavar="REPORT_DIR",
                   help="an earlier report of this experiment: its runs (runs.json) join those of EXPERIMENT_DIR")
    p.add_argument("--resamples", type=int, default=RESAMPLES,
                   help=f"bootstrap resamples per interval (default {RESAMPLES})")
    return p


def run(args) -> int:
    try:
        if args.resamples < 100:
            raise ValueError(f"--resamples {args.resamples}: at least 100 make an interval")
        exp_dir = Path(args.experiment_dir)
        try:
            planned = planned_runs(exp_dir)
        except ConfigError as e:  # a spec from an older rswa: the runs present are all the report knows
            print(f"rswa report: {e}; counting only the runs under {exp_dir}", file=sys.stderr)
            planned = {}
        results = write_report(exp_dir, Path(args.out) if args.out else None,
                               figure=not args.no_figure, resamples=args.resamples,
                               recorded=Path(args.recorded) if args.recorded else None, planned=planned)
    except (ValueError, FileNotFoundError) as e:
        print(f"rswa report: {e}", file=sys.stderr)
        return 2
    print(Path(results["written"][0]).read_text())
    if results["recorded"]:
        print(f"rswa report: {results['recorded']} of its runs read from {results['written'][2]} "
              "(their run directories are not under the experiment directory)", file=sys.stderr)
    for path in results["written"]:
        print(f"wrote {path}", file=sys.stderr)
    return 0
