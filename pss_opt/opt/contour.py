"""Boundary curves z(s): the active contour of section 3.5 (Eq. 3.18–3.30).

A mode boundary F(x) = 0, sliced at a discretised value y_(d)^(ℓ) of the other body's
coordinates, is parameterised by a C¹ chain of quadratic segments through L nodes
q_0 … q_{L-1} whose positions minimise E = α_ext E_ext + α_int E_int.

Index convention
----------------
The paper mixes ``c = 0 … L`` and ``c = 1 … L``. Here, with L nodes (0-based
``nodes[0] … nodes[L-1]``) there are ``L - 1`` segments c = 0 … L-2, segment c running
from q_c (p' = 0) to q_{c+1} (p' = 1), so the curve parameter is s ∈ [0, L-1] (Eq. 3.25).
Position continuity (3.19) gives L-1 vector equations, tangent continuity (3.20) gives
L-2, so A V = Q (3.21) has two (one per coordinate) free directions, fixed by the
minimum-norm choice V = A⁺Q. E_ext (3.29) sums over all L nodes, E_int (3.28) over the
L-1 segments.

End nodes
---------
The optimisation moves the interior nodes; the end nodes are held. Without ``data`` they
stay at the ends of ``nodes0``. With ``data`` (observed samples of B_ij) each end node is
moved to the observed sample that lies furthest along the curve's outward end tangent
(section 3.5: "expand up to the furthest observed data"), the interior nodes are spread
evenly along the new chain, and the interior is optimised again, until the ends no longer
change. Placing the end on an observed sample (not on its projection onto the tangent)
keeps it on the boundary, which is what Fig. 17 of the paper shows.
"""

from __future__ import annotations

import functools
import inspect
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import InvalidInputError
from ._base import SolveInfo, Status, as_finite_array, check_status, get_backend, register
from ._clarabel import make_settings, solve_conic

__all__ = ["BoundaryCurve", "fit_contour"]

_MAX_END_ROUNDS = 20  # end-node extension rounds (section 3.5); it settles in 2–4
# Where E is not convex the SQP Hessian is shifted by this multiple of -λ_min: a step that
# does not run along the negative-curvature direction to the trust-region edge (IPOPT's
# inertia correction overshoots likewise); it halves the iterations on kernel boundaries.
_SHIFT = 4.0


# --------------------------------------------------------------------------- the curve


