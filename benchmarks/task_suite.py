"""Task-suite benchmark: PIP with its library defaults against SAC, TD3 and CrossQ on continuous-control tasks, with
budgets in the units of the literature: simulator steps on DeepMind Control, environment steps elsewhere.

A configuration of the experiment pipeline (sb3_pip.experiments): every (algorithm, task, seed) is a run trained
in-process for a budget of steps; every ``eval_every`` steps, and at the end after the last updates, SB3's
``evaluate_policy`` runs noise-free episodes (``deterministic=True``) from the same seeded start states at every
evaluation, and the record keeps each evaluation's step, mean return, standard deviation and per-episode returns.

Steps. On DeepMind Control a task's budget, evaluation period, the steps of its targets and of the published
anchors are **simulator steps**, as TD-MPC2, DreamerV3, MR.Q, SimbaV2 and BRO count them: the ids of ``sparse_envs``
repeat each action twice, so a run trains for ``steps / 2`` agent steps (``model.learn``'s timesteps) and an
evaluation at agent step ``k`` is at simulator step ``2 k``. Such a run's settings (and so its record) hold
``steps`` and ``eval_every_steps`` in agent steps with ``action_repeat``, ``simulator_steps`` and
``eval_every_simulator_steps``; its evaluations' ``step`` are agent steps. Elsewhere steps are environment steps
(the agent's). An earlier version counted DeepMind Control in agent steps and compared them with published rows in
simulator steps, giving PIP twice the samples of the published agents.

Tasks (``--tasks``), budget, evaluation period, episodes per evaluation:

* ``MountainCarContinuous-v0``     20,000 steps, every 2,000, 10 episodes
* ``Pendulum-v1``                  10,000 steps, every 1,000, 10 episodes
* ``DMCPendulumSwingup-v0``        200,000 simulator steps, every 20,000, 10 episodes (DeepMind Control's
  pendulum-swingup; 100,000 agent steps)
* ``DMCCartpoleSwingupSparse-v0``  200,000 simulator steps, every 20,000, 10 episodes (cartpole-swingup_sparse)
* ``DMCBallInCupCatch-v0``, ``DMCReacherHard-v0``, ``DMCFingerTurnHard-v0``, ``DMCHopperStand-v0``,
  ``DMCAcrobotSwingup-v0``, ``DMCWalkerWalk-v0``, ``DMCCheetahRun-v0``: 100,000 simulator steps, every 10,000, 10
  episodes (50,000 agent steps)
* ``SparsePendulum-v0``            25,000 steps (250 episodes of 100), every 1,000, 10 episodes (swing-up evaluation)
* ``ContinuousGridWorld-v0``       6,000 steps (400 episodes of 15), every 150, 10 episodes
* ``InvertedDoublePendulum-v5``    20,000 steps, every 2,000, 10 episodes (Gymnasium MuJoCo; episodes end on failure)
* ``Hopper-v5``                    100,000 steps, every 10,000, 10 episodes (Gymnasium MuJoCo; episodes end on failure)

The DeepMind Control ids come from the ``sparse_envs`` package (shimmy, action repeat 2, 500 agent steps an episode,
flat float32 observations; they need the ``dmc`` extra), the MuJoCo ones from ``gymnasium[mujoco]``.

Algorithms (``--algos``):

* ``pip``      ``PIP("MlpPolicy", env, seed=...)``: the library's defaults, one configuration, except on the paper's
  two tasks, where ``zoo_configs/pip.yml`` has the settings docs/results.md measured (the per-task settings the suite
  once had are the trial file ``benchmarks/configs/pip_per_task.yml``);
* ``sac``      Stable-Baselines3's SAC with its defaults;
* ``sac-zoo``  SAC with rl-zoo's tuned hyperparameters (rl_zoo3's bundled ``hyperparams/sac.yml``, read by
  ``sb3_pip.experiments.hyperparams``), on the tasks that file has a section for (MountainCarContinuous-v0 and
  Pendulum-v1); left out elsewhere;
* ``td3``      Stable-Baselines3's TD3 with its defaults (no action noise);
* ``crossq``   sb3-contrib's CrossQ with its defaults; left out on DeepMind Control (one run there is longer than a
  working session of the machine it was sized on).

``--pip-conf FILE`` gives PIP another configuration file for a trial of other settings (e.g.
``benchmarks/configs/pip_dmc_intrinsic.yml``): its runs record that file, so they go in their own ``--out``.

Seeds 0 .. N-1: N = 3 for PIP on every task and for the baselines on the tasks outside DeepMind Control, 1 for the
baselines on DeepMind Control (``--seeds N`` sets N for every run).

Published anchors: TD-MPC2, DreamerV3, MR.Q, SimbaV2, BRO and SAC on DeepMind Control, per seed at 100k and 200k
simulator steps (docs/data/task_suite/anchors_published.csv, copied from the results files of their repositories,
which its ``source`` column names). They appear as reference rows in ``summary.md`` and as dashed lines in the
figures, at the same simulator steps as PIP's evaluations. The targets of PIP (:data:`TARGETS` in the task's steps,
:data:`EPISODE_TARGETS` in episodes on the paper's two tasks) are checked in ``summary.md``. A task or algorithm
asked for without a record reads "not run" in the tables.

Resumable: each run writes ``<algo>__<task>__seed<k>.json`` into ``--out`` when it finishes. While it trains it keeps
a checkpoint (model, replay buffer, normalisers, random states: sb3_pip.experiments.checkpoints) in
``<file>.checkpoint/`` beside it, at the first end of an episode after each evaluation and after each
:data:`CHECKPOINT_EVERY` of the task's steps, and a run that was stopped, even by ``kill -9``, goes on from there when
the command runs again, to the record it would have written unstopped (but for the wall clock and ``resumed_at``).
A run whose file exists with the same settings is not rerun (``--force`` reruns it), one with other settings is
rerun. In the background: ``nohup python benchmarks/task_suite.py --jobs 2 > task_suite.log 2>&1 &``, and the same
command again after a kill or a reboot. ``--plot-only`` trains nothing. ``summary.json`` (also printed on stdout),
``summary.md`` (one table per task, the reference rows and the targets) and one figure per task run (``<task>.png``:
evaluation return vs. steps, mean over seeds with a min-max band) are written from the per-run files.
``--steps-scale`` multiplies every step count (budgets, evaluation periods, the steps of targets and anchors in the
tables) for smoke tests. ``--jobs`` runs train in parallel processes, one torch thread each (``--threads`` sets the
count: a long run alone may use every core; ``--keep-models`` saves each trained model beside its file);
``--launcher ray`` runs them as Ray tasks (``--address``; docs/cluster.md).

    # a smoke test: every run a few hundred steps, one evaluation episode
    python benchmarks/task_suite.py --tasks Pendulum-v1 DMCPendulumSwingup-v0 --algos pip sac --steps-scale 0.002 \\
        --evals 2 --eval-episodes 1 --out /tmp/task_suite
    # the full suite (docs/task_suite.md)
    python benchmarks/task_suite.py --jobs 2
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sparse_envs.deepmind_control import DMC_ACTION_REPEAT, DMC_SUITE_TASKS, dmc_env_id

from sb3_pip.experiments import AlgoConfig, RunResult, RunSpec, report, reuse_or_run
from sb3_pip.experiments.arguments import (
    add_launcher_arguments,
    add_output_arguments,
    add_run_arguments,
    make_launcher,
    positive,
)
from sb3_pip.experiments.hyperparams import has_section
from sb3_pip.experiments.plots import finish_axes, new_figure, plot_groups, save_figure
from sb3_pip.experiments.records import group
from sb3_pip.experiments.stats import aggregate, first_reaching, first_return_reaching
from sb3_pip.experiments.tables import format_value, markdown_table

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Task:
    """
    A task of the suite: its budget and evaluation period in the task's steps, and the episodes per evaluation. With
    ``action_repeat`` > 1 (DeepMind Control) the task's steps are simulator steps, ``action_repeat`` per agent step;
    else they are environment steps, the agent's.
    """

    env_id: str
    steps: int
    eval_every: int
    eval_episodes: int = 10
    action_repeat: int = 1

    @property
    def counts_simulator_steps(self) -> bool:
        """Whether the task's steps are simulator steps (DeepMind Control)."""
        return self.action_repeat > 1

    @property
    def unit(self) -> str:
        """``"simulator steps"`` or ``"environment steps"``."""
        return "simulator steps" if self.counts_simulator_steps else "environment steps"

    def agent_steps(self, steps: int, scale: float = 1.0) -> int:
        """A step count of the task's (times ``--steps-scale``) in agent steps, rounded, at least 1."""
        return max(1, round(steps * scale / self.action_repeat))


