"""`rswa bench`: each bench takes only the flags it reads. A flag it would ignore is one line and
exit code 2, before anything is measured."""

from __future__ import annotations

import pytest

from rswa_tools.cli import build_parser, main
from rswa_tools.cli.bench import FLAGS, apply_flags


@pytest.mark.parametrize("argv, message", [
    (["policy", "--threads", "4"], "rswa bench policy: --threads applies to rswa bench learner only"),
    (["policy", "--ks", "2"], "rswa bench policy: --ks applies to rswa bench learner only"),
    (["learner", "--rate", "100"], "rswa bench learner: --rate applies to rswa bench policy only"),
    (["tax", "--seconds", "2"], "rswa bench tax: --seconds applies to rswa bench learner, transport, record and "
                                "policy only"),
    (["record", "--batch-sizes", "64"], "rswa bench record: --batch-sizes applies to rswa bench transport only"),
    (["actor", "--set", "seed=1"], "rswa bench actor: --set applies to rswa bench tax only"),
    (["transport", "--env", "Hopper-v5"], "rswa bench transport: --env applies to rswa bench actor only"),
    (["policy", "--rate", "0"], "rswa bench policy: --rate and --seconds must be > 0"),
])
def test_a_flag_the_bench_does_not_read_is_refused(argv, message, capsys):
    assert main(["bench", *argv]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == message and captured.out == ""


def test_each_bench_gets_its_defaults_and_keeps_what_was_given():
    for target, defaults in FLAGS.items():
        args = build_parser().parse_args(["bench", target])
        apply_flags(args)
        assert {name: getattr(args, name) for name in defaults} == defaults
    args = build_parser().parse_args(["bench", "actor", "--steps", "300", "--repeats", "2"])
    apply_flags(args)
    assert (args.env, args.steps, args.repeats) == ("HalfCheetah-v5", 300, 2)