def _continuity_system(n_nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-coordinate form of A V = Q (Eq. 3.21–3.24).

    Returns ``A_s`` ((2M-1) × 2M, M = n_nodes - 1 segments) acting on one coordinate of
    ``[v_10, v_20, v_11, v_21, …]`` and ``Dq`` (M × n_nodes), the node differences
    q_{c+1} - q_c, so that ``Q_s = [Dq @ q; 0]``. The paper's A is ``kron(A_s, I_2)``.
    """
    m = n_nodes - 1
    a = np.zeros((2 * m - 1, 2 * m))
    c = np.arange(m)
    a[c, 2 * c] = a[c, 2 * c + 1] = 1.0  # q_c + v_1c + v_2c = q_{c+1}   (3.19)
    c = np.arange(m - 1)
    a[m + c, 2 * c] = 1.0  # v_1c + 2 v_2c = v_1,c+1                     (3.20)
    a[m + c, 2 * c + 1] = 2.0
    a[m + c, 2 * c + 2] = -1.0
    dq = np.diff(np.eye(n_nodes), axis=0)
    return a, dq


@functools.lru_cache(maxsize=64)
def _coefficient_map(n_nodes: int) -> np.ndarray:
    """T (2M × n_nodes) with ``T @ nodes = [v_10; v_20; v_11; …]``: V = A⁺Q is linear in q."""
    a, dq = _continuity_system(n_nodes)
    rhs = np.vstack([dq, np.zeros((n_nodes - 2, n_nodes))])
    t = np.linalg.pinv(a) @ rhs
    t.setflags(write=False)
    return t


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, dtype=float)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class BoundaryCurve:
    """A fitted boundary curve z(s), s ∈ [0, L-1] (Eq. 3.18, 3.25).

    Attributes
    ----------
    nodes : ndarray (L, 2)
        Node positions q_c.
    fixed : ndarray (D-2,)
        The discretised coordinates y_(d)^(ℓ) the boundary was sliced at (Eq. 3.29).
    energy, energy_ext, energy_int : float
        E = α_ext E_ext + α_int E_int (Eq. 3.26) and its two terms (3.29, 3.28).
    info : SolveInfo
        Solver, status, iterations and time, summed over end-node rounds.
    """

    nodes: np.ndarray
    fixed: np.ndarray
    energy: float
    energy_ext: float
    energy_int: float
    info: SolveInfo
    _coef: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "nodes", _readonly(self.nodes))
        object.__setattr__(self, "fixed", _readonly(self.fixed))
        coef = (_coefficient_map(len(self.nodes)) @ self.nodes).reshape(-1, 2, 2)
        object.__setattr__(self, "_coef", _readonly(coef))

    @property
    def v1(self) -> np.ndarray:
        """v_1c of Eq. 3.18, (L-1, 2): the tangent at the start of each segment."""
        return self._coef[:, 0]

    @property
    def v2(self) -> np.ndarray:
        """v_2c of Eq. 3.18, (L-1, 2): half the (constant) second derivative per segment."""
        return self._coef[:, 1]

    @property
    def s_max(self) -> float:
        """The end of the parameter range [0, L-1]."""
        return float(len(self.nodes) - 1)

    @property
    def length(self) -> float:
        """Arc length of the curve (5-point Gauss–Legendre per segment, exact to ~1e-10)."""
        t, w = np.polynomial.legendre.leggauss(5)
        p = 0.5 * (t + 1.0)
        speed = np.linalg.norm(self.v1[:, None] + 2.0 * self.v2[:, None] * p[:, None], axis=-1)
        return float(0.5 * np.sum(speed @ w))

    def _locate(self, s) -> tuple[np.ndarray, np.ndarray]:
        s = as_finite_array(s, "s")
        if np.any((s < 0.0) | (s > self.s_max)):
            raise InvalidInputError(f"s must lie in [0, {self.s_max:g}] (L-1 for L nodes), "
                                    f"got values in [{s.min():g}, {s.max():g}]")
        c = np.minimum(np.floor(s).astype(int), len(self.v1) - 1)
        return c, s - c

    def z(self, s) -> np.ndarray:
        """Curve points z(s) (Eq. 3.25), shape ``s.shape + (2,)``."""
        c, p = self._locate(s)
        p = p[..., None]
        return self.nodes[c] + self.v1[c] * p + self.v2[c] * p**2

    def dz(self, s) -> np.ndarray:
        """Tangents ∂z/∂s, shape ``s.shape + (2,)``; continuous at the nodes (Eq. 3.20)."""
        c, p = self._locate(s)
        return self.v1[c] + 2.0 * self.v2[c] * p[..., None]

    def nearest_parameter(self, points, *, samples_per_segment: int = 16) -> np.ndarray:
        """Parameter s of the curve point nearest to each point.

        A grid search over s seeds a safeguarded Newton iteration on
        (z(s) - y)·z'(s) = 0 that stays within one grid cell.

        Parameters
        ----------
        points : array_like (n, 2) or (2,)

        Returns
        -------
        ndarray (n,) or float
        """
        pts = as_finite_array(points, "points")
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        if pts.shape[-1] != 2 or pts.ndim != 2:
            raise InvalidInputError(f"points must have shape (n, 2) or (2,), got {pts.shape}")
        h = 1.0 / samples_per_segment
        grid = np.linspace(0.0, self.s_max, int(round(self.s_max / h)) + 1)
        d2 = ((pts[:, None, :] - self.z(grid)[None]) ** 2).sum(-1)
        s = grid[np.argmin(d2, axis=1)]
        lo, hi = np.maximum(s - h, 0.0), np.minimum(s + h, self.s_max)
        for _ in range(8):
            c, _p = self._locate(s)
            r = self.z(s) - pts
            t = self.dz(s)
            g = (r * t).sum(-1)
            dg = (t * t).sum(-1) + 2.0 * (r * self.v2[c]).sum(-1)
            step = np.where(dg > 0.0, g / np.where(dg > 0.0, dg, 1.0), 0.0)
            s = np.clip(s - step, lo, hi)
        return float(s[0]) if single else s


# --------------------------------------------------------------------------- the energy


def _kernel_expansion(svm) -> tuple | None:
    """(support vectors, coefficients, intercept, σ) if ``svm`` is a Gaussian expansion."""
    try:
        sv = np.asarray(svm.support_vectors_, float)
        coef = np.asarray(svm.dual_coef_, float).reshape(-1)
        b = float(np.asarray(svm.intercept_, float).reshape(-1)[0])
        sigma = float(svm.sigma)
    except (AttributeError, TypeError, ValueError, IndexError):
        return None
    if sv.ndim != 2 or len(coef) != len(sv):
        return None
    return sv, coef, b, sigma


def _n_features(svm) -> int | None:
    if hasattr(svm, "n_features_in_"):
        return int(svm.n_features_in_)
    kernel = _kernel_expansion(svm)
    return None if kernel is None else kernel[0].shape[1]


@dataclass(frozen=True)
class _Problem:
    """The energy of one contour problem, evaluated in numpy from the boundary object."""

    svm: object
    fixed: np.ndarray  # y_(d)^(ℓ), Eq. 3.29
    alpha_ext: float  # α_ext, Eq. 3.26
    alpha_int: float  # α_int, Eq. 3.26
    n_nodes: int

    @property
    def n_features(self) -> int:
        return 2 + len(self.fixed)

    @property
    def v2_map(self) -> np.ndarray:
        """B (L-1 × L) with ``B @ nodes = v_2c``; E_int = 4‖B q‖² (Eq. 3.28)."""
        return _coefficient_map(self.n_nodes)[1::2]

    def points(self, nodes: np.ndarray) -> np.ndarray:
        """x = [q_c; y_(d)^(ℓ)] for every node (Eq. 3.29)."""
        return np.hstack([nodes, np.broadcast_to(self.fixed, (len(nodes), len(self.fixed)))])

    def terms(self, nodes: np.ndarray) -> tuple[float, float]:
        """(E_ext, E_int) of Eq. 3.29 and 3.28."""
        f = np.asarray(self.svm.decision_function(self.points(nodes)), float).reshape(-1)
        return float(f @ f), float(4.0 * np.sum((self.v2_map @ nodes) ** 2))

    def energy(self, nodes: np.ndarray) -> float:
        e_ext, e_int = self.terms(nodes)
        return self.alpha_ext * e_ext + self.alpha_int * e_int

    def gradient(self, nodes: np.ndarray) -> np.ndarray:
        """∂E/∂q_c (L, 2) from F and its analytic gradient (used by Eq. 3.30)."""
        x = self.points(nodes)
        f = np.asarray(self.svm.decision_function(x), float).reshape(-1)
        df = np.asarray(self.svm.gradient(x), float)[:, :2]
        b = self.v2_map
        return 2.0 * self.alpha_ext * f[:, None] * df + 8.0 * self.alpha_int * b.T @ (b @ nodes)

    def curve(self, nodes: np.ndarray, info: SolveInfo) -> BoundaryCurve:
        e_ext, e_int = self.terms(nodes)
        energy = self.alpha_ext * e_ext + self.alpha_int * e_int
        info = SolveInfo(info.solver, info.status, info.raw_status, energy, info.iterations,
                         info.seconds)
        return BoundaryCurve(nodes, self.fixed, energy, e_ext, e_int, info)


class _CasadiEnergy:
    """E over the interior node coordinates, built once in CasADi (exact derivatives).

    Decision variable ``x`` = interior nodes q_1 … q_{L-2} flattened (x, y, x, y, …);
    parameter ``p`` = [end nodes, y_(d)^(ℓ), α_ext, α_int, boundary data]. The Hessian is
    assembled from the block-diagonal Hessian of E_ext (one 2 × 2 block per node) and the
    constant one of E_int, so CasADi colours each cheaply instead of one dense Hessian.
    A Gaussian expansion (``kernel_size`` terms) reads its data from ``p``: centre c,
    centred support vectors s_c - c, coefficients, intercept, σ.
    """

    def __init__(self, n_nodes: int, n_features: int, kernel_size: int | None, expr=None):
        import casadi as ca

        n, d = n_nodes, n_features
        n_kernel = 0 if kernel_size is None else d + kernel_size * (d + 1) + 2
        x = ca.MX.sym("q", 2 * (n - 2))
        p = ca.MX.sym("p", 4 + (d - 2) + 2 + n_kernel)

        # parameters
        ends = ca.reshape(p[0:4], 2, 2)
        fixed = p[4:d + 2]
        alpha_ext, alpha_int = p[d + 2], p[d + 3]

        # the curve: nodes (2 × L) and v_2c = q B^T (Eq. 3.21–3.24)
        nodes = ca.horzcat(ends[:, 0], ca.reshape(x, 2, n - 2), ends[:, 1])
        points = ca.vertcat(nodes, ca.repmat(fixed, 1, n)) if d > 2 else nodes
        v2_map = _coefficient_map(n)[1::2]

        # F at every node, a row 1 × L (Eq. 3.29)
        if kernel_size is None:
            xi = ca.MX.sym("x", d)
            f = ca.Function("F", [xi], [expr(xi)]).map(n)(points)
        else:
            k = d + 4
            centred = points - ca.repmat(p[k:k + d], 1, n)  # keeps ‖s‖² + ‖x‖² - 2 s·x exact
            k += d
            sv = ca.reshape(p[k:k + kernel_size * d], kernel_size, d)
            k += kernel_size * d
            coef, intercept, sigma = p[k:k + kernel_size], p[-2], p[-1]
            sq = (ca.repmat(ca.sum2(sv**2), 1, n) + ca.repmat(ca.sum1(centred**2), kernel_size, 1)
                  - 2.0 * ca.mtimes(sv, centred))
            f = ca.mtimes(coef.T, ca.exp(-sq / sigma**2)) + intercept

        # the energy (Eq. 3.26, 3.28, 3.29)
        e_ext = ca.sumsqr(f)
        e_int = 4.0 * ca.sumsqr(ca.mtimes(nodes, ca.DM(v2_map.T)))
        energy = alpha_ext * e_ext + alpha_int * e_int
        hessian = alpha_ext * ca.hessian(e_ext, x)[0] + alpha_int * ca.hessian(e_int, x)[0]

        self._nlp = {"x": x, "p": p, "f": energy}
        self._derivatives = ca.Function("contour_energy", [x, p],
                                        [energy, ca.gradient(energy, x), hessian])
        self._ipopt: dict = {}

    def derivatives(self, x: np.ndarray, p: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
        """E, ∇E and ∇²E at ``x`` as numpy arrays."""
        # H is small and dense (E_int couples all nodes): DM.full() is ~10x cheaper than
        # casadi_to_csc followed by a dense copy for the eigenvalue shift.
        e, g, h = self._derivatives(x, p)
        return float(e), g.full().ravel(), h.full()

    def solve_ipopt(self, x0: np.ndarray, p: np.ndarray, *, max_iter: int,
                    tol: float) -> tuple[np.ndarray, dict]:
        """IPOPT's minimiser from ``x0`` and its stats (the solver is built once per option set)."""
        key = (max_iter, tol)
        if key not in self._ipopt:
            import casadi as ca

            opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
                    "ipopt.max_iter": int(max_iter), "ipopt.tol": float(tol)}
            self._ipopt[key] = ca.nlpsol("contour", "ipopt", self._nlp, opts)
        solver = self._ipopt[key]
        out = solver(x0=x0, p=p)
        return out["x"].full().ravel(), solver.stats()


