"""PIP in the style of SB3's own tests: run, save/load, predict, determinism, errors, logging."""

import os
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.noise import NormalActionNoise
from torch import nn

from sb3_pip import PIP, PIPPolicy
from sb3_pip.common.dynamics import LearnedDynamics
from sb3_pip.common.planners import CEMPlanner, PSOPlanner, linear_schedule

GRID = "ContinuousGridWorld-v0"
PENDULUM = "SparsePendulum-v0"
SMALL = dict(net_arch=[32, 32])
FAST_PLANNER = dict(n_particles=10, n_iterations=2, plan_length=3, n_neighbors=5)


def small_pip(env=GRID, **kwargs) -> PIP:
    policy_kwargs = {**SMALL, "planner_kwargs": dict(FAST_PLANNER), **kwargs.pop("policy_kwargs", {})}
    defaults = dict(learning_starts=50, dynamics_kwargs=dict(epochs=2), seed=0, policy_kwargs=policy_kwargs)
    defaults.update(kwargs)
    return PIP("MlpPolicy", env, **defaults)


class LinearModel(nn.Module):
    """A user-supplied dynamics module: next = obs + 0 * action (the world never moves)."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(th.zeros(()))

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        return obs + self.scale * action.sum(-1, keepdim=True)


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"dynamics_model": "perfect", "learning_starts": 0},
        {"dynamics_model": LinearModel(), "learning_starts": 0},
        {"policy_kwargs": {"planner_class": "cem", "planner_kwargs": dict(n_particles=12, n_elites=3, plan_length=3)}},
        {"policy_kwargs": {"planner_class": CEMPlanner, "planner_kwargs": dict(n_particles=8, n_elites=2, n_iterations=1)}},
        {"policy_kwargs": {"planner_kwargs": dict(FAST_PLANNER, warm_start=False, discount=0.9)}},
        {"policy_kwargs": {"planner_kwargs": dict(FAST_PLANNER, pyswarms_compatible=True)}},
        {"policy_kwargs": {"planner_kwargs": dict(n_particles=linear_schedule(2, 10), n_iterations=linear_schedule(0, 3))}},
        {"tau": 0.05},
        {"target_update_interval": 3},
        {"train_freq": 4, "gradient_steps": 2},
        {"train_freq": (1, "episode"), "gradient_steps": -1},
        {"dynamics_kwargs": {"train_freq": 20, "gradient_steps": 2}},
        {"dynamics_kwargs": dict(net_arch=[16], clip_to_observation_space=False)},
        {"action_noise": NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))},
        {"n_steps": 3},
        {"learning_rate": linear_schedule(1e-3, 1e-4)},
    ],
)
def test_run(kwargs):
    model = small_pip(**kwargs)
    model.learn(200)
    assert model.num_timesteps >= 200  # episode-based train_freq finishes the episode
    assert model.replay_buffer.size() == model.num_timesteps


def test_run_pendulum_with_paper_defaults_shape():
    model = PIP(PENDULUM, learning_starts=100, dynamics_kwargs=dict(epochs=1), policy_kwargs=dict(net_arch=[32]))
    # the environment's RBF grid of the paper (5x5x17) and Table I's planner are the defaults
    assert model.policy.critic.features_extractor.features_dim == 425
    planner = model.policy.planner
    assert isinstance(planner, PSOPlanner)
    assert (planner.n_particles, planner.n_iterations, planner.plan_length) == (50, 3, 5)
    assert (planner.c1, planner.c2, planner.w, planner.n_neighbors) == (1.4, 1.4, 0.7, 20)
    assert (model.gamma, model.batch_size, model.buffer_size, model.learning_rate) == (0.95, 256, 1_000_000, 1e-3)
    model.learn(150)


def test_default_construction_forms():
    by_id = PIP(GRID)
    by_policy = PIP("MlpPolicy", gym.make(GRID))
    by_class = PIP(PIPPolicy, GRID)
    for model in (by_id, by_policy, by_class):
        assert isinstance(model.policy, PIPPolicy)
        assert model.policy.net_arch == [256, 256]
        assert model.gradient_steps == -1  # one critic update per environment step (measured; Table I: 1)
        assert model.policy.critic.features_extractor.features_dim == 100
        assert isinstance(model.policy.dynamics, LearnedDynamics)


def test_learned_dynamics_keeps_learning_online_by_default():
    model = small_pip(learning_starts=90, dynamics_kwargs=dict(epochs=5))
    assert (
        model.world_model.dynamics.trainer.schedule.train_freq,
        model.world_model.dynamics.trainer.schedule.gradient_steps,
    ) == (100, 100)
    model.learn(91)
    weights = [p.detach().clone() for p in model.policy.dynamics.parameters()]
    model.learn(150, reset_num_timesteps=False)
    assert not all(th.equal(a, b) for a, b in zip(weights, model.policy.dynamics.parameters(), strict=True))


def test_dynamics_pretrained_on_random_exploration_then_frozen():
    model = small_pip(learning_starts=90, dynamics_kwargs=dict(epochs=60, train_freq=0))
    dynamics = model.policy.dynamics
    assert not bool(dynamics.fitted)
    model.learn(90)
    assert not bool(dynamics.fitted)  # still exploring at random
    model.learn(1, reset_num_timesteps=False)
    assert bool(dynamics.fitted)
    weights = [p.detach().clone() for p in dynamics.parameters()]
    model.learn(150, reset_num_timesteps=False)
    assert all(
        th.equal(a, b) for a, b in zip(weights, dynamics.parameters(), strict=False)
    )  # frozen (dynamics_kwargs=dict(train_freq=0))
    # the fitted model is far better than predicting no change on fresh transitions
    env = gym.make(GRID)
    obs, actions, next_obs = [], [], []
    o, _ = env.reset(seed=3)
    for _ in range(200):
        a = env.action_space.sample()
        n, *_ = env.step(a)
        obs.append(o), actions.append(a), next_obs.append(n)
        o = n
    obs, actions, next_obs = (th.as_tensor(np.array(x), dtype=th.float32) for x in (obs, actions, next_obs))
    with th.no_grad():
        model_err = (dynamics(obs, actions) - next_obs).pow(2).mean()
    assert model_err < 0.2 * (obs - next_obs).pow(2).mean()


def test_online_dynamics_learning_changes_weights():
    model = small_pip(dynamics_kwargs=dict(train_freq=10, gradient_steps=1))
    model.learn(60)
    weights = [p.detach().clone() for p in model.policy.dynamics.parameters()]
    model.learn(100, reset_num_timesteps=False)
    assert not all(th.equal(a, b) for a, b in zip(weights, model.policy.dynamics.parameters(), strict=False))


@pytest.mark.slow
def test_critic_bootstraps_through_truncation_but_not_termination():
    # grid world with terminate_on_goal: termination cuts the bootstrap, the 15-step time limit does not
    model = small_pip(gym.make(GRID, terminate_on_goal=True), learning_starts=20)
    model.learn(300)
    buffer = model.replay_buffer
    size = buffer.size()
    dones, timeouts = buffer.dones[:size, 0], buffer.timeouts[:size, 0]
    rewards = buffer.rewards[:size, 0]
    assert np.all(timeouts[dones.astype(bool) & (rewards == 0)] == 1)  # episodes ended without reward are truncations
    data = buffer._get_samples(np.arange(size))
    # SB3 stores done * (1 - timeout): only true terminations have done = 1 in the samples
    np.testing.assert_array_equal(data.dones.numpy()[:, 0], dones * (1 - timeouts))


@pytest.mark.slow
def test_save_load_round_trip(tmp_path):
    model = small_pip(dynamics_kwargs=dict(train_freq=25))
    model.learn(150)
    env = gym.make(GRID)
    obs, _ = env.reset(seed=1)
    model.predict(obs, deterministic=True)  # gives the eval planner a warm-start memory, which must be saved too
    before = [model.predict(o, deterministic=True)[0] for o in (obs, obs + 0.1)]
    model.save(tmp_path / "pip.zip")
    after_save = [model.predict(o, deterministic=True)[0] for o in (obs, obs + 0.1)]
    loaded = PIP.load(tmp_path / "pip.zip")
    after_load = [loaded.predict(o, deterministic=True)[0] for o in (obs, obs + 0.1)]
    np.testing.assert_allclose(after_save, after_load, atol=1e-6)
    assert np.all(np.isfinite(before))

    # critic, dynamics weights and normaliser statistics, planner settings
    for name, tensor in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor, msg=name)
    assert bool(loaded.policy.dynamics.fitted)
    assert loaded.policy.planner.plan_length == model.policy.planner.plan_length
    assert loaded.dynamics_kwargs["train_freq"] == 25 and loaded.world_model.dynamics.trainer.schedule.train_freq == 25
    assert loaded._current_progress_remaining == model._current_progress_remaining

    # learn() continues after load, without pretraining again
    loaded.set_env(make_vec_env(GRID, n_envs=1, seed=2))
    loaded.learn(60, reset_num_timesteps=False)
    assert loaded.num_timesteps == 210


def test_schedule_state_survives_load(tmp_path):
    model = small_pip(policy_kwargs={"planner_kwargs": dict(FAST_PLANNER, n_iterations=linear_schedule(5, 1))})
    model.learn(200)
    current = model.policy.planner.current_n_iterations
    assert current < 5
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    assert loaded.policy.planner.current_n_iterations == current


def test_dynamics_from_file(tmp_path):
    model = small_pip(learning_starts=100, dynamics_kwargs=dict(epochs=3))
    model.learn(110)
    path = tmp_path / "dynamics.pt"
    model.save_dynamics(path)
    reused = small_pip(dynamics_model=str(path), learning_starts=0)
    assert reused.dynamics_model == "learned"  # the weights now travel in the policy, not in the file
    assert bool(reused.policy.dynamics.fitted)
    for a, b in zip(model.policy.dynamics.state_dict().values(), reused.policy.dynamics.state_dict().values(), strict=False):
        th.testing.assert_close(a, b)
    reused.learn(50)  # no pretraining needed, no random phase needed
    os.remove(path)
    reused.save(tmp_path / "reused.zip")
    PIP.load(tmp_path / "reused.zip")  # the file is not needed any more


def unfitted_warnings(call) -> list[str]:
    """The warnings that ``call()`` gives about planning through a dynamics model not fitted yet."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        call()
    return [str(w.message) for w in caught if issubclass(w.category, UserWarning) and "not been fitted" in str(w.message)]


