"""What PIP and CACLA share: the ValueCriticAlgorithm base and its parts (the non-finite guard, the rollout budget),
the ValueCriticPolicy base and the env attribute helper."""

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize, unwrap_vec_wrapper

from sb3_pip import CACLA, PIP, CACLAPolicy, PIPPolicy
from sb3_pip.common.env_defaults import env_attr
from sb3_pip.common.finite_guard import NON_FINITE_KEY, VecFiniteGuard, guard_finite, taken_back
from sb3_pip.common.off_policy import DEFAULT_TOTAL_TIMESTEPS, ValueCriticAlgorithm
from sb3_pip.common.rollout_budget import episode_step_limit
from sb3_pip.common.value_critic import ValueCriticPolicy, optimizer_step
from tests.space_envs import Poisoned

GRID = "ContinuousGridWorld-v0"
FAST_PLANNER = dict(n_particles=10, n_iterations=2, plan_length=3, n_neighbors=5)


def both(**kwargs) -> list[ValueCriticAlgorithm]:
    pip = PIP(
        GRID,
        dynamics_model="perfect",
        learning_starts=0,
        policy_kwargs=dict(net_arch=[8], planner_kwargs=FAST_PLANNER),
        **kwargs,
    )
    cacla = CACLA(GRID, learning_starts=10, policy_kwargs=dict(net_arch=[8]), **kwargs)
    return [pip, cacla]


def test_pip_and_cacla_share_the_base():
    for model, policy_class in zip(both(), (PIPPolicy, CACLAPolicy), strict=True):
        assert isinstance(model, ValueCriticAlgorithm) and isinstance(model.policy, ValueCriticPolicy)
        assert isinstance(model.policy, policy_class)
        policy = model.policy
        for a, b in zip(policy.critic.parameters(), policy.critic_target.parameters(), strict=True):
            assert th.equal(a, b)  # the target copy starts as the critic ...
        assert not policy.critic_target.training  # ... and is never in training mode
        assert policy.critic.features_extractor is not policy.critic_target.features_extractor
        parameters = policy._get_constructor_parameters()
        assert parameters["optimizer_class"] is th.optim.Adam and parameters["net_arch"] == [8]
        # tau = 1, target_update_interval = 1: the critic bootstraps from itself
        assert model._bootstrap_critic(policy.critic, policy.critic_target) is policy.critic
    for model in both(tau=0.5):
        assert model._bootstrap_critic(model.policy.critic, model.policy.critic_target) is model.policy.critic_target
    assert ValueCriticAlgorithm.learn.__defaults__[0] == DEFAULT_TOTAL_TIMESTEPS


@pytest.mark.parametrize(
    "kwargs, match",
    [({"tau": 0.0}, "tau"), ({"tau": "1"}, "tau"), ({"target_update_interval": 0}, "target_update_interval")],
)
def test_shared_argument_checks(kwargs, match):
    for make in (lambda: PIP(GRID, dynamics_model="perfect", learning_starts=0, **kwargs), lambda: CACLA(GRID, **kwargs)):
        with pytest.raises(ValueError, match=match):
            make()


def test_space_errors_name_the_algorithm_and_the_fix():
    box = spaces.Box(-1.0, 1.0, (2,))
    for policy_class, name in ((PIPPolicy, "PIP"), (CACLAPolicy, "CACLA")):
        with pytest.raises(ValueError, match=f"{name} needs a 1-D Box action space"):
            policy_class.check_spaces(box, spaces.Discrete(3))
        with pytest.raises(ValueError, match="FlattenObservation"):
            policy_class.check_spaces(spaces.Box(-1.0, 1.0, (2, 2)), box)


def test_env_attr_and_optimizer_step():
    env = make_vec_env(GRID, n_envs=2, seed=0)
    assert env_attr(env, "rbf_n_centers") == gym.make(GRID).unwrapped.rbf_n_centers
    assert env_attr(env, "no_such_attribute", default="x") == "x" and env_attr(None, "spec") is None
    weight = th.nn.Parameter(th.tensor(1.0))
    optimizer = th.optim.SGD([weight], lr=0.5)
    assert optimizer_step(optimizer, weight**2) == 1.0 and weight.item() == pytest.approx(0.0)  # 1 - 0.5 * 2


