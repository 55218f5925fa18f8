"""
``sb3-pip``: the RL Baselines3 Zoo command line with PIP and CACLA registered.

Each subcommand is rl-zoo's own script (its flags and its ``--help``); before handing over, the bridge registers
``pip`` and ``cacla`` in rl-zoo's algorithm and Optuna sampler tables, imports the environments (``sparse_envs``) and
puts these defaults *in front of* the user's arguments, so any flag the user gives wins:

- ``train``: ``--gym-packages sparse_envs --num-threads 1`` and, for pip/cacla/td3/sac, ``-conf <bundled config>``
  (PIP's measured settings in ``pip.yml``, Table I of Wulur et al., 2021 for cacla and td3, SB3's defaults for sac;
  see :func:`sb3_pip.zoo.config_path`); rl-zoo's ``ExperimentManager`` is replaced by
  :class:`sb3_pip.zoo.exp_manager.ZooExperimentManager`: checkpoints hold the replay buffer with
  ``--save-replay-buffer``, ``-i .../rl_model_<N>_steps.zip`` resumes a killed run, and ``policy_kwargs`` strings of
  the configuration can use sb3-pip's names (``RBFFeaturesExtractor`` ...); two runs started at once into one ``-f``
  folder get a run folder each. Tuning with a database ``--storage`` URL (e.g. ``postgresql://...``) has Optuna's
  heartbeat: the trial of a killed worker is failed and run again by another worker; two bridge options set it,
  ``--storage-heartbeat SECONDS`` (default 60; 0 turns it off) and ``--storage-retries N`` (default 1).
- ``enjoy``: ``--gym-packages sparse_envs --num-threads 1 -f logs`` (rl-zoo would look in ``rl-trained-agents`` and
  try the Hugging Face hub).
- ``record-video``: ``-f logs``; it runs single-threaded unless ``--num-threads N`` is given (a bridge option).
- ``benchmark``: ``--log-dir logs --no-hub --num-threads 1`` (``--hub`` re-enables the hub); each model is evaluated
  by ``sb3-pip enjoy`` in this process, where rl-zoo shells out to ``python enjoy.py``.
- ``plot-train``, ``all-plots``, ``plot-from-file``: rl-zoo's plots, unchanged.
- ``visualize``: sb3-pip's own (not rl-zoo's): Fig. 2 of the paper for a saved PIP model, written to a PNG
  (:func:`sb3_pip.visualize.visualize_main`).
- ``reproduce``: sb3-pip's own: the paper's Figs. 5-7 and a results table, every run an ``sb3-pip train``
  subprocess (:func:`sb3_pip.reproduce.reproduce_main`).

``--hyperparams`` (and ``--env-kwargs``) values can use the same names as the configurations. One PyTorch thread is
the default because PIP's planning is faster with one thread on small CPU machines (docs/zoo.md); pass
``--num-threads -1`` to keep PyTorch's default.

Whatever the bridge changes in rl-zoo lasts only while the command runs (the ``with`` blocks below); each says why
rl-zoo leaves no other way.
"""

from __future__ import annotations

import argparse
import builtins
import contextlib
import os
import runpy
import subprocess
import sys
import traceback
from collections.abc import Callable, Iterator, Sequence
from typing import Any

DEFAULT_LOG_FOLDER = "logs"
_ENV_PACKAGES = ["--gym-packages", "sparse_envs"]
_ONE_THREAD = ["--num-threads", "1"]


def _bundled_config_args(args: Sequence[str]) -> list[str]:
    """``-conf <bundled config>`` for the ``--algo`` of ``args`` when sb3-pip ships a configuration for it."""
    from sb3_pip.zoo import BUNDLED_ALGOS, config_path

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--algo", default="ppo")
    known, _ = parser.parse_known_args(list(args))
    if known.algo in BUNDLED_ALGOS:
        return ["-conf", str(config_path(known.algo))]
    return []


@contextlib.contextmanager
def _argv(prog: str, args: Sequence[str]) -> Iterator[None]:
    # rl-zoo's scripts parse sys.argv (argparse without an argument list)
    saved = sys.argv
    sys.argv = [prog, *args]
    try:
        yield
    finally:
        sys.argv = saved


def _pop_option(args: list[str], name: str) -> str | None:
    """Remove ``name VALUE`` (or ``name=VALUE``) from ``args`` and return the last value given."""
    value = None
    index = 0
    while index < len(args):
        token = args[index]
        if token == name and index + 1 < len(args):
            value = args[index + 1]
            del args[index : index + 2]
        elif token.startswith(name + "="):
            value = token.split("=", 1)[1]
            del args[index]
        else:
            index += 1
    return value


