"""
Checkpoints inside a run, so that a run of hours that is stopped (a session's end, a killed job) goes on from its last
checkpoint when it is started again, instead of from its first step.

A run of the ``"sb3"`` trainer saves one at the first end of an episode after each evaluation, after the updates that
followed that step: the model (``model.zip``), its replay buffer (``replay_buffer.pkl``) and ``state.json`` (the run's
settings, its evaluations and training episodes so far, its training seconds). They go in the run's checkpoint folder
(:attr:`~sb3_pip.experiments.specs.RunSpec.checkpoint_folder`, beside its result file), one subfolder per checkpoint,
``state.json`` written last: a subfolder without it is one whose writer was stopped, and is ignored. The runner removes
the folder once the run's record is written.

A resumed run starts a new episode from a fresh reset, and its random streams are seeded again from the run's seed and
the step it resumes at: it goes on from the same model, buffer and counters, but it is not bit for bit the run that was
not stopped.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from sb3_pip.experiments.records import write_json

#: The file of a checkpoint that says it is complete (written last).
STATE_FILE = "state.json"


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

    def save(self, model: Any, state: dict[str, Any]) -> Path:
        """
        Save the model, its replay buffer and ``state`` as a new checkpoint at ``model.num_timesteps``, then remove the
        older ones.

        :param model: an SB3 off-policy algorithm
        :param state: what the trainer needs to go on (JSON-serializable)
        :return: the checkpoint's subfolder
        """
        target = self.folder / f"step{int(model.num_timesteps):012d}"
        shutil.rmtree(target, ignore_errors=True)
        target.mkdir(parents=True)
        model.save(target / "model.zip")
        model.save_replay_buffer(target / "replay_buffer.pkl")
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
