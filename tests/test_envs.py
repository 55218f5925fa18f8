"""Tests for the sparse-reward environments of ``sparse_envs`` (ContinuousGridWorld-v0 and SparsePendulum-v0)."""

from __future__ import annotations

import importlib
import math
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import sparse_envs
import torch
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import check_env as gym_check_env
from sparse_envs import ContinuousGridWorldEnv, SparsePendulumEnv
from sparse_envs.rendering import DisplayNotAvailableError
from stable_baselines3.common.env_checker import check_env as sb3_check_env

GRID_ID = "ContinuousGridWorld-v0"
PENDULUM_ID = "SparsePendulum-v0"
ENV_IDS = [GRID_ID, PENDULUM_ID]
BALANCE_ANGLE = math.radians(2.0)
# The one warning both checkers are expected to give: the action boxes ([-0.1, 0.1]^2 and [-2, 2]) are prescribed.
EXPECTED_WARNING = "symmetric and normalized"


def grid_at(x: float, y: float, **kwargs) -> ContinuousGridWorldEnv:
    """Grid world reset to position ``(x, y)``."""
    env = ContinuousGridWorldEnv(**kwargs)
    env.reset(seed=0, options={"state": (x, y)})
    return env


def pendulum_at(theta: float, theta_dot: float, **kwargs) -> SparsePendulumEnv:
    """Sparse pendulum reset to ``(theta, theta_dot)``."""
    env = SparsePendulumEnv(**kwargs)
    env.reset(seed=0, options={"state": (theta, theta_dot)})
    return env


ZERO_TORQUE = np.zeros(1, dtype=np.float32)
ZERO_MOVE = np.zeros(2, dtype=np.float32)


# --------------------------------------------------------------------------- registration
def test_make_and_spec() -> None:
    grid = gym.make(GRID_ID)
    pendulum = gym.make(PENDULUM_ID)
    assert isinstance(grid.unwrapped, ContinuousGridWorldEnv)
    assert isinstance(pendulum.unwrapped, SparsePendulumEnv)
    assert grid.spec.max_episode_steps == 15
    assert pendulum.spec.max_episode_steps == 100
    assert gym.spec(GRID_ID).entry_point == "sparse_envs.grid_world:ContinuousGridWorldEnv"
    assert gym.spec(PENDULUM_ID).entry_point == "sparse_envs.sparse_pendulum:SparsePendulumEnv"
    grid.close()
    pendulum.close()
    # "module:id" form, which imports the package first (used by subprocess vector envs)
    prefixed = gym.make(f"sparse_envs:{PENDULUM_ID}", reset_mode="lower_half")
    assert prefixed.spec.max_episode_steps == 100 and prefixed.unwrapped.reset_mode == "lower_half"
    prefixed.close()


def test_registration_is_idempotent() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sparse_envs.register_envs()
        importlib.reload(sparse_envs)
    assert GRID_ID in gym.registry and PENDULUM_ID in gym.registry


# --------------------------------------------------------------------------- env checkers
def _unexpected(caught: list[warnings.WarningMessage]) -> list[str]:
    return [str(w.message) for w in caught if EXPECTED_WARNING not in str(w.message)]


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_env_checker(env_id: str, monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # the checker also opens each render mode, "human" included
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
    assert _unexpected(caught) == []
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_env_checker(env_id: str) -> None:
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    assert _unexpected(caught) == []
    env.close()


# --------------------------------------------------------------------------- grid world
# the goal square's corners and centre are inside; points just past each edge, and far ones, are not
GOAL_INSIDE = [(0.45, 0.45), (0.55, 0.55), (0.45, 0.55), (0.55, 0.45), (0.5, 0.5)]
GOAL_OUTSIDE = [(0.4499, 0.5), (0.5501, 0.5), (0.5, 0.4499), (0.5, 0.5501), (0.56, 0.44), (0.0, 0.0), (1.0, 1.0)]


@pytest.mark.parametrize(
    ("x", "y", "inside"), [(x, y, True) for x, y in GOAL_INSIDE] + [(x, y, False) for x, y in GOAL_OUTSIDE]
)
def test_grid_goal_boundaries(x: float, y: float, inside: bool) -> None:
    env = grid_at(x, y)
    obs, reward, terminated, truncated, info = env.step(ZERO_MOVE)
    assert reward == (1.0 if inside else 0.0)
    assert info["is_success"] is inside
    assert terminated is False and truncated is False
    np.testing.assert_array_equal(obs, np.array([x, y], dtype=np.float32))


def test_grid_reward_is_judged_after_the_move() -> None:
    env = grid_at(0.4, 0.5)  # outside the goal, one step away from it
    obs, reward, _, _, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs, [0.5, 0.5], atol=1e-6)
    assert reward == 1.0 and info["is_success"] is True

    env = grid_at(0.5, 0.5)  # inside the goal, moving out of it
    obs, reward, _, _, info = env.step(np.array([0.1, 0.0], dtype=np.float32))
    np.testing.assert_allclose(obs, [0.6, 0.5], atol=1e-6)
    assert reward == 0.0 and info["is_success"] is False


