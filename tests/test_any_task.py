"""PIP and CACLA on tasks beyond the paper's: any 1-D Box (bounded or not), huge bounds, Dict observations."""

from __future__ import annotations

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import is_vecenv_wrapped

from sb3_pip import CACLA, PIP
from sb3_pip.common.features import NormalizedFeaturesExtractor, RBFFeaturesExtractor
from sb3_pip.common.flatten import VecFlattenObservation
from tests.algorithms import ALGOS, FAST_PLANNER, SMALL_NET
from tests.space_envs import DriftEnv

FLOAT32_MAX = float(np.finfo(np.float32).max)


def settings(model_class):
    policy_kwargs = dict(net_arch=list(SMALL_NET))
    if model_class is PIP:
        policy_kwargs["planner_kwargs"] = dict(FAST_PLANNER)
        return dict(learning_starts=60, dynamics_kwargs=dict(epochs=2), policy_kwargs=policy_kwargs, seed=0)
    return dict(learning_starts=30, batch_size=32, action_noise=0.1, policy_kwargs=policy_kwargs, seed=0)


def finite_state(model) -> bool:
    """Whether every weight and statistic of the policy is finite (the observation bounds may be infinite)."""
    state = model.policy.state_dict()
    tensors = [t for k, t in state.items() if isinstance(t, th.Tensor) and t.is_floating_point() and "obs_" not in k]
    return all(bool(th.isfinite(t).all()) for t in tensors)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("bound", [np.inf, FLOAT32_MAX])
def test_unbounded_and_huge_bounded_boxes_learn_without_nan(model_class, bound, tmp_path):
    model = model_class("MlpPolicy", DriftEnv(bound=bound), **settings(model_class))
    extractor = model.policy.critic.features_extractor
    assert isinstance(extractor, NormalizedFeaturesExtractor)
    model.learn(120)
    assert extractor.count.item() >= 120  # statistics of the observations collected
    assert np.allclose(extractor.mean.numpy()[2:], 1000.0, atol=60.0)
    assert finite_state(model)
    obs = np.stack([DriftEnv(bound=bound).reset(seed=i)[0] for i in range(3)])
    fresh = np.ones(len(obs), dtype=bool)  # new episodes: no warm-start memory
    actions, _ = model.predict(obs, episode_start=fresh, deterministic=True)
    assert np.isfinite(actions).all()
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip", env=DriftEnv(bound=bound))
    assert th.equal(loaded.policy.critic.features_extractor.mean, extractor.mean)
    np.testing.assert_allclose(loaded.predict(obs, episode_start=fresh, deterministic=True)[0], actions)


def test_eight_dimensions_build_where_the_product_grid_could_not():
    model = PIP("MlpPolicy", DriftEnv(dim=8, bound=5.0), **settings(PIP))
    assert model.policy.critic.features_extractor.features_dim == 8
    # the RBF grid stays available where asked for, and says why it cannot be built with 10 centres
    with pytest.raises(ValueError, match="max_features"):
        PIP("MlpPolicy", DriftEnv(dim=8, bound=5.0), policy_kwargs=dict(features_extractor_kwargs=dict(n_centers=10)))


def test_environments_that_declare_a_grid_keep_it():
    model = PIP("ContinuousGridWorld-v0", dynamics_model="perfect", learning_starts=0)
    assert isinstance(model.policy.critic.features_extractor, RBFFeaturesExtractor)
    assert model.policy.critic.features_extractor.n_centers == (10, 10)


@pytest.mark.parametrize("model_class", ALGOS)
@pytest.mark.parametrize("policy", ["MlpPolicy", "MultiInputPolicy"])
def test_dict_observations_are_flattened(model_class, policy, tmp_path):
    model = model_class(policy, DriftEnv(dim=3, dict_obs=True), **settings(model_class))
    assert is_vecenv_wrapped(model.get_env(), VecFlattenObservation)
    assert model.observation_space == spaces.Box(-np.inf, np.inf, (5,), dtype=np.float32)
    model.learn(80)
    assert finite_state(model)
    obs = model.get_env().reset()
    fresh = np.ones(len(obs), dtype=bool)
    actions, _ = model.predict(obs, episode_start=fresh, deterministic=True)
    model.save(tmp_path / "model.zip")
    loaded = model_class.load(tmp_path / "model.zip", env=DriftEnv(dim=3, dict_obs=True))
    np.testing.assert_allclose(loaded.predict(obs, episode_start=fresh, deterministic=True)[0], actions)


@pytest.mark.parametrize("model_class", ALGOS)
def test_a_model_trained_on_dict_observations_acts_on_them(model_class, tmp_path):
    env = DriftEnv(dim=3, dict_obs=True)
    model = model_class("MultiInputPolicy", env, **settings(model_class))
    model.learn(70)
    assert model.dict_observation_space == env.observation_space
    obs, _ = env.reset(seed=1)
    flat = np.concatenate([np.asarray(obs[key], dtype=np.float32).reshape(-1) for key in env.observation_space.spaces])
    one, _ = model.predict(obs, deterministic=True)  # one Dict observation, as the environment gives it
    assert one.shape == env.action_space.shape
    np.testing.assert_array_equal(one, model.predict(flat, deterministic=True)[0])
    batch = {key: np.stack([value, value]) for key, value in obs.items()}  # a VecEnv's batch of two
    actions, _ = model.predict(batch, deterministic=True)
    np.testing.assert_allclose(actions, np.stack([one, one]), rtol=0, atol=1e-6)  # a batched matmul may round apart
    mean, _ = evaluate_policy(model, DriftEnv(dim=3, dict_obs=True), n_eval_episodes=1, deterministic=True)
    assert np.isfinite(mean)
    model.save(tmp_path / "dict.zip")
    loaded = model_class.load(tmp_path / "dict.zip")  # no env: the Dict space travels in the file
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], one)
    assert np.isfinite(evaluate_policy(loaded, DriftEnv(dim=3, dict_obs=True), n_eval_episodes=1)[0])
    with pytest.raises(ValueError, match="keys"):
        model.predict({"other": flat}, deterministic=True)


def test_discrete_actions_keep_their_error():
    class DiscreteDict(DriftEnv):
        def __init__(self):
            super().__init__(dim=2, dict_obs=True)
            self.action_space = spaces.Discrete(3)

    for model_class in (PIP, CACLA):
        with pytest.raises(ValueError, match="Box action space"):
            model_class("MlpPolicy", DiscreteDict())


def test_a_model_saved_with_the_rbf_grid_loads_with_it(tmp_path):
    env = DriftEnv(dim=2, bound=2000.0)
    model = PIP("MlpPolicy", env, policy_kwargs=dict(features_extractor_class=RBFFeaturesExtractor, net_arch=[8]))
    model.save(tmp_path / "rbf.zip")
    loaded = PIP.load(tmp_path / "rbf.zip", env=env)
    assert isinstance(loaded.policy.critic.features_extractor, RBFFeaturesExtractor)
    assert loaded.policy.critic.features_extractor.features_dim == 100