@functools.lru_cache(maxsize=16)
def _kernel_energy(n_nodes: int, n_features: int, kernel_size: int) -> _CasadiEnergy:
    # The kernel data are parameters, so one graph serves every expansion of this size
    # and a refitted SVM can never meet a stale graph.
    return _CasadiEnergy(n_nodes, n_features, kernel_size)


def _casadi_energy(problem: _Problem, nodes: np.ndarray) -> tuple[_CasadiEnergy, np.ndarray]:
    """The CasADi energy and its parameter vector for ``problem`` with these end nodes.

    Gaussian kernel expansions use a cached graph with the kernel data as parameters,
    once checked against ``decision_function``; other boundary objects (or an expansion
    whose attributes do not reproduce its decision function) are built from
    ``casadi_expr``, uncached.
    """
    params = np.concatenate([nodes[[0, -1]].ravel(), problem.fixed,
                             [problem.alpha_ext, problem.alpha_int]])
    kernel = _kernel_expansion(problem.svm)
    if kernel is not None and _reproduces(problem, kernel, nodes):
        sv, coef, b, sigma = kernel
        center = sv.mean(axis=0)
        model = _kernel_energy(problem.n_nodes, problem.n_features, len(sv))
        return model, np.concatenate([params, center, (sv - center).ravel(order="F"), coef,
                                      [b, sigma]])
    if not hasattr(problem.svm, "casadi_expr"):
        raise InvalidInputError("this solver needs a boundary object with casadi_expr(x) "
                                "(or a Gaussian kernel expansion); use solver='gradient'")
    return _CasadiEnergy(problem.n_nodes, problem.n_features, None,
                         problem.svm.casadi_expr), params


