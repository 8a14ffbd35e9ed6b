"""The mode-keeping / mode-transition step (Algorithm 1, Eq. 3.44) as a small QP.

At every control step the planner has a desired displacement ``d`` of the chain's
tip (Algorithm 2, step 5(c)-i) and, for each neighbouring mode boundary ``r``, the
learned decision function ``F_r`` (positive in the current mode, Eq. 3.10) with its
gradient, both evaluated at the current observation ``y``. The step is

.. math::

    Δ^* = \\arg\\min_Δ \\tfrac12 \\|Δ - d\\|^2 \\quad \\text{s.t.} \\quad
    F_r + ∇F_r^T Δ \\ge ε_r \\;\\; (r = 1..R), \\qquad |Δ_i| \\le u_i,

the nearest step to the desired one that keeps every linearised boundary at least
``ε_r`` away (Algorithm 1's test ``F > ε_b``) within the step bounds ``u``. Algorithm 1
itself (random draws repaired by gradient steps) is the ``sampling`` solver; it
returns *a* feasible step, the QP solvers the *nearest* one.

Lagrange multipliers follow the ½-objective above, so at the solution

    Δ − d = Σ_r λ_r ∇F_r − ν,   λ ≥ 0,   λ_r · slack_r = 0,

with ν_i ≠ 0 only where a step bound is active (sign of Δ_i).

This runs at every control step, so: a feasible desired step is returned as it is (it
is the solution); otherwise each backend keeps one solver per problem shape and thread
and only overwrites its numbers (Clarabel's and OSQP's ``update``, CVXPY Parameters).
Clarabel runs without equilibration (and CVXPY without its warm start, which updates
Clarabel in place): ``update`` keeps the scaling of the problem the solver was built for,
so a step would depend on what the process solved before (the planner's trajectories did,
on the tasks run before them). The planner's rows are unit gradients and the step is in
units of its bound, so there is nothing to scale; rows of very different scales can ask
for ``equilibrate_enable=True``. OSQP warm-starts from its last solution and keeps its
adapted step parameter: its polished steps differ with the history by round-off (measured
1e-17), unpolished ones by up to its tolerance.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError
from ._base import (
    CVXPY_STATUS,
    SolveInfo,
    Status,
    as_finite_array,
    check_status,
    frozen,
    get_backend,
    register,
)
from ._clarabel import make_settings, map_status

__all__ = ["BoundaryRows", "Step", "keep_step"]

ACTIVE_TOL = 1e-6  # a row counts as active when its slack is below this




@dataclass(frozen=True, eq=False)
class BoundaryRows:
    """Linearised boundary rows ``F_r + ∇F_r·Δ ≥ ε_r`` of the keep-step QP.

    Parameters
    ----------
    values : (r,) array
        ``F_r(y)``, each boundary's decision function at the current point (Eq. 3.10).
    gradients : (r, n) array
        ``∂F_r/∂y^(k)``, with respect to the step variables only.
    margins : (r,) array
        ``ε_r`` (ε_b of Algorithm 1), how far inside the current mode to stay.
    index : (r,) int array, optional
        Which boundary each row stands for, to map ``Step.active`` back; defaults to
        ``0..r-1``. :meth:`from_boundaries` sets it when it drops a row.
    """

    values: np.ndarray
    gradients: np.ndarray
    margins: np.ndarray
    index: np.ndarray | None = None

    def __post_init__(self):
        gradients = as_finite_array(self.gradients, "gradients", ndim=2)
        r, n = gradients.shape
        if n == 0:
            raise InvalidInputError("gradients must have at least one column (step variable)")
        values = as_finite_array(self.values, "values", ndim=1, shape=(r,))
        margins = as_finite_array(self.margins, "margins")
        if margins.ndim == 0:
            margins = np.full(r, float(margins[()]))
        if margins.shape != (r,):
            raise InvalidInputError(f"margins must be a scalar or {r} values, got shape "
                                    f"{margins.shape}")
        index = np.arange(r) if self.index is None else np.asarray(self.index)
        if index.size == 0:
            index = index.astype(int)
        if index.shape != (r,) or not np.issubdtype(index.dtype, np.integer):
            raise InvalidInputError(f"index must be {r} integers, got {index!r}")
        for name, arr in (("values", values), ("gradients", gradients),
                          ("margins", margins), ("index", index)):
            object.__setattr__(self, name, frozen(arr))

    @classmethod
    def empty(cls, n: int) -> BoundaryRows:
        """No rows: the step is the desired one clipped to the bounds."""
        return cls(np.zeros(0), np.zeros((0, int(n))), np.zeros(0))

    @classmethod
    def from_boundaries(cls, values, gradients, eps_b, *, transition: int | None = None,
                        position=None, subgoal=None, eps_p: float = 0.0,
                        max_step=0.0) -> BoundaryRows:
        """Rows of Eq. 3.44: keep every boundary, except the next one near the subgoal.

        Eq. 3.44 accepts a step when ``F_ih > ε_b`` for every irrelevant mode ``h`` and
        ``F_ij > ε_b ∨ ‖y + Δ − y†‖ ≤ ε_p`` for the next mode ``j``. (The paper prints
        ``> ε_p`` in the second disjunct; the sentence after the equation, and the
        planner's need to reach ``j`` at all, say that the transition is allowed *near*
        the subgoal, which is what is implemented.)

        The disjunction is a union of a half-space and a ball, which is not convex.
        It is made convex by choosing its branch before the solve: the transition row
        is dropped exactly when the ball is reachable this step, i.e. when some step
        within the bounds lands within ``ε_p`` of ``y†``,

            dist(y† − y, {|Δ_i| ≤ max_step_i}) ≤ ε_p,

        and is enforced otherwise. Far from the subgoal this is Eq. 3.44 exactly; inside
        reach the boundary may be crossed anywhere the step box allows, which is at most
        ``2‖max_step‖`` further from ``y†`` than the paper's ball (and the desired step
        of Algorithm 2 points at ``y†``). With ``max_step=0`` the test is the paper's
        ``‖y − y†‖ ≤ ε_p`` at the current position.

        Parameters
        ----------
        values, gradients
            ``F_ih(y)`` and ``∂F_ih/∂y^(k)`` of every neighbouring boundary, ``(b,)`` and
            ``(b, n)``.
        eps_b : float or (b,) array
            ε_b, margin kept from each boundary.
        transition : int, optional
            Row of the boundary into the next mode ``j``; ``None`` keeps all rows.
        position, subgoal : (n,) arrays
            ``y^(k)(t)`` and the subgoal ``y†^(k)`` on that boundary (Algorithm 2, 5(a)).
        eps_p : float
            ε_p, radius around the subgoal where the transition is allowed.
        max_step : float or (n,) array
            The step bounds of the coming :func:`keep_step` call.
        """
        rows = cls(values, gradients, eps_b)
        if transition is None:
            return rows
        r, n = rows.gradients.shape
        if not (isinstance(transition, (int, np.integer)) and -r <= transition < r):
            raise InvalidInputError(f"transition must be a row index in [0, {r}), "
                                    f"got {transition!r}")
        if position is None or subgoal is None:
            raise InvalidInputError("transition needs position= and subgoal= (y and y†)")
        position = as_finite_array(position, "position", ndim=1, shape=(n,))
        subgoal = as_finite_array(subgoal, "subgoal", ndim=1, shape=(n,))
        eps_p = float(eps_p)
        if not eps_p >= 0:
            raise InvalidInputError(f"eps_p must be >= 0, got {eps_p}")
        reach = _as_bounds(max_step, n, "max_step", allow_zero=True)
        offset = subgoal - position
        if np.linalg.norm(offset - np.clip(offset, -reach, reach)) > eps_p:
            return rows
        keep = np.arange(r) != transition % r
        return cls(rows.values[keep], rows.gradients[keep], rows.margins[keep],
                   rows.index[keep])

    @property
    def n_rows(self) -> int:
        return self.gradients.shape[0]

    @property
    def n_vars(self) -> int:
        return self.gradients.shape[1]

    def slack(self, delta) -> np.ndarray:
        """``F_r + ∇F_r·Δ − ε_r`` for one step ``(n,)`` or many ``(m, n)``."""
        return np.asarray(delta) @ self.gradients.T + (self.values - self.margins)


@dataclass(frozen=True, eq=False)
class Step:
    """Result of :func:`keep_step`.

    Attributes
    ----------
    delta : (n,) array
        Δ*, the step to take.
    info : SolveInfo
        Solver, status, objective ``½‖Δ − d‖²``, iterations, seconds.
    active : (r,) bool array
        Rows whose slack is below ``ACTIVE_TOL`` at ``delta`` (the boundaries the step
        slides along).
    multipliers : (r,) array or None
        λ ≥ 0 of the rows (``None`` for ``sampling``).
    bound_multipliers : (n,) array or None
        ν of the step bounds, signed like ``delta`` (``None`` for ``sampling``).
    """

    delta: np.ndarray
    info: SolveInfo
    active: np.ndarray
    multipliers: np.ndarray | None = None
    bound_multipliers: np.ndarray | None = None


def keep_step(desired, rows: BoundaryRows | None, *, max_step, solver: str = "clarabel",
              **options) -> Step:
    """The step nearest ``desired`` that keeps every boundary row (Algorithm 1, Eq. 3.44).

    Parameters
    ----------
    desired : (n,) array
        Desired displacement ``d`` of the tip's variables (Algorithm 2, 5(c)-i).
    rows : BoundaryRows or None
        Linearised boundaries to keep; see :meth:`BoundaryRows.from_boundaries` for
        the transition exception of Eq. 3.44. ``None`` means no rows.
    max_step : float or (n,) array
        Step bounds ``|Δ_i| ≤ max_step_i``, positive.
    solver : {'clarabel', 'cvxpy', 'osqp', 'sampling'}
        ``clarabel`` re-uses one solver per problem shape and thread through
        ``update()``; ``cvxpy`` one DPP problem per shape; ``osqp`` one workspace per
        shape; ``sampling`` is Algorithm 1 (random draws around ``desired`` repaired by
        gradient steps) and returns a feasible, not the nearest, step.
    **options
        Solver settings: Clarabel / OSQP settings for those backends; ``seed``, ``rng``,
        ``n_draws``, ``n_repair`` (n_o), ``eta`` (η) and ``spread`` for ``sampling``.

    Raises
    ------
    InvalidInputError
        NaN, wrong shapes, ``max_step <= 0``.
    SolverError
        ``INFEASIBLE`` when no step within the bounds keeps every row (``sampling``:
        ``MAX_ITERATIONS`` when its budget found none).
    """
    desired = as_finite_array(desired, "desired", ndim=1)
    n = desired.shape[0]
    if n == 0:
        raise InvalidInputError("desired must have at least one component")
    if rows is None:
        rows = BoundaryRows.empty(n)
    elif not isinstance(rows, BoundaryRows):
        raise InvalidInputError(f"rows must be a BoundaryRows (or None), got "
                                f"{type(rows).__name__}")
    elif rows.n_vars != n:
        raise InvalidInputError(f"rows have {rows.n_vars} gradient columns but desired has "
                                f"{n} components")
    upper = _as_bounds(max_step, n, "max_step")
    backend = get_backend("keep_step", solver)
    if (np.abs(desired) <= upper).all() and (rows.slack(desired) >= 0).all():
        # A feasible desired step is the solution (the objective is strictly convex), with
        # zero multipliers: the common case away from boundaries needs no solver.
        exact = backend.name != "sampling"
        return _result(backend.name, desired, rows, desired.copy(), "desired step feasible",
                       Status.OPTIMAL, 0, 0.0, np.zeros(rows.n_rows) if exact else None,
                       np.zeros(n) if exact else None)
    return backend.func(desired, rows, upper, **options)


def _as_bounds(max_step, n: int, name: str, *, allow_zero: bool = False) -> np.ndarray:
    """Step bounds as an ``(n,)`` array (called every control step: kept lean)."""
    if isinstance(max_step, (float, int)) and not isinstance(max_step, bool):
        bounds = np.full(n, float(max_step))
    else:
        bounds = as_finite_array(max_step, name)
        if bounds.ndim > 1 or bounds.size not in (1, n):
            raise InvalidInputError(f"{name} must be a scalar or {n} values, got shape "
                                    f"{bounds.shape}")
        bounds = np.full(n, float(bounds[()])) if bounds.ndim == 0 else bounds.copy()
    smallest = bounds.min()
    if not (smallest >= 0 if allow_zero else smallest > 0) or not np.isfinite(bounds.max()):
        raise InvalidInputError(f"{name} must be finite and {'>= 0' if allow_zero else '> 0'}, "
                                f"got {max_step}")
    return bounds


def _result(name: str, desired, rows: BoundaryRows, delta, raw_status: str, status: Status,
            iterations: int, seconds: float, multipliers=None, bound_multipliers=None) -> Step:
    # The arrays are the backend's fresh outputs, so they are frozen in place, not copied.
    error = delta - desired
    info = check_status(SolveInfo(name, status, raw_status, 0.5 * float(error @ error),
                                  int(iterations), seconds))
    active = rows.slack(delta) <= ACTIVE_TOL
    for arr in (delta, active, multipliers, bound_multipliers):
        if arr is not None:
            arr.flags.writeable = False
    return Step(delta, info, active, multipliers, bound_multipliers)


# --- one solver workspace per (backend, shape, settings) and thread ---------------------

class _Workspaces(threading.local):
    """Per-thread cache: the wrapped solvers are not thread-safe and do not pickle."""

    limit = 32

    def __init__(self):
        self.items: dict = {}

    def get(self, key, build: Callable):
        workspace = self.items.get(key)
        if workspace is None:
            if len(self.items) >= self.limit:
                self.items.pop(next(iter(self.items)))  # oldest first
            workspace = self.items[key] = build()
        return workspace


_WORKSPACES = _Workspaces()


def _column_pattern(n: int, head: int, tails: tuple[int, ...]):
    """CSC ``indices, indptr`` where column ``j`` holds rows ``0..head-1`` then
    ``t + j`` for each ``t`` in ``tails``: dense gradient rows over diagonal blocks."""
    width = head + len(tails)
    cols = np.arange(n)[:, None]
    indices = np.hstack([np.broadcast_to(np.arange(head), (n, head))]
                        + [t + cols for t in tails]).ravel()
    return indices.astype(np.int64), np.arange(0, n * width + 1, width, dtype=np.int64)


# --- clarabel ---------------------------------------------------------------------------

# Tolerances of the interior-point backends. With Clarabel's defaults (1e-8) weakly active
# bounds end up to 1e-5 off (slack · multiplier ≈ gap); 1e-10 on the scaled problem keeps
# them within 1e-6 for one or two more iterations.
IPM_TOLERANCES = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10}


class _ClarabelQP:
    """``min ½‖x‖² − (d/c)ᵀx  s.t.  [−cG; I; −I] x + s = [F − ε; u/c; u/c],  s ≥ 0``.

    The step is solved for in units of the largest bound, ``Δ = c·x`` with
    ``c = max(u)``, so the tolerances do not depend on the units of ``y``. The matrix
    keeps every gradient entry as a structural nonzero (zeros included), so later calls
    only overwrite values through ``solver.update``.
    """

    def __init__(self, n: int, r: int, settings: dict):
        import clarabel
        import scipy.sparse as sp

        self.n, self.r = n, r
        # no equilibration: update() would keep the scaling of the first problem of this
        # shape, so the step would depend on what the process solved before (see the
        # module notes)
        self.settings = make_settings(**{"presolve_enable": False, "equilibrate_enable": False,
                                         **IPM_TOLERANCES, **settings})
        self.cones = [clarabel.NonnegativeConeT(r + 2 * n)]
        self.P = sp.identity(n, format="csc")
        self.indices, self.indptr = _column_pattern(n, r, (r, r + n))
        self.A_data = np.empty(n * (r + 2))
        self.columns = self.A_data.reshape(n, r + 2)  # a view: column j of A
        self.columns[:, r], self.columns[:, r + 1] = 1.0, -1.0
        self.b = np.empty(r + 2 * n)
        self.solver = None
        self.updatable = False

    def solve(self, desired, rows: BoundaryRows, upper):
        n, r = self.n, self.r
        c = upper.max()
        np.multiply(rows.gradients.T, -c, out=self.columns[:, :r])
        np.subtract(rows.values, rows.margins, out=self.b[:r])
        np.divide(upper, c, out=self.b[r:r + n])
        self.b[r + n:] = self.b[r:r + n]
        q = desired / -c
        start = time.perf_counter()
        if self.updatable:
            self.solver.update(q=q, A=self.A_data, b=self.b)
        else:
            import clarabel
            import scipy.sparse as sp

            A = sp.csc_matrix((self.A_data.copy(), self.indices, self.indptr),
                              shape=(r + 2 * n, n))
            self.solver = clarabel.DefaultSolver(self.P, q, A, self.b, self.cones,
                                                 self.settings)
            self.updatable = self.solver.is_data_update_allowed()
        sol = self.solver.solve()
        seconds = time.perf_counter() - start
        x, z = np.array(sol.x), np.array(sol.z)
        x *= c
        z *= c  # back to the multipliers of Δ: λ = c²·z_rows, ν = c·z_bounds
        return x, z[:r] * c, z[r:r + n] - z[r + n:], sol, seconds


@register("keep_step", "clarabel", requires=("clarabel", "scipy"),
          description="QP handed to Clarabel; one solver per shape re-used via update()")
def _solve_clarabel(desired, rows, upper, **settings) -> Step:
    key = ("clarabel", rows.n_vars, rows.n_rows, tuple(sorted(settings.items())))
    qp = _WORKSPACES.get(key, lambda: _ClarabelQP(rows.n_vars, rows.n_rows, settings))
    delta, lam, nu, sol, seconds = qp.solve(desired, rows, upper)
    raw = str(sol.status).rsplit(".", 1)[-1]
    return _result("clarabel", desired, rows, delta, raw, map_status(raw), sol.iterations,
                   seconds, lam, nu)


# --- cvxpy ------------------------------------------------------------------------------

class _CvxpyQP:
    """The QP as one DPP-compliant CVXPY problem over Parameters, solved by Clarabel.

    Written in the same units as :class:`_ClarabelQP` (``Δ = c·x``, ``c = max(u)``).
    """

    def __init__(self, n: int, r: int):
        import cvxpy as cp

        self.x = cp.Variable(n)
        self.desired = cp.Parameter(n)              # d / c
        self.upper = cp.Parameter(n, nonneg=True)   # u / c
        self.G = cp.Parameter((r, n)) if r else None  # c·∇F
        self.h = cp.Parameter(r) if r else None       # ε − F
        self.bounds = [self.x <= self.upper, -self.x <= self.upper]
        self.keep = [self.G @ self.x >= self.h] if r else []
        objective = cp.Minimize(0.5 * cp.sum_squares(self.x - self.desired))
        self.problem = cp.Problem(objective, self.keep + self.bounds)

    def solve(self, desired, rows: BoundaryRows, upper):
        import cvxpy as cp

        c = upper.max()
        self.desired.value, self.upper.value = desired / c, upper / c
        if self.G is not None:
            self.G.value, self.h.value = rows.gradients * c, rows.margins - rows.values
        start = time.perf_counter()
        try:
            # no warm start: CVXPY would update one Clarabel solver in place (see above)
            self.problem.solve(solver=cp.CLARABEL, warm_start=False, **IPM_TOLERANCES)
            raw = self.problem.status
        except cp.SolverError as exc:
            raw = f"solver_error: {exc}"
        seconds = time.perf_counter() - start
        if raw not in ("optimal", "optimal_inaccurate"):
            return raw, seconds, None, None, None
        lam = c * c * np.array(self.keep[0].dual_value, float) if self.keep else np.zeros(0)
        nu = c * (self.bounds[0].dual_value - self.bounds[1].dual_value)
        return raw, seconds, c * np.array(self.x.value, float), lam, np.asarray(nu, float)




@register("keep_step", "cvxpy", requires=("cvxpy",),
          description="CVXPY problem built once per shape with Parameters (DPP), Clarabel")
def _solve_cvxpy(desired, rows, upper) -> Step:
    qp = _WORKSPACES.get(("cvxpy", rows.n_vars, rows.n_rows),
                         lambda: _CvxpyQP(rows.n_vars, rows.n_rows))
    raw, seconds, delta, lam, nu = qp.solve(desired, rows, upper)
    stats = qp.problem.solver_stats
    iterations = (stats.num_iters or 0) if stats is not None else 0
    return _result("cvxpy", desired, rows, np.zeros_like(desired) if delta is None else delta,
                   raw, CVXPY_STATUS.get(raw, Status.NUMERICAL_ERROR), iterations, seconds,
                   lam, nu)


# --- osqp -------------------------------------------------------------------------------

# Polishing makes the answer the exact active-set solution, so ADMM itself needs only
# moderate tolerances (1e-9 sometimes hits max_iter on degenerate steps).
OSQP_SETTINGS = {"eps_abs": 1e-7, "eps_rel": 1e-7, "polishing": True, "polish_refine_iter": 5,
                 "max_iter": 20000, "verbose": False}


class _OsqpQP:
    """``min ½‖Δ‖² − dᵀΔ  s.t.  [ε − F; −u] ≤ [G; I] Δ ≤ [∞; u]`` in one OSQP workspace."""

    def __init__(self, n: int, r: int, settings: dict):
        import osqp
        import scipy.sparse as sp

        self.n, self.r = n, r
        self.settings = {**OSQP_SETTINGS, **settings}
        indices, indptr = _column_pattern(n, r, (r,))
        self.A_data = np.ones(n * (r + 1))
        self.columns = self.A_data.reshape(n, r + 1)
        self.A = sp.csc_matrix((self.A_data.copy(), indices, indptr), shape=(r + n, n))
        self.P = sp.identity(n, format="csc")
        self.lower = np.empty(r + n)
        self.upper = np.empty(r + n)
        self.upper[:r] = np.inf
        self.solver = None
        S = osqp.SolverStatus
        self.status_map = {
            S.OSQP_SOLVED: Status.OPTIMAL,
            S.OSQP_SOLVED_INACCURATE: Status.ALMOST_OPTIMAL,
            S.OSQP_PRIMAL_INFEASIBLE: Status.INFEASIBLE,
            S.OSQP_PRIMAL_INFEASIBLE_INACCURATE: Status.INFEASIBLE,
            S.OSQP_DUAL_INFEASIBLE: Status.UNBOUNDED,
            S.OSQP_DUAL_INFEASIBLE_INACCURATE: Status.UNBOUNDED,
            S.OSQP_MAX_ITER_REACHED: Status.MAX_ITERATIONS,
            S.OSQP_TIME_LIMIT_REACHED: Status.MAX_ITERATIONS,
        }

    def solve(self, desired, rows: BoundaryRows, upper):
        r = self.r
        self.columns[:, :r] = rows.gradients.T
        self.lower[:r] = rows.margins - rows.values
        self.lower[r:] = -upper
        self.upper[r:] = upper
        q = -desired
        start = time.perf_counter()
        if self.solver is None:
            import osqp

            self.A.data[:] = self.A_data
            self.solver = osqp.OSQP()
            self.solver.setup(self.P, q, self.A, self.lower, self.upper, **self.settings)
        else:
            self.solver.update(q=q, l=self.lower, u=self.upper, Ax=self.A_data)
        result = self.solver.solve(raise_error=False)  # the status is mapped instead
        seconds = time.perf_counter() - start
        status = self.status_map.get(result.info.status_val, Status.ERROR)
        return result, status, seconds


@register("keep_step", "osqp", requires=("osqp", "scipy"),
          description="OSQP workspace per shape re-used via update(), polished")
def _solve_osqp(desired, rows, upper, **settings) -> Step:
    key = ("osqp", rows.n_vars, rows.n_rows, tuple(sorted(settings.items())))
    qp = _WORKSPACES.get(key, lambda: _OsqpQP(rows.n_vars, rows.n_rows, settings))
    result, status, seconds = qp.solve(desired, rows, upper)
    if status not in (Status.OPTIMAL, Status.ALMOST_OPTIMAL):
        return _result("osqp", desired, rows, np.zeros_like(desired), result.info.status,
                       status, result.info.iter, seconds)
    y = np.array(result.y, float)
    return _result("osqp", desired, rows, np.array(result.x, float), result.info.status,
                   status, result.info.iter, seconds, -y[:qp.r], y[qp.r:])


# --- sampling (the paper's Algorithm 1) -------------------------------------------------

@register("keep_step", "sampling", description="Algorithm 1: random draws + gradient repair")
def _solve_sampling(desired, rows, upper, *, seed=None, rng=None, n_draws: int = 64,
                    n_repair: int = 10, eta: float = 0.75, spread: float = 0.5) -> Step:
    """Algorithm 1, vectorised over draws.

    Draw 0 is the desired step itself (Algorithm 2, 5(c)-i replaces rand() by it); the
    others are ``d + spread·u·N(0, I)``, all clipped to the bounds. Each draw not yet
    feasible is repaired ``n_repair`` (n_o) times by ``Δ ← Δ − η ∂Φ/∂Δ`` and clipped.
    The paper's Φ = F² would pull ``0 < F < ε_b`` towards the boundary, and descending
    a squared violation only approaches the row asymptotically, so the potential is
    the squared distance to each violated row, ``Φ = Σ_r min(F_r − ε_r, 0)² / ‖∇F_r‖²``:
    the direction of F² where ``F < 0``, scale-free, and with the default ``η = 0.75`` one
    repair over-steps the projection onto a single violated row by half, so fixes it.
    Returned is the lowest-numbered draw that became feasible, i.e. what the sequential
    loop of Algorithm 1 returns for the same draws.
    """
    if rng is not None and seed is not None:
        raise InvalidInputError("give either seed= or rng=, not both")
    if int(n_draws) < 1 or int(n_repair) < 0 or not spread >= 0 or not eta > 0:
        raise InvalidInputError("sampling needs n_draws >= 1, n_repair >= 0, spread >= 0 "
                                "and eta > 0")
    rng = np.random.default_rng(seed) if rng is None else rng
    start = time.perf_counter()
    G = rows.gradients
    norms2 = np.einsum("ij,ij->i", G, G)
    inverse_norms2 = np.divide(1.0, norms2, out=np.zeros_like(norms2), where=norms2 > 0)
    draws = desired + spread * upper * rng.standard_normal((int(n_draws), desired.size))
    draws[0] = desired
    np.clip(draws, -upper, upper, out=draws)

    found_at = np.full(len(draws), -1)  # repair count at which each draw became feasible
    pending = np.arange(len(draws))
    for repair in range(int(n_repair) + 1):
        if repair:
            violation = np.minimum(rows.slack(draws[pending]), 0.0) * inverse_norms2
            draws[pending] -= eta * 2.0 * violation @ G  # ∂Φ/∂Δ
            np.clip(draws, -upper, upper, out=draws)
        ok = np.all(rows.slack(draws[pending]) >= 0.0, axis=1)
        found_at[pending[ok]] = repair
        pending = pending[~ok]
        found = np.flatnonzero(found_at >= 0)
        if found.size and (pending.size == 0 or found[0] < pending[0]):
            break  # no lower-numbered draw is still undecided
    seconds = time.perf_counter() - start
    winners = np.flatnonzero(found_at >= 0)
    if winners.size == 0:
        return _result("sampling", desired, rows, desired, "not found", Status.MAX_ITERATIONS,
                       len(draws) * (int(n_repair) + 1), seconds)
    k = winners[0]
    # OPTIMAL here means Algorithm 1's acceptance test holds, not nearest to desired.
    return _result("sampling", desired, rows, draws[k], "found", Status.OPTIMAL,
                   int(k * (int(n_repair) + 1) + found_at[k] + 1), seconds)
