"""What is particular to MPPIPlanner (the contract it shares with PSO and CEM is tested in test_planners.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch as th

from sb3_pip import PIP
from sb3_pip.common.planners import MPPIPlanner, get_planner_class, linear_schedule
from tests.test_planners import Recorder, gen, quadratic, score


def mppi(**kwargs) -> MPPIPlanner:
    arguments = dict(action_low=[-1.0, -1.0], action_high=[1.0, 1.0], n_particles=64, n_elites=8, plan_length=3)
    arguments.update(kwargs)
    return MPPIPlanner(**arguments)


# ---------------------------------------------------------------------------------------------------------- search


def test_converges_on_a_quadratic_objective():
    batch, length = 4, 3
    target = th.rand(batch, length, 2, generator=gen(40)) * 1.4 - 0.7
    planner = mppi(n_iterations=20, plan_length=length, min_std=0.01)
    result = planner.plan(quadratic(target), batch, generator=gen(41))
    assert (result.warm_plan - target).abs().max() < 0.01  # the final mean, within the std floor
    assert (result.best_plan - target).abs().max() < 0.02  # the executed elite: within a few std floors
    assert th.equal(result.actions, result.best_plan[:, 0])
    # with the default floor of 0.05 half ranges the mean still converges, less precisely
    coarse = mppi(n_iterations=20, plan_length=length).plan(quadratic(target), batch, generator=gen(41))
    assert (coarse.warm_plan - target).abs().max() < 0.05


@pytest.mark.parametrize("warm_start", [True, False])
def test_warm_start_keeps_the_mean_and_continues_the_search(warm_start):
    batch, length = 3, 4
    target = th.full((batch, length, 2), 0.4)  # constant over time: shifting keeps the optimum
    planner = mppi(n_iterations=2, plan_length=length, min_std=0.01, temperature=5.0, warm_start=warm_start)
    errors = []
    for step in range(8):
        result = planner.plan(quadratic(target), batch, generator=gen(42 + step))
        if warm_start:
            assert th.equal(planner.warm_plan, result.warm_plan)
        errors.append(float((result.warm_plan - target).abs().max()))
    if warm_start:  # two iterations per step, but the mean carries over from step to step
        assert errors[-1] < 0.05 < 0.2 < errors[0]
    else:  # every step starts again from the centre of the bounds, with the widest std
        assert min(errors) > 0.2 and planner.warm_plan is None


def test_large_temperature_takes_the_best_elite():
    planner = mppi(n_iterations=2, temperature=1e9, min_std=0.0)
    objective = quadratic(th.tensor([[0.3, -0.2]])[:, None].repeat(2, 3, 1))
    recorder = Recorder(objective)
    result = planner.plan(recorder, 2, generator=gen(43))
    first, last = recorder.calls
    best_first = first[th.arange(2), score(objective, first).argmax(dim=-1)]
    assert th.equal(last[:, 0], best_first)  # the new mean is the best elite
    best_last = score(objective, last).argmax(dim=-1)
    assert th.equal(result.best_plan, last[th.arange(2), best_last])  # the executed plan: the best of the population
    assert th.equal(result.best_value, result.values.max(dim=-1).values)
    assert th.allclose(result.warm_plan, result.best_plan)  # weights of exactly 1 and 0 up to rounding


def test_refit_is_the_weighted_mean_and_std_of_the_elites(monkeypatch):
    low, high = np.array([-1.0, 0.0]), np.array([1.0, 4.0])
    half = th.tensor([1.0, 2.0]).repeat(2)
    planner = MPPIPlanner(low, high, n_particles=16, n_elites=5, n_iterations=2, plan_length=2, temperature=3.0)
    noises = [th.randn(1, 15, 4, generator=gen(44)), th.randn(1, 15, 4, generator=gen(45))]
    monkeypatch.setattr(planner, "normal", lambda shape, generator: noises.pop(0))
    objective = quadratic(th.tensor([[[0.2, 1.0], [-0.5, 3.0]]]))
    recorder = Recorder(objective)
    planner.plan(recorder, 1, generator=gen(46))
    first, last = (call.reshape(1, 16, 4) for call in recorder.calls)

    # the first population: centre + max_std (1) * half range * noise, clipped
    centre = th.tensor([0.0, 2.0]).repeat(2)
    noise = th.randn(1, 15, 4, generator=gen(44))
    assert th.equal(first[0, 0], centre)
    assert th.allclose(first[0, 1:], th.clamp(centre + half * noise[0], planner.flat_bounds()[0], planner.flat_bounds()[1]))

    scores = score(objective, first.reshape(1, 16, 2, 2))[0]
    top = scores.topk(5)
    weights = th.exp(3.0 * (top.values - top.values.max()))
    weights = weights / weights.sum()
    elites = first[0, top.indices]
    mean = (weights[:, None] * elites).sum(0)
    std = ((weights[:, None] * (elites - mean) ** 2).sum(0)).sqrt().clamp(0.05 * half, half)
    assert th.allclose(last[0, 0], mean, atol=1e-6)  # the second population starts at the weighted mean...
    noise = th.randn(1, 15, 4, generator=gen(45))[0]
    expected = th.clamp(mean + std * noise, planner.flat_bounds()[0], planner.flat_bounds()[1])
    assert th.allclose(last[0, 1:], expected, atol=1e-5)  # ...and spreads with the weighted std


def test_std_is_clamped_to_its_floor_and_ceiling(monkeypatch):
    planner = mppi(n_particles=8, n_elites=8, n_iterations=2, plan_length=1, min_std=0.25, max_std=0.5)
    noises = [th.ones(1, 7, 2) * 3.0, th.ones(1, 7, 2)]
    monkeypatch.setattr(planner, "normal", lambda shape, generator: noises.pop(0))
    recorder = Recorder(lambda plans: th.zeros(plans.shape[:-1]))  # flat: uniform weights over all 8
    planner.plan(recorder, 1)
    first, last = recorder.calls
    assert th.equal(first[0, 1:, 0], th.full((7, 2), 1.0))  # 0 + 0.5 * 3 = 1.5, clipped to the bound 1
    # all samples but the mean at 1: weighted mean 7/8, std sqrt(7)/8 = 0.33 (inside [0.25, 0.5])
    mean, std = 7 / 8, math.sqrt(7) / 8
    assert th.allclose(last[0, 0, 0], th.full((2,), mean))
    assert th.allclose(last[0, 1:, 0], th.clamp(th.full((7, 2), mean + std), -1.0, 1.0))


def test_elite_weights():
    planner = mppi(temperature=2.0)
    values = th.tensor([[1.0, 0.5, -1.0], [-math.inf, -math.inf, -math.inf], [3.0, -math.inf, 2.0]])
    weights = planner.elite_weights(values)
    expected = th.exp(2.0 * (values[0] - 1.0))
    assert th.allclose(weights[0], expected / expected.sum())
    assert th.allclose(weights[1], th.full((3,), 1 / 3))  # nothing finite: uniform
    assert weights[2, 1] == 0 and th.allclose(weights[2].sum(), th.tensor(1.0))


def test_draw_follows_the_weights_and_the_generator():
    planner = mppi()
    weights = th.tensor([[0.2, 0.0, 0.5, 0.3]]).repeat(40_000, 1)
    drawn = planner.draw(weights, gen(47))
    counts = th.bincount(drawn, minlength=4).double() / len(drawn)
    assert counts[1] == 0  # a weight of 0 is never drawn
    assert th.allclose(counts, weights[0].double(), atol=0.01)
    assert th.equal(drawn, planner.draw(weights, gen(47)))


def test_executed_plan_is_an_elite_of_the_last_population():
    planner = mppi(n_iterations=3, temperature=0.01)  # small temperature: nearly uniform weights over the elites
    result = planner.plan(quadratic(th.zeros(64, 3, 2)), 64, generator=gen(48))
    elite_values = result.values.topk(planner.n_elites, dim=-1).values
    assert bool((result.best_value[:, None] == elite_values).any(dim=-1).all())
    assert not th.equal(result.best_value, result.values.max(dim=-1).values)  # not always the best one
    rows = (result.plans == result.best_plan[:, None]).all(dim=(-1, -2)).any(dim=-1)
    assert bool(rows.all())


def test_no_iteration_is_random_shooting():
    planner = mppi(n_particles=200, n_iterations=0, plan_length=1)
    result = planner.plan(quadratic(th.full((4, 1, 2), 0.25)), 4, generator=gen(49))
    assert th.equal(result.best_value, result.values.max(dim=-1).values)
    assert th.allclose(result.warm_plan, result.best_plan)  # weights of exactly 1 and 0 up to rounding


def test_schedules_and_elites():
    planner = mppi(n_particles=linear_schedule(32, 4), n_iterations=linear_schedule(4, 1), n_elites=6)
    assert (planner.current_n_particles, planner.current_n_iterations, planner.current_n_elites) == (32, 4, 6)
    planner.update_progress(0.0)
    assert (planner.current_n_particles, planner.current_n_iterations, planner.current_n_elites) == (4, 1, 4)
    recorder = Recorder(quadratic(th.zeros(2, 3, 2)))
    planner.plan(recorder, 2, generator=gen(50))
    assert [call.shape[1] for call in recorder.calls] == [4]


# ---------------------------------------------------------------------------------------------------------- arguments


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_particles": 0}, "`n_particles` must be an int >= 1"),
        ({"n_particles": 2.5}, "n_particles"),
        ({"n_iterations": -1}, "`n_iterations` must be an int >= 0"),
        ({"n_elites": 0}, "`n_elites` must be an int >= 1"),
        ({"n_elites": 1.5}, "n_elites"),
        ({"n_particles": 8, "n_elites": 9}, r"`n_elites` \(9\) must be <= `n_particles` \(8\): lower it"),
        ({"plan_length": 0}, "`plan_length` must be an int >= 1"),
        ({"temperature": 0.0}, "`temperature` must be a finite number > 0, got 0.0: use a positive value"),
        ({"temperature": -1}, "temperature"),
        ({"temperature": math.inf}, "temperature"),
        ({"temperature": "hot"}, "temperature"),
        ({"min_std": -0.1}, "`min_std` must be a finite number >= 0.*relative to the half range"),
        ({"min_std": math.nan}, "min_std"),
        ({"max_std": 0.0}, "`max_std` must be a finite number > 0.*relative to the half range"),
        ({"min_std": 0.5, "max_std": 0.2}, r"`max_std` \(0.2\) must be >= `min_std` \(0.5\): raise max_std or lower"),
        ({"discount": 0.0}, "discount"),
        ({"discount": 1.5}, "discount"),
        ({"action_low": [-1.0, -math.inf]}, "action_low"),
        ({"action_high": [1.0]}, "same shape"),
        ({"action_low": [2.0, 0.0]}, "action_low"),
        ({"dtype": th.int64}, "dtype"),
        ({"dtype": "float32"}, "dtype"),
        ({"device": "gpu0"}, "`device` must be a torch.device or its name"),
        ({"warm_start": "yes"}, "`warm_start` must be True or False"),
    ],
)
def test_invalid_arguments_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        mppi(**kwargs)


def test_batch_size_is_checked():
    with pytest.raises(ValueError, match="batch_size"):
        mppi().plan(quadratic(th.zeros(1, 3, 2)), 0)


# ---------------------------------------------------------------------------------------------------------- in PIP


def test_pip_plans_with_mppi_by_name(tmp_path):
    assert get_planner_class("MPPI") is MPPIPlanner
    planner_kwargs = dict(n_particles=8, n_elites=2, n_iterations=2, plan_length=3, temperature=2.0)
    model = PIP(
        "ContinuousGridWorld-v0",
        learning_starts=30,
        dynamics_kwargs=dict(epochs=1),
        seed=0,
        policy_kwargs=dict(net_arch=[16], planner_class="mppi", planner_kwargs=planner_kwargs),
    )
    assert isinstance(model.policy.planner, MPPIPlanner) and isinstance(model.policy.eval_planner, MPPIPlanner)
    assert model.policy.planner.temperature == 2.0
    model.learn(60)
    obs = np.zeros((1, 2), dtype=np.float32)
    start = np.ones(1, dtype=bool)  # with episode_start, the evaluation planner keeps a warm-start memory
    action, _ = model.predict(obs, episode_start=start, deterministic=True)
    again, _ = model.predict(obs, episode_start=start, deterministic=True)
    assert action.shape == (1, 2) and np.all(np.abs(action) <= 0.1 + 1e-7)
    np.testing.assert_array_equal(action, again)  # same observation, fresh memory: the same random numbers
    memory = model.policy.eval_planner.warm_plan.clone()
    model.save(tmp_path / "mppi")
    loaded = PIP.load(tmp_path / "mppi")
    assert isinstance(loaded.policy.planner, MPPIPlanner)
    assert th.equal(loaded.policy.eval_planner.warm_plan, memory)


def test_rl_zoo_configuration_strings_name_mppi():
    pytest.importorskip("rl_zoo3")
    from sb3_pip.zoo import evaluate_hyperparams

    for planner_class in ("'mppi'", "MPPIPlanner"):
        section = {
            "policy_kwargs": f"dict(net_arch=[16], planner_class={planner_class}, planner_kwargs=dict(n_particles=8, "
            "n_elites=2, n_iterations=LinearSchedule(3, 1), plan_length=3))"
        }
        policy_kwargs = evaluate_hyperparams(section)["policy_kwargs"]
        model = PIP(
            "ContinuousGridWorld-v0", learning_starts=10, dynamics_kwargs=dict(epochs=1), seed=0, policy_kwargs=policy_kwargs
        )
        assert isinstance(model.policy.planner, MPPIPlanner)
        assert model.policy.planner.current_n_iterations == 3
        model.learn(20)


# ---------------------------------------------------------------------------------------------------------- benchmarks


def _benchmark(name: str):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_planner_quality_runs_mppi_beside_pso_and_cem(capsys):
    records = _benchmark("planner_quality").main(["--configs", "default", "cem", "mppi", "--episodes", "2"])
    assert [record["config"] for record in records] == ["optimum", "default", "cem", "mppi"]
    assert [record.get("planner_class") for record in records[1:]] == ["pso", "cem", "mppi"]
    for record in records[1:]:
        assert 0.0 <= record["mean_return"] <= records[0]["mean_return"] + 1e-9
    capsys.readouterr()


def test_planner_speed_times_mppi_beside_pso_and_cem(capsys):
    pytest.importorskip("pyswarms")
    speed = _benchmark("planner_speed")
    # every planner scores the same number of states per decision
    counts = {
        planner: speed.evaluations(planner, speed.planner_settings(speed.CONFIGS["gridworld"], planner))
        for planner in speed.PLANNERS
    }
    assert counts == {"pso": 4 * 50 * 10, "cem": 4 * 50 * 10, "mppi": 4 * 50 * 10}
    argv = [
        "--configs",
        "gridworld",
        "--planners",
        "pso",
        "mppi",
        "--n-envs",
        "2",
        "--seconds",
        "0.01",
        "--reference-max-envs",
        "1",
    ]
    records = speed.main(argv)
    assert [(record["planner"], record["n_envs"]) for record in records] == [("pso", 2), ("mppi", 2)]
    assert records[0]["reference_decisions_per_s"] == records[1]["reference_decisions_per_s"]  # one reference run
    assert all(record["decisions_per_s"] > 0 for record in records)
    capsys.readouterr()
