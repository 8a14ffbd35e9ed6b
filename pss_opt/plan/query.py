"""Planning queries: what a user asks for, checked and turned into group indices.

A task names the target configuration of one body (Algorithm 2, step 1: k* and y*). Users
phrase it with observation names (``{"ball.x": 1.9}``, names from
``world.observation_names``) or as ``(indices, values)`` into **y**; either way it must
cover exactly the variables of one learned group. Names are translated here, at the API
boundary; the planner itself sees indices only.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, UnknownNameError

__all__ = ["Target", "resolve_target"]


@dataclass(frozen=True, eq=False)
class Target:
    """A checked target: group k* and its configuration y* in the group's index order.

    Attributes
    ----------
    group : int
        k*, the index of the learned group (body) to move.
    indices : tuple of int
        The group's indices into **y** (sorted, as in ``ModeStructure.groups``).
    values : ndarray, shape (len(indices),)
        y*^(k*), aligned with ``indices``.
    """

    group: int
    indices: tuple[int, ...]
    values: np.ndarray

    def error(self, y: np.ndarray) -> float:
        """‖y^(k*) − y*‖, the distance the stopping rule of Algorithm 2 step 5 tests."""
        return float(np.linalg.norm(y[list(self.indices)] - self.values))


def resolve_target(target, groups: Sequence[Sequence[int]], observation_dim: int, *,
                   names: Sequence[str] | None = None) -> Target:
    """Check a target and find its group.

    Parameters
    ----------
    target : mapping name → value, or ``(indices, values)``
        Names need ``names`` (the world's ``observation_names``).
    groups : the learned groups (indices into **y**).
    observation_dim : size of **y**.
    names : observation names of **y**, optional.

    Raises
    ------
    UnknownNameError
        A name that is not an observation name (the message lists them).
    InvalidInputError
        Wrong shapes, NaN/inf, repeated or out-of-range indices, and a target that is not
        exactly one group's variables (a partial body, or coordinates of several bodies).
    """
    indices, values = _as_pairs(target, observation_dim, names)
    label = (lambda a: repr(names[a])) if names is not None else (lambda a: f"y[{a}]")
    owner = {a: g for g, members in enumerate(groups) for a in members}
    unknown = [a for a in indices if a not in owner]
    if unknown:
        raise InvalidInputError(f"{', '.join(label(a) for a in unknown)} belong(s) to no "
                                f"learned body (never moved during exploration); it cannot "
                                f"be a target")
    touched = sorted({owner[a] for a in indices})
    if len(touched) > 1:
        bodies = "; ".join(", ".join(label(a) for a in groups[g]) for g in touched)
        raise InvalidInputError(f"a target must be the configuration of one body, but it "
                                f"names variables of {len(touched)} bodies ({bodies}); give "
                                f"one body's variables only (variables that exploration saw "
                                f"move apart are learned as separate bodies, e.g. the x and y "
                                f"of a box whose faces lie along the axes)")
    group = touched[0]
    members = tuple(int(a) for a in groups[group])
    if sorted(indices) != sorted(members):
        missing = [a for a in members if a not in indices]
        raise InvalidInputError(f"a target must give every variable of its body; add "
                                f"{', '.join(label(a) for a in missing)} (the body has "
                                f"{', '.join(label(a) for a in members)})")
    order = {a: n for n, a in enumerate(indices)}
    aligned = np.array([values[order[a]] for a in members], dtype=float)
    aligned.setflags(write=False)
    return Target(group, members, aligned)


def _as_pairs(target, observation_dim: int, names) -> tuple[list[int], np.ndarray]:
    if isinstance(target, Mapping):
        if names is None:
            raise InvalidInputError("a target given by names needs the observation names; "
                                    "pass (indices, values) or use Planner.execute(world, ...)")
        position = {n: a for a, n in enumerate(names)}
        for name in target:
            if name not in position:
                raise UnknownNameError("observation name", name, names)
        indices = [position[n] for n in target]
        raw = list(target.values())
    elif isinstance(target, tuple | list) and len(target) == 2:
        raw_idx = np.asarray(target[0])
        if raw_idx.ndim != 1 or not np.issubdtype(raw_idx.dtype, np.integer):
            raise InvalidInputError(f"target indices must be a 1-D sequence of integers, got "
                                    f"{target[0]!r}")
        indices = [int(a) for a in raw_idx]
        raw = target[1]
    else:
        raise InvalidInputError(f"target must be a mapping name -> value or a pair "
                                f"(indices, values), got {type(target).__name__}")
    try:
        values = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"target values must be numbers, got {raw!r}") from None
    if values.ndim != 1 or len(values) != len(indices):
        raise InvalidInputError(f"target needs one value per index: {len(indices)} indices "
                                f"but values of shape {values.shape}")
    if len(indices) == 0:
        raise InvalidInputError("target is empty; give the configuration of one body")
    if not np.all(np.isfinite(values)):
        raise InvalidInputError(f"target values must be finite, got {values.tolist()}")
    if len(set(indices)) != len(indices):
        raise InvalidInputError(f"target indices must not repeat, got {indices}")
    if any(not 0 <= a < observation_dim for a in indices):
        raise InvalidInputError(f"target indices must lie in [0, {observation_dim}), got "
                                f"{indices}")
    return indices, values
