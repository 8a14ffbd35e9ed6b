"""Reproduce one of the paper's settings end to end: learn, run its tasks, report.

``reproduce("case1", seed=0, out_dir="out")`` learns a body schema with the problem's
exploration schedule, runs every task of the problem file in closed loop with
:class:`pss_opt.plan.Planner`, and writes ``out/case1/report.json`` and one figure per
task (arm, bodies, hand and object paths, target and subgoals, like the paper's
Fig. 18–20, 26–27, 29–30).
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import PssError
from .problem import Problem, load_problem

__all__ = ["reproduce", "PLANNER_OPTIONS"]

# Planner options of the reproduction. Targets up to 0.1 outside the learned regions are
# still attempted (through the nearest region); such plans say so in the report.
PLANNER_OPTIONS: Mapping[str, Any] = {"extrapolate": 0.1}


def reproduce(problem: str | Problem, *, seed: int = 0, runs: int | None = None,
              n_jobs: int = 1, out_dir: str | Path = "out",
              planner_options: Mapping[str, Any] | None = None, max_steps: int = 600,
              figures: bool = True) -> dict:
    """Learn ``problem`` with ``seed``, run its tasks and write the report.

    Parameters
    ----------
    problem : a problem name (``pss_opt.problem_names()``) or a loaded :class:`Problem`.
    seed : seeds the world and the exploration.
    runs : independent explorations learned together (:func:`pss_opt.learn`); default the
        problem file's ``schedule.runs``; 1 explores as much as the paper.
    n_jobs : processes exploring the runs at once (:func:`pss_opt.learn`); the report
        does not depend on it, but for its timings.
    out_dir : the report goes to ``out_dir/<problem name>/report.json``.
    planner_options : keyword options of :class:`~pss_opt.plan.Planner`; default
        :data:`PLANNER_OPTIONS`.
    max_steps : control steps allowed per task.
    figures : also write ``<task name>.png`` per task.

    Returns
    -------
    dict
        The report (as written): ``problem``, ``seed``, ``exploration_steps``, ``groups``,
        ``modes``, ``tasks`` (``name``, ``target``, ``success``, ``final_error``,
        ``tolerance``, ``steps``, ``modes_visited``, and ``region``, ``replans``,
        ``contact_steps``, ``error``), ``kinematics`` (``rms``, ``max``) and ``timings``
        (``learn_s``, ``plan_ms``, ``execute_s``).
    """
    from . import learn, validate
    from .plan import Planner

    problem = problem if isinstance(problem, Problem) else load_problem(problem)
    out = Path(out_dir) / problem.name  # first: a folder it cannot make fails before learning
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    schema = learn(problem, seed=seed, runs=runs, n_jobs=n_jobs, progress=False)
    learn_s = time.perf_counter() - start
    kinematics = validate.kinematics(schema, problem)
    options = dict(PLANNER_OPTIONS if planner_options is None else planner_options)
    planner = Planner(schema, **options)

    tasks, plan_ms, execute_s = [], {}, {}
    for task in problem.tasks:
        world = _Watched(problem.make_world(seed=seed))
        entry, result = _run_task(planner, world, task, max_steps)
        tasks.append(entry)
        plan_ms[task.name] = None if result is None else result.plan_seconds * 1e3
        execute_s[task.name] = None if result is None else result.execute_seconds
        if figures and result is not None:
            _figure(world.world, task, result, out / f"{task.name}.png")

    report = {
        "problem": problem.name,
        "seed": int(seed),
        "runs": int(schema.info["runs"]),
        "exploration_steps": int(schema.exploration_steps),
        "groups": [list(map(int, g)) for g in schema.modes.groups],
        "modes": [list(map(int, m)) for m in schema.modes.modes],
        "observation_names": list(problem.make_world(seed=seed).observation_names),
        "planner": {k: v for k, v in options.items() if isinstance(v, int | float | str)},
        "tasks": tasks,
        "kinematics": {"rms": kinematics.forward_rms, "max": kinematics.forward_max},
        "timings": {"learn_s": learn_s, "plan_ms": plan_ms, "execute_s": execute_s},
    }
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
    return report


class _Watched:
    """A world that counts the steps in which the hand touches an object (for the report:
    the avoidance tasks must have none). The planner sees only step, theta and names."""

    def __init__(self, world):
        self.world = world
        self.contact_steps = 0

    @property
    def observation_names(self):
        return self.world.observation_names

    @property
    def theta(self):
        return self.world.theta

    def reset(self, **kwargs):
        self.contact_steps = 0
        return self.world.reset(**kwargs)

    def step(self, dtheta):
        y = self.world.step(dtheta)
        self.contact_steps += any("hand" in pair for pair in self.world.touching())
        return y


def _run_task(planner, world: _Watched, task, max_steps: int):
    names = world.observation_names
    entry = {"name": task.name, "target": dict(task.target), "success": False,
             "final_error": None, "tolerance": task.tolerance, "steps": 0,
             "modes_visited": [], "region": None, "replans": 0, "contact_steps": 0,
             "error": None}
    y = world.reset(theta=task.theta0)
    try:
        result = planner.execute(world, dict(task.target), theta0=task.theta0,
                                 tolerance=task.tolerance, max_steps=max_steps)
    except PssError as exc:
        index = [names.index(n) for n in task.target]
        entry["final_error"] = float(np.linalg.norm(y[index] - list(task.target.values())))
        entry["error"] = f"{type(exc).__name__}: {exc}"
        return entry, None
    entry.update(success=result.success, final_error=result.final_error, steps=result.steps,
                 modes_visited=list(result.modes), region=result.plan.region,
                 replans=result.replans, contact_steps=world.contact_steps)
    return entry, result


def _figure(world, task, result, path: Path) -> None:
    """The world at the end of the task with the paths of the hand and of every body."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .viz import plot_trajectory

    fig, ax = plt.subplots(figsize=(6, 4.5))
    plot_trajectory(world, result, ax=ax, title=f"{world.problem.name} {task.name}: "
                    f"{'success' if result.success else 'failed'}, "
                    f"error {result.final_error:.3f}, {result.steps} steps")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
