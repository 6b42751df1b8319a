"""Commands whose choices read different flags (rswa bench TARGET, rswa topic ACTION, rswa bag
ACTION) take only the flags the choice reads. Another is one line and exit code 2, before anything
runs: never a flag silently ignored."""

from __future__ import annotations

import pytest

from rswa_tools.cli import bag, bench, build_parser, main, topic
from rswa_tools.cli.flags import apply_flags


@pytest.mark.parametrize("argv, message", [
    (["bench", "policy", "--threads", "4"],
     "rswa bench policy: --threads applies to rswa bench learner and flops only"),
    (["bench", "policy", "--ks", "2"], "rswa bench policy: --ks applies to rswa bench learner only"),
    (["bench", "learner", "--rate", "100"], "rswa bench learner: --rate applies to rswa bench policy only"),
    (["bench", "tax", "--seconds", "2"],
     "rswa bench tax: --seconds applies to rswa bench learner, transport, record, policy and link only"),
    (["bench", "record", "--batch-sizes", "64"],
     "rswa bench record: --batch-sizes applies to rswa bench transport only"),
    (["bench", "actor", "--set", "seed=1"], "rswa bench actor: --set applies to rswa bench tax, soak and link only"),
    (["bench", "transport", "--env", "Hopper-v5"], "rswa bench transport: --env applies to rswa bench actor only"),
    (["bench", "policy", "--rate", "0"], "rswa bench policy: --rate and --seconds must be > 0"),
    (["topic", "list", "--once"], "rswa topic list: --once applies to rswa topic echo only"),
    (["topic", "echo", "/rswa/stats", "--window", "5"], "rswa topic echo: --window applies to rswa topic hz only"),
    (["topic", "hz", "/rswa/stats", "-t"], "rswa topic hz: --show-types applies to rswa topic list only"),
    (["topic", "list", "--wait", "1"], "rswa topic list: --wait applies to rswa topic echo and hz only"),
    (["topic", "list", "/rswa/stats"], "rswa topic list: list takes no TOPIC"),
    (["topic", "hz"], "rswa topic hz: hz needs a TOPIC"),
    (["bag", "reindex", "some.bag", "--json"],
     "rswa bag reindex: --json applies to rswa bag info, verify and transitions only"),
    (["bag", "info", "some.bag", "--key", "run.key"], "rswa bag info: --key applies to rswa bag verify only"),
    (["bag", "verify", "some.bag"], "rswa bag verify: --key FILE is needed to verify"),
])
def test_a_flag_the_choice_does_not_read_is_refused(argv, message, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == message and captured.out == ""


@pytest.mark.parametrize("command, module", [("bench", bench), ("topic", topic), ("bag", bag)])
def test_each_choice_gets_its_defaults_and_keeps_what_was_given(command, module):
    for choice, defaults in module.FLAGS.items():
        args = build_parser().parse_args([command, choice, *(["X"] if command == "bag" else [])])
        apply_flags(args, f"rswa {command}", choice, module.FLAGS)
        assert {name: getattr(args, name) for name in defaults} == defaults
    args = build_parser().parse_args(["bench", "actor", "--steps", "300", "--repeats", "2"])
    apply_flags(args, "rswa bench", "actor", bench.FLAGS)
    assert (args.env, args.steps, args.repeats) == ("HalfCheetah-v5", 300, 2)


@pytest.mark.parametrize("command, module", [("bench", bench), ("topic", topic), ("bag", bag)])
def test_the_help_names_each_flags_readers_and_defaults_as_flags_holds_them(command, module):
    import argparse

    subcommands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in subcommands.choices[command]._actions}
    for choice, defaults in module.FLAGS.items():
        for name, default in defaults.items():
            assert f"{choice}: " in helps[name] or f"{choice}, " in helps[name], (name, helps[name])
            if not (default is None or isinstance(default, bool) or default == []):
                shown = f"{default:g}" if isinstance(default, float) else str(default)
                assert f"(default {shown})" in helps[name], (name, helps[name])


def test_a_flag_read_by_two_choices_says_each_ones_default():
    import argparse

    from rswa_tools.cli.flags import add_flag

    parser = argparse.ArgumentParser()
    flags = {"a": {"n": 3}, "b": {"n": 5.0}, "c": {"n": 3}, "d": {}}
    add_flag(parser, flags, "--n", type=int, what="how many")
    assert parser._actions[-1].help == "a, c: how many (default 3); b: how many (default 5)"
    assert parser.parse_args([]).n is None  # not given: apply_flags fills the choice's default


@pytest.mark.parametrize("algo", ["td3", "sac"])
def test_the_peers_bench_hands_the_peer_rswas_own_settings(algo):
    """rswa bench peers: what the peer script is told is what rswa's run trains with, key for key,
    so that no setting drifts between the two sides of a pair."""
    from rswa_bench import peer_run
    from rswa_bench.peers import settings
    from rswa_core import seeds
    from rswa_core.config import load_config, merge, overrides_from_items

    rswa, peer = settings(algo, "Hopper-v5", 10_000, 3)
    args = peer_run.parser().parse_args(["--library", "sb3", *peer])
    sets = [rswa[i + 1] for i, flag in enumerate(rswa) if flag == "--set"]
    cfg = load_config(rswa[rswa.index("--config") + 1], merge({"env": rswa[rswa.index("--env") + 1]},
                                                                overrides_from_items(sets)))
    p = cfg.algo_params()
    assert (args.algo, args.env, args.seed, args.steps) == (algo, cfg.env, 3, 10_000)
    assert args.warmup == cfg.warmup_steps == 1000 and args.eval_every == cfg.eval_every == 5000
    assert args.eval_episodes == cfg.eval_episodes and args.eval_seed == 3 + seeds.EVALUATION
    assert args.hidden == cfg.network.hidden and args.batch_size == p.batch_size
    assert args.lr == p.actor_lr == p.critic_lr and (args.gamma, args.tau) == (p.gamma, p.tau)
    assert (args.policy_delay, args.policy_noise, args.noise_clip, args.exploration_noise) == (
        cfg.td3.policy_delay, cfg.td3.policy_noise, cfg.td3.noise_clip, cfg.td3.exploration_noise)
    assert args.init_alpha == cfg.sac.init_alpha and cfg.ensemble.weighting == "none"
