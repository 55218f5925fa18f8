"""The sample-efficiency benchmark (benchmarks/sample_efficiency.py) on tiny settings: its JSON, files and resuming."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import torch as th

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "sample_efficiency.py"


@pytest.fixture(scope="module")
def sample_efficiency():
    spec = importlib.util.spec_from_file_location("sample_efficiency", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_sample_efficiency_runs_and_resumes(sample_efficiency, tmp_path, capsys):
    argv = [
        "--algos",
        "pip-perfect",
        "sac",
        "--envs",
        "ContinuousGridWorld-v0",
        "--episodes",
        "4",
        "--seeds",
        "1",
        "--jobs",
        "1",
        "--eval-every",
        "2",
        "--eval-episodes",
        "2",
        "--pip-net-arch",
        "16",
        "--out",
        str(tmp_path),
    ]
    result = sample_efficiency.main(argv)
    printed = json.loads(capsys.readouterr().out)  # stdout holds the JSON only
    assert printed == json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    assert printed["summary"] == result["summary"]

    files = {f"{algo}__ContinuousGridWorld-v0__seed0.json" for algo in ("pip-perfect", "sac")}
    assert set(result["ran"]) == files and result["reused"] == []
    for name in files:
        assert (tmp_path / name).is_file()
    assert (tmp_path / "sample_efficiency.png").stat().st_size > 0
    table = (tmp_path / "summary.md").read_text(encoding="utf-8").splitlines()
    assert len(table) == 4 and "| ContinuousGridWorld-v0 | pip-perfect | 1 |" in table[2]

    assert [(s["algo"], s["env"], s["seeds"]) for s in result["summary"]] == [
        ("pip-perfect", "ContinuousGridWorld-v0", 1),
        ("sac", "ContinuousGridWorld-v0", 1),
    ]
    for summary in result["summary"]:
        assert summary["threshold"] == 0.9
        assert len(summary["episodes_to_threshold"]) == 1
        assert 0 <= summary["seeds_reaching_threshold"] <= 1
        assert 0.0 <= summary["final_success_rate_mean"] <= 1.0
        assert isinstance(summary["final_return_mean"], float)
    for run in result["runs"]:
        assert run["episodes_done"] == 4
        assert [point["episode"] for point in run["evals"]] == [2, 4]
        for point in run["evals"]:
            assert 0.0 <= point["success_rate"] <= 1.0
        assert run["pip_net_arch"] == ([16] if run["algo"] == "pip-perfect" else None)
    record = json.loads((tmp_path / "pip-perfect__ContinuousGridWorld-v0__seed0.json").read_text(encoding="utf-8"))
    assert len(record["train_returns"]) == 4

    # a second invocation reuses the finished runs
    mtimes = {name: (tmp_path / name).stat().st_mtime_ns for name in files}
    again = sample_efficiency.main(argv)
    capsys.readouterr()
    assert again["ran"] == [] and set(again["reused"]) == files
    assert again["summary"] == result["summary"]
    assert {name: (tmp_path / name).stat().st_mtime_ns for name in files} == mtimes

    # other settings are a different run
    other = sample_efficiency.main([*argv[:-2], "--algos", "sac", "--eval-episodes", "1", "--out", str(tmp_path)])
    capsys.readouterr()
    assert other["ran"] == ["sac__ContinuousGridWorld-v0__seed0.json"]


def _model(sample_efficiency, algo: str, pip_kwargs: dict | None = None):
    """The model of a --algos name on the grid world, as the benchmark builds it."""
    import gymnasium as gym

    import sb3_pip  # noqa: F401
    from sb3_pip.experiments.training import build_model

    config = sample_efficiency.algo_config(algo, pip_kwargs=pip_kwargs)
    return build_model(config, "ContinuousGridWorld-v0", gym.make("ContinuousGridWorld-v0"), seed=0)


def test_zoo_configurations_build(sample_efficiency):
    """The bundled td3/cacla configurations become models (policy_kwargs strings evaluated, noise parsed)."""
    for algo in ("td3-zoo", "cacla-zoo", "pip-learned", "pip-paper"):
        model = _model(sample_efficiency, algo)
        assert model.gamma == 0.95
        if not algo.startswith("pip"):
            assert model.action_noise is not None
    td3 = _model(sample_efficiency, "td3")
    assert float(td3.action_noise._sigma[0]) == 0.5


def test_pip_variants_use_the_shipped_and_the_paper_configuration(sample_efficiency):
    shipped = _model(sample_efficiency, "pip-learned")
    assert shipped.reward_model and shipped.gradient_steps == -1 and shipped.learning_starts == 300
    assert shipped.policy.planner.plan_length == 5 and shipped.dynamics_model == "learned"
    perfect = _model(sample_efficiency, "pip-perfect", pip_kwargs={"gradient_steps": 3})
    assert perfect.dynamics_model == "perfect" and perfect.learning_starts == 0 and perfect.gradient_steps == 3
    paper = _model(sample_efficiency, "pip-paper")
    assert not paper.reward_model and paper.gradient_steps == 1 and paper.policy.planner.plan_length == 10


def test_first_return_reaching(sample_efficiency):
    first = sample_efficiency.first_return_reaching
    returns = [0, 0, 12, 12, 12, 13]
    assert first(returns, 12.0, 1) == 3  # episode 3 alone reaches 12
    assert first(returns, 12.0, 2) == 4  # episodes 3-4 average 12
    assert first(returns, 12.0, 3) == 5
    assert first(returns, 12.5, 2) == 6  # (12 + 13) / 2
    assert first(returns, 13.5, 2) is None
    assert first(returns, 0.0, 7) is None  # fewer episodes than the window


def test_bad_pip_kwargs_are_refused(sample_efficiency, capsys):
    with pytest.raises(SystemExit):
        sample_efficiency.main(["--pip-kwargs", "[1, 2]"])
    assert "argument --pip-kwargs: must be a JSON object" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        sample_efficiency.main(["--eval-every", "0"])
    assert "--eval-every must be >= 1" in capsys.readouterr().err


def test_planner_quality_is_bounded_by_the_optimum(capsys):
    spec = importlib.util.spec_from_file_location("planner_quality", SCRIPT.with_name("planner_quality.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    records = module.main(["--configs", "default-10-iterations", "paper", "--objective", "value", "reward", "--episodes", "3"])
    printed = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert printed == records and records[0]["config"] == "optimum"
    best = records[0]["mean_return"]
    assert 11.0 <= best <= 15.0
    for record in records[1:]:
        assert 0.0 <= record["mean_return"] <= best + 1e-9  # no planner beats the optimum of the same starts
    # with the true value function, a 10-iteration PSO comes within one step of the optimum on these starts
    assert records[1]["mean_return"] >= best - 1.0


def _rounded(data):
    """``data`` with every float rounded to 9 digits (lists and dicts followed)."""
    if isinstance(data, dict):
        return {key: _rounded(value) for key, value in data.items()}
    if isinstance(data, list):
        return [_rounded(value) for value in data]
    return round(data, 9) if isinstance(data, float) else data


def test_the_committed_runs_of_the_results_page_are_reused(sample_efficiency, tmp_path, capsys):
    """The command of docs/results.md on a copy of docs/data/sample_efficiency: nothing trains, the same summary."""
    import shutil

    data = SCRIPT.parents[1] / "docs" / "data" / "sample_efficiency"
    for path in data.glob("*__*__seed*.json"):
        shutil.copy(path, tmp_path)
    argv = ["--episodes", "400", "--episodes-per-env", "SparsePendulum-v0=250", "--exclude", "td3-zoo@SparsePendulum-v0",
            "--seeds", "3", "--jobs", "2", "--eval-episodes", "10", "--out", str(tmp_path)]  # fmt: skip
    result = sample_efficiency.main(argv)
    capsys.readouterr()
    assert result["ran"] == [] and len(result["reused"]) == 33
    committed = json.loads((data / "summary.json").read_text(encoding="utf-8"))["summary"]
    assert _rounded(result["summary"]) == _rounded(committed)
    assert (tmp_path / "summary.md").read_text(encoding="utf-8") == (data / "summary.md").read_text(encoding="utf-8")
    # --plot-only summarizes the files whatever their settings: here with another evaluation count
    again = sample_efficiency.main([*argv, "--eval-episodes", "20", "--plot-only"])
    capsys.readouterr()
    assert again["ran"] == [] and again["summary"] == result["summary"]


@pytest.mark.slow
def test_the_idp_probe_prints_one_record_per_evaluation():
    """benchmarks/idp_probe.py on InvertedDoublePendulum-v5 (Gymnasium MuJoCo), shortened: a JSON line per
    evaluation, with PIP's termination model off as ``--no-termination-model`` asks and the arguments of
    ``--pip-kwargs`` in the record."""
    import subprocess
    import sys

    pytest.importorskip("mujoco")
    script = SCRIPT.with_name("idp_probe.py")
    arguments = ["--steps", "1010", "--eval-every", "1010", "--eval-episodes", "1", "--no-termination-model"]
    arguments += ["--pip-kwargs", '{"gamma": 0.9}']
    out = subprocess.run([sys.executable, str(script), *arguments], check=True, capture_output=True, text=True).stdout
    records = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    assert len(records) == 1 and records[0]["model"] == "learned" and records[0]["termination_model"] is False
    assert records[0]["steps"] >= 1010 and records[0]["mean_length"] >= 1 and records[0]["pip_kwargs"] == {"gamma": 0.9}


def test_the_headline_benchmark_records_the_first_reward_of_training():
    """benchmarks/headline.py's callback: the step and episode of the first reward, and the rewarded episodes, on a
    4-step task that pays 1 at the second step of every episode after the first."""
    import gymnasium as gym
    import numpy as np
    from stable_baselines3 import SAC

    class PaysFromTheSecondEpisode(gym.Env):
        observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

        def __init__(self):
            self.episode, self.t = 0, 0

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.episode, self.t = self.episode + 1, 0
            return np.zeros(1, np.float32), {}

        def step(self, action):
            self.t += 1
            reward = float(self.episode >= 2 and self.t == 2)
            return np.zeros(1, np.float32), reward, False, self.t == 4, {}

    spec = importlib.util.spec_from_file_location("headline", SCRIPT.with_name("headline.py"))
    headline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(headline)
    tracker = headline.reward_tracker()
    SAC("MlpPolicy", PaysFromTheSecondEpisode(), learning_starts=100, seed=0).learn(20, callback=tracker)
    assert (tracker.first_step, tracker.first_episode) == (6, 2)
    assert (tracker.episodes, tracker.rewarded_episodes) == (5, 4)


def test_json_object_arguments_take_objects_only():
    """``--pip-kwargs`` of the benchmarks: a JSON object, and a clear argparse error for anything else."""
    import argparse

    from sb3_pip.experiments.arguments import json_object

    assert json_object('{"intrinsic_reward": 1.0, "intrinsic_reward_kwargs": {"fade_half_life": 2000}}') == {
        "intrinsic_reward": 1.0,
        "intrinsic_reward_kwargs": {"fade_half_life": 2000},
    }
    with pytest.raises(argparse.ArgumentTypeError, match="JSON object"):
        json_object("[1, 2]")
    with pytest.raises(argparse.ArgumentTypeError, match="JSON object"):
        json_object("gamma=0.99")


def test_the_headline_benchmark_takes_pip_arguments(capsys, monkeypatch):
    """``--pip-kwargs`` reaches the headline call, and its records say which arguments they ran with."""
    import sb3_pip

    spec = importlib.util.spec_from_file_location("headline", SCRIPT.with_name("headline.py"))
    headline = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(headline)
    planner = '{"n_particles": 4, "n_iterations": 1, "n_neighbors": 2, "plan_length": 2}'
    kwargs = f'{{"learning_starts": 50, "policy_kwargs": {{"planner_kwargs": {planner}}}}}'
    learn = sb3_pip.PIP.learn  # learn()'s default budget is 10,000 steps: 120 here
    monkeypatch.setattr(sb3_pip.PIP, "learn", lambda self, total_timesteps=0, **kw: learn(self, 120, **kw))
    headline.main(["--seeds", "0", "--starts", "2", "--pip-kwargs", kwargs])
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert records[0]["pip_kwargs"]["learning_starts"] == 50 and len(records[0]["successes"]) == 2
    assert records[0]["episodes"] == 1 and "summary" in records[-1]


def load_model_error():
    spec = importlib.util.spec_from_file_location("model_error", SCRIPT.with_name("model_error.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_model_error_benchmark_measures_the_learned_model_per_dimension():
    """benchmarks/model_error.py on Pendulum-v1, shortened: errors per observation dimension, relative ones beside the
    true change's spread, and k-step errors only from episodes that last k steps."""
    arguments = ["--env", "Pendulum-v1", "--steps", "60", "--episodes", "3", "--horizon", "8", "--k", "1", "8", "9"]
    arguments += ["--pip-kwargs", '{"learning_starts": 50, "dynamics_kwargs": {"epochs": 2}}']
    result = load_model_error().main(arguments)
    assert result["steps"] == 60 and result["transitions"] == 24
    assert len(result["one_step_rmse"]) == len(result["true_change_std"]) == len(result["one_step_rmse_relative"]) == 3
    assert all(r > 0 for r in result["one_step_rmse"])
    relative = result["one_step_rmse"][0] / result["true_change_std"][0]
    assert result["one_step_rmse_relative"][0] == pytest.approx(relative, rel=0.01)
    assert result["k_step_rmse"]["1"]["episodes"] == 3
    assert result["k_step_rmse"]["8"]["episodes"] == 3 and "9" not in result["k_step_rmse"]  # no episode lasts 9 steps


def test_the_model_error_of_an_exact_model_is_zero():
    """The errors are those of the model given: a model that knows each next observation scores 0."""
    module = load_model_error()
    runs = module.random_episodes("Pendulum-v1", episodes=2, horizon=3)
    table = {step[0].tobytes() + step[1].tobytes(): step[2] for run in runs for step in run}

    def exact(obs, actions):
        rows = [table[o.numpy().tobytes() + a.numpy().tobytes()] for o, a in zip(obs, actions, strict=True)]
        return th.as_tensor(np.stack(rows))

    result = module.model_errors(exact, runs, [1, 3])
    assert result["one_step_rmse"] == [0.0, 0.0, 0.0] and result["k_step_rmse"]["3"]["rmse"] == [0.0, 0.0, 0.0]
