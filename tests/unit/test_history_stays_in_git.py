"""Code and docs say what is; the history (issue numbers, "before issue N") stays in git."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TREES = ("src", "tests", "tools", "bench", "docs", "config")
SUFFIXES = {".py", ".md", ".yaml", ".yml", ".msg", ".srv", ".action", ".txt", ".xml", ".cfg", ".toml", ".json"}
ISSUE = re.compile(r"\bissues? #?\d+\b", re.IGNORECASE)


def files():
    yield REPO / "README.md"
    for tree in TREES:
        for path in sorted((REPO / tree).rglob("*")):
            if path.is_file() and path.suffix in SUFFIXES and "__pycache__" not in path.parts:
                yield path


def test_no_issue_numbers_in_code_tests_or_docs():
    pattern = "iss" + "ue"    # this file's own pattern is not a reference
    found = [f"{p.relative_to(REPO)}:{n}: {line.strip()[:100]}"
             for p in files() if p != Path(__file__).resolve()
             for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1)
             if pattern in line.lower() and ISSUE.search(line)]
    assert found == [], "\n".join(found)