def _dmc(env_id: str, steps: int, every: int) -> Task:
    return Task(env_id, steps, every, action_repeat=DMC_ACTION_REPEAT)


TASKS = {
    task.env_id: task
    for task in (
        Task("MountainCarContinuous-v0", 20_000, 2_000),
        Task("Pendulum-v1", 10_000, 1_000),
        # DeepMind Control, in simulator steps: pendulum and cartpole to 200k (their runs made 100k agent steps), the
        # others to 100k, the literature's "DMC 100k"
        _dmc("DMCPendulumSwingup-v0", 200_000, 20_000),
        _dmc("DMCCartpoleSwingupSparse-v0", 200_000, 20_000),
        _dmc("DMCBallInCupCatch-v0", 100_000, 10_000),
        _dmc("DMCReacherHard-v0", 100_000, 10_000),
        _dmc("DMCFingerTurnHard-v0", 100_000, 10_000),
        _dmc("DMCHopperStand-v0", 100_000, 10_000),
        _dmc("DMCAcrobotSwingup-v0", 100_000, 10_000),
        _dmc("DMCWalkerWalk-v0", 100_000, 10_000),
        _dmc("DMCCheetahRun-v0", 100_000, 10_000),
        Task("SparsePendulum-v0", 250 * 100, 1_000),  # the sample-efficiency benchmark's 250 episodes
        Task("ContinuousGridWorld-v0", 400 * 15, 150),  # its 400 episodes
        Task("InvertedDoublePendulum-v5", 20_000, 2_000),  # Gymnasium MuJoCo: episodes end when the poles fall
        Task("Hopper-v5", 100_000, 10_000),  # and when the hopper falls
    )
}
DMC_TASKS = tuple(env_id for env_id, task in TASKS.items() if task.counts_simulator_steps)
ALGOS = ("pip", "sac", "sac-zoo", "td3", "crossq")
#: Algorithms left out on DeepMind Control: CrossQ's defaults (two 1024-1024 critics with batch renormalization,
#: an update every step) make one run there longer than a working session of the machine the suite was sized on.
NOT_ON_DMC = ("crossq",)
DEFAULT_OUT = "benchmarks/results/task_suite"
#: the per-episode curves of a record, left out of summary.json
CURVES = ("train_returns", "train_lengths", "train_successes")

