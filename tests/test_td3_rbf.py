"""SB3's own TD3 trains through the RBF features (the paper's baseline)."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import TD3
from stable_baselines3.common.noise import NormalActionNoise

from sb3_pip import RBFFeaturesExtractor


@pytest.mark.parametrize("env_id, n_centers", [("ContinuousGridWorld-v0", (10, 10)), ("SparsePendulum-v0", (5, 5, 17))])
@pytest.mark.slow
def test_td3_through_rbf_features(env_id, n_centers):
    env = gym.make(env_id)
    model = TD3(
        "MlpPolicy",
        env,
        learning_starts=100,
        gamma=0.95,
        target_policy_noise=0.0,
        action_noise=NormalActionNoise(np.zeros(env.action_space.shape), 0.1 * np.ones(env.action_space.shape)),
        policy_kwargs=dict(
            net_arch=[32, 32],
            features_extractor_class=RBFFeaturesExtractor,
            features_extractor_kwargs=dict(n_centers=n_centers),
        ),
        seed=0,
    )
    assert model.actor.features_extractor.features_dim == int(np.prod(n_centers))
    before = [p.detach().clone() for p in model.actor.parameters()]
    model.learn(300)
    assert model.num_timesteps == 300
    assert any(not (a == b).all() for a, b in zip(before, model.actor.parameters(), strict=True))
    action, _ = model.predict(env.observation_space.sample(), deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))
