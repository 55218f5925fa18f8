"""The optimism bonus for exploring: an ensemble's disagreement added to the plan score while training only."""

import numpy as np
import pytest
import torch as th

from sb3_pip import PIP

GRID = "ContinuousGridWorld-v0"
SMALL = dict(net_arch=[16], planner_kwargs=dict(n_particles=8, n_iterations=1, plan_length=3, n_neighbors=4))


def ensemble_pip(bonus: float) -> PIP:
    model = PIP(
        GRID,
        dynamics_model="ensemble",
        dynamics_kwargs=dict(n_members=3, net_arch=[16], epochs=2),
        learning_starts=40,
        policy_kwargs=dict(SMALL, exploration_bonus=bonus),
        seed=0,
    )
    model.learn(41)  # the ensemble is fitted
    return model


@pytest.mark.parametrize("bonus", [-1.0, float("nan"), float("inf"), True, "1"])
def test_exploration_bonus_is_checked(bonus):
    with pytest.raises(ValueError, match="exploration_bonus"):
        PIP(GRID, dynamics_model="ensemble", policy_kwargs=dict(exploration_bonus=bonus))


def test_exploration_bonus_needs_an_ensemble():
    with pytest.raises(ValueError, match="not an ensemble"):
        PIP(GRID, policy_kwargs=dict(exploration_bonus=1.0))


def test_the_bonus_is_the_scaled_disagreement_and_only_while_exploring():
    model = ensemble_pip(bonus=2.0)
    policy = model.policy
    obs = th.rand(4, 2)
    plans = th.rand(4, 6, 3, 2) * 0.2 - 0.1
    states = policy.imagine(obs, plans).states
    plain = policy.plan_values(obs, plans)
    explore = policy.plan_values(obs, plans, explore=True)
    disagreement = policy.step_disagreement(states)
    assert disagreement.shape == (4, 6, 3) and bool((disagreement > 0).all())
    expected = (states.std(dim=0, correction=0) / policy.dynamics.delta_std).mean(dim=-1)
    assert th.allclose(disagreement, expected)
    assert th.allclose(explore, plain + 2.0 * disagreement)


def test_deterministic_actions_ignore_the_bonus():
    with_bonus, without = ensemble_pip(bonus=50.0), ensemble_pip(bonus=0.0)
    obs = np.random.default_rng(0).random((3, 2), dtype=np.float32)
    start = np.ones(3, dtype=bool)
    a, _ = with_bonus.predict(obs, episode_start=start, deterministic=True)
    b, _ = without.predict(obs, episode_start=start, deterministic=True)
    np.testing.assert_allclose(a, b)


def test_the_bonus_is_saved(tmp_path):
    model = ensemble_pip(bonus=0.5)
    model.save(tmp_path / "model.zip")
    assert PIP.load(tmp_path / "model.zip").policy.exploration_bonus == 0.5
