"""
The runner: which runs have finished (a finished run is reused only with its settings), executing the others through a
launcher, one record (JSON) per run.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_pip.experiments.checkpoints import RunCheckpoints
from sb3_pip.experiments.launcher import Launcher, Outcome
from sb3_pip.experiments.records import load_record, write_json
from sb3_pip.experiments.specs import RunSpec
from sb3_pip.experiments.tables import write_summary
from sb3_pip.utils.processes import terminate_on_signals

#: The module of each trainer (its ``train(spec)`` returns a record without the settings).
TRAINER_MODULES = {"sb3": "sb3_pip.experiments.training", "zoo": "sb3_pip.experiments.zoo_runs"}


def matches(spec: RunSpec, record: dict[str, Any]) -> bool:
    """
    Whether a finished run's record has the settings of ``spec``.

    :param spec: the run asked for
    :param record: the record in its result file
    """
    return all(record.get(key) == value for key, value in spec.identity().items())


@dataclass
class Plan:
    """
    The runs asked for, by what their result files hold.

    :param reused: finished runs with the same settings, and their records
    :param todo: runs to train (no result file, or ``force``)
    :param conflicts: finished runs with other settings, and their records (the caller refuses them or trains them again)
    """

    reused: list[tuple[RunSpec, dict[str, Any]]] = field(default_factory=list)
    todo: list[RunSpec] = field(default_factory=list)
    conflicts: list[tuple[RunSpec, dict[str, Any]]] = field(default_factory=list)


def plan(specs: Sequence[RunSpec], force: bool = False) -> Plan:
    """
    Sort runs into finished (reused), to train and conflicting.

    :param specs: the runs
    :param force: train every run again, finished or not
    """
    result = Plan()
    for spec in specs:
        record = None if force else load_record(spec.result_file)
        if record is None:
            result.todo.append(spec)
        elif matches(spec, record):
            result.reused.append((spec, record))
        else:
            result.conflicts.append((spec, record))
    return result


def execute(spec: RunSpec) -> dict[str, Any]:
    """
    Train one run with its trainer and write its record (its settings and what the trainer returned) to its result file,
    then remove the run's checkpoints (an ``"sb3"`` run that was stopped goes on from its last one when it is executed
    again: :mod:`~sb3_pip.experiments.checkpoints`).

    :param spec: the run
    :return: the record
    """
    trainer = importlib.import_module(TRAINER_MODULES[spec.trainer])
    record = {**spec.identity(), **trainer.train(spec)}
    spec.result_file.parent.mkdir(parents=True, exist_ok=True)
    write_json(spec.result_file, record)
    RunCheckpoints(spec.checkpoint_folder, {}).remove()  # the run is done
    return record


def run(
    specs: Sequence[RunSpec], launcher: Launcher, log: Callable[[str], None] = print
) -> tuple[list[dict[str, Any]], list[Outcome]]:
    """
    Execute runs through a launcher, reporting each start and end. ``SIGTERM`` and ``SIGHUP`` stop it as an
    interruption does (:func:`~sb3_pip.utils.processes.terminate_on_signals`): the launcher stops the runs it
    started, and the signal's exit status (``128 + signal``) is raised as ``SystemExit``.

    :param specs: the runs to train
    :param launcher: where they run, e.g. ``LocalLauncher(jobs)``
    :param log: where the progress lines go
    :return: the records of the runs that finished, and the outcomes of those that failed
    """
    records: list[dict[str, Any]] = []
    failed: list[Outcome] = []

    def started(spec: RunSpec) -> None:
        log(f"started {spec.name} ({spec.budget})" + (f": log {spec.log_file}" if spec.log_file else ""))

    with terminate_on_signals():
        for outcome in launcher.launch(execute, specs, started):
            count = f"[{len(records) + len(failed) + 1}/{len(specs)}]"
            if outcome.record is None:
                failed.append(outcome)
                log(f"{count} FAILED {outcome.spec.name} ({outcome.error})")
            else:
                records.append(outcome.record)
                log(f"{count} finished {outcome.spec.name} in {outcome.seconds:.0f} s")
    return records, failed


def reuse_or_run(
    specs: Sequence[RunSpec],
    launcher: Launcher,
    force: bool = False,
    plot_only: bool = False,
    log: Callable[[str], None] = print,
) -> tuple[list[dict[str, Any]], Plan, list[RunSpec], list[Outcome]]:
    """
    What a benchmark of the pipeline does with its runs: reuse the finished ones with the same settings, train the
    others (a finished run with other settings is trained again, and said so), or with ``plot_only`` train nothing and
    take every finished record whatever its settings.

    :param specs: the benchmark's runs, in the order its outputs list them
    :param launcher: where the runs train
    :param force: train every run again
    :param plot_only: train nothing
    :param log: where the progress lines go
    :return: the records in the order of ``specs`` (by algorithm, environment and seed), the plan, the runs trained,
        and the outcomes of those that failed
    """
    runs = plan(specs, force=force)
    if force and not plot_only:  # from the first step, not from a checkpoint
        for spec in specs:
            RunCheckpoints(spec.checkpoint_folder, {}).remove()
    records = [record for _, record in runs.reused]
    if plot_only:  # whatever settings the files have
        records += [record for _, record in runs.conflicts]
        todo: list[RunSpec] = []
    else:
        for spec, _ in runs.conflicts:
            log(f"{spec.result_file} has other settings: rerunning it")
        reused = [spec for spec, _ in runs.reused]
        todo = [spec for spec in specs if spec not in reused]
    if runs.reused:
        log(f"{len(runs.reused)} finished runs reused (--force reruns them)")
    trained, failed = run(todo, launcher, log=log)
    order = {(spec.algo, spec.env_id, spec.seed): i for i, spec in enumerate(specs)}
    records = sorted(records + trained, key=lambda r: order[(r["algo"], r["env"], r["seed"])])
    return records, runs, todo, failed


def report(out: Path, markdown: str, result: dict[str, Any], failed: Sequence[Outcome]) -> dict[str, Any]:
    """
    A benchmark's last step: ``summary.md`` and ``summary.json`` written into ``out``, the JSON printed, and a
    ``SystemExit`` naming the failed runs if any failed (after the outputs of the others are written).

    :param out: the benchmark's folder
    :param markdown: the summary as Markdown
    :param result: the summary data
    :param failed: the outcomes of the runs that failed
    :return: ``result``
    """
    write_summary(out, "summary", markdown, result)
    print(json.dumps(result, indent=1))
    if failed:
        raise SystemExit(f"{len(failed)} runs failed: {', '.join(outcome.spec.name for outcome in failed)}")
    return result
