"""rswa bag info | reindex | verify | transitions: what a bag holds, repairing one whose writer was
killed, checking the signatures of a signed run's bag, and making transitions of a robot's own bag."""

from __future__ import annotations

import json
import sys

from rswa_core.errors import SpecError
from rswa_recorder.bag import BagError, reindex
from rswa_recorder.bag_io import bag_info, verify_bag

from .flags import Parser, add_choices, flag


# The flags each action reads, with their defaults; a flag given to an action that does not read it is refused.
FLAGS = {"info": {"json": False}, "reindex": {}, "verify": {"json": False, "key": None},
         "transitions": {"json": False, "env": None, "out": None, "namespace": "", "as_env": None}}


HELP = {"info": "what a bag holds", "reindex": "repair a bag whose writer was killed",
        "verify": "check a signed run's bag", "transitions": "a robot's own bag as transitions"}


def add_parser(sub):
    p = sub.add_parser("bag", help="inspect or repair a bag")
    bag = Parser(add_help=False)
    bag.add_argument("bag")
    add_choices(p, "rswa bag", "action", FLAGS, [
        flag("--json", action="store_true", what="print JSON"),
        flag("--key", metavar="FILE", what="the run's key file"),
        flag("--env", metavar="ros:CONFIG.yaml", what="the topic env config the robot's topics are read by"),
        flag("-o", "--out", metavar="OUT_BAG", what="the rswa bag of transitions to write"),
        flag("--namespace", metavar="NS", what="the robot's namespace, as an actor's robot_namespace"),
        flag("--as-env", metavar="ENV_ID", what="label the transitions with this env id (default: --env), "
             "for a simulator whose observation, action and reward are the robot's"),
    ], HELP, parents=(bag,))
    return p


def run(args) -> int:
    try:
        if args.action == "verify" and args.key is None:
            raise ValueError("--key FILE is needed to verify")
        if args.action == "transitions" and (not (args.env or "").startswith("ros:") or not args.out):
            raise ValueError("transitions needs --env ros:CONFIG.yaml and -o OUT_BAG")
    except ValueError as e:
        print(f"rswa bag {args.action}: {e}", file=sys.stderr)
        return 2
    try:
        if args.action == "verify":
            return verify(args)
        if args.action == "transitions":
            return transitions(args)
        if args.action == "reindex":
            report = reindex(args.bag)
            print(f"rswa bag reindex: {args.bag}: {report.messages} messages in {report.files} files; "
                  + (f"repaired {'; '.join(report.truncated)}" if report.truncated else "nothing was truncated"))
            return 0
        info = bag_info(args.bag)
    except (BagError, SpecError, OSError) as e:
        print(f"rswa bag {args.action}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        nothing = "; nothing was written" if args.action == "transitions" else ""
        print(f"rswa bag {args.action}: interrupted{nothing}", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(info))
        return 0
    print(f"bag:       {info['bag']} ({info['files']} files, {info['messages']} messages, {info['duration_s']} s)")
    for topic, t in sorted(info["topics"].items()):
        print(f"  {topic:<22} {t['type']:<32} {t['count']:>8}")
    print(f"env ids:   {info['env_ids']}")
    print(f"actors:    {info['actors']} (transitions)")
    print(f"starts:    {info['incarnations']} (incarnations of each actor process that sent)")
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


def transitions(args) -> int:
    """A robot's bag as an rswa bag of transitions; a summary line (or JSON), progress on stderr."""
    from rswa_core.acting.topic_spec import load_spec
    from rswa_core.run.run_dir import EPISODES
    from rswa_recorder.robot_bag import convert

    spec = load_spec(args.env[4:])  # SpecError is a ValueError: one line

    def progress(report):
        print(f"rswa bag transitions: {report.periods} periods, {report.transitions} transitions, "
              f"{report.periods / max(report.seconds, 1e-9):.0f} periods/s", file=sys.stderr, flush=True)

    report = convert(args.bag, spec, args.out, args.as_env or args.env, args.namespace, progress)
    summary = report.summary(args.bag, args.out, args.as_env or args.env)
    if args.json:
        print(json.dumps(summary))
        return 0
    boundaries = ", ".join(f"{n} {rule}" for rule, n in summary["boundaries"].items()) or "none"
    skipped = ", ".join(f"{n} {why}" for why, n in summary["skipped_periods"].items()) or "none"
    r = summary["episode_return"]
    print(f"rswa bag transitions: {args.out}: {summary['transitions']} transitions in {summary['episodes']} "
          f"episodes from {summary['periods']} periods of {spec.period:g} s "
          f"({summary['periods_per_s']} periods/s); episodes ended by {boundaries}; skipped periods: {skipped}; "
          f"{summary['clipped_actions']} actions clipped to the bounds"
          + (f"; return mean {r['mean']:.1f} (min {r['min']:.1f}, max {r['max']:.1f})" if r else "")
          + f"; each episode's boundary: {args.out}/{EPISODES}")
    return 0
