"""Model trust options of PIP: angle pairs kept on their circle, ensembles, online fits with early stopping, rewards."""

import ast
import csv
import math
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import ReplayBufferSamples
from torch import nn
from torch.nn import functional as F

import sb3_pip
from sb3_pip import PIP
from sb3_pip.common.dynamics import (
    DYNAMICS_CHOICES,
    LEARNED_DYNAMICS,
    DynamicsTrainer,
    EnsembleDynamics,
    FitSchedule,
    LearnedDynamics,
    PerfectDynamics,
    check_dynamics_module,
    get_dynamics_class,
    get_env_transition,
    held_out_split,
    load_dynamics,
    make_dynamics,
    replay_transitions,
)
from sb3_pip.common.world_model.reward import RewardModel

GRID = "ContinuousGridWorld-v0"
PENDULUM = "SparsePendulum-v0"
FAST_PLANNER = dict(n_particles=10, n_iterations=2, plan_length=3, n_neighbors=5)
PENDULUM_OBS = spaces.Box(np.array([-1.0, -1.0, -8.0], np.float32), np.array([1.0, 1.0, 8.0], np.float32))
PENDULUM_ACT = spaces.Box(-2.0, 2.0, (1,), np.float32)
ENSEMBLE = dict(n_members=3, net_arch=[16])


def small_pip(env=GRID, **kwargs) -> PIP:
    policy_kwargs = {"net_arch": [32, 32], "planner_kwargs": dict(FAST_PLANNER), **kwargs.pop("policy_kwargs", {})}
    defaults = dict(learning_starts=50, dynamics_kwargs=dict(epochs=2), seed=0, policy_kwargs=policy_kwargs)
    defaults.update(kwargs)
    return PIP("MlpPolicy", env, **defaults)


def random_pendulum_batch(n: int, seed: int = 0) -> tuple[th.Tensor, th.Tensor]:
    generator = th.Generator().manual_seed(seed)
    angle = th.rand(n, generator=generator) * 2 * math.pi
    obs = th.stack([angle.cos(), angle.sin(), 16 * th.rand(n, generator=generator) - 8], dim=1)
    return obs, 4 * th.rand(n, 1, generator=generator) - 2


def scale_up(module: nn.Module, factor: float = 30.0) -> None:
    """Make a fresh model predict large changes, so that its raw predictions leave the circle and the box."""
    with th.no_grad():
        for param in module.parameters():
            param.mul_(factor)


# --- 1. angle pairs ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("model_class, kwargs", [(LearnedDynamics, {}), (EnsembleDynamics, ENSEMBLE)])
def test_angle_pairs_stay_on_the_circle_and_the_clamp_still_applies(model_class, kwargs):
    th.manual_seed(0)
    free = model_class(PENDULUM_OBS, PENDULUM_ACT, clip_to_observation_space=False, **kwargs)
    on_circle = model_class(PENDULUM_OBS, PENDULUM_ACT, angle_pairs=((0, 1),), **kwargs)
    on_circle.load_state_dict(free.state_dict())
    scale_up(free), scale_up(on_circle)
    obs, action = random_pendulum_batch(256)
    with th.no_grad():
        raw, projected = free(obs, action), on_circle(obs, action)
    radius = projected[..., 0].hypot(projected[..., 1])
    th.testing.assert_close(radius, th.ones_like(radius))
    assert (raw[..., 0].hypot(raw[..., 1]) - 1).abs().max() > 1.0  # without the option the prediction leaves the circle
    assert raw[..., 2].abs().max() > 8.0 and projected[..., 2].abs().max() <= 8.0  # the clamp still applies
    # the direction is kept: the angle of the projected prediction is the raw one's
    th.testing.assert_close(th.atan2(projected[..., 1], projected[..., 0]), th.atan2(raw[..., 1], raw[..., 0]))
    # several steps stay on the circle
    with th.no_grad():
        state = obs
        for _ in range(3):
            state = on_circle(state, action)
    th.testing.assert_close(state[..., 0].hypot(state[..., 1]), th.ones(state.shape[:-1]))


def test_angle_pairs_default_from_the_env_saved_and_overridable(tmp_path):
    model = small_pip(PENDULUM, learning_starts=20, dynamics_kwargs=dict(epochs=1))
    assert model.policy.dynamics.angle_pairs == ((0, 1),)
    assert model.dynamics_kwargs["angle_pairs"] == ((0, 1),)
    model.save(tmp_path / "pip.zip")
    assert PIP.load(tmp_path / "pip.zip").policy.dynamics.angle_pairs == ((0, 1),)  # no env needed
    assert small_pip(PENDULUM, dynamics_kwargs=dict(angle_pairs=())).policy.dynamics.angle_pairs == ()
    assert small_pip(GRID).policy.dynamics.angle_pairs == ()  # the grid world declares none
    ensemble = small_pip(PENDULUM, dynamics_model="ensemble", dynamics_kwargs=ENSEMBLE)
    assert ensemble.policy.dynamics.angle_pairs == ((0, 1),)
    assert gym.make(PENDULUM).unwrapped.observation_angle_pairs == ((0, 1),)


