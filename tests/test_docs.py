"""The docs: the README names exactly the CI's commands, and the docs speak of the product."""

from __future__ import annotations

import re

from helpers import ROOT

# How a number came about (a work period, a CI run, a lent machine) is not a fact about the product.
# Written with \s+ so that the phrases also match across a wrapped line, and this file does not match itself.
NARRATION = re.compile(r"sessions?\s+[0-9]|this\s+session|this\s+VM|lent\s+to|CI\s+ran|device\s+tool|not\s+drawn",
                       re.I)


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
    hits = []
    for path in files:
        text = path.read_text()
        hits += [f"{path.relative_to(ROOT)}:{text.count(chr(10), 0, m.start()) + 1}: {m.group(0)!r}"
                 for m in NARRATION.finditer(text)]
    assert not hits, "\n".join(hits)