def test_predict_warns_once_where_it_plans_through_a_dynamics_model_not_fitted_yet(tmp_path):
    obs, _ = gym.make(GRID).reset(seed=0)
    model = small_pip(learning_starts=500)
    assert unfitted_warnings(lambda: model.learn(100)) == []  # random steps only: learn() plans after the first fit
    assert not model.world_model.dynamics.is_fitted
    [message] = unfitted_warnings(lambda: model.predict(obs))
    assert message.startswith("PIP plans through its dynamics model (LearnedDynamics), which has not been fitted yet")
    for fix in ("once learning_starts random steps are collected", "pretrain_dynamics()", "dynamics_model='path/to"):
        assert fix in message
    assert unfitted_warnings(lambda: [model.predict(obs, deterministic=True) for _ in range(2)]) == []  # once
    # saved unfitted, loaded unfitted: the new policy warns too
    model.save(tmp_path / "unfitted.zip")
    loaded = PIP.load(tmp_path / "unfitted.zip")
    assert not loaded.world_model.dynamics.is_fitted and len(unfitted_warnings(lambda: loaded.predict(obs))) == 1
    # fitted on the transitions collected so far: planned through without a warning
    pretrained = small_pip(learning_starts=500)
    pretrained.learn(100)
    pretrained.pretrain_dynamics()
    assert unfitted_warnings(lambda: pretrained.predict(obs)) == []


