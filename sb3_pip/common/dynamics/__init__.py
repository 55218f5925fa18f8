"""
Dynamics models ``M(s, a) -> s'`` the planner unrolls, and their training.

* :mod:`~sb3_pip.common.dynamics.base`: the contract every model honours (prediction, ensembles, training, saving)
  and :func:`check_dynamics_module`, which checks a user's module against it;
* :mod:`~sb3_pip.common.dynamics.delta`: :class:`DeltaDynamics`, the base of the learned models (normalised deltas,
  angle pairs kept on their circle, the clamp to the observation box, losses);
* :mod:`~sb3_pip.common.dynamics.model_file`: the model file, plain data and tensors read without running code
  (:func:`convert_dynamics_file` rewrites a file of the earlier pickled format);
* the models: :class:`LearnedDynamics` (one MLP, the paper's), :class:`EnsembleDynamics` (``n_members`` MLPs batched
  as one module) and :class:`PerfectDynamics` (the environment's own ``transition``);
* :mod:`~sb3_pip.common.dynamics.trainer`: :class:`DynamicsTrainer`, the pretraining fit and the online updates with
  a held-out split (:func:`held_out_split`) and early stopping;
* :mod:`~sb3_pip.common.dynamics.registry`: the models by name, :func:`load_dynamics` and :func:`make_dynamics`.
"""

from sb3_pip.common.dynamics.base import (
    TRAINABLE_ENSEMBLE_MEMBERS,
    TRAINABLE_MEMBERS,
    BoxModule,
    Transition,
    check_dynamics_module,
    is_ensemble,
    is_trainable,
    step_by_step,
    unroll,
)
from sb3_pip.common.dynamics.delta import DeltaDynamics, check_angle_pairs
from sb3_pip.common.dynamics.ensemble import EnsembleDynamics
from sb3_pip.common.dynamics.mlp import LearnedDynamics
from sb3_pip.common.dynamics.model_file import convert_dynamics_file
from sb3_pip.common.dynamics.perfect import PerfectDynamics, get_env_transition
from sb3_pip.common.dynamics.registry import (
    DYNAMICS_CHOICES,
    LEARNED_DYNAMICS,
    LEARNED_DYNAMICS_CLASSES,
    get_dynamics_class,
    load_dynamics,
    make_dynamics,
)
from sb3_pip.common.dynamics.trainer import DynamicsTrainer, FitSchedule, held_out_split, replay_transitions, unscale_actions

__all__ = [
    "DYNAMICS_CHOICES",
    "LEARNED_DYNAMICS",
    "LEARNED_DYNAMICS_CLASSES",
    "TRAINABLE_ENSEMBLE_MEMBERS",
    "TRAINABLE_MEMBERS",
    "BoxModule",
    "DeltaDynamics",
    "DynamicsTrainer",
    "EnsembleDynamics",
    "FitSchedule",
    "LearnedDynamics",
    "PerfectDynamics",
    "Transition",
    "check_angle_pairs",
    "check_dynamics_module",
    "convert_dynamics_file",
    "get_dynamics_class",
    "get_env_transition",
    "held_out_split",
    "is_ensemble",
    "is_trainable",
    "load_dynamics",
    "make_dynamics",
    "replay_transitions",
    "step_by_step",
    "unroll",
    "unscale_actions",
]
