"""The package boundaries: every import of another rswa package is declared, the packages import
each other without a cycle, and the core imports no ROS. Imports inside functions count too, so a
cycle cannot hide in one."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET

import pytest
from helpers import ROOT

SRC = ROOT / "src"
PYTHON_PACKAGES = ["rswa_core", "rswa_ros", "rswa_recorder", "rswa_learner", "rswa_actor", "rswa_sim", "rswa_tools"]
ROS_MODULES = {"rclpy", "rswa_msgs", "builtin_interfaces", "rcl_interfaces", "ament_index_python", "std_msgs",
               "lifecycle_msgs", "sensor_msgs", "std_srvs", "trajectory_msgs"}


def imported_top_modules(package: str) -> dict[str, set[str]]:
    """top-level module -> the files of `package` that import it (anywhere in the file)."""
    found: dict[str, set[str]] = {}
    for path in (SRC / package / package).rglob("*.py"):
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


def declared(package: str) -> tuple[set[str], set[str]]:
    """(exec_depend of package.xml, install_requires of setup.py)."""
    xml = ET.parse(SRC / package / "package.xml").getroot()
    exec_deps = {e.text for e in xml.findall("exec_depend")}
    setup = (SRC / package / "setup.py").read_text()
    requires = set(re.findall(r'"(\w+)"', re.search(r"install_requires=\[(.*?)\]", setup, re.S).group(1)))
    return exec_deps, requires


@pytest.mark.parametrize("package", PYTHON_PACKAGES)
def test_every_rswa_import_is_declared(package):
    exec_deps, requires = declared(package)
    imports = imported_top_modules(package)
    used = {m for m in imports if m.startswith("rswa_") and m != package}
    assert used <= exec_deps, f"{package} imports undeclared {sorted(used - exec_deps)} in package.xml: " \
                              f"{ {m: sorted(imports[m]) for m in used - exec_deps} }"
    python_deps = {m for m in used if m != "rswa_msgs"}  # rswa_msgs is a ROS interface package, not pip
    assert python_deps <= requires, f"{package} setup.py misses {sorted(python_deps - requires)}"
    ros = {m for m in imports if m in ROS_MODULES}
    assert ros <= exec_deps | {"ament_index_python"}, f"{package} imports undeclared ROS packages {ros - exec_deps}"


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


def test_the_core_imports_no_ros():
    imports = imported_top_modules("rswa_core")
    ros = {m: sorted(files) for m, files in imports.items() if m in ROS_MODULES or m.startswith("rswa_")}
    assert not ros, f"rswa_core must stay plain Python: {ros}"