def _non_negative_int(option: str, value: str | None, default: int) -> int:
    if value is None:
        return default
    try:
        number = int(value)
    except ValueError:
        number = -1
    if number < 0:
        raise SystemExit(f"sb3-pip train: {option} takes a whole number >= 0, got {value!r}")
    return number


def _train(args: list[str]) -> None:
    import functools

    import rl_zoo3.train

    from sb3_pip.zoo import command_line_names
    from sb3_pip.zoo.exp_manager import ZooExperimentManager
    from sb3_pip.zoo.scoped import scoped_items

    args = list(args)
    # the bridge's own options (tuning with a database --storage URL)
    heartbeat = _non_negative_int("--storage-heartbeat", _pop_option(args, "--storage-heartbeat"), 60)
    retries = _non_negative_int("--storage-retries", _pop_option(args, "--storage-retries"), 1)
    manager = functools.partial(ZooExperimentManager, storage_heartbeat=heartbeat, storage_retries=retries)
    defaults = [*_ENV_PACKAGES, *_ONE_THREAD, *_bundled_config_args(args)]
    with (
        # rl-zoo's train() builds the ExperimentManager of its module's namespace and takes no class
        scoped_items(vars(rl_zoo3.train), {"ExperimentManager": manager}),
        command_line_names(),
        _argv("sb3-pip train", [*defaults, *args]),
    ):
        rl_zoo3.train.train()


def _enjoy(args: list[str]) -> None:
    from rl_zoo3.enjoy import enjoy

    from sb3_pip.zoo import command_line_names

    with command_line_names(), _argv("sb3-pip enjoy", [*_ENV_PACKAGES, *_ONE_THREAD, "-f", DEFAULT_LOG_FOLDER, *args]):
        enjoy()


def _record_video(args: list[str]) -> None:
    from sb3_pip.common.threads import torch_threads
    from sb3_pip.zoo import command_line_names

    args = list(args)
    n_threads = int(_pop_option(args, "--num-threads") or 1)
    # rl-zoo's record_video does its work only when run as __main__; torch's threads come back after it
    with (
        torch_threads(n_threads if n_threads > 0 else None),
        command_line_names(),
        _argv("sb3-pip record-video", ["-f", DEFAULT_LOG_FOLDER, *args]),
    ):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


def _enjoy_in_process(command: Sequence[str]) -> int:
    """Run ``python enjoy.py ARGS`` (what rl-zoo's benchmark calls) as ``sb3-pip enjoy ARGS`` here; its exit code."""
    try:
        _enjoy(list(command[2:]))
    except SystemExit as exit_:
        return exit_.code if isinstance(exit_.code, int) else 1
    except Exception:
        traceback.print_exc()
        return 1
    return 0


class _BenchmarkSubprocess:
    """
    The ``subprocess`` module as rl-zoo's benchmark script sees it: ``call(["python", "enjoy.py", ...])`` (the
    script's evaluation of a model, which needs rl-zoo's repository as the working directory) runs ``sb3-pip enjoy``
    in this process; anything else is the real module's.
    """

    def __getattr__(self, name: str) -> Any:
        return getattr(subprocess, name)

    @staticmethod
    def call(command: Any, *args: Any, **kwargs: Any) -> int:
        if isinstance(command, (list, tuple)) and list(command[:2]) == ["python", "enjoy.py"]:
            return _enjoy_in_process(command)
        return subprocess.call(command, *args, **kwargs)


def _script_builtins(modules: dict[str, Any]) -> dict[str, Any]:
    """Python's builtins with an ``__import__`` that gives a script run with them ``modules`` instead of the real ones."""

    def import_(name: str, globals_: Any = None, locals_: Any = None, fromlist: Any = (), level: int = 0) -> Any:
        if level == 0 and name in modules:
            return modules[name]
        return builtins.__import__(name, globals_, locals_, fromlist, level)

    return {**vars(builtins), "__import__": import_}


