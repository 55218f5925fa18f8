"""A non-editable install (what `pip install sb3-pip` gives) imports both packages and installs no top-level `envs`."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.xdist_group("in_tree_build")  # pip builds the repository in its own folder: one build at a time
def test_non_editable_install(tmp_path):
    target = tmp_path / "site"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-build-isolation",
            "--target",
            str(target),
            str(REPO),
        ],
        check=True,
        cwd=tmp_path,
    )
    installed = {p.name for p in target.iterdir()}
    assert {"sb3_pip", "sparse_envs"} <= installed
    assert "envs" not in installed
    assert (target / "sb3_pip" / "py.typed").exists()
    code = (
        "import sb3_pip, sparse_envs, gymnasium as gym;"
        "print(sb3_pip.__file__); print(sparse_envs.__file__); print(sb3_pip.__version__);"
        "gym.make('SparsePendulum-v0'); gym.make('ContinuousGridWorld-v0')"
    )
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True, cwd=tmp_path, env=env)
    sb3_pip_file, sparse_envs_file, version = out.stdout.split()
    assert sb3_pip_file.startswith(str(target)) and sparse_envs_file.startswith(str(target))
    assert version == (REPO / "sb3_pip" / "version.txt").read_text().strip()
