"""
rl-zoo's ``ExperimentManager`` with what resuming a killed run and tuning PIP need.

- Checkpoints (``--save-freq``) also hold the replay buffer with ``--save-replay-buffer``
  (``rl_model_replay_buffer_<N>_steps.pkl``; rl-zoo 2.9 saves it only at the end of training). A checkpoint falls due
  every ``save_freq`` steps and is written at the end of that rollout, so its step count, model and buffer agree; every
  file is written to a temporary name first and renamed, replay buffer before model, so a run killed while saving
  leaves no half-written checkpoint behind.
- ``-i path/to/rl_model_<N>_steps.zip`` resumes: the model, the replay buffer of the same checkpoint, the step count
  (``reset_num_timesteps=False``; training goes on up to ``n_timesteps`` in total) and the TensorBoard run the
  checkpoint came from (recorded in ``tensorboard_run.txt`` in the run's log folder). ``-i`` with any other model
  (e.g. a finished run's ``<env>.zip``) keeps rl-zoo's meaning, ``n_timesteps`` more steps, but the step count and the
  TensorBoard curve continue too, and ``replay_buffer.pkl`` beside it is loaded as in rl-zoo.
- Optuna trials merge the sampled ``policy_kwargs`` into the configuration's (rl-zoo replaces them, which would drop
  the RBF features and the critic's layers), also when a trial is loaded with ``--trial-id``.
- ``config.yml`` records the ``n_timesteps`` actually asked for (``-n``), which rl-zoo's benchmark reports.
- ``policy_kwargs`` strings of the configuration file are evaluated with sb3-pip's names (``RBFFeaturesExtractor``,
  ``PSOPlanner`` ...; :func:`sb3_pip.zoo.evaluate_hyperparams`), nothing is added to rl-zoo's namespaces.
- Concurrent runs: a run claims its log folder ``<env>_<n>`` and its TensorBoard run ``<name>_<n>`` by creating them
  (``os.mkdir``; the next ``n`` if another process got there first), where rl-zoo and SB3 pick the next free number
  and create it later, so that two runs started at once into one ``-f`` (or ``-tb``) folder shared one.
- Temporary files of checkpoints that a killed run left (``*.tmp-<host>-<pid>``) are removed when a run starts in the
  same log folder or resumes from one of its checkpoints, if the process that wrote them has ended.
- A checkpoint resumed a second time, or a checkpoint older than one its TensorBoard run already holds, goes on in a
  new TensorBoard run (one history per run; see :class:`TensorBoardHistory`).
- Tuning with a database URL (``--storage postgresql+psycopg://...``, ``sqlite:///...``): the storage has Optuna's
  heartbeat, so the trial of a killed worker is failed (and run again, ``storage_retries`` times) by the next worker
  that starts a trial, instead of staying ``RUNNING``; a ``postgresql://`` URL uses psycopg 3 where psycopg2 is
  missing, and concurrent workers creating the tables of a new database retry.

Each is an override of an ``ExperimentManager`` method that calls rl-zoo's own.
"""

from __future__ import annotations

import contextlib
import copy
import glob
import importlib.util
import inspect
import json
import os
import pickle
import re
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import optuna
import rl_zoo3.exp_manager
import yaml
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.logger import Logger, TensorBoardOutputFormat, configure
from stable_baselines3.common.vec_env import VecEnv

from sb3_pip.utils.files import remove_stale_temp_files, write_atomically
from sb3_pip.zoo.registration import evaluate_hyperparams
from sb3_pip.zoo.scoped import scoped_items

TENSORBOARD_RUN_FILE = "tensorboard_run.txt"
_CHECKPOINT_RE = re.compile(r"^(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip$")


def checkpoint_files(model_path: str | os.PathLike) -> tuple[int, Path] | None:
    """
    The step count and replay-buffer path of a checkpoint written by ``CheckpointCallback``
    (``<prefix>_<N>_steps.zip`` -> ``(N, <prefix>_replay_buffer_<N>_steps.pkl)``), or ``None`` for another file.

    :param model_path: path of a saved model
    """
    path = Path(model_path)
    match = _CHECKPOINT_RE.match(path.name)
    if match is None:
        return None
    steps = int(match["steps"])
    return steps, path.with_name(f"{match['prefix']}_replay_buffer_{steps}_steps.pkl")


