"""Learned mode boundaries against another seed's contacts and the true geometry (issue 4).

For each case the schema is learned for seeds 0 … N−1 (``pss_opt.learn``, the problem
file's schedule). Every boundary F_ij is matched across seeds by the names of its
coordinates (ground truth: this benchmark may read the world, the learner may not) and
scored in two ways:

- **held-out accuracy**: F_ij of the training seed on every other seed's B_ij (the free
  samples must give F > 0, the in-contact ones F < 0), the issue's ≥ 0.95 target. Printed
  per training seed (mean over the other seeds), with the mean and the worst pair; once on
  the boundary's own B_ij (onsets and breaks, :func:`pss_opt.learn.fit_boundaries`) and
  once on the onsets alone (the paper's B_ij, Eq. 3.8: just before and just after each
  contact starts).
- **curve nodes**: the signed distance between the cause body placed at each node of
  z_ij(s) and the effect body at the curve's level, from the world's pymunk shapes; the
  issue's target is |d| ≤ 0.02 at every node. Printed as the largest and the median
  |d| per seed.
- **reference**: the geometry's own classifier, contact iff the true distance ≤ δ (δ in
  [0, 5 mm] chosen on these same onsets, best over all seeds), on each seed's onsets:
  how well a rule that knows the bodies exactly does (after samples off the body, after
  a one-step contact it slid on from, cap it); a reference for F, not a bound (an F that
  is no threshold on the distance could differ either way). Measured (seeds 0–4):
  case 1 box → ball 1.000 each, hand → box 0.981–1.000; case 2 0.968–0.982; case 3
  hand → L 0.996–1.000, L → ball 0.978–0.996.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_boundaries.py [seeds] [cases] \
        [n_jobs] [steps] [runs]

e.g. ``bench_boundaries.py 5 case3 2`` (default: seeds 0–4 of the three cases, one
process). The seeds learn side by side through joblib (``n_jobs`` −1: one per CPU), so
under ``joblib.parallel_config(backend="dask")`` a Dask cluster runs them.
``steps`` multiplies the schedule's stages' steps, one factor for all or one per stage
(``bench_boundaries.py 5 case1 2 4,1,1 1``: one run with four times the babbling): how
the figures depend on how much the exploration saw. ``runs`` is the number of independent
explorations each training seed learns from (``pss.learn(runs=)``; default the problem
file's ``schedule.runs``, 4; ``bench_boundaries.py 5 case3 2 1 1``: the paper's one run);
the training seeds are scored on the B_ij of the other seeds learned from one run; nodes
are the training schemas'.
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import replace

import numpy as np
from joblib import Parallel, delayed

import pss_opt as pss
from pss_opt.world.geometry import Body, distance


def _problem(case: str, steps: tuple[float, ...] = (1.0,)):
    """The problem file with its stages' steps multiplied by ``steps`` (one factor or one
    per stage)."""
    problem = pss.load_problem(case)
    factors = steps * len(problem.schedule) if len(steps) == 1 else steps
    if len(factors) != len(problem.schedule):
        raise SystemExit(f"{case} has {len(problem.schedule)} stages: give 1 or "
                         f"{len(problem.schedule)} step factors, not {len(steps)}")
    if any(round(stage.steps * f) < 1 for stage, f in zip(problem.schedule, factors)):
        raise SystemExit(f"step factors {steps} leave a stage of {case} without steps: give "
                         f"factors > 0 large enough for one step")
    return replace(problem, schedule=tuple(
        replace(stage, steps=round(stage.steps * f)) for stage, f in zip(problem.schedule,
                                                                           factors)))


def _learn(job: tuple[str, int, tuple[float, ...], int]):
    case, seed, steps, runs = job
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        start = time.perf_counter()
        schema = pss.learn(_problem(case, steps), seed=seed, runs=runs, progress=False)
    return schema, time.perf_counter() - start


def _learn_seeds(case: str, seeds: int, n_jobs: int, steps: tuple[float, ...],
                 runs: int | None) -> tuple[list, list]:
    """((schema, learn time) of seeds 0 … seeds−1 from one run each: the held-out data,
    the same from ``runs`` runs each (None: the problem file's): the schemas scored)."""
    runs = pss.load_problem(case).runs if runs is None else runs
    jobs = [(case, s, steps, r) for r in sorted({runs, 1}) for s in range(seeds)]
    done = Parallel(n_jobs=n_jobs)(delayed(_learn)(job) for job in jobs)
    return done[:seeds], done[-seeds:]


def _arguments() -> tuple[int, tuple[str, ...], int, tuple[float, ...], int | None]:
    """(seeds, cases, n_jobs, steps, runs) from the command line (the module notes)."""
    argv = sys.argv[1:]
    return (int(argv[0]) if len(argv) > 0 else 5,
            tuple(argv[1].split(",")) if len(argv) > 1 else ("case1", "case2", "case3"),
            int(argv[2]) if len(argv) > 2 else 1,
            tuple(map(float, argv[3].split(","))) if len(argv) > 3 else (1.0,),
            int(argv[4]) if len(argv) > 4 else None)


def _named(schema, names: tuple[str, ...]) -> dict[tuple[str, ...], tuple]:
    """{sorted coordinate names: (boundary, its coordinate names)}."""
    out = {}
    for b in schema.boundaries:
        coords = tuple(names[i] for i in b.x_idx)
        out[tuple(sorted(coords))] = (b, coords)
    return out


class _Geometry:
    """The true bodies of a problem, posed from named coordinates."""

    def __init__(self, problem):
        import pymunk

        space = pymunk.Space()
        self.bodies = {"hand": Body("hand", problem.hand_shape, space)}
        self.start = {"hand": np.zeros(3)}
        for obj in problem.objects:
            self.bodies[obj.name] = Body(obj.name, obj.shape, space)
            self.start[obj.name] = np.asarray(obj.start, float)

    def pose(self, body: str, coords: dict[str, float]) -> None:
        pose = self.start[body].copy()
        for axis, k in (("x", 0), ("y", 1), ("angle", 2)):
            if f"{body}.{axis}" in coords:
                pose[k] = coords[f"{body}.{axis}"]
        self.bodies[body].set_pose(pose)

    def node_distances(self, b, coords: tuple[str, ...]) -> np.ndarray:
        """Signed distances of every curve node of boundary ``b`` (all levels)."""
        dk = len(b.cause_idx)
        rows = [np.r_[node, curve.fixed] for curve in b.curves
                for node in np.atleast_2d(curve.nodes)]
        return self.distances(coords, np.reshape(rows, (-1, len(coords))), dk)

    def distances(self, coords: tuple[str, ...], X: np.ndarray, dk: int) -> np.ndarray:
        """Signed cause-effect distances for rows X = [y^(k); y^(ℓ)] named ``coords``."""
        cause, effect = coords[0].split(".")[0], coords[dk].split(".")[0]
        out = []
        for x in X:
            named = dict(zip(coords, x, strict=True))
            self.pose(cause, named)
            self.pose(effect, named)
            out.append(distance(self.bodies[cause], self.bodies[effect]))
        return np.array(out)

    def oracle(self, onsets: list[tuple[tuple[str, ...], int, np.ndarray, np.ndarray]]
               ) -> tuple[float, np.ndarray]:
        """(δ, accuracy per seed) of the classifier that knows the bodies and calls contact
        iff their distance is ≤ δ, δ in [0, 5 mm] best over all the seeds' onsets (each
        seed's (coordinate names, dim y^(k), before, after)); see the module notes."""
        d = [(self.distances(coords, before, dk), self.distances(coords, after, dk))
             for coords, dk, before, after in onsets]
        deltas = np.linspace(0.0, 0.005, 51)
        scores = np.array([[np.r_[b > delta, a <= delta].mean() for b, a in d]
                           for delta in deltas])
        best = int(np.argmax(scores.mean(axis=1)))
        return float(deltas[best]), scores[best]


def _onsets(schema, b) -> tuple[np.ndarray, np.ndarray]:
    """B_ij of the onsets i -> j alone: x just before and just after each contact starts."""
    modes, y = schema.modes, schema.log.y
    t = np.array([tr.t for tr in modes.transitions
                  if (tr.source, tr.target) == (b.source, b.target)], dtype=int)
    x = list(b.x_idx)
    return y[t - 1][:, x], y[t][:, x]


def _accuracy(b, coords, before, after, other_coords) -> float:
    order = [other_coords.index(c) for c in coords]
    return float(np.concatenate([b.value(before[:, order]) > 0,
                                 b.value(after[:, order]) < 0]).mean())


def run(seeds: int = 5, cases: tuple[str, ...] = ("case1", "case2", "case3"),
        n_jobs: int = 1, steps: tuple[float, ...] = (1.0,), runs: int | None = None
        ) -> list[dict]:
    """One row per (case, boundary): held-out accuracies and node distances per seed (a
    boundary some seed did not learn: a row naming those seeds); ``steps`` and ``runs``
    as in the module notes."""
    rows = []
    for case in cases:
        problem = _problem(case, steps)
        held, learned = _learn_seeds(case, seeds, n_jobs, steps, runs)
        names = [problem.make_world(seed=s).observation_names for s in range(seeds)]
        named = [_named(schema, names[s]) for s, (schema, _) in enumerate(learned)]
        tests = [_named(schema, names[s]) for s, (schema, _) in enumerate(held)]
        geometry = _Geometry(problem)
        both = [n.keys() & t.keys() for n, t in zip(named, tests, strict=True)]
        for key in sorted(set.union(*(set(n) for n in named + tests))
                          - set.intersection(*both)):
            rows.append({"case": case, "boundary": " + ".join(key),
                         "missing_on": [s for s, n in enumerate(both) if key not in n]})
        for key in sorted(set.intersection(*both)):
            accuracy = np.full((seeds, seeds), np.nan)
            onset = np.full((seeds, seeds), np.nan)
            nodes = []
            onsets = [_onsets(held[s][0], tests[s][key][0]) for s in range(seeds)]
            for train in range(seeds):
                b, coords = named[train][key]
                for test in range(seeds):
                    if test != train:
                        other, other_coords = tests[test][key]
                        accuracy[train, test] = _accuracy(b, coords, other.before, other.after,
                                                          other_coords)
                        onset[train, test] = _accuracy(b, coords, *onsets[test],
                                                       other_coords)
                d = np.abs(geometry.node_distances(b, coords))
                nodes.append((float(d.max()), float(np.median(d))) if len(d) else (np.nan,) * 2)
            b, coords = named[0][key]
            dk = len(b.cause_idx)
            delta, oracle = geometry.oracle(
                [(tests[s][key][1], len(tests[s][key][0].cause_idx), *onsets[s])
                 for s in range(seeds)])
            rows.append({
                "case": case,
                "boundary": f"{coords[0].split('.')[0]} -> {coords[dk].split('.')[0]}",
                "per_train": np.nanmean(accuracy, axis=1),
                "mean": float(np.nanmean(accuracy)), "worst": float(np.nanmin(accuracy)),
                "onset_per_train": np.nanmean(onset, axis=1),
                "onset_mean": float(np.nanmean(onset)), "onset_worst": float(np.nanmin(onset)),
                "node_max": np.array([n[0] for n in nodes]),
                "node_median": np.array([n[1] for n in nodes]),
                "oracle_delta": delta, "oracle": oracle,
                "learn_s": float(np.median([t for _, t in learned])),
                "steps": int(learned[0][0].info["exploration_steps"]),
            })
    return rows


def main() -> None:
    for row in run(*_arguments()):
        if "missing_on" in row:
            print(f"{row['case']} boundary in {row['boundary']}: not learned on seeds "
                  f"{row['missing_on']}, not scored")
            continue
        print(f"{row['case']} {row['boundary']}  (exploration {row['steps']} steps, "
              f"learn median {row['learn_s']:.1f} s)")
        print(f"  held-out accuracy per training seed: {np.round(row['per_train'], 3)}; "
              f"mean {row['mean']:.3f}, worst pair {row['worst']:.3f} (target ≥ 0.95)")
        print(f"  onsets only: {np.round(row['onset_per_train'], 3)}; mean "
              f"{row['onset_mean']:.3f}, worst pair {row['onset_worst']:.3f}")
        print(f"  curve nodes |d| max per seed: {np.round(row['node_max'], 4)}; median "
              f"{np.round(row['node_median'], 4)} (target ≤ 0.02)")
        print(f"  the geometry's own classifier (contact iff d ≤ "
              f"{row['oracle_delta'] * 1e3:.1f} mm) on each seed's onsets: "
              f"{np.round(row['oracle'], 3)} (a reference, see the module notes)")


if __name__ == "__main__":
    main()
