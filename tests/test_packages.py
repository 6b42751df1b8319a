"""The package boundaries: every import of another rswa package or of a pip library is declared
(package.xml's rosdep key, setup.py's pinned requirement), the packages import each other without a
cycle, and the core imports no ROS. Imports inside functions count too, so a cycle cannot hide in
one. rosdep itself resolves and checks every key, offline, against a local sources list."""

from __future__ import annotations

import ast
import functools
import importlib.metadata
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest
import yaml
from helpers import ROOT

SRC = ROOT / "src"
PYTHON_PACKAGES = sorted(setup.parent.name for setup in SRC.glob("*/setup.py"))  # as scripts/bootstrap.sh finds them
ROS_MODULES = {"rclpy", "rswa_msgs", "builtin_interfaces", "rcl_interfaces", "ament_index_python", "std_msgs",
               "lifecycle_msgs", "sensor_msgs", "std_srvs", "trajectory_msgs", "rosgraph_msgs"}
# exec keys that are ROS packages (rosdistro's distribution)
ROS_KEYS = ROS_MODULES | {"rosidl_default_runtime", "launch", "launch_ros"}
RSWA_KEYS = ROOT / "rosdep" / "rswa.yaml"
# rosdistro's rosdep keys (base.yaml and python.yaml at the commit its header names), each with the
# pip packages of its pip rule, if it has one.
ROSDISTRO_KEYS = ROOT / "tests" / "fixtures" / "rosdistro-keys.txt"
# The rosdistro keys that rswa uses, by the pip distribution each stands for (an apt key's by its name).
UPSTREAM_KEYS = {"python3-numpy": "numpy", "python3-yaml": "PyYAML", "python3-matplotlib": "matplotlib",
                 "python3-pandas": "pandas", "python3-rich": "rich", "python3-gymnasium-pip": "gymnasium",
                 "python3-mujoco-pip": "mujoco", "python3-tensorboard-pip": "tensorboard"}
# rswa's own keys for a library that a rosdistro key installs too, and why that key would not do.
OWN_KEY_REASONS = {"torch": "python3-pytorch-pip installs torchvision too, from pip's default (CUDA) index"}
# Libraries a package needs without naming them in an import: gymnasium's MuJoCo envs need mujoco,
# torch.utils.tensorboard needs tensorboard, rliable's arch breaks on pandas 3 (requirements.txt).
INDIRECT = {"rswa_core": {"mujoco", "tensorboard"}, "rswa_analysis": {"pandas"}}

ROSDEP = os.path.join(os.path.dirname(sys.executable), "rosdep")
# Scripts a package ships to run in another interpreter: the peers' venv of `rswa bench peers`, which
# holds neither rswa nor its pins. Their imports are that venv's, not the package's.
OTHER_INTERPRETERS = {"rswa_bench/rswa_bench/peer_run.py"}

def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


@functools.cache
def rosdistro_keys() -> dict[str, list[str]]:
    """rosdistro's keys -> the pip packages of each key's pip rule ([] for none)."""
    lines = [line for line in ROSDISTRO_KEYS.read_text().splitlines() if line and not line.startswith("#")]
    return {key: pips.split() for key, _, pips in (line.partition("\t") for line in lines)}


def test_rswa_defines_no_key_of_rosdistros_and_uses_rosdistros_where_it_has_one():
    """rosdep/rswa.yaml against rosdistro's every key: none of its keys is one of rosdistro's, and
    none installs a library a rosdistro key installs, but where the reason is written down; each
    rosdistro key rswa uses exists there, with the pip package it stands for."""
    upstream = rosdistro_keys()
    assert len(upstream) > 2000, "the whole key list, not a sample"
    ours = yaml.safe_load(RSWA_KEYS.read_text())
    assert not ours.keys() & upstream.keys(), f"rosdep/rswa.yaml redefines {sorted(ours.keys() & upstream.keys())}"
    provided = {canonical(pip) for pips in upstream.values() for pip in pips}
    for key, rules in ours.items():
        dist = canonical(rules["debian"]["pip"]["packages"][0])
        assert dist not in provided or dist in OWN_KEY_REASONS, f"{key}: rosdistro has a key for {dist}"
    for key, dist in UPSTREAM_KEYS.items():
        assert key in upstream, f"{key} is no rosdistro key"
        assert not upstream[key] or canonical(dist) in map(canonical, upstream[key]), (key, upstream[key])
    assert "python3-pytorch-pip" in upstream and "torchvision" in upstream["python3-pytorch-pip"]


