"""The exploration log (the only record of the world the learner ever sees) and the
following of the hand paths recorded in it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError
from ..opt._base import frozen

__all__ = ["ExplorationLog", "path_steps", "waypoints"]


@dataclass(frozen=True, eq=False)
class ExplorationLog:
    """Arrays recorded while exploring, one row per sample.

    Attributes
    ----------
    theta : (T, N) joint angles θ after the step that produced the sample.
    action : (T, N) the commanded Δθ of that step (zeros on the first sample of an episode).
    y : (T, L_o) the observation vector **y**.
    starts : (T,) bool, True on the first sample of each episode (after a reset).
    stage : (T,) int, which schedule stage produced the sample.
    """

    theta: np.ndarray
    action: np.ndarray
    y: np.ndarray
    starts: np.ndarray
    stage: np.ndarray

    def __post_init__(self):
        for name in ("theta", "action", "y", "starts", "stage"):
            object.__setattr__(self, name, frozen(getattr(self, name)))

    def __len__(self) -> int:
        return len(self.y)

    @property
    def steps(self) -> int:
        """Number of actions taken (samples that are not episode starts)."""
        return int(np.count_nonzero(~self.starts))

    @property
    def episode_start(self) -> np.ndarray:
        """(T,) int: index of the first sample of the episode each sample belongs to."""
        return np.maximum.accumulate(np.where(self.starts, np.arange(len(self)), 0))

    def concat(self, other: ExplorationLog) -> ExplorationLog:
        return ExplorationLog(*(np.concatenate([getattr(self, f), getattr(other, f)])
                                for f in ("theta", "action", "y", "starts", "stage")))


def waypoints(path: np.ndarray, spacing: float, approach: int) -> np.ndarray:
    """A recorded path thinned to points ``spacing`` apart, keeping its last ``approach``
    samples (the way into a contact is followed closely, the way there loosely; all of a
    path no longer than ``approach``)."""
    path = np.asarray(path, float)
    if path.ndim != 2 or len(path) < 1 or approach < 1:
        raise InvalidInputError(f"waypoints needs a path of at least one point and "
                                f"approach >= 1; got shape {path.shape}, approach={approach!r}")
    kept, last = [], path[0]
    for point in path[1:-approach]:
        if np.linalg.norm(point - last) >= spacing:
            kept.append(point)
            last = point
    return np.array(kept + list(path[-approach:]))


def path_steps(points: np.ndarray, close: int, *, fast: float, slow: float,
               per_point: int = 5):
    """Hand displacements that follow ``points``: a generator to which the hand's
    position is sent and which answers with the next Δhand, ``fast`` long toward the
    points before the last ``close`` and ``slow`` long along those, at most ``per_point``
    steps at each point and none at a point nearer than slow / 2; it stops after the last.

    Prime it with ``next`` first. Exploration (reaching a recorded onset) and the planner
    (:mod:`pss_opt.plan.approach`) follow recorded paths with it.
    """
    hand = yield None
    for n, point in enumerate(points):
        speed = slow if n >= len(points) - close else fast
        for _ in range(per_point):
            error = point - hand
            distance = float(np.linalg.norm(error))
            if distance < 0.5 * slow:
                break
            hand = yield error * min(1.0, speed / distance)
