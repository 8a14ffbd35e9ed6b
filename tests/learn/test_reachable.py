"""Reachable regions (paper 3.6): sequences, databases, ellipsoids and their interpolation.

Synthetic logs (hand-built labels) check the bookkeeping exactly; the case 1 and case 2
worlds check that the regions contain held-out positions, both with stand-in boundaries
(``FakeBoundary``, the protocol of the learned ``ModeBoundary``, whose s is known) and with
the learned ones (``fit_boundaries``).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

import pss_opt as pss
from pss_opt.errors import InvalidInputError, UnknownNameError
from pss_opt.learn.log import ExplorationLog
from pss_opt.learn.modes import ModeStructure, Transition, find_modes
from pss_opt.learn.reachable import RegionKind, _thin, fit_reachable
from pss_opt.opt.ellipsoid import Ellipsoid, PaperParams
from tests.helpers import group_of, ik2, tip_positions


@dataclass(frozen=True, eq=False)
class FakeBoundary:
    """The boundary protocol: modes, groups, their indices, levels y_(b), parameter s."""

    source: int
    target: int
    cause: int
    effect: int
    cause_idx: tuple[int, ...]
    effect_idx: tuple[int, ...]
    levels: np.ndarray
    param: Callable[[np.ndarray, np.ndarray], float]

    def parameter(self, y_k, y_l) -> float:
        return float(self.param(np.asarray(y_k), np.asarray(y_l)))


@dataclass(frozen=True, eq=False)
class CurvedBoundary(FakeBoundary):
    """With the protocol's optional z_ij(s) at y^(ℓ) of a level (None: the nearest)."""

    curve: Callable[[float, int], np.ndarray] | None = None

    def parameter(self, y_k, y_l, level=None) -> float:
        return super().parameter(y_k, y_l)

    def point(self, s, y_l, level=None):
        if level is None:
            level = int(np.argmin(np.linalg.norm(self.levels - np.asarray(y_l), axis=1)))
        return np.asarray(self.curve(s, level), float)


# ---------------------------------------------------------------------------------------
# Synthetic logs: labels given, transitions where the label changes (as find_modes)
# ---------------------------------------------------------------------------------------

def synthetic(episodes, groups, chains):
    """A log and its ModeStructure from episodes given as lists of (mode, y) samples; the
    first sample of each episode is its start (mode -1)."""
    rows, labels, starts = [], [], []
    for episode in episodes:
        for k, (mode, y) in enumerate(episode):
            rows.append(y)
            labels.append(-1 if k == 0 else mode)
            starts.append(k == 0)
    mode_of, starts = np.array(labels), np.array(starts)
    transitions, last = [], -1
    for t, (mode, start) in enumerate(zip(mode_of, starts, strict=True)):
        last = -1 if start else last
        if mode >= 0:
            if last >= 0 and mode != last:
                transitions.append(Transition(t, last, int(mode)))
            last = int(mode)
    Y = np.array(rows, dtype=float)
    n = len(Y)
    log = ExplorationLog(np.zeros((n, 2)), np.zeros((n, 2)), Y, starts, np.zeros(n, int))
    return log, ModeStructure(groups, chains, mode_of, tuple(transitions),
                              np.zeros(Y.shape[1]), ())


# y = [hand x, hand y, object x, object y]; the hand's x is the contact parameter s.
PLANAR = dict(groups=((0, 1), (2, 3)), chains=((0,), (0, 1)))
PLANAR_BOUNDARY = FakeBoundary(0, 1, 0, 1, (0, 1), (2, 3), np.array([[0.0, 0.0]]),
                               lambda y_k, y_l: y_k[0])

# φ(s) = [log λ_1, log λ_2, ψ, d] linear in s (the model of fit_reachable).
SLOPE = np.array([0.05, -0.03, 0.1, 0.5, -0.2])
INTERCEPT = np.array([0.6, 1.5, 0.3, 1.0, 0.0])


def true_ellipse(s: float) -> Ellipsoid:
    phi = SLOPE * s + INTERCEPT
    return Ellipsoid.from_paper(PaperParams(np.exp(phi[:2]), phi[2:3], phi[3:]))


