"""Checks on the project's own text: CI runs every test, and the code, docs and tests
speak of the project (no tracker numbers, no notes on when or where code was written,
no paths outside the repository)."""
import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: built from pieces so that this file does not match itself
_SELF_TALK = re.compile("|".join([
    "iss" + r"ue[s]? ?#?[0-9]", "this sess" + "ion", "same sess" + "ion", "before this " + "change",
    r"\.\./sha" + "red", r"\bDIG" + r"EST\b", "not available " + "offline", "this shared " + "machine",
    "iss" + "ue.s scope", r"\bthe iss" + r"ue\b"]), re.IGNORECASE)


def _tracked_text_files():
    try:
        names = subprocess.run(["git", "-C", str(ROOT), "ls-files"], capture_output=True,
                               text=True, check=True).stdout.splitlines()
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    for name in names:
        p = ROOT / name
        if p.suffix in (".py", ".md", ".toml", ".j2", ".txt", ".cfg", "") and p.is_file():
            try:
                yield name, p.read_text()
            except UnicodeDecodeError:
                continue


def test_ci_runs_the_readme_test_command_then_the_slow_tests():
    run = (ROOT / ".ci" / "run").read_text().splitlines()
    cmds = [c.strip() for c in run if c.strip() and not c.lstrip().startswith("#")]
    assert "make test" in cmds and "make test-slow" in cmds
    assert cmds.index("make test") < cmds.index("make test-slow")
    assert "make test" in (ROOT / "README.md").read_text()
    make = (ROOT / "Makefile").read_text()
    slow = make.split("\ntest-slow:", 1)[1].split("\n\n", 1)[0]
    assert "-m slow" in slow


def test_the_project_text_speaks_of_the_project():
    hits = [f"{name}:{i}: {line.strip()[:100]}"
            for name, text in _tracked_text_files()
            for i, line in enumerate(text.splitlines(), 1) if _SELF_TALK.search(line)]
    assert not hits, "\n".join(hits)
