"""The Gaussian-kernel SVM dual of Eq. 3.9–3.12, one reference suite run against every solver.

The reference quantities (Q, the KKT conditions, the analytic two-sample solution) are
computed here independently of ``pss_opt.opt.svm``. The second half runs the same suite
on libsvm's C-SVC dual (``formulation="c-svc"``) against the explicit solvers and libsvm.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from pss_opt.errors import InvalidInputError, SolverError, UnknownNameError
from pss_opt.opt import Status, available_solvers
from pss_opt.opt.svm import FORMULATIONS, KernelSVM, fit_svm, formulations

SOLVERS = available_solvers("svm")
EXACT = tuple(s for s in SOLVERS if s != "sklearn")  # sklearn solves the C-SVM, not Eq. 3.11
CSVC = tuple(s for s in EXACT if s != "lsvm")  # the explicit solvers of libsvm's problem


# --------------------------------------------------------------------------- data


def blobs(m=100, seed=0):
    """Two Gaussian blobs in 2-D, 3 standard deviations apart."""
    rng = np.random.default_rng(seed)
    y = np.where(np.arange(m) % 2 == 0, 1.0, -1.0)
    X = rng.normal(scale=0.4, size=(m, 2))
    X[:, 0] += 1.5 * y
    return X, y


def circle_ring(m=160, seed=0):
    """A disc of radius 0.6 (+1) inside a ring 1.2 ≤ r ≤ 1.6 (−1)."""
    rng = np.random.default_rng(seed)
    y = np.where(np.arange(m) % 2 == 0, 1.0, -1.0)
    r = np.where(y > 0, 0.6 * np.sqrt(rng.uniform(size=m)), rng.uniform(1.2, 1.6, m))
    t = rng.uniform(0, 2 * np.pi, m)
    return np.c_[r * np.cos(t), r * np.sin(t)], y


def sphere_shell(m=240, seed=0):
    """Boundary-like 3-D data: points within 0.3 of the unit sphere, +1 inside."""
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(m, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    r = 1 + rng.uniform(-0.3, 0.3, m)
    return directions * r[:, None], np.where(r < 1, 1.0, -1.0)


DATA = {  # name: (generator, sigma, nu)
    "blobs": (blobs, 1.0, 1000.0),
    "circle_ring": (circle_ring, 0.5, 100.0),
    "sphere_shell": (sphere_shell, 0.5, 10.0),
}


@cache
def fitted(name: str, solver: str, **options) -> KernelSVM:
    make, sigma, nu = DATA[name]
    X, y = make()
    return fit_svm(X, y, sigma=sigma, nu=nu, solver=solver, **options)


def dual_matrix(X, y, sigma, nu):
    """Q = I/ν + D(K + eeᵀ)D of Eq. 3.12."""
    K = np.exp(-cdist(X, X, "sqeuclidean") / sigma**2)
    return np.eye(len(y)) / nu + np.outer(y, y) * (K + 1)


def full_weights(svm: KernelSVM, y) -> np.ndarray:
    """The dual weights u of all samples (zero off the support)."""
    u = np.zeros(len(y))
    u[svm.support_] = y[svm.support_] * svm.dual_coef_
    return u


def grid_near_data(X, sigma, n=201):
    """A dense grid over the bounding box of X, within σ of some sample."""
    axes = [np.linspace(lo, hi, n) for lo, hi in zip(X.min(0), X.max(0), strict=True)]
    grid = np.stack(np.meshgrid(*axes), axis=-1).reshape(-1, X.shape[1])
    return grid[cKDTree(X).query(grid)[0] <= sigma]


def assert_kkt(svm, X, y, tol=1e-6):
    """u ≥ 0, g = Qu − e ≥ 0, uᵢgᵢ = 0 on every sample; objective ½uᵀQu − eᵀu."""
    Q = dual_matrix(X, y, svm.sigma, svm.nu)
    u = full_weights(svm, y)
    g = Q @ u - 1
    assert u.min() >= 0
    assert g.min() >= -tol
    assert np.abs(u * g).max() <= tol * max(1.0, u.max())
    assert svm.info_.objective == pytest.approx(0.5 * u @ Q @ u - u.sum(), rel=1e-9)


# --------------------------------------------------------------------------- registry


def test_solvers_listed_default_first():
    assert SOLVERS[0] == "clarabel"
    order = ("clarabel", "cvxpy", "casadi", "lsvm", "sklearn")
    assert list(SOLVERS) == [s for s in order if s in SOLVERS]


# --------------------------------------------------------------------------- known answers


@pytest.mark.parametrize("solver", EXACT)
def test_two_samples_analytic(solver):
    # Two samples: by symmetry u₁ = u₂ = u with (Qu)₁ = 1, i.e. u = 1 / (1/ν + 1 − k).
    X, y, sigma, nu = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, -1.0]), 1.0, 10.0
    k = np.exp(-1.0)
    u = 1 / (1 / nu + 1 - k)
    svm = fit_svm(X, y, sigma=sigma, nu=nu, solver=solver)
    np.testing.assert_allclose(svm.dual_coef_[np.argsort(svm.support_)], [u, -u], rtol=1e-6)
    assert svm.intercept_ == pytest.approx(0.0, abs=1e-6)
    assert svm.info_.objective == pytest.approx(-u, rel=1e-7)  # ½uᵀQu − eᵀu with Qu = e
    np.testing.assert_allclose(svm.decision_function(X), [u * (1 - k), -u * (1 - k)], rtol=1e-6)


@pytest.mark.parametrize("name", ["blobs", "circle_ring"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_separable_data_classified(solver, name):
    make, _, _ = DATA[name]
    svm = fitted(name, solver)
    X, y = make()
    np.testing.assert_array_equal(svm.predict(X), y)
    X_new, y_new = make(seed=1)
    assert np.mean(svm.predict(X_new) == y_new) >= 0.99
    assert svm.info_.status is Status.OPTIMAL and svm.info_.solver == solver


@pytest.mark.parametrize("solver", EXACT)
def test_full_problem_kkt(solver):
    # A small first working set forces several rounds; KKT must hold on all samples.
    X, y = sphere_shell()
    svm = fitted("sphere_shell", solver, working_set=True, initial_size=30)
    assert_kkt(svm, X, y)
    assert_kkt(fitted("sphere_shell", solver), X, y)  # default strategy
    unpolished = fitted("sphere_shell", solver, working_set=True, polish=False, initial_size=30)
    assert_kkt(unpolished, X, y)


@pytest.mark.parametrize("solver", EXACT)
def test_exact_solvers_agree(solver):
    X, y = sphere_shell()
    ref, svm = fitted("sphere_shell", "clarabel", working_set=False), fitted("sphere_shell", solver)
    u_ref, u = full_weights(ref, y), full_weights(svm, y)
    assert np.abs(u - u_ref).max() <= 1e-4 * u_ref.max()
    assert svm.info_.objective == pytest.approx(ref.info_.objective, rel=1e-7)
    grid = grid_near_data(X, ref.sigma, n=25)
    F_ref = ref.decision_function(grid)
    assert np.abs(svm.decision_function(grid) - F_ref).max() <= 1e-4 * np.abs(F_ref).max()


@pytest.mark.parametrize("name", ["blobs", "circle_ring"])
@pytest.mark.parametrize("solver", EXACT)
def test_decisions_agree_with_libsvm(solver, name):
    # Far from the data F → b, whose sign differs between the problems; compare near it.
    X, _ = DATA[name][0]()
    grid = grid_near_data(X, DATA[name][1])
    agree = fitted(name, solver).predict(grid) == fitted(name, "sklearn").predict(grid)
    assert agree.mean() >= 0.999


@pytest.mark.parametrize("solver", EXACT)
def test_sign_convention(solver):
    X, y = sphere_shell()
    svm = fitted("sphere_shell", solver)
    np.testing.assert_array_equal(np.sign(svm.dual_coef_), y[svm.support_])  # d_c u_c, u ≥ 0
    assert svm.intercept_ == pytest.approx(svm.dual_coef_.sum(), rel=1e-12)  # b = Σ d_c u_c
    assert np.mean(np.sign(svm.decision_function(X)) == y) > 0.95  # F > 0 in mode i (+1)


# --------------------------------------------------------------------------- derivatives


@pytest.mark.parametrize("solver", SOLVERS)
def test_gradient_matches_finite_differences(solver):
    svm = fitted("sphere_shell", solver)
    x = np.random.default_rng(3).uniform(-1.3, 1.3, size=(40, 3))
    h = 1e-5
    fd = np.stack([(svm.decision_function(x + h * e) - svm.decision_function(x - h * e)) / (2 * h)
                   for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(svm.gradient(x), fd, atol=1e-6 * np.abs(fd).max())


@settings(max_examples=40, deadline=None)
@given(arrays(float, 3, elements=st.floats(-2, 2)))
def test_gradient_property(x):
    svm = fitted("sphere_shell", "clarabel")
    h = 1e-6
    fd = [(svm.decision_function(x + h * e) - svm.decision_function(x - h * e)) / (2 * h)
          for e in np.eye(3)]
    np.testing.assert_allclose(svm.gradient(x), fd, atol=1e-6 * max(1.0, np.abs(fd).max()))


@pytest.mark.parametrize("symbol", ["SX", "MX"])
@pytest.mark.parametrize("solver", SOLVERS)
def test_casadi_expr_matches_numpy(solver, symbol):
    ca = pytest.importorskip("casadi")
    svm = fitted("sphere_shell", solver)
    x = getattr(ca, symbol).sym("x", 3)
    F = svm.casadi_expr(x)
    f = ca.Function("F", [x], [F, ca.gradient(F, x)])
    points = np.random.default_rng(4).uniform(-1.3, 1.3, size=(10, 3))
    values, grads = f.map(len(points))(points.T)
    np.testing.assert_allclose(values.full().ravel(), svm.decision_function(points), rtol=1e-12,
                               atol=1e-12)
    np.testing.assert_allclose(grads.full().T, svm.gradient(points), rtol=1e-10, atol=1e-12)


def test_single_point_calls():
    svm = fitted("sphere_shell", "clarabel")
    x = np.array([0.2, -0.1, 0.3])
    assert isinstance(svm.decision_function(x), float)
    assert svm.decision_function(x) == pytest.approx(svm.decision_function(x[None])[0])
    assert svm.gradient(x).shape == (3,)
    assert svm.predict(x) in (1, -1)
    assert svm.predict(np.zeros((0, 3))).shape == (0,)


# --------------------------------------------------------------------------- bad input


def _case(**change):
    X, y = blobs(20)
    args = {"X": X, "labels": y, "sigma": 1.0, "nu": 10.0, **change}
    return args


@pytest.mark.parametrize("args, message", [
    (_case(X=np.where(np.eye(20, 2) > 0, np.nan, blobs(20)[0])), "NaN"),
    (_case(X=np.ones(20)), "2-dimensional"),
    (_case(X=np.ones((20, 0))), "at least one column"),
    (_case(X=np.ones((1, 2)), labels=[1.0]), "at least 2 rows"),
    (_case(labels=np.ones(19)), "shape"),
    (_case(labels=np.r_[np.zeros(10), np.ones(10)]), r"\+1 \(mode i"),
    (_case(labels=np.full(20, -1.0)), "both modes"),
    (_case(sigma=0.0), "sigma must be a positive"),
    (_case(sigma=-1.0), "sigma must be a positive"),
    (_case(nu=np.inf), "nu must be a positive"),
    (_case(nu="a lot"), "nu must be a positive"),
    (_case(bogus=1), r"unknown option .*bogus.*accepts"),
    (_case(kkt_tol=0), "kkt_tol must be a positive"),
    (_case(solver="lsvm", alpha=1.0), r"alpha must lie in \(0, 2/nu\)"),
    (_case(settings={"no_such_setting": 1}), "bad Clarabel settings"),
])
def test_invalid_input_is_explained(args, message):
    with pytest.raises(InvalidInputError, match=message):
        fit_svm(args.pop("X"), args.pop("labels"), **args)


def test_unknown_solver_lists_choices():
    X, y = blobs(20)
    with pytest.raises(UnknownNameError, match="clarabel"):
        fit_svm(X, y, sigma=1.0, nu=1.0, solver="libsvm")


def test_evaluation_rejects_wrong_dimension():
    svm = fitted("sphere_shell", "clarabel")
    with pytest.raises(InvalidInputError, match=r"shape \(n, 3\)"):
        svm.decision_function(np.zeros((4, 2)))
    with pytest.raises(InvalidInputError, match="NaN"):
        svm.gradient([np.nan, 0.0, 0.0])
    ca = pytest.importorskip("casadi")
    with pytest.raises(InvalidInputError, match=r"column of shape \(3, 1\)"):
        svm.casadi_expr(ca.SX.sym("x", 2))


@pytest.mark.parametrize("solver, options", [
    ("lsvm", {"max_iter": 2}),
    ("clarabel", {"initial_size": 5, "max_rounds": 1}),
])
def test_unconverged_solve_raises(solver, options):
    X, y = sphere_shell()
    with pytest.raises(SolverError, match=solver) as err:
        fit_svm(X, y, sigma=0.5, nu=10.0, solver=solver, **options)
    assert err.value.status is Status.MAX_ITERATIONS


# --------------------------------------------------------------------------- result object


@pytest.mark.parametrize("solver", SOLVERS)
def test_deterministic(solver):
    make, sigma, nu = DATA["circle_ring"]
    X, y = make()
    a = fitted("circle_ring", solver)
    b = fit_svm(X, y, sigma=sigma, nu=nu, solver=solver)
    np.testing.assert_array_equal(a.support_, b.support_)
    np.testing.assert_array_equal(a.dual_coef_, b.dual_coef_)
    assert a.intercept_ == b.intercept_


def test_result_is_immutable():
    svm = fitted("blobs", "clarabel")
    with pytest.raises(dataclasses.FrozenInstanceError):
        svm.sigma = 2.0
    with pytest.raises(ValueError, match="read-only"):
        svm.dual_coef_[0] = 0.0
    assert "KernelSVM(n_support=" in repr(svm)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(6, 40), st.sampled_from([0.3, 1.0, 3.0]),
       st.sampled_from([0.1, 10.0, 1000.0]))
def test_kkt_on_random_data(seed, m, sigma, nu):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(m, 2))
    y = np.where(np.arange(m) % 3 == 0, 1.0, -1.0)
    rng.shuffle(y)
    svm = fit_svm(X, y, sigma=sigma, nu=nu, initial_size=4)
    assert_kkt(svm, X, y)


# --------------------------------------------------------------------------- formulations


def test_formulations_by_solver():
    assert FORMULATIONS == ("lsvm", "c-svc")
    for solver in CSVC:
        assert formulations(solver) == ("lsvm", "c-svc")
    assert formulations("lsvm") == ("lsvm",)
    assert formulations("sklearn") == ("c-svc",)
    with pytest.raises(UnknownNameError, match="clarabel"):
        formulations("libsvm")


@pytest.mark.parametrize("solver", SOLVERS)
def test_default_formulation_is_recorded(solver):
    # every solver's own: the paper's LSVM dual, except libsvm, which solves the C-SVC
    svm = fitted("circle_ring", solver)
    assert svm.formulation_ == ("c-svc" if solver == "sklearn" else "lsvm")
    assert f"formulation={svm.formulation_!r}" in repr(svm)


@pytest.mark.parametrize("solver, formulation, message", [
    ("lsvm", "c-svc", r"'lsvm' solves only formulation 'lsvm', not 'c-svc'.*'clarabel'"),
    ("sklearn", "lsvm", r"'sklearn' solves only formulation 'c-svc', not 'lsvm'.*'clarabel'"),
    ("clarabel", "hinge", r"formulation must be one of \('lsvm', 'c-svc'\)"),
    ("clarabel", 1, "formulation must be one of"),
])
def test_unsupported_formulation_is_explained(solver, formulation, message):
    X, y = blobs(20)
    with pytest.raises(InvalidInputError, match=message):
        fit_svm(X, y, sigma=1.0, nu=10.0, solver=solver, formulation=formulation)


# --------------------------------------------------------------------------- C-SVC


def csvc_margins(svm, X, y):
    """(α, r) of a C-SVC solution: all weights α ≥ 0 and r = y F(x) − 1, F evaluated here."""
    alpha = full_weights(svm, y)
    K = np.exp(-cdist(X, X, "sqeuclidean") / svm.sigma**2)
    F = K @ (y * alpha) + svm.intercept_
    # two sums of the same terms in another order: rounding grows with max |F| (~16)
    np.testing.assert_allclose(svm.decision_function(X), F, rtol=1e-10, atol=1e-10)
    return alpha, y * F - 1


def assert_csvc_kkt(svm, X, y, tol=1e-6):
    """KKT of min ½αᵀDKDα − eᵀα s.t. yᵀα = 0, 0 ≤ α ≤ C on every sample; the objective.

    r ≥ 0 where α = 0, r = 0 where 0 < α < C, r ≤ 0 where α = C, written as
    complementarity relative to the box (an interior point stops just inside it).
    """
    C = svm.nu
    alpha, r = csvc_margins(svm, X, y)
    K = np.exp(-cdist(X, X, "sqeuclidean") / svm.sigma**2)
    assert svm.formulation_ == "c-svc"
    assert alpha.min() >= 0 and alpha.max() <= C
    assert abs(y @ alpha) <= tol * C
    assert np.max(np.maximum(r, 0) * alpha) <= tol * C  # r > 0 only where α = 0
    assert np.max(np.maximum(-r, 0) * (C - alpha)) <= tol * C  # r < 0 only where α = C
    H = np.outer(y, y) * K
    assert svm.info_.objective == pytest.approx(0.5 * alpha @ H @ alpha - alpha.sum(), rel=1e-9)


def assert_csvc_exact(svm, X, y, tol=1e-9):
    """Polished: every weight at 0, at C, or free with y F = 1, to round-off."""
    C = svm.nu
    alpha, r = csvc_margins(svm, X, y)
    lower, upper = alpha == 0, alpha == C
    free = ~lower & ~upper
    assert free.any()
    assert r[lower].min() >= -tol and (not upper.any() or r[upper].max() <= tol)
    assert np.abs(r[free]).max() <= tol
    assert abs(y @ alpha) <= tol * C


@cache
def libsvm(name: str) -> KernelSVM:
    """libsvm with a tight tolerance (its kernel cache is single precision: F to ~1e-6)."""
    make, sigma, nu = DATA[name]
    X, y = make()
    return fit_svm(X, y, sigma=sigma, nu=nu, solver="sklearn", tol=1e-8)


@pytest.mark.parametrize("solver", CSVC)
def test_csvc_two_samples_analytic(solver):
    # Two samples: yᵀα = 0 gives α₁ = α₂ = α, the objective α²(1 − k) − 2α, so
    # α = 1 / (1 − k) below C, b = 0 by symmetry, objective −α.
    X, y, sigma = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, -1.0]), 1.0
    k = np.exp(-1.0)
    alpha = 1 / (1 - k)
    svm = fit_svm(X, y, sigma=sigma, nu=10.0, solver=solver, formulation="c-svc")
    np.testing.assert_allclose(svm.dual_coef_[np.argsort(svm.support_)], [alpha, -alpha],
                               rtol=1e-9)
    assert svm.intercept_ == pytest.approx(0.0, abs=1e-9)
    assert svm.info_.objective == pytest.approx(-alpha, rel=1e-9)
    np.testing.assert_allclose(svm.decision_function(X), y, rtol=1e-9)  # on the margin
    # With C = 0.5 < 1/(1 − k) both weights sit at C and no free weight fixes b: the KKT
    # conditions y F ≤ 1 hold for every |b| ≤ 1 − C(1 − k).
    bounded = fit_svm(X, y, sigma=sigma, nu=0.5, solver=solver, formulation="c-svc")
    np.testing.assert_allclose(np.abs(bounded.dual_coef_), 0.5, rtol=1e-7)
    assert abs(bounded.intercept_) <= 1 - 0.5 * (1 - k) + 1e-7
    assert bounded.info_.status is Status.OPTIMAL


@pytest.mark.parametrize("solver", CSVC + ("sklearn",))
def test_csvc_known_optimum_with_bias(solver):
    # Three separable samples; the third far away (its kernel with the others is 0). All
    # three are free support vectors (y F = 1), which with yᵀα = 0 is a linear system.
    X = np.array([[0.0], [1.0], [30.0]])
    y = np.array([1.0, -1.0, -1.0])
    K = np.exp(-cdist(X, X, "sqeuclidean"))
    A = np.zeros((4, 4))
    A[:3, :3] = np.outer(y, y) * K
    A[:3, 3] = A[3, :3] = y
    solution = np.linalg.solve(A, [1.0, 1.0, 1.0, 0.0])
    alpha, b = solution[:3], solution[3]
    assert np.all(alpha > 0) and np.all(alpha < 100.0) and abs(b) > 0.1  # free, b ≠ 0
    tight = {"tol": 1e-10} if solver == "sklearn" else {}
    svm = fit_svm(X, y, sigma=1.0, nu=100.0, solver=solver, formulation="c-svc", **tight)
    coef = np.zeros(3)
    coef[svm.support_] = svm.dual_coef_
    np.testing.assert_allclose(coef, y * alpha, rtol=1e-6)
    assert svm.intercept_ == pytest.approx(b, rel=1e-6)
    np.testing.assert_allclose(svm.decision_function(X), y, atol=1e-6)


@pytest.mark.parametrize("solver", CSVC)
def test_csvc_full_problem_kkt(solver):
    X, y = sphere_shell()
    C = DATA["sphere_shell"][2]
    # a small first working set forces several rounds; KKT must hold on all samples
    several = fitted("sphere_shell", solver, formulation="c-svc", initial_size=30)
    default = fitted("sphere_shell", solver, formulation="c-svc")
    unpolished = fitted("sphere_shell", solver, formulation="c-svc", polish=False,
                        initial_size=30)
    for svm in (several, default, unpolished):
        assert_csvc_kkt(svm, X, y)
        assert svm.info_.status is Status.OPTIMAL
    for svm in (several, default):  # polished: exact
        assert "polished" in svm.info_.raw_status
        assert_csvc_exact(svm, X, y)
    alpha = full_weights(default, y)
    assert 0 < np.sum(alpha == C) < np.sum(alpha > 0)  # both bounded and free weights
    assert np.sum(alpha > 0) < len(y) / 2  # the working set did not need every sample


@pytest.mark.parametrize("name", list(DATA))
@pytest.mark.parametrize("solver", CSVC)
def test_csvc_matches_libsvm(solver, name):
    # The same problem: decision values agree to libsvm's precision and every sign, on
    # the data and on a grid within σ of it, is the same (no sample excluded).
    make, sigma, _ = DATA[name]
    X, y = make()
    svm, ref = fitted(name, solver, formulation="c-svc"), libsvm(name)
    points = np.vstack([X, grid_near_data(X, sigma, n=201 if X.shape[1] == 2 else 41)])
    F, F_ref = svm.decision_function(points), ref.decision_function(points)
    assert np.abs(F - F_ref).max() <= 1e-5 * max(1.0, np.abs(F_ref).max())
    np.testing.assert_array_equal(np.sign(F), np.sign(F_ref))
    np.testing.assert_array_equal(np.sort(svm.support_), np.sort(ref.support_))
    assert svm.intercept_ == pytest.approx(ref.intercept_, abs=1e-5)
    assert svm.info_.objective == pytest.approx(ref.info_.objective, rel=1e-7)
    assert svm.info_.objective < ref.info_.objective + 1e-9  # exact is at least as low


@pytest.mark.parametrize("solver", CSVC)
def test_csvc_exact_solvers_agree(solver):
    X, y = sphere_shell()
    ref = fitted("sphere_shell", "clarabel", formulation="c-svc", working_set=False)
    svm = fitted("sphere_shell", solver, formulation="c-svc")
    assert np.abs(full_weights(svm, y) - full_weights(ref, y)).max() <= 1e-7 * ref.nu
    assert svm.intercept_ == pytest.approx(ref.intercept_, abs=1e-9)
    grid = grid_near_data(X, ref.sigma, n=25)
    assert np.abs(svm.decision_function(grid) - ref.decision_function(grid)).max() <= 1e-9


@pytest.mark.parametrize("solver", CSVC)
def test_csvc_repeated_samples_polished(solver):
    # Repeated support vectors make the polish's linear system singular (the weights of
    # repeats are not unique, F is): the solution is still polished to the exact optimum.
    X, y = circle_ring()
    ref = fitted("circle_ring", "clarabel", formulation="c-svc")
    repeat = ref.support_[:10]
    X2, y2 = np.vstack([X, X[repeat]]), np.r_[y, y[repeat]]
    sigma, nu = DATA["circle_ring"][1:]
    svm = fit_svm(X2, y2, sigma=sigma, nu=nu, solver=solver, formulation="c-svc")
    assert "polished" in svm.info_.raw_status
    assert_csvc_exact(svm, X2, y2)
    assert svm.info_.objective < ref.info_.objective  # more samples to fit
    sk = fit_svm(X2, y2, sigma=sigma, nu=nu, solver="sklearn", tol=1e-8)
    grid = grid_near_data(X, sigma, n=101)
    np.testing.assert_allclose(svm.decision_function(grid), sk.decision_function(grid),
                               atol=1e-5)


def test_csvc_differs_from_lsvm():
    # two problems: the same data give other weights, bias and support
    X, y = sphere_shell()
    lsvm, csvc = fitted("sphere_shell", "clarabel"), fitted("sphere_shell", "clarabel",
                                                            formulation="c-svc")
    assert lsvm.formulation_ == "lsvm" and csvc.formulation_ == "c-svc"
    assert len(lsvm.support_) != len(csvc.support_)
    assert abs(lsvm.intercept_ - csvc.intercept_) > 0.1
    assert lsvm.intercept_ == pytest.approx(lsvm.dual_coef_.sum(), rel=1e-12)
    assert csvc.dual_coef_.sum() == pytest.approx(0.0, abs=1e-9)  # yᵀα = 0
    assert np.all(np.abs(csvc.dual_coef_) <= csvc.nu)


def test_csvc_unconverged_solve_raises():
    X, y = sphere_shell()
    with pytest.raises(SolverError, match="c-svc") as err:
        fit_svm(X, y, sigma=0.5, nu=10.0, formulation="c-svc", initial_size=5, max_rounds=1)
    assert err.value.status is Status.MAX_ITERATIONS


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(6, 40), st.sampled_from([0.3, 1.0, 3.0]),
       st.sampled_from([0.1, 10.0, 1000.0]), st.booleans())
def test_csvc_kkt_on_random_data(seed, m, sigma, nu, polish):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(m, 2))
    y = np.where(np.arange(m) % 3 == 0, 1.0, -1.0)
    rng.shuffle(y)
    svm = fit_svm(X, y, sigma=sigma, nu=nu, formulation="c-svc", initial_size=4, polish=polish)
    assert_csvc_kkt(svm, X, y)
