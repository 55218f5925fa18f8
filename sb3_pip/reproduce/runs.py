"""The runs of ``sb3-pip reproduce``: which algorithms, their ``sb3-pip train`` commands, and running them."""

from __future__ import annotations

import datetime
import json
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

GRID, PENDULUM = "ContinuousGridWorld-v0", "SparsePendulum-v0"
ENVS = (GRID, PENDULUM)
#: The paper's budget (Table I), its smoothing window (Figs. 5, 6) and its evaluation period (Fig. 7), in episodes.
PAPER_EPISODES, PAPER_SMOOTHING, PAPER_EVAL_EVERY = 20_000, 1_000, 1_000
DONE_FILE, LOG_FILE = "done.json", "train.log"
#: rl-zoo evaluates these ``-params``/``--eval-env-kwargs`` values as Python, so strings carry their own quotes.
MONITOR_SUCCESS = "monitor_kwargs:dict(info_keywords=('is_success',))"  # the Monitor files record is_success
EVAL_ENV_KWARGS = {PENDULUM: ["reset_mode:'lower_half'"]}  # Fig. 7: swing-up from the lower half at rest


@dataclass(frozen=True)
class Variant:
    """An algorithm as the reproduction runs it: rl-zoo's ``--algo`` and the ``-params`` it adds to the config."""

    algo: str
    label: str
    hyperparams: tuple[str, ...] = ()
    color: str = "C0"


VARIANTS: dict[str, Variant] = {
    "pip-learned": Variant("pip", "PIP (learned model)", color="C0"),
    "pip-perfect": Variant("pip", "PIP (perfect model)", ("dynamics_model:'perfect'", "learning_starts:0"), "C1"),
    "cacla": Variant("cacla", "CACLA", color="C2"),
    "td3": Variant("td3", "TD3", color="C3"),
    "sac": Variant("sac", "SAC (SB3 defaults)", color="C4"),
}


def max_episode_steps(env_id: str) -> int:
    """The registered time limit of ``env_id`` (15 for the grid world, 100 for the pendulum)."""
    import gymnasium
    import sparse_envs  # noqa: F401  (registers the environments)

    return int(gymnasium.spec(env_id).max_episode_steps)


@dataclass(frozen=True)
class Run:
    """One training run: ``variant`` on ``env_id`` with ``seed``, in its own rl-zoo log folder ``folder``."""

    variant: str
    env_id: str
    seed: int
    episodes: int
    eval_every: int
    eval_episodes: int
    folder: Path
    conf_file: str | None = None

    @property
    def name(self) -> str:
        return f"{self.variant} {self.env_id} seed {self.seed}"

    @property
    def n_timesteps(self) -> int:
        return self.episodes * max_episode_steps(self.env_id)

    def train_args(self) -> list[str]:
        """The arguments of ``sb3-pip train`` for this run."""
        variant, steps = VARIANTS[self.variant], max_episode_steps(self.env_id)
        args = [
            "--algo", variant.algo, "--env", self.env_id, "-n", str(self.episodes * steps), "--seed", str(self.seed),
            "-f", str(self.folder), "--eval-freq", str(self.eval_every * steps), "--eval-episodes", str(self.eval_episodes),
            "-params", *variant.hyperparams, MONITOR_SUCCESS,
        ]  # fmt: skip
        if self.env_id in EVAL_ENV_KWARGS:
            args += ["--eval-env-kwargs", *EVAL_ENV_KWARGS[self.env_id]]
        if self.conf_file:
            args += ["-conf", self.conf_file]
        return args

    def command(self) -> list[str]:
        return [sys.executable, "-m", "sb3_pip", "train", *self.train_args()]

    def finished(self) -> bool:
        """Whether the run finished; raises ``ValueError`` if it finished with other settings."""
        marker = self.folder / DONE_FILE
        if not marker.is_file():
            return False
        done = json.loads(marker.read_text())
        if _settings(done.get("args", [])) != _settings(self.train_args()):
            raise ValueError(
                f"{self.folder} holds a finished run with other settings ({' '.join(done.get('args', []))}); "
                f"pass another --log-folder, or delete {self.folder} to train it again"
            )
        return True


