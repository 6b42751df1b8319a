"""rswa bag info | reindex | verify: what a bag holds, repairing one whose writer was killed, and
checking the signatures of a signed run's bag."""

from __future__ import annotations

import json
import sys

from rswa_recorder.bag import BagError, reindex
from rswa_recorder.bag_io import bag_info, verify_bag

from .flags import add_flag, apply_flags


# The flags each action reads, with their defaults; a flag given to an action that does not read it is refused.
FLAGS = {"info": {"json": False}, "reindex": {}, "verify": {"json": False, "key": None}}


def add_parser(sub):
    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=list(FLAGS))
    p.add_argument("bag")
    add_flag(p, FLAGS, "--json", action="store_true", what="print JSON")
    add_flag(p, FLAGS, "--key", metavar="FILE", what="the run's key file")
    return p


def run(args) -> int:
    try:
        apply_flags(args, "rswa bag", args.action, FLAGS)
        if args.action == "verify" and args.key is None:
            raise ValueError("--key FILE is needed to verify")
    except ValueError as e:
        print(f"rswa bag {args.action}: {e}", file=sys.stderr)
        return 2
    try:
        if args.action == "verify":
            return verify(args)
        if args.action == "reindex":
            report = reindex(args.bag)
            print(f"rswa bag reindex: {args.bag}: {report.messages} messages in {report.files} files; "
                  + (f"repaired {'; '.join(report.truncated)}" if report.truncated else "nothing was truncated"))
            return 0
        info = bag_info(args.bag)
    except BagError as e:
        print(f"rswa bag {args.action}: {e}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"bag:       {info['bag']} ({info['files']} files, {info['messages']} messages, {info['duration_s']} s)")
    for topic, t in sorted(info["topics"].items()):
        print(f"  {topic:<22} {t['type']:<32} {t['count']:>8}")
    print(f"env ids:   {info['env_ids']}")
    print(f"actors:    {info['actors']}")
    print(f"policies:  versions {info['policy_versions']}")
    if "episode_return" in info:
        r = info["episode_return"]
        print(f"episodes:  {info['episodes']}, return mean {r['mean']:.1f} (min {r['min']:.1f}, max {r['max']:.1f}, "
              f"last 10 {r['last10_mean']:.1f})")
    for note in info.get("truncated", []):
        print(f"truncated: {note} (the messages before it were read; `rswa bag reindex` repairs the bag)")
    return 0


def verify(args) -> int:
    """Exit 0 when every message on the signed topics verifies, for one run; else 1."""
    from rswa_ros.signing import KeyFileError, read_key

    try:
        report = verify_bag(args.bag, read_key(args.key))
    except KeyFileError as e:
        print(f"rswa bag verify: {e}", file=sys.stderr)
        return 2
    good = not report["failed"] and len(report["run_ids"]) == 1 and "truncated" not in report
    if args.json:
        print(json.dumps(report))
    else:
        runs = ", ".join(f"{r or '(unsigned)'} ({n})" for r, n in report["run_ids"].items()) or "none"
        print(f"rswa bag verify: {args.bag}: {report['verified']} messages verified, of runs {runs}; "
              + (f"failed: {report['failed']}" if report["failed"] else "none failed"))
        for line in report["first_failures"]:
            print(f"  {line}")
        for note in report.get("truncated", []):
            print(f"  truncated: {note}")
        if len(report["run_ids"]) > 1:
            print("  the bag holds messages of more than one run")
    return 0 if good else 1
