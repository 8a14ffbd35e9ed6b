"""``pss.learn(n_jobs=)``: the schedule's runs explored side by side (DESIGN, Scale).

For each case, seed 0 is learned with the problem file's schedule (four runs) in one
process and with ``n_jobs`` processes (joblib), in this one process one after the other.
Prints both times, their ratio and whether the two logs are identical (they must be:
each run draws from its own streams). Exploration is the part that runs in parallel; the
fit that follows runs in the calling process either way.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_scale.py [cases] [n_jobs]

e.g. ``bench_scale.py case3 2`` (default: the three cases, 2 processes).

Measured (``case3 2``, two cores): 194.2 s in one process, 115.0 s with ``n_jobs=2``
(×1.69; exploration 148.6 s → 70.6 s), the same log.
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

import pss_opt as pss


def run(cases: tuple[str, ...] = ("case1", "case2", "case3"), n_jobs: int = 2) -> list[dict]:
    """One row per case: learning times with one process and with ``n_jobs``."""
    rows = []
    for case in cases:
        problem = pss.load_problem(case)
        times, schemas = {}, {}
        for jobs in (1, n_jobs):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                start = time.perf_counter()
                schemas[jobs] = pss.learn(problem, seed=0, n_jobs=jobs, progress=False)
                times[jobs] = time.perf_counter() - start
        one, many = schemas[1], schemas[n_jobs]
        rows.append({"case": case, "runs": int(one.info["runs"]), "n_jobs": n_jobs,
                     "one_s": times[1], "many_s": times[n_jobs],
                     "explore_one_s": float(one.info["explore_s"]),
                     "explore_many_s": float(many.info["explore_s"]),
                     "same_log": bool(np.array_equal(one.log.y, many.log.y)
                                      and np.array_equal(one.log.theta, many.log.theta))})
    return rows


def main() -> None:
    cases = tuple(sys.argv[1].split(",")) if len(sys.argv) > 1 else ("case1", "case2", "case3")
    n_jobs = int(sys.argv[2]) if len(sys.argv) > 2 else 2
    for row in run(cases, n_jobs):
        ratio = row["one_s"] / row["many_s"]
        print(f"{row['case']}: {row['runs']} runs, learn {row['one_s']:.1f} s in one process, "
              f"{row['many_s']:.1f} s with n_jobs={row['n_jobs']} (x{ratio:.2f}); "
              f"exploration {row['explore_one_s']:.1f} s -> {row['explore_many_s']:.1f} s; "
              f"same log: {row['same_log']}")


if __name__ == "__main__":
    main()