@pytest.mark.parametrize("pairs", [((0, 3),), ((0, 1), (1, 2)), ((0, 0),), (0, 1)])
def test_bad_angle_pairs(pairs):
    with pytest.raises(ValueError, match="angle_pairs"):
        LearnedDynamics(PENDULUM_OBS, PENDULUM_ACT, angle_pairs=pairs)


# --- 2. ensembles ------------------------------------------------------------------------------------------------


def test_ensemble_is_one_batched_module_of_independent_members():
    th.manual_seed(0)
    model = EnsembleDynamics(PENDULUM_OBS, PENDULUM_ACT, n_members=4, net_arch=[8, 8])
    assert [tuple(w.shape) for w in model.weights] == [(4, 4, 8), (4, 8, 8), (4, 8, 3)]
    obs, action = random_pendulum_batch(10)
    with th.no_grad():
        out = model(obs, action)
        assert out.shape == (4, 10, 3)
        x = model._inputs(obs, action)
        for k in range(4):  # each member is an ordinary MLP with its own weights
            h = x
            for i, (w, b) in enumerate(zip(model.weights, model.biases, strict=True)):
                h = F.linear(h, w[k].T, b[k, 0])
                h = th.relu(h) if i < 2 else h
            th.testing.assert_close(out[k], model.project(obs + h * model.delta_std + model.delta_mean))
        assert not th.allclose(out[0], out[1])  # independent initialisations
        # (K, batch, obs) inputs: each member continues from its own state
        th.testing.assert_close(model(out, action)[2], model(out[2], action)[2])
    # bootstrap: each member gets its own resample of the training split
    train_idx, _ = held_out_split(200, 0.1)
    sets = DynamicsTrainer(model).training_sets(train_idx, th.Generator().manual_seed(0))
    assert sets.shape == (4, len(train_idx)) and bool(th.isin(sets, train_idx).all())
    assert len({tuple(row.tolist()) for row in sets}) == 4
    assert all(len(row.unique()) < len(train_idx) for row in sets)  # drawn with replacement


def test_ensemble_fit_learns():
    th.manual_seed(0)
    model = EnsembleDynamics(PENDULUM_OBS, PENDULUM_ACT, n_members=3, net_arch=[32])
    obs, action = random_pendulum_batch(500)
    next_obs = obs.clone()
    next_obs[:, 2] = (obs[:, 2] + action[:, 0]).clamp(-8, 8)
    trainer = DynamicsTrainer(model, th.optim.Adam(model.parameters(), lr=3e-3), epochs=15, batch_size=64)
    before = trainer.validation_member_losses(obs, action, next_obs)
    losses = trainer.fit(obs, action, next_obs)
    assert losses["val_loss"] < 0.3 * before.mean().item()
    assert bool(model.fitted)


def test_ensemble_aggregation_min_le_mean():
    model = small_pip(dynamics_model="ensemble", dynamics_kwargs=ENSEMBLE, learning_starts=60)
    model.learn(70)  # fits the members
    policy = model.policy
    generator = th.Generator().manual_seed(1)
    obs = th.rand(4, 2, generator=generator)
    plans = 0.2 * th.rand(4, 6, 3, 2, generator=generator) - 0.1
    with th.no_grad():
        members = policy.step_values(policy.imagine(obs, plans))  # (K, B, P, N)
        assert members.shape == (3, 4, 6, 3)
        results = {}
        for aggregation, penalty in [("mean", 1.0), ("min", 1.0), ("mean_std", 0.0), ("mean_std", 2.0)]:
            policy.ensemble_aggregation, policy.disagreement_penalty = aggregation, penalty
            results[aggregation, penalty] = policy.plan_values(obs, plans)
    mean, minimum = results["mean", 1.0], results["min", 1.0]
    assert mean.shape == (4, 6, 3)
    assert bool((minimum <= mean + 1e-6).all()) and bool((minimum < mean - 1e-6).any())
    th.testing.assert_close(mean, members.mean(0))
    th.testing.assert_close(minimum, members.amin(0))
    th.testing.assert_close(results["mean_std", 0.0], mean)
    th.testing.assert_close(results["mean_std", 2.0], mean - 2.0 * members.std(0, correction=0))
    # the planner's scores follow: min never above mean
    planner = policy.planner
    flat = plans.reshape(4, 6, -1)
    policy.ensemble_aggregation = "min"
    score_min = planner.score(lambda p: policy.plan_values(obs, p), flat)
    policy.ensemble_aggregation = "mean"
    score_mean = planner.score(lambda p: policy.plan_values(obs, p), flat)
    assert bool((score_min <= score_mean + 1e-6).all())


