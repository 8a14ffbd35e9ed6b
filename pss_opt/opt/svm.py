"""Mode boundaries as Gaussian-kernel SVMs (section 3.3, Eq. 3.9–3.12).

The paper fits each boundary F_ij with the Lagrangian SVM of Mangasarian & Musicant
(2001, "Lagrangian support vector machines", JMLR 1). Its dual is a convex QP with only
bound constraints (the bias is penalised, so there is no equality constraint)::

    minimise   ½ uᵀQu − eᵀu   subject to  u ≥ 0,                       (Eq. 3.11)
    Q = I/ν + D (K(A, A) + eeᵀ) D,   K(x, a) = exp(−‖x − a‖² / σ_s²)   (Eq. 3.12, 3.9)

with D = diag(d), d_c = +1 for samples of mode i (just before contact) and −1 for mode j
(just after). The separating surface is ``K(x, A)Du − γ = 0`` with ``γ = −eᵀDu``, so

    F(x) = Σ_c d_c u_c K(x, a_c) + b,   b = Σ_c d_c u_c,

positive in mode i. Eq. 3.10 omits the bias b; it is part of the LSVM problem, so it is
kept here (``intercept_``).

Solvers (``solver=``), default first:

``clarabel``  the dual QP handed to Clarabel directly;
``cvxpy``     the dual QP written in CVXPY (a factor of the kernel part, no ``quad_form``);
``casadi``    the dual QP built symbolically in CasADi, its Hessian and Jacobian evaluated
              into sparse matrices that Clarabel solves;
``lsvm``      the Mangasarian–Musicant iteration ``u ← Q⁻¹(e + ((Qu − e) − αu)₊)``, the
              paper's method;
``sklearn``   libsvm's C-SVM (hinge loss, unpenalised bias) with C = ν; a baseline for
              decisions only, its weights solve a different problem.

The four exact solvers share one working-set (chunking) strategy, on by default except for
``lsvm``: the dual is solved on a subset W of the samples with the dense kernel of W, the
KKT conditions are checked on *all* samples, the worst violators are added and the
non-support vectors dropped, until no sample violates them. Each round is also polished
(solve Q_SS u_S = e on the guessed support S, accepted only if it satisfies the KKT
conditions). The answer is the solution of the full problem, at the cost of a few small
dense QPs instead of one large one.
"""

from __future__ import annotations

import inspect
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ..errors import InvalidInputError
from ._base import (
    CVXPY_STATUS,
    SolveInfo,
    Status,
    as_finite_array,
    check_status,
    get_backend,
    register,
)

__all__ = ["KernelSVM", "fit_svm"]

_POLISH_STEPS = 6  # active-set steps per polish attempt

# --------------------------------------------------------------------------- result