# --- the non-finite guard -------------------------------------------------------------------------------------------


def _poison(what: str, value: float = float("nan")) -> Poisoned:
    """The grid world with ``value`` as the reward (``what="reward"``) or observation at its second step."""
    return Poisoned(gym.make(GRID), what, value, at=2)


def _guarded(*envs) -> VecFiniteGuard:
    venv = VecFiniteGuard(DummyVecEnv(list(envs)))
    venv.seed(0)
    venv.reset()
    return venv


def _step(venv, actions=None):
    return venv.step(np.zeros((venv.num_envs, 2), dtype=np.float32) if actions is None else actions)


def test_the_guard_names_the_first_non_finite_value_of_a_step_in_its_infos():
    venv = _guarded(lambda: gym.make(GRID), lambda: _poison("reward", float("inf")))
    _, _, _, infos = _step(venv)
    assert all(NON_FINITE_KEY not in info for info in infos)
    _, rewards, _, infos = _step(venv)
    assert rewards[1] == float("inf")  # values pass unchanged
    assert [info[NON_FINITE_KEY] for info in infos] == ["a non-finite reward (inf) from env 1"] * 2
    still = _guarded(*[lambda: _Still()] * 2)
    _, _, _, infos = _step(still, np.array([[0.0, 0.0], [np.nan, 0.0]], dtype=np.float32))
    assert infos[0][NON_FINITE_KEY] == "a non-finite action (nan) from env 1"