def test_ensemble_save_load_round_trip_and_disagreement_logged(tmp_path):
    from stable_baselines3.common.logger import configure

    model = small_pip(
        dynamics_model="ensemble",
        dynamics_kwargs=ENSEMBLE,
        policy_kwargs=dict(ensemble_aggregation="mean_std", disagreement_penalty=0.5),
    )
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(120, log_interval=1)
    with open(tmp_path / "progress.csv") as file:
        rows = list(csv.DictReader(file))
    disagreement = [float(row["planner/disagreement"]) for row in rows if row.get("planner/disagreement")]
    assert disagreement and all(np.isfinite(disagreement)) and max(disagreement) > 0

    obs = np.array([0.3, 0.7], dtype=np.float32)
    model.predict(obs, deterministic=True)
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    dynamics = loaded.policy.dynamics
    assert isinstance(dynamics, EnsembleDynamics) and dynamics.n_members == 3 and bool(dynamics.fitted)
    assert (loaded.policy.ensemble_aggregation, loaded.policy.disagreement_penalty) == ("mean_std", 0.5)
    for name, tensor in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor, msg=name)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert np.all(np.isfinite(before))

    # the ensemble alone, through a file
    path = tmp_path / "ensemble.pt"
    model.save_dynamics(path)
    assert isinstance(load_dynamics(path), EnsembleDynamics)
    with pytest.raises(ValueError, match="load_dynamics"):
        LearnedDynamics.load(path)
    reused = small_pip(dynamics_model=str(path), learning_starts=0)
    assert reused.dynamics_model == "ensemble" and reused.dynamics_kwargs["n_members"] == 3


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dynamics_model": "ensemble", "dynamics_kwargs": {"n_members": 0}}, "n_members"),
        ({"dynamics_kwargs": {"n_members": 3}}, "dynamics_kwargs"),
        ({"policy_kwargs": {"ensemble_aggregation": "max"}}, "ensemble_aggregation"),
        ({"policy_kwargs": {"disagreement_penalty": -1.0}}, "disagreement_penalty"),
        ({"dynamics_kwargs": {"patience": 0}}, "dynamics_kwargs patience"),
        ({"dynamics_kwargs": {"validation_interval": 0}}, "dynamics_kwargs validation_interval"),
        ({"reward_model": True, "policy_kwargs": {"planner_kwargs": dict(FAST_PLANNER, discount=1.0)}}, "discount"),
        ({"reward_model": True, "n_steps": 3}, "n_steps"),
    ],
)
def test_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        small_pip(**kwargs)


# --- 3. online fits with a held-out split and early stopping ---------------------------------------------------------


def conflicting_data(n: int = 400) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor]:
    """Transitions whose held-out part contradicts the training part beyond a shared offset: fitting the offset helps
    the validation loss, fitting the action's effect then hurts it."""
    generator = th.Generator().manual_seed(0)
    obs = 2 * th.rand(n, 2, generator=generator) - 1
    action = 2 * th.rand(n, 1, generator=generator) - 1
    _, val_idx = held_out_split(n, 0.2)
    sign = th.ones(n, 1)
    sign[val_idx] = -1.0
    next_obs = obs + 3.0 + sign * 2.0 * action
    return obs, action, next_obs, val_idx


@pytest.mark.parametrize("model_class, kwargs", [(LearnedDynamics, {}), (EnsembleDynamics, {"n_members": 3})])
def test_early_stopping_keeps_the_best_validation_weights(model_class, kwargs):
    th.manual_seed(0)
    box = spaces.Box(-10.0, 10.0, (2,), np.float32)
    model = model_class(box, spaces.Box(-1.0, 1.0, (1,), np.float32), net_arch=[32], **kwargs)
    obs, action, next_obs, val_idx = conflicting_data()
    optimizer = th.optim.Adam(model.parameters(), lr=1e-2)
    trainer = DynamicsTrainer(model, optimizer, batch_size=64, validation_fraction=0.2, patience=3, validation_interval=10)
    result = trainer.fit_early_stopping(obs, action, next_obs, max_steps=2000)
    history = result["val_history"]
    assert result["stopped_early"] and result["n_steps"] < 2000
    assert min(history) < history[0] - 1.0  # it improved first (the offset) ...
    assert history[-1] > min(history) + 0.1  # ... then got worse (the contradicting action effect)
    assert len(history) - 1 - int(np.argmin(history)) >= 3  # stopped after `patience` checks without improvement
    # the weights are the best-validation snapshot (an ensemble: each member its own best, never worse than the mean's)
    val_loss = trainer.validation_loss(obs[val_idx], action[val_idx], next_obs[val_idx])
    assert val_loss == pytest.approx(result["val_loss"], rel=1e-5)
    assert val_loss <= min(history) + 1e-6
    if not model.is_ensemble:
        assert val_loss == pytest.approx(min(history), rel=1e-5)


