"""Learning the body schema from θ, actions and observations alone (paper section 3).

``learn(problem, seed=...)`` runs the problem's exploration schedule on its world and
fits, stage by stage: groups and modes (3.2), motion maps (3.4), mode boundaries and their
curves (3.3, 3.5) and reachable regions (3.6). Nothing here reads observation names,
object types or shapes, and nothing imports :mod:`pss_opt.world` or :mod:`pss_opt.problem`:
the problem object is used only for its schedule and to build the world.
"""

import importlib
import sys
import types

from .boundary import (
    BoundaryWarning,
    ContactFrameSVM,
    ModeBoundary,
    PolylineCurve,
    fit_boundaries,
)
from .log import ExplorationLog
from .modes import ModeStructure, Transition, find_modes
from .motion_map import MotionMap
from .pipeline import explore_run, fit_schema, learn
from .reachable import Candidate, NearestPoint, ReachableRegions, RegionKind, fit_reachable
from .schema import BodySchema, GroupMap

__all__ = ["learn", "explore_run", "fit_schema", "BodySchema", "GroupMap", "ExplorationLog",
           "ModeStructure", "Transition", "find_modes", "MotionMap", "fit_boundaries",
           "ModeBoundary", "PolylineCurve", "ContactFrameSVM", "BoundaryWarning", "fit_reachable",
           "ReachableRegions", "Candidate", "NearestPoint", "RegionKind"]


class _CallableModule(types.ModuleType):
    """``pss_opt.learn`` is both this subpackage and, called, :func:`learn` (the public
    contract ``pss.learn(problem, seed=0)``, with ``runs=``) without hiding the
    subpackage's modules."""

    def __call__(self, problem, *, seed: int = 0, runs: int | None = None, n_jobs: int = 1,
                 progress: bool = True) -> BodySchema:
        return learn(problem, seed=seed, runs=runs, n_jobs=n_jobs, progress=progress)

    def __reduce__(self):
        # By name, as pickle-by-reference takes plain modules: a function that calls
        # pss.learn then reaches joblib's (cloudpickle's) workers.
        return importlib.import_module, (self.__name__,)


sys.modules[__name__].__class__ = _CallableModule
