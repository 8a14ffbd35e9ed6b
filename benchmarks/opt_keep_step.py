"""Mode-keeping step (Algorithm 1, Eq. 3.44): time per call as in a control loop.

For n ∈ {2, 3, 4} step variables and 1–3 boundary rows, a fixed sequence of random
instances is solved call after call (new values, gradients and desired step each time,
same shape, so the cached solvers are updated rather than rebuilt). Every desired step
is infeasible, so every call reaches the solver; the feasible-desired shortcut is timed
in a row of its own. The first call (which builds the cached solver) is not timed.

Run ``python benchmarks/opt_keep_step.py``.
"""

from __future__ import annotations

import time

import numpy as np

from pss_opt.errors import SolverError
from pss_opt.opt import available_solvers
from pss_opt.opt.keep_step import BoundaryRows, keep_step

SHAPES = [(n, r) for n in (2, 3, 4) for r in (1, 2, 3)]
MAX_STEP = 0.05


def make_instances(n: int, r: int, count: int, seed: int = 0) -> list:
    """``(desired, rows)`` pairs where Δ = 0 keeps every row but the desired step does not."""
    rng = np.random.default_rng(seed)
    instances = []
    while len(instances) < count:
        rows = BoundaryRows(rng.uniform(0.03, 0.1, r), rng.normal(size=(r, n)), 0.02)
        desired = rng.normal(size=n) * MAX_STEP
        if (np.abs(desired) > MAX_STEP).any() or (rows.slack(desired) < 0).any():
            instances.append((desired, rows))
    return instances


def _time(solver: str, instances: list) -> tuple[float, list, int]:
    keep_step(*instances[0], max_step=MAX_STEP, solver=solver, **_options(solver))  # build
    times, deltas, failures = [], [], 0
    for k, (desired, rows) in enumerate(instances):
        start = time.perf_counter()
        try:
            step = keep_step(desired, rows, max_step=MAX_STEP, solver=solver,
                             **_options(solver, k))
        except SolverError:
            failures += 1
            step = None
        times.append(time.perf_counter() - start)
        deltas.append(None if step is None else step)
    return float(np.median(times)) * 1e3, deltas, failures


def _options(solver: str, k: int = 0) -> dict:
    return {"seed": k} if solver == "sampling" else {}


def run(repeats: int = 2000) -> list[dict]:
    """One row per (shape, solver): median ms per call, mean ½‖Δ − d‖², ratio to OSQP.

    CVXPY (about a millisecond per call) gets ``repeats // 10`` calls.
    """
    solvers = available_solvers("keep_step")
    table = []
    for n, r in SHAPES:
        instances = make_instances(n, r, repeats, seed=10 * n + r)
        results = {s: _time(s, instances[:max(repeats // 10, 20)] if s == "cvxpy"
                            else instances) for s in solvers}
        base_ms, base_steps, _ = results["osqp"]
        for solver, (median_ms, steps, failures) in results.items():
            solved = [(k, s) for k, s in enumerate(steps) if s is not None]
            objective = float(np.mean([s.info.objective for _, s in solved]))
            reference = [base_steps[k] for k, _ in solved]
            if solver == "sampling":
                nearest = np.mean([b.info.objective for b in reference if b is not None])
                note = f"feasible, not nearest: objective ×{objective / nearest:.2f}"
            else:
                diff = max(float(np.abs(s.delta - b.delta).max())
                           for (_, s), b in zip(solved, reference, strict=True))
                note = f"max |Δ − Δ_osqp| {diff:.1e}"
                if len(steps) < len(instances):
                    note += f" (first {len(steps)} calls)"
            table.append({
                "problem": "keep_step", "instance": f"n={n}, rows={r}", "solver": solver,
                "median_ms": median_ms, "objective": objective,
                "status": "optimal" if not failures else f"{failures} failed",
                "note": f"{median_ms * 1e3:.0f} µs, ×{median_ms / base_ms:.2f} OSQP; {note}",
            })
    # The common case away from boundaries: the desired step is feasible, no solver runs.
    rows = BoundaryRows([1.0, 1.0], [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], 0.02)
    desired = np.array([0.01, -0.02, 0.03])
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        keep_step(desired, rows, max_step=MAX_STEP)
        times.append(time.perf_counter() - start)
    median_ms = float(np.median(times)) * 1e3
    table.append({"problem": "keep_step", "instance": "n=3, rows=2, desired feasible",
                  "solver": "clarabel", "median_ms": median_ms, "objective": 0.0,
                  "status": "optimal", "note": f"{median_ms * 1e3:.0f} µs, no solve needed"})
    return table


if __name__ == "__main__":
    from _table import print_table

    print_table(run(), unit="µs")
