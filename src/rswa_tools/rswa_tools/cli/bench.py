"""rswa bench learner | tax | transport | actor | record | policy | bag | flops | soak | learning | peers | link:
benchmarks that print JSON as their last line (soak and learning: and exit 1 when one of their checks failed)."""

from __future__ import annotations

import json
import sys

from rswa_core.config import DEVICES

from . import child
from .flags import Parser, add_choices, flag


# The flags each bench reads, with their defaults; a flag given to a bench that does not read it is refused.
FLAGS = {
    "learner": {"threads": 2, "device": "cpu", "ks": "2,10,100", "seconds": 3.0},
    "tax": {"config": "default", "steps": None, "repeats": 1, "set": [], "kinds": "local,distributed,signed"},
    "transport": {"batch_sizes": "64,256,1024", "publishers": "1,3", "seconds": 3.0},
    "actor": {"env": "HalfCheetah-v5", "steps": 5000, "repeats": 9},
    "record": {"seconds": 3.0},
    "policy": {"rate": 500.0, "seconds": 3.0},
    "bag": {"periods": 200_000},
    "flops": {"spec": None, "threads": 1},
    "soak": {"minutes": 30.0, "steps": None, "config": "default", "set": [], "actor_every": 180.0,
             "recorder_every": 420.0, "learner_at": None, "out": None},
    "learning": {"cases": "td3-fp32,sac-fp32,td3-bf16", "steps": 3000},
    "peers": {"algos": "td3,sac", "envs": "HalfCheetah-v5,Hopper-v5", "peers": "sb3,sbx", "steps": 10_000, "seed": 0},
    "link": {"config": "default", "set": [], "seconds": 60.0, "loss": 0.1, "cap": "4mbit", "publish_every": "50,200",
             "out": None},
}
SOAK_UNBOUNDED_STEPS = 10**12  # without --steps, the soak's minutes end the run, not a budget
SOAK_CHECKPOINT_EVERY = 500  # env steps: what the learner's SIGKILL loses, about


HELP = {"learner": "updates/s of the learner for each K", "tax": "a run's time by phase, local against distributed",
        "transport": "transition messages over DDS", "actor": "the acting loop's steps/s",
        "record": "the recorder's rate", "policy": "the policy node's latency", "bag": "a robot bag's conversion rate",
        "flops": "an experiment's methods' FLOPs per update", "soak": "a run through a schedule of faults",
        "learning": "the learning check of each precision", "peers": "rswa against SB3 and SBX",
        "link": "a learner and an actor over a clean and a lossy link"}


def add_parser(sub):
    p = sub.add_parser("bench", help="benchmarks that print JSON")
    common = Parser(add_help=False)
    common.add_argument("--json", action="store_true", help="print only the JSON result line")
    add_choices(p, "rswa bench", "target", FLAGS, [
        flag("--threads", type=int, what="torch threads"),
        flag("--device", choices=DEVICES, what="where the updates run"),
        flag("--ks", what="ensemble sizes"),
        flag("--seconds", type=float, what="timed seconds per measurement"),
        flag("--loss", type=float, what="the lossy link's share of packets dropped, each way"),
        flag("--rate", type=float, what="observations per second"),
        flag("--cap", what="the lossy link's bandwidth, each way (tc's rate, e.g. 4mbit)"),
        flag("--publish-every", what="updates between policy broadcasts; each runs on both links"),
        flag("--batch-sizes", what="transitions per message"),
        flag("--publishers", what="publisher process counts"),
        flag("--env", what="env id"),
        flag("--periods", type=int, what="control periods in the largest robot bag converted"),
        flag("--steps", type=int, what={"actor": "env steps per measurement",
                                         "tax": "env steps per run (default: the config's)",
                                         "soak": "a budget that may end the run before its minutes "
                                                 "(default: none, the minutes end it)",
                                         "learning": "env steps per case",
                                         "peers": "env steps per run"}),
        flag("--repeats", type=int, what={"actor": "interleaved measurements of each loop",
                                           "tax": "interleaved pairs of runs"}),
        flag("--config", what={"tax": "the config both runs train", "soak": "the config it trains",
                               "link": "the config it trains"}),
        flag("--set", action="append", metavar="KEY=VALUE", what="config overrides"),
        flag("--minutes", type=float, what="the fault schedule's length"),
        flag("--actor-every", type=float, what="seconds between actor SIGKILLs (each actor in turn)"),
        flag("--recorder-every", type=float, what="seconds between recorder restarts"),
        flag("--learner-at", type=float, what="second of the learner's SIGKILL and resume (default: "
                                              "half way)"),
        flag("--out", what={"soak": "its run directory (default runs/soak-TIME)",
                            "link": "its run directories' directory (default runs/link-TIME)"}),
        flag("--spec", what="the experiment spec whose methods are counted (a shipped name or a file)"),
        flag("--cases", what="the algorithm-precision cases trained"),
        flag("--algos", what="the algorithms compared, of td3, sac"),
        flag("--envs", what="the Gymnasium ids they train on"),
        flag("--peers", what="the peer libraries, of sb3, sbx"),
        flag("--seed", type=int, what="the seed of every run"),
        flag("--kinds", what="the runs to compare, of local, distributed, signed, ray (--ray: a local "
                              "Ray cluster places the distributed run's nodes)"),
    ], HELP, parents=(common,))
    return p


