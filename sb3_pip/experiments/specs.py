"""
What a run is: an algorithm configuration trained on an environment with a seed for a number of episodes, or of
environment steps; and a ``"zoo"`` run's arguments of ``sb3-pip train`` (:func:`train_args`, which its settings
record; :mod:`~sb3_pip.experiments.zoo_runs` runs them).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sb3_pip.experiments.envs import eval_env_kwargs, max_episode_steps

#: How a run trains. ``"sb3"``: in the launcher's process (:mod:`sb3_pip.experiments.training`), the model built from
#: the configuration file by our own helper (:mod:`sb3_pip.experiments.hyperparams`); ``"zoo"``: an ``sb3-pip train``
#: subprocess, rl-zoo's train with its ``EvalCallback``, in the result file's folder (:mod:`sb3_pip.experiments.zoo_runs`).
TRAINERS = ("sb3", "zoo")


@dataclass(frozen=True)
class AlgoConfig:
    """
    An algorithm as a run trains it.

    :param algo: the algorithm's name in rl-zoo (``rl_zoo3.ALGOS``, where :func:`sb3_pip.zoo.register` adds ``pip``
        and ``cacla``): ``"pip"``, ``"cacla"``, ``"sac"``, ``"td3"`` ...
    :param conf_file: an rl-zoo configuration file with a section per environment (``None``: only ``hyperparams``)
    :param hyperparams: values that replace the file's (rl-zoo's ``-params``), e.g. ``{"learning_starts": 0}``
    :param policy_kwargs: entries merged into the file's ``policy_kwargs`` (``"sb3"`` runs only)
    """

    algo: str
    conf_file: str | None = None
    hyperparams: dict[str, Any] = field(default_factory=dict, hash=False)
    policy_kwargs: dict[str, Any] = field(default_factory=dict, hash=False)


@dataclass(frozen=True)
class RunSpec:
    """
    One run: ``config`` trained on ``env_id`` with ``seed`` for ``episodes`` episodes, evaluated every ``eval_every``
    training episodes on ``eval_episodes`` deterministic episodes, its record written to ``result_file``. A run budgeted
    in environment steps instead has ``episodes`` and ``eval_every`` ``None`` and sets ``steps`` and
    ``eval_every_steps`` (``"sb3"`` trainer only).

    :param algo: the experiment's name of the algorithm configuration (results are grouped by it), e.g. ``"pip-learned"``
    :param env_id: a registered Gymnasium id (with a time limit where the budget is in episodes)
    :param seed: the run's seed
    :param episodes: training episodes (``None``: the budget is ``steps``)
    :param eval_every: training episodes between evaluations (``None`` with ``episodes``)
    :param eval_episodes: episodes per evaluation
    :param config: the algorithm, its configuration file and overrides
    :param result_file: where the run's record (JSON) goes; a ``"zoo"`` run also trains in this file's folder
    :param trainer: ``"sb3"`` or ``"zoo"`` (:data:`TRAINERS`)
    :param device: torch device of an ``"sb3"`` run's model
    :param settings: what makes the run what it is, stored in its record: a finished run is reused only where its
        record has these values (default: :meth:`default_settings`)
    :param steps: training environment steps (steps of the environment as the agent sees it), instead of ``episodes``
    :param eval_every_steps: environment steps between evaluations (with ``steps``)
    :param threads: torch threads an ``"sb3"`` run trains with. Not one of its settings: a finished run is reused
        whatever its thread count, though matrix products split over other thread counts may round differently
    :param keep_model: an ``"sb3"`` run saves its trained model to :attr:`model_file` when it ends (also not a setting)
    :param checkpoint_every_steps: an ``"sb3"`` run keeps a checkpoint (:mod:`~sb3_pip.experiments.checkpoints`) after
        each evaluation and, with this, also at the first end of an episode after each such number of training steps
        (``num_timesteps``) since its last checkpoint (``None``: after the evaluations only). Not a setting either
    """

    algo: str
    env_id: str
    seed: int
    episodes: int | None
    eval_every: int | None
    eval_episodes: int
    config: AlgoConfig
    result_file: Path
    trainer: str = "sb3"
    device: str = "cpu"
    settings: dict[str, Any] | None = field(default=None, hash=False)
    steps: int | None = None
    eval_every_steps: int | None = None
    threads: int = 1
    keep_model: bool = False
    checkpoint_every_steps: int | None = None

    def __post_init__(self) -> None:
        if self.trainer not in TRAINERS:
            raise ValueError(f"unknown trainer {self.trainer!r}: use one of {', '.join(TRAINERS)}")
        budget = ("steps", "eval_every_steps") if self.counts_steps else ("episodes", "eval_every")
        other = ("episodes", "eval_every") if self.counts_steps else ("steps", "eval_every_steps")
        if any(getattr(self, name) is not None for name in other):
            raise ValueError(f"a run's budget is episodes and eval_every, or steps and eval_every_steps: {self.name}")
        if self.counts_steps and self.trainer != "sb3":
            raise ValueError(f"{self.name}: a budget in steps needs the 'sb3' trainer (the 'zoo' one counts episodes)")
        for name in (*budget, "eval_episodes", "threads"):
            value = getattr(self, name)
            if value is None or value < 1:
                raise ValueError(f"{name} must be at least 1, got {value}")

    @property
    def counts_steps(self) -> bool:
        """Whether the budget is in environment steps (``steps``) rather than episodes."""
        return self.steps is not None

    @property
    def budget(self) -> str:
        """The budget, for messages: ``"400 episodes"`` or ``"20,000 steps"``."""
        return f"{self.steps:,} steps" if self.counts_steps else f"{self.episodes:,} episodes"

    @property
    def name(self) -> str:
        """``"<algo> <env> seed <k>"``, for messages."""
        return f"{self.algo} {self.env_id} seed {self.seed}"

    @property
    def folder(self) -> Path:
        """The folder of the result file (a ``"zoo"`` run's own: rl-zoo's run folder and ``train.log`` go there)."""
        return self.result_file.parent

    @property
    def checkpoint_folder(self) -> Path:
        """Where an ``"sb3"`` run keeps its checkpoints while it trains (:mod:`~sb3_pip.experiments.checkpoints`):
        ``<result file's name without .json>.checkpoint`` beside the result file."""
        return self.result_file.with_name(f"{self.result_file.stem}.checkpoint")

    @property
    def model_file(self) -> Path:
        """Where an ``"sb3"`` run with ``keep_model`` saves its trained model (SB3's zip): ``<result file's name
        without .json>.zip`` beside the result file."""
        return self.result_file.with_suffix(".zip")

    @property
    def log_file(self) -> Path | None:
        """The run's output (``train.log`` of a ``"zoo"`` run; an ``"sb3"`` run writes to the launcher's streams)."""
        return self.folder / "train.log" if self.trainer == "zoo" else None

    def default_settings(self) -> dict[str, Any]:
        """The run's name, budget and evaluation, and what it trains: the ``sb3-pip train`` arguments or the config."""
        budget = ("steps", "eval_every_steps") if self.counts_steps else ("episodes", "eval_every")
        settings: dict[str, Any] = {
            "algo": self.algo,
            "env": self.env_id,
            "seed": self.seed,
            **{name: getattr(self, name) for name in budget},
            "eval_episodes": self.eval_episodes,
        }
        if self.trainer == "zoo":
            settings["args"] = without_folder(train_args(self))
        else:
            settings.update(config=asdict(self.config), trainer=self.trainer, device=self.device)
        return settings

    def identity(self) -> dict[str, Any]:
        """The settings a finished run's record must hold, as JSON gives them back (tuples as lists ...)."""
        return json.loads(json.dumps(self.default_settings() if self.settings is None else self.settings))