def pip_keys() -> dict[str, str]:
    """rosdep key -> the pip distribution it installs: rswa's own keys and rosdistro's."""
    ours = {key: rules["debian"]["pip"]["packages"][0] for key, rules in yaml.safe_load(RSWA_KEYS.read_text()).items()}
    assert not ours.keys() & UPSTREAM_KEYS.keys(), "rosdep/rswa.yaml redefines a rosdistro key"
    return {key: canonical(dist) for key, dist in {**ours, **UPSTREAM_KEYS}.items()}


def constraint_versions() -> dict[str, str]:
    pins = (line.split("==") for line in (ROOT / "constraints.txt").read_text().splitlines() if "==" in line)
    return {canonical(name): version for name, version in pins}


@functools.cache
def module_distributions() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


def distribution_of(module: str) -> str:
    """The pip distribution that provides a top-level module (mujoco, not mujoco-studio, for `mujoco`)."""
    candidates = module_distributions()[module]
    return canonical(next((d for d in candidates if canonical(d) == canonical(module)), candidates[0]))


def imported_top_modules(package: str) -> dict[str, set[str]]:
    """top-level module -> the files of `package` that import it (anywhere in the file)."""
    found: dict[str, set[str]] = {}
    for path in (SRC / package / package).rglob("*.py"):
        if str(path.relative_to(SRC)) in OTHER_INTERPRETERS:
            continue
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split(".")[0], set()).add(str(path.relative_to(SRC)))
    return found


def declared(package: str) -> tuple[set[str], dict[str, str | None]]:
    """(exec_depend of package.xml, install_requires of setup.py: canonical name -> pinned version)."""
    xml = ET.parse(SRC / package / "package.xml").getroot()
    exec_deps = {e.text for e in xml.findall("exec_depend")}
    setup = (SRC / package / "setup.py").read_text()
    entries = re.findall(r'"([^"]+)"', re.search(r"install_requires=\[(.*?)\]", setup, re.S).group(1))
    requires = {}
    for entry in entries:
        name, _, version = entry.partition("==")
        requires[name if name.startswith("rswa_") else canonical(name)] = version or None
    return exec_deps, requires


def test_a_script_for_another_interpreter_imports_no_rswa_module():
    for script in OTHER_INTERPRETERS:
        tree = ast.parse((SRC / script).read_text())
        modules = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        modules |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not {m for m in modules if m.split(".")[0].startswith("rswa") or m.split(".")[0] == "rclpy"}, script


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_every_rswa_import_is_declared(package):
    exec_deps, requires = declared(package)
    imports = imported_top_modules(package)
    used = {m for m in imports if m.startswith("rswa_") and m != package}
    assert used <= exec_deps, f"{package} imports undeclared {sorted(used - exec_deps)} in package.xml: " \
                              f"{ {m: sorted(imports[m]) for m in used - exec_deps} }"
    python_deps = {m for m in used if m != "rswa_msgs"}  # rswa_msgs is a ROS interface package, not pip
    assert python_deps <= requires.keys(), f"{package} setup.py misses {sorted(python_deps - requires.keys())}"
    ros = {m for m in imports if m in ROS_MODULES}
    assert ros <= exec_deps | {"ament_index_python"}, f"{package} imports undeclared ROS packages {ros - exec_deps}"


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_every_pip_library_is_declared_with_its_rosdep_key_and_tested_version(package):
    """A library imported anywhere in the package (or needed by one, INDIRECT) has a rosdep key in
    package.xml and a requirement in setup.py pinned at constraints.txt's version; package.xml
    names no key that neither rswa's rosdep file nor rosdistro defines."""
    exec_deps, requires = declared(package)
    keys, versions = pip_keys(), constraint_versions()
    imports = imported_top_modules(package)
    libraries = {m for m in imports if m not in sys.stdlib_module_names and m not in ROS_MODULES
                 and not m.startswith("rswa_")}
    needed = {distribution_of(m) for m in libraries} | INDIRECT.get(package, set())
    by_key = {keys[k] for k in exec_deps if k in keys}
    assert needed <= by_key, f"{package}: no rosdep key in package.xml for {sorted(needed - by_key)}"
    assert needed <= requires.keys(), f"{package}: setup.py misses {sorted(needed - requires.keys())}"
    unknown = exec_deps - keys.keys() - ROS_KEYS - set(PYTHON_PACKAGES)
    assert not unknown, f"{package}: package.xml keys that no rosdep source defines: {sorted(unknown)}"
    pinned = {name: version for name, version in requires.items() if not name.startswith("rswa_")}
    wrong = {name: (version, versions.get(name)) for name, version in pinned.items()
             if name != "setuptools" and version != versions.get(name)}
    assert not wrong, f"{package}: setup.py pins differ from constraints.txt (pinned, tested): {wrong}"


