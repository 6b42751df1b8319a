"""rswa bench learner | tax | transport | actor | record | policy: benchmarks that print JSON as their last line."""

from __future__ import annotations

import json
import sys


def add_parser(sub):
    p = sub.add_parser("bench", help="benchmarks that print JSON")
    p.add_argument("target", choices=["learner", "tax", "transport", "actor", "record", "policy"])
    p.add_argument("--json", action="store_true", help="print only the JSON result line")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--device", default="cpu", choices=["auto", "cpu", "cuda"], help="learner: where the updates run")
    p.add_argument("--ks", default="2,10,100")
    p.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    p.add_argument("--rate", type=float, default=500.0, help="policy: observations per second (default 500)")
    p.add_argument("--batch-sizes", default="64,256,1024", help="transport: transitions per message")
    p.add_argument("--publishers", default="1,3", help="transport: publisher process counts")
    p.add_argument("--env", default="HalfCheetah-v5", help="actor: env id")
    p.add_argument("--steps", type=int, help="actor: env steps per measurement (default 5000); "
                                              "tax: env steps per run (default: the config's)")
    p.add_argument("--repeats", type=int, help="actor: interleaved measurements of each loop (default 9); "
                                               "tax: interleaved pairs of runs (default 1)")
    p.add_argument("--config", default="default", help="tax: the config both runs train")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="tax: config overrides")
    return p


def run(args) -> int:
    try:
        return _run(args)
    except (ValueError, RuntimeError) as e:  # a bad flag or config, no CUDA, a run that failed: one line
        print(f"rswa bench {args.target}: {e}", file=sys.stderr)
        return 2


def _run(args) -> int:
    log = (lambda *_: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.target == "learner":
        from rswa_tools.bench import learner

        return learner.main(args)
    if args.target == "tax":
        from rswa_tools.bench import tax

        print(json.dumps(tax.main(args.config, args.steps, args.repeats or 1, args.set, log)), flush=True)
        return 0
    if args.target == "policy":
        from rswa_tools.bench import policy

        print(json.dumps(policy.main(args.rate, args.seconds, log)), flush=True)
        return 0
    from rswa_tools.bench import ros

    if args.target == "transport":
        result = ros.transport([int(b) for b in args.batch_sizes.split(",")],
                               [int(p) for p in args.publishers.split(",")], args.seconds, log)
    elif args.target == "actor":
        result = ros.actor(args.env, args.steps or 5000, log, args.repeats or 9)
    else:
        transport = ros.transport([256], [1], args.seconds, log)
        result = ros.record(args.seconds, 256, log)
        result["transport_transitions_per_s"] = transport["transitions_per_s"]
        result["record_vs_transport"] = round(result["record_transitions_per_s"] /
                                              max(transport["transitions_per_s"], 1), 3)
    print(json.dumps(result), flush=True)
    return 0
