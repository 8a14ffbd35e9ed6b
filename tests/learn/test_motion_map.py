"""Motion maps G_{k,ℓ} (paper 3.4): learned kinematics θ → hand and pushing hand → ball."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_opt.errors import InvalidInputError
from pss_opt.learn.modes import find_modes
from pss_opt.learn.motion_map import MotionMap
from tests.learn import synthetic

CENTRE = np.array([0.9, 0.5])  # mean start of the hand in "push2d"


@functools.cache
def log(noise: float = 0.0) -> synthetic.Log:
    return synthetic.simulate("push2d", 8000, seed=0, noise=noise, perm_seed=3)


def kinematics(noise: float = 0.0):
    """(θ, observed hand) samples; the hand columns are found by find_modes."""
    truth = log(noise)
    hand = list(find_modes(truth.y, truth.starts).groups[0])
    assert hand == sorted(truth.columns([0, 1]))
    order = np.argsort(truth.perm[hand])  # x before y, for comparisons with the exact FK
    return truth.theta, truth.y[:, np.array(hand)[order]]


def interior_queries(n: int, seed: int = 5):
    """Random explored configurations well inside the workspace, random directions."""
    theta, _ = kinematics()
    rng = np.random.default_rng(seed)
    inside = np.flatnonzero(np.linalg.norm(synthetic.fk(theta) - CENTRE, axis=1) < 0.25)
    q = theta[rng.choice(inside, n, replace=False)]
    angle = rng.uniform(0, 2 * np.pi, n)
    return q, np.stack([np.cos(angle), np.sin(angle)], axis=1)


def direction_cosines(method: str, noise: float = 0.0, step: float = 0.02) -> np.ndarray:
    theta, hand = kinematics(noise)
    model = MotionMap(method=method).fit(theta, hand)
    q, d = interior_queries(300)
    dtheta = model.displacement(q, synthetic.fk(q), step * d)
    moved = synthetic.fk(q + dtheta) - synthetic.fk(q)
    return np.sum(moved * d, axis=1) / np.linalg.norm(moved, axis=1)


@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_inverse_step_moves_hand_in_desired_direction(noise):
    paper = direction_cosines("paper", noise)
    local = direction_cosines("local-linear", noise)
    # Measured (noise-free): paper 99 % of directions >= 0.95, median 0.998;
    # local-linear 100 %, median 1.0000.
    assert np.mean(paper >= 0.95) >= 0.95 and np.median(paper) > 0.99
    assert np.mean(local >= 0.95) >= 0.99 and np.median(local) > 0.999
    # The damped pseudo-inverse of the local Jacobian has no kernel shrinkage.
    assert np.median(local) >= np.median(paper)


def test_paper_step_is_a_shrunk_but_unbiased_step():
    theta, hand = kinematics()
    model = MotionMap().fit(theta, hand)
    q, d = interior_queries(300)
    moved = synthetic.fk(q + model.displacement(q, synthetic.fk(q), 0.02 * d))
    gain = np.linalg.norm(moved - synthetic.fk(q), axis=1) / 0.02
    assert 0.7 < np.median(gain) < 1.05  # the product of kernels damps by λ = σ2/σ1


def test_forward_map_and_jacobian_match_exact_kinematics():
    theta, hand = kinematics()
    model = MotionMap().fit(theta, hand)
    q, _ = interior_queries(200)
    error = np.linalg.norm(model.predict(q) - synthetic.fk(q), axis=1)
    assert np.sqrt(np.mean(error**2)) < 3e-3  # measured RMS 1.5e-3, max 3e-3
    J = model.jacobian(q)
    assert J.shape == (200, 2, 2)
    assert np.max(np.abs(J - synthetic.jacobian(q))) < 0.05
    np.testing.assert_allclose(model.predict(q[0]), model.predict(q[:1])[0])


def _dense_reference(model: MotionMap, yk, yl, dyl):
    """Eq. 3.14–3.17 written out over every sample, one query at a time."""
    out = []
    for k_now, l_now, dl in zip(yk, yl, dyl, strict=True):
        omega = np.exp(-np.sum((l_now + dl - model.Yl_) ** 2, 1) / (2 * model.sigma2_**2))
        s = omega.sum()
        beta = np.exp(-np.sum((k_now - model.Yk_) ** 2, 1) / (2 * model.sigma1_**2))
        with np.errstate(over="ignore"):
            g = beta + (1 - beta) * (1 - 1 / (np.exp(-model.zeta * (s - model.xi)) + 1))
        w = omega * g
        out.append(w @ model.Yk_ / w.sum() - k_now)
    return np.array(out)


@pytest.mark.parametrize("xi", [5.0, 1e4])  # s_ω ≫ ξ (product of kernels), s_ω ≪ ξ (ω only)
def test_paper_step_equals_dense_evaluation(xi):
    theta, hand = kinematics()
    model = MotionMap(xi=xi).fit(theta, hand)
    q, d = interior_queries(40)
    rng = np.random.default_rng(2)
    q[:5] += rng.normal(0, 0.3, (5, 2))  # some queries leave the explored region
    dyl = 0.03 * d * rng.uniform(0.2, 3.0, (40, 1))
    np.testing.assert_allclose(model.displacement(q, synthetic.fk(q), dyl),
                               _dense_reference(model, q, synthetic.fk(q), dyl), atol=1e-6)


def test_redundancy_takes_the_smallest_displacement():
    # y^(ℓ) = k1 + k2: every k on a line realises a target (footnote 8). A grid of
    # samples makes the kernel sums exact quadratures.
    grid = np.linspace(-1, 1, 201)
    Yk = np.stack(np.meshgrid(grid, grid), axis=-1).reshape(-1, 2)
    Yl = Yk.sum(axis=1, keepdims=True)
    k_now, l_now = np.array([0.3, -0.3]), np.array([0.0])
    minimum_norm = np.array([0.025, 0.025])  # Δℓ = 0.05 along (1, 1)
    paper = MotionMap(sigma1=0.1, sigma2=0.02).fit(Yk, Yl).displacement(k_now, l_now, [0.05])
    local = MotionMap(sigma1=0.1, sigma2=0.02, method="local-linear").fit(Yk, Yl)
    np.testing.assert_allclose(local.displacement(k_now, l_now, [0.05]), minimum_norm,
                               rtol=1e-3)
    # The product regime is the damped step: shrunk by s²/(s² + λ²) along (1, 1), with
    # gain s = √2 and λ = σ2/σ1 = 0.2, and no motion along the redundant direction.
    np.testing.assert_allclose(paper, minimum_norm * 2 / 2.04, rtol=1e-4)
    # With g ≡ 1 (s_ω ≪ ξ) only ω counts: the mean of the whole line, a large detour.
    omega_only = MotionMap(sigma1=0.1, sigma2=0.02, xi=1e9).fit(Yk, Yl)
    assert np.linalg.norm(omega_only.displacement(k_now, l_now, [0.05])) > 0.3


def push_cosines(noise: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Cosine and length of the ball's motion after one learned hand → ball step."""
    truth = log(noise)
    modes = find_modes(truth.y, truth.starts)
    contact = modes.in_contact(0, 1)
    hand_cols = np.array(modes.groups[0])[np.argsort(truth.perm[list(modes.groups[0])])]
    ball_cols = np.array(modes.groups[1])[np.argsort(truth.perm[list(modes.groups[1])])]
    model = MotionMap().fit(truth.y[contact][:, hand_cols], truth.y[contact][:, ball_cols])
    # Queries: true contact states, desired directions within ±30° of the centre line
    # (pushing moves the ball along it, so cos 30° ≈ 0.87 is the best one step can do).
    rng = np.random.default_rng(1)
    idx = rng.choice(np.flatnonzero(contact), 200)
    hand, ball = truth.clean[idx, :2], truth.clean[idx, 2:]
    normal = (ball - hand) / np.linalg.norm(ball - hand, axis=1, keepdims=True)
    phi = rng.uniform(-np.pi / 6, np.pi / 6, len(idx))
    c, s = np.cos(phi), np.sin(phi)
    d = np.stack([c * normal[:, 0] - s * normal[:, 1], s * normal[:, 0] + c * normal[:, 1]], 1)
    dhand = model.displacement(hand, ball, 0.02 * d)
    pushed = np.array([synthetic.push_circle(h, b, synthetic.HAND_RADIUS + synthetic.BALL_RADIUS)
                       for h, b in zip(hand + dhand, ball, strict=True)]) - ball
    length = np.linalg.norm(pushed, axis=1)
    return np.sum(pushed * d, axis=1) / np.maximum(length, 1e-12), length