def test_grid_return_types() -> None:
    env = grid_at(0.5, 0.5)
    obs, reward, terminated, truncated, info = env.step(ZERO_MOVE)
    assert obs.dtype == np.float32 and obs.shape == (2,)
    assert type(reward) is float
    assert type(terminated) is bool and type(truncated) is bool and type(info["is_success"]) is bool


def test_grid_action_clipping() -> None:
    env = grid_at(0.5, 0.5)
    obs, *_ = env.step(np.array([1.0, -3.0], dtype=np.float32))
    np.testing.assert_allclose(obs, [0.6, 0.4], atol=1e-6)
    np.testing.assert_array_equal(env.state, obs)


@pytest.mark.parametrize("action", [(-0.1, 0.1), (-5.0, 5.0)])
def test_grid_position_clipping(action: tuple[float, float]) -> None:
    env = grid_at(0.05, 0.95)
    obs, *_ = env.step(np.array(action, dtype=np.float32))
    np.testing.assert_array_equal(obs, [0.0, 1.0])
    obs, *_ = env.step(np.array(action, dtype=np.float32))  # pushing against the wall keeps it there
    np.testing.assert_array_equal(obs, [0.0, 1.0])
    assert env.observation_space.contains(obs)


def test_grid_truncation_at_15_and_no_termination_by_default() -> None:
    env = gym.make(GRID_ID)
    env.reset(seed=0, options={"state": (0.5, 0.5)})  # in the goal: reward every step, never terminated
    for t in range(1, 16):
        _, reward, terminated, truncated, info = env.step(ZERO_MOVE)
        assert reward == 1.0 and info["is_success"] is True
        assert terminated is False
        assert truncated is (t == 15)
    env.close()


def test_grid_terminate_on_goal() -> None:
    env = gym.make(GRID_ID, terminate_on_goal=True)
    env.reset(seed=0, options={"state": (0.3, 0.5)})
    _, reward, terminated, _, _ = env.step(np.array([0.1, 0.0], dtype=np.float32))  # (0.4, 0.5): not yet
    assert reward == 0.0 and terminated is False
    _, reward, terminated, truncated, info = env.step(np.array([0.1, 0.0], dtype=np.float32))  # (0.5, 0.5)
    assert reward == 1.0 and terminated is True and truncated is False and info["is_success"] is True
    env.close()


def test_grid_options_state() -> None:
    env = ContinuousGridWorldEnv()
    obs, _ = env.reset(options={"state": (0.25, 0.75)})
    np.testing.assert_array_equal(obs, np.array([0.25, 0.75], dtype=np.float32))
    np.testing.assert_array_equal(env.state, obs)
    for bad in [(0.5,), (0.1, 0.2, 0.3), (1.2, 0.5), (0.5, -0.01), (float("nan"), 0.5), "ab"]:
        with pytest.raises(ValueError, match="state"):
            env.reset(options={"state": bad})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"start": (0.5, 0.5)})


def test_grid_uniform_reset_covers_the_square() -> None:
    env = ContinuousGridWorldEnv()
    env.reset(seed=1)
    starts = np.array([env.reset()[0] for _ in range(500)])
    assert starts.min() >= 0.0 and starts.max() <= 1.0
    assert starts.min() < 0.05 and starts.max() > 0.95
    np.testing.assert_allclose(starts.mean(axis=0), [0.5, 0.5], atol=0.05)