def deep_merge(base: dict[str, Any], update: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``base`` with ``update`` merged in (nested dicts are merged, other values replaced)."""
    merged = copy.deepcopy(base)
    for key, value in update.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = deep_merge(merged[key], value)
        else:
            merged[key] = copy.deepcopy(value)
    return merged


def claim_numbered_folder(parent: str | os.PathLike, prefix: str) -> str:
    """
    Create ``<parent>/<prefix>_<n>`` for the first ``n`` above every existing one and return its path; creating it is
    the claim (``os.mkdir`` fails if another process created it first, and the next ``n`` is tried).

    :param parent: the folder of the numbered folders (created if missing)
    :param prefix: their name before ``_<n>``
    """
    os.makedirs(parent, exist_ok=True)
    pattern = re.compile(rf"^{re.escape(prefix)}_(\d+)$")
    numbers = [int(match[1]) for name in os.listdir(parent) if (match := pattern.match(name))]
    number = max(numbers, default=0) + 1
    while True:
        path = os.path.join(parent, f"{prefix}_{number}")
        try:
            os.mkdir(path)
        except FileExistsError:
            number += 1
        else:
            return path


class AtomicCheckpointCallback(CheckpointCallback):
    """
    SB3's ``CheckpointCallback`` with checkpoints a run can be resumed from exactly.

    - A checkpoint falls due every ``save_freq`` calls, as in SB3, but is written at the end of that rollout (of that
      episode, with ``train_freq=(1, "episode")``): in the middle of ``collect_rollouts`` the transition of the current
      step is not yet in the replay buffer, so SB3's checkpoint at step N holds N - 1 transitions. Here the step count
      in the file name, the model's ``num_timesteps`` and the replay buffer agree.
    - Each file is written under a temporary name and renamed, the replay buffer (and VecNormalize statistics) before
      the model: where ``rl_model_<N>_steps.zip`` exists, the files saved with it are complete, even if the process was
      killed while saving.
    """

    def _init_callback(self) -> None:
        super()._init_callback()
        self._due = False

    def _on_step(self) -> bool:
        if self.n_calls % self.save_freq == 0:
            self._due = True
        return True

    def _on_rollout_end(self) -> None:
        if self._due:
            self._due = False
            self._save_checkpoint()

    def _save_checkpoint(self) -> None:
        if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
            buffer_path = self._checkpoint_path("replay_buffer_", extension="pkl")
            write_atomically(buffer_path, self.model.save_replay_buffer, what="the replay buffer", mode="wb")  # type: ignore[attr-defined]
            if self.verbose >= 2:
                print(f"Saving model replay buffer checkpoint to {buffer_path}")
        vec_normalize = self.model.get_vec_normalize_env()
        if self.save_vecnormalize and vec_normalize is not None:
            vec_normalize_path = self._checkpoint_path("vecnormalize_", extension="pkl")
            write_atomically(vec_normalize_path, lambda file: pickle.dump(vec_normalize, file), what="VecNormalize", mode="wb")
            if self.verbose >= 2:
                print(f"Saving model VecNormalize to {vec_normalize_path}")
        model_path = self._checkpoint_path(extension="zip")
        write_atomically(model_path, self.model.save, what="the model", mode="wb")
        if self.verbose >= 2:
            print(f"Saving model checkpoint to {model_path}")
        run_dir = tensorboard_dir(self.logger)
        if run_dir is not None:
            TensorBoardHistory(run_dir).saved(self.num_timesteps)


def tensorboard_dir(logger: Logger) -> str | None:
    """The folder a logger writes TensorBoard events to, or ``None`` if it writes none."""
    if any(isinstance(output, TensorBoardOutputFormat) for output in logger.output_formats):
        return os.path.abspath(logger.get_dir() or "")
    return None


class TensorBoardHistory:
    """
    What a TensorBoard run holds, for deciding whether a resumed run may go on in it: the step of the newest model
    saved while it was written (checkpoints and final models) and the steps it was resumed from, kept in its
    ``.sb3_pip/`` folder (which TensorBoard ignores).

    A model at step N goes on in the run if N is the newest saved step (or newer) and the run was not resumed from N
    before: resuming the newest checkpoint of a killed run continues its curve; resuming one checkpoint twice, or an
    older checkpoint than the run holds, would write a second history over the steps after N, and goes to a new run.
    The steps between a checkpoint and the kill that followed it are in the run once from the killed process and once
    from the resumed one.

    :param run_dir: the TensorBoard run folder
    """

    def __init__(self, run_dir: str | os.PathLike) -> None:
        self.folder = Path(run_dir, ".sb3_pip")

    def newest_saved(self) -> int | None:
        """The step of the newest model saved while this run was written, if recorded."""
        try:
            return int(json.loads((self.folder / "saved.json").read_text(encoding="utf-8"))["step"])
        except (OSError, ValueError, KeyError, TypeError):
            return None

    def saved(self, step: int) -> None:
        """Record a model saved at ``step``."""
        self.folder.mkdir(parents=True, exist_ok=True)
        newest = self.newest_saved()
        data = json.dumps({"step": max(step, newest if newest is not None else step)})
        write_atomically(self.folder / "saved.json", lambda file: file.write(data), mode="w")

    def claim_resume(self, step: int) -> bool:
        """
        Whether a model at ``step`` may go on in this run; if so, the resume from ``step`` is recorded (atomically:
        of two resumes from one step, one gets the run).
        """
        newest = self.newest_saved()
        if newest is not None and step < newest:
            return False
        self.folder.mkdir(parents=True, exist_ok=True)
        try:
            os.close(os.open(self.folder / f"resumed_{step}", os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
        except FileExistsError:
            return False
        return True


class TensorBoardRunRecorder(BaseCallback):
    """Write the TensorBoard run folder of this training into ``<log folder>/tensorboard_run.txt`` (to resume it)."""

    def __init__(self, save_path: str) -> None:
        super().__init__()
        self.save_path = save_path

    def _on_training_start(self) -> None:
        run_dir = tensorboard_dir(self.logger)
        if run_dir is not None:
            os.makedirs(self.save_path, exist_ok=True)
            Path(self.save_path, TENSORBOARD_RUN_FILE).write_text(run_dir + "\n", encoding="utf-8")

    def _on_step(self) -> bool:
        return True


class _ContinuedModel:
    """
    A model as rl-zoo's ``learn()`` sees it when a run goes on: its ``learn`` keeps the step count
    (``reset_num_timesteps=False``, which rl-zoo does not pass); everything else is the model's.
    """

    def __init__(self, model: BaseAlgorithm) -> None:
        self._model = model

    def __getattr__(self, name: str) -> Any:
        return getattr(self._model, name)

    def learn(self, total_timesteps: int, **kwargs: Any) -> BaseAlgorithm:
        return self._model.learn(total_timesteps, reset_num_timesteps=False, **kwargs)


def tensorboard_run_name(model: BaseAlgorithm) -> str:
    """The name ``model.learn()`` gives its TensorBoard runs by default (``<name>_<n>``; ``PIP``, ``SAC`` ...)."""
    parameter = inspect.signature(model.learn).parameters.get("tb_log_name")
    default = None if parameter is None else parameter.default
    return default if isinstance(default, str) and default else type(model).__name__


def with_installed_driver(url: str) -> str:
    """
    A database URL SQLAlchemy can open here: ``postgresql://`` means psycopg2 to SQLAlchemy; where only psycopg 3 is
    installed (``pip install "psycopg[binary]"``), ``postgresql+psycopg://``. Other URLs are returned as they are.
    """
    if url.startswith("postgresql://") and importlib.util.find_spec("psycopg2") is None:
        if importlib.util.find_spec("psycopg") is not None:
            return "postgresql+psycopg://" + url[len("postgresql://") :]
    return url


def database_storage(
    url: str, heartbeat_interval: int = 60, max_retry: int = 1, attempts: int = 5
) -> optuna.storages.RDBStorage:
    """
    Optuna's storage of a database URL, with its heartbeat: a worker records every ``heartbeat_interval`` seconds that
    its trial is alive; a trial without a heartbeat for twice that long (a killed worker's) is failed by the next worker
    that starts a trial, and queued again up to ``max_retry`` times (Optuna's retry callback; the copy's
    ``system_attrs["failed_trial"]`` names the original).

    :param url: an SQLAlchemy URL (``postgresql+psycopg://...``, ``sqlite:///study.db`` ...; see
        :func:`with_installed_driver`)
    :param heartbeat_interval: seconds between heartbeats; 0 turns the heartbeat off (a killed worker's trial stays
        ``RUNNING``)
    :param max_retry: how many times a killed worker's trial is run again (0: it is only failed)
    :param attempts: tries to open the storage: workers creating the tables of a new database at the same time can
        collide, and the loser tries again
    """
    if heartbeat_interval < 0 or max_retry < 0:
        raise ValueError(f"heartbeat_interval and max_retry must be >= 0, got {heartbeat_interval} and {max_retry}")
    import sqlalchemy.exc

    kwargs: dict[str, Any] = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        warnings.simplefilter("ignore", FutureWarning)
        if heartbeat_interval > 0:
            kwargs["heartbeat_interval"] = heartbeat_interval
            if max_retry > 0:
                # Optuna 4.9 renamed the callback and its argument
                parameters = inspect.signature(optuna.storages.RDBStorage).parameters
                if "heartbeat_stale_trial_callback" in parameters:
                    kwargs["heartbeat_stale_trial_callback"] = optuna.storages.RetryHeartbeatStaleTrialCallback(max_retry)
                else:
                    kwargs["failed_trial_callback"] = optuna.storages.RetryFailedTrialCallback(max_retry)
        for attempt in range(attempts):
            try:
                return optuna.storages.RDBStorage(with_installed_driver(url), **kwargs)
            except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError, sqlalchemy.exc.OperationalError):
                if attempt == attempts - 1:
                    raise
                time.sleep(0.5 * (attempt + 1))
    raise AssertionError("unreachable")


class _OptunaWithStorage:
    """
    The ``optuna`` module as rl-zoo's experiment manager sees it while it tunes: ``create_study`` gets the storage
    built here for a database URL (rl-zoo passes the URL, and Optuna's default storage of a URL has no heartbeat);
    everything else is Optuna's.
    """

    def __init__(self, make_storage: Callable[[str], optuna.storages.BaseStorage]) -> None:
        self._make_storage = make_storage

    def __getattr__(self, name: str) -> Any:
        return getattr(optuna, name)

    def create_study(self, *args: Any, storage: Any = None, **kwargs: Any) -> optuna.Study:
        if isinstance(storage, str):
            storage = self._make_storage(storage)
        return optuna.create_study(*args, storage=storage, **kwargs)


class ZooExperimentManager(ExperimentManager):
    """
    rl-zoo's experiment manager with atomic, resumable checkpoints, run folders claimed atomically and merged Optuna
    ``policy_kwargs``.

    :param args: rl-zoo's
    :param storage_heartbeat: seconds between the heartbeats of a trial in a database storage (``--storage`` with a URL;
        0: none, a killed worker's trial stays ``RUNNING``)
    :param storage_retries: how many times a killed worker's trial is run again by another worker
    :param kwargs: rl-zoo's
    """

    def __init__(self, *args: Any, storage_heartbeat: int = 60, storage_retries: int = 1, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.storage_heartbeat = storage_heartbeat
        self.storage_retries = storage_retries

    # --- run folders ----------------------------------------------------------------------------------------------

    def create_log_folder(self) -> None:
        # rl-zoo chose <env>_<n> in __init__ (the next number not yet there) and creates it here: two runs started at
        # once chose the same one. Creating it is the claim (a uuid-suffixed name, -uuid, is unique already).
        if re.fullmatch(rf"{re.escape(str(self.env_name))}_\d+", os.path.basename(os.path.normpath(self.save_path))):
            self.save_path = claim_numbered_folder(self.log_path, str(self.env_name))
            self.params_path = f"{self.save_path}/{self.env_name}"
        removed = [path for folder in self._run_folders() for path in remove_stale_temp_files(folder)]
        if removed:
            print(f"Removed {len(removed)} temporary files of checkpoints killed while saving: {', '.join(map(str, removed))}")
        super().create_log_folder()

    def _run_folders(self) -> list[Path]:
        """The run folders of this algorithm and environment in the log folder, and that of the model resumed from."""
        folders = [path for path in Path(self.log_path).glob(f"{glob.escape(str(self.env_name))}_*") if path.is_dir()]
        if self.continue_training:
            folders.append(Path(self.trained_agent).parent)
        return folders

    def _log_to_new_tensorboard_run(self, model: BaseAlgorithm) -> str | None:
        """Claim a new TensorBoard run ``<tb>/<env>/<name>_<n>`` and log to it (SB3 picks a free number later)."""
        if self.tensorboard_log is None:
            return None
        run_dir = os.path.abspath(claim_numbered_folder(self.tensorboard_log, tensorboard_run_name(model)))
        self._log_to(model, run_dir)
        return run_dir

    def _log_to(self, model: BaseAlgorithm, run_dir: str) -> None:
        formats = ["stdout", "tensorboard"] if self.verbose >= 1 else ["tensorboard"]
        model.set_logger(configure(run_dir, formats))

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        super().save_trained_model(model)
        logger = getattr(model, "_logger", None)  # none where nothing was trained (a resumed run already complete)
        run_dir = tensorboard_dir(logger) if logger is not None and self.tensorboard_log is not None else None
        if run_dir is not None:
            TensorBoardHistory(run_dir).saved(model.num_timesteps)

    def _save_config(self, saved_hyperparams: dict[str, Any]) -> None:
        # rl-zoo writes the configuration's n_timesteps into config.yml even when -n overrides it, and its benchmark
        # reports that number as the training length: record the steps actually asked for.
        if "n_timesteps" in saved_hyperparams and self.n_timesteps > 0:
            saved_hyperparams["n_timesteps"] = self.n_timesteps
        super()._save_config(saved_hyperparams)

    # --- checkpoints ----------------------------------------------------------------------------------------------

    def create_callbacks(self) -> None:
        super().create_callbacks()
        for index, callback in enumerate(self.callbacks):
            if type(callback) is CheckpointCallback:
                self.callbacks[index] = AtomicCheckpointCallback(
                    save_freq=callback.save_freq,
                    save_path=callback.save_path,
                    name_prefix=callback.name_prefix,
                    save_replay_buffer=self.save_replay_buffer,
                    save_vecnormalize=self.normalize,
                    verbose=callback.verbose,
                )
        if self.tensorboard_log is not None and not self.optimize_hyperparameters:
            self.callbacks.append(TensorBoardRunRecorder(self.save_path))

    # --- configuration --------------------------------------------------------------------------------------------

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        # rl-zoo evaluates policy_kwargs strings in its own namespace later on: evaluate them here with sb3-pip's names
        # (config.yml keeps the strings, as in rl-zoo)
        hyperparams, saved_hyperparams = super().read_hyperparameters()
        return evaluate_hyperparams(hyperparams), saved_hyperparams

    # --- resuming -------------------------------------------------------------------------------------------------

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        # rl-zoo loads the model and the replay_buffer.pkl beside it; a checkpoint's own replay buffer is loaded here
        model = super()._load_pretrained_agent(hyperparams, env)
        if not hasattr(model, "load_replay_buffer"):
            return model
        final_buffer = Path(self.trained_agent).with_name("replay_buffer.pkl")
        checkpoint = checkpoint_files(self.trained_agent)
        if checkpoint is None:
            buffer_path = final_buffer if final_buffer.is_file() else None
        elif checkpoint[1].is_file():
            buffer_path = checkpoint[1]
            model.load_replay_buffer(buffer_path, truncate_last_traj=self.truncate_last_trajectory)
        else:
            buffer_path = None
            if final_buffer.is_file():
                # the run's final buffer holds steps after the checkpoint: go on with an empty one instead
                model.replay_buffer.reset()
        if buffer_path is not None:
            buffer = model.replay_buffer
            print(f"Loaded replay buffer {buffer_path} ({buffer.size() * buffer.n_envs} transitions)")
        else:
            missing = final_buffer if checkpoint is None else checkpoint[1]
            print(
                f"No replay buffer {missing}: training goes on with an empty one "
                "(train with --save-replay-buffer to checkpoint it)"
            )
        return model

    def _tensorboard_run_to_continue(self) -> str | None:
        record = Path(self.trained_agent).with_name(TENSORBOARD_RUN_FILE)
        if self.tensorboard_log is None or not record.is_file():
            return None
        run_dir = record.read_text(encoding="utf-8").strip()
        return run_dir if os.path.isdir(run_dir) else None

    def learn(self, model: BaseAlgorithm) -> None:
        if not self.continue_training or self.algo == "ars":
            self._log_to_new_tensorboard_run(model)
            super().learn(model)
            return
        start = model.num_timesteps
        if checkpoint_files(self.trained_agent) is not None:
            # an interrupted run: go on up to the total number of steps
            n_steps = self.n_timesteps - start
            if n_steps <= 0:
                print(f"The checkpoint has {start} steps, n_timesteps is {self.n_timesteps}: nothing left to train")
                return
        else:
            n_steps = self.n_timesteps
        print(f"Continuing training from step {start} to step {start + n_steps}")
        run_dir = self._tensorboard_run_to_continue()
        if run_dir is not None and not TensorBoardHistory(run_dir).claim_resume(start):
            print(
                f"TensorBoard run {run_dir} already holds steps after {start} (it was resumed from this step before, or "
                "holds a later checkpoint): going on in a new TensorBoard run"
            )
            run_dir = None
        if run_dir is not None:
            self._log_to(model, run_dir)
            print(f"Continuing TensorBoard run {run_dir}")
        else:
            new_run = self._log_to_new_tensorboard_run(model)
            if new_run is not None:
                TensorBoardHistory(new_run).claim_resume(start)
                print(f"New TensorBoard run {new_run} from step {start}")
        # rl-zoo's learn() trains self.n_timesteps steps with a fresh step count: n_steps more, with the count kept
        n_timesteps, self.n_timesteps = self.n_timesteps, n_steps
        try:
            super().learn(_ContinuedModel(model))  # type: ignore[arg-type]
        finally:
            self.n_timesteps = n_timesteps

    # --- hyperparameter optimisation ------------------------------------------------------------------------------

    def hyperparameters_optimization(self) -> None:
        with contextlib.ExitStack() as stack:
            if self.storage is not None and not self.storage.endswith(".log"):
                # a database URL: Optuna's storage with a heartbeat (rl-zoo passes the URL, which gets none); rl-zoo's
                # optimisation takes `optuna` from its module's namespace and has no other hook
                optuna_module = _OptunaWithStorage(
                    lambda url: database_storage(url, self.storage_heartbeat, self.storage_retries)
                )
                stack.enter_context(scoped_items(vars(rl_zoo3.exp_manager), {"optuna": optuna_module}))
            self._optimize_with_merged_policy_kwargs()

    def _optimize_with_merged_policy_kwargs(self) -> None:
        base = self._hyperparams.get("policy_kwargs")
        if not (isinstance(base, dict) and base):
            super().hyperparameters_optimization()
            return
        sampler = HYPERPARAMS_SAMPLER[self.algo]

        def merged_sampler(*args: Any) -> dict[str, Any]:
            sampled = sampler(*args)
            if isinstance(sampled.get("policy_kwargs"), dict):
                sampled["policy_kwargs"] = deep_merge(base, sampled["policy_kwargs"])
            return sampled

        # rl-zoo's objective() takes the sampler from this table and has no other hook: swapped for this study only
        with scoped_items(HYPERPARAMS_SAMPLER, {self.algo: merged_sampler}):
            super().hyperparameters_optimization()

    def _configured_policy_kwargs(self) -> dict[str, Any]:
        """The configuration file's ``policy_kwargs`` for this environment, evaluated as rl-zoo does."""
        if not self.config.endswith((".yml", ".yaml")):
            return {}
        with open(self.config) as file:
            hyperparams = yaml.safe_load(file).get(self.env_name.gym_id, {})
        return dict(evaluate_hyperparams(hyperparams).get("policy_kwargs") or {})

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        params = super().load_trial(with_installed_driver(storage), study_name, trial_id, convert)
        if convert and isinstance(params.get("policy_kwargs"), dict):
            params["policy_kwargs"] = deep_merge(self._configured_policy_kwargs(), params["policy_kwargs"])
        return params