def test_early_stopping_never_keeps_worse_weights():
    # data the model cannot improve on: held-out targets are the opposite of the training targets
    th.manual_seed(0)
    box = spaces.Box(-10.0, 10.0, (2,), np.float32)
    model = LearnedDynamics(box, spaces.Box(-1.0, 1.0, (1,), np.float32), net_arch=[32])
    obs, action, _, val_idx = conflicting_data()
    sign = th.ones(len(obs), 1)
    sign[val_idx] = -1.0
    next_obs = obs + sign * 2.0 * action
    weights = [p.detach().clone() for p in model.parameters()]
    optimizer = th.optim.Adam(model.parameters(), lr=1e-2)
    trainer = DynamicsTrainer(model, optimizer, validation_fraction=0.2, patience=2)
    result = trainer.fit_early_stopping(obs, action, next_obs, max_steps=300)
    assert result["stopped_early"] and min(result["val_history"][1:]) > result["val_history"][0]
    # every check was worse than the start: the weights are the initial ones again
    assert all(th.equal(a, b) for a, b in zip(weights, model.parameters(), strict=True))
    assert result["val_loss"] == pytest.approx(result["val_history"][0])


@pytest.mark.parametrize("dynamics_model, dynamics_kwargs", [("learned", {}), ("ensemble", ENSEMBLE)])
def test_online_dynamics_updates_use_validation_and_log(dynamics_model, dynamics_kwargs):
    model = small_pip(
        dynamics_model=dynamics_model,
        dynamics_kwargs=dict(dynamics_kwargs, train_freq=10, gradient_steps=30, patience=2, validation_interval=5),
    )
    model.learn(100)
    weights = [p.detach().clone() for p in model.policy.dynamics.parameters()]
    model.world_model.dynamics.trainer.last_update = model.num_timesteps - 20  # two updates due: up to 60 steps
    result = model.world_model.dynamics.trainer.train_online(model.replay_buffer, model.num_timesteps, model.logger)
    assert 1 <= result["n_steps"] <= 60 and len(result["val_history"]) >= 2
    assert model.world_model.dynamics.trainer.last_update == model.num_timesteps
    for key in ("train/dynamics_loss", "train/dynamics_val_loss", "train/dynamics_gradient_steps"):
        assert np.isfinite(model.logger.name_to_value[key]), key
    assert result["val_loss"] <= result["val_history"][0]
    if result["val_loss"] < result["val_history"][0]:
        assert not all(th.equal(a, b) for a, b in zip(weights, model.policy.dynamics.parameters(), strict=True))


# --- 4. learned reward model -------------------------------------------------------------------------------------


def test_reward_model_objective_equals_the_formula():
    gamma = 0.9
    model = small_pip(dynamics_model="perfect", learning_starts=0, reward_model=True, gamma=gamma)
    policy = model.policy
    assert isinstance(policy.world_model.reward.model, RewardModel)
    assert policy.planner.discount == gamma and policy.eval_planner.discount == gamma
    policy.critic.values = lambda obs: 10.0 * obs[..., 0] - obs[..., 1]  # V(s) = 10 x - y
    policy.world_model.reward.model.forward = lambda s, a, s2: s[..., 0] + 2.0 * a[..., 1] + 3.0 * s2[..., 1]  # r(s, a, s')
    transition = gym.make(GRID).unwrapped.transition
    obs = th.tensor([[0.2, 0.3], [0.9, 0.05]])
    plans = th.tensor(
        [
            [[[0.1, 0.1], [0.05, -0.1], [-0.1, 0.02]], [[0.0, 0.0], [0.1, 0.1], [0.1, 0.1]]],
            [[[0.1, -0.1], [0.1, -0.1], [0.1, 0.1]], [[-0.1, 0.1], [-0.05, 0.0], [0.0, 0.1]]],
        ]
    )  # (B=2, P=2, N=3, A=2)
    with th.no_grad():
        values = policy.plan_values(obs, plans)
        scores = policy.planner.score(lambda p: policy.plan_values(obs, p), plans.reshape(2, 2, -1))
    for b in range(2):
        for p in range(2):
            state, expected_steps = obs[b], []
            for n in range(3):
                action = plans[b, p, n]
                next_state = transition(state[None], action[None])[0]
                expected_steps.append(float(state[0] + 2.0 * action[1] + 3.0 * next_state[1]))
                state = next_state
            value_last = float(10.0 * state[0] - state[1])
            expected = [*expected_steps[:-1], expected_steps[-1] + gamma * value_last]
            np.testing.assert_allclose(values[b, p].numpy(), expected, rtol=1e-5, atol=1e-6)
            total = sum(gamma**n * r for n, r in enumerate(expected_steps)) + gamma**3 * value_last
            assert float(scores[b, p]) == pytest.approx(total, rel=1e-5)

    # the paper's objective stays the default: V of each predicted state, summed undiscounted
    paper = small_pip(dynamics_model="perfect", learning_starts=0, gamma=gamma)
    assert paper.world_model.reward is None and paper.policy.planner.discount == 1.0
    paper.policy.critic.values = policy.critic.values
    with th.no_grad():
        states = paper.policy.imagine(obs, plans).states
        th.testing.assert_close(paper.policy.plan_values(obs, plans), 10.0 * states[..., 0] - states[..., 1])