#: rl-zoo evaluates ``-params``/``--eval-env-kwargs`` values as Python; this one makes the Monitor files record
#: ``is_success``.
MONITOR_SUCCESS = "monitor_kwargs:dict(info_keywords=('is_success',))"


def zoo_values(values: Mapping[str, Any]) -> list[str]:
    """``{"reset_mode": "lower_half"}`` as rl-zoo's ``key:value`` arguments, values as Python (``reset_mode:'lower_half'``)."""
    return [f"{key}:{value!r}" for key, value in values.items()]


def train_args(spec: RunSpec) -> list[str]:
    """
    The arguments of ``sb3-pip train`` for a run: budget and evaluation period in steps, one ``-params`` list (rl-zoo
    keeps only the last), the evaluation mode, and ``-conf`` if the run has a configuration file.

    :param spec: a ``"zoo"`` run (its ``config.policy_kwargs`` must be empty: rl-zoo replaces ``policy_kwargs`` whole)
    """
    if spec.config.policy_kwargs:
        raise ValueError(f"{spec.name}: a zoo run takes policy_kwargs whole, in config.hyperparams")
    steps = max_episode_steps(spec.env_id)
    args = [
        "--algo", spec.config.algo, "--env", spec.env_id, "-n", str(spec.episodes * steps), "--seed", str(spec.seed),
        "-f", str(spec.folder), "--eval-freq", str(spec.eval_every * steps), "--eval-episodes", str(spec.eval_episodes),
        "-params", *zoo_values(spec.config.hyperparams), MONITOR_SUCCESS,
    ]  # fmt: skip
    if eval_env_kwargs(spec.env_id):
        args += ["--eval-env-kwargs", *zoo_values(eval_env_kwargs(spec.env_id))]
    if spec.config.conf_file:
        args += ["-conf", spec.config.conf_file]
    return args


def without_folder(args: list[str]) -> list[str]:
    """The train arguments without ``-f FOLDER`` (the same folder may be spelt otherwise)."""
    index = args.index("-f") if "-f" in args else len(args)
    return args[:index] + args[index + 2 :]
