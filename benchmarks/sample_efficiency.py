"""Sample-efficiency benchmark: PIP against SAC, TD3 and CACLA, side by side, on the sparse-reward environments.

A configuration of the experiment pipeline (sb3_pip.experiments): every (algorithm, environment, seed) is a run
trained in-process for ``--episodes`` episodes; every ``--eval-every`` training episodes (after the updates that
follow the episode) SB3's ``evaluate_policy`` runs ``--eval-episodes`` noise-free episodes (``deterministic=True``)
and records the success rate (``info["is_success"]`` at the episode's last step) and the mean return.
SparsePendulum-v0 is evaluated on the swing-up (``reset_mode="lower_half"``: a start in the lower half at zero
velocity), ContinuousGridWorld-v0 from uniform starts. The evaluation episodes start from the same states at every
evaluation point (seeded resets).

Algorithms (``--algos``):

* ``pip-learned``  PIP with the settings sb3-pip ships, ``zoo_configs/pip.yml`` (chosen by this benchmark; see
  docs/results.md): a learned dynamics model fitted on the first ``learning_starts`` random steps.
* ``pip-perfect``  the same with the perfect (true) dynamics model and ``learning_starts=0`` (no world model to fit).
* ``pip-paper``    PIP with the paper's settings, ``zoo_configs/pip_paper.yml`` (Table I of Wulur et al., 2021), learned
  model.
* ``sac``          Stable-Baselines3's SAC with its defaults (plain MLP 256-256) and the paper's gamma 0.95.
* ``td3``          Stable-Baselines3's TD3 with its defaults, gamma 0.95 and Gaussian exploration noise of standard
  deviation 0.5 in SB3's scaled action units [-1, 1].
* ``sac-zoo``, ``td3-zoo``, ``cacla-zoo``  the bundled rl-zoo configurations (``zoo_configs/<algo>.yml``, resolved by
  :func:`sb3_pip.zoo.config_path`; ``policy_kwargs`` strings are evaluated with the names of
  :data:`sb3_pip.zoo.ZOO_NAMES`, as ``sb3-pip train`` does). td3-zoo and cacla-zoo are the paper's Table I baselines;
  sac.yml is SB3's defaults with gamma 0.95, i.e. the same as ``sac``.

``--pip-net-arch`` replaces the critic's hidden layers of the PIP variants (e.g. ``--pip-net-arch 64 64 32``) and
``--pip-kwargs '{"gradient_steps": 1}'`` (JSON) overrides any other PIP argument of pip-learned and pip-perfect.

Per (algorithm, environment) the summary gives the first episode count at which the evaluation success rate reaches
``--threshold`` (90%; mean, min and max over the seeds that reached it, and how many did), the final success rate and
return, the mean training return over the last 10% of episodes, and the first episode at which the mean training
return over the last ``--return-window`` episodes (50) reaches ``--return-target`` (ContinuousGridWorld-v0: 12 within
400 episodes is this project's target; the optimum is about 13).

Resumable: each run writes ``<algo>__<env>__seed<k>.json`` into ``--out`` when it finishes (while it trains it keeps
a checkpoint after each evaluation in ``<file>.checkpoint/`` beside it, and a run that was stopped goes on from there
when the command runs again); a run whose file exists with the same settings is not rerun (``--force`` reruns it),
one with other settings is rerun. The settings compared are the command-line ones: after editing a bundled
configuration (``zoo_configs/*.yml``), pass ``--force`` or delete the affected files. ``--plot-only`` trains nothing
and summarizes the per-run files in ``--out`` of the runs asked for. ``summary.json`` (also printed on stdout) and
the figure ``sample_efficiency.png`` (evaluation success rate and the moving average of the training return vs.
training episodes, one column per environment, mean over seeds with a min-max band) and ``summary.md`` (the summary
as a Markdown table) are written from the per-run files. ``--jobs`` runs train in parallel processes; each uses one
torch thread (``--threads`` sets the count; ``--keep-models`` saves each trained model beside its file).
``--launcher ray`` runs them as Ray tasks on a Ray cluster (``--address``; docs/cluster.md).

    # a quick look
    python benchmarks/sample_efficiency.py --algos pip-perfect sac --envs ContinuousGridWorld-v0 --episodes 50 --seeds 1
    # the command behind docs/results.md
    python benchmarks/sample_efficiency.py --episodes 400 --episodes-per-env SparsePendulum-v0=250 \
        --exclude td3-zoo@SparsePendulum-v0 --seeds 3 --jobs 2 --eval-episodes 10
    # an ablation: PIP with the paper's one critic update per episode
    python benchmarks/sample_efficiency.py --algos pip-perfect --pip-kwargs '{"gradient_steps": 1}' --out /tmp/gs1
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from sb3_pip.experiments import AlgoConfig, RunResult, RunSpec, report, reuse_or_run
from sb3_pip.experiments.arguments import (
    add_launcher_arguments,
    add_output_arguments,
    add_run_arguments,
    episodes_per_env,
    json_object,
    key_value,
    make_launcher,
)
from sb3_pip.experiments.plots import finish_axes, new_figure, plot_groups, save_figure
from sb3_pip.experiments.records import group
from sb3_pip.experiments.stats import final_mean, first_reaching, first_return_reaching
from sb3_pip.experiments.tables import format_value, markdown_table

ENVS = ("SparsePendulum-v0", "ContinuousGridWorld-v0")
ALGOS = ("pip-learned", "pip-perfect", "pip-paper", "sac", "td3", "sac-zoo", "td3-zoo", "cacla-zoo")
# the default selection: sac-zoo is the same as sac, and pip-paper (1024-512-256 critic) is slow on the pendulum
DEFAULT_ALGOS = ("pip-learned", "pip-perfect", "sac", "td3", "td3-zoo", "cacla-zoo")
# mean training return (over --return-window episodes) to reach, per environment: 12 within 400 episodes
RETURN_TARGETS = {"ContinuousGridWorld-v0": 12.0}
DEFAULT_OUT = "benchmarks/results/sample_efficiency"
# settings a finished run's file must match to be reused
RUN_KEYS = ("algo", "env", "seed", "episodes", "eval_every", "eval_episodes", "pip_net_arch", "pip_kwargs", "device")
# the per-episode curves of a record, left out of summary.json
CURVES = ("train_returns", "train_lengths", "train_successes")
WHOLE = "{:.0f}"  # the format of episode counts and seconds in summary.md


def algo_config(algo: str, pip_net_arch: list[int] | None = None, pip_kwargs: dict[str, Any] | None = None) -> AlgoConfig:
    """
    The algorithm configuration of a ``--algos`` name.

    :param algo: one of :data:`ALGOS`
    :param pip_net_arch: hidden layers of PIP's critic (every PIP variant), merged into its ``policy_kwargs``
    :param pip_kwargs: PIP arguments overriding the configuration's (pip-learned and pip-perfect)
    """
    from sb3_pip.zoo import config_path

    if algo == "sac":
        return AlgoConfig("sac", hyperparams={"gamma": 0.95})
    if algo == "td3":
        return AlgoConfig("td3", hyperparams={"gamma": 0.95, "noise_type": "normal", "noise_std": 0.5})
    if not algo.startswith("pip"):
        name = algo.removesuffix("-zoo")
        return AlgoConfig(name, str(config_path(name)))
    hyperparams = {"dynamics_model": "perfect", "learning_starts": 0} if algo == "pip-perfect" else {}  # no model to fit
    if algo != "pip-paper":
        hyperparams.update(pip_kwargs or {})
    policy_kwargs = {"net_arch": list(pip_net_arch)} if pip_net_arch else {}
    return AlgoConfig("pip", str(config_path("pip_paper" if algo == "pip-paper" else "pip")), hyperparams, policy_kwargs)


def run_file(out: str | Path, algo: str, env_id: str, seed: int) -> Path:
    return Path(out) / f"{algo}__{env_id}__seed{seed}.json"


def run_spec(args: argparse.Namespace, algo: str, env_id: str, seed: int, episodes: int) -> RunSpec:
    """The run of (``algo``, ``env_id``, ``seed``) with the settings of the command line ``args``."""
    pip_net_arch = args.pip_net_arch if algo.startswith("pip") else None
    pip_kwargs = args.pip_kwargs if algo in ("pip-learned", "pip-perfect") else None
    settings = dict(
        algo=algo, env=env_id, seed=seed, episodes=episodes, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
        pip_net_arch=pip_net_arch, pip_kwargs=pip_kwargs, device=args.device,
    )  # fmt: skip
    return RunSpec(
        algo, env_id, seed, episodes, args.eval_every, args.eval_episodes, algo_config(algo, pip_net_arch, pip_kwargs),
        run_file(args.out, algo, env_id, seed), device=args.device, settings=settings, threads=args.threads,
        keep_model=args.keep_models,
    )  # fmt: skip


def _spread(values: list[int | None]) -> dict[str, Any]:
    """How many of the per-seed episode counts ``values`` are not ``None`` (reached), and their mean, min and max."""
    reached = [v for v in values if v is not None]
    return {
        "seeds_reaching": len(reached),
        "mean": float(np.mean(reached)) if reached else None,
        "min": min(reached) if reached else None,
        "max": max(reached) if reached else None,
    }


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def summarize(
    results: list[RunResult], algos: list[str], envs: list[str], threshold: float, window: int = 50
) -> list[dict[str, Any]]:
    """One row per (environment, algorithm): episodes to ``threshold`` and to the return target, final values (means)."""
    summary = []
    for env_id in envs:
        for algo, runs in group(results, env_id, algos).items():
            firsts = [first_reaching(*r.eval_curve("success"), threshold) for r in runs]
            final_rates = [r.eval_curve("success")[1][-1] for r in runs if len(r.eval_curve("success")[1])]
            spread = _spread(firsts)
            row = {
                "algo": algo,
                "env": env_id,
                "seeds": len(runs),
                "threshold": threshold,
                "episodes_to_threshold": firsts,
                "seeds_reaching_threshold": spread["seeds_reaching"],
                "episodes_to_threshold_mean": spread["mean"],
                "episodes_to_threshold_min": spread["min"],
                "episodes_to_threshold_max": spread["max"],
                "final_success_rate_mean": _mean(final_rates),
                "final_return_mean": _mean([r.eval_returns[-1] for r in runs if len(r.eval_returns)]),
                "train_return_last10pct_mean": _mean([final_mean(r.train_returns) for r in runs]),
                "wall_clock_s_mean": _mean([r.wall_clock_s for r in runs]),
            }
            if env_id in RETURN_TARGETS:
                target = RETURN_TARGETS[env_id]
                firsts = [first_return_reaching(r.train_returns, target, window) for r in runs]
                spread = _spread(firsts)
                row.update(
                    return_target=target,
                    return_window=window,
                    episodes_to_return_target=firsts,
                    seeds_reaching_return_target=spread["seeds_reaching"],
                    episodes_to_return_target_mean=spread["mean"],
                    episodes_to_return_target_min=spread["min"],
                    episodes_to_return_target_max=spread["max"],
                )
            summary.append(row)
    return summary


def plot(results: list[RunResult], algos: list[str], envs: list[str], threshold: float, path: Path, window: int = 50) -> None:
    """
    Top row: evaluation success rate vs. training episodes; bottom row: training return averaged over the last
    ``window`` episodes. One column per environment, mean over seeds with a min-max band.
    """
    styles = {algo: {"color": f"C{i}"} for i, algo in enumerate(algos)}
    fig, axes = new_figure(2, len(envs), width=6, height=4)
    for col, env_id in enumerate(envs):
        groups = group(results, env_id, algos)
        ax = axes[0, col]
        plot_groups(ax, groups, lambda r: r.eval_curve("success"), styles, marker=".", band=(0, 100))
        ax.axhline(threshold, color="grey", linestyle="--", linewidth=0.8)
        title = env_id + (" (swing-up from the lower half)" if env_id == "SparsePendulum-v0" else "")
        finish_axes(ax, "training episodes", "evaluation success rate", title, ylim=(-0.02, 1.02))
        ax = axes[1, col]
        long_enough = {algo: [r for r in runs if len(r.train_returns) >= window] for algo, runs in groups.items()}
        plot_groups(ax, long_enough, lambda r: tuple(v[window - 1 :] for v in r.training_curve(window)), styles, band=(0, 100))
        if env_id in RETURN_TARGETS:
            ax.axhline(RETURN_TARGETS[env_id], color="grey", linestyle="--", linewidth=0.8)
        finish_axes(ax, "training episodes", f"training return (mean of the last {window} episodes)")
    save_figure(fig, path)


def summary_table(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (one row per algorithm and environment)."""
    header = [
        "env", "algorithm", "seeds", "episodes to 90% eval success: per seed (mean)", "final eval success",
        "final eval return", "train return, last 10%", "episodes to train return target: per seed (mean)",
        "wall clock per run (s)",
    ]  # fmt: skip
    rows = []
    for row in summary:
        firsts = ", ".join(map(format_value, row["episodes_to_threshold"]))
        target = "-"
        if "return_target" in row:
            per_seed = ", ".join(map(format_value, row["episodes_to_return_target"]))
            target = f"{per_seed} ({format_value(row['episodes_to_return_target_mean'], WHOLE)}) for {row['return_target']:g}"
        rows.append(
            [
                row["env"], row["algo"], str(row["seeds"]),
                f"{firsts} ({format_value(row['episodes_to_threshold_mean'], WHOLE)})",
                format_value(row["final_success_rate_mean"], "{:.2f}"), format_value(row["final_return_mean"]),
                format_value(row["train_return_last10pct_mean"]), target, format_value(row["wall_clock_s_mean"], WHOLE),
            ]
        )  # fmt: skip
    return markdown_table(header, rows)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--algos", nargs="+", default=list(DEFAULT_ALGOS), choices=ALGOS, help=f"algorithms ({' '.join(DEFAULT_ALGOS)})"
    )
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS, help="environments (default: both)")
    parser.add_argument("--episodes", type=int, default=400, help="training episodes per run (default 400)")
    parser.add_argument(
        "--episodes-per-env",
        nargs="+",
        type=key_value("ENV=N"),
        default=[],
        metavar="ENV=N",
        help="training episodes of one environment, overriding --episodes, e.g. SparsePendulum-v0=250",
    )
    parser.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="ALGO@ENV",
        help="(algorithm, environment) pairs not to run, e.g. td3-zoo@SparsePendulum-v0",
    )
    parser.add_argument("--seeds", type=int, default=3, help="number of seeds, 0 .. N-1 (default 3)")
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes with --launcher local (default 2)")
    add_launcher_arguments(parser)
    add_run_arguments(parser)
    parser.add_argument("--eval-every", type=int, default=10, help="evaluate every N training episodes (default 10)")
    parser.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation (default 20)")
    parser.add_argument("--threshold", type=float, default=0.9, help="success rate to reach (default 0.9)")
    parser.add_argument(
        "--pip-net-arch",
        type=int,
        nargs="+",
        default=None,
        metavar="UNITS",
        help="hidden layers of PIP's critic (every PIP variant), overriding the configuration's (pip.yml: 256 256 on the "
        "pendulum and 64 64 32 on the grid world; Table I: 1024 512 256 and 64 64 32)",
    )
    parser.add_argument(
        "--pip-kwargs",
        type=json_object,
        default=None,
        metavar="JSON",
        help="a JSON object of PIP arguments overriding the shipped defaults of pip-learned and pip-perfect, "
        """e.g. '{"gradient_steps": 1}'""",
    )
    parser.add_argument(
        "--return-window", type=int, default=50, help="episodes averaged for the training-return target (default 50)"
    )
    add_output_arguments(parser, DEFAULT_OUT, "summary and figure")
    return parser


