"""Planning queries and closed-loop execution through modes (paper 3.7, Algorithm 2).

>>> planner = Planner(schema)                       # doctest: +SKIP
>>> result = planner.execute(world, {"ball.x": 1.9})  # doctest: +SKIP
>>> result.success, result.final_error, result.modes  # doctest: +SKIP
"""

from .approach import RecordedApproach
from .planner import Plan, Planner, Result, Trajectory
from .query import Target, resolve_target

__all__ = ["Planner", "Plan", "Result", "Trajectory", "Target", "resolve_target",
           "RecordedApproach"]