#: The published anchors (docs/data/task_suite/anchors_published.csv): per-seed evaluation returns of published agents
#: at simulator steps (``env_step``), with the file each row was copied from (``source``).
ANCHORS_FILE = REPO / "docs" / "data" / "task_suite" / "anchors_published.csv"


def _published_task(domain: str, task: str) -> str:
    """A suite task's name in the published files: ``dmc:<domain>-<task>``, underscores as hyphens, ball_in_cup as
    cup (``dmc:cup-catch``, ``dmc:cartpole-swingup-sparse``)."""
    return f"dmc:{'cup' if domain == 'ball_in_cup' else domain}-{task.replace('_', '-')}"


#: The published names of the DeepMind Control tasks and the suite's ids.
ANCHOR_TASKS = {_published_task(domain, task): dmc_env_id(domain, task) for domain, task in DMC_SUITE_TASKS}
#: The published agents shown, in this order, and their labels (the file's other agents, e.g. TD-MPC, are not shown).
ANCHOR_LABELS = {
    "tdmpc2": "TD-MPC2 (published)",
    "dreamerv3": "DreamerV3 (published)",
    "mrq": "MR.Q (published)",
    "simbav2(utd2)": "SimbaV2, UTD 2 (published)",
    "bro(RR10)": "BRO, replay ratio 10 (published)",
    "sac": "SAC (published)",
}
#: The simulator steps at which the tables compare with the anchors.
ANCHOR_STEPS = (100_000, 200_000)
#: A run keeps a checkpoint at least this often, in the task's steps (and after each evaluation).
CHECKPOINT_EVERY = 10_000


@dataclass(frozen=True)
class Target:
    """
    What PIP should reach on a task by ``steps`` of the task's steps (simulator steps on DeepMind Control): an
    evaluation return of at least ``threshold``,
    on every seed (``every_seed``) or in the mean over seeds; with ``episode_floor``, also no evaluation episode below it
    in the last ``floor_evals`` evaluations (up to ``steps``) of any seed.
    """

    env_id: str
    steps: int
    threshold: float
    every_seed: bool = False
    episode_floor: float | None = None
    floor_evals: int = 2

    @property
    def text(self) -> str:
        """The target in words, e.g. ``"eval return >= 90 on every seed"``."""
        text = f"eval return >= {self.threshold:g}" + (" on every seed" if self.every_seed else " (mean over seeds)")
        if self.episode_floor is not None:
            text += f", no eval episode below {self.episode_floor:g} in the last {self.floor_evals} evaluations"
        return text


#: The DeepMind Control targets are at 200,000 simulator steps: the 100,000 agent steps they were set and checked at
#: before the suite counted DeepMind Control in simulator steps.
TARGETS = (
    Target("MountainCarContinuous-v0", 20_000, 90.0, every_seed=True),
    Target("Pendulum-v1", 10_000, -180.0, episode_floor=-400.0),
    Target("DMCPendulumSwingup-v0", 200_000, 750.0),
    Target("DMCCartpoleSwingupSparse-v0", 200_000, 600.0),
)


@dataclass(frozen=True)
class EpisodeTarget:
    """
    What PIP should reach on one of the paper's tasks, in training episodes: ``threshold`` of ``metric`` within
    ``max_episode`` episodes (the mean over seeds of the first episode reaching it; every seed must reach it), and in
    fewer episodes than ``rival``. A rival's seed that never reaches it counts as reaching it at its run's last
    episode, a bound in the rival's favour.

    ``metric``: ``"eval_success"``, the success rate of an evaluation (the episodes before the first evaluation at
    ``threshold`` or more); ``"train_return"``, the mean training return of the last ``window`` episodes.
    """

    env_id: str
    metric: str
    threshold: float
    max_episode: int
    window: int = 50
    rival: str = "sac"

    @property
    def text(self) -> str:
        """The target in words, e.g. ``"eval success >= 90% within 150 episodes (mean over seeds), sooner than sac"``."""
        if self.metric == "eval_success":
            what = f"eval success >= {self.threshold:.0%}"
        else:
            what = f"training return (mean of {self.window} episodes) >= {self.threshold:g}"
        return f"{what} within {self.max_episode} episodes (mean over seeds), sooner than {self.rival}"

    def first_episode(self, result: RunResult) -> int | None:
        """The first training episode count at which a run reaches the target's threshold (``None``: never)."""
        if self.metric == "eval_success":
            first = first_reaching(*result.eval_curve("success"), self.threshold)
            return None if first is None else int(first)
        return first_return_reaching(result.train_returns, self.threshold, self.window)


#: The targets of the paper's two tasks, which PIP met with ``zoo_configs/pip.yml`` in the sample-efficiency
#: benchmark (docs/results.md).
EPISODE_TARGETS = (
    EpisodeTarget("SparsePendulum-v0", "eval_success", 0.9, 150),
    EpisodeTarget("ContinuousGridWorld-v0", "train_return", 12.0, 400),
)


