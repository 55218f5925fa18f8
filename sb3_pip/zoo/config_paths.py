"""Where the bundled rl-zoo configurations live (``zoo_configs/`` in the repository, ``sb3_pip/zoo/configs/`` installed)."""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

# Algorithms with a bundled configuration: ``<algo>.yml`` with a section per environment (``sb3-pip train --algo ALGO``
# uses it).
BUNDLED_ALGOS = ("pip", "cacla", "td3", "sac")
# Every bundled configuration: the algorithms' and ``pip_paper`` (PIP with the paper's Table I settings; ``pip`` holds
# the settings chosen by benchmarks/sample_efficiency.py). cacla.yml and td3.yml are Table I; sac.yml SB3's defaults.
BUNDLED_CONFIGS = (*BUNDLED_ALGOS, "pip_paper")

# setuptools installs the repository's ``zoo_configs/`` as this package (see ``package-dir`` in pyproject.toml), so the
# same files are found in an editable install (through setuptools' path finder) and in a wheel.
_CONFIG_PACKAGE = "sb3_pip.zoo.configs"


def config_path(algo: str) -> Path:
    """
    The bundled rl-zoo configuration ``algo``: ``"pip"`` (PIP's measured settings, see docs/results.md), ``"pip_paper"``
    (PIP with Table I of Wulur et al., 2021), ``"cacla"`` and ``"td3"`` (Table I), ``"sac"`` (SB3's defaults, gamma 0.95).

    :param algo: one of :data:`BUNDLED_CONFIGS`
    :return: path of the YAML file
    """
    if algo not in BUNDLED_CONFIGS:
        raise ValueError(f"No bundled configuration for {algo!r}: choose one of {BUNDLED_CONFIGS} or pass -conf your.yml.")
    path = Path(str(files(_CONFIG_PACKAGE).joinpath(f"{algo}.yml")))
    if not path.is_file():
        raise FileNotFoundError(f"The bundled configuration {path} is missing: reinstall sb3-pip.")
    return path
