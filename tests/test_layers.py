"""
The shape of the package: the import contracts of ``[tool.importlinter]`` in pyproject.toml (the lab above the
library, ``sb3_pip.utils`` beneath both, no circle of imports), what the library imports from outside, and that the
package never imports the benchmark scripts.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import grimp

ROOT = Path(__file__).resolve().parents[1]
#: The library's packages and what they may import beyond the standard library and sb3_pip.utils.
LIBRARY = ("sb3_pip.pip", "sb3_pip.cacla", "sb3_pip.common")
LIBRARY_DEPENDENCIES = {"stable_baselines3", "torch", "gymnasium", "numpy"}


def lint_imports() -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(Path(sys.executable).with_name("lint-imports")), "--no-cache"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        timeout=300,
    )


def test_the_import_contracts_are_kept():
    result = lint_imports()
    assert result.returncode == 0, result.stdout[-6000:]
    # every contract of pyproject.toml ran (a contract left out of the config would not be counted)
    contracts = ("The lab above the library", "The library imports only", "sb3_pip.utils", "The environments", "No circle")
    for name in contracts:
        assert any(line.startswith(name) and line.endswith("KEPT") for line in result.stdout.splitlines()), name
    assert f"Contracts: {len(contracts)} kept, 0 broken." in result.stdout


def test_the_library_imports_only_sb3_torch_gymnasium_and_numpy():
    graph = grimp.build_graph("sb3_pip", include_external_packages=True)
    outside = {
        imported.split(".")[0]: importer
        for importer in graph.modules
        if importer.startswith(tuple(f"{package}." for package in LIBRARY)) or importer in LIBRARY
        for imported in graph.find_modules_directly_imported_by(importer)
        if not imported.startswith("sb3_pip")
    }
    unexpected = {name: importer for name, importer in outside.items() if name not in sys.stdlib_module_names}
    assert set(unexpected) <= LIBRARY_DEPENDENCIES, unexpected
    assert LIBRARY_DEPENDENCIES <= set(outside)  # the check sees the library's imports


def _imported_names(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def test_the_package_never_imports_the_benchmarks():
    scripts = {path.stem for path in (ROOT / "benchmarks").glob("*.py")}
    assert scripts  # the benchmark scripts are where this test looks for them
    for path in sorted((ROOT / "sb3_pip").rglob("*.py")):
        source = path.read_text(encoding="utf-8")
        tops = {name.split(".")[0] for name in _imported_names(path)}
        assert not tops & ({"benchmarks"} | scripts), f"{path.relative_to(ROOT)} imports {sorted(tops & scripts)}"
        # nor puts the folder on sys.path to import it by another name
        assert not ("sys.path" in source and "benchmarks" in source), path.relative_to(ROOT)