# --------------------------------------------------------------------------- sparse pendulum
def test_pendulum_upright_reward_sequence() -> None:
    env = pendulum_at(0.0, 0.0)
    rewards, successes = [], []
    for _ in range(8):
        _, reward, terminated, truncated, info = env.step(ZERO_TORQUE)
        rewards.append(reward)
        successes.append(info["is_success"])
        assert terminated is False and truncated is False
    assert rewards == [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    assert successes == [False] * 4 + [True] * 4
    np.testing.assert_array_equal(env.state, [0.0, 0.0])  # exactly upright at rest is an equilibrium


def test_pendulum_leaving_region_resets_counter() -> None:
    env = pendulum_at(0.0, 0.0)
    for _ in range(6):
        env.step(ZERO_TORQUE)
    assert env.balance_count == 6
    env.state = np.array([0.5, 0.0])  # knocked out of the region
    _, reward, _, _, info = env.step(ZERO_TORQUE)
    assert reward == 0.0 and info["is_success"] is False and env.balance_count == 0
    env.state = np.array([0.0, 0.0])  # back in: five fresh steps are needed again
    assert [env.step(ZERO_TORQUE)[1] for _ in range(6)] == [0.0, 0.0, 0.0, 0.0, 1.0, 1.0]


def test_pendulum_reward_rule_on_noisy_balancing() -> None:
    """Rewards equal the rule recomputed from the pre-step states, under a noisy PD controller near upright."""
    env = SparsePendulumEnv()
    rng = np.random.default_rng(0)
    all_rewards = []
    for episode in range(10):
        env.reset(seed=episode, options={"state": (rng.uniform(-0.02, 0.02), rng.uniform(-0.3, 0.3))})
        run = 0
        for _ in range(40):
            theta, theta_dot = env.state
            inside = abs((theta + np.pi) % (2 * np.pi) - np.pi) <= BALANCE_ANGLE and abs(theta_dot) <= 1.0
            run = run + 1 if inside else 0
            torque = np.clip(-(20 * theta + 4 * theta_dot) + rng.normal(0.0, 1.0), -2.0, 2.0)
            _, reward, _, _, info = env.step(np.array([torque], dtype=np.float32))
            assert reward == (1.0 if run >= 5 else 0.0)
            assert info["is_success"] is (run >= 5)
            all_rewards.append(reward)
    assert 0.0 in all_rewards and 1.0 in all_rewards


def test_pendulum_counter_reset_by_reset() -> None:
    env = pendulum_at(0.0, 0.0)
    for _ in range(6):
        env.step(ZERO_TORQUE)
    assert env.balance_count == 6
    env.reset()
    assert env.balance_count == 0
    env.reset(options={"state": (0.0, 0.0)})
    assert env.balance_count == 0
    assert [env.step(ZERO_TORQUE)[1] for _ in range(5)] == [0.0, 0.0, 0.0, 0.0, 1.0]


def test_pendulum_instances_have_independent_counters() -> None:
    first, second = pendulum_at(0.0, 0.0), pendulum_at(0.0, 0.0)
    assert "balance_count" in vars(first)
    for _ in range(4):
        first.step(ZERO_TORQUE)
    assert second.step(ZERO_TORQUE)[1] == 0.0
    assert first.step(ZERO_TORQUE)[1] == 1.0
    assert (first.balance_count, second.balance_count) == (5, 1)


@pytest.mark.parametrize(
    ("theta", "theta_dot", "inside"),
    [
        (BALANCE_ANGLE - 1e-7, 0.0, True),
        (BALANCE_ANGLE + 1e-7, 0.0, False),
        (-BALANCE_ANGLE + 1e-7, 0.0, True),
        (-BALANCE_ANGLE - 1e-7, 0.0, False),
        (2 * np.pi + BALANCE_ANGLE - 1e-7, 0.0, True),  # the angle is normalised before the test
        (-2 * np.pi - BALANCE_ANGLE - 1e-7, 0.0, False),
        (0.0, 1.0 - 1e-7, True),
        (0.0, 1.0 + 1e-7, False),
        (0.0, -1.0 + 1e-7, True),
        (0.0, -1.0 - 1e-7, False),
        (BALANCE_ANGLE - 1e-7, -1.0 + 1e-7, True),
        (np.pi, 0.0, False),
    ],
)
def test_pendulum_region_limits(theta: float, theta_dot: float, inside: bool) -> None:
    env = pendulum_at(theta, theta_dot)
    env.step(ZERO_TORQUE)
    assert env.balance_count == int(inside)
    assert env.in_balance_region(theta, theta_dot) is inside
    one_step = pendulum_at(theta, theta_dot, balance_steps=1)
    _, reward, _, _, info = one_step.step(ZERO_TORQUE)
    assert reward == (1.0 if inside else 0.0) and info["is_success"] is inside


def test_pendulum_custom_region_constants() -> None:
    wide = pendulum_at(math.radians(9.0), 2.5, balance_angle_deg=10.0, balance_velocity=3.0, balance_steps=2)
    assert wide.step(ZERO_TORQUE)[1] == 0.0 and wide.balance_count == 1
    narrow = pendulum_at(math.radians(1.5), 0.0, balance_angle_deg=1.0)
    narrow.step(ZERO_TORQUE)
    assert narrow.balance_count == 0


@pytest.mark.parametrize(
    "kwargs", [{"reset_mode": "bogus"}, {"balance_steps": 0}, {"balance_angle_deg": -1.0}, {"render_mode": "ansi"}]
)
def test_pendulum_invalid_constructor_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        SparsePendulumEnv(**kwargs)


def test_pendulum_dynamics_equal_pendulum_v1() -> None:
    reference = gym.make("Pendulum-v1").unwrapped
    env = SparsePendulumEnv()
    rng = np.random.default_rng(1)
    # Same seed -> same start as Pendulum-v1 (same draws), then the same trajectory under random (partly
    # out-of-bounds) torques.
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        ref_obs, _ = reference.reset(seed=seed)
        np.testing.assert_array_equal(obs, ref_obs)
        for _ in range(100):
            action = rng.uniform(-3.0, 3.0, size=1).astype(np.float32)
            obs, *_ = env.step(action)
            ref_obs, *_ = reference.step(action)
            np.testing.assert_array_equal(obs, ref_obs)
            np.testing.assert_array_equal(env.state, reference.state)
    # Arbitrary states, including unwrapped angles and speeds at the clipping limit.
    for _ in range(100):
        state = np.array([rng.uniform(-3 * np.pi, 3 * np.pi), rng.uniform(-8.0, 8.0)])
        action = rng.uniform(-3.0, 3.0, size=1).astype(np.float32)
        env.state, reference.state = state.copy(), state.copy()
        np.testing.assert_array_equal(env.step(action)[0], reference.step(action)[0])
        np.testing.assert_array_equal(env.state, reference.state)
    reference.close()


def _check_lower_half(env: gym.Env, options: dict | None = None) -> None:
    thetas = []
    for _ in range(200):
        obs, _ = env.reset(options=options)
        theta, theta_dot = env.unwrapped.state
        assert abs(theta) >= np.pi / 2 and abs(theta) <= np.pi
        assert theta_dot == 0.0 and obs[2] == 0.0
        assert obs[0] <= 1e-6  # cos(theta) <= 0: below the horizontal
        thetas.append(theta)
    thetas = np.array(thetas)
    assert (thetas > 0).any() and (thetas < 0).any()
    assert abs(thetas).min() < 1.8 and abs(thetas).max() > 3.0  # spread over the whole half-circle


def test_pendulum_lower_half_option() -> None:
    env = SparsePendulumEnv()
    env.reset(seed=3)
    _check_lower_half(env, {"lower_half": True})
    with pytest.raises(ValueError, match="state"):
        env.reset(options={"state": (0.0, 0.0), "lower_half": True})


def test_pendulum_lower_half_reset_mode() -> None:
    env = gym.make(PENDULUM_ID, reset_mode="lower_half")
    env.reset(seed=4)
    _check_lower_half(env)
    # lower_half=False on a reset overrides the mode for that reset (uniform start, th_dot in [-1, 1])
    starts = np.array([env.reset(options={"lower_half": False})[0] for _ in range(100)])
    assert (starts[:, 0] > 0.5).any() and (np.abs(starts[:, 2]) > 0).any()
    env.close()


def test_pendulum_uniform_reset_ranges() -> None:
    env = SparsePendulumEnv()
    env.reset(seed=5)
    states = []
    for _ in range(300):
        env.reset()
        states.append(env.state.copy())
    states = np.array(states)
    assert np.abs(states[:, 0]).max() <= np.pi and np.abs(states[:, 1]).max() <= 1.0
    assert np.abs(states[:, 0]).min() < 0.3 and np.abs(states[:, 0]).max() > 2.8


def test_pendulum_options_state() -> None:
    env = SparsePendulumEnv()
    obs, _ = env.reset(options={"state": (np.pi / 3, -0.5)})
    np.testing.assert_array_equal(env.state, [np.pi / 3, -0.5])
    np.testing.assert_allclose(obs, [0.5, math.sqrt(3) / 2, -0.5], atol=1e-6)
    for bad in [(0.0,), (0.0, 0.0, 0.0), (0.0, 9.0), (float("inf"), 0.0), "ab"]:
        with pytest.raises(ValueError, match="state"):
            env.reset(options={"state": bad})
    with pytest.raises(ValueError, match="options"):
        env.reset(options={"x_init": 1.0})


def test_pendulum_truncation_at_100() -> None:
    env = gym.make(PENDULUM_ID)
    env.reset(seed=0)
    for t in range(1, 101):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert terminated is False and truncated is (t == 100)
        assert obs.dtype == np.float32 and type(reward) is float and type(info["is_success"]) is bool
        assert env.observation_space.contains(obs)
    env.close()


# --------------------------------------------------------------------------- both
@pytest.mark.parametrize("env_id", ENV_IDS)
def test_seeded_resets_are_reproducible(env_id: str) -> None:
    env = gym.make(env_id)
    first, _ = env.reset(seed=42)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(5)]
    trajectory = [env.step(a)[0] for a in actions]
    env.reset(seed=7)
    second, _ = env.reset(seed=42)
    np.testing.assert_array_equal(first, second)
    np.testing.assert_array_equal(trajectory, [env.step(a)[0] for a in actions])
    other = gym.make(env_id)
    np.testing.assert_array_equal(other.reset(seed=42)[0], first)
    assert not np.array_equal(other.reset(seed=43)[0], first)
    env.close()
    other.close()


