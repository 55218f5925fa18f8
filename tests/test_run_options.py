"""Options of a run that are not its settings: the torch threads it trains with, and keeping its trained model."""

from __future__ import annotations

from dataclasses import replace

import pytest
from stable_baselines3 import SAC

from sb3_pip.experiments import execute, reuse_or_run
from sb3_pip.experiments.launcher import LocalLauncher
from tests.test_checkpoints import _spec


@pytest.mark.slow
def test_a_run_trains_with_its_thread_count_which_is_recorded_but_not_part_of_its_settings(tmp_path, monkeypatch):
    import torch as th

    counts = []
    set_threads = th.set_num_threads
    monkeypatch.setattr(th, "set_num_threads", lambda n: (counts.append(n), set_threads(n)))
    before = th.get_num_threads()
    spec = _spec(tmp_path, steps=200, eval_every_steps=200)
    two = replace(spec, threads=2)
    record = execute(two)
    th.set_num_threads(before)
    assert counts[0] == 2 and record["threads"] == 2
    assert two.identity() == spec.identity()
    # the same run asked for with one thread reuses the finished file
    records, _, todo, _ = reuse_or_run([spec], LocalLauncher(1), log=lambda line: None)
    assert todo == [] and records[0]["threads"] == 2
    one = execute(replace(spec, result_file=tmp_path / "one.json"))
    assert "threads" not in one


def test_a_thread_count_below_one_is_refused(tmp_path):
    spec = _spec(tmp_path)
    with pytest.raises(ValueError, match="threads must be at least 1"):
        replace(spec, threads=0)


@pytest.mark.slow
def test_keep_model_saves_the_trained_model_beside_the_record(tmp_path):
    spec = _spec(tmp_path, steps=200, eval_every_steps=200)
    assert not spec.model_file.exists()
    kept = replace(spec, keep_model=True)
    assert kept.identity() == spec.identity() and kept.model_file == tmp_path / "r.zip"
    record = execute(kept)
    assert record["model_file"] == "r.zip"
    model = SAC.load(kept.model_file)
    assert model.num_timesteps == record["timesteps"] == 200
    # and without it there is none
    other = execute(replace(spec, result_file=tmp_path / "other.json"))
    assert "model_file" not in other and not (tmp_path / "other.zip").exists()
