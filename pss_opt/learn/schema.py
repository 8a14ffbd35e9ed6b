"""The body schema: everything the learner found, in one immutable object."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .log import ExplorationLog
from .modes import ModeStructure
from .motion_map import MotionMap

__all__ = ["BodySchema", "GroupMap", "FORMAT", "VERSION"]

FORMAT = "pss_opt.BodySchema"
VERSION = 2  # 2: MotionMap has min_spread (a version-1 file reads as min_spread=None)
OLDEST = 1  # the oldest version this code reads


@dataclass(frozen=True, eq=False)
class GroupMap:
    """Motion map G_{k,ℓ} (Eq. 3.14–3.17): how group ``cause`` moves group ``effect``."""

    cause: int
    effect: int
    map: MotionMap


@dataclass(frozen=True, eq=False)
class BodySchema:
    """What :func:`pss_opt.learn` learned from θ, actions and observations alone.

    Attributes
    ----------
    observation_dim, n_joints : sizes of **y** and θ.
    seed : the seed the schema was learned with.
    log : the exploration log (θ, Δθ, **y**, resets).
    modes : groups, mode chains, tips and transitions (section 3.2).
    kinematics : G_{θ,hand}, the learned map between θ and the hand group (section 3.4).
    motion_maps : G_{k,ℓ} for every pair of groups observed in contact (section 3.4).
    boundaries : the mode boundaries F_ij and their curves z_ij(s) (sections 3.3, 3.5).
    reachable : the reachable regions (section 3.6), or None before that stage.
    info : timings and counters of the learning run (JSON-able scalars).
    """

    observation_dim: int
    n_joints: int
    seed: int
    log: ExplorationLog
    modes: ModeStructure
    kinematics: MotionMap
    motion_maps: tuple[GroupMap, ...] = ()
    boundaries: tuple[Any, ...] = ()
    reachable: Any = None
    info: Mapping[str, Any] = field(default_factory=dict)

    @property
    def hand_indices(self) -> tuple[int, ...]:
        """Indices into **y** of the hand group (group 0: the first to move)."""
        return self.modes.groups[0]

    @property
    def exploration_steps(self) -> int:
        return self.log.steps

    def motion_map(self, cause: int, effect: int) -> MotionMap:
        """G_{cause, effect}; ``cause = -1`` is θ (the arm's own kinematics)."""
        if cause == -1 and effect == 0:
            return self.kinematics
        for gm in self.motion_maps:
            if (gm.cause, gm.effect) == (cause, effect):
                return gm.map
        from ..errors import InvalidInputError

        raise InvalidInputError(f"no motion map from group {cause} to group {effect} was "
                                f"learned; learned pairs: "
                                f"{[(g.cause, g.effect) for g in self.motion_maps]}")

    def save(self, path: str | Path) -> Path:
        """Write the schema to ``path`` (npz arrays + JSON metadata, no pickle)."""
        from .store import save

        return save(self, path, kind=FORMAT, version=VERSION)

    @classmethod
    def load(cls, path: str | Path) -> BodySchema:
        """Read a schema written by :meth:`save`; a foreign, truncated or newer file
        raises :class:`pss_opt.SchemaFileError`."""
        from .store import load

        obj = load(path, kind=FORMAT, version=VERSION, oldest=OLDEST)
        if not isinstance(obj, cls):
            from ..errors import SchemaFileError

            raise SchemaFileError(f"{path}: holds a {type(obj).__name__}, not a BodySchema")
        return obj
