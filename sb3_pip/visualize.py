"""
Planning visualisations of PIP (Fig. 2 of Wulur, Weber & Wermter, 2021), as matplotlib figures.

* :func:`plot_gridworld_plans`: the critic's value ``V`` over the unit square (resolution 0.01) with, from 8 start
  states, the best imagined plans of the first planning step (dotted) and the executed trajectory (solid);
* :func:`plot_pendulum_values`: ``V`` over (angle, angular velocity) with executed swing-up trajectories;
* :func:`plot_model`: the right one of the two for a model's environment;
* :class:`PlanVisualizationCallback`: draws that figure every ``freq`` steps during training and logs it to
  TensorBoard (``planner/plans``);
* ``sb3-pip visualize MODEL.zip --out fig.png`` (:func:`visualize_main`): the same from a saved model.

The figures are built with :class:`matplotlib.figure.Figure` (no pyplot, no GUI backend). Running the episodes uses
the model's ``eval_planner`` (``deterministic=True``); its warm-start memory and ``last_plan`` are restored afterwards,
so a visualisation during training leaves the agent's state as it was.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import os
from collections.abc import Iterator, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import sparse_envs  # noqa: F401  (registers the environments)
import torch as th
from stable_baselines3.common.callbacks import BaseCallback

from sb3_pip.pip.policies import PIPPolicy

__all__ = [
    "GRID_WORLD_ID",
    "PENDULUM_ID",
    "PlanVisualizationCallback",
    "default_gridworld_starts",
    "env_id_for",
    "load_pip_model",
    "plot_gridworld_plans",
    "plot_model",
    "plot_pendulum_values",
    "visualize_main",
]

GRID_WORLD_ID = "ContinuousGridWorld-v0"
PENDULUM_ID = "SparsePendulum-v0"
#: Observation shape -> the environment it belongs to (grid world: x, y; pendulum: cos, sin, velocity).
_ENV_BY_OBS_SHAPE: dict[tuple[int, ...], str] = {(2,): GRID_WORLD_ID, (3,): PENDULUM_ID}
SUPPORTED_ENVS = (GRID_WORLD_ID, PENDULUM_ID)


# --- helpers ----------------------------------------------------------------------------------------------------------


def _normalize_env_id(env_id: str) -> str:
    """``"sparse_envs:SparsePendulum-v0"`` -> ``"SparsePendulum-v0"``."""
    return env_id.split(":")[-1]


def _check_env_id(env_id: str) -> str:
    name = _normalize_env_id(env_id)
    if name not in SUPPORTED_ENVS:
        raise ValueError(f"No planning visualisation for environment {env_id!r}: supported are {', '.join(SUPPORTED_ENVS)}.")
    return name


def env_id_for(observation_space: gym.spaces.Space, env_id: str | None = None) -> str:
    """
    The environment id to visualise: ``env_id`` when given (checked), else the one whose observation shape matches.

    :raises ValueError: for an unsupported ``env_id`` or an observation shape of neither environment
    """
    if env_id is not None:
        return _check_env_id(env_id)
    shape = tuple(getattr(observation_space, "shape", None) or ())
    if shape not in _ENV_BY_OBS_SHAPE:
        raise ValueError(
            f"Cannot tell the environment from the observation shape {shape}: pass the env id "
            f"(--env {GRID_WORLD_ID} or --env {PENDULUM_ID})."
        )
    return _ENV_BY_OBS_SHAPE[shape]


def _pip_policy(model: Any) -> PIPPolicy:
    policy = getattr(model, "policy", None)
    if not isinstance(policy, PIPPolicy):
        raise ValueError(f"Planning visualisations need a PIP model (a PIPPolicy), got {type(model).__name__}.")
    return policy


def _new_axes(ax: Any, figsize: tuple[float, float]) -> tuple[Any, Any]:
    from matplotlib.figure import Figure

    if ax is not None:
        return ax.figure, ax
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def _critic_values(policy: PIPPolicy, obs: np.ndarray) -> np.ndarray:
    """``V(obs)`` for ``obs`` of shape ``(*batch, obs_dim)`` in one batched critic call, as ``(*batch,)``."""
    with th.no_grad():
        values = policy.critic.values(th.as_tensor(obs, dtype=th.float32, device=policy.device))
    return values.cpu().numpy()


@contextlib.contextmanager
def _preserved_planner_state(policy: PIPPolicy) -> Iterator[None]:
    """
    The policy as it was, on exit: its state dict (what ``save`` keeps: the weights and both planners' warm-start
    memories), its ``last_plan`` / ``last_disagreement`` and its training mode; the episodes a figure runs leave
    the model's next ``predict`` as it would have been.
    """
    state = copy.deepcopy(policy.state_dict())
    last_plan, last_disagreement = policy.last_plan, policy.last_disagreement
    training = policy.training
    try:
        yield
    finally:
        policy.load_state_dict(state)
        policy.last_plan, policy.last_disagreement = last_plan, last_disagreement
        policy.set_training_mode(training)


def _run_episodes(
    model: Any, envs: Sequence[gym.Env], reset_kwargs: Sequence[dict[str, Any]], max_steps: int
) -> tuple[np.ndarray, list[np.ndarray], Any]:
    """
    Run one deterministic episode in each of ``envs`` in lockstep (one batched ``predict`` per step; an env that has
    ended keeps its last observation and is no longer stepped).

    :return: the start observations ``(B, obs_dim)``, each episode's observations ``(T_i + 1, obs_dim)`` and the
        :class:`~sb3_pip.common.planners.base.PlanResult` of the first planning step
    """
    policy = _pip_policy(model)
    resets = [env.reset(**kwargs)[0] for env, kwargs in zip(envs, reset_kwargs, strict=True)]
    obs = np.stack([np.asarray(first, dtype=np.float32) for first in resets])
    starts = obs.copy()
    trajectories: list[list[np.ndarray]] = [[row.copy()] for row in obs]
    active = np.ones(len(envs), dtype=bool)
    episode_start = np.ones(len(envs), dtype=bool)
    first_plan = None
    for _ in range(max_steps):
        if not active.any():
            break
        actions, _ = model.predict(obs, episode_start=episode_start, deterministic=True)
        if first_plan is None:
            first_plan = policy.last_plan
        episode_start[:] = False
        for index in np.flatnonzero(active):
            next_obs, _, terminated, truncated, _ = envs[index].step(actions[index])
            obs[index] = next_obs
            trajectories[index].append(np.asarray(next_obs, dtype=np.float32).copy())
            if terminated or truncated:
                active[index] = False
    return starts, [np.stack(states) for states in trajectories], first_plan


def _best_imagined_states(policy: PIPPolicy, starts: np.ndarray, plan: Any, n_best: int) -> np.ndarray:
    """Predicted states of the ``n_best`` highest-valued plans of ``plan`` from ``starts``, start state prepended:
    ``(B, n_best, N + 1, obs_dim)`` (an ensemble: the members' mean)."""
    n_best = min(n_best, plan.values.shape[1])
    best = plan.values.topk(n_best, dim=1).indices  # (B, n_best)
    plans = th.take_along_dim(plan.plans, best[:, :, None, None], dim=1)  # (B, n_best, N, A)
    obs = th.as_tensor(starts, dtype=th.float32, device=plans.device)
    with th.no_grad():
        states = policy.imagine(obs, plans).states
    if states.dim() == 5:  # ensemble: (K, B, n_best, N, obs_dim)
        states = states.mean(dim=0)
    start = obs[:, None, None, :].expand(-1, n_best, 1, -1)
    return th.cat((start, states), dim=2).cpu().numpy()


def _colours(n: int) -> list[Any]:
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(index % 10) for index in range(n)]


