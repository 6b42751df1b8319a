"""rswa export RUN_DIR -o FILE: the run's latest policy as one safetensors file (rswa_core.run.export)."""

from __future__ import annotations

import sys


def add_parser(sub):
    p = sub.add_parser("export", help="write a run's policy to a safetensors file, for the policy node")
    p.add_argument("run_dir")
    p.add_argument("-o", "--output", required=True, metavar="FILE")
    return p


def run(args) -> int:
    from rswa_core.run.export import export_policy

    try:
        meta = export_policy(args.run_dir, args.output)
    except (ValueError, OSError) as e:  # no run, no checkpoint, an unwritable path
        print(f"rswa export: {e}", file=sys.stderr)
        return 2
    print(f"rswa export: {args.output}: the {meta['env']} policy at update {meta['update_step']} "
          f"(env step {meta['env_steps']}, policy version {meta['policy_version']})")
    return 0
