"""rswa record: the recorder node (rswa_recorder) from the command line."""

from __future__ import annotations


def add_parser(sub):
    p = sub.add_parser("record", help="record the rswa topics to a rosbag2 MCAP bag")
    p.add_argument("bag", help="bag directory to create")
    p.add_argument("--topics", nargs="+", help="topics (default: transitions, policy, stats, status, episodes)")
    p.add_argument("--weights-every", type=int, default=10, help="keep every Nth PolicyWeights")
    return p


def run(args) -> int:
    from rswa_recorder.recorder_node import main

    ros_args = ["--ros-args", "-p", f"bag:={args.bag}", "-p", f"weights_every:={args.weights_every}"]
    if args.topics:
        ros_args += ["-p", "topics:=[" + ",".join(f"'{t.lstrip('/')}'" for t in args.topics) + "]"]
    return main(["rswa-recorder", *ros_args])