def on_ellipse(ell: Ellipsoid, n: int = 12) -> np.ndarray:
    """The image of a regular n-gon on ``ell``: its minimum-volume ellipsoid is ``ell``."""
    angle = 2 * np.pi * np.arange(n) / n
    root = np.linalg.cholesky(np.linalg.inv(ell.shape))
    return ell.center + np.stack([np.cos(angle), np.sin(angle)], 1) @ root.T


def push_episode(s: float, points: np.ndarray):
    """Hand approaches at x = s, touches the object at the origin, which then visits
    ``points``."""
    return ([(0, [s, 5.0, 0.0, 0.0]), (0, [s, 1.0, 0.0, 0.0])]
            + [(1, [s, 1.0, *p]) for p in points])


@functools.cache
def linear_family():
    """Bins at s = 0.5 … 3.5 with 12 samples each, s = 4.5 with only 2 (< N_d)."""
    episodes = [push_episode(s, on_ellipse(true_ellipse(s))[:n])
                for s, n in ((0.5, 12), (1.5, 12), (2.5, 12), (3.5, 12), (4.5, 2))]
    log, modes = synthetic(episodes, **PLANAR)
    return fit_reachable(log, modes, [PLANAR_BOUNDARY], radius=0.01, n_s=5, min_samples=5)


def test_interpolation_recovers_a_linear_family_and_extrapolates_it():
    regions = linear_family()
    (family,) = regions.families
    np.testing.assert_allclose(family.s, [0.5, 1.5, 2.5, 3.5])
    for ell, s in zip(family.ellipsoids, family.s, strict=True):  # Eq. 3.40, exact here
        np.testing.assert_allclose(ell.shape, true_ellipse(s).shape, rtol=1e-8)
    np.testing.assert_allclose(family.slope, SLOPE, atol=1e-8)  # Eq. 3.42
    np.testing.assert_allclose(family.intercept, INTERCEPT, atol=1e-8)
    for s in (2.0, 4.5, 6.0):  # between bins, the bin without enough samples, beyond
        np.testing.assert_allclose(family.ellipsoid(s).shape, true_ellipse(s).shape, rtol=1e-7)
        np.testing.assert_allclose(family.ellipsoid(s).center, true_ellipse(s).center,
                                   atol=1e-8)
        np.testing.assert_allclose(family.evaluate(on_ellipse(true_ellipse(s)), [s]), 0.0,
                                   atol=1e-7)


def test_each_fitted_ellipsoid_contains_its_samples():
    regions = linear_family()
    for family in regions.families:
        for ell, index in zip(family.ellipsoids, family.databases, strict=True):
            assert np.all(ell.contains(regions.databases[index].points, tol=1e-8))


def test_find_extrapolates_to_s_dagger_where_no_fitted_ellipse_reaches():
    """The paper's case 2 task 2: the target is in no fitted ellipse, but in φ(s†)."""
    regions = linear_family()
    (family,) = regions.families
    target = true_ellipse(4.5).center + [0.05, 0.02]
    assert all(ell.evaluate(target) > 0 for ell in family.ellipsoids)
    assert regions.find(1, target, method="raw") == ()
    (best,) = regions.find(1, target, method="ellipsoid")
    # s† of the exact family, by brute force.
    grid = np.linspace(0.5, 4.5, 40001)
    values = [true_ellipse(s).evaluate(target) for s in grid[::100]]
    coarse = grid[::100][int(np.argmin(values))]
    fine = grid[np.abs(grid - coarse) <= 0.01]
    expected = fine[np.argmin([true_ellipse(s).evaluate(target) for s in fine])]
    assert best.kind is RegionKind.INTERPOLATED and best.family == 0
    assert best.s[-1] == pytest.approx(expected, abs=2e-4)
    assert best.bins == (4,) and best.s_bar[-1] == pytest.approx(4.1)  # bins of [0.5, 4.5]
    assert 0 < best.margin <= 1
    assert regions.contains(1, target, method="ellipsoid")
    assert not regions.contains(1, target, method="raw")