def test_reward_model_fit_step_regresses_on_the_environments_action_units():
    """Replay actions are stored scaled to [-1, 1]; the reward model is fitted on (and plans with) the environment's."""
    th.manual_seed(0)
    obs_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    act_space = spaces.Box(0.0, 4.0, (1,), np.float32)  # scaled -1 -> 0, +1 -> 4
    net = RewardModel(obs_space, act_space, net_arch=[32])
    optimizer = th.optim.Adam(net.parameters(), lr=1e-2)
    scaled = th.rand(256, 1) * 2 - 1
    obs, next_obs = th.rand(256, 2) * 2 - 1, th.rand(256, 2) * 2 - 1
    env_actions = (scaled + 1) * 2.0
    batch = ReplayBufferSamples(obs, scaled, next_obs, th.zeros(256, 1), (env_actions - 2.0).square())
    losses = [net.fit_step(optimizer, batch) for _ in range(300)]
    assert losses[-1] < 0.05 * losses[0]
    with th.no_grad():  # the fitted reward is (a - 2)^2 in the environment's units, not (a_scaled - 2)^2
        predicted = net(obs[:8], th.full((8, 1), 2.0), next_obs[:8])
    assert float(predicted.abs().max()) < 0.3


def test_reward_model_scales_by_bounds_only_where_they_are_real():
    """Bounded dimensions go to [-1, 1]; infinite and float32-max bounds leave the input as it is, without warnings."""
    big = float(np.finfo(np.float32).max)
    obs_space = spaces.Box(np.array([-2.0, -np.inf, -big]), np.array([4.0, np.inf, big]), dtype=np.float32)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        net = RewardModel(obs_space, spaces.Box(-1.0, 1.0, (1,), np.float32), net_arch=[8])
    assert net.obs_center.tolist() == [1.0, 0.0, 0.0]
    assert net.obs_half.tolist() == [3.0, 1.0, 1.0]


def test_reward_model_learns_saves_and_loads(tmp_path):
    model = small_pip(reward_model=True, reward_model_kwargs=dict(net_arch=[16]), gradient_steps=5)
    weights = [p.detach().clone() for p in model.world_model.reward.model.parameters()]
    model.learn(120)
    assert not all(th.equal(a, b) for a, b in zip(weights, model.world_model.reward.model.parameters(), strict=True))
    model.train(gradient_steps=2, batch_size=16)
    assert np.isfinite(model.logger.name_to_value["train/reward_loss"])
    obs = np.array([0.45, 0.6], dtype=np.float32)
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    assert loaded.reward_model and loaded.world_model.reward.model.net_arch == [16]
    assert loaded.policy.planner.discount == loaded.gamma
    for name, tensor in model.policy.state_dict().items():
        th.testing.assert_close(loaded.policy.state_dict()[name], tensor, msg=name)
    saved_state = model.world_model.reward.optimizer.state_dict()["state"]
    loaded_state = loaded.world_model.reward.optimizer.state_dict()["state"]
    assert saved_state.keys() == loaded_state.keys() and saved_state
    for key in saved_state:
        th.testing.assert_close(loaded_state[key]["exp_avg"], saved_state[key]["exp_avg"])
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    loaded.set_env(gym.make(GRID))
    loaded.learn(30, reset_num_timesteps=False)


def test_reward_model_with_ensemble():
    model = small_pip(reward_model=True, dynamics_model="ensemble", dynamics_kwargs=ENSEMBLE)
    model.learn(80)
    obs = th.rand(3, 2)
    plans = 0.2 * th.rand(3, 5, 3, 2) - 0.1
    with th.no_grad():
        assert model.policy.step_values(model.policy.imagine(obs, plans)).shape == (3, 3, 5, 3)
        assert model.policy.plan_values(obs, plans).shape == (3, 5, 3)


@pytest.mark.gpu
def test_cuda_model_trust_options():
    model = small_pip(
        PENDULUM,
        device="cuda",
        learning_starts=100,
        dynamics_model="ensemble",
        dynamics_kwargs=dict(ENSEMBLE, train_freq=50, gradient_steps=20),
        reward_model=True,
        policy_kwargs=dict(ensemble_aggregation="mean_std"),
    )
    model.learn(300)
    assert next(model.policy.dynamics.parameters()).device.type == "cuda"
    assert model.policy.dynamics._cos_index.device.type == "cuda"
    assert next(model.world_model.reward.model.parameters()).device.type == "cuda"
    assert model.policy.last_disagreement.device.type == "cuda"
    obs = th.as_tensor(gym.make(PENDULUM).reset(seed=0)[0], device="cuda")[None]
    with th.no_grad():
        state = model.policy.imagine(obs, th.zeros(1, 4, 3, 1, device="cuda")).states
    th.testing.assert_close(state[..., 0].hypot(state[..., 1]), th.ones(state.shape[:-1], device="cuda"))
    action, _ = model.predict(obs.cpu().numpy()[0], deterministic=True)
    assert action.shape == (1,)


