"""Results of ``sb3-pip reproduce``: the finished runs' data, the paper's claims, the tables and the figures."""

from __future__ import annotations

import datetime
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pip.reproduce.runs import DONE_FILE, ENVS, GRID, PAPER_EPISODES, PENDULUM, VARIANTS, find_run_dir, write_json
from sb3_pip.reproduce.stats import bootstrap_ci, iqm, mean_and_band, moving_average, smoothing_window, steps_to_episodes

#: Expected optimum of the mean return (SPEC section 1): training from random starts; evaluation from the lower half.
OPTIMUM = {GRID: {"train": 13.0}, PENDULUM: {"train": 70.0, "eval": 45.0}}
FIGURES = {GRID: "fig5_gridworld_training.png", PENDULUM: "fig6_pendulum_training.png"}
EVAL_FIGURE = "fig7_pendulum_evaluation.png"


# --- loading the finished runs --------------------------------------------------------------------------------------------


@dataclass
class RunData:
    """What a finished run logged: training episodes (Monitor) and evaluations (``evaluations.npz``)."""

    variant: str
    env_id: str
    seed: int
    wall_clock_s: float
    rewards: np.ndarray
    successes: np.ndarray | None
    eval_episodes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_returns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    eval_successes: np.ndarray | None = None

    def metrics(self) -> dict[str, float | None]:
        n = len(self.rewards)
        last = max(1, math.ceil(0.1 * n))
        first_success = None
        if self.successes is not None and self.successes.any():
            first_success = int(np.argmax(self.successes)) + 1
        metrics: dict[str, float | None] = {
            "final_train_return": float(self.rewards[-last:].mean()),
            "early_train_return": float(self.rewards[: PAPER_EPISODES // 10].mean()),
            "max_train_return_smoothed": float(moving_average(self.rewards, smoothing_window(n)).max()),
            "first_train_success": first_success,
            "final_eval_return": None,
            "max_eval_return": None,
            "final_eval_success": None,
            "first_eval_success": None,
            "wall_clock_min": self.wall_clock_s / 60,
        }
        if len(self.eval_returns):
            metrics["final_eval_return"] = float(self.eval_returns[-1])
            metrics["max_eval_return"] = float(self.eval_returns.max())
        if self.eval_successes is not None and len(self.eval_successes):
            metrics["final_eval_success"] = float(self.eval_successes[-1])
            reached = np.flatnonzero(self.eval_successes > 0)
            metrics["first_eval_success"] = float(self.eval_episodes[reached[0]]) if len(reached) else None
        return metrics


def load_finished(log_folder: Path) -> list[RunData]:
    """Every finished run under ``log_folder`` (those with ``done.json``)."""
    from stable_baselines3.common.monitor import load_results

    runs = []
    for marker in sorted(log_folder.glob(f"*/*/seed*/{DONE_FILE}")):
        done = json.loads(marker.read_text())
        if done.get("variant") not in VARIANTS:
            continue
        run_dir = find_run_dir(marker.parent, done["variant"], done["env"])
        if run_dir is None:
            continue
        monitor = load_results(str(run_dir))
        successes = monitor["is_success"].to_numpy(dtype=bool) if "is_success" in monitor else None
        data = RunData(
            done["variant"], done["env"], done["seed"], done["wall_clock_s"], monitor["r"].to_numpy(float), successes
        )
        evaluations = run_dir / "evaluations.npz"
        if evaluations.is_file():
            with np.load(evaluations) as npz:
                data.eval_episodes = steps_to_episodes(npz["timesteps"], monitor["l"].to_numpy())
                data.eval_returns = npz["results"].mean(axis=1)
                if "successes" in npz.files and npz["successes"].size:
                    data.eval_successes = npz["successes"].mean(axis=1)
        runs.append(data)
    return runs


# --- the paper's claims (SPEC section 5) ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Claim:
    """
    A claim of the paper about one (algorithm, environment) row and how the numbers can test it.

    ``metric op threshold`` over the seeds' 95% CI, where ``threshold`` is a number or the variants the row must beat;
    ``needs_episodes``: the run length at which the paper reports it (shorter runs cannot test it), unless
    ``throughout`` (the claim covers every episode, so a shorter run tests its beginning).
    """

    text: str
    metric: str | None = None
    op: str = ">"
    threshold: float | tuple[str, ...] = 0.0
    needs_episodes: int = PAPER_EPISODES
    throughout: bool = False


_PIP_FIG7 = (
    Claim("Fig. 7: learns the swing-up (steep rise at episodes 2500-4000)", "final_eval_success", ">", 0.0, 4000),
    Claim("Fig. 7: converges near the optimum 45 (tested as eval return > 36)", "final_eval_return", ">", 36.0),
)
CLAIMS: dict[tuple[str, str], tuple[Claim, ...]] = {
    ("pip-learned", GRID): (
        Claim("Fig. 5: ends above 10", "final_train_return", ">", 10.0),
        # the mean training return over the first 2000 episodes (or all, in a shorter run): a shorter run tests the lead
        # over its own length
        Claim(
            "Fig. 5: ahead of TD3 and CACLA early (mean training return, first 2000 episodes)",
            "early_train_return",
            ">",
            ("td3", "cacla"),
            throughout=True,
        ),
    ),
    ("pip-perfect", GRID): (Claim("not in Fig. 5 (the paper ran PIP with the learned model there)"),),
    ("td3", GRID): (Claim("Fig. 5: ends above 10", "final_train_return", ">", 10.0),),
    ("cacla", GRID): (Claim("Fig. 5: ends below 8", "final_train_return", "<", 8.0),),
    ("sac", GRID): (Claim("not a baseline of the paper"),),
    ("pip-learned", PENDULUM): (
        Claim("Fig. 6: best training return of PIP, CACLA, TD3", "final_train_return", ">", ("cacla", "td3")),
        *_PIP_FIG7,
    ),
    ("pip-perfect", PENDULUM): (Claim("Fig. 6: similar to PIP with the learned model (not checked)"), *_PIP_FIG7),
    ("cacla", PENDULUM): (
        Claim("Fig. 6: training return above 30 after 5000 episodes", "final_train_return", ">", 30.0, 5000),
        Claim("Fig. 7: eval return 0 throughout (never swings up)", "max_eval_return", "<=", 0.0, throughout=True),
    ),
    ("td3", PENDULUM): (
        Claim("Fig. 6: training return below 10 throughout", "max_train_return_smoothed", "<", 10.0, throughout=True),
        Claim("Fig. 7: eval return 0 throughout (never swings up)", "max_eval_return", "<=", 0.0, throughout=True),
    ),
    ("sac", PENDULUM): (Claim("not a baseline of the paper"),),
}


def _compare(op: str, low: float, high: float, other_low: float, other_high: float) -> bool | None:
    """True: ``[low, high] op [other_low, other_high]`` holds for the whole intervals; False: it fails; None: overlap."""
    if op == ">":
        return True if low > other_high else False if high <= other_low else None
    if op == "<":
        return True if high < other_low else False if low >= other_high else None
    return True if high <= other_low else False if low > other_high else None  # "<="


def verdict(claim: Claim, row: dict[str, Any], rows: dict[str, dict[str, Any]]) -> str:
    """Whether ``claim`` holds for ``row``, given the other rows of its environment (by variant)."""
    if claim.metric is None:
        return "-"
    episodes = row["episodes"]
    if not claim.throughout and episodes < claim.needs_episodes:
        return f"not testable at this scale (the paper: at {claim.needs_episodes:,} episodes; ran {episodes:,})"
    stat = row["metrics"][claim.metric]
    if stat["iqm"] is None:
        return "no data"
    if isinstance(claim.threshold, tuple):
        missing = [
            name for name in claim.threshold if rows.get(name, {}).get("metrics", {}).get(claim.metric, {}).get("iqm") is None
        ]
        if missing:
            return f"not testable: run {' and '.join(missing)} too"
        results = [_compare(claim.op, *stat["ci"], *rows[name]["metrics"][claim.metric]["ci"]) for name in claim.threshold]
        result = False if False in results else None if None in results else True
        unclear = "inconclusive (95% CIs overlap)"
    else:
        result = _compare(claim.op, *stat["ci"], claim.threshold, claim.threshold)
        unclear = f"inconclusive (95% CI spans {claim.threshold:g})"
    text = {True: "holds", False: "does not hold", None: unclear}[result]
    if claim.throughout and result is not False and episodes < PAPER_EPISODES:
        text += f" over the {episodes:,} episodes run (the paper: {PAPER_EPISODES:,})"
    return text


# --- table and figures ---------------------------------------------------------------------------------------------------

COLUMNS = {  # metric -> (column title, format)
    "final_train_return": ("final training return", "{:.2f}"),
    "final_eval_return": ("final eval return", "{:.2f}"),
    "final_eval_success": ("eval success", "{:.2f}"),
    "first_train_success": ("first training success (episode)", "{:.0f}"),
    "first_eval_success": ("first eval success (episode)", "{:.0f}"),
    "wall_clock_min": ("wall-clock per run (min)", "{:.1f}"),
}


def summarize(runs: Sequence[RunData], reps: int = 2000) -> list[dict[str, Any]]:
    """One row per (environment, variant): each metric's per-seed values, IQM and 95% bootstrap CI, and the claims."""
    rows: list[dict[str, Any]] = []
    for env_id in ENVS:
        by_variant: dict[str, dict[str, Any]] = {}
        for name in VARIANTS:
            group = sorted((r for r in runs if r.env_id == env_id and r.variant == name), key=lambda r: r.seed)
            if not group:
                continue
            per_seed = [r.metrics() for r in group]
            metrics = {}
            for key in per_seed[0]:
                values = [m[key] for m in per_seed]
                present = [v for v in values if v is not None]
                ci = bootstrap_ci(present, reps=reps) if present else None
                metrics[key] = {
                    "iqm": float(iqm(present)) if present else None,
                    "ci": ci,
                    "per_seed": values,
                    "n": len(present),
                }
            row = {
                "env": env_id,
                "variant": name,
                "label": VARIANTS[name].label,
                "seeds": [r.seed for r in group],
                "episodes": min(len(r.rewards) for r in group),
                "metrics": metrics,
            }
            by_variant[name] = row
            rows.append(row)
        for name, row in by_variant.items():
            claims = CLAIMS.get((name, env_id), ())
            row["claims"] = [{"text": c.text, "verdict": verdict(c, row, by_variant)} for c in claims]
    return rows


def _cell(stat: dict[str, Any], fmt: str, count: bool) -> str:
    n_runs = len(stat["per_seed"])
    if stat["iqm"] is None:
        return f"never (0/{n_runs} runs)" if count else "n/a"
    text = f"{fmt.format(stat['iqm'])} [{fmt.format(stat['ci'][0])}, {fmt.format(stat['ci'][1])}]"
    return f"{text} ({stat['n']}/{n_runs} runs)" if count else text


def _numbered(items: Sequence[str]) -> str:
    """``"(1) a; (2) b"``, or the item alone when there is one."""
    return items[0] if len(items) == 1 else "; ".join(f"({i}) {item}" for i, item in enumerate(items, 1))


def write_table(rows: Sequence[dict[str, Any]], out: Path, log_folder: Path, reps: int, figures: Sequence[str]) -> None:
    """``results.md`` and ``results.json`` in ``out``."""
    header = [
        "env",
        "algorithm",
        "seeds",
        "episodes",
        *(title for title, _ in COLUMNS.values()),
        "paper's claim (SPEC section 5)",
        "holds at this scale?",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row["env"], row["label"], str(len(row["seeds"])), f"{row['episodes']:,}"]
        cells += [_cell(row["metrics"][key], fmt, key.startswith("first_")) for key, (_, fmt) in COLUMNS.items()]
        cells += [_numbered([c["text"] for c in row["claims"]]), _numbered([c["verdict"] for c in row["claims"]])]
        lines.append("| " + " | ".join(cells) + " |")
    text = [
        "# Reproduction of Wulur et al. (2021), Figs. 5-7",
        "",
        f"Generated by `sb3-pip reproduce` from the finished runs in `{log_folder}` "
        f"({datetime.datetime.now().isoformat(timespec='minutes')}). Each cell: interquartile mean over seeds "
        f"[95% percentile-bootstrap confidence interval, {reps} resamples]. Definitions: docs/reproduction.md.",
        "",
        *lines,
        "",
        *(f"![{name}]({name})" for name in figures),
        "",
    ]
    (out / "results.md").write_text("\n".join(text))
    statistics = {
        "aggregate": "interquartile mean over seeds",
        "ci": "95% percentile bootstrap over seeds",
        "reps": reps,
        "seed": 0,
    }
    write_json(
        out / "results.json",
        {"log_folder": str(log_folder), "statistics": statistics, "figures": list(figures), "rows": list(rows)},
    )


def _band_plot(ax: Any, x: np.ndarray, curves: list[np.ndarray], label: str, color: str, marker: str | None = None) -> None:
    mean, low, high = mean_and_band(curves)
    x = x[: len(mean)]
    seeds = f"{len(curves)} seed" + ("s" if len(curves) > 1 else "")
    ax.plot(x, mean, color=color, marker=marker, markersize=3, label=f"{label} ({seeds})")
    ax.fill_between(x, low, high, color=color, alpha=0.2, linewidth=0)


def plot_training(runs: Sequence[RunData], env_id: str, path: Path) -> bool:
    """Fig. 5/6: smoothed training return per variant (mean over seeds, 5-95 percentile band); False if no runs."""
    from matplotlib.figure import Figure

    groups = {name: [r for r in runs if r.env_id == env_id and r.variant == name] for name in VARIANTS}
    groups = {name: group for name, group in groups.items() if group}
    if not groups:
        return False
    episodes = max(len(r.rewards) for group in groups.values() for r in group)
    window = smoothing_window(episodes)
    fig = Figure(figsize=(7, 4.2), layout="constrained")
    ax = fig.add_subplot()
    for name, group in groups.items():
        curves = [moving_average(r.rewards, window) for r in group]
        _band_plot(ax, np.arange(1, episodes + 1), curves, VARIANTS[name].label, VARIANTS[name].color)
    ax.axhline(OPTIMUM[env_id]["train"], color="grey", linestyle=":", label=f"expected optimum ({OPTIMUM[env_id]['train']:g})")
    ax.set(
        xlabel="episode",
        ylabel=f"episode reward (moving average, {window} episodes)",
        title=f"{env_id}: training (mean, 5-95 percentile band)",
    )
    ax.legend(fontsize="small")
    fig.savefig(path, dpi=120)
    return True


def plot_evaluation(runs: Sequence[RunData], env_id: str, path: Path) -> bool:
    """Fig. 7: evaluation return and success rate against training episodes; False if no run has evaluations."""
    from matplotlib.figure import Figure

    groups = {name: [r for r in runs if r.env_id == env_id and r.variant == name and len(r.eval_returns)] for name in VARIANTS}
    groups = {name: group for name, group in groups.items() if group}
    if not groups:
        return False
    fig = Figure(figsize=(7, 6), layout="constrained")
    ax_return, ax_success = fig.subplots(2, 1, sharex=True)
    for name, group in groups.items():
        x = min((r.eval_episodes for r in group), key=len)
        variant = VARIANTS[name]
        _band_plot(ax_return, x, [r.eval_returns for r in group], variant.label, variant.color, "o")
        with_success = [r.eval_successes for r in group if r.eval_successes is not None]
        if with_success:
            _band_plot(ax_success, x, with_success, variant.label, variant.color, "o")
    if "eval" in OPTIMUM[env_id]:
        ax_return.axhline(
            OPTIMUM[env_id]["eval"],
            color="grey",
            linestyle=":",
            label=f"optimum from the lower half ({OPTIMUM[env_id]['eval']:g})",
        )
    ax_return.set(ylabel="evaluation return", title=f"{env_id}: evaluation from the lower half at rest, no exploration")
    ax_success.set(xlabel="training episodes", ylabel="success rate", ylim=(-0.05, 1.05))
    ax_return.legend(fontsize="small")
    fig.savefig(path, dpi=120)
    return True


def report(log_folder: Path, out: Path, reps: int) -> list[dict[str, Any]]:
    """Figures and tables in ``out`` from the finished runs in ``log_folder``; the table's rows."""
    runs = load_finished(log_folder)
    if not runs:
        return []
    out.mkdir(parents=True, exist_ok=True)
    figures = [FIGURES[env_id] for env_id in ENVS if plot_training(runs, env_id, out / FIGURES[env_id])]
    if plot_evaluation(runs, PENDULUM, out / EVAL_FIGURE):
        figures.append(EVAL_FIGURE)
    rows = summarize(runs, reps)
    write_table(rows, out, log_folder, reps, figures)
    return rows