def default_seeds(algo: str, env_id: str) -> int:
    """Seeds of a run group by default: 3, but 1 for a baseline on a DeepMind Control task."""
    return 1 if algo != "pip" and env_id in DMC_TASKS else 3


def scaled(steps: int, scale: float) -> int:
    """A step count times ``--steps-scale``, rounded, at least 1."""
    return max(1, round(steps * scale))


def rl_zoo_file(algo: str) -> Path:
    """rl-zoo's bundled hyperparameter file of an algorithm (``rl_zoo3/hyperparams/<algo>.yml``)."""
    import rl_zoo3

    return Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"


def algo_config(algo: str, env_id: str, pip_conf: str | None = None) -> tuple[AlgoConfig | None, str | None]:
    """
    The algorithm configuration of a ``--algos`` name on a task, and the name of its configuration file as stored in
    the run's settings (``None``: the algorithm's defaults); ``(None, None)`` where the algorithm is left out there
    (``sac-zoo`` without an rl-zoo section).

    :param algo: a ``--algos`` name
    :param env_id: the task
    :param pip_conf: PIP's configuration file (``--pip-conf``; default: the bundled ``zoo_configs/pip.yml``), used
        where it has a section for the task
    """
    from sb3_pip.zoo import config_path

    if algo == "pip":
        path, name = (config_path("pip"), "zoo_configs/pip.yml") if pip_conf is None else (Path(pip_conf), pip_conf)
        if has_section(path, env_id):
            return AlgoConfig("pip", str(path)), name
        return AlgoConfig("pip"), None
    if algo == "sac-zoo":
        path = rl_zoo_file("sac")
        return (AlgoConfig("sac", str(path)), "rl_zoo3/hyperparams/sac.yml") if has_section(path, env_id) else (None, None)
    if algo not in ALGOS:
        raise KeyError(f"unknown algorithm {algo!r}: use one of {', '.join(ALGOS)}")
    return AlgoConfig(algo), None


def run_file(out: str | Path, algo: str, env_id: str, seed: int) -> Path:
    return Path(out) / f"{algo}__{env_id}__seed{seed}.json"


def eval_schedule(args: argparse.Namespace, task: Task) -> tuple[int, int, int]:
    """The budget and evaluation period of a task in agent steps (what a run trains for) and the episodes per
    evaluation, under the command line's settings."""
    steps = task.agent_steps(task.steps, args.steps_scale)
    every = math.ceil(steps / args.evals) if args.evals else task.agent_steps(task.eval_every, args.steps_scale)
    return steps, min(every, steps), args.eval_episodes or task.eval_episodes


def left_out(algo: str, env_id: str) -> bool:
    """Whether the suite leaves an algorithm out on a task whatever its configuration (:data:`NOT_ON_DMC`)."""
    return algo in NOT_ON_DMC and env_id in DMC_TASKS


def unit_settings(task: Task, steps: int, every: int) -> dict[str, int]:
    """What a run's settings say of its unit on DeepMind Control (nothing elsewhere): the action repeat, and the budget
    and evaluation period in simulator steps (``steps`` and ``eval_every_steps`` stay agent steps)."""
    if not task.counts_simulator_steps:
        return {}
    repeat = task.action_repeat
    return {"action_repeat": repeat, "simulator_steps": steps * repeat, "eval_every_simulator_steps": every * repeat}


def build_specs(args: argparse.Namespace) -> tuple[list[RunSpec], list[str]]:
    """The runs asked for, and the ``algo@task`` pairs left out (no configuration there, or :data:`NOT_ON_DMC`)."""
    specs, skipped = [], []
    for env_id in args.tasks:
        task = TASKS[env_id]
        steps, every, episodes = eval_schedule(args, task)
        for algo in args.algos:
            config, conf_name = (None, None) if left_out(algo, env_id) else algo_config(algo, env_id, args.pip_conf)
            if config is None:
                skipped.append(f"{algo}@{env_id}")
                continue
            for seed in range(args.seeds or default_seeds(algo, env_id)):
                settings = dict(
                    algo=algo, env=env_id, seed=seed, steps=steps, eval_every_steps=every, eval_episodes=episodes,
                    conf_file=conf_name, trainer="sb3", device=args.device, **unit_settings(task, steps, every),
                )  # fmt: skip
                spec = RunSpec(
                    algo, env_id, seed, None, None, episodes, config, run_file(args.out, algo, env_id, seed),
                    device=args.device, settings=settings, steps=steps, eval_every_steps=every, threads=args.threads,
                    keep_model=args.keep_models, checkpoint_every_steps=task.agent_steps(CHECKPOINT_EVERY, args.steps_scale),
                )  # fmt: skip
                specs.append(spec)
    return specs, skipped


# --- anchors -----------------------------------------------------------------------------------------------------------


