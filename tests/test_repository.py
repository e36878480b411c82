"""The product speaks of the software: code, tests, docs, configs and the workflow cite the
paper (by section or equation) or ``docs/...``, never a work item of the project's tracker by
number, a copy of those items, or a notes file that lies outside the repository.

``DEVELOPERS.md`` (the developers' guide, which speaks of the process) is not checked. The
patterns are assembled from pieces so that this file does not match them itself.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKED = ("rich_ocp", "tests", "docs", "configs", "workflow", "benchmarks", "examples", "profiles",
           "Snakefile", "README.md", "pyproject.toml", ".ci")
SKIPPED_DIRS = {"__pycache__", ".venv", ".git", ".snakemake", ".pytest_cache"}

_ISSUE, _TRACKED, _NOTES = "iss" + "ue", "tick" + "et", "NOT" + "ES"
FORBIDDEN = {
    "a tracker number": re.compile(rf"\b(?:{_ISSUE}|{_TRACKED})s?\s*(?:no\.?\s*)?#?\s*\d+", re.IGNORECASE),
    "the tracker's copies": re.compile(rf"docs/{_ISSUE}s\b", re.IGNORECASE),
    "a session's work item": re.compile(r"\bfiled by a sess" + "ion", re.IGNORECASE),
    "the notes file outside the repository": re.compile(rf"\b{_NOTES}\.md\b"),
}


def checked_files(root: Path = ROOT) -> list[Path]:
    out = []
    for name in CHECKED:
        p = root / name
        if p.is_file():
            out.append(p)
        elif p.is_dir():
            out += [f for f in sorted(p.rglob("*"))
                    if f.is_file() and not SKIPPED_DIRS & set(f.relative_to(root).parts)]
    return out


def offences(files: list[Path], root: Path = ROOT) -> list[str]:
    found = []
    for f in files:
        try:
            text = f.read_text(encoding="utf-8")
        except UnicodeDecodeError:          # binary (figures, archives): no prose
            continue
        for n, line in enumerate(text.splitlines(), 1):
            for what, pattern in FORBIDDEN.items():
                if pattern.search(line):
                    found.append(f"{f.relative_to(root)}:{n}: {what}: {line.strip()[:120]}")
    return found


def test_no_tracker_numbers_or_outside_notes_in_the_product():
    files = checked_files()
    assert len(files) > 100 and ROOT / "README.md" in files and Path(__file__).resolve() in files
    found = offences(files)
    assert not found, "cite the paper or docs/... instead:\n" + "\n".join(found)


def test_the_tracker_copies_are_gone():
    assert not (ROOT / "docs" / f"{_ISSUE}s").exists()


def test_the_patterns_find_what_they_forbid(tmp_path):
    (tmp_path / "docs").mkdir()
    bad = [f"# the tip error ({_ISSUE} 4)", f"see {_ISSUE.capitalize()} #12", f"({_TRACKED} 7, parts 1-2)",
           f"read docs/{_ISSUE}s/3-grasp.md", f"{_NOTES}.md fixes it", f"# {_ISSUE} 2: filed by a sess" + "ion"]
    good = ["an issue of the solver", "the 4 issues below", "t" + _ISSUE + " 3", "docs/conventions.md, Sec. III-B",
            "notes.md is a user file"]
    (tmp_path / "docs" / "bad.md").write_text("\n".join(bad) + "\n")
    (tmp_path / "docs" / "good.md").write_text("\n".join(good) + "\n")
    (tmp_path / "DEVELOPERS.md").write_text(f"{_NOTES}.md and {_ISSUE} 3\n")
    files = checked_files(tmp_path)
    assert sorted(f.name for f in files) == ["bad.md", "good.md"]
    found = offences(files, tmp_path)
    assert [int(s.split(":")[1]) for s in found] == [1, 2, 3, 4, 5, 6, 6], found
