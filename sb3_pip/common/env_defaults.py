"""What an environment's attributes fill in for PIP and CACLA: the critic's default features."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from sb3_pip.common.coordinates import env_hint
from sb3_pip.common.features import NormalizedFeaturesExtractor, RBFFeaturesExtractor

__all__ = ["RBF_KEYS", "default_features_kwargs", "env_attr"]

#: ``features_extractor_kwargs`` keys that ask for the RBF grid
RBF_KEYS = ("n_centers", "low", "high", "max_features")


def env_attr(env: VecEnv | None, name: str, default: Any = None) -> Any:
    """
    Attribute ``name`` of the first env of a VecEnv (through its wrappers), or ``default`` when the envs lack it.

    Asks ``has_attr`` first: ``get_attr`` of a missing attribute ends the worker of a ``SubprocVecEnv``.
    """
    if env is None or not env.has_attr(name):
        return default
    return env.get_attr(name, indices=[0])[0]


def default_features_kwargs(
    policy_kwargs: dict[str, Any], env: VecEnv | None, default_class: type = NormalizedFeaturesExtractor
) -> dict[str, Any]:
    """
    The critic's features, where ``policy_kwargs`` does not name a ``features_extractor_class``:

    - the paper's RBF grid when the user asks for it (``features_extractor_kwargs`` with ``n_centers``, ``low``,
      ``high`` or ``max_features``) or the environment declares one (its ``rbf_n_centers`` attribute: the paper's sizes
      for the sparse environments, which then fill in ``n_centers``; not through a wrapper that changes the
      observations, :func:`~sb3_pip.common.coordinates.env_hint`);
    - otherwise ``default_class``: standardised observations
      (:class:`~sb3_pip.common.features.NormalizedFeaturesExtractor`), which suit any 1-D ``Box``, bounded or not.

    With ``features_extractor_class=RBFFeaturesExtractor`` and no ``n_centers``, the environment's ``rbf_n_centers`` is
    filled in too.

    :param policy_kwargs: the algorithm's ``policy_kwargs`` (not modified: the user's dict may serve other models)
    :param env: the (vectorized) environment, or ``None``
    :param default_class: the features where nothing asks for the RBF grid
    :return: a copy of ``policy_kwargs`` naming its ``features_extractor_class`` (and the RBF grid's ``n_centers``)
    """
    features_kwargs = dict(policy_kwargs.get("features_extractor_kwargs") or {})
    features_class = policy_kwargs.get("features_extractor_class")
    n_centers = None
    if "n_centers" not in features_kwargs:
        hint = "the RBF grid's centres per dimension: features_extractor_kwargs=dict(n_centers=...)"
        n_centers = env_hint(env, "rbf_n_centers", hint)
    if features_class is None:
        wants_rbf = n_centers is not None or any(key in features_kwargs for key in RBF_KEYS)
        features_class = RBFFeaturesExtractor if wants_rbf else default_class
    if features_class is RBFFeaturesExtractor and n_centers is not None:
        features_kwargs["n_centers"] = tuple(n_centers)
    return {**policy_kwargs, "features_extractor_class": features_class, "features_extractor_kwargs": features_kwargs}
