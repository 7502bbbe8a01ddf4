"""The documentation stays inside the repository and names files that exist."""
from __future__ import annotations

import os
import re

from runtime.paths import PROJECT_DIR

ARCH = os.path.join(PROJECT_DIR, "docs", "architecture.md")
# Parts the architecture describes as landing on other branches (marked *landing* there).
LANDING = {"runtime/app.py", "runtime/eval/", "runtime/shell/", "runtime/nav/", "systemd/"}


def read(path):
    with open(path, encoding="utf-8") as fh:
        return fh.read()


def test_readme_points_only_inside_the_repository():
    text = read(os.path.join(PROJECT_DIR, "README.md"))
    assert "shared folder" not in text and "DESIGN.md" not in text
    assert "docs/architecture.md" in text
    for target in re.findall(r"\]\(([^)#]+)\)", text):
        if "://" not in target:
            assert os.path.exists(os.path.join(PROJECT_DIR, target)), target


def test_architecture_covers_the_seam_flow_threads_and_protocol():
    text = read(ARCH)
    for heading in ("## The seam: `Robot`", "## Data flow of one step",
                    "## Processes and threads", "## The wire protocol's place"):
        assert heading in text


def test_architecture_names_files_that_exist_or_are_marked_landing():
    text = read(ARCH)
    named = set(re.findall(r"(?<![\w/])((?:runtime|drivers|firmware|systemd|models|bench)/"
                           r"[\w/]*(?:\.py|\.md|/))", text))
    core = "perception|mapping|planning|memory|nav|introspection"  # short for runtime/...
    named |= {"runtime/" + p for p in re.findall(r"(?<![\w/])((?:%s)/\w+\.py)" % core, text)}
    assert len(named) > 30
    missing = sorted(p for p in named if not os.path.exists(os.path.join(PROJECT_DIR, p))
                     and not any(p.startswith(l) for l in LANDING))
    assert missing == []
    for part in LANDING:
        if not os.path.exists(os.path.join(PROJECT_DIR, part)):
            assert part in text and "*landing*" in text


def test_quick_start_says_which_python_each_path_needs():
    text = read(os.path.join(PROJECT_DIR, "README.md"))
    quick = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    assert "Python 3.8 or newer)" not in quick
    assert "3.10 or newer" in quick and "`pip install -e '.[sim]'`" in quick
    assert "3.8 or newer" in quick and "`pip install -e .`" in quick
