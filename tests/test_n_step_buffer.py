"""The n-step replay buffer that keeps each step's next observation: SB3's n-step samples, and per step what the
intrinsic reward needs."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import NStepReplayBuffer, ReplayBuffer

from sb3_pip import CACLA, PIP
from sb3_pip.common.n_step_buffer import StepwiseNStepReplayBuffer, StepwiseNStepSamples
from tests.algorithms import quick_model

OBS = spaces.Box(-10.0, 10.0, (3,), np.float32)
ACT = spaces.Box(-1.0, 1.0, (1,), np.float32)


def filled(buffer_class: type[NStepReplayBuffer], size: int = 40, steps: int = 55, n_envs: int = 2, n_steps: int = 4):
    """A buffer that wrapped around, with episode ends (terminations and time limits) at different steps per env."""
    buffer = buffer_class(size, OBS, ACT, device="cpu", n_envs=n_envs, n_steps=n_steps, gamma=0.9)
    rng = np.random.default_rng(0)
    for t in range(steps):
        obs = np.full((n_envs, 3), t, np.float32) + np.arange(n_envs, dtype=np.float32)[:, None] * 100
        dones = np.array([t % 7 == 6, t % 5 == 4])[:n_envs]
        infos = [{"TimeLimit.truncated": bool(e == 1 and t % 10 == 9)} for e in range(n_envs)]
        buffer.add(obs, obs + 0.5, rng.uniform(-1, 1, (n_envs, 1)), rng.normal(size=n_envs), dones, infos)
    return buffer


@pytest.mark.parametrize("n_envs, n_steps", [(1, 3), (2, 4), (2, 1)])
def test_its_samples_are_sb3s_drawn_with_the_same_random_numbers(n_envs, n_steps):
    ours = filled(StepwiseNStepReplayBuffer, n_envs=n_envs, n_steps=n_steps)
    sb3 = filled(NStepReplayBuffer, n_envs=n_envs, n_steps=n_steps)
    np.random.seed(3)
    mine = ours.sample(64)
    np.random.seed(3)
    theirs = sb3.sample(64)
    assert isinstance(mine, StepwiseNStepSamples)
    for name in ("observations", "actions", "next_observations", "dones", "rewards", "discounts"):
        th.testing.assert_close(getattr(mine, name), getattr(theirs, name), msg=name)
    th.testing.assert_close(ours.timeouts, sb3.timeouts)  # the newest step's flag is given back


def test_each_step_holds_its_next_observation_and_its_discount_up_to_the_episodes_end():
    buffer = filled(StepwiseNStepReplayBuffer, n_envs=1, n_steps=4)
    samples = buffer._get_samples(np.array([0, 4, 5, 13]))
    # The buffer wrapped: slots 0..14 hold steps 40..54 (14 the newest), and env 0's episodes end at t % 7 == 6
    next_obs = samples.step_next_observations[..., 0]
    th.testing.assert_close(next_obs[0], th.tensor([40.5, 41.5, 42.5, 43.5]))
    # step 40: 41 ends its episode, so the steps after it count 0 and the return bootstraps from 41's next observation
    th.testing.assert_close(samples.step_discounts[0], th.tensor([1.0, 0.9, 0.0, 0.0]))
    assert float(samples.dones[0]) == 1.0 and float(samples.next_observations[0, 0]) == 41.5
    # step 44: four steps in one episode; step 45: the fourth (48) ends it
    th.testing.assert_close(samples.step_discounts[1], th.tensor([1.0, 0.9, 0.81, 0.729]))
    assert float(samples.dones[1]) == 0.0 and float(samples.next_observations[1, 0]) == 47.5
    th.testing.assert_close(samples.step_discounts[2], th.tensor([1.0, 0.9, 0.81, 0.729]))
    assert float(samples.dones[2]) == 1.0 and float(samples.next_observations[2, 0]) == 48.5
    # step 53: its sequence stops at the newest stored step (54), which ends no episode
    th.testing.assert_close(samples.step_discounts[3], th.tensor([1.0, 0.9, 0.0, 0.0]))
    assert float(samples.next_observations[3, 0]) == 54.5 and float(samples.dones[3]) == 0.0
    th.testing.assert_close(samples.discounts[:, 0], th.tensor([0.9**2, 0.9**4, 0.9**4, 0.9**2]))
    # the n-step return is the discounted sum of the counted rewards
    rewards = th.as_tensor(buffer.rewards[[13, 14], 0])
    th.testing.assert_close(samples.rewards[3, 0], rewards[0] + 0.9 * rewards[1])


@pytest.mark.parametrize("model_class, kwargs", [(PIP, dict(intrinsic_reward=1.0)), (PIP, {}), (CACLA, {})])
def test_n_step_models_use_it_where_the_intrinsic_reward_needs_it_and_a_load_builds_it_again(model_class, kwargs, tmp_path):
    buffer_class = StepwiseNStepReplayBuffer if kwargs else NStepReplayBuffer  # elsewhere SB3's own
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)  # SB3's "n_steps is ignored" would be false here
        model = quick_model(model_class, n_steps=3, **kwargs)
        assert type(model.replay_buffer) is buffer_class
        assert model.replay_buffer.n_steps == 3 and model.replay_buffer.gamma == model.gamma
        model.learn(40)
        model.save(tmp_path / "m")
        loaded = model_class.load(tmp_path / "m", env=model.get_env())
    assert type(loaded.replay_buffer) is buffer_class and loaded.replay_buffer.n_steps == 3


def test_a_users_buffer_without_n_steps_still_gets_sb3s_warning():
    with pytest.warns(UserWarning, match="`n_steps=3` is ignored because a custom"):
        model = quick_model(PIP, n_steps=3, replay_buffer_class=ReplayBuffer)
    assert type(model.replay_buffer) is ReplayBuffer


def test_one_step_models_and_a_users_buffer_are_left_alone():
    assert type(quick_model(PIP).replay_buffer) is ReplayBuffer
    model = quick_model(PIP, n_steps=3, replay_buffer_class=NStepReplayBuffer, replay_buffer_kwargs=dict(n_steps=2, gamma=0.5))
    assert type(model.replay_buffer) is NStepReplayBuffer and model.replay_buffer.n_steps == 2
