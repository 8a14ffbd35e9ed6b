"""pss_opt: planning-space shift through learned contact modes.

>>> import pss_opt as pss
>>> problem = pss.load_problem("case1")
>>> world = problem.make_world(seed=0)
"""

from . import validate
from .errors import (
    InvalidInputError,
    ProblemFileError,
    PssError,
    SchemaFileError,
    SolverError,
    UnknownNameError,
    UnreachableTargetError,
)
from .learn import BodySchema  # ``pss_opt.learn`` is the subpackage, callable as learn()
from .plan import Plan, Planner, Result
from .problem import Problem, load_problem, problem_names

__version__ = "0.1.0"

__all__ = [
    "PssError", "InvalidInputError", "ProblemFileError", "UnknownNameError", "SolverError",
    "UnreachableTargetError", "SchemaFileError", "Problem", "load_problem", "problem_names",
    "learn", "BodySchema", "validate", "Planner", "Plan", "Result",
]
