"""Every repository path that the README and the documentation pages name exists: no page sends a reader to a file
that moved or never was.

Two kinds of mention are checked:

- links and images, ``[text](target)``: a target that is not a URL or an anchor is resolved from the page's own folder,
  as GitHub and Sphinx resolve it;
- repository paths written out, in backticks, commands or prose: a word starting with one of the repository's
  top-level folders (``sb3_pip/``, ``envs/``, ``benchmarks/``, ``docs/``, ``tests/``, ``zoo_configs/``, ``.ci/``),
  resolved from the repository's root.

Paths that git ignores (what a command writes: ``benchmarks/results/``, ``docs/_build/``), a command's ``--out``
folder and placeholders (``<algo>``, ``*``, ``{...}``) are left out. ``docs/data/`` holds benchmark output files, not
pages (Sphinx excludes it too).
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOP_LEVEL = ("sb3_pip", "envs", "benchmarks", "docs", "tests", "zoo_configs", ".ci")

#: a markdown link or image target: ``](target)`` or ``](target "title")``
LINK = re.compile(r"\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
#: a repository path: a top-level folder, a slash, then path characters (placeholders kept, to be recognised)
PATH = re.compile(r"(?<![\w./\-])((?:" + "|".join(re.escape(name) for name in TOP_LEVEL) + r")/[\w.\-/<>*{}\[\]]*)")
PLACEHOLDER = re.compile(r"[<>*{}\[\]]")
#: a command's output folder, written by it: ``--out PATH``
OUTPUT_FLAG = re.compile(r"--out(?:=|\s+)$")


def pages() -> list[Path]:
    docs = ROOT / "docs"
    found = [ROOT / "README.md"]
    for page in sorted(docs.rglob("*.md")):
        relative = page.relative_to(docs).parts
        if relative[0] not in ("data", "_build"):
            found.append(page)
    return found


def clean(path: str) -> str:
    """``path`` without an anchor, a test id (``::name``), a line number (``:12``) or trailing punctuation."""
    path = path.split("#", 1)[0].split("::", 1)[0]
    path = re.sub(r":\d+(-\d+)?$", "", path)
    return path.rstrip(".,;:")


def mentions(text: str, folder: Path) -> list[tuple[str, Path]]:
    """``(as written, resolved path)`` for every repository path that ``text``, a page in ``folder``, names."""
    found: list[tuple[str, Path]] = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.\-]*:", target) or target.startswith(("#", "/")):  # URL, mailto:, anchor
            continue
        target = clean(target)
        if target and not PLACEHOLDER.search(target):
            found.append((target, (folder / target).resolve()))
    for match in PATH.finditer(text):
        if OUTPUT_FLAG.search(text, 0, match.start()):  # what a command is about to write
            continue
        path = clean(match.group(1))
        if not PLACEHOLDER.search(path):
            found.append((path, ROOT / path))
    return found


def ignored_by_git(paths: list[Path]) -> set[Path]:
    """Those of ``paths`` that git ignores (outputs of the commands the pages show)."""
    if not paths or not (ROOT / ".git").exists():
        return set()
    listed = "\n".join(str(path) for path in paths)
    result = subprocess.run(
        ["git", "check-ignore", "--no-index", "--stdin"], input=listed, capture_output=True, text=True, cwd=ROOT
    )
    return {Path(line) for line in result.stdout.splitlines()}


def stale_paths(text: str, folder: Path) -> list[str]:
    """The paths that ``text``, a page in ``folder``, names and that neither exist nor are ignored by git."""
    named = mentions(text, folder)
    missing = [(written, path) for written, path in named if not path.exists()]
    ignored = ignored_by_git([path for _, path in missing])
    return sorted({written for written, path in missing if path not in ignored})


@pytest.mark.parametrize("page", pages(), ids=lambda page: str(page.relative_to(ROOT)))
def test_every_repository_path_a_page_names_exists(page: Path) -> None:
    stale = stale_paths(page.read_text(encoding="utf-8"), page.parent)
    assert not stale, f"{page.relative_to(ROOT)} names paths that do not exist: {', '.join(stale)}"


def test_the_check_finds_a_stale_path_and_passes_placeholders_and_outputs() -> None:
    page = (
        "See `sb3_pip/common/features.py` and [the PIP page](../modules/pip.md#parameters), the configs in "
        "`zoo_configs/<algo>.yml`, the runs in `benchmarks/results/task_suite/`, the test "
        "`tests/test_doc_paths.py::test_every_repository_path_a_page_names_exists`, a missing [link](nowhere.md),\n"
        "![a figure](../images/sample_efficiency.png) and in a command: "
        "`python benchmarks/no_such_benchmark.py --seeds 3 --out docs/data/no_such_run`.\n"
    )
    # as a page of docs/guide/, where the relative links resolve
    assert stale_paths(page, ROOT / "docs" / "guide") == [
        "benchmarks/no_such_benchmark.py",
        "nowhere.md",
        "sb3_pip/common/features.py",
    ]
