"""Task-suite benchmark: PIP with its library defaults against SAC, TD3 and CrossQ on six continuous-control tasks,
with budgets in environment steps.

A configuration of the experiment pipeline (sb3_pip.experiments): every (algorithm, task, seed) is a run trained
in-process for a budget of environment steps (steps of the environment as the agent sees it: with DeepMind Control's
action repeat 2, one step is two simulator steps); every ``eval_every`` steps, and at the end after the last updates,
SB3's ``evaluate_policy`` runs noise-free episodes (``deterministic=True``) from the same seeded start states at every
evaluation, and the record keeps each evaluation's step, mean return, standard deviation and per-episode returns.

Tasks (``--tasks``), budget, evaluation period, episodes per evaluation:

* ``MountainCarContinuous-v0``     20,000 steps, every 2,000, 10 episodes
* ``Pendulum-v1``                  10,000 steps, every 1,000, 10 episodes
* ``DMCPendulumSwingup-v0``        100,000 steps, every 10,000, 10 episodes (DeepMind Control's pendulum-swingup)
* ``DMCCartpoleSwingupSparse-v0``  100,000 steps, every 10,000, 10 episodes (cartpole-swingup_sparse)
* ``SparsePendulum-v0``            25,000 steps (250 episodes of 100), every 1,000, 10 episodes (swing-up evaluation)
* ``ContinuousGridWorld-v0``       6,000 steps (400 episodes of 15), every 150, 10 episodes

The DeepMind Control ids come from the ``sparse_envs`` package (shimmy, action repeat 2, 500 agent steps an episode,
flat float32 observations; they need ``shimmy[dm-control]``).

Algorithms (``--algos``):

* ``pip``      ``PIP("MlpPolicy", env, seed=...)``: the library's defaults, except where ``zoo_configs/pip.yml`` has
  a section (the paper's two tasks, with the settings docs/results.md measured; MountainCarContinuous-v0 and
  DMCPendulumSwingup-v0, the defaults plus an intrinsic reward for exploring; DMCCartpoleSwingupSparse-v0, the
  defaults with 3-step returns);
* ``sac``      Stable-Baselines3's SAC with its defaults;
* ``sac-zoo``  SAC with rl-zoo's tuned hyperparameters (rl_zoo3's bundled ``hyperparams/sac.yml``, read by
  ``sb3_pip.experiments.hyperparams``), on the tasks that file has a section for (MountainCarContinuous-v0 and
  Pendulum-v1); left out elsewhere;
* ``td3``      Stable-Baselines3's TD3 with its defaults (no action noise);
* ``crossq``   sb3-contrib's CrossQ with its defaults.

``--pip-conf FILE`` gives PIP another configuration file for a trial of other settings (e.g.
``benchmarks/configs/pip_dmc_intrinsic.yml``): its runs record that file, so they go in their own ``--out``.

Seeds 0 .. N-1: N = 3 for PIP on every task and for the baselines on the four cheap tasks, 1 for the baselines on the
two DeepMind Control tasks (``--seeds N`` sets N for every run).

Published anchors: TD-MPC2 and SAC on the two DeepMind Control tasks (docs/data/task_suite/anchors_dmc_published.csv,
copied from the results files of the TD-MPC2 repository), whose ``step`` counts agent steps of the action-repeat-2
environment, as this suite does: 100k steps are 200 episodes. They appear as reference rows in ``summary.md`` and as
dashed lines in the figures. The targets of PIP (:data:`TARGETS` in steps, :data:`EPISODE_TARGETS` in episodes on
the paper's two tasks) are checked in ``summary.md``.

Resumable: each run writes ``<algo>__<task>__seed<k>.json`` into ``--out`` when it finishes (while it trains it keeps
a checkpoint after each evaluation in ``<file>.checkpoint/`` beside it, and a run that was stopped goes on from there
when the command runs again); a run whose file exists with the same settings is not rerun (``--force`` reruns it),
one with other settings is rerun. ``--plot-only`` trains nothing. ``summary.json`` (also printed on stdout),
``summary.md`` (one table per task, the reference rows and the targets) and one figure per task (``<task>.png``:
evaluation return vs. environment steps, mean over seeds with a min-max band) are written from the per-run files.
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

from sb3_pip.experiments import AlgoConfig, RunResult, RunSpec, report, reuse_or_run
from sb3_pip.experiments.arguments import (
    add_launcher_arguments,
    add_output_arguments,
    add_run_arguments,
    make_launcher,
    positive,
)
from sb3_pip.experiments.plots import finish_axes, new_figure, plot_groups, save_figure
from sb3_pip.experiments.records import group
from sb3_pip.experiments.stats import aggregate, first_reaching, first_return_reaching
from sb3_pip.experiments.tables import format_value, markdown_table

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Task:
    """A task of the suite: its budget and evaluation, in environment steps."""

    env_id: str
    steps: int
    eval_every: int
    eval_episodes: int = 10


TASKS = {
    task.env_id: task
    for task in (
        Task("MountainCarContinuous-v0", 20_000, 2_000),
        Task("Pendulum-v1", 10_000, 1_000),
        Task("DMCPendulumSwingup-v0", 100_000, 10_000),
        Task("DMCCartpoleSwingupSparse-v0", 100_000, 10_000),
        Task("SparsePendulum-v0", 250 * 100, 1_000),  # the sample-efficiency benchmark's 250 episodes
        Task("ContinuousGridWorld-v0", 400 * 15, 150),  # its 400 episodes
    )
}
DMC_TASKS = ("DMCPendulumSwingup-v0", "DMCCartpoleSwingupSparse-v0")
ALGOS = ("pip", "sac", "sac-zoo", "td3", "crossq")
DEFAULT_OUT = "benchmarks/results/task_suite"
#: the per-episode curves of a record, left out of summary.json
CURVES = ("train_returns", "train_lengths", "train_successes")

#: The published anchors and how their task names map to the suite's ids.
ANCHORS_FILE = REPO / "docs" / "data" / "task_suite" / "anchors_dmc_published.csv"
ANCHOR_TASKS = {"pendulum-swingup": "DMCPendulumSwingup-v0", "cartpole-swingup-sparse": "DMCCartpoleSwingupSparse-v0"}
ANCHOR_LABELS = {"tdmpc2": "TD-MPC2 (published)", "sac": "SAC (published)"}
#: The steps at which the tables compare with the anchors.
ANCHOR_STEPS = (100_000, 200_000)


@dataclass(frozen=True)
class Target:
    """
    What PIP should reach on a task by ``steps`` environment steps: an evaluation return of at least ``threshold``,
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


