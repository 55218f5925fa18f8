"""
Checkpoints inside a run, so that a run of hours that is stopped (a session's end, a killed job) goes on from its last
checkpoint when it is started again, instead of from its first step.

A run of the ``"sb3"`` trainer saves one at the first end of an episode after each evaluation (and, with
:attr:`~sb3_pip.experiments.specs.RunSpec.checkpoint_every_steps`, after each such period of steps), after the updates
that followed that step: the model (``model.zip``: its networks, optimizers, normalisers and counters), its replay
buffer (``replay_buffer.pkl``), the random states (``random_states.pkl``: Python's, numpy's and torch's global
generators, the action space's, and the training environment's as it was before the reset that began the coming
episode, :class:`RecordedResets`) and ``state.json`` (the run's settings, its evaluations and training episodes so far,
its training seconds). They go in the run's checkpoint folder
(:attr:`~sb3_pip.experiments.specs.RunSpec.checkpoint_folder`, beside its result file), one subfolder per checkpoint,
``state.json`` written last: a subfolder without it is one whose writer was stopped, and is ignored. The runner removes
the folder once the run's record is written.

A resumed run is the run that was not stopped: it loads the model and its buffer, puts every random state back, and
resets the new training environment from the generator state of the reset it replaces, so that the coming episode
starts where it started. Its record equals the uninterrupted run's but for the wall clock and ``resumed_at`` (the
steps it resumed at), for environments whose resets draw from their own generator (``env.unwrapped.np_random``, which
DeepMind Control's shimmy environments map to the task's random state) and nothing else. A checkpoint written before
the random states were kept has no ``random_states.pkl``: a run resumed from it seeds its random streams again from
the run's seed and the step, and goes on from the same model, buffer and counters, but not bit for bit.
"""

from __future__ import annotations

import copy
import json
import pickle
import random
import shutil
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sb3_pip.experiments.records import write_json

#: The file of a checkpoint that says it is complete (written last).
STATE_FILE = "state.json"
#: The file of a checkpoint with the random states (:func:`random_states`).
RANDOM_STATES_FILE = "random_states.pkl"


def generator_state(generator: Any) -> Any:
    """
    The state of a numpy generator (a ``Generator``, as Gymnasium's environments and spaces have, or a legacy
    ``RandomState``, as DeepMind Control's tasks have), to give back with :func:`set_generator_state`.

    :param generator: the generator
    """
    if isinstance(generator, np.random.Generator):
        return ("Generator", copy.deepcopy(generator.bit_generator.state))
    if isinstance(generator, np.random.RandomState):
        return ("RandomState", generator.get_state())
    raise TypeError(f"not a numpy generator: {type(generator).__name__}")


def set_generator_state(generator: Any, state: Any) -> None:
    """
    Put a numpy generator back in a state of :func:`generator_state` (in place).

    :param generator: the generator, of the kind the state was taken from
    :param state: the state
    """
    kind, value = state
    if kind == "Generator" and isinstance(generator, np.random.Generator):
        generator.bit_generator.state = value
    elif kind == "RandomState" and isinstance(generator, np.random.RandomState):
        generator.set_state(value)
    else:
        raise TypeError(f"a {kind} state does not fit a {type(generator).__name__}")


class RecordedResets(gym.Wrapper):
    """
    Keeps, at each reset, the seed it was given and the state of the environment's generator (``env.unwrapped.np_random``)
    before the reset: :meth:`replay_last_reset` makes another instance of the environment reset as the last reset did.

    :param env: the environment
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        #: ``(seed, generator state)`` of the last reset (``None`` before the first)
        self.last_reset: tuple[int | None, Any] | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        self.last_reset = (seed, generator_state(self.env.unwrapped.np_random))
        return self.env.reset(seed=seed, options=options)

    def replay_last_reset(self, last_reset: tuple[int | None, Any]) -> int | None:
        """
        Put the environment's generator in the state the recorded reset found it in (the next reset without a seed
        draws as that one did).

        :param last_reset: a :attr:`last_reset`
        :return: the seed that reset was given, for the next reset (``None``: none)
        """
        seed, state = last_reset
        set_generator_state(self.env.unwrapped.np_random, state)
        return seed


def find_wrapper(env: Any, kind: type) -> Any:
    """The first wrapper of type ``kind`` in ``env``'s chain of ``.env`` (``None``: none)."""
    while env is not None:
        if isinstance(env, kind):
            return env
        env = getattr(env, "env", None)
    return None


