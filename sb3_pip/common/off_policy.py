"""What the off-policy algorithms of sb3-pip (PIP, CACLA) share: their base class and its set-up steps."""

from __future__ import annotations

import inspect
import io
import json
import numbers
import os
import pathlib
import pickle
import warnings
import zipfile
from collections.abc import Iterable
from typing import Any, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import (
    GymEnv,
    MaybeCallback,
    RolloutReturn,
    Schedule,
    TrainFreq,
    TrainFrequencyUnit,
)
from stable_baselines3.common.utils import polyak_update, should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv
from torch import nn

from sb3_pip.common.checks import (
    check_bool,
    check_device,
    check_int_arg,
    check_keywords,
    check_kwargs,
    check_learning_rate,
    check_real,
)
from sb3_pip.common.features import NormalizedFeaturesExtractor, RBFFeaturesExtractor, update_normalizers
from sb3_pip.common.flatten import flatten_dict_observations
from sb3_pip.common.images import refuse_images
from sb3_pip.common.threads import torch_threads, with_torch_threads
from sb3_pip.common.timing import PhaseClock
from sb3_pip.utils.files import is_path, write_atomically

SelfValueCriticAlgorithm = TypeVar("SelfValueCriticAlgorithm", bound="ValueCriticAlgorithm")

#: environment steps of ``learn()`` without an argument: 100 pendulum episodes
DEFAULT_TOTAL_TIMESTEPS = 10_000


def env_attr(env: VecEnv | None, name: str, default: Any = None) -> Any:
    """
    Attribute ``name`` of the first env of a VecEnv (through its wrappers), or ``default`` when the envs lack it.

    Asks ``has_attr`` first: ``get_attr`` of a missing attribute ends the worker of a ``SubprocVecEnv``.
    """
    if env is None or not env.has_attr(name):
        return default
    return env.get_attr(name, indices=[0])[0]


def split_policy_and_env(
    algo_name: str, policy: Any, env: Any, policy_aliases: dict[str, Any], init_setup_model: bool
) -> tuple[Any, Any]:
    """
    Accept the short form ``ALGO("SparsePendulum-v0")`` beside SB3's ``ALGO("MlpPolicy", env)``: an environment id given
    as the policy, with no ``env``, is the environment (and the policy is ``"MlpPolicy"``). Imports ``sparse_envs``
    when the environment is an id, so the sparse environments are registered.

    :param algo_name: the algorithm's name, for the error message
    :param policy: the ``policy`` argument
    :param env: the ``env`` argument
    :param policy_aliases: the algorithm's policy aliases
    :param init_setup_model: ``False`` while SB3's ``load()`` rebuilds the model (no environment needed then)
    :return: ``(policy, env)``
    """
    if env is None and isinstance(policy, str) and policy not in policy_aliases and init_setup_model:
        env, policy = policy, "MlpPolicy"
    if env is None and init_setup_model:
        raise ValueError(
            f"{algo_name} needs an environment: {algo_name}('SparsePendulum-v0') or {algo_name}('MlpPolicy', env)."
        )
    if isinstance(env, str):
        import sparse_envs  # noqa: F401  (registers SparsePendulum-v0 and ContinuousGridWorld-v0)
    return policy, env


#: ``features_extractor_kwargs`` keys that ask for the RBF grid
RBF_KEYS = ("n_centers", "low", "high", "max_features")


