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

Two dual problems (``formulation=``) share that F(x):

``"lsvm"``   the paper's problem above (squared slack, penalised bias); the default;
``"c-svc"``  libsvm's C-SVC dual (hinge loss, free bias; Chang & Lin 2011, LIBSVM, §2.1)::

                 minimise ½ αᵀDKDα − eᵀα  subject to  dᵀα = 0,  0 ≤ α ≤ C,  C = ν,

             with u = α and b the multiplier of dᵀα = 0 (y_c F(a_c) = 1 on the free
             support vectors 0 < α_c < C). It is the problem ``sklearn`` solves, so the
             explicit solvers can be compared with libsvm on the *same* problem.

Solvers (``solver=``), default first, with the formulations they solve:

``clarabel``  lsvm, c-svc: the dual QP handed to Clarabel directly;
``cvxpy``     lsvm, c-svc: the dual QP written in CVXPY (a factor of the kernel part, no
              ``quad_form``);
``casadi``    lsvm, c-svc: the dual QP built symbolically in CasADi, its Hessian and
              Jacobians evaluated into sparse matrices that Clarabel solves;
``lsvm``      lsvm: the Mangasarian–Musicant iteration ``u ← Q⁻¹(e + ((Qu − e) − αu)₊)``,
              the paper's method;
``sklearn``   c-svc: libsvm's SMO with C = ν, the baseline.

The exact solvers share one working-set (chunking) strategy, on by default except for
``lsvm``: the dual is solved on a subset W of the samples with the dense kernel of W, the
KKT conditions are checked on *all* samples, the worst violators are added and the
non-support vectors dropped, until no sample violates them. Each round is also polished
(solve the optimality conditions on the guessed support as a linear system, accepted only
if it satisfies the KKT conditions). The answer is the solution of the full problem, at
the cost of a few small dense QPs instead of one large one.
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

__all__ = ["FORMULATIONS", "KernelSVM", "fit_svm", "formulations"]

