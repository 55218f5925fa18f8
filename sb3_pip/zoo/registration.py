"""
Put sb3-pip's algorithms and Optuna samplers into rl-zoo's tables (before rl-zoo parses ``--algo``), and evaluate
``policy_kwargs`` strings with sb3-pip's names.
"""

from __future__ import annotations

import contextlib
import importlib
import warnings
from collections.abc import Iterator
from typing import Any

import sb3_pip.common.planners as planners
from sb3_pip.cacla import CACLA, CACLAPolicy
from sb3_pip.common.features import RBFFeaturesExtractor
from sb3_pip.pip import PIP, PIPPolicy
from sb3_pip.zoo import samplers
from sb3_pip.zoo.scoped import scoped_items

# Names the bundled configurations (and ``--hyperparams`` overrides) may use in ``policy_kwargs`` strings, beside rl-zoo's
# own (``nn``, ``th``, ``np`` ...). The planner schedule is ``LinearSchedule``: rl-zoo's ``linear_schedule`` is another
# function (learning rates) and keeps its name.
ZOO_NAMES: dict[str, Any] = {
    "sb3_pip": importlib.import_module("sb3_pip"),
    "RBFFeaturesExtractor": RBFFeaturesExtractor,
    "PIP": PIP,
    "PIPPolicy": PIPPolicy,
    "CACLA": CACLA,
    "CACLAPolicy": CACLAPolicy,
    "PSOPlanner": planners.PSOPlanner,
    "CEMPlanner": planners.CEMPlanner,
    "MPPIPlanner": planners.MPPIPlanner,
    "LinearSchedule": planners.LinearSchedule,
}

# The keys of a configuration whose string values rl-zoo evaluates as Python (``ExperimentManager._preprocess_hyperparams``).
EVALUATED_KEYS = ("policy_kwargs", "replay_buffer_class", "replay_buffer_kwargs")


def register() -> list[str]:
    """
    Register sb3-pip with rl-zoo: ``pip`` and ``cacla`` in ``rl_zoo3.ALGOS``, their Optuna samplers in
    ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER`` and ``HYPERPARAMS_CONVERTER`` (rl-zoo's way of adding algorithms).
    Importing ``sb3_pip`` has registered the environments. Calling it again is harmless. rl-zoo's own namespaces are
    left alone: :func:`evaluate_hyperparams` evaluates configurations with sb3-pip's names.

    :return: the registered algorithm names
    """
    import rl_zoo3
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER

    algos: dict[str, type] = {"pip": PIP, "cacla": CACLA}
    rl_zoo3.ALGOS.update(algos)
    HYPERPARAMS_SAMPLER.update(pip=samplers.sample_pip_params, cacla=samplers.sample_cacla_params)
    HYPERPARAMS_CONVERTER.update(pip=samplers.convert_pip_params, cacla=samplers.convert_cacla_params)
    return list(algos)


def zoo_namespace() -> dict[str, Any]:
    """
    The names a configuration's ``policy_kwargs`` string can use: those rl-zoo evaluates it with (the namespace of
    ``rl_zoo3.exp_manager``: ``nn``, ``th``, ``np`` ...) and :data:`ZOO_NAMES`. A new dict: nothing is added to rl-zoo.
    """
    import rl_zoo3.exp_manager

    return {**vars(rl_zoo3.exp_manager), **ZOO_NAMES}


def evaluate_hyperparams(hyperparams: dict[str, Any]) -> dict[str, Any]:
    """
    A copy of ``hyperparams`` (one environment's section of an rl-zoo configuration) with the string values that rl-zoo
    evaluates as Python (:data:`EVALUATED_KEYS`: ``policy_kwargs`` ...) evaluated in :func:`zoo_namespace`.

    :param hyperparams: the section, e.g. ``yaml.safe_load(open(config_path("pip")))["SparsePendulum-v0"]``
    :return: the section with those values as Python objects
    """
    evaluated = dict(hyperparams)
    namespace: dict[str, Any] | None = None
    for key in EVALUATED_KEYS:
        if isinstance(evaluated.get(key), str):
            namespace = namespace if namespace is not None else zoo_namespace()
            evaluated[key] = eval(evaluated[key], dict(namespace))
    return evaluated


@contextlib.contextmanager
def command_line_names() -> Iterator[None]:
    """
    :data:`ZOO_NAMES` in ``rl_zoo3.utils`` for the length of the ``with`` block, where rl-zoo's ``StoreDict`` evaluates
    the values of ``--hyperparams`` and ``--env-kwargs`` (``-params policy_kwargs:"dict(...RBFFeaturesExtractor...)"``);
    a name rl-zoo defines itself stays rl-zoo's. Removed again afterwards.
    """
    import rl_zoo3.utils

    namespace = vars(rl_zoo3.utils)
    names = {}
    for name, value in ZOO_NAMES.items():
        if namespace.get(name, value) is not value:
            warnings.warn(f"rl_zoo3.utils already defines {name!r}: sb3-pip leaves it as it is.", stacklevel=3)
        else:
            names[name] = value
    # rl-zoo parses these arguments with eval() in rl_zoo3.utils and takes no namespace: the one patch left, scoped
    with scoped_items(namespace, names):
        yield
