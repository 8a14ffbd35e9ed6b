"""Benchmark of the SVM dual (Eq. 3.9–3.12): every solver on boundary-like 3-D data.

Samples lie within 0.3 of the unit sphere, labelled +1 inside (like the samples just before
and after a contact); σ_s = 0.5. Times are medians in one process with BLAS limited to one
thread: libsvm is single-threaded, and on this 2-core machine two OpenBLAS threads make a
300 × 300 Cholesky factorisation take ~0.5 s instead of ~1 ms.
``note`` gives the ratio to libsvm, the sign agreement with libsvm on the data and on
points near it, and the largest difference in F to the full-problem Clarabel solution.

Run ``python benchmarks/opt_svm.py``.
"""

from __future__ import annotations

import time

import numpy as np

from pss_opt.opt import available_solvers
from pss_opt.opt.svm import fit_svm

SIGMA = 0.5  # σ_s, Eq. 3.9
NUS = (10.0, 100.0)  # ν, Eq. 3.12
SIZES = (250, 1000)
TIME_BUDGET = 3.0  # seconds of repeats per row at most (the LSVM iteration is slow)


def sphere_shell(m: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(m, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    r = 1 + rng.uniform(-0.3, 0.3, m)
    return directions * r[:, None], np.where(r < 1, 1.0, -1.0)


def _variants() -> list[tuple[str, dict]]:
    rows = [(name, {}) for name in available_solvers("svm")]
    rows.insert(1, ("clarabel", {"polish": False}))
    rows.insert(2, ("clarabel", {"working_set": False}))  # the naive full dense dual
    return rows


def _median_ms(X, y, nu, solver, options, repeats):
    times, svm = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        svm = fit_svm(X, y, sigma=SIGMA, nu=nu, solver=solver, **options)
        times.append(time.perf_counter() - start)
        if sum(times) > TIME_BUDGET:
            break
    return 1e3 * float(np.median(times)), svm


def run(repeats: int = 7) -> list[dict]:
    """One row per (instance, solver variant)."""
    import scipy.linalg  # noqa: F401  (load every BLAS before limiting its threads)
    import sklearn.svm  # noqa: F401
    from threadpoolctl import threadpool_limits

    rows = []
    with threadpool_limits(limits=1):
        for m in SIZES:
            X, y = sphere_shell(m)
            probe = X + np.random.default_rng(1).normal(scale=0.1, size=X.shape)
            for nu in NUS:
                instance = f"sphere shell m={m} d=3 nu={nu:g}"
                base_ms, libsvm = _median_ms(X, y, nu, "sklearn", {}, repeats)
                reference = fit_svm(X, y, sigma=SIGMA, nu=nu, working_set=False)
                for solver, options in _variants():
                    ms, svm = (base_ms, libsvm) if solver == "sklearn" and not options else \
                        _median_ms(X, y, nu, solver, options, repeats)
                    label = solver + "".join(f" {k}={v}" for k, v in options.items())
                    agree_data = np.mean(svm.predict(X) == libsvm.predict(X))
                    agree_near = np.mean(svm.predict(probe) == libsvm.predict(probe))
                    diff = np.abs(svm.decision_function(probe)
                                  - reference.decision_function(probe)).max()
                    rows.append({
                        "problem": "svm", "instance": instance, "solver": label,
                        "median_ms": ms, "objective": svm.info_.objective,
                        "status": svm.info_.status.name,
                        "note": (f"{ms / base_ms:.1f}x libsvm; sign agree {agree_data:.4f} data"
                                 f" / {agree_near:.4f} near; |dF| {diff:.1e}; "
                                 f"n_sv {len(svm.dual_coef_)}; {svm.info_.raw_status}"),
                    })
    return rows


if __name__ == "__main__":
    from _table import print_table

    print_table(run())
