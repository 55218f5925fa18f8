"""The world model's parts by name: a new part is a file with a :class:`~sb3_pip.common.world_model.WorldModelPart`
subclass and a line here."""

from __future__ import annotations

from sb3_pip.common.world_model.base import WorldModelPart
from sb3_pip.common.world_model.dynamics import DynamicsPart
from sb3_pip.common.world_model.novelty import NoveltyPart
from sb3_pip.common.world_model.policy_prior import PolicyPriorPart
from sb3_pip.common.world_model.reward import RewardPart
from sb3_pip.common.world_model.termination import TerminationPart

__all__ = ["PARTS", "get_part_class"]

#: every part by its name (``WorldModelPart.name``)
PARTS: dict[str, type[WorldModelPart]] = {
    part.name: part for part in (DynamicsPart, RewardPart, NoveltyPart, TerminationPart, PolicyPriorPart)
}


def get_part_class(name: str) -> type[WorldModelPart]:
    """The part class registered under ``name`` (a ``ValueError`` naming the registered ones otherwise)."""
    if name not in PARTS:
        raise ValueError(f"No world-model part is named {name!r}: the parts are {', '.join(sorted(PARTS))}.")
    return PARTS[name]
