"""Commands whose choices read different flags (rswa bench TARGET, rswa topic ACTION, rswa bag
ACTION) are argparse subparsers that take only the flags the choice reads. Another is one line and
exit code 2, before anything runs: never a flag silently ignored. So is every other argparse error."""

from __future__ import annotations

import pytest

from rswa_tools.cli import bag, bench, build_parser, main, topic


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
    (["topic", "list", "/rswa/stats"],
     "rswa topic list: unrecognized arguments: /rswa/stats (see rswa topic list --help)"),
    (["topic", "hz"], "rswa topic hz: the following arguments are required: topic (see rswa topic hz --help)"),
    (["bench", "--json", "learner"],
     "rswa bench learner: unrecognized arguments: --json (see rswa bench learner --help)"),
    (["bench", "nonsense"], "rswa bench: argument TARGET: invalid choice: 'nonsense' (choose from "
     + ", ".join(f"'{t}'" for t in bench.FLAGS) + ") (see rswa bench --help)"),
    (["train", "--bogus", "1"], "rswa train: unrecognized arguments: --bogus 1 (see rswa train --help)"),
    (["train", "--steps", "many"], "rswa train: argument --steps: invalid int value: 'many' (see rswa train --help)"),
    (["bag", "reindex", "some.bag", "--json"],
     "rswa bag reindex: --json applies to rswa bag info, verify and transitions only"),
    (["bag", "info", "some.bag", "--key", "run.key"], "rswa bag info: --key applies to rswa bag verify only"),
    (["bag", "verify", "some.bag"], "rswa bag verify: --key FILE is needed to verify"),
])
def test_a_flag_the_choice_does_not_read_is_refused(argv, message, capsys):
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == message and captured.out == ""


def subparsers(parser):
    import argparse

    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices


@pytest.mark.parametrize("command, module", [("bench", bench), ("topic", topic), ("bag", bag)])
def test_each_choice_takes_its_own_flags_with_its_defaults_and_keeps_what_was_given(command, module):
    choices = subparsers(subparsers(build_parser())[command])
    assert set(choices) == set(module.FLAGS)
    for choice, defaults in module.FLAGS.items():
        positional = ["X"] if command == "bag" or (command == "topic" and choice != "list") else []
        args = build_parser().parse_args([command, choice, *positional])
        assert {name: getattr(args, name) for name in defaults} == defaults
        taken = {a.dest for a in choices[choice]._actions} - {"help", "json", "bag", "topic"}
        assert taken == set(defaults) - {"json"}, choice  # no flag it does not read
    args = build_parser().parse_args(["bench", "actor", "--steps", "300", "--repeats", "2"])
    assert (args.env, args.steps, args.repeats) == ("HalfCheetah-v5", 300, 2)


@pytest.mark.parametrize("command, module", [("bench", bench), ("topic", topic), ("bag", bag)])
def test_each_choices_help_shows_its_own_defaults(command, module):
    choices = subparsers(subparsers(build_parser())[command])
    for choice, defaults in module.FLAGS.items():
        helps = {a.dest: a.help for a in choices[choice]._actions}
        for name, default in defaults.items():
            if not (default is None or isinstance(default, bool) or default == []):
                shown = f"{default:g}" if isinstance(default, float) else str(default)
                assert helps[name].endswith(f"(default {shown})"), (choice, name, helps[name])
    steps = {choice: {a.dest: a.help for a in choices[choice]._actions}.get("steps") for choice in choices}
    if command == "bench":  # one flag, a help per choice
        assert steps["actor"] == "env steps per measurement (default 5000)"
        assert steps["peers"] == "env steps per run (default 10000)"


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