def main(argv: list[str] | None = None) -> dict[str, Any]:
    parser = _parser()
    args = parser.parse_args(argv)
    for item in args.exclude:
        algo, _, env_id = item.partition("@")
        if algo not in ALGOS or env_id not in ENVS:
            parser.error(f"--exclude takes ALGO@ENV with ALGO one of {', '.join(ALGOS)} and ENV one of {', '.join(ENVS)}")
    for name in ("episodes", "seeds", "jobs", "eval_every", "eval_episodes", "return_window"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    episodes = episodes_per_env(parser, args.episodes, args.episodes_per_env, ENVS)
    launcher = make_launcher(parser, args)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    specs = [
        run_spec(args, algo, env_id, seed, episodes[env_id])
        for env_id in args.envs
        for algo in args.algos
        for seed in range(args.seeds)
        if f"{algo}@{env_id}" not in args.exclude
    ]
    records, runs, todo, failed = reuse_or_run(
        specs, launcher, args.force, args.plot_only, log=lambda line: print(line, file=sys.stderr)
    )
    results = [RunResult.from_record(record) for record in records]

    figure = out / "sample_efficiency.png"
    plot(results, args.algos, args.envs, args.threshold, figure, args.return_window)
    result = {
        "argv": sys.argv[1:] if argv is None else list(argv),
        "settings": {k: v for k, v in vars(args).items() if k not in ("force", "plot_only", "launcher", "address")},
        "summary": summarize(results, args.algos, args.envs, args.threshold, args.return_window),
        "runs": [{k: v for k, v in r.items() if k not in CURVES} for r in records],
        "ran": [spec.result_file.name for spec in todo],
        "reused": [spec.result_file.name for spec, _ in runs.reused],
        "figure": str(figure),
    }
    return report(out, summary_table(result["summary"]), result, failed)


if __name__ == "__main__":
    main()
