"""The docs: the README names exactly the CI's commands, and the docs speak of the product."""

from __future__ import annotations

import re
from pathlib import Path

from helpers import ROOT

# How a number came about (a work period, a CI run, a lent machine) is not a fact about the product.
NARRATION = re.compile(r"sessions? [0-9]|this session|this VM|lent to|CI ran|device tool|not drawn", re.I)


def test_readme_names_exactly_the_ci_commands():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    ci_commands = [ln.strip() for ln in ci.splitlines()
                   if ln.strip() and not ln.strip().startswith(("#", "set ", "cd "))]
    assert ci_commands == ["make test"], ci_commands
    quick_start = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"^\s*(make \w+)\s*$", quick_start, re.M)
    assert commands == ["make run", "make test"], commands


def test_the_docs_speak_of_the_product():
    files = [ROOT / "README.md", *(ROOT / "docs").rglob("*.md"), *(ROOT / "src").rglob("*.py"),
             *(ROOT / "src").rglob("*.yaml"), *(ROOT / "tests").rglob("*.py")]
    this = Path(__file__).resolve()
    hits = [f"{path.relative_to(ROOT)}:{number}: {line.strip()}" for path in files if path.resolve() != this
            for number, line in enumerate(path.read_text().splitlines(), 1) if NARRATION.search(line)]
    assert not hits, "\n".join(hits)
