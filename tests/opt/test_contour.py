"""Boundary contour (section 3.5, Eq. 3.18–3.30) against analytic boundaries, every solver."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pss_opt.errors import InvalidInputError, SolverError, UnknownNameError
from pss_opt.opt import Status, available_solvers
from pss_opt.opt.contour import _coefficient_map, _continuity_system, fit_contour

SOLVERS = available_solvers("contour")


# --------------------------------------------------------------------------- boundaries


class Sphere:
    """F(x) = r² - ‖x‖²: a circle of radius r in the plane, or a sphere sliced at ``fixed``."""

    def __init__(self, r: float = 1.0, n_features: int = 2):
        self.r = r
        self.n_features_in_ = n_features

    def decision_function(self, X):
        return self.r**2 - np.sum(np.asarray(X) ** 2, axis=1)

    def gradient(self, X):
        return -2.0 * np.asarray(X)

    def casadi_expr(self, x):
        return self.r**2 - ca.sumsqr(x)


class KernelExpansion:
    """F(x) = Σ_c a_c exp(-‖x - s_c‖² / (scale σ²)) + b, the SVM's attributes and methods.

    ``scale = 1`` is the SVM convention; any other value makes the attributes disagree
    with the methods (the solvers must then use ``casadi_expr``).
    """

    def __init__(self, sv, coef, intercept, sigma, scale=1.0):
        self.support_vectors_ = sv
        self.dual_coef_ = coef
        self.intercept_ = intercept
        self.sigma = sigma
        self._width = scale * sigma**2

    def decision_function(self, X):
        d2 = ((np.asarray(X)[:, None, :] - self.support_vectors_[None]) ** 2).sum(-1)
        return np.exp(-d2 / self._width) @ self.dual_coef_ + self.intercept_

    def gradient(self, X):
        diff = np.asarray(X)[:, None, :] - self.support_vectors_[None]
        w = np.exp(-(diff**2).sum(-1) / self._width) * self.dual_coef_
        return -2.0 / self._width * np.einsum("nc,ncd->nd", w, diff)

    def casadi_expr(self, x):
        sv = ca.DM(self.support_vectors_)
        d2 = ca.sum2((sv - ca.repmat(x.T, sv.shape[0], 1)) ** 2)
        return ca.dot(ca.DM(self.dual_coef_), ca.exp(-d2 / self._width)) + self.intercept_


class Generic:
    """Hides the kernel attributes, so only the generic casadi_expr path applies."""

    def __init__(self, inner):
        self._inner = inner

    def decision_function(self, X):
        return self._inner.decision_function(X)

    def gradient(self, X):
        return self._inner.gradient(X)

    def casadi_expr(self, x):
        return self._inner.casadi_expr(x)


def sphere_expansion(n_sv=60, r=1.0, sigma=0.7, seed=0, scale=1.0):
    """A 3-D Gaussian expansion fitted by least squares to r² - ‖x‖² near the sphere."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n_sv, 3))
    sv = u / np.linalg.norm(u, axis=1, keepdims=True) * (r + 0.15 * rng.normal(size=(n_sv, 1)))
    v = rng.normal(size=(4 * n_sv, 3))
    x = v / np.linalg.norm(v, axis=1, keepdims=True) * rng.uniform(0.6, 1.4, (4 * n_sv, 1)) * r
    basis = np.exp(-((x[:, None] - sv[None]) ** 2).sum(-1) / (scale * sigma**2))
    sol = np.linalg.lstsq(np.c_[basis, np.ones(len(x))], r**2 - (x**2).sum(1), rcond=1e-10)[0]
    return KernelExpansion(sv, sol[:-1], sol[-1], sigma, scale)


def arc(radius, lo, hi, n, jitter=0.0, seed=0):
    th = np.linspace(lo, hi, n)
    rng = np.random.default_rng(seed)
    factor = 1.0 + jitter * rng.normal(size=(n, 1))
    factor[[0, -1]] = 1.0  # end nodes on the boundary, interior nodes perturbed
    return np.c_[np.cos(th), np.sin(th)] * radius * factor