def _benchmark(args: list[str]) -> None:
    args = list(args)
    use_hub = "--hub" in args
    args = [arg for arg in args if arg != "--hub"]
    defaults = ["--log-dir", DEFAULT_LOG_FOLDER, *_ONE_THREAD, *([] if use_hub else ["--no-hub"])]
    # rl-zoo's benchmark is a script that runs `python enjoy.py` in a subprocess and has no hook: that script alone
    # (its globals) gets a `subprocess` whose call() evaluates in this process; nothing else in the process changes
    script_globals = {"__builtins__": _script_builtins({"subprocess": _BenchmarkSubprocess()})}
    with _argv("sb3-pip benchmark", [*defaults, *args]):
        runpy.run_module("rl_zoo3.benchmark", init_globals=script_globals, run_name="__main__")


def _visualize(args: list[str]) -> None:
    from sb3_pip.visualize import visualize_main

    visualize_main(args)


def _reproduce(args: list[str]) -> None:
    from sb3_pip.reproduce import reproduce_main

    status = reproduce_main(args)
    if status:
        raise SystemExit(status)


def _plot(name: str) -> Callable[[list[str]], None]:
    def run(args: list[str]) -> None:
        import rl_zoo3.plots

        with _argv(f"sb3-pip {name.replace('_', '-')}", args):
            getattr(rl_zoo3.plots, name)()

    return run


COMMANDS: dict[str, tuple[Callable[[list[str]], None], str]] = {
    "train": (_train, "train an agent (rl_zoo3.train; -optimize for Optuna, -i to continue or resume)"),
    "enjoy": (_enjoy, "run a trained agent (rl_zoo3.enjoy)"),
    "record-video": (_record_video, "record a video of a trained agent (rl_zoo3.record_video)"),
    "benchmark": (_benchmark, "evaluate every trained agent of a log folder and write a table (rl_zoo3.benchmark)"),
    "plot-train": (_plot("plot_train"), "plot training episode rewards (rl_zoo3.plots.plot_train)"),
    "all-plots": (_plot("all_plots"), "plot and tabulate evaluation results (rl_zoo3.plots.all_plots)"),
    "plot-from-file": (_plot("plot_from_file"), "plot results saved by all-plots -o (rl_zoo3.plots.plot_from_file)"),
    "visualize": (_visualize, "draw a saved PIP model's critic value, plans and trajectories to a PNG (Fig. 2 of the paper)"),
    "reproduce": (_reproduce, "run the paper's experiments through rl-zoo: Figs. 5-7 and a results table"),
}

_EPILOG = """\
Each command takes rl-zoo's flags ('sb3-pip COMMAND --help'), except visualize and reproduce (sb3-pip's own:
Fig. 2 of the paper for a saved PIP model; the paper's Figs. 5-7 and a results table). sb3-pip registers the
algorithms pip and cacla (beside rl-zoo's own) and the environments ContinuousGridWorld-v0 and SparsePendulum-v0,
and defaults to --gym-packages sparse_envs, --num-threads 1, the bundled config of pip (measured settings; Table I
is pip_paper.yml), cacla, td3 (Table I of the paper) and sac, -f logs for enjoy and record-video, and --log-dir logs
--no-hub for benchmark. Example:

  sb3-pip train --algo pip --env ContinuousGridWorld-v0 -n 3000 -tb runs --eval-freq 1500
  sb3-pip enjoy --algo pip --env ContinuousGridWorld-v0 --no-render -n 300
  sb3-pip visualize logs/pip/ContinuousGridWorld-v0_1/ContinuousGridWorld-v0.zip --out plans.png
"""


def _parser() -> argparse.ArgumentParser:
    from sb3_pip import __version__

    parser = argparse.ArgumentParser(
        prog="sb3-pip",
        description="RL Baselines3 Zoo with PIP and CACLA (sb3-pip): train, tune, evaluate and plot.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"sb3-pip {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        subparsers.add_parser(name, help=help_text, add_help=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point of ``sb3-pip`` and ``python -m sb3_pip``.

    :param argv: the arguments after the program name (default: ``sys.argv[1:]``)
    :return: the exit status
    """
    args = list(sys.argv[1:] if argv is None else argv)
    command = args[0].replace("_", "-") if args else ""
    if command not in COMMANDS:
        parser = _parser()
        if not args:
            parser.print_help()
            return 2
        parser.parse_args(args[:1])  # --help, --version, or an error naming the commands
        return 2

    from sb3_pip.utils.processes import PARENT_PID_ENV, exit_with_parent

    parent_pid = os.environ.pop(PARENT_PID_ENV, None)
    if parent_pid:
        # started by the experiment pipeline: end with it, even if it is killed with kill -9
        exit_with_parent(int(parent_pid))

    from sb3_pip.zoo import register

    register()
    COMMANDS[command][0](args[1:])
    return 0
