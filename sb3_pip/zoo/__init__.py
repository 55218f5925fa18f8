"""
The rl-zoo bridge: PIP and CACLA in the tooling of `RL Baselines3 Zoo <https://github.com/DLR-RM/rl-baselines3-zoo>`_.

:func:`register` puts the algorithms of sb3-pip into rl-zoo's tables (``rl_zoo3.ALGOS``, the Optuna samplers and
converters) and the names the bundled configurations use (``RBFFeaturesExtractor`` ...) into the namespaces in which
rl-zoo evaluates ``policy_kwargs`` strings. :func:`config_path` gives a bundled configuration (Table I of Wulur et al.,
2021 for CACLA and TD3 and in ``pip_paper``; PIP's measured settings in ``pip``). The command line tool ``sb3-pip``
(:mod:`sb3_pip.cli`) calls both before it hands over to rl-zoo.
"""

from sb3_pip.zoo.config_paths import BUNDLED_ALGOS, BUNDLED_CONFIGS, config_path
from sb3_pip.zoo.registration import ZOO_NAMES, register

__all__ = ["BUNDLED_ALGOS", "BUNDLED_CONFIGS", "ZOO_NAMES", "config_path", "register"]
