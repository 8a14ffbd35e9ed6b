"""Learned reachable regions against the positions another seed reached (issue 4).

For each case the schema is learned for seeds 0 … N−1 (``pss_opt.learn``, the problem
file's schedule, as :mod:`bench_boundaries` does). For every object, the held-out
positions of a test seed are the samples of its log in which the object is the tip of
the mode's chain (the test seed's own learned modes: what a chain took it to), matched
across seeds by the coordinates' names (ground truth: this benchmark may read the world,
the learner may not). Each training seed's regions (``ReachableRegions.contains``, the
minimum-volume ellipsoids of Eq. 3.40–3.43 and the raw regions of Eq. 3.35) are scored
on every other seed's positions: the issue's target is ≥ 0.90 inside. Printed per
training seed (mean over the other seeds), with the mean and the worst pair, and how
near each seed's log took the object to each task target (the planner raises
``UnreachableTargetError`` beyond its regions).

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_regions.py [seeds] [cases] \
        [n_jobs] [steps] [runs]

e.g. ``bench_regions.py 10 case3 2``; ``steps`` and ``runs`` as in
:mod:`bench_boundaries` (the training seeds learn from ``runs`` independent explorations,
default the problem file's, and are scored on one-run test seeds).

Measured (seeds 0–9, ellipsoids, mean over pairs and worst pair): one run, case 1 box 0.966
/ 0.713, ball 0.919 / 0.681; case 2 ball 0.849 / 0.562; case 3 tool 0.989 / 0.914, ball
0.777 / 0.141. Four runs: 0.989 / 0.866, 0.962 / 0.802; 0.980 / 0.829; 1.000 / 0.996, 0.970
/ 0.735 (case 3 ball before the curve nodes' reach rule and the rotating frame's logged free
samples, learn/boundary.py: one run 0.779 / 0.141, four runs 0.974 / 0.748). With contacts
kept on their nearest level alone (``curve_distance=None``, learn/reachable.py) one run gave
case 2 0.852 / 0.589 and case 3 ball 0.803 / 0.162, four runs case 3 ball 0.965 / 0.676;
before replays were capped at 0.9 (learn/explore.py): one run 0.988 / 0.914, 0.789 / 0.191,
four runs 0.999 / 0.990, 0.968 / 0.654. The misses are where the training seed's exploration
never took the object: its ellipsoids hold about what the convex hull of its own positions
holds.
"""

from __future__ import annotations

import numpy as np
from bench_boundaries import _arguments, _learn_seeds, _problem


def _group(schema, names, body: str) -> tuple[int, list[str]]:
    """(the learned group holding ``body``, its coordinate names in the group's order)."""
    group = next(g for g, idx in enumerate(schema.modes.groups)
                 if names[idx[0]].startswith(body + "."))
    return group, [names[i] for i in schema.modes.groups[group]]


def _tip_positions(schema, names, body: str) -> tuple[np.ndarray, list[str]]:
    """(positions, coordinate names) of ``body`` in the samples where it is its mode's
    chain's tip."""
    group, columns = _group(schema, names, body)
    tip = [m for m, chain in enumerate(schema.modes.modes) if len(chain) > 1
           and chain[-1] == group]
    rows = np.isin(schema.modes.mode_of, tip)
    return schema.log.y[rows][:, list(schema.modes.groups[group])], columns


def run(seeds: int = 5, cases: tuple[str, ...] = ("case1", "case2", "case3"),
        n_jobs: int = 1, steps: tuple[float, ...] = (1.0,), runs: int | None = None
        ) -> list[dict]:
    """One row per (case, object): region containment per training seed and method."""
    rows = []
    for case in cases:
        problem = _problem(case, steps)
        held, learned = ([schema for schema, _ in done]
                         for done in _learn_seeds(case, seeds, n_jobs, steps, runs))
        names = [problem.make_world(seed=s).observation_names for s in range(seeds)]
        for obj in problem.objects:
            tests = [_tip_positions(held[s], names[s], obj.name) for s in range(seeds)]
            inside = {m: np.full((seeds, seeds), np.nan) for m in ("ellipsoid", "raw")}
            for train in range(seeds):
                schema = learned[train]
                group, columns = _group(schema, names[train], obj.name)
                for test in range(seeds):
                    points, test_columns = tests[test]
                    if test == train or len(points) == 0:
                        continue
                    points = points[:, [test_columns.index(c) for c in columns]]
                    for method, table in inside.items():
                        table[train, test] = np.mean(
                            schema.reachable.contains(group, points, method=method))
            targets = []
            for task in problem.tasks:
                axes = [f"{obj.name}.{a}" for a in ("x", "y", "angle")
                        if f"{obj.name}.{a}" in task.target]
                if len(axes) != len(task.target):
                    continue
                goal = np.array([task.target[a] for a in axes])
                near = []
                for s in range(seeds):  # the test seeds' own logs, one run each
                    points, columns = tests[s]
                    got = points[:, [columns.index(a) for a in axes]]
                    near.append(float(np.linalg.norm(got - goal, axis=1).min())
                                if len(got) else np.inf)
                targets.append((task.name, np.array(near)))
            rows.append({"case": case, "object": obj.name,
                         "held_out": np.array([len(t[0]) for t in tests]),
                         **{f"{m}_per_train": np.nanmean(t, axis=1) for m, t in inside.items()},
                         **{f"{m}_mean": float(np.nanmean(t)) for m, t in inside.items()},
                         **{f"{m}_worst": float(np.nanmin(t)) for m, t in inside.items()},
                         "targets": targets})
    return rows


def main() -> None:
    for row in run(*_arguments()):
        print(f"{row['case']} {row['object']}  (held-out positions per seed "
              f"{row['held_out'].tolist()})")
        for method in ("ellipsoid", "raw"):
            print(f"  {method:9s} inside per training seed: "
                  f"{np.round(row[method + '_per_train'], 3)}; mean "
                  f"{row[method + '_mean']:.3f}, worst pair {row[method + '_worst']:.3f} "
                  f"(target ≥ 0.90)")
        for task, near in row["targets"]:
            print(f"  {task}: nearest logged position per seed {np.round(near, 3)} "
                  f"({np.sum(near <= 0.05)} of {len(near)} within 0.05)")


if __name__ == "__main__":
    main()