def random_states(model: Any, env: Any) -> dict[str, Any]:
    """
    What a resumed run needs to draw the numbers the run would have drawn: the global generators of Python, numpy and
    torch (and CUDA's where it is in use), the model's action space's, and the training environment's last reset
    (:class:`RecordedResets`; ``None`` without one).

    :param model: the SB3 algorithm
    :param env: its monitored training environment (the ``gym.Env``, not the ``VecEnv``)
    """
    import torch as th

    recorder = find_wrapper(env, RecordedResets)
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": th.get_rng_state(),
        "cuda": th.cuda.get_rng_state_all() if th.cuda.is_available() and th.cuda.is_initialized() else None,
        "action_space": generator_state(model.action_space.np_random),
        "env_reset": None if recorder is None else recorder.last_reset,
    }


def restore_random_states(model: Any, env: Any, states: dict[str, Any]) -> None:
    """
    Put back the :func:`random_states` of a checkpoint into a model loaded from it and its new training environment:
    the global generators, the action space's, and the environment's generator as it was before the reset that began
    the coming episode, which the next ``learn()`` then repeats (``model.env``'s pending seeds, which ``load`` set, are
    replaced by that reset's).

    :param model: the loaded algorithm (``learn()`` not yet called)
    :param env: its new monitored training environment, with a :class:`RecordedResets` inside
    :param states: the checkpoint's random states
    """
    import torch as th

    random.setstate(states["python"])
    np.random.set_state(states["numpy"])
    th.set_rng_state(states["torch"])
    if states["cuda"] is not None and th.cuda.is_available():
        th.cuda.set_rng_state_all(states["cuda"])
    set_generator_state(model.action_space.np_random, states["action_space"])
    recorder = find_wrapper(env, RecordedResets)
    seed = None
    if states["env_reset"] is not None and recorder is not None:
        recorder.unwrapped.np_random  # noqa: B018  (a generator to put the state in, if it has none yet)
        seed = recorder.replay_last_reset(states["env_reset"])
    venv = model.env
    while venv is not None:  # load() seeded the next reset (through every VecEnv wrapper): the recorded reset's seed
        venv._reset_seeds()  # instead, None after the first
        venv = getattr(venv, "venv", None)
    if seed is not None:
        model.env.seed(seed)
    model._last_obs = None  # learn() resets the environment, as the run's last reset did


class RunCheckpoints:
    """
    The checkpoints of one run: :meth:`save` writes one, :meth:`latest` finds the newest complete one with the run's
    settings.

    :param folder: the run's checkpoint folder
    :param identity: the run's settings (:meth:`~sb3_pip.experiments.specs.RunSpec.identity`): a checkpoint with other
        settings is never resumed
    """

    def __init__(self, folder: Path, identity: dict[str, Any]) -> None:
        self.folder = Path(folder)
        self.identity = identity

    def save(self, model: Any, state: dict[str, Any], random: dict[str, Any] | None = None) -> Path:
        """
        Save the model, its replay buffer, the random states and ``state`` as a new checkpoint at
        ``model.num_timesteps``, then remove the older ones.

        :param model: an SB3 off-policy algorithm
        :param state: what the trainer needs to go on (JSON-serializable)
        :param random: the :func:`random_states` (pickled; ``None``: none saved)
        :return: the checkpoint's subfolder
        """
        target = self.folder / f"step{int(model.num_timesteps):012d}"
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        model.save(target / "model.zip")
        model.save_replay_buffer(target / "replay_buffer.pkl")
        if random is not None:
            with open(target / RANDOM_STATES_FILE, "wb") as file:
                pickle.dump(random, file)
        state = {"identity": self.identity, "num_timesteps": int(model.num_timesteps), **state}
        write_json(target / STATE_FILE, state)  # last, and whole or not at all
        for older in self.folder.iterdir():
            if older != target and older.is_dir():
                shutil.rmtree(older, ignore_errors=True)
        return target

    def latest(self) -> tuple[Path, dict[str, Any]] | None:
        """
        The newest complete checkpoint with the run's settings and its state, or ``None``. A folder of checkpoints of
        other settings (the run was changed since) is removed.
        """
        if not self.folder.is_dir():
            return None
        for candidate in sorted((p for p in self.folder.iterdir() if p.is_dir()), reverse=True):
            try:
                state = json.loads((candidate / STATE_FILE).read_text(encoding="utf-8"))
            except (OSError, ValueError):
                continue  # its writer was stopped before it was complete
            if state.get("identity") != self.identity:
                self.remove()
                return None
            return candidate, state
        return None

    def remove(self) -> None:
        """Remove every checkpoint of the run."""
        shutil.rmtree(self.folder, ignore_errors=True)
