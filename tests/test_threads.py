"""Torch threads during learn() and predict(), and the per-phase clock of learn()."""

from __future__ import annotations

from typing import Any

import pytest
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_pip import CACLA, PIP
from sb3_pip.common.threads import torch_threads
from sb3_pip.common.timing import PhaseClock
from tests.algorithms import ALGOS, PENDULUM, observations, quick_model


@pytest.fixture
def two_threads() -> Any:
    """The user's setting is two torch threads; it is put back after the test whatever happens."""
    previous = th.get_num_threads()
    th.set_num_threads(2)
    yield
    th.set_num_threads(previous)


class ThreadsSeen(BaseCallback):
    """Records torch's thread count at every step of learn()."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: set[int] = set()

    def _on_step(self) -> bool:
        self.seen.add(th.get_num_threads())
        return True


def test_the_block_runs_with_the_threads_asked_and_gives_the_setting_back(two_threads: Any) -> None:
    with torch_threads(1):
        assert th.get_num_threads() == 1
    assert th.get_num_threads() == 2
    with pytest.raises(RuntimeError), torch_threads(1):
        raise RuntimeError("inside")
    assert th.get_num_threads() == 2
    with torch_threads(None):
        assert th.get_num_threads() == 2


@pytest.mark.parametrize("model_class", ALGOS)
def test_learn_and_predict_use_torch_threads_and_restore_the_users_setting(two_threads: Any, model_class: type) -> None:
    model = quick_model(model_class)
    seen = ThreadsSeen()
    model.learn(60, callback=seen)
    assert seen.seen == {1}
    assert th.get_num_threads() == 2
    model.predict(observations(model.env.envs[0].spec.id, 3), deterministic=True)
    assert th.get_num_threads() == 2


@pytest.mark.slow
def test_torch_threads_none_leaves_torchs_setting_alone(two_threads: Any) -> None:
    model = quick_model(PIP, torch_threads=None)
    seen = ThreadsSeen()
    model.learn(30, callback=seen)
    assert seen.seen == {2}


@pytest.mark.parametrize("value", [0, -1, 1.5, "2", True])
@pytest.mark.parametrize("model_class", ALGOS)
def test_a_bad_torch_threads_is_refused_by_name(model_class: type, value: Any) -> None:
    with pytest.raises(ValueError, match="torch_threads"):
        quick_model(model_class, torch_threads=value)


def test_the_phase_clock_adds_up_each_phase() -> None:
    clock = PhaseClock()
    with clock.phase("a"):
        pass
    with clock.phase("a"), clock.phase("b"):
        pass
    assert set(clock.seconds) == {"a", "b"} and clock.seconds["a"] >= clock.seconds["b"] >= 0.0
    clock.reset()
    assert clock.seconds == {}


@pytest.mark.slow
def test_pip_times_planning_critic_and_dynamics() -> None:
    model = quick_model(PIP, PENDULUM, reward_model=True, dynamics_kwargs=dict(train_freq=50, gradient_steps=2))
    model.learn(300)
    seconds = model.phase_clock.seconds
    assert {"planning", "critic", "reward_model", "dynamics"} <= set(seconds)
    assert all(value > 0.0 for value in seconds.values())


class KeysWritten(KVWriter):
    """An SB3 logger output that keeps the keys written to it (as TensorBoard's writer gets them)."""

    def __init__(self) -> None:
        self.keys: set[str] = set()

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.keys.update(key_values)


@pytest.mark.slow
def test_the_phases_reach_the_logs_as_time_keys() -> None:
    model = quick_model(PIP, PENDULUM, dynamics_kwargs=dict(train_freq=50, gradient_steps=2))
    written = KeysWritten()
    model.set_logger(Logger(folder=None, output_formats=[written]))
    model.learn(400, log_interval=1)
    assert {"time/planning_s", "time/critic_s", "time/dynamics_s"} <= written.keys


def test_cacla_times_critic_and_actor() -> None:
    model = quick_model(CACLA)
    model.learn(100)
    assert {"critic", "actor"} <= set(model.phase_clock.seconds)


def test_the_clock_is_not_saved_and_a_loaded_model_gets_a_new_one(tmp_path: Any) -> None:
    model = quick_model(PIP)
    model.learn(30)
    model.save(tmp_path / "pip")
    loaded = PIP.load(tmp_path / "pip", env=model.get_env())
    loaded.learn(30, reset_num_timesteps=False)
    assert "planning" in loaded.phase_clock.seconds