def test_find_prefers_fitted_ellipses_and_orders_by_depth():
    regions = linear_family()
    target = true_ellipse(1.5).center
    found = regions.find(1, target, method="ellipsoid")
    assert all(c.kind is RegionKind.FITTED for c in found)
    assert found[0].s[-1] == pytest.approx(1.5) and found[0].margin == pytest.approx(1.0)
    assert [c.margin for c in found] == sorted((c.margin for c in found), reverse=True)
    raw = regions.find(1, regions.databases[2].points[3], method="raw")
    assert raw[0].kind is RegionKind.RAW and raw[0].database == 2 and raw[0].margin == 1.0


def test_regions_survive_a_save_and_load(tmp_path):
    store = pytest.importorskip("pss_opt.learn.store")
    regions = linear_family()
    back = store.load(store.save(regions, tmp_path / "regions.npz", kind="test", version=1),
                      kind="test", version=1)
    target = true_ellipse(4.5).center
    (a,), (b,) = regions.find(1, target, method="ellipsoid"), back.find(1, target,
                                                                         method="ellipsoid")
    assert a.kind is b.kind and np.array_equal(a.s, b.s) and a.margin == b.margin
    for x, y in zip(regions.databases, back.databases, strict=True):
        np.testing.assert_array_equal(x.points, y.points)


def test_databases_are_thinned_to_the_radius():
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(0, 0.02, (400, 2)), axis=0)
    log, modes = synthetic([push_episode(1.0, walk)], **PLANAR)
    for radius in (0.01, 0.05, 0.2):
        regions = fit_reachable(log, modes, [PLANAR_BOUNDARY], radius=radius)
        (db,) = [d for d in regions.databases if d.group == 1]
        gaps = np.linalg.norm(db.points[:, None] - db.points[None], axis=-1)
        assert np.all(gaps[np.triu_indices(len(db.points), 1)] > radius)
        nearest = np.linalg.norm(walk[:, None] - db.points[None], axis=-1).min(axis=1)
        assert np.all(nearest <= radius) and db.n_observed == len(walk)
        assert np.all(regions.contains(1, walk))  # every observed point is in the region
        assert 1 < len(db.points) < len(walk)


@settings(max_examples=60, deadline=None)
@given(arrays(float, st.tuples(st.integers(1, 120), st.integers(1, 3)),
              elements=st.floats(-1, 1)), st.floats(0.01, 0.8))
def test_thinning_is_the_online_rule(points, radius):
    kept = []
    for i, p in enumerate(points):  # Eq. 3.34 sample by sample
        if all(np.linalg.norm(p - points[k]) > radius for k in kept):
            kept.append(i)
    np.testing.assert_array_equal(_thin(points, radius), kept)


# y = [hand x, hand y, box x, ball x]; modes: hand, hand→box, hand→box→ball, hand→ball.
CHAIN = dict(groups=((0, 1), (2,), (3,)), chains=((0,), (0, 1), (0, 1, 2), (0, 2)))
CHAIN_BOUNDARIES = [
    FakeBoundary(0, 1, 0, 1, (0, 1), (2,), np.array([[0.0], [1.0]]), lambda y_k, y_l: y_k[1]),
    FakeBoundary(1, 2, 1, 2, (2,), (3,), np.array([[2.0]]), lambda y_k, y_l: 0.0)]


def chain_episode(*path):
    """Samples from a compact description: (mode, hand y, box x, ball x) per sample."""
    return [(m, [0.0, h, box, ball]) for m, h, box, ball in path]


