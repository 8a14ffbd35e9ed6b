"""Reference suite for the minimum-volume enclosing ellipsoid (Eq. 3.39–3.40), run against
every available solver, plus the Ellipsoid conversions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import nnls
from scipy.spatial.transform import Rotation

from pss_opt.errors import InvalidInputError, SolverError, UnknownNameError
from pss_opt.opt import Status, available_solvers
from pss_opt.opt.ellipsoid import Ellipsoid, PaperParams, min_volume_ellipsoid

SOLVERS = available_solvers("ellipsoid")
EXACT = [s for s in SOLVERS if s != "nelder-mead"]
# The volume is flat at the optimum, so an interior-point answer at a duality gap of 1e-8
# pins the shape M down to only ~1e-5; the conic backends polish it (tested below).
EXACT_SHAPE_RTOL = 1e-6
# Nelder–Mead is a local method on a non-smooth objective: looser agreement expected.
SHAPE_RTOL = {"nelder-mead": 5e-2}


def rel_err(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - b) / np.linalg.norm(b))


def rotation(angle: float) -> np.ndarray:
    return np.array([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])


def cloud(seed: int, n: int = 200, dim: int = 2) -> np.ndarray:
    """A pushed-object-like cloud: a uniform blob plus a shifted, stretched Gaussian."""
    rng = np.random.default_rng(seed)
    half = n // 2
    blob = rng.uniform(-1.0, 1.0, size=(half, dim))
    gauss = rng.normal(size=(n - half, dim)) * np.linspace(0.6, 0.2, dim) + 0.8
    return np.vstack([blob, gauss]) @ np.diag(np.linspace(2.0, 0.5, dim)) + 3.0


def kkt_residual(points: np.ndarray, ellipsoid: Ellipsoid) -> float:
    """Relative residual of the optimality conditions (John / Khachiyan dual): weights
    u ≥ 0 on the boundary points with Σu = 1, Σ u (y − c) = 0 and
    Σ u (y − c)(y − c)ᵀ = M⁻¹ / dim. Zero exactly at the minimum-volume ellipsoid."""
    dim = points.shape[1]
    active = points[np.abs(ellipsoid.evaluate(points)) < 1e-5]
    if len(active) == 0:
        return math.inf
    diff = active - ellipsoid.center
    iu = np.triu_indices(dim)
    outer = np.einsum("mi,mj->mij", diff, diff)[:, iu[0], iu[1]]
    matrix = np.vstack([np.ones(len(active)), diff.T, outer.T])
    rhs = np.concatenate([[1.0], np.zeros(dim), (np.linalg.inv(ellipsoid.shape) / dim)[iu]])
    _, residual = nnls(matrix, rhs)
    return residual / np.linalg.norm(rhs)


# ---------------------------------------------------------------------------------------
# Registry
# ---------------------------------------------------------------------------------------

def test_solvers_registered_default_first():
    assert SOLVERS[0] == "clarabel"
    assert set(SOLVERS) == {"clarabel", "cvxpy", "todd-yildirim", "nelder-mead"}


# ---------------------------------------------------------------------------------------
# Analytic cases, every solver
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", SOLVERS)
def test_points_on_an_ellipse_give_that_ellipse(solver):
    center, semi_axes, angle = np.array([1.0, -2.0]), np.array([3.0, 0.5]), 0.7
    t = np.linspace(0, 2 * np.pi, 37)[:-1]
    points = center + (np.c_[np.cos(t), np.sin(t)] * semi_axes) @ rotation(angle).T
    truth = Ellipsoid.from_paper(PaperParams(1 / semi_axes, [angle], center))
    fit = min_volume_ellipsoid(points, solver=solver)
    tol = SHAPE_RTOL.get(solver, EXACT_SHAPE_RTOL)
    assert rel_err(fit.shape, truth.shape) < tol
    assert np.allclose(fit.center, center, atol=tol)
    assert fit.volume == pytest.approx(np.pi * 1.5, rel=tol)
    assert fit.info.solver == solver and fit.info.status is Status.OPTIMAL
    assert fit.info.objective == fit.volume


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("sides", [4, 6, 7])
def test_regular_polygon_gives_circumcircle(solver, sides):
    t = 2 * np.pi * np.arange(sides) / sides + 0.3
    points = 2.0 * np.c_[np.cos(t), np.sin(t)] + [5.0, 1.0]
    fit = min_volume_ellipsoid(points, solver=solver)
    tol = SHAPE_RTOL.get(solver, EXACT_SHAPE_RTOL)
    assert rel_err(fit.shape, np.eye(2) / 4) < tol
    assert np.allclose(fit.center, [5.0, 1.0], atol=tol)


@pytest.mark.parametrize("solver", SOLVERS)
def test_rectangle_gives_sqrt2_scaled_ellipse(solver):
    a, b = 3.0, 0.2
    points = np.array([[a, b], [-a, b], [a, -b], [-a, -b], [0.5, 0.1], [-1.0, 0.0]])
    fit = min_volume_ellipsoid(points, solver=solver)
    tol = SHAPE_RTOL.get(solver, EXACT_SHAPE_RTOL)
    assert rel_err(fit.shape, np.diag([1 / (2 * a * a), 1 / (2 * b * b)])) < tol
    assert fit.volume == pytest.approx(2 * np.pi * a * b, rel=min(tol, 1e-3))


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("dim", [2, 3])
def test_simplex_gives_uniform_weight_ellipsoid(solver, dim):
    # The MVEE of a simplex is centred at its centroid with M = (cov / dim)⁻¹ ... an affine
    # image of the regular simplex's circumsphere: uniform dual weights 1 / (dim + 1).
    rng = np.random.default_rng(dim)
    vertices = rng.normal(size=(dim + 1, dim)) * 3
    centroid = vertices.mean(axis=0)
    scatter = (vertices - centroid).T @ (vertices - centroid) / (dim + 1)
    fit = min_volume_ellipsoid(vertices, solver=solver)
    tol = SHAPE_RTOL.get(solver, EXACT_SHAPE_RTOL)
    assert rel_err(fit.shape, np.linalg.inv(scatter) / dim) < tol
    assert np.allclose(fit.center, centroid, atol=tol * 10)
    assert np.allclose(fit.evaluate(vertices), 0.0, atol=tol * 10)


@pytest.mark.parametrize("solver", SOLVERS)
def test_one_dimensional_interval(solver):
    points = np.array([[2.5], [-1.0], [0.3], [4.0], [4.0]])
    fit = min_volume_ellipsoid(points, solver=solver)
    assert fit.center == pytest.approx([1.5], abs=1e-6)
    assert fit.shape[0, 0] == pytest.approx(1 / 2.5 ** 2, rel=1e-6)
    assert fit.volume == pytest.approx(5.0, rel=1e-6)  # "volume" of a 1-D ball is its length


# ---------------------------------------------------------------------------------------
# Optimality, containment, agreement
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("solver", EXACT)
@pytest.mark.parametrize("dim", [2, 3])
def test_kkt_conditions_hold(solver, dim):
    points = cloud(seed=dim, dim=dim)
    fit = min_volume_ellipsoid(points, solver=solver)
    assert kkt_residual(points, fit) < 1e-4


def test_kkt_residual_detects_a_suboptimal_ellipsoid():
    points = cloud(seed=2)
    fit = min_volume_ellipsoid(points)
    inflated = Ellipsoid(fit.center + [0.01, 0.0], fit.shape * 0.98)
    assert kkt_residual(points, inflated) > 1e-2


@pytest.mark.parametrize(("seed", "dim"), [(0, 1), (0, 2), (1, 2), (2, 2), (0, 3)])
def test_solvers_agree_and_contain_every_point(seed, dim):
    points = cloud(seed, n=150, dim=dim)
    fits = {s: min_volume_ellipsoid(points, solver=s) for s in SOLVERS}
    best = min(fits[s].volume for s in EXACT)
    for solver, fit in fits.items():
        assert fit.contains(points).all(), solver
        assert fit.volume >= best * (1 - 1e-8), solver  # nothing beats the optimum
        if solver in EXACT:
            assert fit.volume == pytest.approx(best, rel=1e-5), solver
    # A sanity bound on the paper's local method: it gets close in low dimension.
    assert fits["nelder-mead"].volume <= best * (1.05 if dim == 3 else 1.001)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(3, 60),
       solver=st.sampled_from([s for s in EXACT if s != "cvxpy"]))
def test_every_point_inside_property(seed, n, solver):
    points = np.random.default_rng(seed).standard_t(df=2, size=(n, 2))
    fit = min_volume_ellipsoid(points, solver=solver)
    assert fit.contains(points).all()
    assert np.max(fit.evaluate(points)) == pytest.approx(0.0, abs=1e-9)  # touches a point


@pytest.mark.parametrize("solver", ["clarabel", "cvxpy"])
def test_polish_sharpens_the_interior_point_shape(solver):
    t = 2 * np.pi * np.arange(4) / 4 + 0.3
    square = 2.0 * np.c_[np.cos(t), np.sin(t)]
    rough = min_volume_ellipsoid(square, solver=solver, polish=False)
    sharp = min_volume_ellipsoid(square, solver=solver)
    assert sharp.info.raw_status.endswith("(polished)")
    assert rel_err(sharp.shape, np.eye(2) / 4) < 1e-12
    assert rel_err(rough.shape, np.eye(2) / 4) < 1e-4  # unpolished: the solver's tolerance
    assert sharp.volume <= rough.volume * (1 + 1e-12)


@pytest.mark.parametrize("solver", EXACT)
def test_hull_reduction_changes_nothing(solver):
    points = cloud(seed=4)
    with_hull = min_volume_ellipsoid(points, solver=solver)
    without = min_volume_ellipsoid(points, solver=solver, hull=False)
    assert with_hull.volume == pytest.approx(without.volume, rel=1e-7)
    assert rel_err(with_hull.shape, without.shape) < EXACT_SHAPE_RTOL


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize(("scale", "offset"), [(1e-6, 0.0), (1e-6, 1e-3), (1e6, 1e6),
                                               (1e6, -3e9), (1.0, 1e6)])
def test_scale_invariance(solver, scale, offset):
    points = cloud(seed=5, n=80)
    base = min_volume_ellipsoid(points, solver=solver)
    fit = min_volume_ellipsoid(points * scale + offset, solver=solver)
    assert fit.contains(points * scale + offset).all()
    if solver == "nelder-mead":  # rounding changes its path; only quality is comparable
        assert fit.volume == pytest.approx(base.volume * scale ** 2, rel=1e-3)
        return
    assert fit.volume == pytest.approx(base.volume * scale ** 2, rel=1e-7)
    assert rel_err(fit.shape * scale ** 2, base.shape) < EXACT_SHAPE_RTOL
    assert np.allclose((fit.center - offset) / scale, base.center, atol=1e-5)


# ---------------------------------------------------------------------------------------
# Degenerate and invalid input, solver failures
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("points", [
    np.c_[np.arange(5.0), 2 * np.arange(5.0) + 1],         # collinear
    [[0.0, 0.0], [1.0, 1.0], [1.0, 1.0]],                  # two distinct points in 2-D
    np.c_[np.random.default_rng(0).normal(size=(20, 2)), np.zeros(20)],  # planar in 3-D
])
def test_degenerate_points_raise_with_advice(points):
    with pytest.raises(InvalidInputError, match="regularize"):
        min_volume_ellipsoid(points)


@pytest.mark.parametrize("solver", SOLVERS)
def test_regularized_degenerate_answer(solver):
    points = np.c_[np.arange(5.0), 2 * np.arange(5.0) + 1]
    fit = min_volume_ellipsoid(points, solver=solver, regularize=1e-3)
    assert fit.contains(points).all()
    params = fit.to_paper()
    half_length = math.hypot(2.0, 4.0)  # the segment from (0, 1) to (4, 9)
    assert 1 / params.lambdas == pytest.approx([half_length, 1e-3 * half_length], rel=1e-5)
    assert fit.center == pytest.approx([2.0, 5.0], abs=1e-6)


def test_regularized_two_points_in_3d():
    points = np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 3.0]])
    fit = min_volume_ellipsoid(points, regularize=0.1)
    assert fit.contains(points).all()
    assert 1 / fit.to_paper().lambdas == pytest.approx([1.0, 0.1, 0.1], rel=1e-9)


@pytest.mark.parametrize(("points", "match"), [
    ([[0.0, 1.0], [np.nan, 2.0], [3.0, 0.0]], "NaN"),
    ([[0.0, 1.0], [np.inf, 2.0], [3.0, 0.0]], "NaN or infinite"),
    ([1.0, 2.0, 3.0], "2-dimensional"),
    (np.zeros((0, 2)), "at least 1 rows"),
    (np.ones((4, 2)), "coincide"),
    ([["a", "b"]], "numeric"),
])
def test_invalid_points(points, match):
    with pytest.raises(InvalidInputError, match=match):
        min_volume_ellipsoid(points)


def test_invalid_options():
    points = cloud(seed=0, n=20)
    with pytest.raises(UnknownNameError, match="clarabel"):
        min_volume_ellipsoid(points, solver="mosek")
    with pytest.raises(InvalidInputError, match="'tol'"):
        min_volume_ellipsoid(points, solver="clarabel", tol=1e-3)
    with pytest.raises(InvalidInputError, match="regularize"):
        min_volume_ellipsoid(points, regularize=0.0)


@pytest.mark.parametrize(("solver", "options"), [
    ("clarabel", {"settings": {"max_iter": 2}}),
    ("todd-yildirim", {"max_iter": 2}),
    ("nelder-mead", {"max_iter": 5, "restarts": 0}),
])
def test_solver_failure_raises(solver, options):
    with pytest.raises(SolverError) as err:
        min_volume_ellipsoid(cloud(seed=1), solver=solver, **options)
    assert err.value.solver == solver
    assert err.value.status is Status.MAX_ITERATIONS


# ---------------------------------------------------------------------------------------
# The Ellipsoid and its parameterisations
# ---------------------------------------------------------------------------------------

def random_rotation(dim: int, seed: int) -> np.ndarray:
    if dim == 1:
        return np.eye(1)
    if dim == 2:
        return rotation(np.random.default_rng(seed).uniform(-np.pi, np.pi))
    return Rotation.random(random_state=seed).as_matrix()


@settings(max_examples=60, deadline=None)
@given(dim=st.integers(1, 3), seed=st.integers(0, 2 ** 31),
       lambdas=st.lists(st.floats(0.05, 20.0), min_size=3, max_size=3),
       center=st.lists(st.floats(-1e3, 1e3), min_size=3, max_size=3))
def test_paper_round_trip(dim, seed, lambdas, center):
    axes = random_rotation(dim, seed)
    ellipsoid = Ellipsoid(center[:dim], (axes * np.square(lambdas[:dim])) @ axes.T)
    params = ellipsoid.to_paper()
    back = Ellipsoid.from_paper(params)
    assert rel_err(back.shape, ellipsoid.shape) < 1e-9
    assert np.array_equal(back.center, ellipsoid.center)
    assert np.all(np.diff(params.lambdas) >= 0)  # canonical: λ ascending
    vector_back = Ellipsoid.from_paper(params.as_vector())
    assert rel_err(vector_back.shape, ellipsoid.shape) < 1e-9
    if dim == 2:
        assert -np.pi / 2 < params.psi[0] <= np.pi / 2


@settings(max_examples=40, deadline=None)
@given(l1=st.floats(0.1, 5.0), ratio=st.floats(1.01, 10.0),
       psi=st.floats(-np.pi / 2 + 1e-6, np.pi / 2), d=st.tuples(st.floats(-9, 9), st.floats(-9, 9)))
def test_canonical_2d_parameters_are_recovered(l1, ratio, psi, d):
    phi = np.array([l1, l1 * ratio, psi, *d])
    recovered = Ellipsoid.from_paper(phi).to_paper().as_vector()
    assert recovered == pytest.approx(phi, rel=1e-9, abs=1e-9)


def test_first_axis_points_at_psi():
    # Eq. 3.39 with R(ψ) = [[cos, sin], [−sin, cos]]: the λ_1 axis is at angle ψ.
    ellipsoid = Ellipsoid.from_paper(PaperParams([0.5, 4.0], [np.pi / 6], [1.0, 1.0]))
    tip = np.array([1.0, 1.0]) + 2.0 * np.array([math.cos(np.pi / 6), math.sin(np.pi / 6)])
    assert ellipsoid.evaluate(tip) == pytest.approx(0.0, abs=1e-12)


def test_reference_makes_parameters_continuous():
    # An ellipse turning through ψ = π/2, where the canonical ψ wraps to −π/2.
    angles = np.linspace(1.2, 2.2, 21)
    reference = None
    psis, lambdas = [], []
    for angle in angles:
        axes = rotation(angle)
        params = Ellipsoid([0.0, 0.0], (axes * [0.25, 4.0]) @ axes.T).to_paper(reference=reference)
        reference = params
        psis.append(params.psi[0])
        lambdas.append(params.lambdas)
    assert np.allclose(psis, angles, atol=1e-9)
    assert np.allclose(lambdas, [0.5, 2.0])
    canonical = Ellipsoid([0.0, 0.0], (rotation(2.0) * [0.25, 4.0]) @ rotation(2.0).T)
    assert canonical.to_paper().psi[0] == pytest.approx(2.0 - np.pi)


def test_rotation_by_pi_in_3d_has_real_parameters():
    # eigh orders the axes of diag(4, 1, 9) into a rotation by π, which has no real
    # principal logarithm; the axes are re-signed instead.
    ellipsoid = Ellipsoid(np.zeros(3), np.diag([4.0, 1.0, 9.0]))
    params = ellipsoid.to_paper()
    assert np.all(np.isfinite(params.psi))
    assert np.allclose(Ellipsoid.from_paper(params).shape, ellipsoid.shape, atol=1e-12)


def test_affine_round_trip():
    ellipsoid = Ellipsoid.from_paper(PaperParams([0.3, 2.0], [0.4], [1.0, -1.0]))
    A, b = ellipsoid.to_affine()
    assert np.allclose(A, A.T) and np.all(np.linalg.eigvalsh(A) > 0)
    assert np.allclose(A @ A, ellipsoid.shape)
    back = Ellipsoid.from_affine(A, b)
    assert np.allclose(back.shape, ellipsoid.shape) and np.allclose(back.center, [1.0, -1.0])
    # Any nonsingular A describes the same set as its symmetric root.
    Q = rotation(1.1)
    other = Ellipsoid.from_affine(Q @ A, Q @ b)
    assert np.allclose(other.shape, ellipsoid.shape) and np.allclose(other.center, [1.0, -1.0])


@pytest.mark.parametrize(("dim", "unit_volume"), [(1, 2.0), (2, np.pi), (3, 4 * np.pi / 3)])
def test_volume_has_unit_ball_constant(dim, unit_volume):
    assert Ellipsoid(np.zeros(dim), np.eye(dim)).volume == pytest.approx(unit_volume)
    assert Ellipsoid(np.zeros(dim), np.eye(dim) / 4).volume == pytest.approx(
        unit_volume * 2 ** dim)


def test_contains_is_vectorised():
    ellipsoid = Ellipsoid([0.0, 0.0], np.diag([1.0, 0.25]))
    assert ellipsoid.contains([0.0, 1.9]) is True
    assert ellipsoid.contains([0.9, 1.0]) is False
    grid = np.zeros((3, 4, 2))
    grid[1, :, 0] = 2.0
    assert ellipsoid.contains(grid).shape == (3, 4)
    assert ellipsoid.contains(grid).tolist() == [[True] * 4, [False] * 4, [True] * 4]
    assert ellipsoid.contains([1.0 + 1e-12, 0.0]) and not ellipsoid.contains([1.0 + 1e-6, 0.0])
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 2\)"):
        ellipsoid.contains([[1.0, 2.0, 3.0]])


def test_invalid_parameters():
    with pytest.raises(InvalidInputError, match="positive definite"):
        Ellipsoid([0.0, 0.0], np.diag([1.0, -1.0]))
    with pytest.raises(InvalidInputError, match="symmetric"):
        Ellipsoid([0.0, 0.0], [[1.0, 0.5], [0.0, 1.0]])
    with pytest.raises(InvalidInputError, match="positive"):
        PaperParams([1.0, 0.0], [0.0], [0.0, 0.0])
    with pytest.raises(InvalidInputError, match="phi"):
        PaperParams.from_vector(np.ones(4))
    with pytest.raises(InvalidInputError, match="nonsingular"):
        Ellipsoid.from_affine(np.ones((2, 2)), np.zeros(2))