TARGETS = (
    Target("MountainCarContinuous-v0", 20_000, 90.0, every_seed=True),
    Target("Pendulum-v1", 10_000, -180.0, episode_floor=-400.0),
    Target("DMCPendulumSwingup-v0", 100_000, 750.0),
    Target("DMCCartpoleSwingupSparse-v0", 100_000, 600.0),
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


def has_section(path: Path, env_id: str) -> bool:
    """Whether an rl-zoo configuration file has a section for ``env_id``."""
    import yaml

    with open(path, encoding="utf-8") as file:
        return env_id in (yaml.safe_load(file) or {})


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
    """The budget, evaluation period and episodes per evaluation of a task under the command line's settings."""
    steps = scaled(task.steps, args.steps_scale)
    every = math.ceil(steps / args.evals) if args.evals else scaled(task.eval_every, args.steps_scale)
    return steps, min(every, steps), args.eval_episodes or task.eval_episodes


def build_specs(args: argparse.Namespace) -> tuple[list[RunSpec], list[str]]:
    """The runs asked for, and the ``algo@task`` pairs left out (no configuration there)."""
    specs, skipped = [], []
    for env_id in args.tasks:
        steps, every, episodes = eval_schedule(args, TASKS[env_id])
        for algo in args.algos:
            config, conf_name = algo_config(algo, env_id, args.pip_conf)
            if config is None:
                skipped.append(f"{algo}@{env_id}")
                continue
            for seed in range(args.seeds or default_seeds(algo, env_id)):
                settings = dict(
                    algo=algo, env=env_id, seed=seed, steps=steps, eval_every_steps=every, eval_episodes=episodes,
                    conf_file=conf_name, trainer="sb3", device=args.device,
                )  # fmt: skip
                spec = RunSpec(
                    algo, env_id, seed, None, None, episodes, config, run_file(args.out, algo, env_id, seed),
                    device=args.device, settings=settings, steps=steps, eval_every_steps=every, threads=args.threads,
                    keep_model=args.keep_models,
                )  # fmt: skip
                specs.append(spec)
    return specs, skipped


# --- anchors -----------------------------------------------------------------------------------------------------------


def load_anchors(path: Path = ANCHORS_FILE) -> list[dict[str, Any]]:
    """
    The published anchors: one dict per (task, algorithm, seed, step) with ``env`` (the suite's id), ``algorithm``,
    ``seed``, ``step`` (agent steps with action repeat 2) and ``episode_reward``.
    """
    with open(path, encoding="utf-8", newline="") as file:
        return [
            {
                "env": ANCHOR_TASKS[row["task"]],
                "algorithm": row["algorithm"],
                "seed": int(row["seed"]),
                "step": int(row["step"]),
                "episode_reward": float(row["episode_reward"]),
            }
            for row in csv.DictReader(file)
        ]


def anchor_curves(anchors: Sequence[dict[str, Any]], env_id: str) -> dict[str, dict[str, Any]]:
    """Per published algorithm on a task: ``seeds``, and ``steps`` with the ``mean`` reward over seeds at each."""
    curves: dict[str, dict[str, Any]] = {}
    for algorithm in dict.fromkeys(a["algorithm"] for a in anchors if a["env"] == env_id):
        rows = [a for a in anchors if a["env"] == env_id and a["algorithm"] == algorithm]
        steps = sorted({a["step"] for a in rows})
        curves[algorithm] = {
            "label": ANCHOR_LABELS.get(algorithm, algorithm),
            "seeds": len({a["seed"] for a in rows}),
            "steps": steps,
            "mean": [float(np.mean([a["episode_reward"] for a in rows if a["step"] == s])) for s in steps],
            "per_seed": {s: [a["episode_reward"] for a in rows if a["step"] == s] for s in steps},
        }
    return curves


# --- summary -----------------------------------------------------------------------------------------------------------


def eval_at(record: dict[str, Any], step: int) -> dict[str, Any] | None:
    """The evaluation of a run at ``step`` (``None`` if it has none there)."""
    return next((e for e in record["evals"] if e["step"] == step), None)


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if len(values) else None


def summarize(
    records: Sequence[dict[str, Any]], env_id: str, algos: Sequence[str], steps_scale: float = 1.0
) -> list[dict[str, Any]]:
    """
    One row per algorithm on a task: the final evaluation return per seed, its mean and standard deviation over
    seeds, its interquartile mean with a 95% bootstrap interval, the mean return at each anchor step (scaled), the
    mean wall clock per run and the training seconds per 1,000 steps (evaluations left out).
    """
    rows = []
    for algo in algos:
        runs = sorted((r for r in records if r["env"] == env_id and r["algo"] == algo), key=lambda r: r["seed"])
        if not runs:
            continue
        finals = [r["evals"][-1]["mean_return"] for r in runs]
        stats = aggregate(finals)
        at_steps = {}
        for step in ANCHOR_STEPS if env_id in DMC_TASKS else ():
            values = [e["mean_return"] for e in (eval_at(r, scaled(step, steps_scale)) for r in runs) if e is not None]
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
    """The reference rows of a task: each published algorithm's seeds and mean at the anchor steps."""
    return [
        {
            "algorithm": algorithm,
            "label": curve["label"],
            "seeds": curve["seeds"],
            "mean_at_step": {
                str(s): (curve["mean"][curve["steps"].index(s)] if s in curve["steps"] else None) for s in ANCHOR_STEPS
            },
        }
        for algorithm, curve in anchor_curves(anchors, env_id).items()
    ]


def check_target(
    target: Target, records: Sequence[dict[str, Any]], algo: str = "pip", steps_scale: float = 1.0
) -> dict[str, Any]:
    """
    A target against the runs of ``algo``: the evaluation return of each seed at the target's (scaled) step, the mean,
    the lowest evaluation episode of the last ``floor_evals`` evaluations, and ``result``: ``"met"``, ``"missed"`` or
    ``"not measured"`` (no run, or a run without an evaluation at that step).
    """
    step = scaled(target.steps, steps_scale)
    runs = sorted((r for r in records if r["env"] == target.env_id and r["algo"] == algo), key=lambda r: r["seed"])
    at_step = [eval_at(r, step) for r in runs]
    check: dict[str, Any] = {
        "env": target.env_id,
        "algo": algo,
        "steps": step,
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
        last = [e for r in runs for e in [e for e in r["evals"] if e["step"] <= step][-target.floor_evals :]]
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


def task_table(rows: Sequence[dict[str, Any]], refs: Sequence[dict[str, Any]], env_id: str, steps_scale: float) -> str:
    """A task's table: one row per algorithm, then the published reference rows (DeepMind Control tasks)."""
    anchor_steps = ANCHOR_STEPS if env_id in DMC_TASKS else ()
    header = [
        "algorithm", "seeds", "final eval return (mean +- std over seeds)", "IQM [95% CI]",
        *[f"eval return at {_steps_text(s, steps_scale)} steps" for s in anchor_steps],
        "wall clock per run (s)", "training s per 1,000 steps",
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
    for ref in refs:
        values = [format_value(ref["mean_at_step"][str(s)]) for s in anchor_steps]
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
        return "-"
    per_seed = ", ".join(format_value(v) for v in check["per_seed"])
    measured = f"{check['mean']:.1f} (per seed {per_seed})"
    if check["lowest_episode"] is not None:
        measured += f"; lowest episode {check['lowest_episode']:.1f}"
    return measured


def targets_table(checks: Sequence[dict[str, Any]]) -> str:
    """The targets of PIP with the measured values and whether each is met."""
    lines = []
    for check in checks:
        budget = f"{check['episodes']:,} episodes" if "episodes" in check else f"{check['steps']:,}"
        lines.append([check["env"], budget, check["target"], _measured_text(check), check["result"]])
    algo = checks[0]["algo"] if checks else "pip"
    return markdown_table(["task", "steps or episodes", f"target of {algo}", "measured", "result"], lines)


def summary_markdown(result: dict[str, Any]) -> str:
    """``summary.md``: a table per task and the targets."""
    scale = result["settings"]["steps_scale"]
    text = ["# Task suite\n"]
    if scale != 1:
        text.append(f"Every step count is scaled by --steps-scale {scale:g} (a smoke test, not the suite's budgets).\n")
    for env_id, task in result["tasks"].items():
        text.append(
            f"## {env_id}\n\n{task['steps']:,} environment steps, evaluated every {task['eval_every_steps']:,} steps on "
            f"{task['eval_episodes']} episode{'s' if task['eval_episodes'] > 1 else ''}.\n"
        )
        text.append(task_table(task["rows"], task["references"], env_id, scale))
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
) -> None:
    """Evaluation return vs. environment steps: mean over seeds with a min-max band, anchors dashed, target dotted."""
    styles = {algo: {"color": f"C{i}"} for i, algo in enumerate(ALGOS)}
    fig, axes = new_figure(width=7, height=4.2)
    ax = axes[0, 0]
    groups = group(results, env_id, algos)
    plot_groups(ax, groups, lambda r: r.eval_curve("return", "steps"), styles, marker=".", band=(0, 100))
    for i, curve in enumerate(anchor_curves(anchors, env_id).values()):  # at the anchor steps, the seeds' range as bars
        steps = [s for s in curve["steps"] if s in ANCHOR_STEPS]
        mean = np.asarray([curve["mean"][curve["steps"].index(s)] for s in steps])
        low, high = (np.asarray([f(curve["per_seed"][s]) for s in steps]) for f in (min, max))
        ax.errorbar(
            [scaled(s, steps_scale) for s in steps], mean, yerr=(mean - low, high - mean), linestyle="--", marker="o",
            capsize=3, color=f"C{len(ALGOS) + i}", label=f"{curve['label']} ({curve['seeds']} seeds)",
        )  # fmt: skip
    for target in TARGETS:
        if target.env_id == env_id:
            label = f"target of pip ({target.threshold:g})"
            ax.axhline(target.threshold, color="grey", linestyle=":", linewidth=1, label=label)
    title = env_id + ("" if steps_scale == 1 else f" (steps x {steps_scale:g})")
    finish_axes(ax, "environment steps", "evaluation return", title)
    save_figure(fig, path)


def targets_of(records: Sequence[dict[str, Any]], args: argparse.Namespace) -> list[dict[str, Any]]:
    """The checks of every target of the tasks run: in steps (:data:`TARGETS`), then in episodes (:data:`EPISODE_TARGETS`)."""
    checks = [check_target(t, records, steps_scale=args.steps_scale) for t in TARGETS if t.env_id in args.tasks]
    return checks + [
        check_episode_target(t, records, steps_scale=args.steps_scale) for t in EPISODE_TARGETS if t.env_id in args.tasks
    ]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS, help="tasks (default: all six)")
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
        steps, every, episodes = eval_schedule(args, TASKS[env_id])
        figure = out / f"{env_id}.png"
        plot_task(results, env_id, args.algos, anchors, figure, args.steps_scale)
        tasks[env_id] = {
            "steps": steps,
            "eval_every_steps": every,
            "eval_episodes": episodes,
            "rows": summarize(records, env_id, args.algos, args.steps_scale),
            "references": references(anchors, env_id),
            "figure": str(figure),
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
