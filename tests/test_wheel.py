"""The package as users install it: the sdist and the wheel built by ``python -m build`` pass ``twine check``, and the
wheel, installed (not editable) into a fresh virtual environment, runs PIP, ``sb3-pip train`` with its bundled
configuration (package data) and ``sb3-pip --help`` from outside the repository.

The fresh environment gets the CPU build of torch first (``TORCH_SPEC``, as the Makefile installs it: a plain torch
requirement would bring a CUDA build of several GB), then the wheel, whose other requirements come from the package
index. The wheel is built from a copy of the files a clone would have (tracked and not ignored), so that nothing
built in the working tree leaks into it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
VERSION = (ROOT / "sb3_pip" / "version.txt").read_text(encoding="utf-8").strip()
TORCH_SPEC = os.environ.get("TORCH_SPEC", "torch==2.13.0")
GRID = "ContinuousGridWorld-v0"

# the four tests share one build and one environment: on one xdist worker (make test-all: --dist loadgroup)
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800), pytest.mark.xdist_group("wheel")]


def run(command: list[str | Path], cwd: Path, timeout: float = 900, **kwargs) -> subprocess.CompletedProcess:
    """``command`` with the repository off the path; its output in the assertion message when it fails."""
    env = {key: value for key, value in os.environ.items() if key not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    result = subprocess.run(
        [str(part) for part in command], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, **kwargs
    )
    assert result.returncode == 0, f"{command} failed ({result.returncode}):\n{result.stdout[-4000:]}\n{result.stderr[-4000:]}"
    return result


def clone_files(target: Path) -> Path:
    """The repository's files as a clone has them (tracked, and new ones not ignored), copied into ``target``."""
    listed = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout.decode()
    for name in filter(None, listed.split("\0")):
        source = ROOT / name
        if source.is_file():  # a file deleted in the working tree is still listed by --cached
            (target / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target / name)
    return target


@pytest.fixture(scope="module")
def dist(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    if not (ROOT / ".git").exists():
        pytest.skip("needs the git repository (the files a clone has)")
    source = clone_files(tmp_path_factory.mktemp("source"))
    out = tmp_path_factory.mktemp("dist")
    run([sys.executable, "-m", "build", "--outdir", out, source], cwd=out)
    (sdist,) = out.glob("*.tar.gz")
    (wheel,) = out.glob("*.whl")
    return {"sdist": sdist, "wheel": wheel}


@pytest.fixture(scope="module")
def venv(dist: dict[str, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh virtual environment with the wheel installed in it (no editable install, no site packages)."""
    path = tmp_path_factory.mktemp("venv") / "venv"
    run([sys.executable, "-m", "venv", path], cwd=path.parent)
    python = path / "bin" / "python"
    run([python, "-m", "pip", "install", "--quiet", TORCH_SPEC], cwd=path.parent)
    run([python, "-m", "pip", "install", "--quiet", dist["wheel"]], cwd=path.parent)
    return path


def test_the_sdist_and_the_wheel_pass_twine_check_and_hold_the_package(dist: dict[str, Path]) -> None:
    run([sys.executable, "-m", "twine", "check", "--strict", dist["sdist"], dist["wheel"]], cwd=dist["wheel"].parent)
    assert dist["wheel"].name.startswith(f"sb3_pip-{VERSION}-") and dist["sdist"].name == f"sb3_pip-{VERSION}.tar.gz"
    with zipfile.ZipFile(dist["wheel"]) as wheel:
        names = set(wheel.namelist())
    configs = {path.name for path in (ROOT / "zoo_configs").glob("*.yml")}
    assert {f"sb3_pip/zoo/configs/{name}" for name in configs} <= names  # the configs travel as package data
    assert {"sb3_pip/version.txt", "sb3_pip/py.typed", "sparse_envs/__init__.py"} <= names
    assert not any(name.startswith(("envs/", "tests/", "benchmarks/", "zoo_configs/", "docs/")) for name in names)
    with tarfile.open(dist["sdist"]) as sdist:
        members = {member.name.split("/", 1)[1] for member in sdist.getmembers() if "/" in member.name}
    assert {"README.md", "pyproject.toml", "sb3_pip/version.txt", "zoo_configs/pip.yml", "envs/__init__.py"} <= members


def test_pip_runs_from_the_installed_wheel(venv: Path, tmp_path: Path) -> None:
    code = (
        "import sb3_pip, sparse_envs\n"
        "from sb3_pip import PIP\n"
        "print(sb3_pip.__file__, sparse_envs.__file__, sb3_pip.__version__)\n"
        "model = PIP('SparsePendulum-v0', learning_starts=16, policy_kwargs=dict(net_arch=[16]), seed=0)\n"
        "model.learn(32)\n"
        "print(model.num_timesteps)\n"
    )
    out = run([venv / "bin" / "python", "-c", code], cwd=tmp_path).stdout.split()
    sb3_pip_file, sparse_envs_file, version, steps = out[-4:]
    assert sb3_pip_file.startswith(str(venv)) and sparse_envs_file.startswith(str(venv))  # not the repository's
    assert version == VERSION and int(steps) >= 32


def test_sb3_pip_train_uses_the_bundled_config_of_the_wheel(venv: Path, tmp_path: Path) -> None:
    code = "from sb3_pip.zoo import config_path; print(config_path('pip'))"
    bundled = Path(run([venv / "bin" / "python", "-c", code], cwd=tmp_path).stdout.strip())
    assert bundled.is_file() and bundled.is_relative_to(venv)
    run([venv / "bin" / "sb3-pip", "train", "--algo", "pip", "--env", GRID, "-n", "100"], cwd=tmp_path)
    run_folder = tmp_path / "logs" / "pip" / f"{GRID}_1"
    assert (run_folder / f"{GRID}.zip").is_file()
    with open(run_folder / GRID / "config.yml", encoding="utf-8") as file:
        used = dict(yaml.load(file, Loader=yaml.UnsafeLoader))  # rl-zoo writes an OrderedDict
    expected = yaml.safe_load(bundled.read_text(encoding="utf-8"))[GRID]
    assert used["buffer_size"] == expected["buffer_size"] and used["policy_kwargs"] == expected["policy_kwargs"]


def test_sb3_pip_help_from_the_installed_wheel(venv: Path, tmp_path: Path) -> None:
    result = run([venv / "bin" / "sb3-pip", "--help"], cwd=tmp_path)
    assert "train" in result.stdout and "reproduce" in result.stdout
    assert VERSION in run([venv / "bin" / "sb3-pip", "--version"], cwd=tmp_path).stdout