def load_anchors(path: Path = ANCHORS_FILE) -> list[dict[str, Any]]:
    """
    The published anchors on DeepMind Control of the agents of :data:`ANCHOR_LABELS`: one dict per (task, algorithm,
    seed, step) with ``env`` (the suite's id), ``algorithm``, ``seed``, ``step`` (simulator steps), ``episode_reward``
    and ``source``. The file's rows of means over seeds (``seed`` ``mean(n=...)``) and its other tasks are left out.
    """
    with open(path, encoding="utf-8", newline="") as file:
        return [
            {
                "env": ANCHOR_TASKS[row["task"]],
                "algorithm": row["algo"],
                "seed": row["seed"],
                "step": int(row["env_step"]),
                "episode_reward": float(row["value"]),
                "source": row["source"],
            }
            for row in csv.DictReader(file)
            if row["task"] in ANCHOR_TASKS and row["algo"] in ANCHOR_LABELS and not row["seed"].startswith("mean")
        ]


def anchor_curves(anchors: Sequence[dict[str, Any]], env_id: str) -> dict[str, dict[str, Any]]:
    """Per published algorithm on a task, in the order of :data:`ANCHOR_LABELS`: ``seeds`` (the most at any step), and
    ``steps`` with the ``mean`` reward over the seeds at each, ``per_seed`` rewards and ``seeds_at``."""
    curves: dict[str, dict[str, Any]] = {}
    for algorithm, label in ANCHOR_LABELS.items():
        rows = [a for a in anchors if a["env"] == env_id and a["algorithm"] == algorithm]
        if not rows:
            continue
        steps = sorted({a["step"] for a in rows})
        per_seed = {s: [a["episode_reward"] for a in rows if a["step"] == s] for s in steps}
        curves[algorithm] = {
            "label": label,
            "seeds": max(len(v) for v in per_seed.values()),
            "steps": steps,
            "mean": [float(np.mean(per_seed[s])) for s in steps],
            "per_seed": per_seed,
            "seeds_at": {s: len(per_seed[s]) for s in steps},
        }
    return curves


# --- summary -----------------------------------------------------------------------------------------------------------


def eval_at(record: dict[str, Any], step: int) -> dict[str, Any] | None:
    """The evaluation of a run at ``step`` (agent steps; ``None`` if it has none there)."""
    return next((e for e in record["evals"] if e["step"] == step), None)


def task_of(env_id: str) -> Task:
    """The suite's task of an id (one outside the suite: environment steps, no action repeat)."""
    return TASKS.get(env_id, Task(env_id, 1, 1))


def record_repeat(record: dict[str, Any]) -> int:
    """A record's action repeat: its ``action_repeat`` (records made before the suite counted simulator steps have
    none: then its task's, 2 on DeepMind Control, with which every DeepMind Control run was made)."""
    return int(record.get("action_repeat", task_of(record["env"]).action_repeat))


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def summarize(
    records: Sequence[dict[str, Any]], env_id: str, algos: Sequence[str], steps_scale: float = 1.0
) -> list[dict[str, Any]]:
    """
    One row per algorithm on a task: the final evaluation return per seed, its mean and standard deviation over
    seeds, its interquartile mean with a 95% bootstrap interval, on DeepMind Control the mean return at each anchor
    step (simulator steps, scaled; ``None`` where a seed has no evaluation there), the mean wall clock per run and
    the training seconds per 1,000 agent steps (evaluations left out).
    """
    task = task_of(env_id)
    rows = []
    for algo in algos:
        runs = sorted((r for r in records if r["env"] == env_id and r["algo"] == algo), key=lambda r: r["seed"])
        if not runs:
            continue
        finals = [r["evals"][-1]["mean_return"] for r in runs]
        stats = aggregate(finals)
        at_steps = {}
        for step in ANCHOR_STEPS if task.counts_simulator_steps else ():
            points = [eval_at(r, max(1, round(step * steps_scale / record_repeat(r)))) for r in runs]
            values = [e["mean_return"] for e in points if e is not None]
            at_steps[str(step)] = _mean(values) if len(values) == len(runs) else None
        rows.append(
            {
                "algo": algo,
                "env": env_id,
                "seeds": len(runs),
                "steps": [r["steps_done"] for r in runs],
                "final_return": finals,
                "final_return_mean": float(np.mean(finals)),
                "final_return_std": float(np.std(finals)),
                "final_return_iqm": stats["iqm"],
                "final_return_ci": stats["ci"],
                "return_at_step": at_steps,
                "wall_clock_s_mean": float(np.mean([r["wall_clock_s"] for r in runs])),
                "train_s_per_1000_steps_mean": float(
                    np.mean([1000 * (r["wall_clock_s"] - r["eval_wall_clock_s"]) / max(1, r["steps_done"]) for r in runs])
                ),
            }
        )
    return rows


def references(anchors: Sequence[dict[str, Any]], env_id: str) -> list[dict[str, Any]]:
    """The reference rows of a task: each published algorithm's seeds, and its mean and seed count at each anchor
    step (simulator steps; ``None`` where it has none)."""
    return [
        {
            "algorithm": algorithm,
            "label": curve["label"],
            "seeds": curve["seeds"],
            "mean_at_step": {
                str(s): (curve["mean"][curve["steps"].index(s)] if s in curve["steps"] else None) for s in ANCHOR_STEPS
            },
            "seeds_at_step": {str(s): curve["seeds_at"].get(s, 0) for s in ANCHOR_STEPS},
        }
        for algorithm, curve in anchor_curves(anchors, env_id).items()
    ]