def offline_rosdep(sources: list[str], home) -> dict:
    """rosdep offline, updated once: a sources list of local files, and an index naming Kilted with no
    released packages (the ROS keys are skipped: resolving them needs rosdistro's distribution file).
    Returns the environment to run it in."""
    (home / "sources.list.d").mkdir(exist_ok=True)
    (home / "sources.list.d" / "50-rswa.list").write_text("".join(f"yaml file://{s}\n" for s in sources))
    (home / "distribution.yaml").write_text(yaml.safe_dump(
        {"type": "distribution", "version": 2, "release_platforms": {"debian": ["bookworm"]}, "repositories": {}}))
    (home / "index.yaml").write_text(yaml.safe_dump({"type": "index", "version": 4, "distributions": {"kilted": {
        "distribution": [f"file://{home}/distribution.yaml"], "distribution_status": "active",
        "distribution_type": "ros2", "python_version": 3}}}))
    env = {**os.environ, "ROSDEP_SOURCE_PATH": str(home / "sources.list.d"), "ROS_HOME": str(home / "ros"),
           "ROSDISTRO_INDEX_URL": f"file://{home}/index.yaml", "ROS_DISTRO": "kilted", "ROS_PYTHON_VERSION": "3",
           "PATH": f"{os.path.dirname(sys.executable)}:{os.environ['PATH']}"}  # its pip: this venv's
    subprocess.run([ROSDEP, "update"], env=env, check=True, capture_output=True, timeout=120)
    return env


