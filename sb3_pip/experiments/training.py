"""The ``"sb3"`` trainer: a run trained in this process, with the model built from its rl-zoo-style configuration."""

from __future__ import annotations

import sys
import time
from typing import Any

from sb3_pip.experiments.envs import max_episode_steps
from sb3_pip.experiments.specs import AlgoConfig, RunSpec


def algorithm_class(algo: str) -> type:
    """
    The algorithm of an rl-zoo name: ``rl_zoo3.ALGOS`` (``sac``, ``td3``, ``crossq`` ...) with ``pip`` and ``cacla``.

    :param algo: the name
    """
    import rl_zoo3

    from sb3_pip.zoo import register

    register()
    if algo not in rl_zoo3.ALGOS:
        raise KeyError(f"unknown algorithm {algo!r}: use one of {', '.join(sorted(rl_zoo3.ALGOS))}")
    return rl_zoo3.ALGOS[algo]


def build_model(config: AlgoConfig, env_id: str, env: Any, seed: int, device: str = "cpu") -> Any:
    """
    The model of an algorithm configuration on ``env``: its class, the section of ``env_id`` of its configuration file
    and the overrides (:func:`sb3_pip.experiments.hyperparams.model_kwargs`), seeded, silent.

    :param config: the algorithm, its configuration file and overrides
    :param env_id: the configuration file's section
    :param env: the training environment
    :param seed: the model's seed
    :param device: torch device
    """
    from sb3_pip.experiments.hyperparams import model_kwargs, read_section

    section = read_section(config.conf_file, env_id) if config.conf_file else {}
    policy, kwargs = model_kwargs(section, env.action_space, config.hyperparams, config.policy_kwargs)
    return algorithm_class(config.algo)(policy, env, seed=seed, device=device, verbose=0, **kwargs)


def _train_with(spec: RunSpec, make_callback: Any, total_timesteps: int) -> tuple[Any, Any, Any, float]:
    """Build the run's monitored environment, evaluation environment and model (``spec.threads`` torch threads), or take
    them up from the run's last checkpoint (:func:`resume`), then learn up to ``total_timesteps`` with
    ``make_callback(eval_env)``, saving a checkpoint after each evaluation and every ``spec.checkpoint_every_steps``
    (and at the end the trained model, where ``spec.keep_model`` asks for it): ``(env, model, callback, training
    seconds)``. The training environment records its resets (:class:`~sb3_pip.experiments.checkpoints.RecordedResets`),
    so that a resumed run starts its next episode where the run that was stopped started it."""
    import gymnasium as gym
    import sparse_envs  # noqa: F401  (registers the environments)
    from stable_baselines3.common.monitor import Monitor

    from sb3_pip.experiments.checkpoints import RecordedResets, RunCheckpoints, random_states
    from sb3_pip.experiments.evaluation import make_eval_env

    env = Monitor(RecordedResets(gym.make(spec.env_id)))
    callback = make_callback(make_eval_env(spec.env_id, spec.seed, spec.eval_episodes))
    callback.checkpoint_every = spec.checkpoint_every_steps
    checkpoints = RunCheckpoints(spec.checkpoint_folder, spec.identity())
    model, seconds_before = resume(spec, checkpoints, env, callback)
    if model is None:
        model = build_model(spec.config, spec.env_id, env, spec.seed, spec.device)
    start = time.perf_counter()

    def save_checkpoint() -> None:
        train_s = seconds_before + time.perf_counter() - start
        state = {"callback": callback.state_dict(), "monitor": _monitor_state(env), "train_s": train_s}
        checkpoints.save(model, state, random_states(model, env))
        last = f", evaluation return {callback.evals[-1]['mean_return']:.1f}" if callback.evals else ""
        print(
            f"{spec.name}: {model.num_timesteps:,} steps in {train_s:.0f} s{last}; checkpoint saved",
            file=sys.stderr,
            flush=True,
        )

    callback.on_checkpoint = save_checkpoint
    resumed = model.num_timesteps > 0
    model.learn(max(total_timesteps - model.num_timesteps, 0), callback=callback, reset_num_timesteps=not resumed)
    train_s = seconds_before + time.perf_counter() - start
    if spec.keep_model:
        spec.model_file.parent.mkdir(parents=True, exist_ok=True)
        model.save(spec.model_file)
    return env, model, callback, train_s


def _monitor_state(env: Any) -> dict[str, Any]:
    """The finished training episodes of a ``Monitor``, for a checkpoint."""
    return {"returns": env.episode_returns, "lengths": env.episode_lengths, "times": env.episode_times}


