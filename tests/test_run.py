"""
PIP and CACLA through the checks of SB3's own tests/test_run.py: learning a few hundred steps on the grid world (PIP
with the perfect model) and on Pendulum-v1 (PIP with its learned model), several environments, devices, determinism.
"""

import os

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_pip import CACLA, PIP
from sb3_pip.common.dynamics import PerfectDynamics
from sb3_pip.common.features import NormalizedFeaturesExtractor, RBFFeaturesExtractor
from tests.algorithms import ALGOS, FAST_PLANNER, GRID, PENDULUM, in_bounds, quick_model
from tests.space_envs import DiscreteActions, ImageObs, Unbounded

DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.gpu)]


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env_id", [GRID, PENDULUM])
def test_run(model_class, env_id):
    model = quick_model(model_class, env_id)
    model.learn(300)
    assert model.num_timesteps >= 300  # updates once per episode: the last episode is finished
    assert model.replay_buffer.size() == model.num_timesteps
    assert model._n_updates > 0
    obs, _ = gym.make(env_id).reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == gym.make(env_id).action_space.shape and in_bounds(action, env_id)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("n_envs", [1, 2, 4])
def test_vectorized_envs(model_class, n_envs):
    # PIP with its learned model: fitted on the transitions of all the environments
    extra = dict(dynamics_model="learned", learning_starts=40, dynamics_kwargs=dict(epochs=2)) if model_class is PIP else {}
    model = quick_model(model_class, GRID, n_envs=n_envs, gradient_steps=1, **extra)
    if n_envs > 1:  # one episode of each env (15 steps) between updates, one gradient step per episode
        assert (model.train_freq.frequency, model.train_freq.unit.value) == (15, "step")
        assert model.gradient_steps == n_envs
    model.learn(160)
    assert model.n_envs == n_envs and model.replay_buffer.size() * n_envs == model.num_timesteps
    actions, _ = model.predict(model.env.reset(), deterministic=True)
    assert actions.shape == (n_envs, 2)
    assert np.all(np.abs(actions) <= 0.1 + 1e-7)
    if model_class is PIP:  # PIP plans for all the environments in one batch
        assert model.policy.last_plan.best_plan.shape == (n_envs, FAST_PLANNER["plan_length"], 2)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("device", DEVICES)
def test_device(model_class, device):
    extra = {"use_variance": True} if model_class is not PIP else {}
    model = quick_model(model_class, GRID, device=device, **extra)
    model.learn(100)
    assert model.device.type == device
    assert {parameter.device.type for parameter in model.policy.parameters()} == {device}
    if model_class is PIP:
        assert model.policy.planner.device.type == device
        assert isinstance(model.policy.dynamics, PerfectDynamics)
    action, _ = model.predict(np.full(2, 0.2, dtype=np.float32), deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 0.1 + 1e-7)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.slow
def test_deterministic(model_class):
    # PIP with its learned model: fitting the world model is part of what must repeat
    extra = dict(dynamics_model="learned", learning_starts=50, dynamics_kwargs=dict(epochs=2)) if model_class is PIP else {}
    results = []
    for _ in range(2):
        model = quick_model(model_class, seed=7, **extra)
        model.learn(150)
        obs, _ = gym.make(GRID).reset(seed=4)
        results.append((model.replay_buffer.actions[:150].copy(), model.predict(obs, deterministic=True)[0]))
    np.testing.assert_array_equal(results[0][0], results[1][0])
    np.testing.assert_array_equal(results[0][1], results[1][1])
    model = quick_model(model_class, seed=8, **extra)
    model.learn(150)
    assert not np.array_equal(model.replay_buffer.actions[:150], results[0][0])


