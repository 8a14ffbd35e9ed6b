"""The exploration log: the only record of the world the learner ever sees."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ExplorationLog", "waypoints"]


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
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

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
    samples (the way into a contact is followed closely, the way there loosely)."""
    kept, last = [], path[0]
    for point in path[1:-approach]:
        if np.linalg.norm(point - last) >= spacing:
            kept.append(point)
            last = point
    return np.array(kept + list(path[-approach:]))
