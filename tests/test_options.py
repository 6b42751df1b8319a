"""One declaration per option: a config key's help and type (config.py) and a run option's default
and help (options.py) reach `rswa train`'s flags, the learner's ROS parameters, experiment specs, the
launcher, the intake and the Trainer from there. A source scan fails on a default or a help text of
a run option written anywhere else."""

from __future__ import annotations

import argparse
import ast
import inspect

import pytest
from helpers import ROOT

from rswa_core.config import config_field, config_help
from rswa_core.options import RUN_OPTIONS


def train_parser() -> argparse.ArgumentParser:
    from rswa_tools.cli.train import add_parser

    return add_parser(argparse.ArgumentParser().add_subparsers())


def test_the_config_flags_of_rswa_train_carry_the_config_keys_help_and_type():
    from rswa_tools.cli.train import FLAG_KEYS

    actions = {a.dest: a for a in train_parser()._actions}
    for flag, (key, _) in FLAG_KEYS.items():
        action = actions[flag]
        assert action.help == f"{config_help(key)} (config key {key})", flag
        typ = config_field(key)[1]
        if typ in (int, float):
            assert action.type is typ, flag
        assert action.default is None, f"--{flag}: a config flag has no default of its own (the config's rules)"


def test_the_run_option_flags_and_learner_parameters_are_made_from_the_declaration():
    from rswa_learner.learner_node import PARAMETERS

    actions = {a.dest: a for a in train_parser()._actions}
    for name in ("checkpoint_every", "save_replay"):
        option = RUN_OPTIONS[name]
        assert actions[name].default == option.default and actions[name].help.startswith(option.help), name
    for name in ("checkpoint_every", "save_replay", "heartbeat_timeout"):
        assert PARAMETERS[name] == RUN_OPTIONS[name].parameter(), name
    for key in ("precision", "device"):  # config keys the learner may also take as parameters
        assert PARAMETERS[key][1].startswith(config_help(key)), key


def test_every_default_of_a_run_option_is_the_declared_one():
    from rswa_core.run.trainer import Trainer
    from rswa_learner.intake import Intake
    from rswa_runner.experiment import ExperimentSpec
    from rswa_runner.distributed import train

    every = RUN_OPTIONS["checkpoint_every"].default
    assert inspect.signature(Trainer.__init__).parameters["checkpoint_every"].default == every
    assert inspect.signature(train).parameters["checkpoint_every"].default == every
    assert ExperimentSpec.__dataclass_fields__["checkpoint_every"].default == every
    assert Intake.__dataclass_fields__["heartbeat_timeout"].default == RUN_OPTIONS["heartbeat_timeout"].default


def hand_written(tree: ast.AST) -> list[str]:
    """Places that bind a literal to a run option's name: a parameter default, a dataclass field, a
    PARAMETERS entry, a .get(name, literal) fallback, or an add_argument(--name) of its own (the flag
    is options.add_option_flag's)."""
    found = []
    flags = {f"--{n.replace('_', '-')}": n for n in RUN_OPTIONS}
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            args = node.args.args + node.args.kwonlyargs
            defaults = [None] * (len(node.args.args) - len(node.args.defaults)) + node.args.defaults \
                + node.args.kw_defaults
            found += [f"{node.name}({a.arg}=...)" for a, d in zip(args, defaults)  # None: "not given"
                      if a.arg in RUN_OPTIONS and isinstance(d, ast.Constant) and d.value is not None]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if node.target.id in RUN_OPTIONS and isinstance(node.value, ast.Constant):
                found.append(f"field {node.target.id}")
        elif isinstance(node, ast.Dict):
            for k, v in zip(node.keys, node.values):
                if isinstance(k, ast.Constant) and k.value in RUN_OPTIONS and isinstance(v, (ast.Tuple, ast.Constant)):
                    found.append(f"entry {k.value!r}")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.args:
            first = node.args[0]
            if not isinstance(first, ast.Constant):
                continue
            if node.func.attr == "get" and first.value in RUN_OPTIONS and len(node.args) > 1 \
                    and isinstance(node.args[1], ast.Constant):
                found.append(f".get({first.value!r}, literal)")
            if node.func.attr == "add_argument" and first.value in flags:
                found.append(f"add_argument({first.value})")
    return found


def test_no_run_option_is_declared_by_hand_outside_options_py():
    written = {}
    for path in sorted((ROOT / "src").rglob("*.py")):
        if path.name == "options.py":
            continue
        found = hand_written(ast.parse(path.read_text(), str(path)))
        if found:
            written[str(path.relative_to(ROOT))] = found
    assert not written, f"run options declared by hand (use rswa_core.options): {written}"


@pytest.mark.parametrize("source", [
    "def train(checkpoint_every: int = 5000): ...",
    "class Spec:\n    checkpoint_every: int = 5000",
    "PARAMETERS = {'save_replay': (False, 'keep the buffer')}",
    "every = data.get('checkpoint_every', 5000)",
    "p.add_argument('--checkpoint-every', type=int, default=5000)",
    "p.add_argument('--checkpoint-every', type=int, default=option.default, help=option.help)",
])
def test_the_scan_finds_each_way_of_writing_one_by_hand(source):
    assert hand_written(ast.parse(source))


def test_the_reference_page_is_made_from_the_declarations():
    """docs/reference.md is reference_markdown()'s output; a key added, or a help changed, without
    making the page again fails here."""
    from rswa_tools.reference_doc import reference_markdown

    page = (ROOT / "docs" / "reference.md").read_text()
    assert page == reference_markdown(), "stale: python -m rswa_tools.reference_doc > docs/reference.md"
    for dotted in ("ensemble.k", "ppo.rollout_steps", "stop_at_return", *RUN_OPTIONS):
        assert f"| `{dotted}` |" in page, dotted
    assert config_help("ensemble.k").split(" (")[0] in page
