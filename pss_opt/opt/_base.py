"""What every optimisation backend shares: statuses, solve records, a registry.

Modelled on CVXPY's solver backends: each backend has a name, the packages it needs
(imported lazily, never probed at import time), and maps its own statuses onto the one
:class:`Status` set. :func:`available_solvers` lists the backends whose packages import.
"""

from __future__ import annotations

import enum
import importlib.util
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError, SolverError, UnknownNameError

__all__ = ["Status", "SolveInfo", "CVXPY_STATUS", "Backend", "register", "available_solvers",
           "get_backend", "check_status", "as_finite_array", "PROBLEMS"]

PROBLEMS = ("svm", "contour", "ellipsoid", "keep_step")


class Status(enum.Enum):
    """The shared status set every backend maps its own statuses onto."""

    OPTIMAL = "optimal"
    ALMOST_OPTIMAL = "almost_optimal"  # converged to reduced tolerances
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    MAX_ITERATIONS = "max_iterations"
    NUMERICAL_ERROR = "numerical_error"
    ERROR = "error"


# CVXPY's problem statuses onto the shared set (every CVXPY-backed solver uses this).
CVXPY_STATUS = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.ALMOST_OPTIMAL,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.UNBOUNDED,
    "unbounded_inaccurate": Status.UNBOUNDED,
    "user_limit": Status.MAX_ITERATIONS,
}


@dataclass(frozen=True)
class SolveInfo:
    """How one solve went: backend name, shared and raw status, objective, effort."""

    solver: str
    status: Status
    raw_status: str
    objective: float
    iterations: int
    seconds: float


def check_status(info: SolveInfo, *, allow_inaccurate: bool = False,
                 detail: str = "") -> SolveInfo:
    """Raise :class:`SolverError` unless ``info`` is OPTIMAL.

    ``ALMOST_OPTIMAL`` passes with a warning only when ``allow_inaccurate`` is true.
    """
    if info.status is Status.OPTIMAL:
        return info
    if info.status is Status.ALMOST_OPTIMAL and allow_inaccurate:
        warnings.warn(f"solver {info.solver!r} returned an almost-optimal solution "
                      f"({info.raw_status})", RuntimeWarning, stacklevel=3)
        return info
    raise SolverError(info.solver, info.status, info.raw_status, info.iterations,
                      info.seconds, detail)


@dataclass(frozen=True)
class Backend:
    """One named way to solve one problem."""

    problem: str
    name: str
    func: Callable
    requires: tuple[str, ...] = ()
    description: str = ""

    def is_available(self) -> bool:
        return all(importlib.util.find_spec(pkg) is not None for pkg in self.requires)


_REGISTRY: dict[str, dict[str, Backend]] = {p: {} for p in PROBLEMS}


def register(problem: str, name: str, *, requires: tuple[str, ...] = (),
             description: str = "") -> Callable[[Callable], Callable]:
    """Decorator: register ``func`` as backend ``name`` of ``problem``."""
    if problem not in _REGISTRY:
        raise UnknownNameError("optimisation problem", problem, PROBLEMS)

    def deco(func: Callable) -> Callable:
        _REGISTRY[problem][name] = Backend(problem, name, func, tuple(requires), description)
        return func

    return deco


def _load(problem: str) -> None:
    # Backends register themselves when their module is imported.
    from . import _modules  # noqa: F401


def available_solvers(problem: str) -> tuple[str, ...]:
    """Names of the solvers of ``problem`` ('svm', 'contour', 'ellipsoid', 'keep_step')
    whose packages are installed, default first."""
    if problem not in _REGISTRY:
        raise UnknownNameError("optimisation problem", problem, PROBLEMS)
    _load(problem)
    return tuple(n for n, b in _REGISTRY[problem].items() if b.is_available())


def get_backend(problem: str, solver: str) -> Backend:
    """The backend ``solver`` of ``problem``; a clear error if unknown or not installed."""
    _load(problem)
    backends = _REGISTRY[problem]
    if solver not in backends:
        raise UnknownNameError(f"{problem} solver", solver, backends)
    backend = backends[solver]
    if not backend.is_available():
        raise InvalidInputError(f"{problem} solver {solver!r} needs the packages "
                                f"{', '.join(backend.requires)}; install them or choose one "
                                f"of {available_solvers(problem)}")
    return backend


def frozen(x, dtype=None) -> np.ndarray:
    """A read-only copy of ``x`` (``dtype`` None: x's own), for the fields of frozen results:
    the caller may reuse its buffers, and nobody can edit a result in place."""
    arr = np.array(x, dtype=dtype)
    arr.setflags(write=False)
    return arr


def as_finite_array(x, name: str, *, ndim: int | None = None, shape: tuple | None = None,
                    min_rows: int = 0) -> np.ndarray:
    """``x`` as a float array, or :class:`InvalidInputError` saying what is wrong."""
    try:
        arr = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidInputError(f"{name} must be {ndim}-dimensional, got shape {arr.shape}")
    if shape is not None:
        for want, got in zip(shape, arr.shape, strict=False):
            if want is not None and want != got:
                raise InvalidInputError(f"{name} must have shape {shape}, got {arr.shape}")
    if min_rows and (arr.ndim == 0 or arr.shape[0] < min_rows):
        raise InvalidInputError(f"{name} needs at least {min_rows} rows, got "
                                f"{0 if arr.ndim == 0 else arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or infinite values; remove them first")
    return arr