def check_target(
    target: Target, records: Sequence[dict[str, Any]], algo: str = "pip", steps_scale: float = 1.0
) -> dict[str, Any]:
    """
    A target against the runs of ``algo``: the evaluation return of each seed at the target's (scaled) step, the mean,
    the lowest evaluation episode of the last ``floor_evals`` evaluations, and ``result``: ``"met"``, ``"missed"`` or
    ``"not measured"`` (no run, or a run without an evaluation at that step). ``steps`` is in the task's steps
    (``unit``), ``agent_steps`` the agent's.
    """
    task = task_of(target.env_id)
    runs = sorted((r for r in records if r["env"] == target.env_id and r["algo"] == algo), key=lambda r: r["seed"])
    step = task.agent_steps(target.steps, steps_scale)
    at_step = [eval_at(r, max(1, round(target.steps * steps_scale / record_repeat(r)))) for r in runs]
    check: dict[str, Any] = {
        "env": target.env_id,
        "algo": algo,
        "steps": scaled(target.steps, steps_scale),
        "unit": task.unit,
        "agent_steps": step,
        "target": target.text,
        "threshold": target.threshold,
        "every_seed": target.every_seed,
        "episode_floor": target.episode_floor,
        "seeds": len(runs),
        "per_seed": [None if e is None else e["mean_return"] for e in at_step],
        "mean": None,
        "lowest_episode": None,
        "result": "not measured",
    }
    if not runs or any(e is None for e in at_step):
        return check
    returns = [e["mean_return"] for e in at_step]
    check["mean"] = float(np.mean(returns))
    met = min(returns) >= target.threshold if target.every_seed else check["mean"] >= target.threshold
    if target.episode_floor is not None:
        last = [
            e
            for r, at in zip(runs, at_step, strict=True)
            for e in [e for e in r["evals"] if e["step"] <= at["step"]][-target.floor_evals :]
        ]
        check["lowest_episode"] = float(min(min(e["returns"]) for e in last))
        met = met and check["lowest_episode"] >= target.episode_floor
    check["result"] = "met" if met else "missed"
    return check


def _episodes_text(values: Sequence[int | None]) -> str:
    return ", ".join("never" if v is None else str(v) for v in values)


def check_episode_target(
    target: EpisodeTarget, records: Sequence[dict[str, Any]], algo: str = "pip", steps_scale: float = 1.0
) -> dict[str, Any]:
    """
    An episode target against the runs of ``algo`` and of the target's rival: the first episode reaching the threshold
    per seed, the means, and ``result``: ``"met"``, ``"missed"`` or ``"not measured"`` (no run of ``algo`` or of the
    rival). The episode limit is scaled as the budgets (``steps_scale``).
    """

    def runs_of(name: str) -> list[RunResult]:
        chosen = (r for r in records if r["env"] == target.env_id and r["algo"] == name)
        return [RunResult.from_record(r) for r in sorted(chosen, key=lambda r: r["seed"])]

    runs, rivals = runs_of(algo), runs_of(target.rival)
    firsts = [target.first_episode(r) for r in runs]
    rival_firsts = [target.first_episode(r) for r in rivals]
    limit = scaled(target.max_episode, steps_scale)
    check: dict[str, Any] = {
        "env": target.env_id,
        "algo": algo,
        "episodes": limit,
        "target": target.text,
        "seeds": len(runs),
        "per_seed": firsts,
        "mean": None,
        "rival": target.rival,
        "rival_per_seed": rival_firsts,
        "rival_mean": None,
        "result": "not measured",
    }
    if not runs or not rivals:
        return check
    # a rival's seed that never reaches the threshold counts at its last episode (in its favour)
    bounded = [len(r.train_returns) if first is None else first for r, first in zip(rivals, rival_firsts, strict=True)]
    check["rival_mean"] = float(np.mean(bounded))
    if None not in firsts:
        check["mean"] = float(np.mean(firsts))
    met = check["mean"] is not None and check["mean"] <= limit and check["mean"] < check["rival_mean"]
    check["result"] = "met" if met else "missed"
    return check


def _steps_text(step: int, steps_scale: float) -> str:
    return f"{step:,}" if steps_scale == 1 else f"{step:,} (x {steps_scale:g}: {scaled(step, steps_scale):,})"


NOT_RUN = "not run"


def _anchor_text(ref: dict[str, Any], step: int) -> str:
    """A reference row's mean at a step, with its seed count where fewer seeds than the row's reach it."""
    value, seeds = ref["mean_at_step"][str(step)], ref["seeds_at_step"][str(step)]
    return format_value(value) + (f" ({seeds} seeds)" if value is not None and seeds < ref["seeds"] else "")


