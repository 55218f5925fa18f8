"""
PIP and CACLA through the checks of SB3's own tests/test_save_load.py: the whole model saved and loaded (with and
without an environment, on each device), the policy alone, the replay buffer, and ``set_env``.
"""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_pip import PIP
from tests.algorithms import ALGOS, GRID, PENDULUM, POLICIES, observations, quick_model

DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.gpu)]


def assert_same_tensors(policy, loaded) -> None:
    """The two policies hold the same tensors (networks, PIP's dynamics model and statistics)."""
    state, loaded_state = policy.state_dict(), loaded.state_dict()
    assert state.keys() == loaded_state.keys()
    for name, tensor in state.items():
        th.testing.assert_close(loaded_state[name], tensor, msg=name)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env_id", [GRID, pytest.param(PENDULUM, marks=pytest.mark.slow)])
def test_save_load(tmp_path, model_class, env_id):
    model = quick_model(model_class, env_id)
    model.learn(300)
    obs = observations(env_id)
    model.predict(obs, deterministic=True)  # PIP's evaluation planner now has a warm-start memory, saved with the model
    model.save(tmp_path / "model.zip")
    expected, _ = model.predict(obs, deterministic=True)

    loaded = model_class.load(tmp_path / "model.zip")  # no environment: enough to predict
    assert loaded.env is None
    actions, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-6)
    assert_same_tensors(model.policy, loaded.policy)
    assert loaded.num_timesteps == model.num_timesteps

    # with an environment, learning goes on from the saved step count
    loaded = model_class.load(tmp_path / "model.zip", env=make_vec_env(env_id, n_envs=1, seed=2))
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps >= model.num_timesteps + 100


@pytest.mark.parametrize("model_class", ALGOS)
def test_learning_goes_on_after_set_env(tmp_path, model_class):
    model = quick_model(model_class, GRID)
    model.learn(150)  # ten grid-world episodes: an update at the end of each
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip")
    loaded.set_env(make_vec_env(GRID, n_envs=1, seed=2))
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.num_timesteps == 210
    # a new environment with other spaces is refused
    with pytest.raises(ValueError, match="spaces do not match"):
        loaded.set_env(make_vec_env(PENDULUM, n_envs=1))


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("device", DEVICES)
def test_save_load_device(tmp_path, model_class, device):
    model = quick_model(model_class, GRID, device=device)
    model.learn(100)
    obs = observations(GRID)
    model.save(tmp_path / "model.zip")
    expected, _ = model.predict(obs, deterministic=True)
    loaded = model_class.load(tmp_path / "model.zip", device=device)
    assert loaded.device.type == device
    assert {parameter.device.type for parameter in loaded.policy.parameters()} == {device}
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], expected, rtol=0, atol=1e-6)
    # a model saved on any device loads on the CPU
    on_cpu = model_class.load(tmp_path / "model.zip", device="cpu")
    assert {parameter.device.type for parameter in on_cpu.policy.parameters()} == {"cpu"}


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("env_id", [GRID, pytest.param(PENDULUM, marks=pytest.mark.slow)])
def test_save_load_policy(tmp_path, model_class, env_id):
    model = quick_model(model_class, env_id)
    model.learn(300)
    model.policy.save(tmp_path / "policy.pkl")
    policy = POLICIES[model_class].load(tmp_path / "policy.pkl")
    assert type(policy) is type(model.policy)
    obs = observations(env_id)
    expected, _ = model.policy.predict(obs, deterministic=True)
    actions, _ = policy.predict(obs, deterministic=True)
    np.testing.assert_allclose(actions, expected, rtol=0, atol=1e-6)
    assert_same_tensors(model.policy, policy)


@pytest.mark.parametrize("model_class", ALGOS)
def test_a_policy_subclass_saves_its_own_arguments_with_nothing_to_list(tmp_path, model_class):
    base = POLICIES[model_class]
    model = quick_model(model_class, GRID)
    extra = {"world_model": model.world_model} if model_class is PIP else {}

    class Scaled(base):  # type: ignore[valid-type, misc]
        def __init__(self, *args, scale: float = 1.0, **kwargs):
            self.scale = scale
            super().__init__(*args, **kwargs)

    class Forgetful(base):  # type: ignore[valid-type, misc]
        def __init__(self, observation_space, action_space, lr_schedule, width: int = 3):
            super().__init__(observation_space, action_space, lr_schedule, **extra)

    scaled = Scaled(model.observation_space, model.action_space, model.lr_schedule, scale=2.5, **extra)
    assert scaled._get_constructor_parameters()["scale"] == 2.5
    forgetful = Forgetful(model.observation_space, model.action_space, model.lr_schedule)
    with pytest.raises(AttributeError, match="takes `width` but keeps no attribute `width`"):
        forgetful.save(tmp_path / "policy.pkl")


@pytest.mark.parametrize("model_class", ALGOS)
def test_save_load_replay_buffer(tmp_path, model_class):
    model = quick_model(model_class, GRID)
    model.learn(120)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    other = quick_model(model_class, GRID)
    other.load_replay_buffer(tmp_path / "buffer.pkl")
    assert other.replay_buffer.size() == 120
    np.testing.assert_array_equal(other.replay_buffer.observations, model.replay_buffer.observations)
    np.testing.assert_array_equal(other.replay_buffer.actions, model.replay_buffer.actions)
    np.testing.assert_array_equal(other.replay_buffer.rewards, model.replay_buffer.rewards)