@dataclass(frozen=True, eq=False)
class KernelSVM:
    """A fitted boundary F(x) = Σ_c d_c u_c K(x, a_c) + b (Eq. 3.9–3.10), F > 0 in mode i.

    Immutable: a frozen dataclass whose arrays are read-only. Build it with
    :func:`fit_svm`.

    Attributes
    ----------
    support_vectors_ : ndarray, shape (n_sv, d)
        The samples a_c with a non-zero dual weight u_c.
    dual_coef_ : ndarray, shape (n_sv,)
        Signed weights d_c u_c of the support vectors.
    intercept_ : float
        The bias b (``dual_coef_.sum()`` for the LSVM solvers, libsvm's own for ``sklearn``).
    sigma : float
        Kernel width σ_s of Eq. 3.9.
    nu : float
        Penalty ν of Eq. 3.12.
    support_ : ndarray of int, shape (n_sv,)
        Indices of the support vectors in the training samples.
    info_ : SolveInfo
        Solver, status, objective ½uᵀQu − eᵀu (libsvm's own dual for ``sklearn``),
        iterations and seconds.
    """

    support_vectors_: np.ndarray = field(repr=False)
    dual_coef_: np.ndarray = field(repr=False)
    intercept_: float
    sigma: float  # σ_s, Eq. 3.9
    nu: float  # ν, Eq. 3.12
    support_: np.ndarray = field(repr=False)
    info_: SolveInfo = field(repr=False)

    def __post_init__(self):
        for name, dtype in (("support_vectors_", float), ("dual_coef_", float),
                            ("support_", np.intp)):
            array = np.array(getattr(self, name), dtype=dtype)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "intercept_", float(self.intercept_))

    def __repr__(self) -> str:
        return (f"KernelSVM(n_support={len(self.dual_coef_)}, n_features={self.n_features_in_}, "
                f"sigma={self.sigma:g}, nu={self.nu:g}, solver={self.info_.solver!r}, "
                f"status={self.info_.status.name})")

    @property
    def n_features_in_(self) -> int:
        """Dimension d of the samples."""
        return self.support_vectors_.shape[1]

    def decision_function(self, X) -> np.ndarray | float:
        """F(x) of Eq. 3.10 (with the bias) at each row of ``X`` (n, d); a float for one (d,)."""
        points, single = self._points(X)
        values = _gaussian_kernel(points, self.support_vectors_, self.sigma) @ self.dual_coef_
        values += self.intercept_
        return float(values[0]) if single else values

    def gradient(self, X) -> np.ndarray:
        """∂F/∂x = −(2/σ_s²) Σ_c d_c u_c K(x, a_c)(x − a_c) at each row of ``X``: (n, d) or (d,)."""
        points, single = self._points(X)
        weights = _gaussian_kernel(points, self.support_vectors_, self.sigma) * self.dual_coef_
        grad = (weights @ self.support_vectors_ - weights.sum(axis=1)[:, None] * points)
        grad *= 2.0 / self.sigma**2
        return grad[0] if single else grad

    def predict(self, X) -> np.ndarray | int:
        """+1 (mode i) where F(x) > 0, else −1 (mode j)."""
        values = self.decision_function(X)
        return np.where(values > 0, 1, -1) if np.ndim(values) else (1 if values > 0 else -1)

    def casadi_expr(self, x):
        """F(x) as a CasADi scalar expression of a column ``x`` (SX, MX or DM, shape (d, 1)).

        Smooth in x, so CasADi differentiates it exactly (the contour energy of Eq. 3.26
        is built from it).
        """
        import casadi as ca

        if not isinstance(x, ca.SX | ca.MX | ca.DM):
            raise InvalidInputError(f"x must be a CasADi SX, MX or DM column, got "
                                    f"{type(x).__name__}")
        if x.shape != (self.n_features_in_, 1):
            raise InvalidInputError(f"x must be a column of shape ({self.n_features_in_}, 1), "
                                    f"got {x.shape}")
        shift = self.support_vectors_.mean(axis=0)  # centring avoids cancellation in ‖x − a‖²
        centred = self.support_vectors_ - shift
        xc = x - ca.DM(shift)
        sq_dist = (ca.sumsqr(xc) + ca.DM(np.einsum("ij,ij->i", centred, centred))
                   - 2 * ca.mtimes(ca.DM(centred), xc))
        return ca.dot(ca.DM(self.dual_coef_), ca.exp(-sq_dist / self.sigma**2)) + self.intercept_

    def _points(self, X) -> tuple[np.ndarray, bool]:
        points = as_finite_array(X, "X")
        single = points.ndim == 1
        if single:
            points = points[None, :]
        if points.ndim != 2 or points.shape[1] != self.n_features_in_:
            raise InvalidInputError(f"X must have shape (n, {self.n_features_in_}) or "
                                    f"({self.n_features_in_},), got {np.shape(X)}")
        return points, single


# --------------------------------------------------------------------------- public API