def task_table(
    rows: Sequence[dict[str, Any]],
    refs: Sequence[dict[str, Any]],
    env_id: str,
    steps_scale: float,
    not_run: Sequence[str] = (),
) -> str:
    """A task's table: one row per algorithm, ``"not run"`` for those of ``not_run`` (asked for, no record), then the
    published reference rows (DeepMind Control, at the same simulator steps)."""
    task = task_of(env_id)
    anchor_steps = ANCHOR_STEPS if task.counts_simulator_steps else ()
    per = "agent steps" if task.counts_simulator_steps else "steps"
    header = [
        "algorithm", "seeds", "final eval return (mean +- std over seeds)", "IQM [95% CI]",
        *[f"eval return at {_steps_text(s, steps_scale)} {task.unit}" for s in anchor_steps],
        "wall clock per run (s)", f"training s per 1,000 {per}",
    ]  # fmt: skip
    lines = []
    for row in rows:
        low, high = row["final_return_ci"]
        lines.append(
            [
                row["algo"], str(row["seeds"]), f"{row['final_return_mean']:.1f} +- {row['final_return_std']:.1f}",
                f"{row['final_return_iqm']:.1f} [{low:.1f}, {high:.1f}]",
                *[format_value(row["return_at_step"][str(s)]) for s in anchor_steps],
                format_value(row["wall_clock_s_mean"], "{:.0f}"), format_value(row["train_s_per_1000_steps_mean"], "{:.2f}"),
            ]
        )  # fmt: skip
    for algo in not_run:
        lines.append([algo, "-", NOT_RUN, NOT_RUN, *[NOT_RUN for _ in anchor_steps], "-", "-"])
    for ref in refs:
        values = [_anchor_text(ref, s) for s in anchor_steps]
        lines.append([ref["label"], str(ref["seeds"]), "-", "-", *values, "-", "-"])
    return markdown_table(header, lines)


def _measured_text(check: dict[str, Any]) -> str:
    """The measured side of a target's row (``check_target`` or ``check_episode_target``)."""
    if "episodes" in check:  # an episode target
        if check["result"] == "not measured":
            return "-"
        mean = "never in every seed" if check["mean"] is None else f"mean {check['mean']:.0f}"
        return (
            f"episodes {_episodes_text(check['per_seed'])} ({mean}); {check['rival']} "
            f"{_episodes_text(check['rival_per_seed'])} (mean {check['rival_mean']:.0f}, never counted at the last episode)"
        )
    if check["mean"] is None:
        return NOT_RUN if not check["seeds"] else "-"
    per_seed = ", ".join(format_value(v) for v in check["per_seed"])
    measured = f"{check['mean']:.1f} (per seed {per_seed})"
    if check["lowest_episode"] is not None:
        measured += f"; lowest episode {check['lowest_episode']:.1f}"
    return measured


def targets_table(checks: Sequence[dict[str, Any]]) -> str:
    """The targets of PIP with the measured values and whether each is met."""
    lines = []
    for check in checks:
        if "episodes" in check:
            budget = f"{check['episodes']:,} episodes"
        else:
            budget = f"{check['steps']:,}" + (" simulator steps" if check["unit"] == "simulator steps" else "")
        lines.append([check["env"], budget, check["target"], _measured_text(check), check["result"]])
    algo = checks[0]["algo"] if checks else "pip"
    return markdown_table(["task", "steps or episodes", f"target of {algo}", "measured", "result"], lines)


def _task_heading(env_id: str, task: dict[str, Any]) -> str:
    """A task's line under its heading: its budget and evaluation, in its unit (and in agent steps on DeepMind
    Control)."""
    episodes = f"{task['eval_episodes']} episode{'s' if task['eval_episodes'] > 1 else ''}"
    text = f"{task['steps']:,} {task['unit']}, evaluated every {task['eval_every_steps']:,} on {episodes}"
    if task["action_repeat"] > 1:
        text += (
            f" ({task['agent_steps']:,} agent steps at action repeat {task['action_repeat']}, every "
            f"{task['eval_every_agent_steps']:,})"
        )
    return f"## {env_id}\n\n{text}.\n"


def summary_markdown(result: dict[str, Any]) -> str:
    """``summary.md``: a table per task and the targets."""
    scale = result["settings"]["steps_scale"]
    text = ["# Task suite\n"]
    if scale != 1:
        text.append(f"Every step count is scaled by --steps-scale {scale:g} (a smoke test, not the suite's budgets).\n")
    if any(task["action_repeat"] > 1 for task in result["tasks"].values()):
        text.append(
            "DeepMind Control counts simulator steps (agent steps x the action repeat, 2), as the published agents do: "
            "PIP's evaluations and the published rows are at the same simulator steps.\n"
        )
    for env_id, task in result["tasks"].items():
        text.append(_task_heading(env_id, task))
        text.append(task_table(task["rows"], task["references"], env_id, scale, task.get("not_run", ())))
    if result["targets"]:
        text.append("## Targets of PIP\n")
        text.append(targets_table(result["targets"]))
    return "\n".join(text)