CHAIN_EPISODES = [
    # 0 → 1 → 2: the chain grows twice.
    chain_episode((0, .5, 0, 2), (0, .5, 0, 2), (1, .5, .1, 2), (1, .5, .2, 2),
                  (2, .5, .3, 2.1), (2, .5, .4, 2.2)),
    # 0 → 1 → 0 → 1: a contact breaks and starts again (a new contact, not a new τ).
    chain_episode((0, .2, 1, 2), (0, .2, 1, 2), (1, .2, 1.1, 2), (0, .2, 1.1, 2),
                  (1, .8, 1.2, 2), (1, .8, 1.3, 2)),
    # 0 → 1 → 2 → 1: the ball is left behind; the box's later motion is still τ = [0, 1].
    chain_episode((0, .5, 0, 2), (0, .5, 0, 2), (1, .5, .1, 2), (2, .5, .2, 2.1),
                  (1, .5, .15, 2.1), (1, .5, .05, 2.1)),
    # 0 → 1 → 3 → 0: a switch that does not grow the chain is not memorised.
    chain_episode((0, .5, 0, 2), (0, .5, 0, 2), (1, .5, .1, 2), (3, .5, .1, 2.5),
                  (0, .5, .1, 2.5), (0, .6, .1, 2.5)),
    # 0 → 3: no boundary for this transition, so nothing through it is stored.
    chain_episode((0, .5, 0, 2), (0, .5, 0, 2), (3, .5, 0, 2.3)),
]


@functools.cache
def chain_regions():
    log, modes = synthetic(CHAIN_EPISODES, **CHAIN)
    return fit_reachable(log, modes, CHAIN_BOUNDARIES, radius=0.01, n_s=2, min_samples=2)


def test_sequences_are_memorised_only_while_the_chain_grows():
    regions = chain_regions()
    assert regions.sequences == ((0,), (0, 1), (0, 1, 2))  # Eq. 3.31
    assert regions.skipped == ((0, 3),)
    assert regions.sequences_to(1) == ((0, 1),) and regions.sequences_to(2) == ((0, 1, 2),)
    by_key = {(d.sequence, d.levels, d.bins): d for d in regions.databases}
    # Contacts with the box: at level 0 (box at 0) and 1 (box at 1, re-touched at 1.1),
    # parameter = hand y; bins split [0.5, 0.5] (one value) and [0.2, 0.8] in two.
    left = by_key[((0, 1), (0,), (0,))]
    # Episodes 1, 3 (before and after the ball is left) and 4; repeats thinned away.
    np.testing.assert_allclose(np.sort(left.points[:, 0]), [.05, .1, .15, .2])
    assert left.n_observed == 6 and left.n_contacts == 3 and left.s == pytest.approx([0.5])
    np.testing.assert_allclose(by_key[((0, 1), (1,), (0,))].points, [[1.1]])
    np.testing.assert_allclose(by_key[((0, 1), (1,), (1,))].points, [[1.2], [1.3]])
    np.testing.assert_allclose(by_key[((0, 1), (1,), (1,))].y_bar[0], [1.0])
    ball = by_key[((0, 1, 2), (0, 0), (0, 0))]
    np.testing.assert_allclose(np.sort(ball.points[:, 0]), [2.1, 2.2])
    assert ball.n_observed == 3 and ball.n_contacts == 2 and ball.s_bar.shape == (2,)
    # Interval families of the box and of the ball (1-D bodies).
    for family in regions.families:
        for ell, index in zip(family.ellipsoids, family.databases, strict=True):
            pts = regions.databases[index].points[:, 0]
            assert ell.dim == 1 and ell.center[0] == pytest.approx(0.5 * (pts.min() + pts.max()))
            assert 1 / np.sqrt(ell.shape[0, 0]) == pytest.approx(0.5 * np.ptp(pts))


