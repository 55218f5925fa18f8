"""The arguments of PIP and CACLA's shared base class: the short form ``ALGO("SparsePendulum-v0")``, their checks, and
an episode-based ``train_freq`` with several envs."""

from __future__ import annotations

import numbers
from typing import TYPE_CHECKING, Any

from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

from sb3_pip.common.checks import (
    check_bool,
    check_int_arg,
    check_keywords,
    check_kwargs,
    check_learning_rate,
    check_real,
)
from sb3_pip.common.env_defaults import env_attr

if TYPE_CHECKING:
    from sb3_pip.common.off_policy import ValueCriticAlgorithm

__all__ = ["check_critic_arguments", "check_train_freq", "convert_episode_train_freq", "split_policy_and_env"]


def split_policy_and_env(
    algo_name: str, policy: Any, env: Any, policy_aliases: dict[str, Any], init_setup_model: bool
) -> tuple[Any, Any]:
    """
    Accept the short form ``ALGO("SparsePendulum-v0")`` beside SB3's ``ALGO("MlpPolicy", env)``: an environment id given
    as the policy, with no ``env``, is the environment (and the policy is ``"MlpPolicy"``). The sparse environments are
    registered when ``sb3_pip`` is imported.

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
    return policy, env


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


def check_critic_arguments(model: ValueCriticAlgorithm) -> None:
    """The spaces of ``model`` (1-D ``Box``, as its default policy's ``check_spaces`` says) and every argument of its
    base class (type and range), each with a ``ValueError`` naming it on failure."""
    model.policy_aliases["MlpPolicy"].check_spaces(model.observation_space, model.action_space)  # type: ignore[attr-defined]
    check_learning_rate(model.learning_rate, "learning_rate")
    check_int_arg(model.buffer_size, "buffer_size", 1, ": the replay buffer's size in transitions, e.g. 1_000_000")
    check_int_arg(model.learning_starts, "learning_starts", 0, ": random steps before the policy acts")
    check_int_arg(model.batch_size, "batch_size", 1, ": the minibatch size of the updates, e.g. 256")
    if not isinstance(model.tau, numbers.Real) or not 0.0 < model.tau <= 1.0:
        raise ValueError(f"tau must be in (0, 1], got {model.tau}.")
    check_real(model.gamma, "gamma", 0.0, 1.0, hint=": the discount factor, e.g. 0.95")
    check_train_freq(model.train_freq)
    check_int_arg(model.gradient_steps, "gradient_steps", -1, ": -1 takes as many as environment steps collected")
    if not isinstance(model.target_update_interval, numbers.Integral) or model.target_update_interval < 1:
        raise ValueError(f"target_update_interval must be an int >= 1, got {model.target_update_interval}.")
    check_int_arg(model.n_steps, "n_steps", 1, ": 1 is TD(0)")
    check_bool(model.optimize_memory_usage, "optimize_memory_usage")
    check_bool(model.skip_non_finite, "skip_non_finite")
    hint = ": 1 is fastest for small networks on a CPU; None leaves torch's setting alone"
    check_int_arg(model.torch_threads, "torch_threads", 1, hint, allow_none=True)
    check_kwargs(model.replay_buffer_kwargs, "replay_buffer_kwargs")
    policy_kwargs = check_kwargs(model.policy_kwargs, "policy_kwargs")
    check_keywords(model.policy_class, policy_kwargs, "policy_kwargs", ("observation_space", "action_space", "lr_schedule"))
    check_kwargs(policy_kwargs.get("features_extractor_kwargs"), "features_extractor_kwargs")
    check_int_arg(model.seed, "seed", allow_none=True)
    check_int_arg(model.verbose, "verbose", 0, ": 0 none, 1 info, 2 debug")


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