def run(args) -> int:
    try:
        return _run(args)
    except (ValueError, RuntimeError) as e:  # a bad flag or config, no CUDA, a run that failed: one line
        print(f"rswa bench {args.target}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # the processes a bench started are stopped on the way out
        print(f"rswa bench {args.target}: interrupted", file=sys.stderr)
        return 130


def _run(args) -> int:
    from rswa_bench import machine

    result = _measure(args)
    # After the measurement, which it must not disturb; the learner bench's CPU peak is not taken twice.
    on_cpu = result.get("device") == "cpu" and "sgemm_gflops" in result
    cpu_peak = {result["threads"]: result["sgemm_gflops"]} if on_cpu else None
    result["machine"] = machine.describe(measured=cpu_peak)
    print(json.dumps(result), flush=True)
    return 1 if False in result.get("checks", {}).values() else 0


def _measure(args) -> dict:
    log = (lambda *_: None) if args.json else (lambda msg: print(msg, file=sys.stderr, flush=True))
    if args.target == "learner":
        from rswa_bench import learner

        return learner.main(args)
    if args.target == "tax":
        from rswa_bench import tax

        return tax.main(child.rswa("train"), args.config, args.steps, args.repeats, args.set, log,
                        args.kinds.split(","))
    if args.target == "bag":
        from rswa_bench import bag

        return bag.main(child.rswa("bag", "transitions"), args.periods)
    if args.target == "flops":
        from rswa_bench import flops

        if not args.spec:
            raise ValueError("flops needs --spec NAME_OR_FILE")
        from rswa_runner.experiment import load_spec, method_configs

        spec = load_spec(args.spec)
        return flops.main(spec.name, method_configs(spec), log, args.threads)
    if args.target == "soak":
        return _soak(args, log)
    if args.target == "link":
        return _link(args, log)
    if args.target == "learning":
        from rswa_bench import learning

        return learning.main(args.cases.split(","), args.steps, log)
    if args.target == "peers":
        from rswa_bench import peers

        return peers.main(child.rswa("train"), args.algos.split(","), args.envs.split(","), args.peers.split(","),
                          args.steps, args.seed, log)
    if args.target == "policy":
        from rswa_bench import policy

        return policy.main(args.rate, args.seconds, log)
    from rswa_bench import ros

    if args.target == "transport":
        return ros.transport([int(b) for b in args.batch_sizes.split(",")],
                             [int(p) for p in args.publishers.split(",")], args.seconds, log)
    if args.target == "actor":
        return ros.actor(args.env, args.steps, log, args.repeats)
    transport = ros.transport([256], [1], args.seconds, log)
    result = ros.record(args.seconds, 256, log)
    result["transport_transitions_per_s"] = transport["transitions_per_s"]
    result["record_vs_transport"] = round(result["record_transitions_per_s"] /
                                          max(transport["transitions_per_s"], 1), 3)
    return result


def _link(args, log) -> dict:
    import time
    from pathlib import Path

    from rswa_bench import link
    from rswa_core.config import load_config, merge, overrides_from_items
    from rswa_core.run.run_dir import BAG, new_run_dir
    from rswa_runner.distributed import node_commands

    cfg = load_config(args.config, merge({"total_env_steps": SOAK_UNBOUNDED_STEPS, "stop_at_return": None},
                                         overrides_from_items(args.set)))
    out = Path(args.out or f"runs/link-{time.strftime('%Y%m%d-%H%M%S')}").resolve()

    def commands(run_dir: Path, publish_every: int) -> dict[str, list[str]]:
        new_run_dir(run_dir, cfg)
        cmds = dict(node_commands(run_dir, 1, cfg, record=False, bag=run_dir / BAG, save_replay=False, foxglove=None,
                                  checkpoint_every=10**9))
        cmds["learner"] = [*cmds["learner"], "-p", f"publish_every:={publish_every}"]
        return cmds

    every = [int(n) for n in args.publish_every.split(",")]
    return link.main(commands, out, args.seconds, args.loss, args.cap, every, log)


def _soak(args, log) -> dict:
    import time
    from pathlib import Path

    from rswa_bench import soak
    from rswa_core.config import load_config, merge, overrides_from_items
    from rswa_core.acting.envs import make_env
    from rswa_core.run.run_dir import new_run_dir
    from rswa_runner.distributed import node_commands

    schedule = soak.Schedule(args.minutes, args.actor_every, args.recorder_every, args.learner_at)
    cfg = load_config(args.config, merge({"total_env_steps": args.steps or SOAK_UNBOUNDED_STEPS,
                                          "stop_at_return": None},  # time (or a budget), not a target, ends it
                                         overrides_from_items(args.set)))
    env = make_env(cfg.env)
    obs_dim, action_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    run_dir = new_run_dir(Path(args.out or f"runs/soak-{time.strftime('%Y%m%d-%H%M%S')}").resolve(), cfg)
    budget = f"at most {args.steps} env steps" if args.steps else "no budget"
    log(f"soak: {cfg.env}, {schedule.minutes:g} min of faults, {budget} -> {run_dir}")

    def commands(bag: Path) -> dict[str, list[str]]:
        return dict(node_commands(run_dir, 2, cfg, record=True, bag=bag, save_replay=True, foxglove=None,
                                  checkpoint_every=SOAK_CHECKPOINT_EVERY))

    return soak.main(commands, run_dir, schedule, cfg.env, obs_dim, action_dim, args.steps, log)