_POLISH_STEPS = 3  # solves per C-SVC polish attempt (degenerate weights moved to a bound)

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
        The bias b: ``dual_coef_.sum()`` for ``"lsvm"``, the multiplier of dᵀα = 0 for
        ``"c-svc"`` (libsvm's own for ``sklearn``).
    sigma : float
        Kernel width σ_s of Eq. 3.9.
    nu : float
        Penalty ν of Eq. 3.12 (the box bound C = ν for ``"c-svc"``).
    support_ : ndarray of int, shape (n_sv,)
        Indices of the support vectors in the training samples.
    info_ : SolveInfo
        Solver, status, the dual objective (½uᵀQu − eᵀu for ``"lsvm"``, ½αᵀDKDα − eᵀα for
        ``"c-svc"``), iterations and seconds.
    formulation_ : str
        The dual problem solved: ``"lsvm"`` (Eq. 3.11–3.12) or ``"c-svc"`` (libsvm's).
    """

    support_vectors_: np.ndarray = field(repr=False)
    dual_coef_: np.ndarray = field(repr=False)
    intercept_: float
    sigma: float  # σ_s, Eq. 3.9
    nu: float  # ν, Eq. 3.12
    support_: np.ndarray = field(repr=False)
    info_: SolveInfo = field(repr=False)
    formulation_: str = "lsvm"

    def __post_init__(self):
        for name, dtype in (("support_vectors_", float), ("dual_coef_", float),
                            ("support_", np.intp)):
            array = np.array(getattr(self, name), dtype=dtype)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "intercept_", float(self.intercept_))

    def __repr__(self) -> str:
        return (f"KernelSVM(n_support={len(self.dual_coef_)}, n_features={self.n_features_in_}, "
                f"sigma={self.sigma:g}, nu={self.nu:g}, formulation={self.formulation_!r}, "
                f"solver={self.info_.solver!r}, status={self.info_.status.name})")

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
            formulation: str | None = None, **options) -> KernelSVM:
    """Fit the Gaussian-kernel SVM boundary of Eq. 3.9–3.12 (by default the Lagrangian SVM dual).

    Parameters
    ----------
    X : array_like, shape (m, d)
        Samples a_c (the set B_ij of Eq. 3.8).
    labels : array_like, shape (m,)
        d_c: +1 for mode i (just before contact), −1 for mode j (just after).
    sigma : float
        Kernel width σ_s of Eq. 3.9.
    nu : float
        Penalty ν of Eq. 3.12 (larger: harder margin); the box bound C = ν for ``"c-svc"``.
    solver : str
        One of :func:`available_solvers('svm') <pss_opt.opt.available_solvers>`.
    formulation : {"lsvm", "c-svc"}, optional
        The dual problem (module docstring): ``"lsvm"``, the paper's Eq. 3.11–3.12, or
        ``"c-svc"``, libsvm's C-SVC dual with C = ν. Default (None): the solver's own,
        ``formulations(solver)[0]``: ``"lsvm"`` for every solver but ``sklearn``, which
        solves only ``"c-svc"``. ``clarabel``, ``cvxpy`` and ``casadi`` solve both; pass
        ``formulation="c-svc"`` to compare them with ``sklearn`` on the same problem. The
        result records it (``formulation_``).
    **options
        Solver options. The exact solvers (``clarabel``, ``cvxpy``, ``casadi``, ``lsvm``)
        take ``working_set`` (bool; default True, False for ``lsvm``), ``polish`` (bool;
        default True, False for ``lsvm``), ``kkt_tol`` (violation of the KKT conditions
        tolerated on any sample, default 1e-6; for ``"c-svc"`` in units of the margin
        y_c F(a_c) − 1), ``initial_size`` (first working set, default max(100, m/5) samples
        nearest the other class) and ``max_rounds`` (default 100). ``clarabel`` and
        ``casadi`` take ``settings`` (a mapping of Clarabel settings); ``lsvm`` takes
        ``alpha`` (step, in (0, 2/ν), default 1.9/ν), ``tol`` (default 1e-8) and ``max_iter``
        (default 100000); ``sklearn`` takes ``C`` (default ν), ``tol`` (libsvm's stopping
        tolerance on the KKT gap, default 1e-3) and ``max_iter``.

    Returns
    -------
    KernelSVM

    Raises
    ------
    InvalidInputError
        NaN or infinite values, wrong shapes, labels other than ±1, a single class, σ_s or
        ν not positive, an unknown option, a formulation the solver does not solve.
    SolverError
        The solver did not reach an accurate solution (for the exact solvers: the KKT
        residual of the *full* problem on all samples is above ``kkt_tol``).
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
    formulation = _check_formulation(solver, formulation)
    try:
        inspect.signature(backend.func).bind(X, labels, sigma=sigma, nu=nu,
                                             formulation=formulation, **options)
    except TypeError:
        accepted = [p.name for p in inspect.signature(backend.func).parameters.values()
                    if p.kind is p.KEYWORD_ONLY and p.name not in ("sigma", "nu", "formulation")]
        unknown = sorted(set(options) - set(accepted))
        raise InvalidInputError(f"unknown option for svm solver {solver!r}: {unknown}; "
                                f"it accepts {accepted}") from None
    result = backend.func(X, labels, sigma=sigma, nu=nu, formulation=formulation, **options)
    check_status(result.info_, detail=f"SVM dual ({formulation}) with m={m}, sigma={sigma:g}, "
                                      f"nu={nu:g}")
    return result


FORMULATIONS = ("lsvm", "c-svc")  # the dual problems, see the module docstring

# formulations each solver solves, its default first
_SOLVER_FORMULATIONS = {"clarabel": FORMULATIONS, "cvxpy": FORMULATIONS,
                        "casadi": FORMULATIONS, "lsvm": ("lsvm",), "sklearn": ("c-svc",)}


def formulations(solver: str) -> tuple[str, ...]:
    """The formulations (``"lsvm"``, ``"c-svc"``) svm ``solver`` solves, its default first."""
    if solver not in _SOLVER_FORMULATIONS:
        get_backend("svm", solver)  # UnknownNameError listing the solvers
    return _SOLVER_FORMULATIONS[solver]


def _check_formulation(solver: str, formulation) -> str:
    supported = formulations(solver)
    if formulation is None:
        return supported[0]
    if not isinstance(formulation, str) or formulation not in FORMULATIONS:
        raise InvalidInputError(f"formulation must be one of {FORMULATIONS} (or None for the "
                                f"solver's default), got {formulation!r}")
    if formulation not in supported:
        others = [s for s, f in _SOLVER_FORMULATIONS.items() if formulation in f]
        raise InvalidInputError(f"svm solver {solver!r} solves only formulation "
                                f"{' or '.join(map(repr, supported))}, not {formulation!r}; "
                                f"choose formulation={supported[0]!r} or one of the solvers "
                                f"{others}")
    return formulation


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


@dataclass(frozen=True, eq=False)
class _Dual:
    """One (sub-)problem: minimise ½uᵀPu − eᵀu subject to 0 ≤ u ≤ upper and dᵀu = 0.

    ``"lsvm"``: P = I/ν + M with M = D(K + eeᵀ)D (Eq. 3.11–3.12), no upper bound, no
    equality. ``"c-svc"``: P = M = DKD, upper = C, the equality dᵀu = 0 (``labels`` = d).
    """

    kernel_part: np.ndarray  # M
    nu: float | None = None  # ν of the term I/ν of P; None: no such term
    upper: float | None = None  # C; None: u unbounded above
    labels: np.ndarray | None = None  # d of the equality dᵀu = 0; None: no equality

    def hessian(self) -> np.ndarray:
        """P (dense)."""
        if self.nu is None:
            return self.kernel_part
        return self.kernel_part + np.eye(len(self.kernel_part)) / self.nu


@dataclass(frozen=True)
class _QPSolution:
    """One solve of a :class:`_Dual`, restricted to a working set."""

    u: np.ndarray
    status: Status
    raw_status: str
    iterations: int
    bias: float = np.nan  # the multiplier of dᵀu = 0 (c-svc), the bias b of F


# _Dual ↦ solution
_QPSolver = Callable[[_Dual], _QPSolution]


@dataclass(frozen=True)
class _Formulation:
    """What differs between the two duals inside the shared working-set loop.

    Both are handled through the margins r, the multipliers of the bounds on u:
    r = Qu − e for the LSVM (Eq. 3.11; r_c = d_c F(a_c) − 1 + u_c/ν, its bias
    b = Σ d_c u_c is inside Q) and r = DKDα + b d − e for the C-SVC (r_c = d_c F(a_c) − 1,
    b the multiplier of dᵀα = 0). KKT holds iff r_c ≥ 0 where u_c = 0, r_c = 0 where
    0 < u_c < C and r_c ≤ 0 where u_c = C (C = ∞ for the LSVM).
    """

    name: str  # "lsvm" or "c-svc"
    nu: float  # ν (Eq. 3.12), also C for c-svc

    @property
    def upper(self) -> float | None:
        """C, the upper bound of the weights (None for the LSVM)."""
        return None if self.name == "lsvm" else self.nu

    def dual(self, gram: np.ndarray, d: np.ndarray) -> _Dual:
        """The dual on samples with kernel ``gram`` and labels ``d``."""
        if self.name == "lsvm":
            return _Dual(_kernel_part(gram, d), nu=self.nu)
        return _Dual(d[:, None] * d[None, :] * gram, upper=self.nu, labels=d)

    def bias(self, coef: np.ndarray, sub: _QPSolution) -> float:
        """b from the weights d_W u_W (LSVM: their sum) or the sub-problem's multiplier."""
        return coef.sum() if self.name == "lsvm" else sub.bias

    def margins(self, columns, d, work, u_work, bias) -> np.ndarray:
        """r on all samples, for u zero outside ``work`` (columns = K(A, A_work)).

        For the LSVM this is the dual gradient g = Qu − e of Eq. 3.11.
        """
        coef = d[work] * u_work
        grad = d * (columns @ coef + (coef.sum() if self.name == "lsvm" else bias)) - 1.0
        if self.name == "lsvm":
            grad[work] += u_work / self.nu
        return grad

    def at_upper(self, u_work: np.ndarray, grad_work: np.ndarray) -> np.ndarray:
        """Mask of the weights at their upper bound: C − u_c below its multiplier −r_c."""
        if self.upper is None:
            return np.zeros(len(u_work), dtype=bool)
        return self.upper - u_work < -grad_work

    def snap(self, u_work: np.ndarray, kkt_tol: float) -> np.ndarray:
        """u with the weights negligibly far from a bound moved onto it (:func:`_negligible`)."""
        u_work[_negligible(u_work, kkt_tol)] = 0.0
        if self.upper is not None:
            u_work[_negligible(self.upper - u_work, kkt_tol)] = self.upper
        return u_work

    def objective_residual(self, u, grad, d, bias) -> tuple[float, float]:
        """The dual objective and the KKT residual of the full problem (all samples)."""
        if self.name == "lsvm":
            objective = 0.5 * (u @ grad - u.sum())  # ½uᵀQu − eᵀu with Qu = g + e
            # u ≥ 0 holds; g ≥ 0 and uᵢgᵢ = 0 up to kkt_tol, complementarity relative to the
            # largest weight (an interior point leaves uᵢgᵢ ≈ μ, so degenerate samples with
            # u_i = g_i = 0 cannot reach a small min(u_i, g_i)).
            residual = max(-grad.min(), np.abs(u * grad).max() / max(1.0, u.max()))
            return objective, residual
        C = self.upper
        balance = d @ u
        objective = 0.5 * (u @ grad - u.sum() - bias * balance)  # DKDα = r + e − b d
        # 0 ≤ α ≤ C holds; r_c ≥ 0 unless α_c = C and r_c ≤ 0 unless α_c = 0, as
        # complementarity relative to the box: a sample at 0 (at C) adds −r_c (r_c) in full.
        residual = max(np.max(np.maximum(grad, 0.0) * u + np.maximum(-grad, 0.0) * (C - u)) / C,
                       abs(balance) / C)
        return objective, residual


def _fit_dual(X: np.ndarray, d: np.ndarray, sigma: float, nu: float, qp: _QPSolver,
              solver: str, *, formulation: str, working_set: bool, polish: bool,
              kkt_tol: float, initial_size: int | None, max_rounds: int) -> KernelSVM:
    """Solve the dual of ``formulation`` over all samples with ``qp``, by working sets.

    Each round solves the dual on W with ``qp``, then evaluates the margins r (the dual
    gradient g = Qu − e for the LSVM, Eq. 3.11) on all samples from the kernel columns of
    W alone. Samples outside W (u_i = 0) with r_i < −kkt_tol violate the KKT conditions
    (for the C-SVC: y_i F(a_i) < 1 − kkt_tol): the worst of them join W, and the samples
    of W that are not support vectors leave it.

    With ``polish`` (as OSQP polishes), each round also guesses the support S (the support
    vectors of W plus the violators joining it; for the C-SVC, split into the weights at C
    and the free ones) and solves the optimality conditions on S as a linear system
    (:func:`_polish`). If its solution satisfies the KKT conditions on all samples, it is
    the exact optimum (to round-off, where the interior point stops at its tolerance) and
    the round that would only have confirmed the support is skipped.
    """
    kkt_tol = _positive(kkt_tol, "kkt_tol")
    if int(max_rounds) < 1:
        raise InvalidInputError(f"max_rounds must be at least 1, got {max_rounds}")
    form = _Formulation(formulation, nu)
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
        sub = qp(form.dual(columns[work], d[work]))
        iterations += sub.iterations
        if sub.status is not Status.OPTIMAL:
            u = np.zeros(m)
            u[work] = sub.u
            return _result(X, d, u, sigma, form, solver, sub.status, sub.raw_status, np.nan,
                           iterations, start, sub.bias)
        u_work = np.clip(sub.u, 0.0, form.upper)
        bias = form.bias(d[work] * u_work, sub)
        grad = form.margins(columns, d, work, u_work, bias)
        outside = np.ones(m, dtype=bool)
        outside[work] = False
        violators = np.flatnonzero(outside & (grad < -kkt_tol))
        added = violators[np.argsort(grad[violators], kind="stable")[:max(len(work) // 2, 1)]]
        support = np.flatnonzero(u_work > grad[work])  # support vectors: 0 ≈ r_i < u_i
        next_work = np.concatenate([work[support], added])
        next_columns = np.hstack([columns[:, support], _gaussian_kernel(X, X[added], sigma)])
        if polish:
            upper = np.concatenate([form.at_upper(u_work[support], grad[work][support]),
                                    np.zeros(len(added), dtype=bool)])
            exact = _polish(d, form, next_work, next_columns, upper, kkt_tol)
            if exact is not None:
                work, columns, u_work, grad, bias = exact
                violators, polished = violators[:0], True
                break
        if violators.size == 0 or rounds >= max_rounds:
            break
        work, columns = next_work, next_columns

    u_work = form.snap(u_work, kkt_tol)
    grad = form.margins(columns, d, work, u_work, bias)
    u = np.zeros(m)
    u[work] = u_work
    objective, residual = form.objective_residual(u, grad, d, bias)
    if violators.size:
        status, raw = Status.MAX_ITERATIONS, f"{violators.size} KKT violators left"
    elif residual > kkt_tol:
        status, raw = Status.ALMOST_OPTIMAL, f"KKT residual {residual:.1e} > kkt_tol"
    else:
        status, raw = Status.OPTIMAL, sub.raw_status + (", polished" if polished else "")
    if working_set:
        raw += f" ({rounds} working-set rounds)"
    return _result(X, d, u, sigma, form, solver, status, raw, objective, iterations, start,
                   bias)


def _kernel_part(gram: np.ndarray, d: np.ndarray) -> np.ndarray:
    """M = D(K + eeᵀ)D, the data part of Q (Eq. 3.12)."""
    return d[:, None] * d[None, :] * (gram + 1.0)


def _polish(d, form, work, columns, upper, kkt_tol):
    """(W, K(A, A_W), u_W, r, b) of the exact optimum if W is its support, else None.

    LSVM: solves Q_WW u_W = e, i.e. g = 0 on W, and accepts it if u_W ≥ 0 and g ≥ 0 on all
    samples: the KKT conditions then hold to round-off. C-SVC: :func:`_polish_csvc`.
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    if form.name != "lsvm":
        return _polish_csvc(d, form, work, columns, upper, kkt_tol)
    if len(work) == 0:
        return None
    try:
        Q = _kernel_part(columns[work], d[work]) + np.eye(len(work)) / form.nu
        u_work = cho_solve(cho_factor(Q), np.ones(len(work)))
    except LinAlgError:
        return None
    # −u_i below a twentieth of kkt_tol is round-off on a degenerate sample (u_i = g_i = 0)
    if u_work.min() < -0.05 * kkt_tol:
        return None
    u_work = np.maximum(u_work, 0.0)
    grad = form.margins(columns, d, work, u_work, np.nan)
    if grad.min() < -kkt_tol:
        return None
    return work, columns, u_work, grad, (d[work] * u_work).sum()


def _polish_csvc(d, form, work, columns, upper, kkt_tol):
    """The C-SVC polish: fix the weights flagged ``upper`` at C, solve for the rest.

    Solves for the free weights F and the bias b (y F = 1 on F and dᵀα = 0)::

        [H_FF  d_F] [α_F]   [e_F − C H_FU e_U]
        [d_Fᵀ   0 ] [ b ] = [   −C d_Uᵀ e_U  ],   H = DKD.

    A few free weights outside [0, C] (degenerate samples, at a bound with y F ≈ 1, which
    the interior point leaves just inside it) are moved onto their bound and the system
    solved again, at most ``_POLISH_STEPS`` times. Accepted if 0 ≤ α_F ≤ C (up to
    round-off) and the KKT conditions hold on all samples (r ≥ −kkt_tol outside W,
    r ≤ kkt_tol at C, |r| ≤ kkt_tol on F).
    """
    import scipy.linalg

    C = form.upper
    for _ in range(_POLISH_STEPS):
        free = np.flatnonzero(~upper)
        if free.size == 0:  # b is not fixed by the equations; keep the interior point's
            return None
        dw = d[work]
        H = dw[:, None] * dw[None, :] * columns[work]
        n = free.size
        kkt = np.zeros((n + 1, n + 1))
        kkt[:n, :n] = H[np.ix_(free, free)]
        kkt[:n, n] = kkt[n, :n] = dw[free]
        rhs = np.append(1.0 - C * H[np.ix_(free, np.flatnonzero(upper))].sum(axis=1),
                        -C * dw[upper].sum())
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)
                solution = scipy.linalg.solve(kkt, rhs, assume_a="sym")
        except scipy.linalg.LinAlgError:
            # singular, e.g. repeated samples: the minimum-norm solution (equal weights on
            # repeats); the KKT check below tells whether it solves the system
            solution = scipy.linalg.lstsq(kkt, rhs)[0]
        if not np.all(np.isfinite(solution)):
            return None
        u_work = np.where(upper, C, 0.0)
        u_work[free] = solution[:n]
        # a twentieth of kkt_tol outside the box is round-off on a degenerate sample
        below, above = u_work < -0.05 * kkt_tol, u_work > C + 0.05 * kkt_tol
        if not (below.any() or above.any()):
            break
        if below.sum() + above.sum() > max(2, n // 20):  # not a few degenerate ones
            return None
        keep = ~below
        work, columns, upper = work[keep], columns[:, keep], (upper | above)[keep]
    else:
        return None
    u_work = np.clip(u_work, 0.0, C)
    bias = float(solution[n])
    grad = form.margins(columns, d, work, u_work, bias)
    outside = np.ones(len(d), dtype=bool)
    outside[work] = False
    ok = (np.all(grad[outside] >= -kkt_tol) and np.all(grad[work][upper] <= kkt_tol)
          and np.all(np.abs(grad[work][free]) <= kkt_tol))
    return (work, columns, u_work, grad, bias) if ok else None


def _negligible(u: np.ndarray, kkt_tol: float) -> np.ndarray:
    """Mask of the smallest weights u ≥ 0 that together move any g_i by ≤ kkt_tol / 10.

    Zeroing them changes g = Qu − e by at most 2 Σ u_dropped (K ≤ 1), so the model keeps
    only support vectors and still satisfies the KKT conditions it was checked against.
    """
    order = np.argsort(u, kind="stable")
    mask = np.zeros(len(u), dtype=bool)
    mask[order[np.cumsum(u[order]) <= 0.05 * kkt_tol]] = True
    return mask


def _result(X, d, u, sigma, form, solver, status, raw, objective, iterations, start,
            bias) -> KernelSVM:
    """The KernelSVM of the full dual weights ``u``, keeping only the support vectors."""
    support = np.flatnonzero(u > 0)
    coef = d[support] * u[support]
    info = SolveInfo(solver, status, raw, float(objective), int(iterations),
                     time.perf_counter() - start)
    intercept = coef.sum() if form.name == "lsvm" else bias
    return KernelSVM(X[support], coef, intercept, sigma, form.nu, support, info, form.name)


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


def _qp_clarabel(dual: _Dual, *, settings: Mapping | None) -> _QPSolution:
    import scipy.sparse as sp

    n = len(dual.kernel_part)
    equality = None if dual.labels is None else sp.csc_matrix(dual.labels[None, :])
    return _solve_qp(sp.csc_matrix(np.triu(dual.hessian())), -np.ones(n),
                     sp.identity(n, format="csc"), dual.upper, equality, "clarabel", settings)


def _solve_qp(P, q, J, upper: float | None, E, solver: str,
              settings: Mapping | None) -> _QPSolution:
    """min ½uᵀPu + qᵀu s.t. 0 ≤ Ju (≤ upper) (and Eu = 0) with Clarabel.

    Written −Ju + s = 0 (and Ju + s = upper), s ≥ 0, and Eu + s = 0, s = 0; the multiplier
    of the (one) equality row is returned as ``bias``. Without user ``settings``, first
    with equilibration and iterative refinement off (P's diagonal is constant and, for the
    LSVM, P ⪰ I/ν, so both mostly cost time), then with Clarabel's defaults if that does
    not solve.
    """
    import clarabel
    import scipy.sparse as sp

    from ._clarabel import make_settings, solve_conic

    n_rows = J.shape[0]
    if upper is None and E is None:  # the LSVM: u ≥ 0 only
        A, b, cones = -J, np.zeros(n_rows), [clarabel.NonnegativeConeT(n_rows)]
    else:
        blocks, b = [-J], [np.zeros(n_rows)]
        if upper is not None:
            blocks.append(J)
            b.append(np.full(n_rows, float(upper)))
        cones = [clarabel.NonnegativeConeT(n_rows * len(blocks))]
        if E is not None:
            blocks.append(E)
            b.append(np.zeros(E.shape[0]))
            cones.append(clarabel.ZeroConeT(E.shape[0]))
        A, b = sp.vstack(blocks, format="csc"), np.concatenate(b)
    attempts = ([settings] if settings is not None else
                [{"equilibrate_enable": False, "iterative_refinement_enable": False}, {}])
    for options in attempts:
        try:
            clarabel_settings = make_settings(**options)
        except (AttributeError, TypeError, ValueError) as exc:
            raise InvalidInputError(f"bad Clarabel settings {dict(options)}: {exc}") from None
        sol = solve_conic(P, q, A, b, cones, solver_name=solver, settings=clarabel_settings)
        if sol.info.status is Status.OPTIMAL:
            break
    bias = float(sol.z[-1]) if E is not None else np.nan  # Px + q + Aᵀz = 0: z_eq = b
    return _QPSolution(sol.x, sol.info.status, sol.info.raw_status, sol.info.iterations, bias)


def _qp_cvxpy(dual: _Dual) -> _QPSolution:
    import cvxpy as cp

    M = dual.kernel_part
    # A factor L with LLᵀ = M: quad_form's PSD check fails on rank-deficient kernels.
    eigval, eigvec = np.linalg.eigh(M)
    kept = eigval > 1e-12 * max(eigval[-1], 1.0)
    factor = eigvec[:, kept] * np.sqrt(eigval[kept])
    u = cp.Variable(len(M), nonneg=True)
    objective = 0.5 * cp.sum_squares(factor.T @ u)
    if dual.nu is not None:
        objective = (0.5 / dual.nu) * cp.sum_squares(u) + objective
    objective = objective - cp.sum(u)
    constraints = [] if dual.upper is None else [u <= dual.upper]
    if dual.labels is not None:
        constraints.append(dual.labels @ u == 0)  # its dual value is b (L = f + b dᵀu)
    problem = cp.Problem(cp.Minimize(objective), constraints)
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        return _QPSolution(np.zeros(len(M)), Status.ERROR, str(exc), 0)
    stats = problem.solver_stats
    status = CVXPY_STATUS.get(problem.status, Status.ERROR)
    x = u.value if u.value is not None else np.zeros(len(M))
    bias = np.nan
    if dual.labels is not None and constraints[-1].dual_value is not None:
        bias = float(np.asarray(constraints[-1].dual_value).ravel()[0])
    return _QPSolution(np.asarray(x, float), status, problem.status,
                       int(getattr(stats, "num_iters", 0) or 0), bias)


def _qp_casadi(dual: _Dual, *, settings: Mapping | None) -> _QPSolution:
    import casadi as ca

    from ._clarabel import casadi_to_csc

    M = dual.kernel_part
    n = len(M)
    # decision variables: the dual weights u; the kernel part M of P is a parameter
    u = ca.MX.sym("u", n)
    kernel_part = ca.MX.sym("M", n, n)
    # objective: ½uᵀPu − eᵀu, P = I/ν + M for the LSVM (Eq. 3.11–3.12), M = DKD for the C-SVC
    f = 0.5 * ca.bilin(kernel_part, u, u)
    if dual.nu is not None:
        f = 0.5 / dual.nu * ca.sumsqr(u) + f
    f = f - ca.sum1(u)
    # constraints: 0 ≤ g = u (≤ C) and, for the C-SVC, h = dᵀu = 0
    g = u
    h = ca.dot(ca.DM(dual.labels), u) if dual.labels is not None else ca.MX(0, 1)
    gradient = ca.gradient(f, u)
    # (jacobian of the gradient is far cheaper to build than ca.hessian for a dense M)
    evaluate = ca.Function("svm_dual", [u, kernel_part],
                           [ca.jacobian(gradient, u), gradient, ca.jacobian(g, u),
                            ca.jacobian(h, u)])
    H, q, J, E = evaluate(np.zeros(n), M)
    # solve: a QP equals its second-order expansion around u = 0
    return _solve_qp(casadi_to_csc(H), np.asarray(q, float).ravel(), casadi_to_csc(J),
                     dual.upper, casadi_to_csc(E) if dual.labels is not None else None,
                     "casadi", settings)


def _qp_lsvm(dual: _Dual, *, alpha: float, tol: float, max_iter: int) -> _QPSolution:
    """Mangasarian–Musicant: u ← Q⁻¹(e + ((Qu − e) − αu)₊), converging for 0 < α < 2/ν.

    Stops when the natural residual ‖min(u, Qu − e)‖∞ (zero exactly at the optimum) is
    below ``tol``.
    """
    from scipy.linalg import cho_factor, cho_solve

    n = len(dual.kernel_part)
    Q = dual.hessian()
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
          description="dual QP (lsvm Eq. 3.11 or c-svc) solved by Clarabel, on working sets")
def _fit_clarabel(X, d, *, sigma, nu, formulation="lsvm", working_set=True, polish=True,
                  kkt_tol=1e-6, initial_size=None, max_rounds=100, settings=None) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, partial(_qp_clarabel, settings=settings), "clarabel",
                     formulation=formulation, working_set=working_set, polish=polish,
                     kkt_tol=kkt_tol, initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "cvxpy", requires=("cvxpy", "clarabel"),
          description="dual QP (lsvm Eq. 3.11 or c-svc) written in CVXPY, solved by CLARABEL")
def _fit_cvxpy(X, d, *, sigma, nu, formulation="lsvm", working_set=True, polish=True,
               kkt_tol=1e-6, initial_size=None, max_rounds=100) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, _qp_cvxpy, "cvxpy", formulation=formulation,
                     working_set=working_set, polish=polish, kkt_tol=kkt_tol,
                     initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "casadi", requires=("casadi", "clarabel"),
          description="dual QP (lsvm Eq. 3.11 or c-svc) built in CasADi, solved by Clarabel")
def _fit_casadi(X, d, *, sigma, nu, formulation="lsvm", working_set=True, polish=True,
                kkt_tol=1e-6, initial_size=None, max_rounds=100, settings=None) -> KernelSVM:
    return _fit_dual(X, d, sigma, nu, partial(_qp_casadi, settings=settings), "casadi",
                     formulation=formulation, working_set=working_set, polish=polish,
                     kkt_tol=kkt_tol, initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "lsvm", requires=("scipy",),
          description="Mangasarian–Musicant Lagrangian SVM iteration (the paper's method)")
def _fit_lsvm(X, d, *, sigma, nu, formulation="lsvm", alpha=None, tol=1e-8, max_iter=100_000,
              working_set=False, polish=False, kkt_tol=1e-6, initial_size=None,
              max_rounds=100) -> KernelSVM:
    alpha = 1.9 / nu if alpha is None else float(alpha)
    if not 0 < alpha < 2 / nu:
        raise InvalidInputError(f"alpha must lie in (0, 2/nu) = (0, {2 / nu:g}) for the LSVM "
                                f"iteration to converge, got {alpha}")
    if int(max_iter) < 1:
        raise InvalidInputError(f"max_iter must be at least 1, got {max_iter}")
    qp = partial(_qp_lsvm, alpha=alpha, tol=_positive(tol, "tol"), max_iter=int(max_iter))
    return _fit_dual(X, d, sigma, nu, qp, "lsvm", formulation=formulation,
                     working_set=working_set, polish=polish, kkt_tol=kkt_tol,
                     initial_size=initial_size, max_rounds=max_rounds)


@register("svm", "sklearn", requires=("sklearn",),
          description="libsvm C-SVC (hinge loss, free bias) with C = nu; the baseline")
def _fit_sklearn(X, d, *, sigma, nu, formulation="c-svc", C=None, tol=1e-3,
                 max_iter=-1) -> KernelSVM:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.svm import SVC

    # C = ν weighs the data term against ½‖w‖² as ν does in the LSVM primal
    # ν/2‖ξ‖² + ½(‖w‖² + b²); formulation "c-svc" solves the same problem explicitly.
    start = time.perf_counter()
    svc = SVC(kernel="rbf", gamma=1.0 / sigma**2, C=nu if C is None else _positive(C, "C"),
              tol=_positive(tol, "tol"), max_iter=max_iter)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ConvergenceWarning)
        svc.fit(X, d)
    stopped = any(issubclass(w.category, ConvergenceWarning) for w in caught)
    coef = svc.dual_coef_[0]  # classes_ = (-1, +1): positive decisions mean +1
    gram = _gaussian_kernel(svc.support_vectors_, svc.support_vectors_, sigma)
    objective = 0.5 * coef @ gram @ coef - np.abs(coef).sum()  # the C-SVC dual
    info = SolveInfo("sklearn", Status.MAX_ITERATIONS if stopped else Status.OPTIMAL,
                     "max_iter reached" if stopped else "converged", float(objective),
                     int(np.sum(svc.n_iter_)), time.perf_counter() - start)
    return KernelSVM(svc.support_vectors_, coef, svc.intercept_[0], sigma, nu, svc.support_,
                     info, formulation)