def _reproduces(problem: _Problem, kernel: tuple, nodes: np.ndarray) -> bool:
    """Whether F = Σ_c a_c exp(-‖x - s_c‖²/σ²) + b matches ``decision_function``."""
    sv, coef, b, sigma = kernel
    if sv.shape[1] != problem.n_features:
        return False
    x = problem.points(nodes[[0, len(nodes) // 2]])  # two points reveal a σ convention
    ours = np.exp(-((x[:, None, :] - sv[None]) ** 2).sum(-1) / sigma**2) @ coef + b
    theirs = np.asarray(problem.svm.decision_function(x), float).reshape(-1)
    return bool(np.allclose(ours, theirs, rtol=1e-9, atol=1e-12 * (1.0 + np.abs(coef).sum())))


# --------------------------------------------------------------------------- backends
#
# Each backend optimises the interior nodes with the end nodes held and returns
# (nodes, SolveInfo); fit_contour handles the end-node rule around it.


@register("contour", "sqp", requires=("casadi", "clarabel"),
          description="trust-region SQP, CasADi exact Hessian, Clarabel QP steps")
def _sqp(problem: _Problem, nodes: np.ndarray, *, max_iter: int = 400, tol: float = 1e-10,
         trust_radius: float | None = None) -> tuple[np.ndarray, SolveInfo]:
    """Trust-region SQP: each step solves min ½dᵀ(H + τI)d + gᵀd s.t. ‖d‖∞ ≤ Δ by Clarabel.

    H is CasADi's exact Hessian of E; where H is indefinite τ = -4 λ_min(H) makes it
    positive definite, and τ = 0 near a minimum, so the steps become Newton steps. The box
    Δ starts at ``trust_radius`` (default: the mean segment length). Converged when the
    model's predicted decrease is below ``tol`` · E. ``max_iter`` 400: the learner's
    contours on cases 1–3 (seeds 0–9, 0–4, 0–9) take up to 354 steps (median 25, 40, 89);
    with 100, 9 levels of 25 seeds fell back to the traced polyline with a warning.
    """
    import clarabel

    start = time.perf_counter()
    model, params = _casadi_energy(problem, nodes)
    x = nodes[1:-1].ravel().copy()
    n = len(x)
    radius = trust_radius or float(np.mean(np.linalg.norm(np.diff(nodes, axis=0), axis=1)))
    box = sp.vstack([sp.eye(n), -sp.eye(n)], format="csc")
    cones = [clarabel.NonnegativeConeT(2 * n)]
    settings = make_settings()
    energy, grad, h = model.derivatives(x, params)
    status, qp_iterations, it = Status.MAX_ITERATIONS, 0, 0
    for it in range(1, max_iter + 1):
        tau = max(0.0, -_SHIFT * np.linalg.eigvalsh(h)[0])
        step = solve_conic(sp.csc_matrix(h + tau * np.eye(n)), grad, box,
                           np.full(2 * n, radius), cones, solver_name="sqp", settings=settings)
        check_status(step.info, detail=f"QP step {it} of the contour SQP")
        qp_iterations += step.info.iterations
        d = step.x
        predicted = -(grad @ d + 0.5 * d @ (h @ d) + 0.5 * tau * d @ d)
        if predicted <= tol * abs(energy):
            status = Status.OPTIMAL
            break
        trial = model.derivatives(x + d, params)
        rho = (energy - trial[0]) / predicted
        if rho > 1e-4:  # accept
            x = x + d
            energy, grad, h = trial
        if rho < 0.25:
            radius = 0.25 * np.max(np.abs(d))
        elif rho > 0.75 and np.max(np.abs(d)) > 0.99 * radius:
            radius *= 2.0
        if radius < 1e-14 * (1.0 + np.max(np.abs(x))):
            status = Status.NUMERICAL_ERROR
            break
    info = SolveInfo("sqp", status, f"{status.value} ({qp_iterations} Clarabel iterations)",
                     energy, it, time.perf_counter() - start)
    return _with_interior(nodes, x), info


_IPOPT_STATUS = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.ALMOST_OPTIMAL,
    "Maximum_Iterations_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_CpuTime_Exceeded": Status.MAX_ITERATIONS,
    "Maximum_WallTime_Exceeded": Status.MAX_ITERATIONS,
    "Diverging_Iterates": Status.UNBOUNDED,
}


@register("contour", "ipopt", requires=("casadi",), description="CasADi nlpsol IPOPT")
def _ipopt(problem: _Problem, nodes: np.ndarray, *, max_iter: int = 3000,
           tol: float = 1e-10) -> tuple[np.ndarray, SolveInfo]:
    """The same CasADi energy solved by IPOPT with its exact Hessian."""
    start = time.perf_counter()
    model, params = _casadi_energy(problem, nodes)
    x, stats = model.solve_ipopt(nodes[1:-1].ravel(), params, max_iter=max_iter, tol=tol)
    raw = str(stats.get("return_status", "unknown"))
    info = SolveInfo("ipopt", _IPOPT_STATUS.get(raw, Status.NUMERICAL_ERROR), raw,
                     float("nan"), int(stats.get("iter_count", 0)), time.perf_counter() - start)
    return _with_interior(nodes, x), info


@register("contour", "gradient", description="the paper's gradient descent, Eq. 3.30")
def _gradient(problem: _Problem, nodes: np.ndarray, *, eta: float | None = None,
              max_iter: int = 100_000, tol: float = 1e-6) -> tuple[np.ndarray, SolveInfo]:
    """Fixed-step gradient descent q_c ← q_c − η_n ∂E/∂q_c (Eq. 3.30) on the interior nodes.

    Uses only ``decision_function`` and ``gradient`` of the boundary object. The default
    η_n is 1 / (Lipschitz estimate at the start): the exact curvature of α_int E_int plus
    the Gauss–Newton curvature 2 α_ext ‖∇F‖² of α_ext E_ext. Stops when no node moves more
    than ``tol`` times the mean segment length (the paper ran a fixed 100 iterations:
    pass ``max_iter=100`` and expect MAX_ITERATIONS unless it has converged).
    """
    start = time.perf_counter()
    q = nodes.copy()
    scale = float(np.mean(np.linalg.norm(np.diff(nodes, axis=0), axis=1)))
    if eta is None:
        b = problem.v2_map
        df = np.asarray(problem.svm.gradient(problem.points(nodes)), float)[:, :2]
        lipschitz = (8.0 * problem.alpha_int * np.linalg.eigvalsh(b.T @ b)[-1]
                     + 2.0 * problem.alpha_ext * np.max(np.sum(df**2, axis=1)))
        eta = 1.0 / lipschitz
    status, it = Status.MAX_ITERATIONS, 0
    for it in range(1, max_iter + 1):  # noqa: B007 (it is reported)
        step = eta * problem.gradient(q)[1:-1]
        q[1:-1] -= step
        if not np.all(np.isfinite(q)):
            status = Status.NUMERICAL_ERROR
            break
        if np.max(np.abs(step)) <= tol * scale:
            status = Status.OPTIMAL
            break
    info = SolveInfo("gradient", status, f"{status.value} (eta={eta:.3g})", float("nan"), it,
                     time.perf_counter() - start)
    return q, info


def _with_interior(nodes: np.ndarray, interior: np.ndarray) -> np.ndarray:
    out = nodes.copy()
    out[1:-1] = interior.reshape(-1, 2)
    return out


# --------------------------------------------------------------------------- end nodes


def _extend_ends(nodes: np.ndarray, data: np.ndarray) -> np.ndarray:
    """End nodes moved to the sample furthest along the outward end tangents (section 3.5)."""
    coef = (_coefficient_map(len(nodes)) @ nodes).reshape(-1, 2, 2)
    outward = np.array([-coef[0, 0], coef[-1, 0] + 2.0 * coef[-1, 1]])  # -z'(0), z'(L-1)
    out = nodes.copy()
    for end, tangent in zip((0, -1), outward, strict=True):
        reach = (data - nodes[end]) @ tangent
        best = int(np.argmax(reach))
        if reach[best] > 0.0:
            out[end] = data[best]
    return out


def _respace(chain: np.ndarray, n_nodes: int) -> np.ndarray:
    """``n_nodes`` points evenly spaced by arc length along the polyline ``chain``."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))])
    at = np.linspace(0.0, arc[-1], n_nodes)
    return np.column_stack([np.interp(at, arc, chain[:, k]) for k in range(2)])


# --------------------------------------------------------------------------- the problem


def fit_contour(svm, fixed, nodes0, *, alpha_ext: float, alpha_int: float,
                solver: str = "sqp", data=None, **options) -> BoundaryCurve:
    """Fit a boundary curve z(s) to F(x) = 0 (the active contour of Eq. 3.18–3.30).

    Minimises E = α_ext Σ_c F([q_c; y_(d)])² + α_int · 4 Σ_c ‖v_2c‖² (Eq. 3.26–3.29) over
    the interior nodes of a C¹ piecewise-quadratic curve with V = A⁺Q (Eq. 3.21–3.24).
    The optimum is local: start ``nodes0`` from observed boundary samples, never from a
    straight line across flat regions of F.

    Parameters
    ----------
    svm : boundary object
        Has ``decision_function(X)`` and ``gradient(X)`` for X (n, D), and, for the CasADi
        solvers, ``casadi_expr(x)`` or the Gaussian expansion attributes
        ``support_vectors_``, ``dual_coef_``, ``intercept_``, ``sigma``.
    fixed : array_like (D-2,)
        y_(d)^(ℓ): the coordinates appended to each node, F([q_c; fixed]) (may be empty).
    nodes0 : array_like (L, 2), L ≥ 3
        Initial nodes; their ends are the end nodes when ``data`` is None.
    alpha_ext, alpha_int : float > 0
        α_ext and α_int of Eq. 3.26.
    solver : str
        One of ``available_solvers("contour")``: "sqp" (default), "ipopt", "gradient".
    data : array_like (m, 2), optional
        Observed boundary samples; the end nodes are extended to the furthest of them
        along the end tangents (section 3.5, see the module notes).
    **options
        Passed to the solver: ``max_iter``, ``tol`` (all), ``trust_radius`` (sqp),
        ``eta`` (gradient, η_n of Eq. 3.30).

    Returns
    -------
    BoundaryCurve

    Raises
    ------
    InvalidInputError
        NaN or wrongly shaped input, fewer than 3 nodes, ``fixed`` of the wrong length,
        α ≤ 0, an unknown option.
    SolverError
        The solver (or one of the SQP's QP steps) did not converge.
    """
    problem, nodes, data = _validate(svm, fixed, nodes0, alpha_ext, alpha_int, data)
    backend = get_backend("contour", solver)
    accepted = set(inspect.signature(backend.func).parameters) - {"problem", "nodes"}
    if unknown := set(options) - accepted:
        raise InvalidInputError(f"unknown option(s) {sorted(unknown)} for contour solver "
                                f"{solver!r}; it accepts {sorted(accepted)}")
    iterations, seconds = 0, 0.0
    for round_ in range(_MAX_END_ROUNDS):
        nodes, info = backend.func(problem, nodes, **options)
        iterations, seconds = iterations + info.iterations, seconds + info.seconds
        info = SolveInfo(info.solver, info.status, info.raw_status, info.objective, iterations,
                         seconds)
        check_status(info)
        if data is None or round_ == _MAX_END_ROUNDS - 1:
            break
        extended = _extend_ends(nodes, data)
        if np.array_equal(extended[[0, -1]], nodes[[0, -1]]):
            break
        nodes = _respace(np.vstack([extended[:1], nodes, extended[-1:]]), len(nodes))
    return problem.curve(nodes, info)


def _validate(svm, fixed, nodes0, alpha_ext, alpha_int, data):
    nodes = as_finite_array(nodes0, "nodes0", ndim=2, shape=(None, 2))
    if len(nodes) < 3:
        raise InvalidInputError(f"nodes0 needs at least 3 nodes (one interior node to move), "
                                f"got {len(nodes)}")
    fixed = as_finite_array(np.zeros(0) if fixed is None else fixed, "fixed").reshape(-1)
    for name, value in (("alpha_ext", alpha_ext), ("alpha_int", alpha_int)):
        if not (np.isscalar(value) and np.isfinite(value) and value > 0):
            raise InvalidInputError(f"{name} must be a positive finite number, got {value!r}")
    for method in ("decision_function", "gradient"):
        if not callable(getattr(svm, method, None)):
            raise InvalidInputError(f"svm must have a {method}(X) method (a boundary object "
                                    f"such as pss_opt.opt.svm.KernelSVM)")
    n_features = _n_features(svm)
    if n_features is not None and n_features != 2 + len(fixed):
        raise InvalidInputError(f"the boundary has {n_features} inputs, so fixed needs "
                                f"{n_features - 2} values (2 node coordinates + fixed), "
                                f"got {len(fixed)}")
    if data is not None:
        data = as_finite_array(data, "data", ndim=2, shape=(None, 2), min_rows=1)
    problem = _Problem(svm, fixed, float(alpha_ext), float(alpha_int), len(nodes))
    try:
        energy = problem.energy(nodes)
    except (ValueError, IndexError) as exc:
        raise InvalidInputError(f"the boundary could not be evaluated at [nodes0, fixed] "
                                f"({exc}); check the length of fixed") from None
    if not np.isfinite(energy):
        raise InvalidInputError("the boundary function is not finite at the initial nodes")
    return problem, nodes, data
