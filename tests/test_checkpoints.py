"""A run that is stopped goes on from its last checkpoint when it is executed again."""

from __future__ import annotations

import json

import pytest

from sb3_pip.experiments import AlgoConfig, RunSpec, execute, reuse_or_run
from sb3_pip.experiments.checkpoints import STATE_FILE, RunCheckpoints
from sb3_pip.experiments.launcher import LocalLauncher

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

        def save_then_stop(self, model, state):
            folder = save(self, model, state)
            saved.append(folder)
            if len(saved) == n:
                raise _Stopped
            return folder

        monkeypatch.setattr(RunCheckpoints, "save", save_then_stop)

    yield arm
    monkeypatch.setattr(RunCheckpoints, "save", save)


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
    spec = _stopped(_spec(tmp_path, algo), stop_after_checkpoints, monkeypatch)
    (checkpoint,) = spec.checkpoint_folder.iterdir()
    state = json.loads((checkpoint / STATE_FILE).read_text())
    assert state["num_timesteps"] == 200 and [e["step"] for e in state["callback"]["evals"]] == [200]
    assert len(state["monitor"]["returns"]) == 1  # the episode that ended at the evaluation

    record = execute(spec)
    assert record["resumed_at"] == [200]
    assert [e["step"] for e in record["evals"]] == [200, 400, 600]
    assert record["evals"][0] == state["callback"]["evals"][0]
    assert record["timesteps"] == record["steps_done"] == 600
    assert record["episodes_done"] == len(record["train_returns"]) == 3
    assert record["wall_clock_s"] >= state["train_s"] - 0.1
    assert not spec.checkpoint_folder.exists()  # removed once the record is written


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
