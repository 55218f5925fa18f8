"""The world model's termination part: which states end an episode, learned from the replay buffer, and plans scored
as if nothing follows them; inactive (and without effect) until the first termination."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_pip import PIP
from sb3_pip.common.world_model import FitContext, Imagination, TerminationPart
from tests.algorithms import FAST_PLANNER, SMALL_NET, quick_model

#: small networks and a small swarm: these tests check what is learned and planned, not how well
SMALL = dict(
    learning_starts=100, policy_kwargs=dict(net_arch=SMALL_NET, planner_kwargs=FAST_PLANNER), dynamics_kwargs=dict(epochs=5)
)
BOX = spaces.Box(-2.0, 2.0, (2,), np.float32)
ACTIONS = spaces.Box(-1.0, 1.0, (1,), np.float32)


def batch(next_obs: th.Tensor, dones: th.Tensor, rewards: th.Tensor) -> ReplayBufferSamples:
    n = len(next_obs)
    return ReplayBufferSamples(th.zeros(n, 2), th.zeros(n, 1), next_obs, dones.reshape(n, 1), rewards.reshape(n, 1))


def cliff_batch(generator: th.Generator, n: int = 256) -> ReplayBufferSamples:
    """Transitions into uniform states of [-2, 2]^2: those with x > 1 end the episode with reward -3, the others pay 1."""
    next_obs = 4.0 * th.rand(n, 2, generator=generator) - 2.0
    dones = (next_obs[:, 0] > 1.0).float()
    return batch(next_obs, dones, th.where(dones > 0, -3.0, 1.0))


class Cliff(gym.Env):
    """x moves by the action; the episode ends past x = 1 (a fall: reward 0), else each step pays 1, for 20 steps.
    Its observations are float64, as MuJoCo's are."""

    observation_space = spaces.Box(-2.0, 2.0, (1,), np.float64)
    action_space = spaces.Box(-0.5, 0.5, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = float(self.np_random.uniform(-0.5, 0.5)), 0
        return np.array([self.x]), {}

    def step(self, action):
        self.x = float(np.clip(self.x + float(action[0]), -2.0, 2.0))
        self.t += 1
        fell = self.x > 1.0
        return np.array([self.x]), 0.0 if fell else 1.0, fell, self.t >= 20, {}


def test_it_is_inactive_until_a_termination_and_then_learns_where_episodes_end():
    th.manual_seed(0)  # the part's initial weights come from torch's global stream
    part = TerminationPart(BOX, ACTIONS)
    generator = th.Generator().manual_seed(0)
    alive = cliff_batch(generator)
    alive = batch(alive.next_observations[:, :] * 0.4, th.zeros(256), th.ones(256))  # x <= 0.8: no termination
    weights = [p.detach().clone() for p in part.parameters()]
    part.fit_batches([alive, alive], FitContext(100))
    assert not part.is_active and part.optimizers() == {}
    assert all(th.equal(a, b) for a, b in zip(weights, part.parameters(), strict=True))  # nothing learned
    for _ in range(300):
        part.fit_batches([cliff_batch(generator)], FitContext(100))
    assert part.is_active and set(part.optimizers()) == {"optimizer"}
    with th.no_grad():
        probability, reward = part(th.tensor([[1.7, 0.0], [-1.5, 1.0], [0.0, -1.0]]))
    assert probability[0] > 0.8 and probability[1] < 0.2 and probability[2] < 0.2
    assert abs(float(reward[0]) + 3.0) < 0.5  # the reward of the step that ends it


def test_plans_count_nothing_after_a_predicted_termination():
    model = quick_model(PIP)
    policy = model.policy
    states = th.rand(1, 1, 3, 2)
    values = policy.critic.values(states).detach()
    terminations = th.tensor([[[0.0, 1.0, 0.0]]])
    end_rewards = th.tensor([[[5.0, -2.0, 7.0]]])
    with th.no_grad():
        scored = policy.step_values(Imagination(states, None, terminations, end_rewards))
        plain = policy.step_values(Imagination(states, None))
    th.testing.assert_close(plain, values)
    # step 1 runs on; step 2 ends the episode (its value: the last step's reward); step 3 never happens
    th.testing.assert_close(scored, th.stack((values[..., 0], th.tensor([[-2.0]]), th.zeros(1, 1)), dim=-1))
    half = th.full((1, 1, 3), 0.5)
    with th.no_grad():
        soft = policy.step_values(Imagination(states, None, half, end_rewards))
    expected = th.tensor([1.0, 0.5, 0.25]) * (0.5 * values + 0.5 * end_rewards)
    th.testing.assert_close(soft, expected)


def test_with_a_reward_model_the_bootstrap_counts_only_if_the_episode_runs_on():
    model = quick_model(PIP, reward_model=True)
    policy = model.policy
    states, rewards = th.rand(1, 1, 2, 2), th.tensor([[[1.0, 2.0]]])
    discount = model.world_model.reward.discount
    last = discount * policy.critic.values(states[..., -1, :]).detach()
    with th.no_grad():
        ends_first = policy.step_values(Imagination(states, rewards, th.tensor([[[1.0, 0.0]]]), th.zeros(1, 1, 2)))
        runs_on = policy.step_values(Imagination(states, rewards, th.zeros(1, 1, 2), th.zeros(1, 1, 2)))
    th.testing.assert_close(ends_first, th.tensor([[[1.0, 0.0]]]))
    th.testing.assert_close(runs_on, th.cat((rewards[..., :1], rewards[..., 1:] + last.unsqueeze(-1)), dim=-1))


def test_a_task_that_only_times_out_gives_the_same_run_with_or_without_it():
    runs = []
    for termination_model in (True, False):
        model = PIP("MlpPolicy", "Pendulum-v1", seed=3, termination_model=termination_model, **SMALL)
        model.learn(300)
        assert ("termination" in model.world_model.parts) is termination_model
        runs.append(
            {k: v for k, v in model.policy.state_dict().items() if isinstance(v, th.Tensor) and "termination" not in k}
        )
    assert runs[0].keys() == runs[1].keys() and all(th.equal(runs[0][k], runs[1][k]) for k in runs[0])


def test_pip_learns_terminations_and_saves_them(tmp_path):
    model = PIP("MlpPolicy", Cliff(), seed=0, **SMALL)
    model.learn(400)
    part = model.world_model.termination
    assert part.is_active and "termination.optimizer" in model.world_model.optimizer_group.state_dict()
    assert "train/termination_loss" in model.logger.name_to_value
    with th.no_grad():
        imagination = model.world_model.imagine(th.tensor([[0.8]]), th.full((1, 1, 3, 1), 0.5))
    assert imagination.terminations is not None and imagination.terminations[0, 0, -1] > 0.5  # x = 2.0: past the edge
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    assert loaded.world_model.termination.is_active
    for key, value in part.state_dict().items():
        th.testing.assert_close(loaded.world_model.termination.state_dict()[key], value)


def test_a_policy_saved_before_the_part_existed_loads_with_it_inactive():
    model = quick_model(PIP)
    state = {k: v for k, v in model.policy.state_dict().items() if ".termination." not in k}
    fresh = quick_model(PIP, seed=1)
    fresh.world_model.termination.terminations_seen.fill_(3.0)
    fresh.policy.load_state_dict(state)  # strict: no missing keys reported
    assert not fresh.world_model.termination.is_active


def test_termination_model_must_be_a_bool():
    with pytest.raises(ValueError, match="termination_model"):
        quick_model(PIP, termination_model="yes")
