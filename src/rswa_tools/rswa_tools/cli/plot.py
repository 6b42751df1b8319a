"""rswa plot: learning curves across seeds from run directories or bags (rswa_tools.curves, rswa_analysis.plot)."""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("plot", help="learning curves from run directories or bags")
    p.add_argument("paths", nargs="+", metavar="RUN_OR_BAG")
    p.add_argument("-o", "--output", default="curves.png", help="PNG (an SVG is written beside it)")
    return p


def run(args) -> int:
    from rswa_analysis.plot import curves_figure, save
    from rswa_tools.curves import load_all

    try:
        fig, groups = curves_figure(load_all(args.paths))
    except (ValueError, FileNotFoundError) as e:
        print(f"rswa plot: {e}", file=sys.stderr)
        return 2
    for path in save(fig, args.output):
        print(f"wrote {path}")
    for (env, label), (grid, mean, std, n) in sorted(groups.items()):
        print(f"  {env:<24} {label:<20} {n} seed(s), final {mean[-1]:.1f} +- {std[-1]:.1f} at {int(grid[-1])} steps")
    return 0
