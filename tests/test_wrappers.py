"""One coordinate system under the wrappers SB3 users stack: PIP's world model, critic and planner work in the
environment's own observations (a VecNormalize is inverted), the environment's hints are used only where the policy
sees those observations, and the perfect model is refused where it would be given other coordinates."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import sparse_envs  # noqa: F401
import torch as th
from gymnasium.wrappers import (
    FlattenObservation,
    NormalizeObservation,
    RescaleAction,
    RescaleObservation,
    TimeAwareObservation,
    TimeLimit,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecFrameStack, VecNormalize

from sb3_pip import CACLA, PIP
from sb3_pip.common.coordinates import ObservationUnnormalizer, action_changes, observation_changes
from sb3_pip.common.finite_guard import guard_finite
from tests.space_envs import DriftEnv

GRID = "ContinuousGridWorld-v0"
FAST_PLANNER = dict(n_particles=10, n_iterations=2, plan_length=3, n_neighbors=5)
SMALL = dict(net_arch=[16], planner_kwargs=FAST_PLANNER)


def grid_venv(*gym_wrappers, n_envs: int = 1, seed: int = 0) -> DummyVecEnv:
    def make() -> gym.Env:
        env = gym.make(GRID)
        for wrapper in gym_wrappers:
            env = wrapper(env)
        return Monitor(env)

    venv = DummyVecEnv([make] * n_envs)
    venv.seed(seed)
    return venv


def pip(env, dynamics_model: str = "learned", **kwargs) -> PIP:
    return PIP("MlpPolicy", env, dynamics_model=dynamics_model, learning_starts=50, policy_kwargs=SMALL, seed=0, **kwargs)


def rescaled(env: gym.Env) -> gym.Env:
    return RescaleObservation(env, -5.0, 5.0)


# --- which wrappers change what -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "changes"),
    [
        (lambda: grid_venv(), []),
        (lambda: grid_venv(lambda e: TimeLimit(e, 10)), []),
        (lambda: grid_venv(FlattenObservation), []),  # a flat Box flattened: the identity
        (lambda: VecNormalize(grid_venv()), []),  # inverted by the policy
        (lambda: guard_finite(VecNormalize(grid_venv())), []),
        (lambda: grid_venv(rescaled), ["RescaleObservation"]),
        (lambda: grid_venv(TimeAwareObservation), ["TimeAwareObservation"]),
        (lambda: VecFrameStack(grid_venv(), 3), ["VecFrameStack"]),
        (lambda: VecNormalize(VecFrameStack(grid_venv(), 2)), ["VecFrameStack"]),
        (lambda: VecNormalize(VecNormalize(grid_venv())), ["VecNormalize (an inner one)"]),
    ],
)
def test_observation_changes_names_the_wrappers_that_change_observations(make, changes):
    assert observation_changes(make()) == changes


def test_action_changes_and_vec_envs_whose_wrappers_cannot_be_walked():
    assert action_changes(grid_venv()) == [] and action_changes(VecNormalize(grid_venv())) == []
    assert action_changes(grid_venv(lambda e: RescaleAction(e, -1.0, 1.0))) == ["RescaleAction"]
    subproc = SubprocVecEnv([lambda: rescaled(gym.make(GRID))], start_method="fork")
    try:
        assert observation_changes(subproc) == ["a gymnasium.ObservationWrapper inside SubprocVecEnv"]
    finally:
        subproc.close()


# --- VecNormalize: the policy works in the environment's own observations --------------------------------------------


@pytest.mark.parametrize("algorithm", ["pip", "cacla"])
def test_under_vec_normalize_the_policy_sees_the_environments_own_observations(algorithm):
    venv = VecNormalize(grid_venv(n_envs=2), norm_obs=True, norm_reward=True)
    model = (
        pip(venv) if algorithm == "pip" else CACLA("MlpPolicy", venv, learning_starts=50, policy_kwargs=dict(net_arch=[16]))
    )
    model.learn(120)
    assert not np.allclose(venv.obs_rms.mean, 0.0)  # the statistics moved away from the identity
    own = np.random.default_rng(0).uniform(0, 1, size=(5, 2)).astype(np.float32)
    model.predict(venv.normalize_obs(own))  # as in training, the policy takes the statistics before it acts
    seen, _ = model.policy.obs_to_tensor(venv.normalize_obs(own))
    np.testing.assert_allclose(seen.cpu().numpy(), own, atol=1e-5)
    # the critic learns on the observations as stored (the environment's own) and the rewards as normalised
    batch = model._sample_replay(64)
    size = model.replay_buffer.size()
    stored = model.replay_buffer.observations[:size].reshape(-1, 2)
    assert np.isin(batch.observations.cpu().numpy()[:, 0], stored[:, 0]).all()
    assert ((batch.observations >= 0) & (batch.observations <= 1)).all()  # the grid's box, not standard units
    raw = model.replay_buffer.rewards[:size].reshape(-1)
    expected = venv.normalize_reward(raw)
    assert np.isin(np.round(batch.rewards.cpu().numpy().reshape(-1), 5), np.round(expected, 5)).all()


def test_under_vec_normalize_the_planner_predicts_in_the_environments_own_coordinates():
    venv = VecNormalize(grid_venv(), norm_obs=True, norm_reward=False)
    plain = pip(grid_venv()).learn(300)
    normalized = pip(venv).learn(300)
    rng = np.random.default_rng(1)
    obs = rng.uniform(0.05, 0.95, size=(256, 2)).astype(np.float32)
    actions = rng.uniform(-0.1, 0.1, size=(256, 2)).astype(np.float32)
    truth = np.clip(obs + actions, 0, 1)  # the grid world's moves, away from the walls' corners
    errors = {}
    for name, model, given in (
        ("plain", plain, obs),
        ("own", normalized, obs),
        ("planner", normalized, venv.normalize_obs(obs)),
    ):
        with th.no_grad():
            seen, _ = model.policy.obs_to_tensor(given)
            predicted = model.policy.dynamics(seen, th.as_tensor(actions)).numpy()
        errors[name] = float(np.abs(predicted - truth).mean())
    # the model is fitted on the environment's own observations, and the planner gives it those
    assert errors["planner"] <= 1.01 * errors["own"] + 1e-6
    assert errors["planner"] < 2 * errors["plain"] + 0.01, errors


def test_a_vec_normalize_model_saved_and_loaded_keeps_its_statistics(tmp_path):
    venv = VecNormalize(grid_venv(), norm_obs=True, norm_reward=False)
    model = pip(venv, dynamics_model="perfect").learn(100)
    model.save(tmp_path / "model.zip")
    venv.save(tmp_path / "vecnormalize.pkl")
    own = np.array([[0.2, 0.7], [0.9, 0.1]], dtype=np.float32)
    normalized = venv.normalize_obs(own)
    alone = PIP.load(tmp_path / "model.zip")  # no environment: the statistics it was saved with
    np.testing.assert_allclose(alone.policy.obs_to_tensor(normalized)[0].numpy(), own, atol=1e-5)
    eval_env = VecNormalize.load(tmp_path / "vecnormalize.pkl", grid_venv())
    eval_env.training = False
    with_env = PIP.load(tmp_path / "model.zip", env=eval_env)
    np.testing.assert_allclose(
        with_env.predict(eval_env.normalize_obs(own), deterministic=True)[0],
        alone.predict(normalized, deterministic=True)[0],
        atol=1e-6,
    )
    # the same model on an environment without a normaliser takes its observations as they come
    plain = PIP.load(tmp_path / "model.zip", env=grid_venv())
    plain.predict(own)
    np.testing.assert_allclose(plain.policy.obs_to_tensor(own)[0].numpy(), own)
    mean, _ = evaluate_policy(with_env, eval_env, n_eval_episodes=2)
    assert np.isfinite(mean)


def test_a_policy_saved_before_the_unnormalizer_existed_still_loads():
    model = pip(grid_venv(), dynamics_model="perfect")
    state = {k: v for k, v in model.policy.state_dict().items() if not k.startswith("obs_unnormalizer.")}
    model.policy.obs_unnormalizer.active = True
    model.policy.load_state_dict(state)  # strict, as SB3 loads
    assert model.policy.obs_unnormalizer.active is False
    assert ObservationUnnormalizer(2)(th.ones(1, 2)).tolist() == [[1.0, 1.0]]


def test_vec_normalize_that_cannot_be_inverted_is_refused():
    with pytest.raises(ValueError, match="VecFrameStack outside VecNormalize"):
        pip(VecFrameStack(VecNormalize(grid_venv()), 2))
    model = pip(grid_venv())
    with pytest.raises(ValueError, match="VecFrameStack outside VecNormalize"):
        model.set_env(VecFrameStack(VecNormalize(grid_venv()), 2))
    assert not isinstance(model.get_env(), VecFrameStack)  # the model keeps the environment it had
    with pytest.raises(ValueError, match="FlattenObservation before VecNormalize"):
        CACLA("MlpPolicy", VecNormalize(DummyVecEnv([lambda: DriftEnv(dict_obs=True)])), learning_starts=10)


# --- the perfect model and the environment's hints -------------------------------------------------------------------


@pytest.mark.parametrize(
    ("make", "wrapper"),
    [
        (lambda: grid_venv(rescaled), "RescaleObservation"),
        (lambda: grid_venv(TimeAwareObservation), "TimeAwareObservation"),
        (lambda: VecFrameStack(grid_venv(), 3), "VecFrameStack"),
        (lambda: grid_venv(lambda e: RescaleAction(e, -1.0, 1.0)), "RescaleAction"),
    ],
)
def test_the_perfect_model_is_refused_through_a_wrapper_that_changes_its_coordinates(make, wrapper):
    with pytest.raises(ValueError, match=rf'dynamics_model="perfect" .* but {wrapper} changes .*dynamics_model="learned"'):
        pip(make(), dynamics_model="perfect")


def test_the_perfect_model_of_a_rescaled_env_was_wrong_before():
    # what the refusal prevents: the unwrapped env's transition applied to rescaled observations
    transition = gym.make(GRID).unwrapped.transition
    rescaled_obs = th.tensor([[-5.0, -5.0]])  # the corner (0, 0) in RescaleObservation's [-5, 5]
    assert transition(rescaled_obs, th.tensor([[0.1, 0.1]])).tolist() != [[-4.0, -4.0]]


@pytest.mark.parametrize(
    "make",
    [
        lambda: grid_venv(),
        lambda: grid_venv(lambda e: TimeLimit(e, 10)),
        lambda: grid_venv(FlattenObservation),
        lambda: VecNormalize(grid_venv(), norm_reward=False),
    ],
)
def test_the_perfect_model_is_used_where_the_policy_sees_the_environments_observations(make):
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        warnings.filterwarnings("ignore", message=".*precision lowered.*")
        model = pip(make(), dynamics_model="perfect")
    assert model.policy.features_extractor_class.__name__ == "RBFFeaturesExtractor"  # the grid's own hint


@pytest.mark.parametrize("algorithm", [PIP, CACLA])
def test_hints_are_dropped_with_a_warning_through_a_frame_stack(algorithm):
    with pytest.warns(UserWarning, match="rbf_n_centers .* VecFrameStack changes the observations"):
        model = algorithm("MlpPolicy", VecFrameStack(grid_venv(), 3), learning_starts=50, policy_kwargs=dict(net_arch=[16]))
    assert model.policy.features_extractor_class.__name__ == "NormalizedFeaturesExtractor"
    model.learn(80)  # no n_centers error: the frame stack's 6 dimensions get the default features


def test_angle_pairs_are_dropped_through_an_observation_wrapper():
    env = make_vec_env("SparsePendulum-v0", wrapper_class=TimeAwareObservation)
    with pytest.warns(UserWarning, match="observation_angle_pairs .* TimeAwareObservation"):
        model = PIP("MlpPolicy", env, learning_starts=50, policy_kwargs=SMALL)
    assert "angle_pairs" not in model.dynamics_kwargs
    plain = PIP("MlpPolicy", "SparsePendulum-v0", learning_starts=50, policy_kwargs=SMALL)
    assert plain.dynamics_kwargs["angle_pairs"]


# --- the wrapper matrix: each trains (and predicts), or is refused when built ----------------------------------------

MATRIX = {
    "VecNormalize(obs)": lambda: VecNormalize(grid_venv(), norm_obs=True, norm_reward=False),
    "VecNormalize(reward)": lambda: VecNormalize(grid_venv(), norm_obs=False, norm_reward=True),
    "VecNormalize(both)": lambda: VecNormalize(grid_venv()),
    "VecFrameStack": lambda: VecFrameStack(grid_venv(), 3),
    "RescaleObservation": lambda: grid_venv(rescaled),
    "TimeAwareObservation": lambda: grid_venv(TimeAwareObservation),
    "FlattenObservation": lambda: grid_venv(FlattenObservation),
    "NormalizeObservation": lambda: grid_venv(NormalizeObservation),
    "Monitor": lambda: grid_venv(Monitor),
    "TimeLimit": lambda: grid_venv(lambda e: TimeLimit(e, 10)),
}
#: the wrappers through which the perfect model is refused
REFUSES_PERFECT = {"VecFrameStack", "RescaleObservation", "TimeAwareObservation", "NormalizeObservation"}


@pytest.mark.parametrize("wrapper", sorted(MATRIX))
@pytest.mark.parametrize("algorithm", ["pip-learned", "pip-perfect", "cacla"])
def test_wrapper_matrix(wrapper, algorithm, tmp_path):
    env = MATRIX[wrapper]()
    if algorithm == "pip-perfect" and wrapper in REFUSES_PERFECT:
        with pytest.raises(ValueError, match=f"but {wrapper} changes"):
            pip(env, dynamics_model="perfect")
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the hints dropped through a frame stack or a rescaling
        if algorithm == "cacla":
            model = CACLA("MlpPolicy", env, learning_starts=50, policy_kwargs=dict(net_arch=[16]), seed=0)
        else:
            model = pip(env, dynamics_model=algorithm.removeprefix("pip-"))
        model.learn(150)
    obs = env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (1, 2) and np.isfinite(actions).all()
    model.save(tmp_path / "model.zip")
    loaded = type(model).load(tmp_path / "model.zip", env=env)
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions, atol=1e-5)


@pytest.mark.slow
def test_pip_learns_the_grid_world_under_vec_normalize_as_without_it():
    """A short learning check: with the perfect model, the normalised run's evaluation return is within 10% of the
    plain run's, same seed (the full comparison, 3 seeds with pip.yml's budget: benchmarks/wrappers.py)."""
    returns = {}
    for name in ("plain", "normalized"):
        train = grid_venv(seed=0)
        evaluation = grid_venv(seed=1)
        if name == "normalized":
            train = VecNormalize(train, norm_obs=True, norm_reward=False)
            evaluation = VecNormalize(evaluation, norm_obs=True, norm_reward=False, training=False)
        policy_kwargs = dict(net_arch=[64, 64], planner_kwargs=dict(n_particles=50, n_iterations=5, plan_length=5))
        model = PIP(
            "MlpPolicy",
            train,
            dynamics_model="perfect",
            reward_model=True,
            learning_starts=300,
            policy_kwargs=policy_kwargs,
            seed=0,
        )
        model.learn(2000)
        if name == "normalized":
            evaluation.obs_rms = train.obs_rms.copy()
        returns[name], _ = evaluate_policy(model, evaluation, n_eval_episodes=10)
    assert returns["plain"] > 5.0, returns  # the grid pays 0 a step away from the goal
    assert abs(returns["normalized"] - returns["plain"]) <= 0.1 * abs(returns["plain"]), returns


def test_a_dynamics_file_is_refused_where_the_bounds_differ(tmp_path):
    source = pip(grid_venv()).learn(80)  # fitted on the grid's box [0, 1]^2
    source.save_dynamics(tmp_path / "grid.pt")
    other_box = grid_venv(lambda e: RescaleObservation(e, -1.0, 1.0))  # same shape, box [-1, 1]^2
    with pytest.raises(
        ValueError, match=r"observation space Box\(low=\[0. 0.\].*this environment's observation space is Box\(low=\[-1. -1.\]"
    ):
        PIP("MlpPolicy", other_box, dynamics_model=str(tmp_path / "grid.pt"), learning_starts=0, policy_kwargs=SMALL)
    reused = PIP("MlpPolicy", grid_venv(), dynamics_model=str(tmp_path / "grid.pt"), learning_starts=0, policy_kwargs=SMALL)
    assert reused.policy.dynamics.observation_space == source.policy.dynamics.observation_space