def plot_task(
    results: Sequence[RunResult],
    env_id: str,
    algos: Sequence[str],
    anchors: Sequence[dict[str, Any]],
    path: Path,
    steps_scale: float,
    repeats: dict[tuple[str, int], int] | None = None,
) -> None:
    """Evaluation return vs. the task's steps (simulator steps on DeepMind Control): mean over seeds with a min-max
    band, anchors dashed, target dotted. ``repeats``: the action repeat of each ``(algo, seed)`` (default: the
    task's)."""
    task = task_of(env_id)
    repeats = repeats or {}
    styles = {algo: {"color": f"C{i}"} for i, algo in enumerate(ALGOS)}
    fig, axes = new_figure(width=7, height=4.2)
    ax = axes[0, 0]
    groups = group(results, env_id, algos)

    def curve(result: RunResult) -> tuple[np.ndarray, np.ndarray]:
        steps, returns = result.eval_curve("return", "steps")
        return steps * repeats.get((result.algo, result.seed), task.action_repeat), returns

    plot_groups(ax, groups, curve, styles, marker=".", band=(0, 100))
    colors = {
        algorithm: (f"C{len(ALGOS) + i}" if len(ALGOS) + i < 10 else "black") for i, algorithm in enumerate(ANCHOR_LABELS)
    }
    for algorithm, anchor in anchor_curves(anchors, env_id).items():  # at the anchor steps, the seeds' range as bars
        steps = [s for s in anchor["steps"] if s in ANCHOR_STEPS]
        mean = np.asarray([anchor["mean"][anchor["steps"].index(s)] for s in steps])
        low, high = (np.asarray([f(anchor["per_seed"][s]) for s in steps]) for f in (min, max))
        ax.errorbar(
            [scaled(s, steps_scale) for s in steps], mean, yerr=(mean - low, high - mean), linestyle="--", marker="o",
            capsize=3, color=colors[algorithm], label=f"{anchor['label']} ({anchor['seeds']} seeds)",
        )  # fmt: skip
    for target in TARGETS:
        if target.env_id == env_id:
            label = f"target of pip ({target.threshold:g})"
            ax.axhline(target.threshold, color="grey", linestyle=":", linewidth=1, label=label)
    title = env_id + ("" if steps_scale == 1 else f" (steps x {steps_scale:g})")
    xlabel = f"simulator steps (agent steps x {task.action_repeat})" if task.counts_simulator_steps else "environment steps"
    finish_axes(ax, xlabel, "evaluation return", title)
    save_figure(fig, path)


def targets_of(records: Sequence[dict[str, Any]], args: argparse.Namespace) -> list[dict[str, Any]]:
    """The checks of every target of the tasks run: in steps (:data:`TARGETS`), then in episodes (:data:`EPISODE_TARGETS`)."""
    checks = [check_target(t, records, steps_scale=args.steps_scale) for t in TARGETS if t.env_id in args.tasks]
    return checks + [
        check_episode_target(t, records, steps_scale=args.steps_scale) for t in EPISODE_TARGETS if t.env_id in args.tasks
    ]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS, help="tasks (default: all)")
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS, help="algorithms (default: all)")
    parser.add_argument(
        "--seeds", type=positive(int), default=None, help="seeds of every run group (default: 3, 1 for a baseline on DMC)"
    )
    parser.add_argument(
        "--steps-scale", type=positive(float), default=1.0, help="multiply every step count, for smoke tests (default 1)"
    )
    parser.add_argument("--evals", type=positive(int), default=None, help="evaluations per run (default: the task's)")
    parser.add_argument(
        "--eval-episodes", type=positive(int), default=None, help="episodes per evaluation (default: the task's, 10)"
    )
    parser.add_argument(
        "--pip-conf",
        default=None,
        help="PIP's rl-zoo configuration file, used on the tasks it has a section for (default: zoo_configs/pip.yml); "
        "its runs are other runs than the suite's: give them their own --out",
    )
    parser.add_argument("--jobs", type=positive(int), default=2, help="parallel processes with --launcher local (default 2)")
    add_launcher_arguments(parser)
    add_run_arguments(parser)
    add_output_arguments(parser, DEFAULT_OUT, "summary and figures")
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.pip_conf is not None and not Path(args.pip_conf).is_file():
        parser.error(f"--pip-conf {args.pip_conf}: no such file (give the path of an rl-zoo configuration file for PIP)")
    launcher = make_launcher(parser, args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    specs, skipped = build_specs(args)
    if skipped:
        print(f"left out (no configuration): {', '.join(skipped)}", file=sys.stderr)
    records, runs, todo, failed = reuse_or_run(
        specs, launcher, args.force, args.plot_only, log=lambda line: print(line, file=sys.stderr)
    )
    results = [RunResult.from_record(record) for record in records]

    anchors = load_anchors()
    tasks = {}
    for env_id in args.tasks:
        task = TASKS[env_id]
        steps, every, episodes = eval_schedule(args, task)
        asked = [a for a in args.algos if f"{a}@{env_id}" not in skipped]
        rows = summarize(records, env_id, asked, args.steps_scale)
        figure = out / f"{env_id}.png"
        if rows:
            repeats = {(r["algo"], r["seed"]): record_repeat(r) for r in records if r["env"] == env_id}
            plot_task(results, env_id, asked, anchors, figure, args.steps_scale, repeats)
        tasks[env_id] = {
            "unit": task.unit,
            "action_repeat": task.action_repeat,
            "steps": steps * task.action_repeat,
            "eval_every_steps": every * task.action_repeat,
            "agent_steps": steps,
            "eval_every_agent_steps": every,
            "eval_episodes": episodes,
            "rows": rows,
            "not_run": [a for a in asked if a not in {row["algo"] for row in rows}],
            "references": references(anchors, env_id),
            "figure": str(figure) if rows else None,
        }
    result = {
        "argv": sys.argv[1:] if argv is None else list(argv),
        "settings": {k: v for k, v in vars(args).items() if k not in ("force", "plot_only", "launcher", "address", "jobs")},
        "tasks": tasks,
        "targets": targets_of(records, args) if "pip" in args.algos else [],
        "runs": [{k: v for k, v in r.items() if k not in CURVES} for r in records],
        "ran": [spec.result_file.name for spec in todo],
        "reused": [spec.result_file.name for spec, _ in runs.reused],
        "skipped": skipped,
    }
    return report(out, summary_markdown(result), result, failed)


if __name__ == "__main__":
    main()
