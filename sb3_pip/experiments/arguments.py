"""Command-line arguments shared by the experiments' commands (``sb3-pip reproduce``, the benchmarks)."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from sb3_pip.experiments.launcher import Launcher, LocalLauncher


def positive(kind: type) -> Callable[[str], Any]:
    """
    An argparse ``type``: a ``kind`` (``int``, ``float``) above 0.

    :param kind: the value's type
    """

    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be a {kind.__name__}, got {text!r}") from None
        if not value > 0:
            raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
        return value

    return parse


def json_object(text: str) -> dict[str, Any]:
    """An argparse ``type``: a JSON object (keyword arguments), e.g. ``'{"gradient_steps": 1}'``."""
    import json

    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r} ({error})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object such as '{{\"gamma\": 0.99}}', got {text!r}")
    return value


def key_value(form: str) -> Callable[[str], tuple[str, str]]:
    """
    An argparse ``type``: ``KEY=VALUE``, both non-empty, as a pair of strings.

    :param form: how the error message spells it, e.g. ``"ENV=N"``
    """

    def parse(text: str) -> tuple[str, str]:
        key, sep, value = text.partition("=")
        if not sep or not key or not value:
            raise argparse.ArgumentTypeError(f"must be {form}, got {text!r}")
        return key, value

    return parse


def episodes_per_env(
    parser: argparse.ArgumentParser, default: int, pairs: Iterable[tuple[str, str]], envs: Sequence[str]
) -> dict[str, int]:
    """
    Training episodes per environment: ``default``, replaced by ``--episodes-per-env ENV=N`` pairs.

    :param parser: where errors go (unknown environments, counts that are not positive integers)
    :param default: the count of environments without a pair
    :param pairs: the ``(ENV, N)`` pairs
    :param envs: the known environments
    :return: a count for each of ``envs``
    """
    counts = dict.fromkeys(envs, default)
    for env_id, value in pairs:
        if env_id not in envs:
            parser.error(f"--episodes-per-env: unknown environment {env_id!r}; use one of {', '.join(envs)}")
        if not value.isdigit() or int(value) < 1:
            parser.error(f"--episodes-per-env {env_id}={value}: the episode count must be a positive integer")
        counts[env_id] = int(value)
    return counts


#: Where the runs execute: ``local`` (``--jobs`` processes on this machine) or ``ray`` (a Ray cluster).
LAUNCHERS = ("local", "ray")


def add_output_arguments(parser: argparse.ArgumentParser, default_out: str, outputs: str) -> None:
    """
    ``--device``, ``--out``, ``--force`` and ``--plot-only``, as every benchmark of the pipeline has them.

    :param parser: the benchmark's parser
    :param default_out: the default folder of the per-run files
    :param outputs: what the folder holds besides them, for the help (e.g. ``"summary and figure"``)
    """
    parser.add_argument("--device", default="cpu", help="torch device of the models (default cpu)")
    parser.add_argument("--out", default=default_out, help=f"folder of the per-run files, {outputs} ({default_out})")
    parser.add_argument("--force", action="store_true", help="rerun runs that have a finished file")
    parser.add_argument("--plot-only", action="store_true", help=f"train nothing: {outputs} from the per-run files in --out")


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """
    ``--threads`` (the torch threads each run trains with: default 1, as ``--jobs`` runs share the cores) and
    ``--keep-models`` (each run saves its trained model beside its result file), for the runs of the ``"sb3"`` trainer.

    :param parser: the command's parser
    """
    parser.add_argument(
        "--threads",
        type=positive(int),
        default=1,
        help="torch threads per run (default 1; more let one long run use the cores that --jobs would otherwise fill; "
        "PIP keeps its own torch_threads while it learns)",
    )
    parser.add_argument(
        "--keep-models",
        action="store_true",
        help="each run that trains saves its model to <result file>.zip beside its record (SB3's zip, for load())",
    )


def add_launcher_arguments(parser: argparse.ArgumentParser) -> None:
    """
    Add ``--launcher local|ray`` and ``--address`` (the Ray cluster's) to a command that also has ``--jobs``.

    :param parser: the command's parser
    """
    parser.add_argument(
        "--launcher",
        choices=LAUNCHERS,
        default="local",
        help="where the runs execute: local (--jobs processes on this machine, the default) or ray (one Ray task per run "
        'on a Ray cluster, --jobs ignored; needs pip install "sb3-pip[ray]"; see docs/cluster.md)',
    )
    parser.add_argument(
        "--address",
        default=None,
        metavar="ADDRESS",
        help="the Ray cluster of --launcher ray: auto (the one started on this machine), HOST:PORT (its head), "
        "ray://HOST:10001 (Ray Client) (default: RAY_ADDRESS, else a running local cluster, else a new one here)",
    )


def make_launcher(
    parser: argparse.ArgumentParser, args: argparse.Namespace, log: Callable[[str], None] | None = None
) -> Launcher:
    """
    The launcher of parsed ``--launcher``, ``--address`` and ``--jobs`` (errors through ``parser``).

    :param parser: where errors go (``--address`` without ``--launcher ray``, Ray not installed)
    :param args: the parsed arguments
    :param log: where the Ray launcher's lines go (default: stderr)
    :return: a :class:`~sb3_pip.experiments.launcher.LocalLauncher` or a
        :class:`~sb3_pip.experiments.ray_launcher.RayLauncher`
    """
    import importlib.util

    if args.launcher == "local":
        if args.address is not None:
            parser.error("--address is the Ray cluster's: pass --launcher ray too")
        return LocalLauncher(args.jobs)
    from sb3_pip.experiments.ray_launcher import INSTALL_HINT, RayLauncher

    if importlib.util.find_spec("ray") is None:
        parser.error(f"--launcher ray: {INSTALL_HINT}")
    return RayLauncher(args.address, log=log)
