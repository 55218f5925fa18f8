"""
The ``"zoo"`` trainer: a run as an ``sb3-pip train`` subprocess (rl-zoo's train with the bridge), in the folder of
its result file, and its rl-zoo outputs read back into a record.

The subprocess evaluates with rl-zoo's deterministic ``EvalCallback`` every ``eval_every`` episodes (in steps) on the
environment's evaluation mode (``--eval-env-kwargs``), and its Monitor files record ``is_success``.
"""

from __future__ import annotations

import datetime
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pip.experiments.specs import RunSpec, train_args
from sb3_pip.utils.processes import PARENT_PID_ENV, FolderLock


def command(spec: RunSpec) -> list[str]:
    """The run's command line: ``python -m sb3_pip train ...``."""
    return [sys.executable, "-m", "sb3_pip", "train", *train_args(spec)]


def find_run_dir(folder: Path, algo: str, env_id: str) -> Path | None:
    """rl-zoo's run folder ``<folder>/<algo>/<env>_<n>`` (the latest ``n``), or ``None``."""
    candidates = [p for p in (folder / algo).glob(f"{env_id}_*") if p.name.rsplit("_", 1)[1].isdigit()]
    return max(candidates, key=lambda p: int(p.name.rsplit("_", 1)[1])) if candidates else None


def read_zoo_run(run_dir: Path) -> dict[str, Any]:
    """
    The curves of an rl-zoo run folder: training episodes from its Monitor file, evaluations from ``evaluations.npz``
    (step counts converted to training episodes through the episode lengths).

    :param run_dir: ``<folder>/<algo>/<env>_<n>``
    :return: ``episodes_done``, ``timesteps``, ``evals``, ``train_returns``, ``train_lengths``, ``train_successes``
    """
    from stable_baselines3.common.monitor import load_results

    from sb3_pip.experiments.stats import steps_to_episodes

    monitor = load_results(str(run_dir))
    lengths = monitor["l"].to_numpy(dtype=int)
    successes = [bool(s) for s in monitor["is_success"]] if "is_success" in monitor else [None] * len(lengths)
    evals = []
    if (run_dir / "evaluations.npz").is_file():
        with np.load(run_dir / "evaluations.npz") as npz:
            rates = npz["successes"].mean(axis=1) if "successes" in npz.files and npz["successes"].size else None
            episodes = steps_to_episodes(npz["timesteps"], lengths)
            for i, timesteps in enumerate(npz["timesteps"]):
                evals.append(
                    {
                        "episode": int(episodes[i]),
                        "timesteps": int(timesteps),
                        "success_rate": None if rates is None else float(rates[i]),
                        "mean_return": float(npz["results"][i].mean()),
                    }
                )
    return {
        "episodes_done": len(lengths),
        "timesteps": int(lengths.sum()),
        "evals": evals,
        "train_returns": [float(r) for r in monitor["r"]],
        "train_lengths": lengths.tolist(),
        "train_successes": successes,
    }


#: The lock file of a run folder: held by the trainer and its ``sb3-pip train`` subprocess while they live.
LOCK_FILE = "run.lock"


def _clear_folder(folder: Path, keep: str) -> None:
    """Remove everything in ``folder`` but the entry named ``keep``."""
    for path in folder.iterdir():
        if path.name == keep:
            continue
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()


def train(spec: RunSpec) -> dict[str, Any]:
    """
    Train one run as an ``sb3-pip train`` subprocess in a fresh ``spec.folder`` (a folder left by a killed or failed
    run is emptied first), its output in ``train.log``.

    The folder is locked (:data:`LOCK_FILE`, :class:`~sb3_pip.utils.processes.FolderLock`) by this process and
    the subprocess while either lives: a second trainer of the same folder raises
    :class:`~sb3_pip.utils.processes.FolderLocked` instead of deleting what a live run writes. The subprocess
    ends with this process (``kill -9`` included: :func:`~sb3_pip.utils.processes.exit_with_parent`), and is
    killed if this process is interrupted (``KeyboardInterrupt``, or ``SIGTERM`` under
    :func:`~sb3_pip.utils.processes.terminate_on_signals`).

    :param spec: a ``"zoo"`` run
    :return: its record without the settings (:func:`read_zoo_run`, ``wall_clock_s`` of the subprocess and the time it
        finished); raises ``RuntimeError`` if the subprocess failed or saved no final model
    """
    spec.folder.mkdir(parents=True, exist_ok=True)
    with FolderLock(spec.folder / LOCK_FILE) as lock:
        _clear_folder(spec.folder, keep=LOCK_FILE)
        env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1", PARENT_PID_ENV: str(os.getpid())}
        start = time.monotonic()
        with (
            open(spec.folder / "train.log", "w") as log,
            subprocess.Popen(command(spec), stdout=log, stderr=subprocess.STDOUT, env=env, pass_fds=(lock.fileno,)) as process,
        ):
            lock.record(train_pid=process.pid)
            try:
                returncode = process.wait()
            except BaseException:
                process.kill()
                process.wait()
                raise
        seconds = time.monotonic() - start
    run_dir = find_run_dir(spec.folder, spec.config.algo, spec.env_id)
    if returncode != 0 or run_dir is None or not (run_dir / f"{spec.env_id}.zip").is_file():
        raise RuntimeError(f"exit {returncode}: see {spec.folder / 'train.log'}")
    return {
        **read_zoo_run(run_dir),
        "wall_clock_s": round(seconds, 2),
        "finished": datetime.datetime.now().isoformat(timespec="seconds"),
    }