def test_a_contact_off_its_levels_curve_takes_the_level_whose_curve_passes_nearest():
    """Eq. 3.32 with ``curve_distance``: a contact farther than that from z_ij(s) of the
    nearest level (its curve covers another part of the body) is binned at the level whose
    curve passes nearest it; None: the nearest level always."""
    # level 0 (body at the origin) was touched along y = 1, level 1 (x = 1) along y = 1.3
    boundary = CurvedBoundary(0, 1, 0, 1, (0, 1), (2, 3), np.array([[0.0, 0.0], [1.0, 0.0]]),
                              lambda y_k, y_l: y_k[0],
                              lambda s, level: np.array([s, (1.0, 1.3)[level]]))
    on = push_episode(0.5, [[0.1, 0.0], [0.2, 0.0]])  # touches at [0.5, 1.0]: on level 0's
    off = [(0, [0.5, 5.0, 0.0, 0.0]), (0, [0.5, 1.3, 0.0, 0.0]),  # at [0.5, 1.3]: 0.3 off it
           (1, [0.5, 1.3, -0.1, 0.0]), (1, [0.5, 1.3, -0.2, 0.0])]
    log, modes = synthetic([on, off], **PLANAR)

    def pushed(regions):
        return {d.levels: d for d in regions.databases if d.sequence == (0, 1)}

    regions = fit_reachable(log, modes, [boundary], radius=0.01, n_s=1, min_samples=2)
    moved = pushed(regions)
    assert regions.info["relevelled"] == 1
    np.testing.assert_allclose(moved[(0,)].points, [[0.1, 0.0], [0.2, 0.0]])
    np.testing.assert_allclose(moved[(1,)].points, [[-0.1, 0.0], [-0.2, 0.0]])
    assert moved[(1,)].s == pytest.approx([0.5]) and moved[(1,)].n_contacts == 1
    for distance in (None, 0.5):
        regions = fit_reachable(log, modes, [boundary], radius=0.01, n_s=1, min_samples=2,
                                curve_distance=distance)
        (nearest,) = pushed(regions).values()
        assert nearest.levels == (0,) and nearest.n_contacts == 2
        assert regions.info["relevelled"] == 0
    with pytest.raises(InvalidInputError, match="curve_distance must be None or a positive"):
        fit_reachable(log, modes, [boundary], curve_distance=0.0)


def test_start_configuration_orders_candidates():
    regions = chain_regions()
    y0 = np.array([0.0, 0.5, 1.02, 2.0])  # box near level 1
    found = regions.find(1, [0.1], method="raw", y0=y0)
    assert found[-1].levels == (0,) and found[-1].level_mismatches == 1
    found = regions.find(1, [1.105], method="raw", y0=y0)
    assert all(c.level_mismatches == 0 for c in found) and found[0].levels == (1,)