def default_features_kwargs(
    policy_kwargs: dict[str, Any], env: VecEnv | None, default_class: type = NormalizedFeaturesExtractor
) -> dict[str, Any]:
    """
    The critic's features, where ``policy_kwargs`` does not name a ``features_extractor_class``:

    - the paper's RBF grid when the user asks for it (``features_extractor_kwargs`` with ``n_centers``, ``low``,
      ``high`` or ``max_features``) or the environment declares one (its ``rbf_n_centers`` attribute: the paper's sizes
      for the sparse environments, which then fill in ``n_centers``);
    - otherwise ``default_class``: standardised observations
      (:class:`~sb3_pip.common.features.NormalizedFeaturesExtractor`), which suit any 1-D ``Box``, bounded or not.

    With ``features_extractor_class=RBFFeaturesExtractor`` and no ``n_centers``, the environment's ``rbf_n_centers`` is
    filled in too.

    :param policy_kwargs: the algorithm's ``policy_kwargs`` (not modified: the user's dict may serve other models)
    :param env: the (vectorized) environment, or ``None``
    :param default_class: the features where nothing asks for the RBF grid
    :return: a copy of ``policy_kwargs`` naming its ``features_extractor_class`` (and the RBF grid's ``n_centers``)
    """
    features_kwargs = dict(policy_kwargs.get("features_extractor_kwargs") or {})
    features_class = policy_kwargs.get("features_extractor_class")
    n_centers = None if "n_centers" in features_kwargs else env_attr(env, "rbf_n_centers")
    if features_class is None:
        wants_rbf = n_centers is not None or any(key in features_kwargs for key in RBF_KEYS)
        features_class = RBFFeaturesExtractor if wants_rbf else default_class
    if features_class is RBFFeaturesExtractor and n_centers is not None:
        features_kwargs["n_centers"] = tuple(n_centers)
    return {**policy_kwargs, "features_extractor_class": features_class, "features_extractor_kwargs": features_kwargs}


def convert_episode_train_freq(model: OffPolicyAlgorithm) -> None:
    """
    Make an episode-based ``train_freq`` work with several envs (call it after SB3's ``_convert_train_freq``).

    SB3 trains per episode only with one env: with several, ``(k, "episode")`` becomes ``k * T`` steps (``T`` the time
    limit, so each env finishes ``k`` episodes in between) and ``gradient_steps`` is multiplied by ``n_envs`` (as many
    updates per episode as with one env).

    :param model: the algorithm, whose ``train_freq`` is already a ``TrainFreq``
    """
    if model.n_envs == 1 or model.train_freq.unit != TrainFrequencyUnit.EPISODE:
        return
    max_steps = getattr(env_attr(model.env, "spec"), "max_episode_steps", None)
    if not max_steps:
        raise ValueError(
            f"train_freq={tuple(model.train_freq)} counts episodes, which SB3 supports with one env only, and the "
            f"{model.n_envs} envs have no time limit to convert it: give train_freq in steps, e.g. train_freq=100."
        )
    model.train_freq = TrainFreq(model.train_freq.frequency * max_steps, TrainFrequencyUnit.STEP)
    if model.gradient_steps > 0:
        model.gradient_steps *= model.n_envs


def saved_policy_module(path: str | os.PathLike | io.BufferedIOBase) -> str | None:
    """
    The module of the policy class an SB3 model zip was saved with (``"stable_baselines3.sac.policies"``), read from
    the zip's JSON ``data`` without unpickling anything; ``None`` where it cannot be told (not a zip, no such entry).

    :param path: the file (SB3's rule: the path, else the path with ``".zip"``) or a seekable file-like object
    """
    try:
        if is_path(path):
            file = pathlib.Path(path)  # type: ignore[arg-type]
            if not file.is_file() and pathlib.Path(f"{file}.zip").is_file():
                file = pathlib.Path(f"{file}.zip")
            with zipfile.ZipFile(file) as archive:
                data = json.loads(archive.read("data"))
        else:
            position = path.tell()  # type: ignore[union-attr]
            try:
                with zipfile.ZipFile(path) as archive:  # type: ignore[arg-type]
                    data = json.loads(archive.read("data"))
            finally:
                path.seek(position)  # type: ignore[union-attr]
        module = data["policy_class"]["__module__"]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile, AttributeError):
        return None
    return module if isinstance(module, str) else None