# --- grid world -------------------------------------------------------------------------------------------------------


def default_gridworld_starts() -> list[tuple[float, float]]:
    """The 8 start states of Fig. 2: the 4 corners and the 4 edge midpoints of the unit square."""
    return [(0.0, 0.0), (0.5, 0.0), (1.0, 0.0), (1.0, 0.5), (1.0, 1.0), (0.5, 1.0), (0.0, 1.0), (0.0, 0.5)]


def plot_gridworld_plans(
    model: Any,
    starts: Sequence[Sequence[float]] | None = None,
    n_best: int = 3,
    resolution: float = 0.01,
    ax: Any = None,
    env_id: str = GRID_WORLD_ID,
    max_steps: int = 1000,
) -> Any:
    """
    Fig. 2 of the paper: the critic's value over ``[0, 1]^2`` and, from each start state, the best imagined plans of
    the first planning step (dotted) and the executed trajectory (solid), one colour per start.

    The heat map is ``V`` on a grid of spacing ``resolution`` (0.01: 101 x 101 states, one batched critic call; the
    ``AxesImage`` has ``gid="value"``). From the starts, one deterministic episode each is run in the real environment
    (``model.predict(deterministic=True)``, batched over the starts, until the episode ends); the ``n_best``
    highest-valued plans of the first step's final candidate set (``policy.last_plan``) are unrolled with
    ``policy.imagine`` (an ensemble: the members' mean). Plan lines have ``gid="plan"``, trajectories
    ``gid="trajectory"``; the red start dots are one scatter (``gid="starts"``), the goal square a rectangle
    (``gid="goal"``).

    :param model: a PIP model for ``ContinuousGridWorld-v0``
    :param starts: start positions ``(x, y)`` in ``[0, 1]^2`` (default: :func:`default_gridworld_starts`)
    :param n_best: imagined plans drawn per start
    :param resolution: grid spacing of the value map
    :param ax: axes to draw in (default: a new figure)
    :param env_id: the environment to run the episodes in
    :param max_steps: cap on the episode length (the environment's time limit, 15 steps, ends them first)
    :return: the matplotlib ``Figure``
    """
    from matplotlib.patches import Rectangle
    from sparse_envs.grid_world import GOAL_HIGH, GOAL_LOW

    policy = _pip_policy(model)
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0, got {resolution!r}")
    start_states = default_gridworld_starts() if starts is None else [tuple(map(float, start)) for start in starts]
    if not start_states:
        raise ValueError("starts must hold at least one (x, y) start state")

    n_cells = round(1.0 / resolution) + 1
    axis = np.linspace(0.0, 1.0, n_cells, dtype=np.float32)
    xs, ys = np.meshgrid(axis, axis)  # rows: y, columns: x
    values = _critic_values(policy, np.stack((xs, ys), axis=-1))

    envs = [gym.make(env_id) for _ in start_states]
    try:
        with _preserved_planner_state(policy):
            starts_obs, trajectories, first_plan = _run_episodes(
                model, envs, [{"options": {"state": start}} for start in start_states], max_steps
            )
            imagined = _best_imagined_states(policy, starts_obs, first_plan, n_best) if n_best > 0 else None
    finally:
        for env in envs:
            env.close()

    fig, ax = _new_axes(ax, (6.4, 5.6))
    half = resolution / 2
    image = ax.imshow(
        values, origin="lower", extent=(-half, 1 + half, -half, 1 + half), cmap="viridis", interpolation="nearest"
    )
    image.set_gid("value")
    fig.colorbar(image, ax=ax, label="critic value V(s)")
    ax.add_patch(
        Rectangle(
            (GOAL_LOW, GOAL_LOW),
            GOAL_HIGH - GOAL_LOW,
            GOAL_HIGH - GOAL_LOW,
            fill=False,
            edgecolor="white",
            lw=1.5,
            gid="goal",
        )
    )
    for index, (trajectory, colour) in enumerate(zip(trajectories, _colours(len(trajectories)), strict=True)):
        if imagined is not None:
            for states in imagined[index]:
                ax.plot(states[:, 0], states[:, 1], linestyle=":", color=colour, lw=1.2, gid="plan")
        ax.plot(trajectory[:, 0], trajectory[:, 1], linestyle="-", color=colour, lw=1.8, gid="trajectory")
    ax.scatter(starts_obs[:, 0], starts_obs[:, 1], color="red", s=30, zorder=5, gid="starts")
    margin = 0.02
    ax.set_xlim(-margin, 1 + margin)
    ax.set_ylim(-margin, 1 + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    ax.set_title(f"PIP in {_normalize_env_id(env_id)}\nbest {n_best} imagined plans (dotted), executed (solid)")
    return fig


# --- pendulum ---------------------------------------------------------------------------------------------------------


def _wrap_for_plot(angles: np.ndarray, velocities: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles normalised to ``[-pi, pi)``, with a NaN gap where the trajectory wraps around (no line across)."""
    wrapped = ((angles + np.pi) % (2 * np.pi)) - np.pi
    jumps = np.flatnonzero(np.abs(np.diff(wrapped)) > np.pi) + 1
    return np.insert(wrapped, jumps, np.nan), np.insert(velocities.astype(float), jumps, np.nan)


def plot_pendulum_values(
    model: Any,
    starts: Sequence[Sequence[float]] | None = None,
    n_episodes: int = 4,
    ax: Any = None,
    seed: int = 0,
    grid_size: tuple[int, int] = (181, 161),
    env_id: str = PENDULUM_ID,
    max_steps: int = 1000,
) -> Any:
    """
    The critic's value over (angle, angular velocity) with executed swing-up trajectories.

    The heat map is ``V(cos th, sin th, th_dot)`` for ``th`` in ``[-pi, pi]`` and ``th_dot`` in ``[-8, 8]`` on a
    ``grid_size`` = (angles, velocities) grid, in one batched critic call (``gid="value"``). The trajectories are
    deterministic episodes (``model.predict(deterministic=True)``, batched) in ``gym.make(env_id,
    reset_mode="lower_half")``: lower-half starts at zero velocity (the paper's swing-up evaluation), or the given
    ``(theta, theta_dot)`` states; each is drawn as (angle normalised to ``[-pi, pi)``, velocity), broken where it wraps
    around (``gid="trajectory"``), its start a red dot. The balance region is outlined (``gid="balance"``).

    :param model: a PIP model for ``SparsePendulum-v0``
    :param starts: start states ``(theta, theta_dot)`` (default: ``n_episodes`` lower-half starts)
    :param n_episodes: episodes without ``starts``
    :param ax: axes to draw in (default: a new figure)
    :param seed: seed of the first lower-half start (episode ``i`` resets with ``seed + i``)
    :param grid_size: points of the value map along the angle and the velocity
    :param env_id: the environment to run the episodes in
    :param max_steps: cap on the episode length (the time limit, 100 steps, ends them first)
    :return: the matplotlib ``Figure``
    """
    from matplotlib.patches import Rectangle

    policy = _pip_policy(model)
    if starts is None:
        if n_episodes < 1:
            raise ValueError(f"n_episodes must be >= 1, got {n_episodes!r}")
        reset_kwargs: list[dict[str, Any]] = [{"seed": seed + index} for index in range(n_episodes)]
    else:
        reset_kwargs = [{"options": {"state": tuple(map(float, start))}} for start in starts]
        if not reset_kwargs:
            raise ValueError("starts must hold at least one (theta, theta_dot) start state")

    envs = [gym.make(env_id, reset_mode="lower_half") for _ in reset_kwargs]
    base = envs[0].unwrapped
    max_speed, balance_angle, balance_velocity = base.max_speed, base.balance_angle, base.balance_velocity
    angles = np.linspace(-np.pi, np.pi, grid_size[0], dtype=np.float32)
    velocities = np.linspace(-max_speed, max_speed, grid_size[1], dtype=np.float32)
    theta, theta_dot = np.meshgrid(angles, velocities)  # rows: velocity, columns: angle
    values = _critic_values(policy, np.stack((np.cos(theta), np.sin(theta), theta_dot), axis=-1))

    try:
        with _preserved_planner_state(policy):
            _, trajectories, _ = _run_episodes(model, envs, reset_kwargs, max_steps)
    finally:
        for env in envs:
            env.close()

    fig, ax = _new_axes(ax, (7.0, 5.0))
    image = ax.imshow(
        values,
        origin="lower",
        extent=(-np.pi, np.pi, -max_speed, max_speed),
        aspect="auto",
        cmap="viridis",
        interpolation="nearest",
    )
    image.set_gid("value")
    fig.colorbar(image, ax=ax, label="critic value V(s)")
    ax.add_patch(
        Rectangle(
            (-balance_angle, -balance_velocity),
            2 * balance_angle,
            2 * balance_velocity,
            fill=False,
            edgecolor="white",
            lw=1.5,
            gid="balance",
        )
    )
    for trajectory, colour in zip(trajectories, _colours(len(trajectories)), strict=True):
        angle = np.arctan2(trajectory[:, 1], trajectory[:, 0])
        x, y = _wrap_for_plot(angle, trajectory[:, 2])
        ax.plot(x, y, linestyle="-", color=colour, lw=1.5, gid="trajectory")
        ax.scatter(x[:1], y[:1], color="red", s=30, zorder=5)
    ax.set_xlim(-np.pi, np.pi)
    ax.set_ylim(-max_speed, max_speed)
    ax.set_xlabel("angle theta [rad] (0: upright)")
    ax.set_ylabel("angular velocity [rad/s]")
    ax.set_title(f"PIP in {_normalize_env_id(env_id)}\ncritic value and executed swing-up trajectories")
    return fig


# --- by environment ---------------------------------------------------------------------------------------------------


def plot_model(model: Any, env_id: str | None = None, seed: int = 0, ax: Any = None) -> Any:
    """The figure for ``model``'s environment (``env_id`` or from its observation shape): :func:`plot_gridworld_plans`
    or :func:`plot_pendulum_values`."""
    _pip_policy(model)
    name = env_id_for(model.observation_space, env_id)
    if name == GRID_WORLD_ID:
        return plot_gridworld_plans(model, ax=ax)
    return plot_pendulum_values(model, seed=seed, ax=ax)


def _saved_data(path: str) -> dict[str, Any]:
    from stable_baselines3.common.save_util import load_from_zip_file

    if not os.path.isfile(path):
        raise ValueError(f"{path!r} is not a file: pass the path of a model saved by PIP.save().")
    try:
        data, _, _ = load_from_zip_file(path, load_data=True, device="cpu")
    except Exception as error:  # any unreadable file gets the same message
        raise ValueError(f"{path!r} is not a saved Stable-Baselines3 model ({error}).") from error
    if not data:
        raise ValueError(f"{path!r} holds no model data: is it a model saved by PIP.save()?")
    policy_class = data.get("policy_class")
    if not (isinstance(policy_class, type) and issubclass(policy_class, PIPPolicy)):
        name = getattr(policy_class, "__name__", repr(policy_class))
        raise ValueError(f"{path!r} is not a PIP model (its policy class is {name}): visualize needs a PIP model.")
    return data


def load_pip_model(path: str, env_id: str | None = None, device: str = "cpu") -> tuple[Any, str]:
    """
    Load a PIP model saved by ``PIP.save`` for visualisation, with the environment it is drawn for.

    The env id is ``env_id`` (checked) or found from the saved observation space; ``PIP.load`` gets
    ``env=gym.make(env_id)`` (a ``dynamics_model="perfect"`` model needs it).

    :return: ``(model, env_id)``
    :raises ValueError: for a file that is not a saved PIP model or an environment without a visualisation
    """
    from sb3_pip import PIP

    data = _saved_data(path)
    name = env_id_for(data.get("observation_space"), env_id)
    env = gym.make(name)
    try:
        model = PIP.load(path, env=env, device=device)
    except ValueError as error:
        raise ValueError(f"Could not load {path!r} for {name}: {error}") from error
    return model, name


# --- training callback ------------------------------------------------------------------------------------------------


class PlanVisualizationCallback(BaseCallback):
    """
    Draw the planning figure (:func:`plot_gridworld_plans` or :func:`plot_pendulum_values`) every ``freq`` environment
    steps and log it to TensorBoard as ``planner/plans`` (SB3's ``Figure``, closed after logging; excluded from the
    stdout, log, json and csv outputs), then dump the logger at the current step, as ``EvalCallback`` does.

    The episodes run in fresh environments with ``deterministic=True``; the eval planner's warm-start memory and
    ``last_plan`` are restored afterwards.

    :param eval_env_id: the environment to draw (default: the training env's id, or the one its observation shape
        belongs to)
    :param freq: environment steps between figures (``<= 0``: never)
    :param key: the logger key
    :param seed: seed of the pendulum's lower-half starts
    :param plot_kwargs: further keyword arguments of the plot function (e.g. ``n_best``, ``n_episodes``, ``starts``)
    :param verbose: 1 prints a line per figure
    """

    def __init__(
        self,
        eval_env_id: str | None = None,
        freq: int = 10_000,
        key: str = "planner/plans",
        seed: int = 0,
        plot_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.eval_env_id = None if eval_env_id is None else _check_env_id(eval_env_id)
        self.freq = int(freq)
        self.key = key
        self.seed = seed
        self.plot_kwargs = dict(plot_kwargs or {})
        self.n_figures = 0
        self._last_logged = 0

    def _init_callback(self) -> None:
        _pip_policy(self.model)
        if self.eval_env_id is None:
            self.eval_env_id = self._training_env_id()
        self._last_logged = self.num_timesteps

    def _training_env_id(self) -> str:
        with contextlib.suppress(Exception):
            spec = self.training_env.get_attr("spec", [0])[0]
            if spec is not None and _normalize_env_id(spec.id) in SUPPORTED_ENVS:
                return _normalize_env_id(spec.id)
        return env_id_for(self.model.observation_space)

    def draw(self) -> Any:
        """The figure for the current model."""
        assert self.eval_env_id is not None
        kwargs = copy.copy(self.plot_kwargs)
        if self.eval_env_id == GRID_WORLD_ID:
            return plot_gridworld_plans(self.model, **kwargs)
        kwargs.setdefault("seed", self.seed)
        return plot_pendulum_values(self.model, **kwargs)

    def _on_step(self) -> bool:
        if self.freq > 0 and self.num_timesteps - self._last_logged >= self.freq:
            from stable_baselines3.common.logger import Figure as LoggedFigure

            self._last_logged = self.num_timesteps
            fig = self.draw()
            self.logger.record(self.key, LoggedFigure(fig, close=True), exclude=("stdout", "log", "json", "csv"))
            self.logger.dump(self.num_timesteps)
            self.n_figures += 1
            if self.verbose >= 1:
                print(f"PlanVisualizationCallback: logged {self.key} at step {self.num_timesteps}")
        return True


# --- command line -----------------------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="sb3-pip visualize",
        description=(
            "Draw Fig. 2 of the PIP paper for a saved PIP model: on ContinuousGridWorld-v0 the critic's value with the "
            "best imagined plans (dotted) and executed trajectories (solid) from 8 starts; on SparsePendulum-v0 the "
            "critic's value over (angle, velocity) with swing-up trajectories."
        ),
    )
    parser.add_argument("model_path", metavar="MODEL_PATH", help="a model saved by PIP.save() (e.g. logs/pip/.../X.zip)")
    parser.add_argument("--env", default=None, help=f"environment id ({' or '.join(SUPPORTED_ENVS)}; default: from the model)")
    parser.add_argument("--out", default=None, help="PNG file to write (default: MODEL_PATH with the suffix -plans.png)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the pendulum's lower-half starts (default: 0)")
    parser.add_argument("--dpi", type=int, default=150, help="resolution of the PNG (default: 150)")
    return parser


def visualize_main(args: Sequence[str]) -> str:
    """``sb3-pip visualize MODEL_PATH [--env ENV_ID] [--out FIG.png] [--seed N]``: write the figure; its path.

    Errors (not a PIP model, an unknown environment) exit through ``argparse`` (status 2) with the message."""
    parser = _parser()
    options = parser.parse_args(list(args))
    try:
        if options.env is not None:
            _check_env_id(options.env)
        model, env_id = load_pip_model(options.model_path, options.env)
    except ValueError as error:
        parser.error(str(error))
    out = options.out or f"{os.path.splitext(options.model_path)[0]}-plans.png"
    fig = plot_model(model, env_id, seed=options.seed)
    directory = os.path.dirname(os.path.abspath(out))
    os.makedirs(directory, exist_ok=True)
    fig.savefig(out, dpi=options.dpi)
    print(f"Wrote {out}")
    return out