def fit_svm(X, labels, *, sigma: float, nu: float, solver: str = "clarabel",
            **options) -> KernelSVM:
    """Fit the Gaussian-kernel SVM boundary of Eq. 3.9–3.12 (the Lagrangian SVM dual).

    Parameters
    ----------
    X : array_like, shape (m, d)
        Samples a_c (the set B_ij of Eq. 3.8).
    labels : array_like, shape (m,)
        d_c: +1 for mode i (just before contact), −1 for mode j (just after).
    sigma : float
        Kernel width σ_s of Eq. 3.9.
    nu : float
        Penalty ν of Eq. 3.12 (larger: harder margin).
    solver : str
        One of :func:`available_solvers('svm') <pss_opt.opt.available_solvers>`.
    **options
        Solver options. The exact solvers (``clarabel``, ``cvxpy``, ``casadi``, ``lsvm``)
        take ``working_set`` (bool; default True, False for ``lsvm``), ``polish`` (bool;
        default True, False for ``lsvm``), ``kkt_tol`` (violation of the KKT conditions
        tolerated on any sample, default 1e-6), ``initial_size`` (first working set, default
        max(100, m/5) samples nearest the other class) and ``max_rounds`` (default 100).
        ``clarabel`` and ``casadi`` take ``settings`` (a mapping of Clarabel settings);
        ``lsvm`` takes ``alpha`` (step, in (0, 2/ν), default 1.9/ν), ``tol`` (default 1e-8)
        and ``max_iter`` (default 100000); ``sklearn`` takes ``C`` (default ν), ``tol`` and
        ``max_iter``.

    Returns
    -------
    KernelSVM

    Raises
    ------
    InvalidInputError
        NaN or infinite values, wrong shapes, labels other than ±1, a single class, σ_s or
        ν not positive, an unknown option.
    SolverError
        The solver did not reach an accurate solution.
    """
    X = as_finite_array(X, "X", ndim=2, min_rows=2)
    m, n_features = X.shape
    if n_features == 0:
        raise InvalidInputError("X must have at least one column (feature)")
    labels = as_finite_array(labels, "labels", ndim=1, shape=(m,))
    if not np.all(np.abs(labels) == 1):
        bad = np.unique(labels[np.abs(labels) != 1])[:5]
        raise InvalidInputError(f"labels must be +1 (mode i, before contact) or -1 (mode j, "
                                f"after contact); got {bad.tolist()}")
    if np.all(labels == labels[0]):
        raise InvalidInputError(f"labels are all {int(labels[0]):+d}; a boundary needs samples "
                                "of both modes")
    sigma = _positive(sigma, "sigma")
    nu = _positive(nu, "nu")
    backend = get_backend("svm", solver)
    try:
        inspect.signature(backend.func).bind(X, labels, sigma=sigma, nu=nu, **options)
    except TypeError:
        accepted = [p.name for p in inspect.signature(backend.func).parameters.values()
                    if p.kind is p.KEYWORD_ONLY and p.name not in ("sigma", "nu")]
        unknown = sorted(set(options) - set(accepted))
        raise InvalidInputError(f"unknown option for svm solver {solver!r}: {unknown}; "
                                f"it accepts {accepted}") from None
    result = backend.func(X, labels, sigma=sigma, nu=nu, **options)
    check_status(result.info_, detail=f"SVM dual with m={m}, sigma={sigma:g}, nu={nu:g}")
    return result


