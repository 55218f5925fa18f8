"""The documentation site builds with warnings as errors (autodoc of every documented module included)."""

from __future__ import annotations

import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parent.parent / "docs"
VERSION_FILE = DOCS.parent / "sb3_pip" / "version.txt"


@pytest.mark.slow
def test_docs_build_without_warnings(tmp_path: Path) -> None:
    out = tmp_path / "html"
    # The README's build command, into a temporary folder: python -m sphinx -W --keep-going -b html docs <out>
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html", str(DOCS), str(out)]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    assert result.returncode == 0, f"Sphinx failed ({result.returncode}):\n{result.stdout[-5000:]}\n{result.stderr[-5000:]}"
    pages = ("index.html", "modules/pip.html", "modules/cacla.html", "api/common.html", "guide/environments.html")
    for page in (*pages, "changelog.html"):
        assert (out / page).is_file(), f"{page} was not built"
    pip_page = (out / "modules/pip.html").read_text(encoding="utf-8")
    # autodoc rendered the parameter lists of the algorithm and of its policy
    assert 'id="sb3_pip.PIP"' in pip_page and 'id="sb3_pip.PIPPolicy"' in pip_page
    assert "dynamics_model" in pip_page and "planner_kwargs" in pip_page
    api_page = (out / "api/common.html").read_text(encoding="utf-8")
    for name in (
        "planners.pso.PSOPlanner",
        "planners.cem.CEMPlanner",
        "planners.mppi.MPPIPlanner",
        "dynamics.LearnedDynamics",
        "dynamics.PerfectDynamics",
        "features.RBFFeaturesExtractor",
        "value_critic.ValueCritic",
    ):
        assert f'id="sb3_pip.common.{name}"' in api_page, f"sb3_pip.common.{name} is missing from the API page"


def test_the_package_the_docs_and_the_changelog_agree_on_the_version() -> None:
    import sb3_pip

    version = VERSION_FILE.read_text(encoding="utf-8").strip()
    assert sb3_pip.__version__ == version
    assert runpy.run_path(str(DOCS / "conf.py"))["release"] == version
    releases = re.findall(r"^## Release (\S+)", (DOCS / "changelog.md").read_text(encoding="utf-8"), flags=re.MULTILINE)
    assert releases and releases[0] == version, f"the changelog's newest release is {releases[:1]}, the package's {version}"
