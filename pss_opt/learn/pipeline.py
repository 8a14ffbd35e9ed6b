"""``learn``: run the exploration schedule, then fit every part of the body schema."""

from __future__ import annotations

import functools
import sys
import time
import warnings

import numpy as np

from ..errors import InvalidInputError
from .explore import Recorder, babble, explore, kinematics_map, schedule_samples
from .log import ExplorationLog
from .modes import find_modes
from .motion_map import MotionMap
from .schema import BodySchema, GroupMap

__all__ = ["learn", "explore_run", "fit_schema"]


def learn(problem, *, seed: int = 0, runs: int | None = None, n_jobs: int = 1,
          progress: bool = True) -> BodySchema:
    """Explore ``problem``'s world with its schedule and learn a :class:`BodySchema`.

    Parameters
    ----------
    problem : a loaded problem (``pss_opt.load_problem``); only its ``schedule``, its
        ``runs`` and ``make_world`` are used.
    seed : seeds the world (observation permutation, start poses, noise) and exploration.
    runs : independent explorations of the one world, each the whole schedule from its
        first stage and aiming only from its own samples; the schema is fitted on all of
        them. Run r > 0 draws the world's start poses and noise from the streams
        (seed, r) and explores with the stream [seed, 7, r] (run 0: the world's own seed
        and [seed, 7]), so the runs are independent of each other and of ``n_jobs``.
        Default: the problem file's ``schedule.runs`` (4 for the paper's three settings;
        1 is the paper's own step count). What one run touches depends on its own
        babbling, whose contacts its later stages replay, so several runs see more of
        every body than one run with a schedule as many times as long. Measured on case
        3, each seed's boundaries on the other seeds' one-run B_ij (seeds 0-9): hand ->
        tool 0.913 with one run, 0.954 with 4 runs; tool -> ball 0.920, 0.950; ball
        regions 0.777, 0.970 of the other seeds' ball positions; both tasks reached on
        12 and 18 of the 20 seed-tasks.
    n_jobs : processes exploring the runs at once (joblib; -1: one per CPU), each with
        one BLAS thread. The schema does not depend on it.
    progress : show a progress bar over exploration steps (only on a terminal; with
        ``n_jobs`` > 1 it advances as each run finishes).
    """
    runs = problem.runs if runs is None else runs
    if isinstance(runs, bool) or not isinstance(runs, int | np.integer) or runs < 1:
        raise InvalidInputError(f"runs must be an integer >= 1 (independent explorations "
                                f"of the schedule), got {runs!r}")
    if isinstance(n_jobs, bool) or not isinstance(n_jobs, int | np.integer) or n_jobs == 0:
        raise InvalidInputError(f"n_jobs must be a non-zero integer (processes exploring "
                                f"runs at once; -1: one per CPU), got {n_jobs!r}")
    start = time.perf_counter()
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm.auto import tqdm

        bar = tqdm(total=runs * schedule_samples(problem.schedule), desc="exploring",
                   unit="sample", leave=False)
    try:
        if n_jobs == 1 or runs == 1:
            logs = [explore_run(problem, seed=seed, run=run, bar=bar) for run in range(runs)]
        else:
            from joblib import Parallel, delayed

            logs = []
            for log in Parallel(n_jobs=int(n_jobs), return_as="generator")(
                    delayed(explore_run)(problem, seed=seed, run=run) for run in range(runs)):
                logs.append(log)
                if bar is not None:
                    bar.update(len(log))
    finally:
        if bar is not None:
            bar.close()
    explored = time.perf_counter()
    schema = fit_schema(functools.reduce(ExplorationLog.concat, logs), seed=seed)
    info = dict(schema.info, runs=runs, explore_s=explored - start,
                fit_s=time.perf_counter() - explored)
    return BodySchema(**{**schema.__dict__, "info": info})


def explore_run(problem, *, seed: int = 0, run: int = 0, bar=None) -> ExplorationLog:
    """Run ``problem``'s schedule once on its world: run ``run`` of :func:`learn`'s
    ``seed`` (the streams there), advancing a progress ``bar`` per sample if given.

    BLAS has one thread meanwhile (the steps' small fits gain nothing from more), so runs
    explored side by side do not oversubscribe the cores and any ``n_jobs`` gives the
    same log."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        return _explore(problem, seed, run, bar)


def _explore(problem, seed: int, run: int, bar) -> ExplorationLog:
    world = problem.make_world(seed=seed)
    if run:
        world.reset(seed=(int(seed), int(run)))
    lower, upper = np.asarray(world.arm.lower), np.asarray(world.arm.upper)
    rng = np.random.default_rng([seed, 7] if run == 0 else [seed, 7, run])
    rec = Recorder(world, bar=bar)
    for index, stage in enumerate(problem.schedule):
        if stage.kind == "babble":
            babble(rec, steps=stage.steps, reset_interval=stage.reset_interval, stage=index,
                   rng=rng, lower=lower, upper=upper, max_step=world.max_step)
        else:
            explore(rec, steps=stage.steps, reset_interval=stage.reset_interval,
                    depth=stage.depth, stage=index, rng=rng, lower=lower, upper=upper,
                    max_step=world.max_step)
    return rec.log()


def fit_schema(log: ExplorationLog, *, seed: int = 0) -> BodySchema:
    """Fit groups, modes, motion maps, boundaries and reachable regions to a log."""
    modes = find_modes(log.y, log.starts)
    hand = list(modes.groups[0])
    kinematics = kinematics_map(log, hand)
    maps = []
    pairs = sorted({(c[n], c[n + 1]) for c in modes.modes for n in range(len(c) - 1)})
    for cause, effect in pairs:
        mask = modes.in_contact(cause, effect)
        if np.count_nonzero(mask) <= len(modes.groups[cause]) + 1:
            warnings.warn(f"too few samples of group {cause} driving group {effect} "
                          f"({np.count_nonzero(mask)}) for a motion map", RuntimeWarning,
                          stacklevel=2)
            continue
        maps.append(GroupMap(cause, effect, MotionMap().fit(
            log.y[mask][:, list(modes.groups[cause])], log.y[mask][:, list(modes.groups[effect])])))
    boundaries, reachable = _boundaries_and_regions(log, modes, kinematics)
    return BodySchema(observation_dim=log.y.shape[1], n_joints=log.theta.shape[1], seed=seed,
                      log=log, modes=modes, kinematics=kinematics, motion_maps=tuple(maps),
                      boundaries=boundaries, reachable=reachable,
                      info={"exploration_steps": log.steps})


def _boundaries_and_regions(log, modes, kinematics):
    try:
        from .boundary import fit_boundaries
    except ImportError:  # pragma: no cover - the module lands with issue 4
        return (), None
    boundaries = fit_boundaries(log, modes, kinematics=kinematics)
    try:
        from .reachable import fit_reachable
    except ImportError:  # pragma: no cover
        return boundaries, None
    return boundaries, fit_reachable(log, modes, boundaries)
