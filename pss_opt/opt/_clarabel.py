"""The one place that talks to Clarabel directly, and the CasADi → Clarabel bridge.

CasADi's pip wheel has no Clarabel plugin, so problems built in CasADi are evaluated
into numeric sparse matrices (:func:`casadi_to_csc`) and handed to :func:`solve_conic`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ._base import SolveInfo, Status

__all__ = ["STATUS_MAP", "map_status", "make_settings", "solve_conic", "ConicSolution",
           "casadi_to_csc"]

STATUS_MAP = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.ALMOST_OPTIMAL,
    "PrimalInfeasible": Status.INFEASIBLE,
    "AlmostPrimalInfeasible": Status.INFEASIBLE,
    "DualInfeasible": Status.UNBOUNDED,
    "AlmostDualInfeasible": Status.UNBOUNDED,
    "MaxIterations": Status.MAX_ITERATIONS,
    "MaxTime": Status.MAX_ITERATIONS,
    "NumericalError": Status.NUMERICAL_ERROR,
    "InsufficientProgress": Status.NUMERICAL_ERROR,
}


def map_status(raw) -> Status:
    """Clarabel's ``SolverStatus`` (or its name) onto the shared :class:`Status`."""
    name = str(raw).rsplit(".", 1)[-1]
    return STATUS_MAP.get(name, Status.ERROR)


def make_settings(**overrides):
    """Clarabel settings for small, repeated solves: quiet, one thread."""
    import clarabel

    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.max_threads = 1  # one thread per worker; sweeps parallelise over processes
    for key, value in overrides.items():
        setattr(settings, key, value)
    return settings


@dataclass(frozen=True)
class ConicSolution:
    """Primal ``x``, slack ``s``, dual ``z`` and the solve record."""

    x: np.ndarray
    s: np.ndarray
    z: np.ndarray
    info: SolveInfo


def solve_conic(P, q, A, b, cones, *, solver_name: str = "clarabel",
                settings=None) -> ConicSolution:
    """Solve ``min ½xᵀPx + qᵀx  s.t.  Ax + s = b, s ∈ K`` with Clarabel.

    ``P`` is taken as its upper triangle. Never raises on a bad status: the caller
    decides with :func:`pss_opt.opt._base.check_status`.
    """
    import clarabel

    P = sp.triu(sp.csc_matrix(P), format="csc")
    A = sp.csc_matrix(A)
    start = time.perf_counter()
    solver = clarabel.DefaultSolver(P, np.asarray(q, float), A, np.asarray(b, float),
                                    list(cones), settings or make_settings())
    sol = solver.solve()
    seconds = time.perf_counter() - start
    info = SolveInfo(solver_name, map_status(sol.status), str(sol.status).rsplit(".", 1)[-1],
                     float(sol.obj_val), int(sol.iterations), seconds)
    return ConicSolution(np.array(sol.x), np.array(sol.s), np.array(sol.z), info)


def casadi_to_csc(matrix) -> sp.csc_matrix:
    """A numeric CasADi ``DM`` (any sparsity) as a scipy CSC matrix."""
    import casadi

    dm = casadi.DM(matrix)
    sparsity = dm.sparsity()
    rows, cols = sparsity.get_triplet()
    values = np.asarray(dm.nonzeros(), dtype=float)
    return sp.csc_matrix((values, (rows, cols)), shape=dm.shape)