def rosdep(args: list[str], env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([ROSDEP, *args, "--os", "debian:bookworm"], env=env, capture_output=True, text=True,
                          timeout=120)


def test_rosdep_resolves_and_finds_installed_every_key(tmp_path):
    """`rosdep check --from-paths src --ignore-src` passes with rosdep/rswa.yaml and rosdistro's keys
    (here stood in for by pip rules: offline, rosdistro's files are out of reach, and this venv is
    where the libraries are). A key of no source, added to a copy of a package, fails the same check."""
    upstream = tmp_path / "rosdistro-python-subset.yaml"
    upstream.write_text(yaml.safe_dump({key: {"debian": {"pip": {"packages": [dist]}}}
                                        for key, dist in UPSTREAM_KEYS.items()}))
    sources = [str(RSWA_KEYS), str(upstream)]
    skip = ["--skip-keys", " ".join(sorted(ROS_KEYS))]
    check = ["check", "--from-paths", str(SRC), "--ignore-src", "--dependency-types", "exec", *skip]
    env = offline_rosdep(sources, tmp_path)
    done = rosdep(check, env)
    assert done.returncode == 0 and "All system dependencies have been satisfied" in done.stdout, \
        done.stdout + done.stderr
    bad = tmp_path / "src" / "rswa_bad"
    bad.mkdir(parents=True)
    xml = (SRC / "rswa_core" / "package.xml").read_text().replace("<name>rswa_core</name>", "<name>rswa_bad</name>")
    (bad / "package.xml").write_text(xml.replace("<exec_depend>python3-numpy</exec_depend>",
                                                 "<exec_depend>python3-numpy</exec_depend>"
                                                 "<exec_depend>python3-no-such-library-pip</exec_depend>"))
    refused = rosdep([*check[:2], str(bad), *check[3:]], env)
    assert refused.returncode != 0 and "python3-no-such-library-pip" in refused.stdout + refused.stderr


def assert_acyclic(graph: dict[str, set[str]]) -> None:
    done, visiting = set(), []

    def visit(p):
        assert p not in visiting, f"import cycle: {' -> '.join(visiting[visiting.index(p):] + [p])}"
        if p in done:
            return
        visiting.append(p)
        for q in sorted(graph[p]):
            visit(q)
        visiting.pop()
        done.add(p)

    for p in graph:
        visit(p)


def module_graph(package: str) -> dict[str, set[str]]:
    """module -> the modules of the same package it imports (relative or absolute, anywhere in the file)."""
    root = SRC / package / package
    modules = {".".join(p.relative_to(root).with_suffix("").parts): p for p in root.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        here = name.split(".")[:-1]
        edges = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                base = here[:len(here) - node.level + 1] if node.level else None
                target = (node.module or "").split(".") if node.level else (node.module or "").split(".")
                if node.level:
                    parts = [*base, *filter(None, target)]
                elif target[0] == package:
                    parts = target[1:]
                else:
                    continue
                for candidate in [".".join(parts), *(".".join([*parts, a.name]) for a in node.names)]:
                    if candidate in modules and candidate != name:
                        edges.add(candidate)
        graph[name] = edges
    return graph


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_no_module_circle_inside_a_package(package):
    assert_acyclic(module_graph(package))


def test_the_package_graph_has_no_cycle():
    graph = {p: {m for m in imported_top_modules(p) if m in PYTHON_PACKAGES and m != p} for p in PYTHON_PACKAGES}
    assert_acyclic(graph)
    # The layering the docs draw (docs/architecture.md).
    assert graph["rswa_core"] == set()
    assert graph["rswa_ros"] == {"rswa_core"}
    assert "rswa_tools" not in set().union(*(graph[p] for p in PYTHON_PACKAGES if p != "rswa_tools"))
    assert not graph["rswa_actor"] & {"rswa_learner", "rswa_recorder"}
    assert not graph["rswa_recorder"] & {"rswa_learner", "rswa_actor"}
    assert graph["rswa_sim"] <= {"rswa_ros"}  # a stand-in robot knows nothing of the trainer
    assert graph["rswa_analysis"] == {"rswa_core"}  # reports and plots read run directories, with no ROS
    assert {p for p in PYTHON_PACKAGES if "rswa_runner" in graph[p]} == {"rswa_tools"}  # only the CLI launches


# rswa_core's floors, bottom up (docs/architecture.md): its top-level modules (config, options,
# errors, seeds, cpu, signals, progress), then its sub-packages by role.
CORE_FLOORS = ["", "data", "agents", "acting", "run"]


def core_floor(module: str) -> int:
    return CORE_FLOORS.index(module.split(".")[0]) if "." in module else 0


def test_the_cores_sub_packages_import_only_below_them():
    graph = module_graph("rswa_core")
    assert {m.split(".")[0] for m in graph if "." in m} == set(CORE_FLOORS[1:])  # every sub-package has a floor
    up = sorted(f"{m} imports {n}" for m, deps in graph.items() for n in deps if core_floor(n) > core_floor(m))
    assert not up, up


@pytest.mark.parametrize("package, allowed", [("rswa_core", set()), ("rswa_analysis", {"rswa_core"})])
def test_the_core_and_the_analysis_import_no_ros(package, allowed):
    imports = imported_top_modules(package)
    ros = {m: sorted(files) for m, files in imports.items()
           if m in ROS_MODULES or (m.startswith("rswa_") and m != package and m not in allowed)}
    assert not ros, f"{package} must stay plain Python: {ros}"
