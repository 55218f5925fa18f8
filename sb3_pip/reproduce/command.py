"""The command line of ``sb3-pip reproduce`` (:func:`reproduce_main`)."""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sb3_pip.reproduce.results import report
from sb3_pip.reproduce.runs import ENVS, PAPER_EPISODES, PAPER_EVAL_EVERY, VARIANTS, Run, execute, plan_runs


def _positive(kind: type) -> Callable[[str], Any]:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value

    return parse


def _key_value(form: str) -> Callable[[str], tuple[str, str]]:
    def parse(text: str) -> tuple[str, str]:
        key, sep, value = text.partition("=")
        if not sep or not key or not value:
            raise argparse.ArgumentTypeError(f"must be {form}, got {text!r}")
        return key, value

    return parse


_EPILOG = """\
examples:
  sb3-pip reproduce --dry-run                                    # the paper's full scale: print the 30 runs
  sb3-pip reproduce --scale 0.05 --episodes-per-env SparsePendulum-v0=300 --seeds 3 --jobs 2
  sb3-pip reproduce --plot-only                                  # figures and tables from the finished runs

Each run is 'sb3-pip train' (rl-zoo's train with the bundled Table I configurations) in a subprocess, in
<log-folder>/<algorithm>/<env>/seed<k>/ with its output in train.log; a finished run (done.json) is reused, an
unfinished folder is removed and trained again. Pendulum runs are evaluated from the lower half at rest
(--eval-env-kwargs reset_mode:'lower_half'). See docs/reproduction.md.
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-pip reproduce",
        description="Run the experiments of Wulur et al. (2021), Figs. 5-7, through rl-zoo; write the figures and a\n"
        "results table (interquartile means over seeds with 95% bootstrap CIs, beside the paper's claims).",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--algos",
        nargs="+",
        choices=list(VARIANTS),
        default=list(VARIANTS),
        metavar="ALGO",
        help=f"algorithms to run (default: all): {', '.join(VARIANTS)}; pip-perfect is PIP with "
        "-params dynamics_model:'perfect' learning_starts:0",
    )
    parser.add_argument(
        "--envs",
        nargs="+",
        choices=ENVS,
        default=list(ENVS),
        metavar="ENV",
        help=f"environments (default: both): {', '.join(ENVS)}",
    )
    parser.add_argument("--seeds", metavar="N", type=_positive(int), default=3, help="seeds 0..N-1 per run (default: 3)")
    parser.add_argument(
        "--jobs",
        metavar="N",
        type=_positive(int),
        default=1,
        help="training subprocesses at a time (default: 1; each uses one PyTorch thread)",
    )
    parser.add_argument(
        "--scale",
        metavar="FRACTION",
        type=_positive(float),
        default=1.0,
        help=f"fraction of the paper's {PAPER_EPISODES:,} episodes (default: 1.0); "
        "n_timesteps = round(scale * 20000) * max_episode_steps",
    )
    parser.add_argument(
        "--episodes",
        metavar="N",
        type=_positive(int),
        default=None,
        help="episodes per run in both environments (overrides --scale)",
    )
    parser.add_argument(
        "--episodes-per-env",
        type=_key_value("ENV=N"),
        action="append",
        default=[],
        metavar="ENV=N",
        help="episodes for one environment (overrides --episodes and --scale; repeatable)",
    )
    parser.add_argument(
        "--eval-every",
        type=_positive(int),
        default=None,
        metavar="EPISODES",
        help="training episodes between evaluations (default: the paper's 1000 of 20,000 scaled, "
        "i.e. episodes / 20, at least 1)",
    )
    parser.add_argument(
        "--eval-episodes",
        metavar="N",
        type=_positive(int),
        default=10,
        help="episodes per evaluation (default: 10)",
    )
    parser.add_argument(
        "--log-folder",
        metavar="DIR",
        type=Path,
        default=Path("logs/reproduce"),
        help="where the runs go (default: logs/reproduce)",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        type=Path,
        default=Path("reproduce_results"),
        help="folder of the figures, results.md and results.json (default: reproduce_results)",
    )
    parser.add_argument(
        "--conf",
        type=_key_value("ALGO=FILE"),
        action="append",
        default=[],
        metavar="ALGO=FILE",
        help="an rl-zoo configuration file for pip, cacla, td3 or sac instead of the bundled one (repeatable; "
        "the default for pip is the bundled pip_paper.yml, Table I of the paper)",
    )
    parser.add_argument(
        "--bootstrap-reps",
        metavar="N",
        type=_positive(int),
        default=2000,
        help="bootstrap resamples of the confidence intervals (default: 2000)",
    )
    parser.add_argument(
        "--plot-only",
        action="store_true",
        help="train nothing: figures and tables from every finished run in --log-folder (other options ignored)",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the runs, whether they finished, and their commands; train nothing"
    )
    return parser


def _episodes(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict[str, int]:
    per_env = dict(args.episodes_per_env)
    for env_id, value in per_env.items():
        if env_id not in ENVS:
            parser.error(f"--episodes-per-env: unknown environment {env_id!r}; use one of {', '.join(ENVS)}")
        if not value.isdigit() or int(value) < 1:
            parser.error(f"--episodes-per-env {env_id}={value}: the episode count must be a positive integer")
    base = args.episodes if args.episodes is not None else round(args.scale * PAPER_EPISODES)
    if base < 1 and not set(args.envs) <= set(per_env):
        parser.error(
            f"--scale {args.scale} gives 0 episodes; use --scale >= {1 / PAPER_EPISODES:g} (one episode) or --episodes N"
        )
    return {env_id: int(per_env.get(env_id, base)) for env_id in ENVS}


def reproduce_main(argv: Sequence[str] | None = None) -> int:
    """
    ``sb3-pip reproduce``: train what is missing, then write the figures and tables.

    :param argv: the arguments after ``reproduce`` (default: ``sys.argv[1:]``)
    :return: the exit status (1 if a run failed or no run has finished)
    """
    parser = _parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    episodes = _episodes(args, parser)
    eval_every = {
        env_id: args.eval_every or max(1, round(n * PAPER_EVAL_EVERY / PAPER_EPISODES)) for env_id, n in episodes.items()
    }
    for env_id in args.envs:
        if eval_every[env_id] > episodes[env_id]:
            parser.error(
                f"--eval-every {eval_every[env_id]} is more than the {episodes[env_id]} episodes of {env_id}: "
                "no evaluation would run; pass a smaller --eval-every"
            )
    from sb3_pip.zoo import config_path

    # the paper's settings: PIP's Table I file (the bundled pip.yml holds sb3-pip's measured settings instead)
    conf_files = {"pip": str(config_path("pip_paper")), **dict(args.conf)}
    algos = {variant.algo for variant in VARIANTS.values()}
    for algo, path in conf_files.items():
        if algo not in algos:
            parser.error(f"--conf {algo}={path}: unknown algorithm; use one of {', '.join(sorted(algos))}")
        if not Path(path).is_file():
            parser.error(f"--conf {algo}={path}: no such file")

    failed: list[Run] = []
    if not args.plot_only:
        runs = plan_runs(
            args.algos, args.envs, args.seeds, episodes, eval_every, args.eval_episodes, args.log_folder, conf_files
        )
        try:
            finished = {run.folder for run in runs if run.finished()}
        except ValueError as error:  # a finished run with other settings
            parser.error(str(error))
        if args.dry_run:
            for run in runs:
                state = "finished" if run.folder in finished else "to train"
                print(f"{run.name} ({run.episodes:,} episodes, {run.n_timesteps:,} steps, {state}):")
                print("  " + shlex.join(run.command()))
            return 0
        steps = sum(run.n_timesteps for run in runs if run.folder not in finished)
        print(f"{len(runs)} runs in {args.log_folder} ({steps:,} environment steps to train, {args.jobs} at a time)")
        reused, trained, failed = execute(runs, args.jobs)
        print(f"reused {len(reused)} finished runs: {', '.join(run.name for run in reused) or '-'}")
        print(f"trained {len(trained)} runs; failed {len(failed)}: {', '.join(run.name for run in failed) or '-'}")
    rows = report(args.log_folder, args.out, args.bootstrap_reps)
    if not rows:
        print(f"no finished runs in {args.log_folder}: nothing to report")
        return 1
    print(f"wrote {args.out / 'results.md'}, {args.out / 'results.json'} and the figures ({len(rows)} rows)")
    return 1 if failed else 0