def resume(spec: RunSpec, checkpoints: Any, env: Any, callback: Any) -> tuple[Any, float]:
    """
    Take a run up from its last checkpoint, if it has one with its settings: the model loaded on ``env`` with its
    replay buffer and the random states (:func:`~sb3_pip.experiments.checkpoints.restore_random_states`; a checkpoint
    without them: seeded again from the run's seed and the checkpoint's step); the callback's evaluations and counts
    and the ``Monitor``'s finished episodes as they were.

    :param spec: the run
    :param checkpoints: its :class:`~sb3_pip.experiments.checkpoints.RunCheckpoints`
    :param env: the run's new monitored training environment
    :param callback: the run's new evaluation callback
    :return: the model and the training seconds before the checkpoint, or ``(None, 0.0)`` without a checkpoint
    """
    import pickle

    from sb3_pip.experiments.checkpoints import RANDOM_STATES_FILE, restore_random_states

    found = checkpoints.latest()
    if found is None:
        return None, 0.0
    folder, state = found
    model = algorithm_class(spec.config.algo).load(folder / "model.zip", env=env, device=spec.device)
    model.load_replay_buffer(folder / "replay_buffer.pkl")
    states = folder / RANDOM_STATES_FILE
    if states.is_file():
        with open(states, "rb") as file:
            restore_random_states(model, env, pickle.load(file))
    else:  # a checkpoint of an earlier version
        model.set_random_seed(spec.seed + int(state["num_timesteps"]))
    callback.load_state_dict(state["callback"])
    callback.resumed_at.append(int(state["num_timesteps"]))
    monitor = state["monitor"]
    env.episode_returns, env.episode_lengths, env.episode_times = monitor["returns"], monitor["lengths"], monitor["times"]
    env.total_steps = int(sum(monitor["lengths"]))
    return model, float(state["train_s"])


def _record(spec: RunSpec, env: Any, model: Any, callback: Any, episodes: int, train_s: float) -> dict[str, Any]:
    """What both budgets record of the first ``episodes`` training episodes and of the evaluations (and the thread
    count where it is not 1, the kept model's file name where there is one)."""
    return {
        "episodes_done": callback.episodes,
        "timesteps": int(model.num_timesteps),
        "evals": callback.evals,
        "train_returns": [round(float(r), 4) for r in env.get_episode_rewards()][:episodes],
        "train_lengths": [int(n) for n in env.get_episode_lengths()][:episodes],
        "train_successes": callback.successes[:episodes],
        "wall_clock_s": round(train_s, 1),
        "eval_wall_clock_s": round(sum(e["eval_s"] for e in callback.evals), 1),
        **({"resumed_at": callback.resumed_at} if callback.resumed_at else {}),
        **({"threads": spec.threads} if spec.threads != 1 else {}),
        **({"model_file": spec.model_file.name} if spec.keep_model else {}),
    }


def train(spec: RunSpec) -> dict[str, Any]:
    """
    Train and evaluate one run in this process (``spec.threads`` torch threads): the environment monitored, evaluations by
    :class:`~sb3_pip.experiments.evaluation.EpisodeEvalCallback`, which stops training after ``spec.episodes``, or
    for a budget in steps by :class:`~sb3_pip.experiments.evaluation.StepEvalCallback` (:func:`train_steps`).

    :param spec: the run
    :return: its record without the settings: ``episodes_done``, ``timesteps``, ``evals``, ``train_returns``,
        ``train_lengths``, ``train_successes``, ``wall_clock_s`` (training, evaluations included) and
        ``eval_wall_clock_s``
    """
    if spec.counts_steps:
        return train_steps(spec)
    from sb3_pip.common.threads import torch_threads
    from sb3_pip.experiments.evaluation import EpisodeEvalCallback

    def make_callback(eval_env: Any) -> Any:
        return EpisodeEvalCallback(eval_env, spec.episodes, spec.eval_every, spec.eval_episodes)

    with torch_threads(spec.threads):  # torch's threads come back after the run
        # two spare episodes: the callback stops training once the episodes are done
        env, model, callback, train_s = _train_with(spec, make_callback, (spec.episodes + 2) * max_episode_steps(spec.env_id))
        return _record(spec, env, model, callback, spec.episodes, train_s)


def train_steps(spec: RunSpec) -> dict[str, Any]:
    """
    Train and evaluate a run budgeted in environment steps: ``model.learn(spec.steps)``, evaluated every
    ``spec.eval_every_steps`` steps and at the end (:class:`~sb3_pip.experiments.evaluation.StepEvalCallback`).

    :param spec: a run with ``steps``
    :return: its record without the settings: ``steps_done`` (environment steps trained on), ``episodes_done``
        (training episodes finished), ``timesteps`` (the model's count), ``evals`` (``step``, ``mean_return``,
        ``std_return``, ``returns`` ...), ``train_returns``, ``train_lengths`` and ``train_successes`` of the finished
        training episodes, ``wall_clock_s`` (training, evaluations included) and ``eval_wall_clock_s``
    """
    from sb3_pip.common.threads import torch_threads
    from sb3_pip.experiments.evaluation import StepEvalCallback

    assert spec.steps is not None and spec.eval_every_steps is not None
    steps, every = spec.steps, spec.eval_every_steps

    def make_callback(eval_env: Any) -> Any:
        return StepEvalCallback(eval_env, steps, every, spec.eval_episodes)

    with torch_threads(spec.threads):  # torch's threads come back after the run
        env, model, callback, train_s = _train_with(spec, make_callback, steps)
        record = _record(spec, env, model, callback, callback.episodes, train_s)
    return {"steps_done": int(min(model.num_timesteps, steps)), **record}
