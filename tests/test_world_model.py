"""The world model: every model of the environment behind one interface, a new part being one class and one entry."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.type_aliases import ReplayBufferSamples

from sb3_pip import PIP
from sb3_pip.common.timing import PhaseClock
from sb3_pip.common.world_model import (
    PARTS,
    DynamicsPart,
    FitContext,
    NoveltyPart,
    RewardPart,
    WorldModel,
    WorldModelPart,
    split_dynamics_kwargs,
)
from sb3_pip.common.world_model import registry as registry_module
from sb3_pip.common.world_model.dynamics import DEFAULT_FIT
from tests.algorithms import quick_model

GRID = "ContinuousGridWorld-v0"


def learned(**kwargs):
    """PIP on the grid world with a small learned dynamics model, fitted after 20 random steps."""
    return quick_model(
        PIP, **{"dynamics_model": "learned", "learning_starts": 20, "dynamics_kwargs": dict(epochs=2), **kwargs}
    )


class CountingPart(WorldModelPart):
    """A part that shapes rewards by +1 and counts what it is given: what a new part (a policy prior ...) looks like."""

    name = "counting"

    def __init__(self, observation_space, action_space, bonus: float = 1.0) -> None:
        super().__init__(observation_space, action_space)
        self.bonus = bonus
        self.scale = th.nn.Parameter(th.ones(()))
        self.optimizer = th.optim.SGD([self.scale], lr=0.1)
        self.shaped = self.batches = self.replays = 0

    def shape_batch(self, replay_data: ReplayBufferSamples) -> ReplayBufferSamples:
        self.shaped += 1
        return replay_data._replace(rewards=replay_data.rewards + self.bonus)

    def fit_batches(self, batches, context) -> None:
        self.batches += len(batches)
        context.record("train/counting_batches", len(batches))

    def fit_replay(self, replay_buffer, context) -> None:
        self.replays += 1

    def optimizers(self):
        return {"optimizer": self.optimizer}


def test_pip_holds_every_model_in_its_world_model():
    model = learned(reward_model=True, intrinsic_reward=1.0)
    world_model = model.world_model
    assert model.policy.world_model is world_model
    assert list(world_model.parts) == ["dynamics", "reward_model", "novelty", "termination"]
    assert isinstance(world_model.dynamics, DynamicsPart) and world_model.dynamics.model is model.policy.dynamics
    assert isinstance(world_model.reward, RewardPart) and isinstance(world_model.novelty, NoveltyPart)
    assert set(world_model.optimizers()) == {"dynamics.optimizer", "reward_model.optimizer", "novelty.optimizer"}
    # the reward model follows the critic's learning-rate schedule, the others keep their own
    assert world_model.scheduled_optimizers() == [world_model.reward.optimizer]
    # the weights are the policy's: state_dict keys of every part
    keys = model.policy.state_dict().keys()
    assert all(any(key.startswith(f"world_model.parts.{name}.") for key in keys) for name in world_model.parts)
    assert PIP._get_torch_save_params(model) == (["policy", "policy.optimizer", "policy.world_model.optimizer_group"], [])


def test_imagine_gives_states_and_rewards_of_the_plans():
    model = quick_model(PIP, reward_model=True)
    obs = th.rand(3, 2)
    plans = 0.2 * th.rand(3, 4, 5, 2) - 0.1
    with th.no_grad():
        states, rewards, _, _ = model.world_model.imagine(obs, plans)
        assert states.shape == (3, 4, 5, 2) and rewards.shape == (3, 4, 5)
        # the first step starts from obs, later ones from the previous predicted state
        first = model.world_model.reward(obs[:, None, :].expand(3, 4, 2), plans[:, :, 0], states[:, :, 0])
        th.testing.assert_close(rewards[:, :, 0], first)
        th.testing.assert_close(model.world_model.dynamics.model(obs, plans[:, 0, 0]), states[:, 0, 0])
    without = quick_model(PIP).world_model.imagine(obs, plans)
    assert without.rewards is None


def test_a_new_part_is_one_class_and_one_registry_entry(monkeypatch):
    monkeypatch.setitem(PARTS, CountingPart.name, CountingPart)
    model = quick_model(PIP, learning_starts=20)
    world_model = WorldModel.build(
        model.observation_space,
        model.action_space,
        {"dynamics": dict(model=model.policy.dynamics), "counting": dict(bonus=2.0)},
    )
    assert isinstance(world_model.part("counting"), CountingPart) and world_model.part("missing") is None
    model.policy.set_world_model(world_model)
    model.learn(60)  # 4 episodes of 15 steps: the critic trains after each one past learning_starts
    part = world_model.part("counting")
    assert part.shaped == part.batches > 0 and part.replays >= 1  # every critic batch went through it
    assert model.logger.name_to_value["train/counting_batches"] > 0
    assert {"counting", "critic"} <= set(model.phase_clock.seconds)
    assert "counting.optimizer" in world_model.optimizer_group.state_dict()


def test_shape_batch_and_update_run_the_parts_in_order():
    model = learned()
    model.learn(30)
    part = CountingPart(model.observation_space, model.action_space, bonus=0.5)
    world_model = WorldModel(model.world_model.dynamics, [part])
    batch = model.replay_buffer.sample(4)
    clock = PhaseClock()
    shaped = world_model.shape_batch(batch, clock)
    th.testing.assert_close(shaped.rewards, batch.rewards + 0.5)
    world_model.update(model.replay_buffer, [batch, batch], FitContext(model.num_timesteps), clock)
    assert (part.shaped, part.batches, part.replays) == (1, 2, 1)
    assert set(clock.seconds) == {"counting", "dynamics"}  # each part timed under its name


def test_world_model_refuses_duplicates_and_a_missing_dynamics_part():
    model = quick_model(PIP)
    dynamics = model.world_model.dynamics
    with pytest.raises(ValueError, match="one part of each name"):
        WorldModel(dynamics, [DynamicsPart(model.observation_space, model.action_space, dynamics.model)])
    with pytest.raises(ValueError, match="needs a 'dynamics' part"):
        WorldModel.build(model.observation_space, model.action_space, {"novelty": {}})
    with pytest.raises(ValueError, match="No world-model part is named 'prior'"):
        registry_module.get_part_class("prior")


def test_optimizer_group_saves_and_loads_every_part(tmp_path):
    model = learned(reward_model=True, intrinsic_reward=1.0)
    model.learn(60)
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip", env=model.get_env())
    saved, restored = model.world_model.optimizer_group.state_dict(), loaded.world_model.optimizer_group.state_dict()
    assert saved.keys() == restored.keys() == {"dynamics.optimizer", "reward_model.optimizer", "novelty.optimizer"}
    for name in saved:
        for index, state in saved[name]["state"].items():
            th.testing.assert_close(restored[name]["state"][index]["exp_avg"], state["exp_avg"])
    with pytest.raises(ValueError, match="not this model's"):
        quick_model(PIP).world_model.optimizer_group.load_state_dict(saved)


def test_dynamics_kwargs_split_into_fit_and_model_settings():
    learning_rate, schedule, model_kwargs = split_dynamics_kwargs({"learning_rate": 3e-4, "epochs": 7, "net_arch": [32]})
    assert learning_rate == 3e-4 and model_kwargs == {"net_arch": [32]}
    assert schedule.epochs == 7 and schedule.train_freq == DEFAULT_FIT.train_freq == 100
    model = learned(dynamics_kwargs=dict(epochs=3, train_freq=0, net_arch=[8]))
    trainer = model.world_model.dynamics.trainer
    assert (trainer.schedule.epochs, trainer.schedule.train_freq) == (3, 0)
    assert model.policy.dynamics.net_arch == [8]
    assert model.world_model.dynamics.optimizer.param_groups[0]["lr"] == 1e-3
    with pytest.raises(ValueError, match="dynamics_kwargs epochs"):
        learned(dynamics_kwargs=dict(epochs=0))


@pytest.mark.parametrize("name, key", [("dynamics_epochs", "epochs"), ("dynamics_learning_rate", "learning_rate")])
def test_the_old_flat_fit_arguments_name_their_new_spelling(name, key):
    with pytest.raises(TypeError, match=rf"dynamics_kwargs=dict\({key}=5\) instead of {name}=5"):
        PIP(GRID, **{name: 5})
    with pytest.raises(TypeError, match="unexpected keyword argument 'no_such_argument'"):
        PIP(GRID, no_such_argument=1)


def test_the_perfect_model_is_a_part_that_does_not_learn():
    model = quick_model(PIP, dynamics_model="perfect", learning_starts=0)
    dynamics = model.world_model.dynamics
    assert not dynamics.learns and dynamics.is_fitted and dynamics.trainer is None and dynamics.optimizer is None
    model.learn(30)
    assert "dynamics" not in model.phase_clock.seconds
    assert np.isfinite(model.logger.name_to_value["train/critic_loss"])