def _grid_batch(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    states = rng.uniform(0.0, 1.0, size=(n, 2))
    edge = rng.uniform(0.0, 0.05, size=(n // 2, 2))  # near the walls, both sides
    states[: n // 2] = np.where(rng.random((n // 2, 2)) < 0.5, edge, 1.0 - edge)
    states[:8] = [[0, 0], [1, 1], [0, 1], [1, 0], [0.45, 0.45], [0.55, 0.55], [0.5, 0.0], [1.0, 0.5]]
    actions = rng.uniform(-0.3, 0.3, size=(n, 2))  # two thirds of the components are out of bounds
    return states, actions


def _pendulum_batch(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    states = np.column_stack([rng.uniform(-np.pi, np.pi, n), rng.uniform(-8.0, 8.0, n)])
    states[: n // 4, 1] = rng.choice([-1.0, 1.0], n // 4) * rng.uniform(7.5, 8.0, n // 4)  # speed clipping
    states[:4] = [[0.0, 0.0], [np.pi, 0.0], [-np.pi, 8.0], [np.pi / 2, -8.0]]
    actions = rng.uniform(-4.0, 4.0, size=(n, 1))
    return states, actions


@pytest.mark.parametrize(
    ("env_cls", "make_batch"), [(ContinuousGridWorldEnv, _grid_batch), (SparsePendulumEnv, _pendulum_batch)]
)
def test_transition_matches_step(env_cls: type[gym.Env], make_batch) -> None:
    env = env_cls()
    states, actions = make_batch(np.random.default_rng(2), 256)
    obs, next_obs = [], []
    for state, action in zip(states, actions, strict=True):
        obs.append(env.reset(options={"state": state})[0])
        next_obs.append(env.step(action.astype(np.float32))[0])
    obs_t = torch.as_tensor(np.array(obs))
    act_t = torch.as_tensor(actions, dtype=torch.float32)

    state_before = env.state.copy()
    counter_before = getattr(env, "balance_count", None)
    predicted = env.transition(obs_t, act_t)
    np.testing.assert_array_equal(env.state, state_before)
    assert getattr(env, "balance_count", None) == counter_before

    assert predicted.shape == obs_t.shape and predicted.dtype == torch.float32 and predicted.device == obs_t.device
    np.testing.assert_allclose(predicted.numpy(), np.array(next_obs), atol=1e-4, rtol=0)
    # float64 inputs keep their dtype; actions of another dtype are cast to the observations' one
    predicted64 = env.transition(obs_t.double(), act_t)
    assert predicted64.dtype == torch.float64
    np.testing.assert_allclose(predicted64.numpy(), np.array(next_obs), atol=1e-4, rtol=0)


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("env_cls", [ContinuousGridWorldEnv, SparsePendulumEnv])
def test_transition_on_cuda(env_cls: type[gym.Env]) -> None:
    env = env_cls()
    obs = torch.as_tensor(np.array([env.reset(seed=i)[0] for i in range(16)]))
    actions = torch.as_tensor(np.array([env.action_space.sample() for _ in range(16)]))
    on_gpu = env.transition(obs.cuda(), actions.cuda())
    assert on_gpu.device.type == "cuda"
    torch.testing.assert_close(on_gpu.cpu(), env.transition(obs, actions), atol=1e-5, rtol=0)


# --------------------------------------------------------------------------- rendering
def test_grid_rgb_array() -> None:
    env = ContinuousGridWorldEnv(render_mode="rgb_array")
    env.reset(options={"state": (0.1, 0.9)})
    frame = env.render()
    assert frame.shape == (256, 256, 3) and frame.dtype == np.uint8
    assert tuple(frame[128, 128]) == (60, 180, 75)  # goal square (green) in the middle
    assert frame[0, 0].tolist() == [255, 255, 255]  # white canvas
    reds = np.argwhere((frame[..., 0] > 200) & (frame[..., 1] < 80))
    row, col = reds.mean(axis=0)
    assert row < 64 and col < 64  # (0.1, 0.9) is top left, y pointing up
    env.step(np.array([0.1, -0.1], dtype=np.float32))
    assert not np.array_equal(env.render(), frame)


def test_pendulum_rgb_array() -> None:
    env = SparsePendulumEnv(render_mode="rgb_array")
    env.reset(options={"state": (0.0, 0.0)})
    upright = env.render()
    assert upright.shape == (256, 256, 3) and upright.dtype == np.uint8
    env.reset(options={"state": (np.pi, 0.0)})
    hanging = env.render()
    assert not np.array_equal(upright, hanging)
    rod = (204, 77, 77)
    assert tuple(upright[60, 128]) == rod and tuple(hanging[196, 128]) == rod
    assert tuple(upright[196, 128]) != rod and tuple(hanging[60, 128]) != rod


@pytest.mark.parametrize("env_cls", [ContinuousGridWorldEnv, SparsePendulumEnv])
def test_human_render_headless_window(env_cls: type[gym.Env], monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = env_cls(render_mode="human")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert env.render() is None
    env.close()
    env.close()  # closing twice is allowed


@pytest.mark.parametrize("env_cls", [ContinuousGridWorldEnv, SparsePendulumEnv])
def test_human_render_without_pygame(env_cls: type[gym.Env], monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "pygame", None)  # makes `import pygame` fail
    env = env_cls(render_mode="rgb_array")  # other modes do not need pygame
    env.reset(seed=0)
    assert env.render().shape == (256, 256, 3)
    env = env_cls(render_mode="human")
    with pytest.raises(DependencyNotInstalled, match="pygame"):
        env.reset(seed=0)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="display detection by environment variables is Linux-only")
def test_human_render_without_display(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("pygame")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER"):
        monkeypatch.delenv(name, raising=False)
    env = SparsePendulumEnv(render_mode="human")
    with pytest.raises(DisplayNotAvailableError, match="display"):
        env.reset(seed=0)
    env.close()


# --------------------------------------------------------------------------- DeepMind Control ids
DMC_IDS = [sparse_envs.dmc_env_id(domain, task) for domain, task in sparse_envs.deepmind_control.DMC_SUITE_TASKS]
#: a few ids made and run to the end of an episode on every run of the tests (all of them: the slow test below)
DMC_QUICK = ["DMCPendulumSwingup-v0", "DMCBallInCupCatch-v0", "DMCReacherHard-v0"]


def _make_dmc(env_id: str, **kwargs) -> gym.Env:
    pytest.importorskip("dm_control")
    pytest.importorskip("shimmy")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # dm_control's GLFW and deprecation warnings
        return gym.make(env_id, **kwargs)


def test_every_dm_control_suite_task_is_registered() -> None:
    suite = pytest.importorskip("dm_control.suite")
    assert tuple(suite.ALL_TASKS) == sparse_envs.deepmind_control.DMC_SUITE_TASKS  # the static list is dm_control's
    assert len(set(DMC_IDS)) == len(DMC_IDS) == 51
    assert {"DMCPendulumSwingup-v0", "DMCCartpoleSwingupSparse-v0", "DMCBallInCupCatch-v0", "DMCReacherHard-v0",
            "DMCFingerTurnHard-v0", "DMCHopperStand-v0", "DMCAcrobotSwingup-v0", "DMCWalkerWalk-v0",
            "DMCCheetahRun-v0", "DMCHumanoidCMURun-v0", "DMCLqrLqr21-v0"} <= set(DMC_IDS)  # fmt: skip
    for (domain, task), env_id in zip(sparse_envs.deepmind_control.DMC_SUITE_TASKS, DMC_IDS, strict=True):
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == 500, env_id
        assert spec.entry_point == "sparse_envs.deepmind_control:make_dm_control"
        assert spec.kwargs == {"domain_task": f"{domain}-{task}", "action_repeat": 2}


def test_registering_the_dmc_ids_imports_neither_dm_control_nor_shimmy() -> None:
    import subprocess

    code = "import sys, sparse_envs, gymnasium; assert 'DMCWalkerWalk-v0' in gymnasium.registry; "
    code += "print(sorted(m for m in ('dm_control', 'shimmy', 'mujoco') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_without_the_dmc_extra_making_one_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "dm_control", None)  # import dm_control raises ImportError
    with pytest.raises(ImportError, match=r"sb3-pip\[dmc\]"):
        sparse_envs.make_dm_control("walker-walk")
    with pytest.raises(ValueError, match="not a task of the dm_control suite"):
        sparse_envs.make_dm_control("walker-fly")


@pytest.mark.parametrize("env_id", DMC_QUICK)
def test_dmc_ids_make_flat_float32_envs_with_500_step_episodes(env_id: str) -> None:
    env = _make_dmc(env_id)
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box) and space.dtype == np.float32 and len(space.shape) == 1
    assert isinstance(env.action_space, gym.spaces.Box)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs.shape == space.shape
    action = np.zeros(env.action_space.shape, dtype=np.float32)
    for step in range(1, 501):
        obs, reward, terminated, truncated, _ = env.step(action)
        assert obs.dtype == np.float32 and not terminated
        assert truncated == (step == 500), step
    assert 0.0 <= reward <= 2.0  # two simulator steps' rewards, each in [0, 1]
    env.close()


def test_the_factory_takes_any_action_repeat() -> None:
    pytest.importorskip("dm_control")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = sparse_envs.make_dm_control("pendulum-swingup", action_repeat=4)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        _, _, _, truncated, _ = env.step(np.zeros(1, dtype=np.float32))
        steps += 1
    assert steps == 250  # DeepMind Control ends the episode after 1,000 simulator steps
    env.close()


def test_sb3_env_checker_passes_on_a_dmc_id() -> None:
    env = _make_dmc("DMCCartpoleSwingupSparse-v0")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sb3_check_env(env)
    # DeepMind Control's actions are float64 in [-1, 1], kept as they are (the suite's records were made with them)
    assert [m for m in _unexpected(caught) if "action space has dtype float64" not in m] == []
    env.close()


@pytest.mark.slow
@pytest.mark.parametrize("env_id", DMC_IDS)
def test_every_dmc_id_makes_an_env(env_id: str) -> None:
    """Every id makes a flat float32 environment whose task ends after 1,000 simulator steps, 500 agent steps (lqr
    sets no time limit of its own: the id's ``max_episode_steps`` ends it there)."""
    env = _make_dmc(env_id)
    space = env.observation_space
    assert isinstance(space, gym.spaces.Box) and space.dtype == np.float32 and len(space.shape) == 1
    try:
        obs, _ = env.reset(seed=0)
    except Exception as error:  # quadruped-escape renders its terrain's height field: it needs an OpenGL backend
        if "OpenGL" in str(error):
            pytest.skip(f"{env_id} needs an OpenGL backend (MUJOCO_GL=egl): {error}")
        raise
    assert obs.dtype == np.float32 and obs.shape == space.shape and np.all(np.isfinite(obs))
    obs, *_ = env.step(env.action_space.sample())
    assert obs.dtype == np.float32
    dm_env = env.unwrapped._env
    limit = dm_env._step_limit  # simulator steps
    assert limit == (math.inf if env_id.startswith("DMCLqr") else 1000)
    assert env.spec.max_episode_steps == 500
    env.close()
