"""
The experiment pipeline's units: statistics against hand-computed values, the rl-zoo-style hyperparameter helper,
the evaluation (seeded starts, success rate), the launcher, and the runner's reuse and refusal of finished runs.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

import sb3_pip  # noqa: F401  (registers the environments)
from sb3_pip.experiments import AlgoConfig, LocalLauncher, RunResult, RunSpec, execute, plan, run
from sb3_pip.experiments.envs import eval_env_kwargs, max_episode_steps
from sb3_pip.experiments.evaluation import EVAL_SEED, evaluate, evaluate_episodes, make_eval_env
from sb3_pip.experiments.hyperparams import has_section, make_action_noise, model_kwargs, parse_schedule, read_section
from sb3_pip.experiments.stats import (
    aggregate,
    bootstrap_ci,
    final_mean,
    first_reaching,
    iqm,
    mean_and_band,
    moving_average,
    steps_to_episodes,
)
from sb3_pip.zoo import config_path

GRID, PENDULUM = "ContinuousGridWorld-v0", "SparsePendulum-v0"

# --- statistics, by hand ------------------------------------------------------------------------------------------------


def test_moving_average_is_trailing_and_expands_at_the_start():
    np.testing.assert_allclose(moving_average([0, 1, 2, 3, 4], 2), [0, 0.5, 1.5, 2.5, 3.5])
    np.testing.assert_allclose(moving_average([0, 1, 2, 3, 4], 3), [0, 0.5, 1, 2, 3])
    np.testing.assert_allclose(moving_average([4, 2], 10), [4, 3])
    with pytest.raises(ValueError, match="window"):
        moving_average([1.0], 0)


def test_mean_and_band_over_seeds():
    mean, low, high = mean_and_band([[0, 0, 3], [10, 20]])  # cut to the shorter curve
    np.testing.assert_allclose(mean, [5, 10])
    np.testing.assert_allclose(low, [0.5, 1.0])  # 5th percentile, linear interpolation: 0 + 0.05 * 10
    np.testing.assert_allclose(high, [9.5, 19.0])
    mean, low, high = mean_and_band([[1, 2]])  # one seed: the band is the curve
    np.testing.assert_allclose(low, high)
    _, low, high = mean_and_band([[0, 5], [10, 1], [4, 3]], 0, 100)  # (0, 100): from the lowest to the highest seed
    np.testing.assert_allclose(low, [0, 1]) and np.testing.assert_allclose(high, [10, 5])


def test_steps_to_episodes():
    np.testing.assert_array_equal(steps_to_episodes([15, 30, 44, 60], [15] * 4), [1, 2, 2, 4])
    np.testing.assert_array_equal(steps_to_episodes([9, 10, 16, 30], [10, 5, 15]), [0, 1, 2, 3])


def test_episodes_to_a_threshold_and_the_final_mean():
    assert first_reaching([10, 20, 30], [0.2, 0.9, 1.0], 0.9) == 20
    assert first_reaching([10, 20, 30], [0.2, 0.5, 0.8], 0.9) is None
    assert isinstance(first_reaching(np.array([1, 2]), [0, 1], 1), int)  # a Python int (JSON)
    assert final_mean([0, 0, 0, 0, 0, 0, 0, 0, 0, 5]) == 5  # the last 10%: one of ten
    assert final_mean([1, 2, 3]) == 3  # at least one value
    assert final_mean(list(range(25))) == pytest.approx(23)  # 10% of 25 rounded up: 22, 23, 24


def test_iqm_cuts_a_quarter_from_each_end():
    assert iqm([8, 1, 2, 3, 4, 5, 6, 7]) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert iqm([0, 0, 0, 100]) == 0  # mean of the middle two
    assert iqm([3, 1, 2]) == pytest.approx(2)  # int(3 / 4) = 0 cut: the mean (scipy's trim_mean(x, 0.25))
    np.testing.assert_allclose(iqm(np.array([[1, 2, 3, 100], [4, 4, 4, 4]]), axis=-1), [2.5, 4])


def test_bootstrap_ci():
    assert bootstrap_ci([2.0, 2.0, 2.0]) == (2.0, 2.0)
    assert bootstrap_ci([7.0]) == (7.0, 7.0)  # one run: the point
    # two runs 0 and 1: resampled means are 0, 0.5, 1 with probability 1/4, 1/2, 1/4 -> the 95% interval is [0, 1]
    assert bootstrap_ci([0.0, 1.0], statistic=np.mean, reps=4000) == (0.0, 1.0)
    # three runs 0, 0, 1: resampled means 0, 1/3, 2/3, 1 with probability 8/27, 12/27, 6/27, 1/27; the 5th percentile
    # is 0 and the 95th 2/3 (the cumulative probability up to 2/3 is 26/27 > 0.95)
    low, high = bootstrap_ci([0.0, 0.0, 1.0], statistic=np.mean, reps=20_000, confidence=0.9)
    assert (low, high) == (0.0, pytest.approx(2 / 3))
    values = np.random.default_rng(1).normal(size=7)
    low, high = bootstrap_ci(values)
    assert low < iqm(values) < high and bootstrap_ci(values) == (low, high)  # seeded: the same interval again
    with pytest.raises(ValueError, match="at least one"):
        bootstrap_ci([])


def test_aggregate_leaves_out_the_seeds_without_a_value():
    stat = aggregate([4.0, None, 4.0])
    assert stat == {"iqm": 4.0, "ci": (4.0, 4.0), "per_seed": [4.0, None, 4.0], "n": 2}
    assert aggregate([None, None]) == {"iqm": None, "ci": None, "per_seed": [None, None], "n": 0}


# --- rl-zoo-style hyperparameters ---------------------------------------------------------------------------------------


def test_schedules_and_action_noise():
    assert parse_schedule(0.001) == 0.001
    schedule = parse_schedule("lin_1e-3")  # rl-zoo: the initial value times the remaining progress
    for progress in (1.0, 0.5, 0.0):
        assert schedule(progress) == pytest.approx(1e-3 * progress)
    with pytest.raises(ValueError, match="unknown schedule"):
        parse_schedule("exp_1e-3")
    noise = make_action_noise(" normal", 0.25, 2)
    assert isinstance(noise, NormalActionNoise) and np.all(noise._sigma == 0.25) and np.all(noise._mu == 0)
    assert isinstance(make_action_noise("ornstein-uhlenbeck", 0.1, 1), OrnsteinUhlenbeckActionNoise)
    with pytest.raises(ValueError, match="unknown noise_type"):
        make_action_noise("uniform", 0.1, 1)


def test_model_kwargs_of_the_bundled_configurations():
    from sb3_pip import RBFFeaturesExtractor

    space = gym.make(GRID).action_space
    policy, kwargs = model_kwargs(read_section(config_path("td3"), GRID), space)
    assert policy == "MlpPolicy" and "n_timesteps" not in kwargs and "noise_type" not in kwargs
    assert kwargs["policy_kwargs"]["features_extractor_class"] is RBFFeaturesExtractor  # the string, evaluated
    assert isinstance(kwargs["action_noise"], NormalActionNoise) and float(kwargs["action_noise"]._sigma[0]) == 0.1
    _, kwargs = model_kwargs(read_section(config_path("pip"), GRID), space, {"learning_rate": "lin_1e-3"}, {"net_arch": [8]})
    assert kwargs["train_freq"] == (1, "episode")  # a YAML list, as a tuple
    assert kwargs["policy_kwargs"]["net_arch"] == [8] and kwargs["policy_kwargs"]["planner_class"] == "pso"  # merged
    assert kwargs["learning_rate"](0.5) == pytest.approx(5e-4)
    _, kwargs = model_kwargs({}, space, {"gamma": 0.95})
    assert kwargs == {"gamma": 0.95}
    with pytest.raises(ValueError, match="normalize"):
        model_kwargs({"normalize": True}, space)
    with pytest.raises(KeyError, match="no section for Pendulum-v1"):
        read_section(config_path("pip"), "Pendulum-v1")


def test_has_section_reads_the_sections_of_a_file(tmp_path):
    assert has_section(config_path("pip"), GRID) and not has_section(config_path("pip"), "Pendulum-v1")
    empty = tmp_path / "empty.yml"
    empty.write_text("")
    assert not has_section(empty, GRID)  # an empty file has no section


# --- evaluation ---------------------------------------------------------------------------------------------------------


class TowardsTheGoal:
    """A deterministic policy for the grid world: half of the way to the goal's centre, in steps of at most 0.1."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.clip(0.5 * (0.5 - obs), -0.1, 0.1).astype(np.float32), None


