"""Test helpers: hand-computed planar kinematics and scripted arm motions."""

from __future__ import annotations

import numpy as np


def planar_fk(theta, lengths, base=(0.0, 0.0)):
    """Hand position of a planar chain, by hand: Σ l_i (cos Σθ, sin Σθ)."""
    angles = np.cumsum(theta)
    return np.asarray(base) + np.array([np.sum(lengths * np.cos(angles)),
                                        np.sum(lengths * np.sin(angles))])


def planar_jacobian(theta, lengths):
    """∂hand/∂θ by hand: column j sums the links from j on."""
    angles = np.cumsum(theta)
    n = len(theta)
    J = np.zeros((2, n))
    for j in range(n):
        J[0, j] = -np.sum(lengths[j:] * np.sin(angles[j:]))
        J[1, j] = np.sum(lengths[j:] * np.cos(angles[j:]))
    return J


def ik2(point, base, l1, l2, elbow: float = -1.0):
    """Two-link inverse kinematics; ``elbow=-1`` gives θ2 < 0 (the problems' branch)."""
    d = np.asarray(point, float) - np.asarray(base, float)
    r2 = d @ d
    c2 = np.clip((r2 - l1**2 - l2**2) / (2 * l1 * l2), -1.0, 1.0)
    t2 = elbow * np.arccos(c2)
    t1 = np.arctan2(d[1], d[0]) - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2))
    return np.array([t1, t2])


def move_hand(world, point, *, step: float = 0.004, record=None):
    """Drive the hand along a straight line to ``point`` in small IK steps."""
    l1, l2 = world.arm.link_lengths
    start = world.hand_position()
    n = max(1, int(np.ceil(np.linalg.norm(np.asarray(point) - start) / step)))
    for k in range(1, n + 1):
        goal = ik2(start + (np.asarray(point) - start) * k / n, world.arm.base, l1, l2)
        y = world.step(goal - world.theta)
        if record is not None:
            record(world, y)
    return world.hand_position()


def coordinate(world, name: str) -> float:
    """One named coordinate of the true observation."""
    return float(world.true_observation()[world.observation_names.index(name)])


def tip_positions(log, names, body, columns, quiet=()):
    """Positions of ``body`` (in ``columns`` order, by ground-truth names) in the logged
    steps where it moved and the bodies in ``quiet`` did not: where a chain took it."""

    def moved(who):
        y = log.y[:, [i for i, n in enumerate(names) if n.startswith(who + ".")]]
        out = np.zeros(len(y), dtype=bool)
        out[1:] = np.any(np.abs(np.diff(y, axis=0)) > 1e-9, axis=1) & ~log.starts[1:]
        return out

    tip = moved(body)
    for other in quiet:
        tip &= ~moved(other)
    return log.y[tip][:, [list(names).index(c) for c in columns]]


def group_of(world, modes, body: str) -> int:
    """The learned group holding ``body``'s coordinates (by ground-truth names)."""
    names = world.observation_names
    return next(g for g, idx in enumerate(modes.groups) if names[idx[0]].startswith(body + "."))