def _positive(value, name: str) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{name} must be a positive number, got {value!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise InvalidInputError(f"{name} must be a positive finite number, got {value}")
    return value


def _gaussian_kernel(X: np.ndarray, Y: np.ndarray, sigma: float) -> np.ndarray:
    """K(x, y) = exp(−‖x − y‖² / σ_s²) for every row pair (Eq. 3.9), shape (len(X), len(Y))."""
    if len(Y) == 0:
        return np.zeros((len(X), 0))
    shift = Y.mean(axis=0)  # centring keeps ‖x‖² + ‖y‖² − 2xᵀy from cancelling
    Xc, Yc = X - shift, Y - shift
    sq_dist = (np.einsum("ij,ij->i", Xc, Xc)[:, None] + np.einsum("ij,ij->i", Yc, Yc)[None, :]
               - 2.0 * (Xc @ Yc.T))
    return np.exp(-np.maximum(sq_dist, 0.0) / sigma**2)


# --------------------------------------------------------------------------- dual + working set


@dataclass(frozen=True)
class _QPSolution:
    """One solve of the dual ½uᵀ(I/ν + M)u − eᵀu, u ≥ 0, restricted to a working set."""

    u: np.ndarray
    status: Status
    raw_status: str
    iterations: int


# (M, ν) ↦ solution, where M = D(K + eeᵀ)D is the kernel part of Q (Eq. 3.12)
_QPSolver = Callable[[np.ndarray, float], _QPSolution]


def _fit_dual(X: np.ndarray, d: np.ndarray, sigma: float, nu: float, qp: _QPSolver,
              solver: str, *, working_set: bool, polish: bool, kkt_tol: float,
              initial_size: int | None, max_rounds: int) -> KernelSVM:
    """Solve Eq. 3.11 over all samples with ``qp``, by working sets unless told otherwise.

    Each round solves the dual on W with ``qp``, then evaluates g = Qu − e on all samples
    from the kernel columns of W alone. Samples outside W (u_i = 0) with g_i < −kkt_tol
    violate the KKT conditions u ≥ 0, g ≥ 0, uᵢgᵢ = 0: the worst of them join W, and the
    samples of W that are not support vectors leave it.

    With ``polish`` (as OSQP polishes), each round also guesses the support S (the support
    vectors of W plus the violators joining it) and solves Q_SS u_S = e, the optimality
    condition g_S = 0 on S. If u_S ≥ 0 and g ≥ 0 everywhere, that is the exact optimum (to
    round-off, where the interior point stops at its tolerance) and the round that would
    only have confirmed the support is skipped.
    """
    kkt_tol = _positive(kkt_tol, "kkt_tol")
    if int(max_rounds) < 1:
        raise InvalidInputError(f"max_rounds must be at least 1, got {max_rounds}")
    start = time.perf_counter()
    m = len(d)
    if working_set:
        size = max(100, m // 5) if initial_size is None else int(initial_size)
        if size < 1:
            raise InvalidInputError(f"initial_size must be at least 1, got {initial_size}")
        work = _nearest_other_class_first(X, d)[:size]
    else:
        work = np.arange(m)
    columns = _gaussian_kernel(X, X[work], sigma)  # K(A, A_W), kept across rounds
    iterations = rounds = 0
    polished = False
    while True:
        rounds += 1
        sub = qp(_kernel_part(columns[work], d[work]), nu)
        iterations += sub.iterations
        if sub.status is not Status.OPTIMAL:
            u = np.zeros(m)
            u[work] = sub.u
            return _result(X, d, u, sigma, nu, solver, sub.status, sub.raw_status, np.nan,
                           iterations, start)
        u_work = np.maximum(sub.u, 0.0)
        grad = _dual_gradient(columns, d, work, u_work, nu)
        outside = np.ones(m, dtype=bool)
        outside[work] = False
        violators = np.flatnonzero(outside & (grad < -kkt_tol))
        added = violators[np.argsort(grad[violators], kind="stable")[:max(len(work) // 2, 1)]]
        support = np.flatnonzero(u_work > grad[work])  # support vectors: 0 ≈ g_i < u_i
        next_work = np.concatenate([work[support], added])
        next_columns = np.hstack([columns[:, support], _gaussian_kernel(X, X[added], sigma)])
        if polish:
            exact = _polish(X, d, nu, next_work, next_columns, kkt_tol)
            if exact is not None:
                work, columns, u_work, grad = exact
                violators, polished = violators[:0], True
                break
        if violators.size == 0 or rounds >= max_rounds:
            break
        work, columns = next_work, next_columns

    u_work[_negligible(u_work, kkt_tol)] = 0.0
    grad = _dual_gradient(columns, d, work, u_work, nu)
    u = np.zeros(m)
    u[work] = u_work
    objective = 0.5 * (u @ grad - u.sum())  # ½uᵀQu − eᵀu with Qu = g + e
    # KKT of the full problem on all samples: u ≥ 0 holds; g ≥ 0 and uᵢgᵢ = 0 up to kkt_tol,
    # complementarity relative to the largest weight (an interior point leaves uᵢgᵢ ≈ μ,
    # so degenerate samples with u_i = g_i = 0 cannot reach a small min(u_i, g_i)).
    residual = max(-grad.min(), np.abs(u * grad).max() / max(1.0, u.max()))
    if violators.size:
        status, raw = Status.MAX_ITERATIONS, f"{violators.size} KKT violators left"
    elif residual > kkt_tol:
        status, raw = Status.ALMOST_OPTIMAL, f"KKT residual {residual:.1e} > kkt_tol"
    else:
        status, raw = Status.OPTIMAL, sub.raw_status + (", polished" if polished else "")
    if working_set:
        raw += f" ({rounds} working-set rounds)"
    return _result(X, d, u, sigma, nu, solver, status, raw, objective, iterations, start)


def _kernel_part(gram: np.ndarray, d: np.ndarray) -> np.ndarray:
    """M = D(K + eeᵀ)D, the data part of Q (Eq. 3.12)."""
    return d[:, None] * d[None, :] * (gram + 1.0)


def _dual_gradient(columns, d, work, u_work, nu) -> np.ndarray:
    """g = Qu − e on all samples, for u zero outside ``work`` (columns = K(A, A_work))."""
    coef = d[work] * u_work
    grad = d * (columns @ coef + coef.sum()) - 1.0
    grad[work] += u_work / nu
    return grad


def _polish(X, d, nu, work, columns, kkt_tol):
    """(W, K(A, A_W), u_W, g) of the exact optimum if W is its support, else None.

    Solves Q_WW u_W = e, i.e. g = 0 on W, and accepts it if u_W ≥ 0 and g ≥ 0 on all
    samples: the KKT conditions then hold to round-off.
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    if len(work) == 0:
        return None
    try:
        Q = _kernel_part(columns[work], d[work]) + np.eye(len(work)) / nu
        u_work = cho_solve(cho_factor(Q), np.ones(len(work)))
    except LinAlgError:
        return None
    # −u_i below a twentieth of kkt_tol is round-off on a degenerate sample (u_i = g_i = 0)
    if u_work.min() < -0.05 * kkt_tol:
        return None
    u_work = np.maximum(u_work, 0.0)
    grad = _dual_gradient(columns, d, work, u_work, nu)
    return (work, columns, u_work, grad) if grad.min() >= -kkt_tol else None


def _negligible(u: np.ndarray, kkt_tol: float) -> np.ndarray:
    """Mask of the smallest weights u ≥ 0 that together move any g_i by ≤ kkt_tol / 10.

    Zeroing them changes g = Qu − e by at most 2 Σ u_dropped (K ≤ 1), so the model keeps
    only support vectors and still satisfies the KKT conditions it was checked against.
    """
    order = np.argsort(u, kind="stable")
    mask = np.zeros(len(u), dtype=bool)
    mask[order[np.cumsum(u[order]) <= 0.05 * kkt_tol]] = True
    return mask


def _result(X, d, u, sigma, nu, solver, status, raw, objective, iterations,
            start) -> KernelSVM:
    """The KernelSVM of the full dual weights ``u``, keeping only the support vectors."""
    support = np.flatnonzero(u > 0)
    coef = d[support] * u[support]
    info = SolveInfo(solver, status, raw, float(objective), int(iterations),
                     time.perf_counter() - start)
    return KernelSVM(X[support], coef, coef.sum(), sigma, nu, support, info)


def _nearest_other_class_first(X: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Sample indices by increasing distance to the nearest sample of the other class.

    Support vectors lie near the boundary, so these make a good first working set.
    """
    from scipy.spatial import cKDTree

    distance = np.empty(len(d))
    pos = d > 0
    distance[pos] = cKDTree(X[~pos]).query(X[pos])[0]
    distance[~pos] = cKDTree(X[pos]).query(X[~pos])[0]
    return np.argsort(distance, kind="stable")


# --------------------------------------------------------------------------- QP solvers


def _qp_clarabel(M: np.ndarray, nu: float, *, settings: Mapping | None) -> _QPSolution:
    import scipy.sparse as sp

    n = len(M)
    Q = M + np.eye(n) / nu
    return _solve_bounded_qp(sp.csc_matrix(np.triu(Q)), -np.ones(n),
                             sp.identity(n, format="csc"), "clarabel", settings)


def _solve_bounded_qp(P, q, J, solver: str, settings: Mapping | None) -> _QPSolution:
    """min ½uᵀPu + qᵀu s.t. Ju ≥ 0 with Clarabel (written −Ju + s = 0, s ≥ 0).

    Without user ``settings``, first with equilibration and iterative refinement off (Q's
    diagonal is the constant 2 + 1/ν and Q ⪰ I/ν, so both mostly cost time), then with
    Clarabel's defaults if that does not solve.
    """
    import clarabel

    from ._clarabel import make_settings, solve_conic

    attempts = ([settings] if settings is not None else
                [{"equilibrate_enable": False, "iterative_refinement_enable": False}, {}])
    for options in attempts:
        try:
            clarabel_settings = make_settings(**options)
        except (AttributeError, TypeError, ValueError) as exc:
            raise InvalidInputError(f"bad Clarabel settings {dict(options)}: {exc}") from None
        sol = solve_conic(P, q, -J, np.zeros(J.shape[0]), [clarabel.NonnegativeConeT(J.shape[0])],
                          solver_name=solver, settings=clarabel_settings)
        if sol.info.status is Status.OPTIMAL:
            break
    return _QPSolution(sol.x, sol.info.status, sol.info.raw_status, sol.info.iterations)


def _qp_cvxpy(M: np.ndarray, nu: float) -> _QPSolution:
    import cvxpy as cp

    # A factor L with LLᵀ = M: quad_form's PSD check fails on rank-deficient kernels.
    eigval, eigvec = np.linalg.eigh(M)
    kept = eigval > 1e-12 * max(eigval[-1], 1.0)
    factor = eigvec[:, kept] * np.sqrt(eigval[kept])
    u = cp.Variable(len(M), nonneg=True)
    objective = (0.5 / nu) * cp.sum_squares(u) + 0.5 * cp.sum_squares(factor.T @ u) - cp.sum(u)
    problem = cp.Problem(cp.Minimize(objective))
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return _QPSolution(np.zeros(len(M)), Status.ERROR, str(exc), 0)
    stats = problem.solver_stats
    status = CVXPY_STATUS.get(problem.status, Status.ERROR)
    x = u.value if u.value is not None else np.zeros(len(M))
    return _QPSolution(np.asarray(x, float), status, problem.status,
                       int(getattr(stats, "num_iters", 0) or 0))




def _qp_casadi(M: np.ndarray, nu: float, *, settings: Mapping | None) -> _QPSolution:
    import casadi as ca

    from ._clarabel import casadi_to_csc

    n = len(M)
    # decision variables: the dual weights u; the kernel part M of Q is a parameter
    u = ca.MX.sym("u", n)
    kernel_part = ca.MX.sym("M", n, n)
    # objective: ½uᵀQu − eᵀu with Q = I/ν + M (Eq. 3.11–3.12)
    f = 0.5 / nu * ca.sumsqr(u) + 0.5 * ca.bilin(kernel_part, u, u) - ca.sum1(u)
    # constraints: u ≥ 0
    g = u
    gradient = ca.gradient(f, u)
    # (jacobian of the gradient is far cheaper to build than ca.hessian for a dense M)
    evaluate = ca.Function("svm_dual", [u, kernel_part],
                           [ca.jacobian(gradient, u), gradient, ca.jacobian(g, u)])
    H, q, J = evaluate(np.zeros(n), M)
    # solve: a QP equals its second-order expansion around u = 0
    return _solve_bounded_qp(casadi_to_csc(H), np.asarray(q, float).ravel(), casadi_to_csc(J),
                             "casadi", settings)


def _qp_lsvm(M: np.ndarray, nu: float, *, alpha: float, tol: float,
             max_iter: int) -> _QPSolution:
    """Mangasarian–Musicant: u ← Q⁻¹(e + ((Qu − e) − αu)₊), converging for 0 < α < 2/ν.

    Stops when the natural residual ‖min(u, Qu − e)‖∞ (zero exactly at the optimum) is
    below ``tol``.
    """
    from scipy.linalg import cho_factor, cho_solve

    n = len(M)
    Q = M + np.eye(n) / nu
    factor = cho_factor(Q)
    e = np.ones(n)
    u = cho_solve(factor, e)
    for iteration in range(1, max_iter + 1):
        grad = Q @ u - e
        if np.max(np.abs(np.minimum(u, grad))) <= tol:
            return _QPSolution(u, Status.OPTIMAL, "converged", iteration)
        u = cho_solve(factor, e + np.maximum(grad - alpha * u, 0.0))
    return _QPSolution(u, Status.MAX_ITERATIONS, f"not converged in {max_iter} iterations",
                       max_iter)


# --------------------------------------------------------------------------- backends
# Registered in this order: the default first.


@register("svm", "clarabel", requires=("clarabel", "scipy"),
          description="dual QP of Eq. 3.11 solved by Clarabel, on working sets")
def _fit_clarabel(X, d, *, sigma, nu, working_set=True, polish=True, kkt_tol=1e-6,
                  initial_size=None, max_rounds=100, settings=None) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, partial(_qp_clarabel, settings=settings), "clarabel",
                     working_set=working_set, polish=polish, kkt_tol=kkt_tol,
                     initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "cvxpy", requires=("cvxpy", "clarabel"),
          description="dual QP of Eq. 3.11 written in CVXPY, solved by CLARABEL")
def _fit_cvxpy(X, d, *, sigma, nu, working_set=True, polish=True, kkt_tol=1e-6,
               initial_size=None, max_rounds=100) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, _qp_cvxpy, "cvxpy", working_set=working_set,
                     polish=polish, kkt_tol=kkt_tol, initial_size=initial_size,
                     max_rounds=max_rounds)


@register("svm", "casadi", requires=("casadi", "clarabel"),
          description="dual QP of Eq. 3.11 built in CasADi, matrices solved by Clarabel")
def _fit_casadi(X, d, *, sigma, nu, working_set=True, polish=True, kkt_tol=1e-6,
                initial_size=None, max_rounds=100, settings=None) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, partial(_qp_casadi, settings=settings), "casadi",
                     working_set=working_set, polish=polish, kkt_tol=kkt_tol,
                     initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "lsvm", requires=("scipy",),
          description="Mangasarian–Musicant Lagrangian SVM iteration (the paper's method)")
def _fit_lsvm(X, d, *, sigma, nu, alpha=None, tol=1e-8, max_iter=100_000, working_set=False,
              polish=False, kkt_tol=1e-6, initial_size=None, max_rounds=100) -> KernelSVM:
    alpha = 1.9 / nu if alpha is None else float(alpha)
    if not 0 < alpha < 2 / nu:
        raise InvalidInputError(f"alpha must lie in (0, 2/nu) = (0, {2 / nu:g}) for the LSVM "
                                f"iteration to converge, got {alpha}")
    if int(max_iter) < 1:
        raise InvalidInputError(f"max_iter must be at least 1, got {max_iter}")
    qp = partial(_qp_lsvm, alpha=alpha, tol=_positive(tol, "tol"), max_iter=int(max_iter))
    return _fit_dual(X, d, sigma, nu, qp, "lsvm", working_set=working_set, polish=polish,
                     kkt_tol=kkt_tol, initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "sklearn", requires=("sklearn",),
          description="libsvm C-SVM (hinge loss, unpenalised bias) with C = nu; a baseline")
def _fit_sklearn(X, d, *, sigma, nu, C=None, tol=1e-3, max_iter=-1) -> KernelSVM:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.svm import SVC

    # C = ν weighs the data term against ½‖w‖² as ν does in the LSVM primal
    # ν/2‖ξ‖² + ½(‖w‖² + b²); the losses (hinge vs squared) and the bias still differ.
    start = time.perf_counter()
    svc = SVC(kernel="rbf", gamma=1.0 / sigma**2, C=nu if C is None else _positive(C, "C"),
              tol=tol, max_iter=max_iter)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        svc.fit(X, d)
    stopped = any(issubclass(w.category, ConvergenceWarning) for w in caught)
    coef = svc.dual_coef_[0]  # classes_ = (-1, +1): positive decisions mean +1
    gram = _gaussian_kernel(svc.support_vectors_, svc.support_vectors_, sigma)
    objective = 0.5 * coef @ gram @ coef - np.abs(coef).sum()  # libsvm's own dual
    info = SolveInfo("sklearn", Status.MAX_ITERATIONS if stopped else Status.OPTIMAL,
                     "max_iter reached" if stopped else "converged", float(objective),
                     int(np.sum(svc.n_iter_)), time.perf_counter() - start)
    return KernelSVM(svc.support_vectors_, coef, svc.intercept_[0], sigma, nu, svc.support_,
                     info)