# --- 5. the dynamics package: contract, registry, trainer, imports --------------------------------------------------


GRID_OBS = spaces.Box(0.0, 1.0, (2,), np.float32)
GRID_ACT = spaces.Box(-0.1, 0.1, (2,), np.float32)


class Residual(nn.Module):
    """A user module that honours the training contract: next_obs = obs + net(obs, action)."""

    def __init__(self, obs_dim: int = 2, act_dim: int = 2) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs_dim + act_dim, 16), nn.ReLU(), nn.Linear(16, obs_dim))
        self.register_buffer("fitted", th.zeros((), dtype=th.bool))
        self.normalizer_calls = 0

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        return obs + self.net(th.cat((obs, action), dim=-1))

    def loss(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        return (self(obs, action) - next_obs).pow(2).mean()

    def set_normalizer(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> None:
        self.normalizer_calls += 1


class LossOnly(nn.Module):
    """Defines loss() but nothing else of the training contract: used to crash in learn() with AttributeError."""

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(th.zeros(()))

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        return obs + self.scale * action

    def loss(self, obs: th.Tensor, action: th.Tensor, next_obs: th.Tensor) -> th.Tensor:
        return (self(obs, action) - next_obs).pow(2).mean()


class FlatEnsemble(nn.Module):
    """Says it is an ensemble but returns one prediction: a wrong output shape."""

    is_ensemble = True
    n_members = 3

    def forward(self, obs: th.Tensor, action: th.Tensor) -> th.Tensor:
        return obs + action


def toy_transitions(n: int = 600) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
    generator = th.Generator().manual_seed(0)
    obs = th.rand(n, 2, generator=generator)
    action = 0.2 * th.rand(n, 2, generator=generator) - 0.1
    return obs, action, (obs + action).clamp(0.0, 1.0)


def test_contract_a_module_with_loss_must_provide_the_rest():
    with pytest.raises(ValueError, match="defines loss") as info:
        PIP(GRID, dynamics_model=LossOnly(), learning_starts=20)
    assert "fitted" in str(info.value) and "set_normalizer" in str(info.value)
    assert "loss(obs" not in str(info.value)  # it has loss: only the missing members are named
    # a buffer of another type is not `fitted`
    module = LossOnly()
    module.register_buffer("fitted", th.zeros(()))
    with pytest.raises(ValueError, match="fitted"):
        check_dynamics_module(module, GRID_OBS, GRID_ACT)
    # without loss the same module is fixed: accepted, never trained
    fixed = PIP(GRID, dynamics_model=PerfectDynamics(gym.make(GRID).unwrapped.transition), learning_starts=0)
    assert fixed.world_model.dynamics.trainer is None
    for model in (LearnedDynamics(GRID_OBS, GRID_ACT), EnsembleDynamics(GRID_OBS, GRID_ACT, n_members=2), Residual()):
        check_dynamics_module(model, GRID_OBS, GRID_ACT)  # the built-in models honour the contract


def test_contract_output_shapes():
    with pytest.raises(ValueError, match=r"\(n_members, batch, obs_dim\)"):
        check_dynamics_module(FlatEnsemble(), GRID_OBS, GRID_ACT)
    no_size = FlatEnsemble()
    no_size.n_members = 0
    with pytest.raises(ValueError, match="n_members"):
        check_dynamics_module(no_size, GRID_OBS, GRID_ACT)
    shared = FlatEnsemble()  # trainable, but one weight shared by the members: early stopping could not keep each one's
    shared.weight = nn.Parameter(th.zeros(2))
    shared.register_buffer("fitted", th.zeros((), dtype=th.bool))
    shared.loss = shared.member_losses = shared.set_normalizer = lambda obs, action, next_obs: obs.sum()
    with pytest.raises(ValueError, match="first dimension indexes the 3 members"):
        check_dynamics_module(shared, GRID_OBS, GRID_ACT)
    with pytest.raises(ValueError, match=r"torch\.nn\.Module"):
        check_dynamics_module(lambda obs, action: obs, GRID_OBS, GRID_ACT)


def test_user_module_with_the_training_contract_is_trained():
    module = Residual()
    weights = [p.detach().clone() for p in module.parameters()]
    model = small_pip(dynamics_model=module, dynamics_kwargs=dict(train_freq=10, gradient_steps=5))
    assert isinstance(model.world_model.dynamics.trainer, DynamicsTrainer) and model.world_model.dynamics.optimizer is not None
    model.learn(45)  # three episodes of random steps
    assert not bool(module.fitted)
    model.learn(100, reset_num_timesteps=False)
    assert bool(module.fitted) and module.normalizer_calls == 1
    assert not all(th.equal(a, b) for a, b in zip(weights, module.parameters(), strict=True))
    assert model.world_model.dynamics.trainer.last_update > 50  # online updates ran after the first fit


@pytest.mark.parametrize(
    "learning_starts, total_timesteps, train_freq, end, fitted",
    [
        (100, 110, (1, "episode"), 110, True),  # learn() stops at its budget inside the episode
        (100, 100, (1, "episode"), 100, False),  # the budget ends with the random steps: no planned step follows
        (89, 88, 7, 91, True),  # 7-step rollouts: 84, then 91
        (90, 90, (1, "episode"), 90, False),  # learn() ends with the random steps: nothing planned, nothing fitted
    ],
)
def test_first_fit_comes_before_the_first_planned_step(learning_starts, total_timesteps, train_freq, end, fitted):
    model = small_pip(learning_starts=learning_starts, train_freq=train_freq)
    fitted_when_planning = []
    plan_values = model.policy.plan_values

    def watched(obs: th.Tensor, plans: th.Tensor, *args: bool) -> th.Tensor:
        fitted_when_planning.append(bool(model.policy.dynamics.fitted))
        return plan_values(obs, plans, *args)

    model.policy.plan_values = watched
    model.learn(total_timesteps)
    assert model.num_timesteps == end and bool(model.policy.dynamics.fitted) == fitted
    assert all(fitted_when_planning) and bool(fitted_when_planning) == fitted  # planned steps past total_timesteps too


def test_registry_errors_list_the_registered_names():
    with pytest.raises(ValueError, match="unknown") as info:
        get_dynamics_class("unknown")
    assert all(name in str(info.value) for name in LEARNED_DYNAMICS)
    with pytest.raises(ValueError, match="telepathy") as info:
        PIP(GRID, dynamics_model="telepathy")
    assert set(DYNAMICS_CHOICES) == {"learned", "ensemble", "perfect"}
    assert all(repr(name) in str(info.value) for name in DYNAMICS_CHOICES)
    assert isinstance(make_dynamics("ensemble", GRID_OBS, GRID_ACT, dict(n_members=2)), EnsembleDynamics)
    with pytest.raises(ValueError, match="needs the environment"):
        make_dynamics("perfect", GRID_OBS, GRID_ACT)


def test_trainer_on_its_own(tmp_path):
    th.manual_seed(0)
    model = LearnedDynamics(GRID_OBS, GRID_ACT, net_arch=[32])
    obs, action, next_obs = toy_transitions()
    trainer = DynamicsTrainer(model, epochs=30, batch_size=64)  # Adam with the default learning rate
    _, val_idx = held_out_split(len(obs), trainer.schedule.validation_fraction)

    def held_out_error() -> float:  # in observation units
        with th.no_grad():
            return (model(obs[val_idx], action[val_idx]) - next_obs[val_idx]).pow(2).mean().item()

    before = held_out_error()
    losses = trainer.fit(obs, action, next_obs)
    assert bool(model.fitted) and np.isfinite(losses["val_loss"]) and held_out_error() < 0.1 * before
    assert held_out_error() < 0.1 * (obs[val_idx] - next_obs[val_idx]).pow(2).mean().item()  # better than no change
    assert losses["val_loss"] == pytest.approx(trainer.validation_loss(obs[val_idx], action[val_idx], next_obs[val_idx]))
    th.testing.assert_close(model.delta_mean, (next_obs - obs)[held_out_split(len(obs), 0.1)[0]].mean(0))
    result = trainer.fit_early_stopping(obs, action, next_obs, max_steps=40)
    assert 1 <= result["n_steps"] <= 40 and result["val_loss"] <= result["val_history"][0]
    model.save(tmp_path / "dynamics.pt")
    assert isinstance(load_dynamics(tmp_path / "dynamics.pt"), LearnedDynamics)

    # the replay-buffer side: pretraining sets the schedule, online updates come every train_freq steps
    buffer = ReplayBuffer(100, GRID_OBS, GRID_ACT)
    scaled = action / 0.1  # SB3 keeps actions scaled to [-1, 1]
    for o, a, n in zip(obs[:100].numpy(), scaled[:100].numpy(), next_obs[:100].numpy(), strict=True):
        buffer.add(o[None], n[None], a[None], np.zeros(1), np.zeros(1), [{}])
    replay_obs, replay_action, _ = replay_transitions(buffer, GRID_ACT)
    th.testing.assert_close(replay_action, action[:100])
    th.testing.assert_close(replay_obs, obs[:100])
    online = DynamicsTrainer(LearnedDynamics(GRID_OBS, GRID_ACT, net_arch=[8]), action_space=GRID_ACT, epochs=1, train_freq=30)
    assert online.train_online(buffer, 100) is None  # not fitted yet
    online.pretrain(buffer, num_timesteps=100, seed=0)
    assert online.last_update == 100 and online.train_online(buffer, 129) is None
    assert online.train_online(buffer, 190)["n_steps"] >= 1 and online.last_update == 190  # three updates were due
    with pytest.raises(ValueError, match="patience"):
        DynamicsTrainer(model, patience=0)
    with pytest.raises(ValueError, match=r"setting\(s\) epoch: the settings are epochs, batch_size"):
        DynamicsTrainer(model, epoch=3)  # a typo is named, with the settings there are
    assert DynamicsTrainer(model, epochs=3).schedule == FitSchedule(epochs=3)
    assert DynamicsTrainer(model, schedule=FitSchedule(patience=2)).schedule == FitSchedule(patience=2)
    with pytest.raises(ValueError, match="not both"):
        DynamicsTrainer(model, schedule=FitSchedule(), epochs=3)
    with pytest.raises(ValueError, match="dynamics_kwargs batch_size"):
        FitSchedule.checked(prefix="dynamics_kwargs ", batch_size=0)
    with pytest.raises(ValueError, match="action_space"):
        DynamicsTrainer(model).pretrain(buffer, 100)


def test_online_schedule_and_optimizer_survive_save_load(tmp_path):
    model = small_pip(dynamics_kwargs=dict(train_freq=7))
    model.learn(80)
    model.world_model.dynamics.trainer.last_update = 77
    model.save(tmp_path / "pip.zip")
    loaded = PIP.load(tmp_path / "pip.zip")
    assert (
        loaded.world_model.dynamics.trainer.last_update == 77
        and loaded.world_model.dynamics.trainer.model is loaded.policy.dynamics
    )
    assert loaded.world_model.dynamics.trainer.optimizer is loaded.world_model.dynamics.optimizer
    saved = model.world_model.optimizer_group.state_dict()["dynamics.optimizer"]["state"]
    restored = loaded.world_model.optimizer_group.state_dict()["dynamics.optimizer"]["state"]
    assert saved.keys() == restored.keys() and all(th.equal(saved[k]["exp_avg"], restored[k]["exp_avg"]) for k in saved)


def test_env_attributes_asked_without_killing_subprocess_workers():
    from stable_baselines3.common.vec_env import SubprocVecEnv

    env = SubprocVecEnv([lambda: gym.make("Pendulum-v1")])  # no `transition`, no `rbf_n_centers`
    try:
        with pytest.raises(ValueError, match="perfect"):
            get_env_transition(env)
        assert env.get_attr("spec")[0].id == "Pendulum-v1"  # the worker is still there
        model = PIP(
            "MlpPolicy",
            env,
            learning_starts=10,
            dynamics_kwargs=dict(epochs=1),
            policy_kwargs=dict(net_arch=[8], planner_kwargs=FAST_PLANNER),
        )
        model.learn(12)
        assert model._env_id == "Pendulum-v1"
    finally:
        env.close()


@pytest.mark.parametrize("module", ["sb3_pip.common.dynamics.ensemble", "sb3_pip.common.dynamics.trainer", "sb3_pip.pip.pip"])
@pytest.mark.slow
def test_a_dynamics_module_imports_first_in_a_fresh_interpreter(module):
    # an import cycle shows as an ImportError of a partly initialised module
    result = subprocess.run([sys.executable, "-c", f"import {module}"], capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr


def module_import_graph(root: Path) -> dict[str, set[str]]:
    """The module-level imports between the modules of the package in ``root`` (a package counts as its __init__)."""
    names = {}
    for path in root.rglob("*.py"):
        parts = path.relative_to(root.parent).with_suffix("").parts
        names[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    graph: dict[str, set[str]] = {}
    for name, path in names.items():
        edges = set()
        for node in ast.parse(path.read_text(encoding="utf-8")).body:  # module level only: no lazy imports counted
            targets = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
                    for _ in range(node.level - 1):
                        package = package.rpartition(".")[0]
                    base = f"{package}.{base}" if base else package
                # `from package import submodule` imports the submodule, not the names of the package's __init__
                targets = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in names else base for alias in node.names]
            edges |= {target for target in targets if target in names and target != name}
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """A cycle of ``graph`` (its modules in import order, the first one repeated at the end), or ``None``."""
    done: set[str] = set()

    def visit(path: list[str]) -> list[str] | None:
        for nxt in sorted(graph[path[-1]]):
            if nxt in path:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in done and (found := visit([*path, nxt])):
                return found
        done.add(path[-1])
        return None

    return next((cycle for name in sorted(graph) if name not in done and (cycle := visit([name]))), None)


def test_no_import_cycle_between_sb3_pip_modules(tmp_path):
    graph = module_import_graph(Path(sb3_pip.__file__).parent)
    assert "sb3_pip.common.dynamics.base" in graph["sb3_pip.common.dynamics.delta"]
    cycle = find_cycle(graph)
    assert cycle is None, " -> ".join(cycle)
    # the check finds one: a module importing a name of its own package's __init__, which imports that module
    package = tmp_path / "pkg"
    package.mkdir()
    (package / "__init__.py").write_text("from pkg.a import A\nB = 1\n")
    (package / "a.py").write_text("import os\n\nfrom pkg import B\n\nA = B\n")
    assert find_cycle(module_import_graph(package)) == ["pkg", "pkg.a", "pkg"]