# --------------------------------------------------------------------------- the curve model


def test_default_solver_is_listed_first():
    assert SOLVERS[0] == "sqp"
    assert set(SOLVERS) == {"sqp", "ipopt", "gradient"}


@settings(max_examples=30, deadline=None)
@given(st.integers(3, 12).flatmap(
    lambda n: arrays(float, (n, 2), elements=st.floats(-10, 10, allow_nan=False))))
def test_coefficients_are_the_minimum_norm_solution_of_AV_eq_Q(nodes):
    n = len(nodes)
    a_s, dq = _continuity_system(n)
    a = np.kron(a_s, np.eye(2))  # the paper's A (Eq. 3.21–3.23), V = [v_10; v_20; …]
    q = np.concatenate([(dq @ nodes).ravel(), np.zeros(2 * (n - 2))])  # Q (Eq. 3.24)
    v = (_coefficient_map(n) @ nodes).ravel()
    scale = 1.0 + np.abs(nodes).max()
    np.testing.assert_allclose(a @ v, q, atol=1e-10 * scale)
    np.testing.assert_allclose(v, np.linalg.lstsq(a, q, rcond=None)[0], atol=1e-10 * scale)
    null = np.linalg.svd(a)[2][a.shape[0]:]  # two free directions (one per coordinate)
    assert null.shape[0] == 2
    np.testing.assert_allclose(null @ v, 0.0, atol=1e-10 * scale)


def fitted_circle(solver="sqp", alpha_int=1e-3):
    nodes0 = arc(1.0, 0.3, 2.6, 9, jitter=0.05)
    return fit_contour(Sphere(1.0), [], nodes0, alpha_ext=1.0, alpha_int=alpha_int,
                       solver=solver)


def test_curve_is_C1_at_the_nodes_exactly():
    curve = fitted_circle()
    q, v1, v2 = curve.nodes, curve.v1, curve.v2
    np.testing.assert_allclose(q[:-1] + v1 + v2, q[1:], atol=1e-13)  # Eq. 3.19
    np.testing.assert_allclose(v1[:-1] + 2 * v2[:-1], v1[1:], atol=1e-13)  # Eq. 3.20
    s = np.arange(len(q), dtype=float)
    np.testing.assert_allclose(curve.z(s), q, atol=1e-13)
    eps = 1e-7  # one-sided limits from the left agree with the values at the nodes
    np.testing.assert_allclose(curve.z(s[1:] - eps), q[1:], atol=5 * eps)
    np.testing.assert_allclose(curve.dz(s[1:-1] - eps), curve.dz(s[1:-1]), atol=5 * eps)


def test_internal_energy_matches_the_integral_of_the_squared_second_derivative():
    curve = fitted_circle(alpha_int=0.3)
    h = 1e-4  # central differences of z inside each segment, Simpson's rule over s
    s = np.concatenate([c + np.linspace(2 * h, 1 - 2 * h, 201) for c in range(8)])
    zpp = (curve.z(s + h) - 2 * curve.z(s) + curve.z(s - h)) / h**2
    per_segment = (zpp**2).sum(-1).reshape(8, -1).mean(axis=1)  # z'' is constant per segment
    np.testing.assert_allclose(per_segment.sum(), curve.energy_int, rtol=1e-5)  # Eq. 3.27–3.28
    np.testing.assert_allclose(curve.energy_int, 4 * np.sum(curve.v2**2), rtol=1e-12)


