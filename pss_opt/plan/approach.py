"""Reaching a contact the way exploration reached it: an observed onset and its hand path.

A body stuck to the hand at a grip that differs per episode (case 3's L) has more
coordinates than the hand, so its poses under one grip form a manifold of the arm's
dimension, and a subgoal z_ij(s†) on the boundary into the next mode (a pose seen under
another grip) is in general not on it. What the robot does know is how it once got there:
every observed onset of the mode in the exploration log comes with the hand path that led
to it from an episode start. Where the bodies are now as they were at that start, following
the same hand path reproduces the same grip and the same contact (the world is the one the
log was recorded in), which is how exploration itself aims at a boundary (section 4,
procedure 5: "the robot first aims the first subgoal … and then the second subgoal").
Where the arm is also where it was (same θ), the recorded Δθ themselves are replayed, for
as long as every observation stays within the tolerance of the record: the hand's path
followed by the learned kinematics (Eq. 3.14) is a few millimetres off the record, and the
grip the tool pivots to on first contact depends on exactly where the hand meets it.

Everything here sees arrays only: the log's θ, Δθ and **y** and the learned modes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError
from ..learn.log import waypoints
from ..opt._base import as_finite_array, frozen

__all__ = ["RecordedApproach", "recorded_approach"]

_SPACING = 0.2  # distance between the thinned waypoints of a recorded hand path
_CLOSE = 4  # last samples of the path kept as waypoints (the way into the contact)


@dataclass(frozen=True, eq=False)
class RecordedApproach:
    """An observed onset of a mode and the hand path that led to it.

    Attributes
    ----------
    onset : int
        Sample of the exploration log that is the first one in the mode.
    start : int
        First sample of that episode.
    waypoints : ndarray (n, dim hand)
        The recorded hand path from ``start`` to ``onset``, thinned; the last
        ``close`` of them are approached slowly.
    close : int
        How many of the last waypoints are the way into the contact.
    heading : ndarray (dim hand,)
        Unit direction of the hand's last recorded step into the contact.
    cosine : float
        Cosine between the tip's motion in the onset step and the direction to the
        target (why this onset was chosen).
    theta : ndarray (N,)
        θ at the episode's start.
    actions : ndarray (n_steps, N)
        The recorded Δθ from ``start`` to ``onset``.
    states : ndarray (n_steps + 1, L_o)
        The recorded **y** from ``start`` to ``onset``: a replay checks against them.
    """

    onset: int
    start: int
    waypoints: np.ndarray
    close: int
    heading: np.ndarray
    cosine: float
    theta: np.ndarray
    actions: np.ndarray
    states: np.ndarray

    def __post_init__(self):
        for name in ("waypoints", "heading", "theta", "actions", "states"):
            object.__setattr__(self, name, frozen(getattr(self, name), float))


def recorded_approach(log, modes, y: np.ndarray, mode: int, target: np.ndarray, *,
                      tolerance: float) -> RecordedApproach | None:
    """The observed onset of ``mode`` to follow from ``y`` toward ``target``.

    Candidates are the onsets of ``mode`` (transitions into it from a shorter chain, the
    first in their episode) of episodes that started with every body but the hand within
    ``tolerance`` of where it is now, whose tip was still there just before the contact.
    Among them the one whose onset step (the first in contact, the last a replay
    reproduces) moved the tip most toward ``target`` (a contact whose normal points the
    way the body has to go) is chosen; None without a candidate.

    Parameters
    ----------
    log : ExplorationLog
    modes : ModeStructure
    y : (L_o,) the observation now.
    mode : the mode to enter (its chain's tip is the body to move).
    target : (dim tip,) where the tip is to go, in its group's index order.
    tolerance : distance within which a body counts as where it was.
    """
    if not (isinstance(mode, int | np.integer) and 0 <= mode < len(modes.modes)):
        raise InvalidInputError(f"mode must be one of the {len(modes.modes)} learned modes, "
                                f"got {mode!r}")
    Y = np.asarray(log.y, float)
    y = as_finite_array(y, "y", ndim=1, shape=(Y.shape[1],))
    chain = modes.modes[mode]
    hand, tip = list(modes.groups[chain[0]]), list(modes.groups[chain[-1]])
    target = as_finite_array(target, "target", ndim=1, shape=(len(tip),))
    if not (np.isfinite(tolerance) and tolerance >= 0):
        raise InvalidInputError(f"tolerance must be a non-negative number, got {tolerance!r}")
    others = np.setdiff1d(np.arange(len(y)), hand)
    onsets = np.array([tr.t for tr in modes.transitions
                       if tr.target == mode and len(modes.modes[tr.source]) < len(chain)],
                      dtype=int)
    if not len(onsets):
        return None
    start_of = log.episode_start
    starts = start_of[onsets]
    seen = np.concatenate([[0], np.cumsum(np.asarray(modes.mode_of) == mode)])
    first = seen[onsets] == seen[starts]  # no earlier sample of the episode in the mode
    like = first & (np.linalg.norm(Y[starts][:, others] - y[others], axis=1) <= tolerance) \
        & (np.linalg.norm(Y[onsets - 1][:, tip] - y[tip], axis=1) <= tolerance)
    onsets, starts = onsets[like], starts[like]
    if not len(onsets):
        return None
    move = Y[onsets][:, tip] - Y[onsets - 1][:, tip]
    way = target - y[tip]
    cosine = (move @ way) / np.maximum(np.linalg.norm(move, axis=1)
                                       * max(float(np.linalg.norm(way)), 1e-300), 1e-300)
    k = int(np.argmax(cosine))
    onset, start = int(onsets[k]), int(starts[k])
    path = Y[start:onset + 1][:, hand]
    close = min(_CLOSE, len(path) - 1)
    heading = path[-1] - path[-2] if len(path) > 1 else np.zeros(len(hand))
    norm = float(np.linalg.norm(heading))
    heading = heading / norm if norm > 0 else heading
    return RecordedApproach(onset, start, waypoints(path, _SPACING, max(close, 1)),
                            max(close, 1), heading, float(cosine[k]), log.theta[start],
                            log.action[start + 1:onset + 1], Y[start:onset + 1])
