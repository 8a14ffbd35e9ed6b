"""Benchmark of the SVM dual (Eq. 3.9–3.12): every solver on boundary-like 3-D data.

Samples lie within 0.3 of the unit sphere, labelled +1 inside (like the samples just before
and after a contact); σ_s = 0.5. Times are medians in one process with BLAS limited to one
thread: libsvm is single-threaded, and on this 2-core machine two OpenBLAS threads make a
300 × 300 Cholesky factorisation take ~0.5 s instead of ~1 ms.
``note`` gives the ratio to libsvm, the sign agreement with libsvm on the data and on
points near it, and the largest difference in F to the full-problem Clarabel solution.
These rows solve each solver's default formulation: the paper's LSVM dual (Eq. 3.11–3.12)
for the explicit solvers, libsvm's C-SVC dual for ``sklearn``, so their F differ by design.

The ``c-svc`` rows (m = 1000, the same instances) make it the same problem: the explicit
solvers solve libsvm's C-SVC dual (``formulation="c-svc"``, C = ν), compared with libsvm at
its default tolerance 1e-3 and at 1e-6. Their ``note``: the time ratio to both, the share of
equal signs of F with both on the m training samples and on 20,000 test points drawn
uniformly within σ_s of the data, the largest |ΔF| to libsvm (tol 1e-6) on the test
points, the largest |ΔF| to the full (no working set) Clarabel C-SVC solution, and the
smallest |F| on the test points (how close to the boundary the sign test reaches).

Run ``OPENBLAS_NUM_THREADS=1 python benchmarks/opt_svm.py``.
"""

from __future__ import annotations

import time

import numpy as np

from pss_opt.opt import available_solvers
from pss_opt.opt.svm import fit_svm

SIGMA = 0.5  # σ_s, Eq. 3.9
NUS = (10.0, 100.0)  # ν, Eq. 3.12
SIZES = (250, 1000)
CSVC_SIZES = (1000,)  # m of the same-problem (C-SVC) rows
LIBSVM_TOLS = (1e-3, 1e-6)  # libsvm's default stopping tolerance, and a tight one
N_TEST = 20_000  # test points within σ_s of the data
TIME_BUDGET = 3.0  # seconds of repeats per row at most (the LSVM iteration is slow)


def sphere_shell(m: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(m, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    r = 1 + rng.uniform(-0.3, 0.3, m)
    return directions * r[:, None], np.where(r < 1, 1.0, -1.0)


def near_data(X: np.ndarray, n: int, radius: float, seed: int = 2) -> np.ndarray:
    """``n`` points uniform over the set within ``radius`` of some row of X (rejection)."""
    from scipy.spatial import cKDTree

    rng, tree, out = np.random.default_rng(seed), cKDTree(X), []
    lo, hi = X.min(axis=0) - radius, X.max(axis=0) + radius
    while sum(len(p) for p in out) < n:
        p = rng.uniform(lo, hi, size=(4 * n, X.shape[1]))
        out.append(p[tree.query(p)[0] <= radius])
    return np.concatenate(out)[:n]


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
        for m in CSVC_SIZES:
            for nu in NUS:
                rows += _csvc_rows(m, nu, repeats)
    return rows


def _csvc_rows(m: int, nu: float, repeats: int) -> list[dict]:
    """The same problem, libsvm's C-SVC dual, solved explicitly and by libsvm."""
    X, y = sphere_shell(m)
    test = near_data(X, N_TEST, SIGMA)
    instance = f"sphere shell m={m} d=3 nu={nu:g} c-svc"
    libsvm = {tol: _median_ms(X, y, nu, "sklearn", {"tol": tol}, repeats) for tol in LIBSVM_TOLS}
    exact = fit_svm(X, y, sigma=SIGMA, nu=nu, formulation="c-svc", working_set=False)
    F_exact = exact.decision_function(test)
    near = np.abs(F_exact).min()  # how close the test points come to the boundary
    signs = {tol: (np.sign(svm.decision_function(X)), np.sign(svm.decision_function(test)),
                   svm.decision_function(test)) for tol, (_, svm) in libsvm.items()}
    variants = [(f"sklearn tol={tol:g}", libsvm[tol]) for tol in LIBSVM_TOLS]
    variants += [(label, _median_ms(X, y, nu, solver, {"formulation": "c-svc", **options},
                                    repeats))
                 for label, solver, options in (
                     ("clarabel c-svc", "clarabel", {}),
                     ("clarabel c-svc polish=False", "clarabel", {"polish": False}),
                     ("clarabel c-svc working_set=False", "clarabel", {"working_set": False}),
                     ("cvxpy c-svc", "cvxpy", {}),
                     ("casadi c-svc", "casadi", {}))]
    rows = []
    for label, (ms, svm) in variants:
        F_data, F_test = svm.decision_function(X), svm.decision_function(test)
        ratio = " / ".join(f"{ms / libsvm[tol][0]:.1f}x" for tol in LIBSVM_TOLS)
        agree = "; ".join(
            f"vs tol {tol:g}: {np.mean(np.sign(F_data) == s_data):.2%} data, "
            f"{np.mean(np.sign(F_test) == s_test):.3%} test"
            for tol, (s_data, s_test, _) in signs.items())
        rows.append({
            "problem": "svm", "instance": instance, "solver": label, "median_ms": ms,
            "objective": svm.info_.objective, "status": svm.info_.status.name,
            "note": (f"{ratio} libsvm tol {' / '.join(f'{t:g}' for t in LIBSVM_TOLS)}; "
                     f"equal signs {agree}; |dF| to libsvm {LIBSVM_TOLS[-1]:g} "
                     f"{np.abs(F_test - signs[LIBSVM_TOLS[-1]][2]).max():.1e}, to exact "
                     f"{np.abs(F_test - F_exact).max():.1e}; min |F| test {near:.0e}; "
                     f"n_sv {len(svm.dual_coef_)}; "
                     f"{svm.info_.raw_status}"),
        })
    return rows


if __name__ == "__main__":
    from _table import print_table

    print_table(run())
