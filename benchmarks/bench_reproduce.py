"""Task success of the reproduction over seeds (issue 5): every task of every case.

For each case and seed the schema is learned once and every task of the problem file is
run in closed loop (:func:`pss_opt.reproduce.reproduce`, figures off). Prints per task the
success rate, mean steps of the successes, median plan query (ms) and execute (s) times,
and per case the median learning time.

    OPENBLAS_NUM_THREADS=1 .venv/bin/python benchmarks/bench_reproduce.py [seeds] [cases] \
        [runs] [n_jobs]

e.g. ``bench_reproduce.py 5 case1,case2`` (default: seeds 0–9 of the three cases, issue 5);
``runs`` is the number of independent explorations each schema learns from (default the
problem file's ``schedule.runs``, 4; ``bench_reproduce.py 10 case3 1``: the paper's one).
``n_jobs`` seeds run side by side through joblib (default 1; −1: one per CPU; under
``joblib.parallel_config(backend="dask")`` on a Dask cluster); the times are then those of
processes sharing the cores.
"""

from __future__ import annotations

import sys
import tempfile
import warnings

import numpy as np
from joblib import Parallel, delayed

from pss_opt.reproduce import reproduce


def run(seeds: int = 10, cases: tuple[str, ...] = ("case1", "case2", "case3"),
        runs: int | None = None, n_jobs: int = 1) -> list[dict]:
    """One row per (case, task): success rate and times over ``seeds`` seeds."""
    rows = []
    with tempfile.TemporaryDirectory() as out:
        for case in cases:
            reports = Parallel(n_jobs=n_jobs)(
                delayed(_reproduce)(case, s, runs, f"{out}/{s}") for s in range(seeds))
            learn_s = float(np.median([r["timings"]["learn_s"] for r in reports]))
            for n, task in enumerate(reports[0]["tasks"]):
                done = [r["tasks"][n] for r in reports]
                ok = [t for t in done if t["success"]]
                plan = [r["timings"]["plan_ms"][task["name"]] for r in reports]
                execute = [r["timings"]["execute_s"][task["name"]] for r in reports]
                rows.append({
                    "case": case, "task": task["name"], "seeds": seeds,
                    "success": f"{len(ok)}/{seeds}",
                    "steps": float(np.mean([t["steps"] for t in ok])) if ok else float("nan"),
                    "plan_ms": _median(plan), "execute_s": _median(execute),
                    "learn_s": learn_s,
                    "failures": "; ".join(sorted({_why(t) for t in done if not t["success"]})),
                })
    return rows


def _reproduce(case: str, seed: int, runs: int | None, out: str) -> dict:
    with warnings.catch_warnings():  # here: a joblib worker does not inherit the filter
        warnings.simplefilter("ignore")
        return reproduce(case, seed=seed, runs=runs, out_dir=out, figures=False)


def _median(values) -> float:
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else float("nan")


def _why(task: dict) -> str:
    if task["error"]:
        return task["error"].split(":")[0]
    return f"not reached ({task['region']})"


def main() -> None:
    seeds = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    cases = tuple(sys.argv[2].split(",")) if len(sys.argv) > 2 else ("case1", "case2", "case3")
    rows = run(seeds, cases, int(sys.argv[3]) if len(sys.argv) > 3 else None,
               int(sys.argv[4]) if len(sys.argv) > 4 else 1)
    head = ("case", "task", "success", "steps", "plan_ms", "execute_s", "learn_s", "failures")
    print(" | ".join(f"{h:>18}" if h != "failures" else h for h in head))
    for row in rows:
        cells = [f"{row[h]:>18.3g}" if isinstance(row[h], float) else f"{row[h]!s:>18}"
                 for h in head[:-1]]
        print(" | ".join(cells + [row["failures"]]))


if __name__ == "__main__":
    main()