def test_bad_queries_raise_clear_errors():
    regions = linear_family()
    with pytest.raises(InvalidInputError, match="NaN"):
        regions.find(1, [np.nan, 0.0])
    with pytest.raises(InvalidInputError, match=r"shape \(2,\)"):
        regions.find(1, [0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError, match=r"\(n, 2\)"):
        regions.contains(1, np.zeros((3, 3)))
    with pytest.raises(UnknownNameError, match="group"):
        regions.find(7, [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="method"):
        regions.contains(1, [0.0, 0.0], method="convex-hull")
    with pytest.raises(InvalidInputError, match="y0"):
        regions.find(1, [0.0, 0.0], y0=[0.0])
    with pytest.raises(InvalidInputError, match="inf"):
        regions.nearest(1, [np.inf, 0.0])


def test_bad_fits_raise_clear_errors():
    log, modes = synthetic([push_episode(1.0, [[0, 0], [1, 1]])], **PLANAR)
    for bad in ({"radius": 0.0}, {"radius": np.nan}, {"n_s": 0}, {"min_samples": 1},
                {"regularize": 2.0}):
        with pytest.raises(InvalidInputError):
            fit_reachable(log, modes, [PLANAR_BOUNDARY], **bad)
    with pytest.raises(UnknownNameError, match="solver"):
        fit_reachable(log, modes, [PLANAR_BOUNDARY], ellipsoid_solver="simplex")
    with pytest.raises(InvalidInputError, match="two boundaries"):
        fit_reachable(log, modes, [PLANAR_BOUNDARY, PLANAR_BOUNDARY])
    with pytest.raises(InvalidInputError, match="levels"):
        fit_reachable(log, modes, [FakeBoundary(0, 1, 0, 1, (0, 1), (2, 3), np.zeros((1, 3)),
                                                lambda y_k, y_l: 0.0)])
    with pytest.raises(InvalidInputError, match="non-finite"):
        fit_reachable(log, modes, [FakeBoundary(0, 1, 0, 1, (0, 1), (2, 3), np.zeros((1, 2)),
                                                lambda y_k, y_l: np.nan)])


# ---------------------------------------------------------------------------------------
# The worlds of the paper
# ---------------------------------------------------------------------------------------

class Recorder:
    """Steps a world and keeps the exploration log."""

    def __init__(self, world):
        self.world = world
        self.rows = {"theta": [], "action": [], "y": [], "starts": []}

    def _add(self, action, y, start):
        for key, value in zip(self.rows, (self.world.theta, action, y, start), strict=True):
            self.rows[key].append(value)

    def reset(self, **kwargs):
        self._add(np.zeros(self.world.n_joints), self.world.reset(**kwargs), True)

    def step(self, action):
        self._add(action, self.world.step(action), False)

    def move_hand(self, point, step=0.02):
        """Straight line to ``point`` in IK steps (the arm's elbow branch)."""
        w = self.world
        start = w.hand_position()
        n = max(1, int(np.ceil(np.linalg.norm(np.asarray(point) - start) / step)))
        for k in range(1, n + 1):
            self.step(ik2(start + (np.asarray(point) - start) * k / n, w.arm.base,
                          *w.arm.link_lengths) - w.theta)

    def log(self) -> ExplorationLog:
        n = len(self.rows["y"])
        return ExplorationLog(*(np.array(self.rows[k]) for k in self.rows), np.zeros(n, int))


def babble(rec, rng, steps, *, hold=20, reset_every=100):
    w = rec.world
    for k in range(steps):
        if k % reset_every == 0:
            rec.reset()
        if k % hold == 0:
            target = rng.uniform(w.arm.lower, w.arm.upper)
        rec.step(target - w.theta)


def reset_hand_at(rec, point, **kwargs) -> bool:
    """Reset with the hand at ``point``; False if the arm cannot put it there."""
    w = rec.world
    theta = ik2(point, w.arm.base, *w.arm.link_lengths)
    if not np.allclose(w.arm.clip(theta), theta) or \
            np.linalg.norm(w.arm.hand(theta) - point) > 1e-9:
        return False
    rec.reset(theta=theta, **kwargs)
    return True


def push_ball(rec, rng):
    """Case 2: from a reset, approach the ball from a random side and keep pushing."""
    ball = np.asarray(rec.world.problem.objects[0].start[:2])
    while True:
        angle = rng.uniform(-np.pi, np.pi)
        u = np.array([np.cos(angle), np.sin(angle)])
        start = ball + 0.22 * u + rng.uniform(-0.06, 0.06) * np.array([-u[1], u[0]])
        if reset_hand_at(rec, start):
            break
    rec.move_hand(start - rng.uniform(0.25, 0.6) * u)


def push_box(rec, rng):
    """Case 1: from a reset, push the box (then maybe the ball) from its left or right."""
    w = rec.world
    seed = int(rng.integers(2**31))
    w.reset(seed=seed)  # peek (not recorded): where the reset with this seed puts the box
    box = w.object_pose("box")[0]
    half = w.problem.objects[0].shape.size[0] / 2 + w.problem.hand.radius
    low, high = rng.uniform(0.06, 0.26, 2)  # a slanted path: hand.x and hand.y both move
    side = -1.0 if rng.random() < 0.7 else 1.0  # toward the ball more often
    if reset_hand_at(rec, [box + side * (half + 0.04), low], seed=seed):
        rec.move_hand([box - side * rng.uniform(0.1, 0.75), high])


def explore(case: str, seed: int):
    world = pss.load_problem(case).make_world(seed=seed)
    rng = np.random.default_rng(seed)
    rec = Recorder(world)
    babble(rec, rng, 1500)
    for _ in range(150 if case == "case2" else 40):  # case 1 contacts are slow to simulate
        (push_ball if case == "case2" else push_box)(rec, rng)
    return world, rec.log()


def world_boundaries(world, log, modes):
    """Stand-ins for the learned boundaries of every observed hand → body → body
    transition (they read names, the learner may not): s is the contact angle around the
    ball (case 2), the hand's x relative to the box (case 1: left and right pushes differ)
    or constant (box → ball, a point boundary). Levels are grids over the body's range."""
    names = world.observation_names
    observed = {(t.source, t.target) for t in modes.transitions}
    out = []
    for (i, j) in sorted(observed):
        chain, longer = modes.modes[i], modes.modes[j]
        if longer[:-1] != chain:
            continue
        cause, effect = modes.groups[chain[-1]], modes.groups[longer[-1]]
        cause_names = [names[a] for a in cause]
        effect_names = [names[a] for a in effect]
        body = effect_names[0].split(".")[0]
        if len(effect) == 2:  # case 2: the angle of hand − ball
            hx, hy = (cause_names.index(f"hand.{c}") for c in "xy")
            bx, by = (effect_names.index(f"ball.{c}") for c in "xy")
            grid = np.stack(np.meshgrid(np.arange(0.1, 1.8, 0.2), np.arange(-0.5, 1.4, 0.2)),
                            -1).reshape(-1, 2)
            levels = grid[:, [0 if n.endswith(".x") else 1 for n in effect_names]]

            def param(y_k, y_l, hx=hx, hy=hy, bx=bx, by=by):
                return np.arctan2(y_k[hy] - y_l[by], y_k[hx] - y_l[bx])
        elif body == "box":
            hx = cause_names.index("hand.x")
            levels = np.arange(0.2, 1.45, 0.1)[:, None]

            def param(y_k, y_l, hx=hx):
                return y_k[hx] - y_l[0]
        else:  # box → ball
            levels = np.arange(1.6, 2.0, 0.05)[:, None]

            def param(y_k, y_l):
                return 0.0
        out.append(FakeBoundary(i, j, chain[-1], longer[-1], cause, effect, levels, param))
    return out


BOUNDARIES = ["fake", "learned"]


def boundaries(kind: str, world, log, modes):
    if kind == "fake":
        return world_boundaries(world, log, modes)
    from pss_opt.learn.explore import kinematics_map

    return pytest.importorskip("pss_opt.learn.boundary").fit_boundaries(
        log, modes, kinematics=kinematics_map(log, list(modes.groups[0])))  # as pss.learn


@functools.cache
def explored(case: str, seed: int = 0):
    world, log = explore(case, seed)
    return world, log, find_modes(log.y, log.starts)


@functools.cache
def learned(case: str, kind: str = "fake"):
    world, log, modes = explored(case)
    return world, log, modes, fit_reachable(log, modes, boundaries(kind, world, log, modes))


@functools.cache
def held_out(case: str, body: str, seed: int = 1):
    """Positions of ``body`` in the steps where it was the chain's tip (it moved, the
    bodies it pushes did not), from another seed's exploration."""
    world, log = explore(case, seed)
    names = world.observation_names
    cols = [n for n in names if n.startswith(body + ".")]
    quiet = ("ball",) if case == "case1" and body == "box" else ()
    return cols, tip_positions(log, names, body, cols, quiet)


def held_out_in_group_order(world, modes, group, cols, points):
    """Columns of ``points`` (named ``cols``) in the order of the group's indices."""
    names = [world.observation_names[i] for i in modes.groups[group]]
    return points[:, [cols.index(n) for n in names]]


@pytest.mark.parametrize("kind", BOUNDARIES)
@pytest.mark.parametrize("method", ["raw", "ellipsoid"])
def test_case2_regions_contain_held_out_ball_positions(method, kind):
    world, log, modes, regions = learned("case2", kind)
    ball = group_of(world, modes, "ball")
    assert set(regions.sequences_to(ball)) == {(0, modes.modes.index((0, ball)))}
    cols, points = held_out("case2", "ball")
    points = held_out_in_group_order(world, modes, ball, cols, points)
    rate = np.mean(regions.contains(ball, points, method=method))
    assert len(points) > 1000 and rate >= 0.9, rate
    assert regions.info["n_ellipsoids"] >= 6


def test_case2_unreachable_target_has_a_sensible_nearest_point():
    world, log, modes, regions = learned("case2")
    ball = group_of(world, modes, "ball")
    target = np.array([-1.5, -1.5])
    assert regions.find(ball, target) == () and regions.find(ball, target,
                                                             method="ellipsoid") == ()
    near = regions.nearest(ball, target)
    stored = np.concatenate([d.points for d in regions.databases if d.group == ball])
    closest = np.linalg.norm(stored - target, axis=1).min()
    assert near.distance == pytest.approx(closest - regions.radius)
    assert np.linalg.norm(near.point - target) == pytest.approx(near.distance)
    assert 2.0 < near.distance < 3.0  # the ball is pushed at most to about (0.5, 0.15)
    assert regions.nearest(ball, near.point).distance == pytest.approx(0.0, abs=1e-9)


def test_case2_find_prefers_the_start_level():
    world, log, modes, regions = learned("case2")
    ball = group_of(world, modes, "ball")
    (bins,) = regions.bins
    y0 = world.reset()
    start_level = int(bins.level(y0[list(bins.effect_idx)])[0])
    richest = max((d for d in regions.databases if d.group == ball), key=lambda d: len(d.points))
    assert richest.levels == (start_level,)  # the pushes from a reset
    found = regions.find(ball, richest.points[-1], y0=y0)
    assert found[0].level_mismatches == 0 and found[0].levels == (start_level,)
    assert [c.level_mismatches for c in found] == sorted(c.level_mismatches for c in found)


@pytest.mark.parametrize("kind", BOUNDARIES)
@pytest.mark.parametrize("body", ["box", "ball"])
def test_case1_regions_are_intervals_and_contain_held_out_positions(body, kind):
    world, log, modes, regions = learned("case1", kind)
    group = group_of(world, modes, body)
    depth = 2 if body == "box" else 3
    assert {len(t) for t in regions.sequences_to(group)} == {depth}
    for family in (f for f in regions.families if f.group == group):
        for ell, index in zip(family.ellipsoids, family.databases, strict=True):
            x = regions.databases[index].points[:, 0]  # the interval [min, max] of its samples
            assert ell.dim == 1 and ell.center[0] == pytest.approx(0.5 * (x.min() + x.max()))
            assert ell.shape[0, 0] == pytest.approx(4 / np.ptp(x) ** 2)
    cols, points = held_out("case1", body)
    for method in ("raw", "ellipsoid"):
        rate = np.mean(regions.contains(group, points, method=method))
        assert len(points) > 100 and rate >= 0.9, (method, rate)


def test_fit_is_deterministic():
    world, log, modes, regions = learned("case2")
    again = fit_reachable(log, modes, boundaries("fake", world, log, modes))
    assert [d.sequence for d in again.databases] == [d.sequence for d in regions.databases]
    for a, b in zip(again.databases, regions.databases, strict=True):
        np.testing.assert_array_equal(a.points, b.points)
    for a, b in zip(again.families, regions.families, strict=True):
        np.testing.assert_array_equal(a.slope, b.slope)
        np.testing.assert_array_equal(a.intercept, b.intercept)


def test_a_failing_ellipsoid_solver_falls_back_with_a_warning(monkeypatch):
    """One ill-conditioned database must not stop the fit: the fallback solves it."""
    import pss_opt.learn.reachable as reachable
    from pss_opt.errors import SolverError
    from pss_opt.opt import Status

    real = reachable.min_volume_ellipsoid
    calls = []

    def flaky(points, *, solver, regularize):
        calls.append(solver)
        if solver == "clarabel":
            raise SolverError("clarabel", Status.NUMERICAL_ERROR, "InsufficientProgress")
        return real(points, solver=solver, regularize=regularize)

    monkeypatch.setattr(reachable, "min_volume_ellipsoid", flaky)
    points = np.random.default_rng(0).normal(size=(40, 2))
    with pytest.warns(RuntimeWarning, match="todd-yildirim"):
        ell = reachable._ellipsoid(points, "clarabel", 0.1)
    assert calls == ["clarabel", "todd-yildirim"]
    assert np.all(ell.contains(points, tol=1e-6))