def test_push_map_pushes_ball_in_desired_direction():
    cos, length = push_cosines()
    # Measured: median 0.95-0.96 (ideal median cos φ = 0.97), 86-89 % of steps >= 0.7.
    assert np.median(cos) > 0.9
    assert np.mean(cos >= 0.7) > 0.8
    assert np.median(length) > 0.01


@settings(max_examples=20, deadline=None)
@given(st.floats(-5, 5), st.floats(-5, 5), st.sampled_from(["paper", "local-linear"]))
def test_translating_both_spaces_translates_nothing(shift_k, shift_l, method):
    theta, hand = kinematics()
    theta, hand = theta[::4], hand[::4]
    q, d = interior_queries(10)
    base = MotionMap(sigma1=0.05, sigma2=0.01, method=method).fit(theta, hand)
    moved = MotionMap(sigma1=0.05, sigma2=0.01, method=method).fit(theta + shift_k,
                                                                    hand + shift_l)
    np.testing.assert_allclose(moved.displacement(q + shift_k, synthetic.fk(q) + shift_l,
                                                  0.02 * d),
                               base.displacement(q, synthetic.fk(q), 0.02 * d), atol=1e-8)


def test_single_query_shapes_and_defaults():
    theta, hand = kinematics()
    model = MotionMap().fit(theta, hand)
    assert model.sigma1_ > 0 and model.sigma2_ > 0
    assert model.displacement(theta[0], hand[0], [0.01, 0.0]).shape == (2,)
    assert model.displacement(theta[:3], hand[:3], [0.01, 0.0]).shape == (3, 2)
    assert model.predict(theta[:3]).shape == (3, 2)
    assert model.jacobian(theta[0]).shape == (2, 2)
    assert MotionMap().fit(theta, hand).displacement(theta[0], hand[0], [0.01, 0.0]) \
        == pytest.approx(model.displacement(theta[0], hand[0], [0.01, 0.0]))