def test_no_unfitted_warning_with_a_given_model_a_model_file_or_after_training(tmp_path):
    obs, _ = gym.make(GRID).reset(seed=0)
    for given in ("perfect", LinearModel()):  # not trainable: planned through as given
        model = small_pip(dynamics_model=given, learning_starts=0)
        assert unfitted_warnings(lambda model=model: model.predict(obs)) == []
    trained = small_pip(learning_starts=50)
    assert unfitted_warnings(lambda: trained.learn(80)) == []  # plans from step 50, after the first fit
    assert trained.world_model.dynamics.is_fitted and unfitted_warnings(lambda: trained.predict(obs)) == []
    trained.save(tmp_path / "trained.zip")
    trained.save_dynamics(tmp_path / "dynamics.pt")
    loaded = PIP.load(tmp_path / "trained.zip")
    assert loaded.world_model.dynamics.is_fitted and unfitted_warnings(lambda: loaded.predict(obs)) == []
    reused = small_pip(dynamics_model=str(tmp_path / "dynamics.pt"), learning_starts=0)
    assert reused.world_model.dynamics.is_fitted and unfitted_warnings(lambda: reused.predict(obs)) == []


def test_perfect_model_walks_into_goal_from_every_corner():
    model = PIP(
        GRID,
        dynamics_model="perfect",
        learning_starts=0,
        # the default planner (Table I's pendulum column: P=50, I=3, c1=c2=1.4, w=0.7, k=20, N=5)
        policy_kwargs=dict(net_arch=[8]),
        seed=0,
    )
    model.policy.critic.values = lambda obs: -th.linalg.norm(obs - 0.5, dim=-1)  # a critic that knows the goal
    env = gym.make(GRID)
    for corner in [(0.0, 0.0), (0.0, 1.0), (1.0, 0.0), (1.0, 1.0)]:
        obs, _ = env.reset(options={"state": corner})
        model.policy.reset_planners()
        for step in range(1, 7):  # noqa: B007  (reported below)
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, *_ = env.step(action)
            if reward > 0:
                break
        assert reward == 1.0, f"from {corner} not in the goal after {step} steps: {obs}"


