"""The repository speaks of the product: no tracked file refers to the work sessions or
the issue numbers that produced it (history lives in git)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: "session 12", "Sessions 4-19" (a process's or meshcat's session has no number after it)
SESSION = re.compile(r"\bsessions? \d", re.IGNORECASE)
#: "(issue 8)", "issue #12": an issue number means nothing to a user
ISSUE = re.compile(r"\bissues?[ -]#?\d", re.IGNORECASE)


def tracked_text_files() -> list[Path]:
    """Files git tracks (and has staged) in the checkout, without binary ones."""
    try:
        out = subprocess.run(
            ["git", "ls-files", "-z", "--cached"], cwd=ROOT, capture_output=True, check=True
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    files = []
    for name in out.decode().split("\0"):
        path = ROOT / name
        if name and path.is_file() and b"\0" not in path.read_bytes()[:8192]:
            files.append(path)
    return files


def hits(pattern: re.Pattern, files: list[Path]) -> list[str]:
    """``path:line: text`` of every line of ``files`` that matches ``pattern``."""
    out = []
    for path in files:
        for k, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            if pattern.search(line):
                out.append(f"{path.relative_to(ROOT)}:{k}: {line.strip()[:120]}")
    return out


def test_no_file_speaks_of_work_sessions():
    found = hits(SESSION, [p for p in tracked_text_files() if p != Path(__file__).resolve()])
    assert not found, "\n".join(found)


def test_no_file_cites_an_issue_number():
    found = hits(ISSUE, [p for p in tracked_text_files() if p != Path(__file__).resolve()])
    assert not found, "\n".join(found)


def test_the_patterns_catch_what_they_are_for():
    assert SESSION.search("measured in session 17") and SESSION.search("Sessions 4-19")
    assert not SESSION.search("a meshcat session opens") and not SESSION.search("session_id")
    assert ISSUE.search("(issue 8)") and ISSUE.search("see issue #12") and ISSUE.search("issue-8")
    assert not ISSUE.search("known issues of MUMPS")