class _Still(gym.Env):
    """An env that ignores its actions."""

    observation_space = spaces.Box(-1.0, 1.0, (2,))
    action_space = spaces.Box(-1.0, 1.0, (2,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.zeros(2, dtype=np.float32), {}

    def step(self, action):
        return np.zeros(2, dtype=np.float32), 0.0, False, False, {}


def test_the_guard_names_the_observation_a_step_starts_from():
    venv = _guarded(lambda: _poison("observation"))
    _step(venv)
    assert _step(venv)[3][0][NON_FINITE_KEY] == "a non-finite next observation (nan) from env 0"
    assert _step(venv)[3][0][NON_FINITE_KEY] == "a non-finite observation (nan) from env 0"  # the next step starts there
    assert NON_FINITE_KEY not in _step(venv)[3][0]


def test_the_guard_checks_terminal_observations():
    class PoisonedEnd(gym.Wrapper):
        def step(self, action):
            obs, reward, terminated, truncated, info = self.env.step(action)
            return (np.full_like(obs, np.nan) if terminated or truncated else obs), reward, terminated, truncated, info

    venv = _guarded(lambda: PoisonedEnd(gym.make(GRID)))
    problems = []
    for _ in range(20):  # the grid world's episodes last 15 steps
        problems.append(_step(venv)[3][0].get(NON_FINITE_KEY))
    assert [p for p in problems if p] == ["a non-finite terminal observation of env 0 (nan)"]


def test_the_guard_sits_outside_a_vec_normalize_and_checks_the_raw_values_too():
    model = CACLA("MlpPolicy", VecNormalize(DummyVecEnv([lambda: _poison("reward")])), learning_starts=10)
    env = model.env
    assert isinstance(env, VecFiniteGuard) and isinstance(env.venv, VecNormalize)
    assert model.get_env() is env.venv and model.get_vec_normalize_env() is env.venv  # the guard is the loop's own
    env.reset()
    _step(env)
    assert "reward (nan)" in _step(env)[3][0][NON_FINITE_KEY]


def test_the_guard_wraps_each_env_once(tmp_path):
    model = CACLA(GRID, learning_starts=10, policy_kwargs=dict(net_arch=[8]))
    env = model.env
    assert isinstance(env, VecFiniteGuard) and guard_finite(env) is env
    model.set_env(env)
    model.save(tmp_path / "model.zip")
    loaded = CACLA.load(tmp_path / "model.zip", env=env)
    for other in (model.get_env(), loaded.get_env()):
        model.set_env(other)
    for guarded in (model.env, loaded.env):
        assert isinstance(guarded, VecFiniteGuard) and unwrap_vec_wrapper(guarded.venv, VecFiniteGuard) is None


def test_an_eval_callback_finds_the_training_env_as_sb3_wrapped_it(recwarn):
    def normalized():
        return VecNormalize(make_vec_env(GRID, n_envs=1, seed=0, vec_env_cls=DummyVecEnv))

    model = CACLA("MlpPolicy", normalized(), learning_starts=10, policy_kwargs=dict(net_arch=[8]))
    evaluation = EvalCallback(normalized(), eval_freq=10, n_eval_episodes=1)
    model.learn(20, callback=evaluation)  # syncs the VecNormalize statistics, walking both wrapper chains in step
    assert evaluation.n_calls == 20 and not [w for w in recwarn if "not of the same type" in str(w.message)]


@pytest.mark.parametrize("optimize_memory_usage", [False, True])
@pytest.mark.parametrize("pos, full", [(1, False), (3, True), (0, True)])
def test_taken_back_gives_a_replay_buffer_back_as_it_was(optimize_memory_usage, pos, full):
    box = spaces.Box(-1.0, 1.0, (2,))
    kwargs = dict(optimize_memory_usage=optimize_memory_usage, handle_timeout_termination=False)
    buffer = ReplayBuffer(8, box, box, n_envs=2, **kwargs)  # 4 slots of 2 envs
    for k in range(4 if full else pos):
        buffer.add(*[np.full((2, 2), k, np.float32)] * 2, np.zeros((2, 2)), np.ones(2), np.zeros(2), [{}, {}])
    buffer.pos = pos
    before = {name: getattr(buffer, name).copy() for name in ("observations", "actions", "rewards", "dones")}
    with taken_back(buffer):
        buffer.add(*[np.full((2, 2), np.nan, np.float32)] * 2, np.zeros((2, 2)), np.ones(2), np.zeros(2), [{}, {}])
    assert (buffer.pos, buffer.full) == (pos, full)
    for name, array in before.items():
        np.testing.assert_array_equal(getattr(buffer, name), array)


# --- the rollout budget ---------------------------------------------------------------------------------------------


class _Rollouts(BaseCallback):
    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.stop_at, self.events = stop_at, []

    def _on_rollout_start(self) -> None:
        self.events.append("start")

    def _on_rollout_end(self) -> None:
        self.events.append("end")

    def _on_step(self) -> bool:
        self.events.append((self.locals["num_collected_steps"], self.locals["num_collected_episodes"]))
        assert self.locals["train_freq"] == self.model.train_freq and self.locals["callback"] is not None
        return self.stop_at is None or self.n_calls < self.stop_at


@pytest.mark.parametrize("index", [0, 1], ids=["PIP", "CACLA"])
def test_a_rollout_in_episodes_calls_its_callback_as_sb3_does_and_ends_at_the_budget(index):
    model = both()[index]
    callback = _Rollouts()
    model.learn(20, callback=callback)  # grid-world episodes of 15 steps: one whole (in one call of SB3's rollout),
    # then 5 steps at the budget (one step per call)
    steps = [(k, 0) for k in range(1, 16)]
    assert callback.events == ["start", *steps, "end", "start", *steps[:5], "end"]
    assert model.num_timesteps == 20 and callback.n_calls == 20


@pytest.mark.parametrize("index", [0, 1], ids=["PIP", "CACLA"])
def test_a_callback_that_stops_training_ends_the_rollout_as_in_sb3(index):
    model = both()[index]
    callback = _Rollouts(stop_at=7)
    model.learn(40, callback=callback)
    assert callback.events == ["start", *[(k, 0) for k in range(1, 8)]]  # no rollout end, as SB3's collect_rollouts
    assert model.num_timesteps == 7


def test_the_episode_limit_of_an_environment_is_its_time_limit():
    assert episode_step_limit(make_vec_env(GRID, n_envs=2)) == 15
    unlimited = DummyVecEnv([lambda: gym.make(GRID).unwrapped])  # the spec of the env beneath the TimeLimit has none
    assert episode_step_limit(unlimited) is None and episode_step_limit(None) is None


def test_the_algorithms_use_no_private_machinery_of_sb3():
    sources = Path(__file__).resolve().parents[1] / "sb3_pip"
    pattern = re.compile(r"_BudgetSpent|_NoStore|_last_original_obs|_total_timesteps|\*\*[\w.]*\(?locals\(\)")
    used = [f"{path}: {m.group()}" for path in sources.rglob("*.py") for m in pattern.finditer(path.read_text("utf-8"))]
    assert used == []