def test_invalid_input():
    theta, hand = kinematics()
    with pytest.raises(InvalidInputError, match="not fitted"):
        MotionMap().displacement(theta[0], hand[0], [0.0, 0.0])
    bad = hand.copy()
    bad[3, 0] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        MotionMap().fit(theta, bad)
    with pytest.raises(InvalidInputError, match="shape"):
        MotionMap().fit(theta, hand[:-1])
    with pytest.raises(InvalidInputError, match="method"):
        MotionMap(method="newton").fit(theta, hand)
    with pytest.raises(InvalidInputError, match="sigma1"):
        MotionMap(sigma1=-1.0).fit(theta, hand)
    with pytest.raises(InvalidInputError, match="zeta"):
        MotionMap(zeta=0.0).fit(theta, hand)
    with pytest.raises(InvalidInputError, match="spread"):
        MotionMap().fit(np.ones((10, 2)), hand[:10])
    model = MotionMap().fit(theta, hand)
    with pytest.raises(InvalidInputError, match="yk_now"):
        model.displacement(theta[0, :1], hand[0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="dyl"):
        model.displacement(theta[:2], hand[:2], np.zeros((3, 2)))
    with pytest.raises(InvalidInputError, match="NaN"):
        model.predict([np.nan, 0.0])


def test_thin_neighbourhoods_widen_until_they_spread():
    """Samples on one line through a 3-D space leave a local fit's slope across it
    unknown (the ridge makes it 0); with ``min_spread`` the fit widens to the samples
    beside the line and recovers the exact linear map."""
    rng = np.random.default_rng(0)
    A = np.array([[1.0, -2.0, 0.5], [0.3, 1.0, 2.0]])
    line = np.c_[np.linspace(-1, 1, 400), np.zeros((400, 2))]  # a babbling path along e1
    off = rng.uniform(0.3, 0.6, (60, 2)) * rng.choice([-1.0, 1.0], (60, 2))
    beside = np.c_[rng.uniform(-1, 1, 60), off]  # sparse samples 6-12 σ1 off it
    theta = np.vstack([line, beside])
    hand = theta @ A.T + 0.2
    queries = np.c_[np.linspace(-0.5, 0.5, 5), np.zeros((5, 2))]
    plain = MotionMap(method="local-linear", sigma1=0.05).fit(theta, hand)
    wide = MotionMap(method="local-linear", sigma1=0.05, min_spread=0.14).fit(theta, hand)
    np.testing.assert_allclose(wide.jacobian(queries), np.broadcast_to(A, (5, 2, 3)),
                               atol=1e-5)  # the fits' 1e-8 ridge
    assert np.abs(plain.jacobian(queries)[:, :, 1:] - A[:, 1:]).max() > 0.5  # unknown
    np.testing.assert_allclose(plain.jacobian(queries)[:, :, 0], A[:, :1].T.repeat(5, 0),
                               atol=1e-5)  # along the line both know it
    step = wide.displacement(queries, queries @ A.T + 0.2, [0.01, 0.0])
    np.testing.assert_allclose(step @ A.T, np.tile([0.01, 0.0], (5, 1)), atol=1e-5)
    # a neighbourhood that already spreads is left as it is
    cloud = rng.uniform(-1, 1, (3000, 3))
    a = MotionMap(method="local-linear", sigma1=0.3).fit(cloud, cloud @ A.T)
    b = MotionMap(method="local-linear", sigma1=0.3, min_spread=0.14).fit(cloud, cloud @ A.T)
    np.testing.assert_array_equal(a.jacobian(cloud[:20] * 0.5), b.jacobian(cloud[:20] * 0.5))
    with pytest.raises(InvalidInputError, match="min_spread"):
        MotionMap(min_spread=0.0).fit(theta, hand)


def test_spread_is_the_smallest_variance_of_the_weighted_neighbourhood():
    """The spread a thin fit is widened on: the smallest eigenvalue of the kernel-weighted
    covariance of (y^(k) − query) / σ1, about the neighbourhood's mean, not the query."""
    rng = np.random.default_rng(1)
    Yk = rng.normal(size=(400, 3)) * [1.0, 0.5, 0.2] + [3.0, 0.0, 0.0]  # off-centre cloud
    m = MotionMap(method="local-linear", sigma1=0.7).fit(Yk, Yk[:, :2])
    queries = Yk[:7] + 0.3
    for factor in (1.0, 2.0):
        _, _, spread = m._fit_at(queries, None, factor)
        for q, got in zip(queries, spread, strict=True):
            d = (Yk - q) / 0.7
            w = np.exp(-0.5 * np.sum(d**2, axis=1) / factor**2)
            cov = np.cov(d.T, aweights=w, bias=True)
            assert got == pytest.approx(np.linalg.eigvalsh(cov)[0], rel=1e-3)