def test_evaluation_starts_from_the_same_states_and_counts_successes():
    assert eval_env_kwargs(PENDULUM) == {"reset_mode": "lower_half"} and eval_env_kwargs(GRID) == {}
    assert max_episode_steps(GRID) == 15 and max_episode_steps(PENDULUM) == 100
    eval_env = make_eval_env(GRID, seed=3)
    first = evaluate(TowardsTheGoal(), eval_env, 6)
    assert evaluate(TowardsTheGoal(), eval_env, 6) == first  # the same starts at every evaluation
    # by hand: episode i starts from reset(seed=EVAL_SEED + 1000 * seed + i)
    env, policy, successes, returns = gym.make(GRID), TowardsTheGoal(), [], []
    for episode in range(6):
        obs, _ = env.reset(seed=EVAL_SEED + 3000 + episode)
        done, total = False, 0.0
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
            total, done = total + reward, terminated or truncated
        successes.append(info["is_success"])
        returns.append(total)
    assert first == (np.mean(successes), np.mean(returns)) and 0 < first[1]
    pendulum = make_eval_env(PENDULUM, seed=0).envs[0]
    assert pendulum.unwrapped.reset_mode == "lower_half"


@pytest.mark.parametrize("n_envs", [4, 6])
def test_evaluation_side_by_side_starts_from_the_same_states(n_envs):
    one = evaluate_episodes(TowardsTheGoal(), make_eval_env(GRID, seed=3), 6)
    side_by_side = make_eval_env(GRID, seed=3, n_envs=n_envs)
    batched = evaluate_episodes(TowardsTheGoal(), side_by_side, 6)
    assert batched[0] == one[0] and sorted(batched[1]) == sorted(one[1]) and len(set(one[1])) > 1
    assert evaluate_episodes(TowardsTheGoal(), side_by_side, 6) == batched  # and again at the next evaluation
    with pytest.raises(ValueError, match="n_envs=0"):
        make_eval_env(GRID, seed=3, n_envs=0)


