"""Test helpers: hand-computed planar kinematics and scripted arm motions."""

from __future__ import annotations

import fcntl
import functools
import os
import warnings
from pathlib import Path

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


TRUE_CHAINS = {"case1": {("hand",), ("hand", "box"), ("hand", "box", "ball")},
               "case2": {("hand",), ("hand", "ball")},
               "case3": {("hand",), ("hand", "tool"), ("hand", "tool", "ball")}}


def named_chains(schema, world) -> set[tuple[str, ...]]:
    """The learned chains, translated to body names through the test's ground truth."""
    names = world.observation_names
    return {tuple(names[schema.modes.groups[g][0]].split(".")[0] for g in chain)
            for chain in schema.modes.modes}


def group_of(world, modes, body: str) -> int:
    """The learned group holding ``body``'s coordinates (by ground-truth names)."""
    names = world.observation_names
    return next(g for g, idx in enumerate(modes.groups) if names[idx[0]].startswith(body + "."))


def learned_schema(case: str, seed: int = 0, runs: int | None = None):
    """``pss.learn(load_problem(case), seed=seed, runs=runs)`` (warnings off), learned once
    per test session: test files and xdist workers share it through a schema file in
    ``PSS_TEST_SCHEMAS`` (conftest.py), which learning's determinism and the exact save /
    load round trip make the same schema. ``runs=None``: the problem file's."""
    import pss_opt as pss

    return _learned(case, seed, pss.load_problem(case).runs if runs is None else runs)


@functools.cache
def _learned(case: str, seed: int, runs: int):
    import pss_opt as pss

    folder = Path(os.environ["PSS_TEST_SCHEMAS"])
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{case}-seed{seed}-runs{runs}.schema"
    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one worker learns, the other waits and loads
        if path.exists():
            return pss.BodySchema.load(path)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            schema = pss.learn(pss.load_problem(case), seed=seed, runs=runs, progress=False)
        partial = schema.save(folder / f"{path.stem}.partial")
        os.replace(partial, path)
        return schema