def test_degenerate_planner_is_a_random_policy():
    model = small_pip(
        dynamics_model="perfect",
        learning_starts=0,
        policy_kwargs={"planner_kwargs": dict(n_particles=1, n_iterations=0, plan_length=1, n_neighbors=1)},
    )
    obs = np.full((1, 2), 0.5, dtype=np.float32)
    actions = np.array([model.predict(obs)[0][0] for _ in range(400)])
    assert np.all(np.abs(actions) <= 0.1 + 1e-7)
    assert abs(actions.mean()) < 0.01 and actions.std() == pytest.approx(0.2 / np.sqrt(12), rel=0.15)


def test_evaluate_policy_and_eval_callback(tmp_path):
    model = small_pip()
    eval_env = gym.make(GRID)
    callback = EvalCallback(
        eval_env, eval_freq=80, n_eval_episodes=2, log_path=str(tmp_path), best_model_save_path=str(tmp_path)
    )
    model.learn(160, callback=callback)
    assert (tmp_path / "evaluations.npz").exists()
    assert (tmp_path / "best_model.zip").exists()
    mean, _ = evaluate_policy(model, eval_env, n_eval_episodes=2)
    assert 0.0 <= mean <= 15.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"policy_kwargs": {"planner_kwargs": {"n_particles": 0}}}, "n_particles"),
        ({"policy_kwargs": {"planner_kwargs": {"n_particles": 5, "n_neighbors": 6}}}, "n_neighbors"),
        ({"policy_kwargs": {"planner_kwargs": {"plan_length": 0}}}, "plan_length"),
        ({"policy_kwargs": {"planner_class": "gradient"}}, "planner"),
        ({"dynamics_model": "telepathy"}, "dynamics_model"),
        ({"dynamics_model": 3}, "dynamics_model"),
        ({"learning_starts": 0}, "learning_starts"),
        ({"tau": 0.0}, "tau"),
        ({"dynamics_kwargs": {"train_freq": -1}}, "dynamics_kwargs train_freq"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PIP(GRID, **kwargs)


def test_perfect_model_needs_the_environments_transition():
    with pytest.raises(ValueError, match="perfect"):
        PIP("MlpPolicy", gym.make("Pendulum-v1"), dynamics_model="perfect")


def test_bad_user_module():
    class WrongShape(nn.Module):
        def forward(self, obs, action):
            return obs[:, :1]

    with pytest.raises(ValueError, match="same shape"):
        PIP(GRID, dynamics_model=WrongShape(), learning_starts=0)


def test_policy_kwargs_of_the_user_are_not_modified():
    policy_kwargs = dict(net_arch=[8], planner_kwargs=dict(FAST_PLANNER))
    PIP(GRID, policy_kwargs=policy_kwargs, dynamics_model="perfect", learning_starts=0)
    assert policy_kwargs == dict(net_arch=[8], planner_kwargs=dict(FAST_PLANNER))
    # so one dict serves models of environments with other observation sizes
    model = PIP(PENDULUM, policy_kwargs=policy_kwargs, dynamics_model="perfect", learning_starts=0)
    assert model.policy.critic.features_extractor.features_dim == 425
