"""rswa bag info | reindex: what a bag holds, and repairing one whose writer was killed."""

from __future__ import annotations

import json
import sys

from rswa_recorder.bag import BagError, reindex
from rswa_recorder.bag_io import bag_info


def add_parser(sub):
    p = sub.add_parser("bag", help="inspect or repair a bag")
    p.add_argument("action", choices=["info", "reindex"])
    p.add_argument("bag")
    p.add_argument("--json", action="store_true")
    return p


def run(args) -> int:
    try:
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
