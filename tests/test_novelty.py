"""The intrinsic reward for exploring: random network distillation's novelty, learned by PIP's critic."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_pip import PIP
from sb3_pip.common.n_step_buffer import StepwiseNStepReplayBuffer, StepwiseNStepSamples
from sb3_pip.common.world_model.novelty import NoveltyPart, RNDNovelty, add_intrinsic_reward
from tests.algorithms import quick_model


def trained_novelty(steps: int = 300, **kwargs) -> tuple[RNDNovelty, th.Tensor]:
    th.manual_seed(0)
    novelty = RNDNovelty(3, **kwargs)
    data = th.randn(2048, 3) * 0.1 + th.tensor([10.0, -5.0, 0.0])  # far from 0: standardising matters
    for step in range(steps):
        novelty.update(data[(step * 64) % 2048 :][:64])
    return novelty, data


@pytest.mark.slow
def test_novelty_is_about_one_on_familiar_data_and_larger_away_from_it():
    novelty, data = trained_novelty(steps=2000)  # long enough for the error to settle
    familiar = novelty(data[:256])
    far = novelty(data[:256] + th.tensor([2.0, 2.0, 2.0]))  # 20 standard deviations away
    assert familiar.shape == (256,)
    assert 0.2 < float(familiar.mean()) < 3.0
    assert float(far.mean()) > 3 * float(familiar.mean())
    assert float(far.max()) <= novelty.max_novelty


def test_the_observation_statistics_are_those_of_the_batches():
    novelty, data = trained_novelty(steps=32)  # each row seen once
    th.testing.assert_close(novelty.obs_mean, data.mean(dim=0), rtol=0, atol=1e-4)
    th.testing.assert_close(novelty.obs_m2 / (novelty.obs_count - 1), data.var(dim=0), rtol=1e-3, atol=1e-6)


def test_novelty_is_capped_and_zero_before_any_update():
    assert float(RNDNovelty(2)(th.ones(4, 2)).abs().max()) == 0.0
    novelty, data = trained_novelty(max_novelty=0.2)
    assert float(novelty(data + 100.0).max()) == pytest.approx(0.2)


def test_training_lowers_the_error_on_the_data_it_sees():
    novelty, data = trained_novelty(steps=5)
    before = float(novelty.errors(data).detach().mean())
    for step in range(200):
        novelty.update(data[(step * 64) % 2048 :][:64])
    assert float(novelty.errors(data).detach().mean()) < 0.5 * before


def test_the_state_dict_round_trips():
    novelty, data = trained_novelty(steps=20)
    copy = RNDNovelty(**novelty.constructor_kwargs())
    copy.load_state_dict(novelty.state_dict())
    th.testing.assert_close(copy(data[:10]), novelty(data[:10]))


def test_the_intrinsic_reward_is_the_weighted_novelty_of_the_next_observation():
    novelty, data = trained_novelty(steps=20)
    batch = ReplayBufferSamples(
        observations=data[:8], actions=th.zeros(8, 1), next_observations=data[8:16] + 1.0, dones=th.zeros(8, 1),
        rewards=th.arange(8.0).reshape(8, 1),
    )  # fmt: skip
    expected = novelty(batch.next_observations)
    out = add_intrinsic_reward(batch, novelty, 0.5)
    th.testing.assert_close(out.rewards, batch.rewards + 0.5 * expected.reshape(8, 1))
    th.testing.assert_close(out.observations, batch.observations)


def test_n_step_samples_add_each_steps_novelty_with_its_discount_and_train_on_the_first_step():
    novelty, data = trained_novelty(steps=20)
    steps = th.stack([data[:8] + 1.0, data[8:16] - 1.0, data[16:24]], dim=1)  # (batch, n_steps, obs)
    discounts = th.tensor([[1.0, 0.9, 0.81]] * 6 + [[1.0, 0.0, 0.0]] * 2)  # the last two end after their first step
    batch = StepwiseNStepSamples(
        observations=data[:8], actions=th.zeros(8, 1), next_observations=steps[:, -1], dones=th.zeros(8, 1),
        rewards=th.ones(8, 1), discounts=th.full((8, 1), 0.729), step_next_observations=steps, step_discounts=discounts,
    )  # fmt: skip
    expected = (novelty(steps) * discounts).sum(dim=1)  # the predictor's novelty before this batch
    count = float(novelty.obs_count)
    out = add_intrinsic_reward(batch, novelty, 0.5)
    th.testing.assert_close(out.rewards, 1.0 + 0.5 * expected.reshape(8, 1))
    assert float(novelty.obs_count) == count + 8  # it trained on the observations after the first step
    assert isinstance(out, StepwiseNStepSamples) and out.step_discounts is discounts


def test_n_step_samples_without_each_step_are_refused():
    novelty, data = trained_novelty(steps=5)
    batch = ReplayBufferSamples(
        observations=data[:4], actions=th.zeros(4, 1), next_observations=data[4:8], dones=th.zeros(4, 1),
        rewards=th.zeros(4, 1), discounts=th.full((4, 1), 0.9),
    )  # fmt: skip
    with pytest.raises(ValueError, match="n_steps > 1 needs n-step samples that hold each step's next observation"):
        add_intrinsic_reward(batch, novelty, 1.0)


def test_pip_combines_it_with_n_step_returns():
    model = quick_model(PIP, intrinsic_reward=1.0, n_steps=3)
    assert isinstance(model.replay_buffer, StepwiseNStepReplayBuffer)
    model.learn(60)
    assert float(model.world_model.novelty.rnd.obs_count) > 0


def minibatch(rewards: list[float]) -> ReplayBufferSamples:
    n = len(rewards)
    obs = th.zeros(n, 2)
    return ReplayBufferSamples(obs, th.zeros(n, 1), obs, th.zeros(n, 1), th.tensor(rewards).reshape(n, 1))


def test_the_faded_weight_is_full_until_a_positive_reward_and_then_halves_every_half_life():
    box = spaces.Box(-1.0, 1.0, (2,), np.float32)
    part = NoveltyPart(box, spaces.Box(-1.0, 1.0, (1,), np.float32), weight=2.0, fade_half_life=4)
    for _ in range(10):  # no reward, and negative ones (an action cost), leave it whole
        part.shape_batch(minibatch([0.0, -0.5, 0.0]))
        assert part.current_weight == 2.0
    part.shape_batch(minibatch([0.0, 0.25, -1.0]))  # the first positive reward
    assert part.current_weight == 2.0
    for _ in range(4):
        part.shape_batch(minibatch([0.0, 0.0, 0.0]))  # it fades whatever the batches hold from now on
    assert part.current_weight == pytest.approx(1.0)
    for _ in range(4):
        part.shape_batch(minibatch([1.0, 0.0, 0.0]))
    assert part.current_weight == pytest.approx(0.5)
    # the bonus the critic gets is the faded weight's
    batch = minibatch([0.0, 0.0, 0.0])
    weight, expected = part.current_weight * 0.5 ** (1 / 4), part.rnd(batch.next_observations)
    th.testing.assert_close(part.shape_batch(batch).rewards, weight * expected.reshape(3, 1))
    # its clock is in the state dict
    copy = NoveltyPart(box, spaces.Box(-1.0, 1.0, (1,), np.float32), weight=2.0, fade_half_life=4)
    copy.load_state_dict(part.state_dict())
    assert copy.current_weight == part.current_weight
    never = NoveltyPart(box, spaces.Box(-1.0, 1.0, (1,), np.float32), weight=2.0)
    never.shape_batch(minibatch([1.0]))
    assert never.current_weight == 2.0 and "batches_since_reward" not in never.state_dict()


def test_pip_fades_its_intrinsic_reward_after_the_goal_and_a_load_goes_on_fading(tmp_path):
    model = quick_model(PIP, intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(fade_half_life=10))
    novelty = model.world_model.novelty
    novelty.batches_since_reward.fill_(20)  # as if the goal had been reached 20 minibatches ago
    model.learn(45)
    assert novelty.current_weight < 0.25 and int(novelty.batches_since_reward) > 20
    model.save(tmp_path / "m")
    loaded = PIP.load(tmp_path / "m", env=model.get_env())
    assert loaded.world_model.novelty.current_weight == novelty.current_weight
    assert loaded.intrinsic_reward_kwargs == dict(fade_half_life=10)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(intrinsic_reward=-1.0), "intrinsic_reward"),
        (dict(intrinsic_reward=float("nan")), "intrinsic_reward"),
        (dict(intrinsic_reward="1"), "intrinsic_reward"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(width=3)), "intrinsic_reward_kwargs do not fit RNDNovelty"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(net_arch=[0])), "intrinsic_reward_kwargs net_arch"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(max_novelty=0)), "intrinsic_reward_kwargs max_novelty"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs="big"), "intrinsic_reward_kwargs"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(fade_half_life=0)), "fade_half_life"),
        (dict(intrinsic_reward=1.0, intrinsic_reward_kwargs=dict(fade_half_life=2.5)), "fade_half_life"),
    ],
)
def test_bad_intrinsic_reward_settings_are_named(kwargs, message):
    with pytest.raises(ValueError, match=message):
        quick_model(PIP, **kwargs)


def test_off_by_default_and_nothing_changes():
    model = quick_model(PIP)
    assert model.intrinsic_reward == 0.0 and model.world_model.novelty is None


def test_pip_learns_with_it_the_critic_sees_the_bonus_and_save_load_keeps_it(tmp_path):
    model = quick_model(PIP, intrinsic_reward=2.0)
    model.learn(60)
    novelty = model.world_model.novelty
    assert novelty is not None and float(novelty.rnd.obs_count) > 0
    assert "novelty" in model.phase_clock.seconds
    obs = th.as_tensor(np.random.default_rng(0).random((5, 2), dtype=np.float32))
    model.save(tmp_path / "m")
    loaded = PIP.load(tmp_path / "m", env=model.get_env())
    assert loaded.intrinsic_reward == 2.0
    th.testing.assert_close(loaded.world_model.novelty(obs), novelty(obs))
    th.testing.assert_close(loaded.world_model.novelty.rnd.error_scale, novelty.rnd.error_scale)
    saved = novelty.rnd.optimizer.state_dict()["state"]
    restored = loaded.world_model.novelty.rnd.optimizer.state_dict()["state"]
    assert saved.keys() == restored.keys() and all(th.equal(saved[k]["exp_avg"], restored[k]["exp_avg"]) for k in saved)
    loaded.learn(20, reset_num_timesteps=False)  # the predictor's optimizer was restored too
    assert all(th.isfinite(p).all() for p in loaded.policy.parameters())


def test_the_critic_learns_the_bonus(monkeypatch):
    """With a zero environment reward the critic's targets are the intrinsic rewards alone."""
    seen = []
    import sb3_pip.pip.pip as pip_module

    original = pip_module.td0_critic_step

    def spy(critic, target, optimizer, replay_data, gamma):
        seen.append(replay_data.rewards.clone())
        return original(critic, target, optimizer, replay_data, gamma)

    monkeypatch.setattr(pip_module, "td0_critic_step", spy)
    model = quick_model(PIP, intrinsic_reward=3.0)
    model.learn(45)
    assert seen, "the critic was trained"
    # the grid world pays 0 off the goal: every reward the critic saw is the bonus, >= 0 and some > 0
    rewards = th.cat(seen)
    assert bool((rewards >= 0).all()) and float(rewards.max()) > 0
    assert float(rewards.max()) <= 3.0 * model.world_model.novelty.rnd.max_novelty + 1.0
