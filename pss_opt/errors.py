"""The errors a user can cause, each saying what to change.

Every error raised on purpose by ``pss_opt`` derives from :class:`PssError`, so a
caller (and the ``pss-opt`` command) can catch one class and print one line.
"""

from __future__ import annotations

__all__ = [
    "PssError",
    "InvalidInputError",
    "ProblemFileError",
    "UnknownNameError",
    "SolverError",
    "UnreachableTargetError",
    "SchemaFileError",
]


class PssError(Exception):
    """Base class of every deliberate ``pss_opt`` error."""


class InvalidInputError(PssError, ValueError):
    """An argument has the wrong shape, type or value (NaN, inf, negative size, ...)."""


class ProblemFileError(PssError):
    """A problem TOML file is malformed; names the file, the key and what is expected."""

    def __init__(self, path: str, key: str, expected: str):
        self.path = str(path)
        self.key = key
        self.expected = expected
        super().__init__(f"{self.path}: key '{key}': {expected}")


class UnknownNameError(PssError, LookupError):
    """A name (problem, solver, observation, body) that does not exist; lists the choices."""

    def __init__(self, kind: str, name: str, choices):
        self.kind = kind
        self.name = name
        self.choices = tuple(choices)
        listed = ", ".join(repr(c) for c in self.choices) or "(none)"
        super().__init__(f"unknown {kind} {name!r}; choose one of {listed}")

    def __str__(self) -> str:  # LookupError would quote the whole message
        return self.args[0]


class SolverError(PssError):
    """A solver did not return an accurate solution.

    Attributes
    ----------
    solver, status, raw_status, iterations, seconds
        Which backend failed, the shared status, the backend's own status text, and
        how long it ran.
    """

    def __init__(self, solver: str, status, raw_status: str, iterations: int = 0,
                 seconds: float = float("nan"), detail: str = ""):
        self.solver = solver
        self.status = status
        self.raw_status = str(raw_status)
        self.iterations = int(iterations)
        self.seconds = float(seconds)
        msg = (f"solver {solver!r} returned {getattr(status, 'name', status)} "
               f"(raw status {self.raw_status!r}) after {self.iterations} iterations, "
               f"{self.seconds * 1e3:.2f} ms")
        if detail:
            msg += f": {detail}"
        super().__init__(msg)


class UnreachableTargetError(PssError):
    """A planning target lies outside every learned reachable region."""

    def __init__(self, message: str, nearest=None, distance: float = float("nan"),
                 indices: tuple[int, ...] | None = None):
        self.nearest = nearest
        self.distance = float(distance)
        self.indices = indices  # the observation indices of the body ``nearest`` is of
        super().__init__(message)


class SchemaFileError(PssError):
    """A saved BodySchema file is truncated, foreign, or from a newer format version."""