def test_length_and_nearest_parameter():
    curve = fitted_circle()
    t = np.linspace(0.0, curve.s_max, 20001)
    polyline = np.linalg.norm(np.diff(curve.z(t), axis=0), axis=1).sum()
    np.testing.assert_allclose(curve.length, polyline, rtol=1e-7)

    s_true = np.random.default_rng(3).uniform(0.0, curve.s_max, 50)
    normal = curve.dz(s_true)[:, ::-1] * [1.0, -1.0]
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    points = curve.z(s_true) + 0.05 * normal  # well inside the radius of curvature
    s_hat = curve.nearest_parameter(points)
    np.testing.assert_allclose(s_hat, s_true, atol=1e-9)
    assert curve.nearest_parameter(curve.nodes[4]) == pytest.approx(4.0, abs=1e-9)
    with pytest.raises(InvalidInputError, match="s must lie"):
        curve.z(curve.s_max + 0.1)


def test_result_is_immutable():
    curve = fitted_circle()
    with pytest.raises(ValueError):
        curve.nodes[0, 0] = 5.0
    with pytest.raises(AttributeError):
        curve.energy = 0.0


# --------------------------------------------------------------------------- every solver


@pytest.mark.parametrize("solver", SOLVERS)
def test_nodes_and_curve_converge_onto_a_circle(solver):
    curve = fitted_circle(solver)
    assert curve.info.status is Status.OPTIMAL and curve.info.solver == solver
    assert np.abs(np.linalg.norm(curve.nodes, axis=1) - 1.0).max() < 2e-3
    s = np.linspace(0.0, curve.s_max, 801)
    assert np.abs(np.linalg.norm(curve.z(s), axis=1) - 1.0).max() < 5e-3
    np.testing.assert_array_equal(curve.nodes[[0, -1]], arc(1.0, 0.3, 2.6, 9, 0.05)[[0, -1]])
    assert curve.energy == pytest.approx(curve.energy_ext + 1e-3 * curve.energy_int, rel=1e-12)


@pytest.mark.parametrize("solver", SOLVERS)
def test_sphere_sliced_at_a_fixed_coordinate(solver):
    r, z0 = 1.5, 0.9  # the slice is a circle of radius √(r² - z0²) = 1.2
    nodes0 = arc(1.2, -0.5, 1.5, 7) * [[1.0], [0.8], [0.85], [1.1], [0.9], [1.15], [1.0]]
    curve = fit_contour(Sphere(r, 3), [z0], nodes0, alpha_ext=1.0, alpha_int=1e-3,
                        solver=solver)
    np.testing.assert_array_equal(curve.fixed, [z0])
    assert np.abs(np.linalg.norm(curve.nodes, axis=1) - 1.2).max() < 2e-3


def test_exact_solvers_agree_and_gradient_descent_is_never_better():
    nodes0 = arc(1.0, 0.3, 2.6, 9, jitter=0.05)
    energies = {s: fit_contour(Sphere(), [], nodes0, alpha_ext=1.0, alpha_int=0.1,
                               solver=s).energy for s in SOLVERS}
    assert energies["ipopt"] == pytest.approx(energies["sqp"], rel=1e-6)
    assert energies["gradient"] >= energies["sqp"] * (1 - 1e-9)
    assert energies["gradient"] == pytest.approx(energies["sqp"], rel=1e-3)


def test_kernel_expansion_with_a_fixed_coordinate():
    kernel = sphere_expansion()
    z0 = 0.4
    rho = np.sqrt(1 - z0**2)
    nodes0 = arc(rho, 0.3, 2.6, 9, jitter=0.05, seed=1)
    fits = {s: fit_contour(kernel, [z0], nodes0, alpha_ext=1.0, alpha_int=0.05, solver=s)
            for s in ("sqp", "ipopt")}
    # the generic casadi_expr path builds the same energy as the kernel fast path
    fits["generic"] = fit_contour(Generic(kernel), [z0], nodes0, alpha_ext=1.0,
                                  alpha_int=0.05)
    # an expansion whose attributes do not reproduce its decision function falls back too
    wide = sphere_expansion(scale=2.0)
    wide_fits = [fit_contour(obj, [z0], nodes0, alpha_ext=1.0, alpha_int=0.05)
                 for obj in (wide, Generic(wide))]
    reference = fits["sqp"].energy
    for fit in fits.values():
        assert fit.energy == pytest.approx(reference, rel=1e-6)
        np.testing.assert_allclose(fit.nodes, fits["sqp"].nodes, atol=1e-5)
    assert wide_fits[0].energy == pytest.approx(wide_fits[1].energy, rel=1e-9)
    assert np.abs(np.linalg.norm(fits["sqp"].nodes, axis=1) - rho).max() < 0.05


