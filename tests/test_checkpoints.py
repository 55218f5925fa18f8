"""A run that is stopped goes on from its last checkpoint when it is executed again."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sb3_pip.experiments import AlgoConfig, RunSpec, execute, reuse_or_run
from sb3_pip.experiments.checkpoints import RANDOM_STATES_FILE, STATE_FILE, RunCheckpoints
from sb3_pip.experiments.launcher import LocalLauncher

SUITE = Path(__file__).resolve().parents[1] / "benchmarks" / "task_suite.py"

SMALL = {
    "sac": {"learning_starts": 50, "policy_kwargs": {"net_arch": [16]}},
    "pip": {
        "learning_starts": 50,
        "policy_kwargs": {"net_arch": [16], "planner_kwargs": {"n_particles": 8, "n_neighbors": 4}},
    },
}


class _Stopped(Exception):
    """The run was stopped (as a session's end or a killed job stops it)."""


def _spec(tmp_path, algo="sac", **budget):
    budget = budget or {"steps": 600, "eval_every_steps": 200}
    episodes = budget.pop("episodes", None)
    every = budget.pop("eval_every", None)
    return RunSpec(
        algo, "Pendulum-v1", 0, episodes, every, 1, AlgoConfig(algo, hyperparams=SMALL[algo]), tmp_path / "r.json", **budget
    )


@pytest.fixture
def stop_after_checkpoints(monkeypatch):
    """Stop the run right after its ``n``-th checkpoint is saved."""
    save = RunCheckpoints.save

    def arm(n: int) -> None:
        saved = []

        def save_then_stop(self, model, state, random=None):
            folder = save(self, model, state, random)
            saved.append(folder)
            if len(saved) == n:
                raise _Stopped
            return folder

        monkeypatch.setattr(RunCheckpoints, "save", save_then_stop)

    yield arm
    monkeypatch.setattr(RunCheckpoints, "save", save)


def comparable(record):
    """A record without what the wall clock gives (the run's seconds, each evaluation's) or being resumed
    (``resumed_at``): what a resumed run must have as the uninterrupted run had it."""
    kept = {k: v for k, v in record.items() if k not in ("wall_clock_s", "eval_wall_clock_s", "resumed_at")}
    kept["evals"] = [{k: v for k, v in e.items() if k != "eval_s"} for e in record["evals"]]
    return kept


def _stopped(spec, stop_after_checkpoints, monkeypatch, n=1):
    """Execute ``spec`` until it is stopped right after its ``n``-th checkpoint; the saves are as they were after it."""
    stop_after_checkpoints(n)
    with pytest.raises(_Stopped):
        execute(spec)
    monkeypatch.undo()
    assert not spec.result_file.exists()
    return spec


@pytest.mark.parametrize("algo", ["sac", "pip"])
@pytest.mark.slow
def test_a_stopped_run_goes_on_from_its_last_checkpoint(tmp_path, algo, stop_after_checkpoints, monkeypatch):
    whole = execute(_spec(tmp_path / "whole", algo))
    spec = _stopped(_spec(tmp_path / "stopped", algo), stop_after_checkpoints, monkeypatch)
    (checkpoint,) = spec.checkpoint_folder.iterdir()
    state = json.loads((checkpoint / STATE_FILE).read_text())
    assert state["num_timesteps"] == 200 and [e["step"] for e in state["callback"]["evals"]] == [200]
    assert len(state["monitor"]["returns"]) == 1  # the episode that ended at the evaluation
    assert {p.name for p in checkpoint.iterdir()} == {"model.zip", "replay_buffer.pkl", RANDOM_STATES_FILE, STATE_FILE}

    record = execute(spec)
    assert record["resumed_at"] == [200]
    assert [e["step"] for e in record["evals"]] == [200, 400, 600]
    assert record["evals"][0] == state["callback"]["evals"][0]
    assert record["timesteps"] == record["steps_done"] == 600
    assert record["episodes_done"] == len(record["train_returns"]) == 3
    assert record["wall_clock_s"] >= state["train_s"] - 0.1
    assert not spec.checkpoint_folder.exists()  # removed once the record is written
    # the run that was not stopped, number for number: the same episodes, evaluations and training returns
    assert comparable(record) == comparable(whole)


@pytest.mark.slow
def test_checkpoints_also_come_every_k_steps_and_resume_the_same(tmp_path, stop_after_checkpoints, monkeypatch, capsys):
    """With ``checkpoint_every_steps`` a run keeps checkpoints between its evaluations too (at the first end of an
    episode after each period), and goes on from one as from any other."""
    budget = {"steps": 600, "eval_every_steps": 600, "checkpoint_every_steps": 150}
    whole = execute(_spec(tmp_path / "whole", **budget))
    assert capsys.readouterr().err.count("checkpoint saved") == 2  # at the episode ends after 150 and 350: 200, 400
    spec = _stopped(_spec(tmp_path / "stopped", **budget), stop_after_checkpoints, monkeypatch, n=2)
    (checkpoint,) = spec.checkpoint_folder.iterdir()
    assert checkpoint.name == "step000000000400"
    record = execute(spec)
    assert record["resumed_at"] == [400] and comparable(record) == comparable(whole)
    assert [e["step"] for e in record["evals"]] == [600]


@pytest.mark.slow
def test_a_checkpoint_without_random_states_still_resumes(tmp_path, stop_after_checkpoints, monkeypatch):
    """A checkpoint of an earlier version (no random states): the run goes on from it, its random streams seeded
    again from the run's seed and the step."""
    spec = _stopped(_spec(tmp_path), stop_after_checkpoints, monkeypatch)
    (checkpoint,) = spec.checkpoint_folder.iterdir()
    (checkpoint / RANDOM_STATES_FILE).unlink()
    record = execute(spec)
    assert record["resumed_at"] == [200] and [e["step"] for e in record["evals"]] == [200, 400, 600]


@pytest.mark.slow
def test_an_episode_budget_resumes_too(tmp_path, stop_after_checkpoints, monkeypatch):
    spec = _stopped(_spec(tmp_path, episodes=3, eval_every=1), stop_after_checkpoints, monkeypatch, n=2)
    record = execute(spec)
    assert record["resumed_at"] == [400]
    assert [e["episode"] for e in record["evals"]] == [1, 2, 3]
    assert record["episodes_done"] == len(record["train_returns"]) == 3


@pytest.mark.slow
def test_a_run_without_a_stop_saves_checkpoints_and_leaves_none(tmp_path, capsys):
    spec = _spec(tmp_path)
    record = execute(spec)
    assert "resumed_at" not in record and not spec.checkpoint_folder.exists()
    progress = capsys.readouterr().err
    assert "sac Pendulum-v1 seed 0: 200 steps in " in progress and "400 steps" in progress  # one line per checkpoint
    assert progress.count("checkpoint saved") == 2


@pytest.mark.slow
def test_checkpoints_of_other_settings_or_half_written_are_not_resumed(tmp_path, stop_after_checkpoints, monkeypatch):
    spec = _stopped(_spec(tmp_path), stop_after_checkpoints, monkeypatch)
    (checkpoint,) = spec.checkpoint_folder.iterdir()
    # a newer checkpoint whose writer was stopped before its state: the complete one is taken
    (spec.checkpoint_folder / "step000000000999").mkdir()
    assert RunCheckpoints(spec.checkpoint_folder, spec.identity()).latest()[0] == checkpoint
    # the same run with other settings: its checkpoints are dropped and it trains from its first step
    other = _spec(tmp_path, steps=400, eval_every_steps=200)
    assert RunCheckpoints(other.checkpoint_folder, other.identity()).latest() is None
    assert not other.checkpoint_folder.exists()
    record = execute(other)
    assert "resumed_at" not in record and record["timesteps"] == 400


@pytest.mark.slow
def test_force_starts_from_the_first_step(tmp_path, stop_after_checkpoints, monkeypatch):
    spec = _stopped(_spec(tmp_path), stop_after_checkpoints, monkeypatch)
    records, *_ = reuse_or_run([spec], LocalLauncher(jobs=1), force=True, log=lambda line: None)
    assert "resumed_at" not in records[0]


def _suite_record(out: Path) -> dict:
    return json.loads((out / "sac__Pendulum-v1__seed0.json").read_text())


@pytest.mark.slow
def test_a_killed_suite_run_goes_on_to_the_record_of_an_uninterrupted_one(tmp_path):
    """The task suite in a subprocess, killed (SIGKILL) once its run has written a checkpoint, then started again with
    the same command: the run goes on from the checkpoint, and its record is the uninterrupted run's but for the wall
    clock and ``resumed_at``. Pendulum-v1 at ``--steps-scale 0.06``: 600 steps, evaluations at 200, 400 and 600,
    checkpoints at 200 and 400 (the episodes end there)."""
    command = [sys.executable, str(SUITE), "--tasks", "Pendulum-v1", "--algos", "sac", "--seeds", "1",
               "--steps-scale", "0.06", "--evals", "3", "--eval-episodes", "1", "--jobs", "1"]  # fmt: skip
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": SUITE.parents[1]}
    subprocess.run([*command, "--out", str(tmp_path / "whole")], check=True, timeout=900, **quiet)
    whole = _suite_record(tmp_path / "whole")

    out = tmp_path / "killed"
    process = subprocess.Popen([*command, "--out", str(out)], start_new_session=True, **quiet)
    checkpoints = out / "sac__Pendulum-v1__seed0.checkpoint"
    deadline = time.monotonic() + 600  # generous: the machine may be busy; the kill waits for the file, not a clock
    try:
        while not list(checkpoints.glob(f"*/{STATE_FILE}")):
            assert process.poll() is None, "the run ended before it wrote a checkpoint"
            assert time.monotonic() < deadline, "no checkpoint within 10 minutes"
            time.sleep(0.02)
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
    assert process.returncode == -signal.SIGKILL
    assert not (out / "sac__Pendulum-v1__seed0.json").exists(), "the run finished before it was killed"
    subprocess.run([*command, "--out", str(out)], check=True, timeout=900, **quiet)
    resumed = _suite_record(out)
    assert resumed["resumed_at"] in ([200], [400])
    assert comparable(resumed) == comparable(whole)
    assert not checkpoints.exists()