@pytest.mark.parametrize("model_class", ALGOS)
def test_predict_batch_and_single(model_class):
    model = quick_model(model_class, PENDULUM)
    obs = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -3.0]], dtype=np.float32)
    actions, state = model.predict(obs, deterministic=True)
    assert actions.shape == (2, 1) and state is None and in_bounds(actions, PENDULUM)
    single, _ = model.predict(obs[0], deterministic=True)
    assert single.shape == (1,) and in_bounds(single, PENDULUM)


@pytest.mark.parametrize("model_class", ALGOS)
def test_bad_spaces(model_class):
    with pytest.raises(ValueError, match="Box action space"):
        model_class("MlpPolicy", DiscreteActions())
    with pytest.raises(ValueError, match="1-D Box observation"):
        model_class("MlpPolicy", ImageObs())
    # an unbounded observation gets standardised observations by default; the RBF grid asked for needs its range
    model = model_class("MlpPolicy", Unbounded())
    assert isinstance(model.policy.critic.features_extractor, NormalizedFeaturesExtractor)
    with pytest.raises(ValueError, match="unbounded"):
        model_class("MlpPolicy", Unbounded(), policy_kwargs=dict(features_extractor_class=RBFFeaturesExtractor))
    model_class("MlpPolicy", Unbounded(), policy_kwargs=dict(features_extractor_kwargs=dict(n_centers=3, low=-2.0, high=2.0)))
    # episode-based training with several envs needs a time limit to convert it to steps
    with pytest.raises(ValueError, match="train_freq"):
        model_class(
            "MlpPolicy", DummyVecEnv([Unbounded] * 2), policy_kwargs=dict(features_extractor_kwargs=dict(low=-2, high=2))
        )
    with pytest.raises(ValueError, match="environment"):
        model_class()


# what each algorithm logs to TensorBoard, and how it is trained for it: PIP with its learned model, CACLA with the
# TD-error variance
LOGGED = {
    PIP: (
        dict(dynamics_model="learned", learning_starts=50, dynamics_kwargs=dict(epochs=2), verbose=0),
        (300, 60),
        {
            "rollout/ep_rew_mean",
            "train/critic_loss",
            "train/dynamics_loss",
            "train/dynamics_val_loss",
            "planner/best_value",
            "planner/mean_value",
            "planner/time_per_step_ms",
            "planner/decisions_per_s",
        },
    ),
    CACLA: (
        dict(use_variance=True),
        (150, 30),
        {
            "rollout/ep_rew_mean",
            "train/critic_loss",
            "train/actor_loss",
            "train/positive_td_fraction",
            "train/learning_rate",
            "train/actor_learning_rate",
            "train/td_error_variance",
        },
    ),
}


@pytest.mark.parametrize("model_class", ALGOS)
def test_tensorboard_logging(tmp_path, model_class):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    kwargs, (first, second), expected = LOGGED[model_class]
    model = quick_model(model_class, tensorboard_log=str(tmp_path), **kwargs)
    model.learn(first, log_interval=2)
    model.learn(second, reset_num_timesteps=True)
    name = model_class.__name__
    assert sorted(os.listdir(tmp_path)) == [f"{name}_1", f"{name}_2"]
    events = EventAccumulator(str(tmp_path / f"{name}_1"))
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert expected <= tags, expected - tags
    for tag in expected:
        assert all(np.isfinite(e.value) for e in events.Scalars(tag)), tag


@pytest.mark.parametrize("model_class", ALGOS)
def test_progress_bar(model_class, monkeypatch):
    from stable_baselines3.common.callbacks import ProgressBarCallback

    bars = []
    close = ProgressBarCallback._on_training_end

    def record_and_close(callback: ProgressBarCallback) -> None:
        bars.append((callback.pbar.n, callback.pbar.total))
        close(callback)

    monkeypatch.setattr(ProgressBarCallback, "_on_training_end", record_and_close)
    model = quick_model(model_class)
    model.learn(60, progress_bar=True)
    # one bar, over the steps asked for, that counted every step taken
    assert bars == [(model.num_timesteps, 60)] and model.num_timesteps >= 60
