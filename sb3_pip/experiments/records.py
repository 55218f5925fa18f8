"""
Run records: the JSON file of a finished run (its settings, evaluation curve and training episodes) and
:class:`RunResult`, the same as arrays for statistics and figures.

A record holds the run's settings (:meth:`~sb3_pip.experiments.specs.RunSpec.identity`: ``algo``, ``env``, ``seed``,
``episodes`` ...), ``evals`` (one dict per evaluation: ``episode``, ``timesteps``, ``success_rate``, ``mean_return``),
``train_returns``, ``train_lengths`` and ``train_successes`` (one per training episode; records written before the
latter two existed lack them) and ``wall_clock_s``. A run budgeted in environment steps has ``steps`` and
``eval_every_steps`` in its settings, and each of its evaluations also has ``step`` (its point in the budget),
``std_return`` and ``returns`` (the return of each evaluation episode).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pip.utils.files import write_atomically


def write_json(path: Path, data: Any) -> None:
    """
    Write ``data`` as JSON, whole or not at all (:func:`~sb3_pip.utils.files.write_atomically`).

    :param path: the file
    :param data: JSON-serializable data
    """
    text = json.dumps(data, indent=1) + "\n"
    write_atomically(path, lambda file: file.write(text), what="the record", mode="w")


def load_record(path: Path) -> dict[str, Any] | None:
    """
    The record in ``path``, or ``None`` if there is none (or it cannot be read).

    :param path: a run's result file
    """
    if not path.is_file():
        return None
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return None


@dataclass
class RunResult:
    """
    A finished run's curves.

    :param algo: the experiment's name of its algorithm configuration
    :param env_id: its environment
    :param seed: its seed
    :param wall_clock_s: its training time
    :param train_returns: return of every training episode
    :param train_successes: ``is_success`` at the end of every training episode (``None`` if not recorded)
    :param eval_episodes: training episodes before each evaluation
    :param eval_returns: mean return of each evaluation
    :param eval_successes: success rate of each evaluation (``None`` if not recorded)
    :param record: the record it was read from
    :param eval_steps: environment steps before each evaluation (``None`` for a run budgeted in episodes)
    """

    algo: str
    env_id: str
    seed: int
    wall_clock_s: float
    train_returns: np.ndarray
    train_successes: np.ndarray | None
    eval_episodes: np.ndarray
    eval_returns: np.ndarray
    eval_successes: np.ndarray | None
    record: dict[str, Any]
    eval_steps: np.ndarray | None = None

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> RunResult:
        """
        The curves of a record.

        :param record: a run's record
        """
        successes = record.get("train_successes")
        evals = record["evals"]
        rates = [e["success_rate"] for e in evals]
        return cls(
            algo=record["algo"],
            env_id=record["env"],
            seed=record["seed"],
            wall_clock_s=record["wall_clock_s"],
            train_returns=np.asarray(record["train_returns"], dtype=float),
            train_successes=None if successes is None or None in successes else np.asarray(successes, dtype=bool),
            eval_episodes=np.asarray([e["episode"] for e in evals], dtype=int),
            eval_returns=np.asarray([e["mean_return"] for e in evals], dtype=float),
            eval_successes=None if None in rates else np.asarray(rates, dtype=float),
            record=record,
            eval_steps=np.asarray([e["step"] for e in evals], dtype=int) if "steps" in record else None,
        )

    def training_curve(self, window: int) -> tuple[np.ndarray, np.ndarray]:
        """
        The training return against the episode (1, 2, ...), smoothed by a trailing moving average.

        :param window: the moving average's window (:func:`~sb3_pip.experiments.stats.moving_average`)
        """
        from sb3_pip.experiments.stats import moving_average

        return np.arange(1, len(self.train_returns) + 1), moving_average(self.train_returns, window)

    def eval_curve(self, metric: str, against: str = "episodes") -> tuple[np.ndarray, np.ndarray]:
        """
        An evaluation metric against the training episodes (or environment steps) before each evaluation.

        :param metric: ``"return"`` (the mean return) or ``"success"`` (the success rate; empty if not recorded)
        :param against: ``"episodes"``, or ``"steps"`` (a run budgeted in steps only)
        """
        values = {"return": self.eval_returns, "success": self.eval_successes}[metric]
        if against == "steps" and self.eval_steps is None:
            raise ValueError(f"{self.algo} {self.env_id} seed {self.seed} was budgeted in episodes: no step counts")
        x = {"episodes": self.eval_episodes, "steps": self.eval_steps}[against]
        return x, np.zeros(0) if values is None else values


def load_results(paths: Iterable[Path]) -> list[RunResult]:
    """
    The curves of every readable record among ``paths``.

    :param paths: result files
    """
    records = (load_record(path) for path in paths)
    return [RunResult.from_record(record) for record in records if record is not None]


def group(results: Iterable[RunResult], env_id: str, algos: Iterable[str]) -> dict[str, list[RunResult]]:
    """
    The results of one environment by algorithm, in the order of ``algos`` (seeds in order; algorithms without results
    left out).

    :param results: finished runs
    :param env_id: the environment
    :param algos: the algorithms' names
    """
    results = list(results)
    groups = {
        algo: sorted((r for r in results if r.env_id == env_id and r.algo == algo), key=lambda r: r.seed) for algo in algos
    }
    return {algo: runs for algo, runs in groups.items() if runs}
