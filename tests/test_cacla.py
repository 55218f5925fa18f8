"""CACLA in the style of SB3's own tests: run, save/load, predict, determinism, errors, logging, the CACLA rule."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise
from torch import nn

from sb3_pip import CACLA, CACLAPolicy
from sb3_pip.common.planners import linear_schedule

GRID = "ContinuousGridWorld-v0"
PENDULUM = "SparsePendulum-v0"
SMALL = dict(net_arch=[32, 32])


def small_cacla(env=GRID, **kwargs) -> CACLA:
    policy_kwargs = {**SMALL, **kwargs.pop("policy_kwargs", {})}
    defaults = dict(learning_starts=30, batch_size=64, action_noise=0.01, seed=0, policy_kwargs=policy_kwargs)
    defaults.update(kwargs)
    return CACLA("MlpPolicy", env, **defaults)


def actor_weights(model: CACLA) -> list[th.Tensor]:
    return [p.detach().clone() for p in model.actor.parameters()]


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"tau": 0.05},
        {"target_update_interval": 3},
        {"train_freq": 4, "gradient_steps": 2},
        {"train_freq": (1, "episode"), "gradient_steps": -1},
        {"use_variance": True},
        {"use_variance": True, "variance_beta": 0.1, "max_variance_updates": None},
        {"action_noise": None},
        {"action_noise": NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))},
        {"action_noise": OrnsteinUhlenbeckActionNoise(np.zeros(2), 0.1 * np.ones(2))},
        {"actor_learning_rate": 3e-4},
        {"learning_rate": linear_schedule(1e-3, 1e-4), "actor_learning_rate": linear_schedule(1e-3, 0.0)},
        {"n_steps": 3},
        {"policy_kwargs": {"net_arch": dict(pi=[16], vf=[32, 16]), "actor_activation_fn": nn.ReLU}},
        {"policy_kwargs": {"features_extractor_kwargs": dict(n_centers=4)}},
    ],
)
def test_run(kwargs):
    model = small_cacla(**kwargs)
    model.learn(120)
    assert model.num_timesteps >= 120  # episode-based train_freq finishes the episode
    assert model.replay_buffer.size() == model.num_timesteps
    assert model._n_updates > 0


def test_paper_defaults():
    model = CACLA(PENDULUM)
    policy = model.policy
    assert policy.actor_net_arch == policy.critic_net_arch == [1024, 512, 256]
    # the environment's RBF grid of the paper (5x5x17) for both networks, each its own instance
    assert policy.actor.features_extractor.features_dim == policy.critic.features_extractor.features_dim == 425
    assert policy.actor.features_extractor is not policy.critic.features_extractor
    assert isinstance(policy.actor.mu[1], nn.Tanh) and isinstance(policy.actor.mu[-1], nn.Tanh)
    assert isinstance(policy.critic.v_net[1], nn.ReLU)
    assert (model.gamma, model.batch_size, model.buffer_size, model.learning_rate) == (0.95, 256, 1_000_000, 1e-3)
    assert (model.learning_starts, model.gradient_steps) == (100, 1)
    assert (model.train_freq.frequency, model.train_freq.unit.value) == (1, "episode")
    # Table I's noise std 0.5 in torque units is 0.25 in SB3's scaled space ([-2, 2] -> [-1, 1])
    assert isinstance(model.action_noise, NormalActionNoise)
    np.testing.assert_allclose(model.action_noise._sigma, [0.25])
    model.learn(200)
    assert model._n_updates == 1  # one update per episode, once past learning_starts


def test_construction_forms():
    for model in (CACLA(GRID), CACLA("MlpPolicy", gym.make(GRID)), CACLA(CACLAPolicy, GRID)):
        assert isinstance(model.policy, CACLAPolicy)
        assert model.policy.critic.features_extractor.features_dim == 100
    assert CACLA(GRID, action_noise=0.01).action_noise._sigma == pytest.approx([0.1, 0.1])  # [-0.1, 0.1] -> [-1, 1]
    assert CACLA(GRID, action_noise=0.0).action_noise is None


def test_predict_unscales_actor_output():
    model = small_cacla(PENDULUM)
    obs = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -3.0]], dtype=np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    with th.no_grad():
        raw = model.actor(th.as_tensor(obs)).numpy()
    assert np.all(np.abs(raw) <= 1.0)
    np.testing.assert_allclose(actions, 2.0 * raw, rtol=1e-6)  # [-1, 1] -> [-2, 2] torque
    single, _ = model.predict(obs[0], deterministic=True)
    assert single.shape == (1,)
    np.testing.assert_allclose(single, actions[0], rtol=1e-6)


def test_save_load_round_trip(tmp_path):
    model = small_cacla(use_variance=True, actor_learning_rate=5e-4, tau=0.5, train_freq=5)
    model.learn(150)
    obs = np.random.default_rng(0).uniform(0, 1, (5, 2)).astype(np.float32)
    before, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "cacla.zip")
    loaded = CACLA.load(tmp_path / "cacla.zip")
    after, _ = loaded.predict(obs, deterministic=True)
    np.testing.assert_array_equal(before, after)
    for name, tensor in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor, msg=name)
    assert loaded.actor is loaded.policy.actor and loaded.critic_target is loaded.policy.critic_target
    assert loaded.td_error_variance == model.td_error_variance != 1.0
    assert (loaded.use_variance, loaded.actor_learning_rate, loaded.tau) == (True, 5e-4, 0.5)
    assert loaded.actor.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert loaded.actor.optimizer.state_dict()["state"], "actor optimizer state lost"
    np.testing.assert_allclose(loaded.action_noise._sigma, model.action_noise._sigma)

    # learn() continues after load
    loaded.set_env(make_vec_env(GRID, n_envs=1, seed=2))
    loaded.learn(50, reset_num_timesteps=False)
    assert loaded.num_timesteps == 200


def buffer_model(reward: float, **kwargs) -> tuple[CACLA, th.Tensor, th.Tensor]:
    """A model whose replay buffer holds 64 hand-made terminal transitions with the given reward (no env step taken):
    random states, all with the scaled action (0.5, -0.5)."""
    model = small_cacla(learning_starts=0, actor_learning_rate=1e-2, **kwargs)
    model.set_logger(Logger(folder=None, output_formats=[]))
    obs = np.random.default_rng(0).uniform(0, 1, (64, 2)).astype(np.float32)
    actions = np.tile(np.array([0.5, -0.5], dtype=np.float32), (64, 1))  # scaled to [-1, 1], as SB3 stores them
    for o, a in zip(obs, actions, strict=True):
        model.replay_buffer.add(o[None], o[None], a[None], np.array([reward]), np.array([True]), [{}])
    return model, th.as_tensor(obs), th.as_tensor(actions)


def test_actor_unchanged_when_all_td_errors_negative():
    model, _, _ = buffer_model(reward=-100.0)  # terminal transitions: delta = -100 - V(s) < 0
    actor, critic = actor_weights(model), [p.detach().clone() for p in model.critic.parameters()]
    model.train(gradient_steps=3, batch_size=32)
    assert all(th.equal(a, b) for a, b in zip(actor, model.actor.parameters(), strict=True))
    assert not all(th.equal(a, b) for a, b in zip(critic, model.critic.parameters(), strict=True))
    assert model.logger.name_to_value["train/positive_td_fraction"] == 0.0
    assert model.logger.name_to_value["train/actor_updates"] == 0
    assert "train/actor_loss" not in model.logger.name_to_value


def test_actor_regressed_toward_actions_when_all_td_errors_positive():
    model, obs, actions = buffer_model(reward=100.0)
    with th.no_grad():
        error_before = (model.actor(obs) - actions).pow(2).mean()
    model.train(gradient_steps=30, batch_size=64)
    with th.no_grad():
        error_after = (model.actor(obs) - actions).pow(2).mean()
    assert model.logger.name_to_value["train/positive_td_fraction"] == 1.0
    assert model.logger.name_to_value["train/actor_updates"] == 30
    assert error_after < 0.1 * error_before


def test_actor_uses_only_positive_td_samples():
    # half the transitions rewarded (delta > 0) with action (0.5, -0.5), half punished (delta < 0) with the opposite
    model, obs, actions = buffer_model(reward=100.0)
    model.replay_buffer.rewards[32:64] = -100.0
    model.replay_buffer.actions[32:64] = -model.replay_buffer.actions[32:64]
    model.train(gradient_steps=30, batch_size=64)
    assert model.logger.name_to_value["train/positive_td_fraction"] == pytest.approx(0.5, abs=0.15)
    with th.no_grad():
        prediction = model.actor(obs)
    assert (prediction - actions).pow(2).mean() < 0.05 < (prediction + actions).pow(2).mean()


def test_variance_update_counts():
    model = small_cacla(use_variance=True, variance_beta=0.1)
    model.td_error_variance = 0.25  # sqrt: 0.5
    td = th.tensor([1.0, 0.2, -1.0, 0.0, 0.6, 3.0])
    counts = model._actor_update_counts(td)
    assert counts.tolist() == [2, 1, 0, 0, 2, 6]
    var = 0.25
    for delta in td.tolist():  # the running variance, one TD error at a time
        var = 0.9 * var + 0.1 * delta**2
    assert model.td_error_variance == pytest.approx(var)
    model.max_variance_updates = 3
    model.td_error_variance = 0.25
    assert model._actor_update_counts(td).tolist() == [2, 1, 0, 0, 2, 3]
    model.use_variance = False
    assert model._actor_update_counts(td).tolist() == [1, 1, 0, 0, 1, 1]


def test_variance_repeats_actor_updates():
    model, _, _ = buffer_model(reward=100.0, use_variance=True, max_variance_updates=4)
    model.train(gradient_steps=2, batch_size=32)
    assert model.logger.name_to_value["train/actor_updates"] == 8  # delta / sqrt(var) >> 4 for every sample
    assert model.td_error_variance > 1.0


class Bandit(gym.Env):
    """One-step episodes: observe ``x`` in ``[-1, 1]``, act ``a`` in ``[-2, 2]``, reward ``-(a - x)^2``."""

    observation_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    action_space = spaces.Box(-2.0, 2.0, (1,), dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1, 1, (1,)).astype(np.float32)
        return self.x, {}

    def step(self, action):
        return self.x, -float((action[0] - self.x[0]) ** 2), True, False, {}


@pytest.mark.slow
def test_learns_a_contextual_bandit():
    model = CACLA(
        "MlpPolicy",
        Bandit(),
        learning_starts=200,
        batch_size=64,
        train_freq=1,
        action_noise=0.3,
        seed=0,
        policy_kwargs=dict(net_arch=[32], features_extractor_kwargs=dict(n_centers=9)),
    )
    xs = np.linspace(-0.9, 0.9, 7, dtype=np.float32)[:, None]
    error_before = np.abs(model.predict(xs, deterministic=True)[0] - xs).mean()
    model.learn(1000)
    error_after = np.abs(model.predict(xs, deterministic=True)[0] - xs).mean()
    assert error_after < 0.15 < error_before, (error_before, error_after)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"tau": 0.0}, "tau"),
        ({"tau": 1.5}, "tau"),
        ({"target_update_interval": 0}, "target_update_interval"),
        ({"variance_beta": 0.0}, "variance_beta"),
        ({"max_variance_updates": 0}, "max_variance_updates"),
        ({"action_noise": -0.1}, "action_noise"),
        ({"action_noise": "gaussian"}, "action_noise"),
        ({"actor_learning_rate": -1.0}, "actor_learning_rate"),
        ({"policy_kwargs": {"net_arch": dict(pi=[8], qf=[8])}}, "net_arch"),
        ({"policy_kwargs": {"net_arch": [8, 0]}}, "net_arch"),
        ({"train_freq": (1, "fortnight")}, "train_freq"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        CACLA(GRID, **kwargs)