def _settings(train_args: list[str]) -> list[str]:
    """The train arguments that make a run what it is: all but ``-f`` (the same folder may be spelt differently)."""
    index = train_args.index("-f") if "-f" in train_args else len(train_args)
    return train_args[:index] + train_args[index + 2 :]


def run_folder(log_folder: Path, variant: str, env_id: str, seed: int) -> Path:
    return log_folder / variant / env_id / f"seed{seed}"


def plan_runs(
    variants: Sequence[str],
    envs: Sequence[str],
    seeds: int,
    episodes: dict[str, int],
    eval_every: dict[str, int],
    eval_episodes: int,
    log_folder: Path,
    conf_files: dict[str, str] | None = None,
) -> list[Run]:
    """Every (variant, env, seed) run, in the order they start: cheap environments first, seeds interleaved."""
    conf_files = conf_files or {}
    envs = [env_id for env_id in ENVS if env_id in envs]
    return [
        Run(name, env_id, seed, episodes[env_id], eval_every[env_id], eval_episodes,
            run_folder(log_folder, name, env_id, seed), conf_files.get(VARIANTS[name].algo))
        for env_id in envs for seed in range(seeds) for name in variants
    ]  # fmt: skip


def write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=2) + "\n")
    os.replace(tmp, path)


def execute(runs: Sequence[Run], jobs: int) -> tuple[list[Run], list[Run], list[Run]]:
    """
    Train the unfinished ``runs``, ``jobs`` subprocesses at a time.

    :return: the runs reused (finished before), trained now, and failed
    """
    reused = [run for run in runs if run.finished()]
    pending = [run for run in runs if run not in reused]
    trained: list[Run] = []
    failed: list[Run] = []
    running: dict[subprocess.Popen, tuple[Run, float]] = {}
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONUNBUFFERED": "1"}
    total = len(pending)
    try:
        while pending or running:
            while pending and len(running) < jobs:
                run = pending.pop(0)
                if run.folder.exists():  # left by a killed or failed run
                    shutil.rmtree(run.folder)
                run.folder.mkdir(parents=True)
                with open(run.folder / LOG_FILE, "w") as log:
                    process = subprocess.Popen(run.command(), stdout=log, stderr=subprocess.STDOUT, env=env)
                running[process] = (run, time.monotonic())
                print(f"started {run.name} ({run.episodes:,} episodes): log {run.folder / LOG_FILE}", flush=True)
            time.sleep(0.2)
            for process, (run, start) in list(running.items()):
                if process.poll() is None:
                    continue
                del running[process]
                seconds = time.monotonic() - start
                model = find_run_dir(run.folder, run.variant, run.env_id)
                if process.returncode == 0 and model is not None and (model / f"{run.env_id}.zip").is_file():
                    done = {
                        "variant": run.variant,
                        "env": run.env_id,
                        "seed": run.seed,
                        "episodes": run.episodes,
                        "eval_every": run.eval_every,
                        "eval_episodes": run.eval_episodes,
                        "args": run.train_args(),
                        "wall_clock_s": round(seconds, 2),
                        "finished": datetime.datetime.now().isoformat(timespec="seconds"),
                    }
                    write_json(run.folder / DONE_FILE, done)
                    trained.append(run)
                    print(f"[{len(trained) + len(failed)}/{total}] finished {run.name} in {seconds:.0f} s", flush=True)
                else:
                    failed.append(run)
                    print(
                        f"[{len(trained) + len(failed)}/{total}] FAILED {run.name} (exit {process.returncode}): "
                        f"see {run.folder / LOG_FILE}",
                        flush=True,
                    )
    except BaseException:
        for process in running:
            process.terminate()
        for process in running:
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
        raise
    return reused, trained, failed


def find_run_dir(folder: Path, variant: str, env_id: str) -> Path | None:
    """rl-zoo's run folder ``<folder>/<algo>/<env>_<n>`` (the latest ``n``), or ``None``."""
    candidates = [p for p in (folder / VARIANTS[variant].algo).glob(f"{env_id}_*") if p.name.rsplit("_", 1)[1].isdigit()]
    return max(candidates, key=lambda p: int(p.name.rsplit("_", 1)[1])) if candidates else None