def check_train_freq(train_freq: Any) -> None:
    """``train_freq``: an int >= 1 (steps) or ``(n, "step" | "episode")`` with ``n >= 1`` (a ``ValueError`` otherwise)."""
    if isinstance(train_freq, (tuple, list)) and len(train_freq) == 2:
        frequency, unit = train_freq
        unit = getattr(unit, "value", unit)  # a TrainFrequencyUnit, once converted
        if (
            isinstance(frequency, numbers.Integral)
            and not isinstance(frequency, bool)
            and frequency >= 1
            and unit in ("step", "episode")
        ):
            return
    elif isinstance(train_freq, numbers.Integral) and not isinstance(train_freq, bool) and train_freq >= 1:
        return
    raise ValueError(
        f'train_freq must be an int >= 1 (steps) or (n, "step" | "episode") with an int n >= 1, got {train_freq!r}: '
        'e.g. train_freq=(1, "episode") or train_freq=100.'
    )


class _NoStore:
    """A replay buffer that stores nothing: SB3's ``_store_transition`` bookkeeping for a transition left out."""

    def add(self, *args: Any, **kwargs: Any) -> None:
        pass


_NO_STORE = _NoStore()


class _BudgetSpent(Exception):
    """Raised by ``_sample_action`` when ``learn()``'s budget is collected inside a rollout; ends the rollout."""