# --- launcher and runner ------------------------------------------------------------------------------------------------


def _spec(tmp_path, episodes=3, seed=0, algo="sac", eval_every=2) -> RunSpec:
    config = AlgoConfig("sac", hyperparams={"gamma": 0.95, "learning_starts": 10, "policy_kwargs": {"net_arch": [8]}})
    return RunSpec(algo, GRID, seed, episodes, eval_every, 1, config, tmp_path / f"{algo}_{seed}.json")


def _odd_seeds_fail(spec: RunSpec) -> dict:
    if spec.seed % 2:
        raise ValueError(f"seed {spec.seed} is odd")
    return {"seed": spec.seed}


@pytest.mark.parametrize("jobs", [1, 2])
def test_the_local_launcher_reports_each_outcome(tmp_path, jobs, capsys):
    specs = [_spec(tmp_path, seed=seed) for seed in range(3)]
    started = []
    outcomes = list(LocalLauncher(jobs).launch(_odd_seeds_fail, specs, started.append))
    assert started == specs
    assert sorted((o.spec.seed, o.record, o.error) for o in outcomes) == [
        (0, {"seed": 0}, None),
        (1, None, "ValueError: seed 1 is odd"),
        (2, {"seed": 2}, None),
    ]
    if jobs == 1:  # the traceback goes to stderr (a child process's too, not captured here)
        assert "seed 1 is odd" in capsys.readouterr().err
    with pytest.raises(ValueError, match="jobs"):
        LocalLauncher(0)


def test_a_run_trains_evaluates_and_is_reused_only_with_its_settings(tmp_path):
    spec = _spec(tmp_path)
    assert plan([spec]).todo == [spec]
    lines = []
    records, failed = run([spec], LocalLauncher(1), lines.append)
    assert failed == [] and lines[0] == f"started {spec.name} (3 episodes)" and "[1/1] finished" in lines[1]
    (record,) = records
    assert record["algo"] == "sac" and record["config"]["hyperparams"]["gamma"] == 0.95 and record["episodes_done"] == 3
    assert [e["episode"] for e in record["evals"]] == [2, 3]  # every 2 episodes and after the last
    assert len(record["train_returns"]) == len(record["train_lengths"]) == len(record["train_successes"]) == 3
    result = RunResult.from_record(record)
    assert result.eval_curve("success")[0].tolist() == [2, 3] and result.training_curve(2)[1].shape == (3,)
    (reused, stored), *_ = plan([spec]).reused
    assert reused == spec and stored == record
    longer = _spec(tmp_path, episodes=4)
    assert [s for s, _ in plan([longer]).conflicts] == [longer]
    assert plan([spec], force=True).todo == [spec]
    assert execute(longer)["episodes_done"] == 4 and plan([longer]).reused
