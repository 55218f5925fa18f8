"""
The world model: every learned (or given) model of the environment that PIP plans with, in one place.

* :mod:`~sb3_pip.common.world_model.world_model`: :class:`WorldModel`, which holds the parts, imagines plans
  (:meth:`WorldModel.imagine`), fits every part on the algorithm's schedule (:meth:`WorldModel.update`) and saves
  their optimizers as one piece;
* :mod:`~sb3_pip.common.world_model.base`: :class:`WorldModelPart`, the interface of a part;
* the parts, one file each: :mod:`~sb3_pip.common.world_model.dynamics` (the dynamics model and its trainer),
  :mod:`~sb3_pip.common.world_model.reward` (a learned reward model), :mod:`~sb3_pip.common.world_model.novelty`
  (random network distillation's novelty, an intrinsic reward), :mod:`~sb3_pip.common.world_model.termination`
  (which states end an episode, and the reward of that last step);
* :mod:`~sb3_pip.common.world_model.registry`: the parts by name.
"""

from sb3_pip.common.world_model.base import FitContext, WorldModelPart
from sb3_pip.common.world_model.dynamics import DynamicsPart, split_dynamics_kwargs
from sb3_pip.common.world_model.novelty import NoveltyPart, RNDNovelty
from sb3_pip.common.world_model.registry import PARTS, get_part_class
from sb3_pip.common.world_model.reward import RewardModel, RewardPart
from sb3_pip.common.world_model.termination import TerminationModel, TerminationPart
from sb3_pip.common.world_model.world_model import Imagination, OptimizerGroup, WorldModel

__all__ = [
    "PARTS",
    "DynamicsPart",
    "FitContext",
    "Imagination",
    "NoveltyPart",
    "OptimizerGroup",
    "RNDNovelty",
    "RewardModel",
    "RewardPart",
    "TerminationModel",
    "TerminationPart",
    "WorldModel",
    "WorldModelPart",
    "get_part_class",
    "split_dynamics_kwargs",
]
