"""A tiny numpy-only contact world for the learner's tests (not ``pss_opt.world``).

A planar 2-link arm (links 0.8 + 0.8, base at the origin) with a circular hand of
radius 0.05 babbles with Δθ uniform in ±0.05 rad and is reset every ``reset_every``
steps. Contacts are quasi-static: after each hand move, penetration is removed by
moving the touched object by the minimal displacement, propagated along the chain.

- ``"push2d"``: a ball of radius 0.1 free in the plane, pushed along the centre line.
- ``"chain1d"``: a box (width 0.2) then a ball (radius 0.1) on a floor line. Both are
  tall enough that contact depends on x only; the hand pushes the box, the box the ball
  (chain hand → box → ball). Their constant heights are observed too (never move).

The observation vector is the concatenation [hand, objects...] permuted by a seeded
permutation, with optional Gaussian noise; the log keeps the ground truth for tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LINKS = (0.8, 0.8)
HAND_RADIUS = 0.05
BALL_RADIUS = 0.1
BOX_HALF_WIDTH = 0.1
THETA_LOWER = np.array([-np.pi, 0.3])   # elbow on one side: the inverse map is unique
THETA_UPPER = np.array([np.pi, 2.6])


def fk(theta: np.ndarray) -> np.ndarray:
    """Hand position of the 2-link arm, vectorised over leading axes."""
    theta = np.asarray(theta, dtype=float)
    t1, t12 = theta[..., 0], theta[..., 0] + theta[..., 1]
    return np.stack([LINKS[0] * np.cos(t1) + LINKS[1] * np.cos(t12),
                     LINKS[0] * np.sin(t1) + LINKS[1] * np.sin(t12)], axis=-1)


def jacobian(theta: np.ndarray) -> np.ndarray:
    """∂hand/∂θ, shape (..., 2, 2)."""
    theta = np.asarray(theta, dtype=float)
    t1, t12 = theta[..., 0], theta[..., 0] + theta[..., 1]
    s1, c1 = LINKS[0] * np.sin(t1), LINKS[0] * np.cos(t1)
    s12, c12 = LINKS[1] * np.sin(t12), LINKS[1] * np.cos(t12)
    return np.stack([np.stack([-s1 - s12, -s12], -1), np.stack([c1 + c12, c12], -1)], -2)


def ik(p: np.ndarray) -> np.ndarray:
    """Joint angles (elbow θ2 > 0) that put the hand at ``p``."""
    p = np.asarray(p, dtype=float)
    r2 = np.sum(p**2, axis=-1)
    c2 = (r2 - LINKS[0]**2 - LINKS[1]**2) / (2 * LINKS[0] * LINKS[1])
    t2 = np.arccos(np.clip(c2, -1.0, 1.0))
    t1 = np.arctan2(p[..., 1], p[..., 0]) - np.arctan2(LINKS[1] * np.sin(t2),
                                                        LINKS[0] + LINKS[1] * np.cos(t2))
    return np.stack([t1, t2], axis=-1)


def push_circle(pusher: np.ndarray, body: np.ndarray, distance: float) -> np.ndarray:
    """``body`` moved along the centre line to ``distance`` from ``pusher`` if closer."""
    gap = body - pusher
    r = float(np.hypot(*gap))
    if r >= distance:
        return body
    return pusher + gap * (distance / r)


@dataclass(frozen=True)
class Log:
    """One exploration log plus the ground truth the learner must not see."""

    theta: np.ndarray          # (T, 2) joint angles
    y: np.ndarray              # (T, L) observations, permuted (+ noise)
    starts: np.ndarray         # (T,) True at the first sample of each episode
    perm: np.ndarray           # observed column j holds true variable perm[j]
    groups: tuple[tuple[int, ...], ...]   # true groups in observed columns, chain order
    static: tuple[int, ...]    # observed columns that never move
    clean: np.ndarray          # (T, L) noise-free observations in true order

    def columns(self, true_indices) -> list[int]:
        """Observed columns of the given true variables (true order kept)."""
        where = np.argsort(self.perm)
        return [int(where[i]) for i in true_indices]


def simulate(world: str, n_steps: int, *, seed: int = 0, noise: float = 0.0,
             perm_seed: int | None = 0, reset_every: int = 100, p_zero: float = 0.0) -> Log:
    """Random babbling in ``world`` ("push2d" or "chain1d") for ``n_steps`` samples.

    ``p_zero`` is the probability of a zero action (the hand then stays still);
    ``perm_seed=None`` keeps the true order.
    """
    rng = np.random.default_rng(seed)
    if world == "push2d":
        true_groups, true_static = ((0, 1), (2, 3)), ()
    elif world == "chain1d":
        true_groups, true_static = ((0, 1), (2,), (4,)), (3, 5)
    else:
        raise ValueError(f"unknown synthetic world {world!r}")

    def reset():
        if world == "push2d":
            hand = np.array([0.9, 0.5]) + rng.uniform(-0.1, 0.1, 2)
            angle = rng.uniform(0, 2 * np.pi)
            ball = hand + rng.uniform(0.17, 0.25) * np.array([np.cos(angle), np.sin(angle)])
            return ik(hand), [ball]
        hand = np.array([0.7, 0.3]) + rng.uniform(-0.05, 0.05, 2)
        box = np.array([rng.uniform(0.9, 1.0), BOX_HALF_WIDTH])
        ball = np.array([1.3, BALL_RADIUS])
        return ik(hand), [box, ball]

    def contact(hand, bodies):
        if world == "push2d":
            return [push_circle(hand, bodies[0], HAND_RADIUS + BALL_RADIUS)]
        box, ball = bodies[0].copy(), bodies[1].copy()
        box[0] = max(box[0], hand[0] + HAND_RADIUS + BOX_HALF_WIDTH)
        ball[0] = max(ball[0], box[0] + BOX_HALF_WIDTH + BALL_RADIUS)
        return [box, ball]

    thetas, rows, starts = [], [], []
    theta, bodies = reset()
    for t in range(n_steps):
        start = t % reset_every == 0
        if start:
            theta, bodies = reset()
        else:
            step = rng.uniform(-0.05, 0.05, 2) * (rng.random() >= p_zero)
            theta = np.clip(theta + step, THETA_LOWER, THETA_UPPER)
        hand = fk(theta)
        bodies = contact(hand, bodies)
        thetas.append(theta)
        rows.append(np.concatenate([hand, *bodies]))
        starts.append(start)

    clean = np.array(rows)
    n_obs = clean.shape[1]
    perm = (np.arange(n_obs) if perm_seed is None
            else np.random.default_rng(perm_seed).permutation(n_obs))
    y = clean[:, perm]
    if noise:
        y = y + rng.normal(0.0, noise, y.shape)
    where = np.argsort(perm)
    groups = tuple(tuple(sorted(int(where[i]) for i in g)) for g in true_groups)
    static = tuple(sorted(int(where[i]) for i in true_static))
    return Log(np.array(thetas), y, np.array(starts), perm, groups, static, clean)
