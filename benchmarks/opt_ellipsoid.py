"""Minimum-volume enclosing ellipse (Eq. 3.40): every solver on pushed-object-like clouds.

Instances: n ∈ {50, 500, 5000} points in 2-D, half a uniform blob, half a shifted Gaussian.
Each row: median wall time of the whole ``min_volume_ellipsoid`` call, the volume, its
relative excess over the best volume of the instance and the time ratio to Todd–Yildirim.
Variants with the convex-hull reduction or the polish switched off show what they buy.

Run ``python benchmarks/opt_ellipsoid.py``.
"""

from __future__ import annotations

import time

import numpy as np

from pss_opt.errors import SolverError
from pss_opt.opt import available_solvers
from pss_opt.opt.ellipsoid import min_volume_ellipsoid

SIZES = (50, 500, 5000)
BASELINE = "todd-yildirim"


def pushed_cloud(n: int, seed: int = 0) -> np.ndarray:
    """Final object positions after pushes: a uniform blob plus a Gaussian, in metres."""
    rng = np.random.default_rng(seed)
    half = n // 2
    blob = rng.uniform([0.4, -0.2], [0.9, 0.3], size=(half, 2))
    gauss = rng.multivariate_normal([0.8, 0.1], [[0.02, 0.008], [0.008, 0.006]], size=n - half)
    return np.vstack([blob, gauss])


def _variants() -> list[tuple[str, dict]]:
    solvers = available_solvers("ellipsoid")
    variants = [(name, {}) for name in solvers]
    if "clarabel" in solvers:
        variants.append(("clarabel", {"polish": False}))
        variants.append(("clarabel", {"hull": False}))
    variants.append((BASELINE, {"hull": False}))
    return variants


def _label(solver: str, options: dict) -> str:
    return solver + "".join(f" {k}={v}" for k, v in options.items())


def run(repeats: int = 21) -> list[dict]:
    """One row per (instance, solver variant); medians over ``repeats`` calls."""
    rows = []
    for n in SIZES:
        points = pushed_cloud(n)
        results = {}
        for solver, options in _variants():
            label = _label(solver, options)
            if solver == "nelder-mead":
                reps = max(3, repeats // 5)  # ~100x slower; a few calls give a stable median
            else:
                reps = repeats
            try:
                min_volume_ellipsoid(points, solver=solver, **options)  # warm imports
                times = []
                for _ in range(reps):
                    start = time.perf_counter()
                    fit = min_volume_ellipsoid(points, solver=solver, **options)
                    times.append(time.perf_counter() - start)
                results[label] = (float(np.median(times)) * 1e3, fit.volume,
                                  fit.info.status.name.lower(), "")
            except SolverError as exc:
                results[label] = (float("nan"), float("nan"), exc.status.name.lower(), str(exc))
        best = np.nanmin([r[1] for r in results.values()])
        base_ms = results[BASELINE][0]
        for label, (ms, volume, status, error) in results.items():
            note = error or (f"volume +{volume / best - 1:.1e} rel. to best; "
                             f"{ms / base_ms:.2f}x {BASELINE}")
            rows.append({"problem": "ellipsoid", "instance": f"n={n}, 2-D", "solver": label,
                         "median_ms": ms, "objective": volume, "status": status, "note": note})
    return rows


if __name__ == "__main__":
    from _table import print_table

    print_table(run())