class ValueCriticAlgorithm(OffPolicyAlgorithm):
    """
    Base of PIP and CACLA: an SB3 off-policy algorithm whose critic is a state-value network ``V(s)`` learned by TD(0)
    from a replay buffer, bootstrapping from a target copy or, with ``tau=1`` and ``target_update_interval=1``, from
    itself. It takes an environment id in place of the policy (:func:`split_policy_and_env`), needs 1-D ``Box``
    spaces, and converts an episode-based ``train_freq`` for several envs (:func:`convert_episode_train_freq`).
    Subclasses build their networks in ``_setup_model``.

    :param policy: the policy class or its alias; an environment id given here with no ``env`` is the environment
    :param env: the environment (or its registered id)
    :param learning_rate: critic learning rate (a constant or a schedule of the remaining progress)
    :param buffer_size: replay buffer size
    :param learning_starts: uniformly random actions for this many steps
    :param batch_size: minibatch size of the updates
    :param tau: soft-update coefficient of the critic's target network, in ``(0, 1]``
    :param gamma: discount factor
    :param train_freq: update every ``train_freq`` steps, or ``(n, "episode")``
    :param gradient_steps: gradient steps per update (``-1``: as many as environment steps collected)
    :param target_update_interval: update the critic's target network every this many gradient steps, >= 1
    :param action_noise: exploration noise added to the policy's actions (``None``: none)
    :param replay_buffer_class: replay buffer class (``None``: SB3's ``ReplayBuffer``)
    :param replay_buffer_kwargs: its keyword arguments
    :param optimize_memory_usage: SB3's memory-efficient replay buffer
    :param n_steps: n-step returns for the critic (1: TD(0))
    :param policy_kwargs: keyword arguments of the policy
    :param stats_window_size: window of the rollout statistics
    :param tensorboard_log: TensorBoard log folder (runs are named after the algorithm, e.g. ``PIP_<n>``)
    :param verbose: 0 none, 1 info, 2 debug
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: ``False`` while SB3's ``load()`` rebuilds the model (no environment needed)
    :param skip_non_finite: what a NaN or infinite observation, reward or action does as it enters the replay buffer:
        ``False`` raises a ``ValueError`` naming it, the env and the step; ``True`` leaves that step's transitions out
        (of every env: the buffer stores them together), warns and counts them (``rollout/non_finite_skipped``)
    :param torch_threads: torch threads while ``learn()`` and ``predict()`` run (torch's own setting is given back when
        they return); ``None`` leaves torch's setting alone
    """

    #: the arguments this class keeps for itself, not SB3's ``OffPolicyAlgorithm``
    _OWN_ARGUMENTS = ("target_update_interval", "_init_setup_model", "skip_non_finite", "torch_threads")

    def __init__(
        self,
        policy: Any,
        env: GymEnv | str | None,
        learning_rate: float | Schedule,
        buffer_size: int,
        learning_starts: int,
        batch_size: int,
        tau: float,
        gamma: float,
        train_freq: int | tuple[int, str],
        gradient_steps: int,
        target_update_interval: int,
        action_noise: ActionNoise | None,
        replay_buffer_class: type[ReplayBuffer] | None,
        replay_buffer_kwargs: dict[str, Any] | None,
        optimize_memory_usage: bool,
        n_steps: int,
        policy_kwargs: dict[str, Any] | None,
        stats_window_size: int,
        tensorboard_log: str | None,
        verbose: int,
        seed: int | None,
        device: th.device | str,
        _init_setup_model: bool,
        skip_non_finite: bool = False,
        torch_threads: int | None = 1,
    ) -> None:
        policy, env = split_policy_and_env(type(self).__name__, policy, env, self.policy_aliases, _init_setup_model)
        env = refuse_images(type(self).__name__, policy, env, verbose)  # the shape as given, before SB3's transpose
        check_int_arg(stats_window_size, "stats_window_size", 1, ": the episodes the rollout statistics average over")
        check_device(device, allow_auto=True)
        try:
            super().__init__(
                **self._base_arguments(locals(), exclude=self._OWN_ARGUMENTS),  # all but ours to SB3's, by name
                sde_support=False,
                support_multi_env=True,
                supported_action_spaces=None,  # checked in _check_critic_arguments, with a ValueError
            )
        except AssertionError as error:  # SB3 asserts finite action bounds; say which and what to do
            space = getattr(self, "action_space", None)
            if isinstance(space, spaces.Box) and not (np.isfinite(space.low).all() and np.isfinite(space.high).all()):
                raise ValueError(
                    f"{type(self).__name__} needs finite action bounds, got {space}: declare the range of actions "
                    "the environment accepts as its action_space's low and high (actions are searched and scaled "
                    "within them)."
                ) from error
            raise
        self.target_update_interval = target_update_interval
        # steps and episodes collected in the current rollout, counted as SB3's collect_rollouts counts them
        self._rollout_collected = (0, 0)
        # saved as False; a file written before the default features became standardised observations lacks it, so
        # SB3's load() (which builds the model with _init_setup_model=False, then sets the saved attributes) keeps True
        self._legacy_rbf_default = not _init_setup_model
        self.skip_non_finite = skip_non_finite
        self.torch_threads = torch_threads
        #: seconds of ``learn()`` per phase (``time/<phase>_s`` in the logs), from zero at each ``reset_num_timesteps``
        self.phase_clock = PhaseClock()
        #: environment transitions left out of the replay buffer for a non-finite value (``skip_non_finite=True``)
        self.non_finite_skipped = 0

    @staticmethod
    def _base_arguments(arguments: dict[str, Any], exclude: Iterable[str] = (), **overrides: Any) -> dict[str, Any]:
        """
        The arguments of this base class taken by name from the ``locals()`` of a constructor that names them alike,
        so that none is listed twice: PIP and CACLA forward them with
        ``super().__init__(**self._base_arguments(locals()))``, and this class forwards all but
        :attr:`_OWN_ARGUMENTS` to SB3's ``OffPolicyAlgorithm`` (which refuses a name it does not take).

        :param arguments: the ``locals()`` of the constructor, holding its arguments as it passes them on
        :param exclude: names left out
        :param overrides: arguments passed on with another value
        :return: keyword arguments
        """
        names = list(inspect.signature(ValueCriticAlgorithm.__init__).parameters)[1:]  # all but self
        return {**{name: arguments[name] for name in names if name not in exclude}, **overrides}

    def _check_critic_arguments(self) -> None:
        """The spaces (1-D ``Box``, as the default policy's ``check_spaces`` says) and every argument of this base
        class (type and range), each with a ``ValueError`` naming it on failure."""
        self.policy_aliases["MlpPolicy"].check_spaces(self.observation_space, self.action_space)  # type: ignore[attr-defined]
        check_learning_rate(self.learning_rate, "learning_rate")
        check_int_arg(self.buffer_size, "buffer_size", 1, ": the replay buffer's size in transitions, e.g. 1_000_000")
        check_int_arg(self.learning_starts, "learning_starts", 0, ": random steps before the policy acts")
        check_int_arg(self.batch_size, "batch_size", 1, ": the minibatch size of the updates, e.g. 256")
        if not isinstance(self.tau, numbers.Real) or not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}.")
        check_real(self.gamma, "gamma", 0.0, 1.0, hint=": the discount factor, e.g. 0.95")
        check_train_freq(self.train_freq)
        check_int_arg(self.gradient_steps, "gradient_steps", -1, ": -1 takes as many as environment steps collected")
        if not isinstance(self.target_update_interval, numbers.Integral) or self.target_update_interval < 1:
            raise ValueError(f"target_update_interval must be an int >= 1, got {self.target_update_interval}.")
        check_int_arg(self.n_steps, "n_steps", 1, ": 1 is TD(0)")
        check_bool(self.optimize_memory_usage, "optimize_memory_usage")
        check_bool(self.skip_non_finite, "skip_non_finite")
        hint = ": 1 is fastest for small networks on a CPU; None leaves torch's setting alone"
        check_int_arg(self.torch_threads, "torch_threads", 1, hint, allow_none=True)
        check_kwargs(self.replay_buffer_kwargs, "replay_buffer_kwargs")
        policy_kwargs = check_kwargs(self.policy_kwargs, "policy_kwargs")
        check_keywords(self.policy_class, policy_kwargs, "policy_kwargs", ("observation_space", "action_space", "lr_schedule"))
        check_kwargs(policy_kwargs.get("features_extractor_kwargs"), "features_extractor_kwargs")
        check_int_arg(self.seed, "seed", allow_none=True)
        check_int_arg(self.verbose, "verbose", 0, ": 0 none, 1 info, 2 debug")

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, then ``Dict`` observations of ``Box`` entries flattened into one vector
        (:class:`~sb3_pip.common.flatten.VecFlattenObservation`): the critic, model and planner work on 1-D Boxes."""
        return flatten_dict_observations(OffPolicyAlgorithm._wrap_env(env, verbose, monitor_wrapper))

    def _default_features_kwargs(self) -> None:
        """The RBF grid where asked or declared by the environment, else standardised observations
        (:func:`default_features_kwargs`). Models saved before standardised observations existed had the RBF grid as
        their default, and load with it."""
        default = RBFFeaturesExtractor if self._legacy_rbf_default else NormalizedFeaturesExtractor
        self.policy_kwargs = default_features_kwargs(self.policy_kwargs, self.env, default)
        self._legacy_rbf_default = False

    def _convert_train_freq(self) -> None:
        """SB3 trains per episode only with one env: see :func:`convert_episode_train_freq`."""
        super()._convert_train_freq()
        convert_episode_train_freq(self)

    def collect_rollouts(self, env: VecEnv, callback: BaseCallback, *args: Any, **kwargs: Any) -> RolloutReturn:
        """SB3's rollout; with an episode-based ``train_freq`` it also ends once ``learn()``'s ``total_timesteps`` are
        collected, where SB3 would go on to the end of the episode (forever in an environment whose episodes never
        end): the steps collected are trained on as a rollout of their own and ``learn()`` returns at its budget. A
        ``train_freq`` in steps keeps SB3's rule (the last rollout is collected whole)."""
        self._rollout_collected = (0, 0)
        try:
            return super().collect_rollouts(env, callback, *args, **kwargs)
        except _BudgetSpent:
            callback.on_rollout_end()
            steps, episodes = self._rollout_collected
            return RolloutReturn(steps * env.num_envs, episodes, continue_training=True)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        if self._budget_ends_rollouts() and self._rollout_collected[0] > 0 and self.num_timesteps >= self._total_timesteps:
            raise _BudgetSpent  # before acting: the last step is stored, nothing is half done (see collect_rollouts)
        last_obs = self._last_obs
        stuck = None
        if self.skip_non_finite and isinstance(last_obs, np.ndarray) and self.num_timesteps >= learning_starts:
            stuck = ~np.isfinite(last_obs.reshape(len(last_obs), -1).astype(np.float64)).all(axis=1)
        if stuck is None or not stuck.any():
            return super()._sample_action(learning_starts, action_noise, n_envs)
        # An env whose last observation was non-finite (its step was left out) acts at random: the policy refuses
        # to act on it, and the transition it starts is left out of the buffer as well.
        self._last_obs = np.where(stuck.reshape(-1, *[1] * (last_obs.ndim - 1)), 0.0, last_obs).astype(last_obs.dtype)
        try:
            actions, buffer_actions = super()._sample_action(learning_starts, action_noise, n_envs)
        finally:
            self._last_obs = last_obs
        random_actions = np.stack([self.action_space.sample() for _ in range(int(stuck.sum()))])
        actions[stuck] = random_actions
        buffer_actions[stuck] = self.policy.scale_action(random_actions)
        return actions, buffer_actions

    def _store_transition(
        self,
        replay_buffer: ReplayBuffer,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        if np.any(dones):
            self._on_episodes_end(np.asarray(dones, dtype=bool))
        steps, episodes = self._rollout_collected
        self._rollout_collected = (steps + 1, episodes + int(np.sum(dones)))
        problem = self._non_finite_transition(buffer_action, new_obs, reward, dones, infos)
        if problem is not None:
            self._skip_non_finite(problem, len(dones))
            # SB3's bookkeeping (the next step starts from new_obs), with nothing stored
            super()._store_transition(_NO_STORE, buffer_action, new_obs, reward, dones, infos)  # type: ignore[arg-type]
            return
        # standardised observations learn their statistics from every observation collected
        update_normalizers(self.policy, new_obs)  # type: ignore[arg-type]
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    def _on_episodes_end(self, dones: np.ndarray) -> None:
        """Called by :meth:`_store_transition` before anything else when an episode of some env has just ended.

        :param dones: ``(n_envs,)`` booleans, the envs whose episode ended
        """

    def _non_finite_transition(
        self,
        buffer_action: np.ndarray,
        new_obs: np.ndarray | dict[str, np.ndarray],
        reward: np.ndarray,
        dones: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> str | None:
        """What of this step's transitions is NaN or infinite (the first such value found, its env and step), or
        ``None``: the observation it starts from, the next one (a finished episode's terminal observation), the
        action and the reward, as they are stored (before a ``VecNormalize``) and as the policy sees them."""
        normalize = self._vec_normalize_env
        candidates: list[tuple[str, Any]] = [
            ("observation", self._last_original_obs if normalize is not None else self._last_obs),
            ("next observation", new_obs),
            ("action", buffer_action),
            ("reward", reward),
        ]
        if normalize is not None:
            candidates += [("next observation", normalize.get_original_obs()), ("reward", normalize.get_original_reward())]
        for env_index, done in enumerate(dones):
            terminal = infos[env_index].get("terminal_observation") if done else None
            if terminal is not None:
                candidates.append((f"terminal observation of env {env_index}", terminal))
        for name, value in candidates:
            for key, array in value.items() if isinstance(value, dict) else [(None, value)]:
                array = np.asarray(array)
                if array.dtype.kind not in "fc" or np.all(np.isfinite(array)):
                    continue
                label = name if key is None else f"{name} entry {key!r}"
                if name.startswith("terminal"):
                    return f"a non-finite {label} ({array.ravel()[~np.isfinite(array.ravel())][0]})"
                rows = array.reshape(len(dones), -1) if array.size % len(dones) == 0 else array.reshape(1, -1)
                env_index = int(np.flatnonzero(~np.isfinite(rows).all(axis=1))[0])
                bad = rows[env_index][~np.isfinite(rows[env_index])][0]
                return f"a non-finite {label} ({bad}) from env {env_index}"
        return None

    def _skip_non_finite(self, problem: str, n_envs: int) -> None:
        """Raise a ``ValueError`` for ``problem`` or, with ``skip_non_finite``, count the step's transitions as
        skipped (a warning on the 1st, 10th, 100th ... one)."""
        where = f"{problem} at step {self.num_timesteps}"
        if not self.skip_non_finite:
            raise ValueError(
                f"{type(self).__name__} got {where}: one such value in the replay buffer turns every weight of the "
                "critic (and the dynamics model) into NaN. Fix the environment (or wrap it, e.g. "
                "gymnasium.wrappers.TransformReward to clip rewards), or pass skip_non_finite=True to leave such "
                "transitions out."
            )
        before = self.non_finite_skipped
        self.non_finite_skipped += n_envs
        if any(before < 10**k <= self.non_finite_skipped for k in range(20)):
            warnings.warn(
                f"{type(self).__name__} left {self.non_finite_skipped} transition(s) with non-finite values out of the "
                f"replay buffer (skip_non_finite=True), the latest {where}; rollout/non_finite_skipped counts them.",
                RuntimeWarning,
                stacklevel=4,
            )

    def dump_logs(self) -> None:
        if self.skip_non_finite:
            self.logger.record("rollout/non_finite_skipped", self.non_finite_skipped)
        super().dump_logs()

    def _budget_ends_rollouts(self) -> bool:
        """Whether a rollout ends at ``learn()``'s budget: with an episode-based ``train_freq`` (see
        :meth:`collect_rollouts`)."""
        return self.train_freq.unit == TrainFrequencyUnit.EPISODE

    def _another_step_follows(self) -> bool:
        """After an environment step of ``learn()`` (e.g. in ``_on_step``): whether another one follows, in this rollout
        or in the next (a rollout in steps goes on until ``train_freq`` is collected, past ``total_timesteps`` if need
        be; one in episodes ends at ``total_timesteps``, see :meth:`collect_rollouts`)."""
        if self.num_timesteps < self._total_timesteps:
            return True
        return not self._budget_ends_rollouts() and should_collect_more_steps(self.train_freq, *self._rollout_collected)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_rollout_collected", "phase_clock"]

    # --- files ----------------------------------------------------------------------------------------------------

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfValueCriticAlgorithm],
        path: str | os.PathLike | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfValueCriticAlgorithm:
        """SB3's ``load``, after a look at the zip's ``data`` (JSON, nothing unpickled): a file saved by another
        algorithm (SAC, TD3, CACLA into ``PIP.load`` ...) raises a ``ValueError`` saying which one it is."""
        module = saved_policy_module(path)
        own = cls.policy_aliases["MlpPolicy"].__module__
        if module is not None and module != own and module.split(".")[0] in ("stable_baselines3", "sb3_contrib", "sb3_pip"):
            part = module.split(".")[1] if "." in module else ""
            algorithm = "A2C or PPO" if part == "common" else part.upper()
            name = os.fspath(path) if is_path(path) else "The file"
            raise ValueError(
                f"{name!r} holds a model of another algorithm ({algorithm}: its policy class comes from {module}), not a "
                f"{cls.__name__} model: load it with that algorithm's load()."
            )
        return super().load(path, env, device, custom_objects, print_system_info, force_reset, **kwargs)

    def save(
        self,
        path: str | os.PathLike | io.BufferedIOBase,
        exclude: Iterable[str] | None = None,
        include: Iterable[str] | None = None,
    ) -> None:
        """SB3's ``save`` (``".zip"`` added to a name without a suffix, a file-like object written as it is), written
        whole or not at all: through a temporary file renamed over ``path``
        (:func:`~sb3_pip.utils.files.write_atomically`), so a kill during the save leaves the previous file."""
        base_save = super().save
        write_atomically(path, lambda target: base_save(target, exclude, include), suffix="zip", what="the model")

    def save_replay_buffer(self, path: str | os.PathLike | io.BufferedIOBase) -> None:
        """SB3's ``save_replay_buffer`` (``".pkl"`` added to a name without a suffix), written whole or not at all,
        as :meth:`save`."""
        base_save = super().save_replay_buffer
        write_atomically(path, base_save, suffix="pkl", what="the replay buffer")

    def load_replay_buffer(self, path: str | os.PathLike | io.BufferedIOBase, truncate_last_traj: bool = True) -> None:
        """SB3's ``load_replay_buffer``; a file that is truncated, not a pickle or holds no replay buffer raises a
        ``ValueError`` naming it (and the model keeps the buffer it had)."""
        previous = self.replay_buffer
        name = os.fspath(path) if is_path(path) else repr(path)
        try:
            super().load_replay_buffer(path, truncate_last_traj)  # type: ignore[arg-type]
        except (EOFError, pickle.UnpicklingError) as error:
            self.replay_buffer = previous
            raise ValueError(
                f"Cannot load the replay buffer {name}: the file is truncated or not a pickle ({type(error).__name__}: "
                f"{error}). A process killed while writing it leaves such a file: load a complete copy (e.g. the "
                "replay buffer of a checkpoint) or go on without it."
            ) from error
        except AssertionError as error:
            if isinstance(self.replay_buffer, ReplayBuffer):
                raise
            found = type(self.replay_buffer).__name__
            self.replay_buffer = previous
            raise ValueError(
                f"{name} holds a {found}, not a replay buffer: pass a file written by save_replay_buffer()."
            ) from error

    @property
    def _uses_target_network(self) -> bool:
        """Whether the critic bootstraps from a target copy (``tau < 1`` or ``target_update_interval > 1``)."""
        return self.tau < 1.0 or self.target_update_interval > 1

    def _bootstrap_critic(self, critic: nn.Module, critic_target: nn.Module) -> nn.Module:
        """The network of the TD(0) targets: the target copy, or the critic itself when there is none."""
        return critic_target if self._uses_target_network else critic

    def _update_target_network(self, critic: nn.Module, critic_target: nn.Module) -> None:
        """Polyak update of the target copy every ``target_update_interval`` gradient steps (when there is one)."""
        if self._uses_target_network and self._n_updates % self.target_update_interval == 0:
            polyak_update(critic.parameters(), critic_target.parameters(), self.tau)

    def learn(
        self: SelfValueCriticAlgorithm,
        total_timesteps: int = DEFAULT_TOTAL_TIMESTEPS,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str | None = None,
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfValueCriticAlgorithm:
        """Train for ``total_timesteps`` environment steps (default 10,000: 100 pendulum episodes); TensorBoard runs are
        named ``tb_log_name`` (default: the algorithm's name). It runs with ``torch_threads`` torch threads, callbacks
        included, and gives torch's setting back when it returns."""
        if reset_num_timesteps:
            self.phase_clock.reset()
        with torch_threads(self.torch_threads):  # not the decorator: learn() keeps its own defaults for SB3's tools
            return super().learn(
                total_timesteps=total_timesteps,
                callback=callback,
                log_interval=log_interval,
                tb_log_name=type(self).__name__ if tb_log_name is None else tb_log_name,
                reset_num_timesteps=reset_num_timesteps,
                progress_bar=progress_bar,
            )

    #: SB3's ``predict``, run with ``torch_threads`` torch threads (torch's setting is given back after)
    predict = with_torch_threads(OffPolicyAlgorithm.predict)