# --------------------------------------------------------------------------- end nodes


@pytest.mark.parametrize("solver", SOLVERS)
def test_end_nodes_extend_to_the_furthest_observed_samples(solver):
    data = arc(1.0, 0.2, 2.9, 60)  # observed boundary samples B_ij
    nodes0 = data[20:41:4]  # started from samples around the centre of the boundary
    curve = fit_contour(Sphere(), [], nodes0, alpha_ext=1.0, alpha_int=1e-3, solver=solver,
                        data=data)
    np.testing.assert_array_equal(curve.nodes[0], data[0])
    np.testing.assert_array_equal(curve.nodes[-1], data[-1])
    assert np.abs(np.linalg.norm(curve.nodes, axis=1) - 1.0).max() < 2e-3
    np.testing.assert_allclose(curve.length, 2.7, rtol=2e-3)
    gaps = np.linalg.norm(np.diff(curve.nodes, axis=0), axis=1)
    assert gaps.max() < 1.2 * gaps.min()  # E_int spreads the interior nodes


# --------------------------------------------------------------------------- failures


@pytest.mark.parametrize("kwargs, match", [
    ({"nodes0": [[0.0, 1.0], [np.nan, 1.0], [1.0, 0.0]]}, "NaN"),
    ({"nodes0": [[0.0, 1.0], [1.0, 0.0]]}, "at least 3 nodes"),
    ({"nodes0": np.zeros((5, 3))}, "shape"),
    ({"fixed": [0.5]}, "fixed needs 0 values"),
    ({"alpha_ext": 0.0}, "alpha_ext must be a positive"),
    ({"alpha_int": -1.0}, "alpha_int must be a positive"),
    ({"alpha_int": np.nan}, "alpha_int must be a positive"),
    ({"data": [[np.inf, 0.0]]}, "data"),
    ({"max_iter": 5, "eta": 0.1}, "unknown option"),
    ({"svm": object()}, "decision_function"),
])
def test_invalid_input_is_a_clear_error(kwargs, match):
    args = {"svm": Sphere(), "fixed": [], "nodes0": arc(1.0, 0.3, 2.6, 5),
            "alpha_ext": 1.0, "alpha_int": 0.1}
    args.update(kwargs)
    with pytest.raises(InvalidInputError, match=match):
        fit_contour(args.pop("svm"), args.pop("fixed"), args.pop("nodes0"), **args)


def test_wrong_fixed_length_for_a_kernel_expansion():
    with pytest.raises(InvalidInputError, match="fixed needs 1 values"):
        fit_contour(sphere_expansion(), [], arc(1.0, 0.3, 2.6, 5), alpha_ext=1.0,
                    alpha_int=0.1)


def test_unknown_solver():
    with pytest.raises(UnknownNameError, match="sqp"):
        fit_contour(Sphere(), [], arc(1.0, 0.3, 2.6, 5), alpha_ext=1.0, alpha_int=0.1,
                    solver="newton")


@pytest.mark.parametrize("solver, options", [("sqp", {"max_iter": 1}),
                                             ("ipopt", {"max_iter": 1}),
                                             ("gradient", {"max_iter": 5})])
def test_unconverged_solver_raises(solver, options):
    with pytest.raises(SolverError) as err:
        fit_contour(Sphere(), [], arc(1.0, 0.3, 2.6, 9, jitter=0.1), alpha_ext=1.0,
                    alpha_int=0.1, solver=solver, **options)
    assert err.value.solver == solver and err.value.status is Status.MAX_ITERATIONS
