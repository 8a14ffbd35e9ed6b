"""Boundary contour (Eq. 3.26–3.30): 9 nodes on a 500-SV Gaussian expansion, every solver.

The boundary is a 3-D kernel expansion fitted by least squares to F = r² - ‖x‖² near the
unit sphere, sliced at the fixed coordinate z0 = 0.4 (a circle of radius √(1 - z0²)).
Nodes start from perturbed samples of that circle; the end nodes are held. Timings are
medians over repeated calls in one process, after one warm-up call that builds and caches
the CasADi graph (its cost is reported in the note).

Run ``python benchmarks/opt_contour.py``.
"""

from __future__ import annotations

import time

import numpy as np

from pss_opt.opt import available_solvers
from pss_opt.opt.contour import fit_contour

N_SV, N_NODES, SIGMA, Z0 = 500, 9, 0.6, 0.4
ALPHA_EXT, ALPHA_INT = 1.0, 0.05


class KernelExpansion:
    """F(x) = Σ_c a_c exp(-‖x - s_c‖²/σ²) + b with the SVM's attributes (numpy only)."""

    def __init__(self, sv, coef, intercept, sigma):
        self.support_vectors_, self.dual_coef_ = sv, coef
        self.intercept_, self.sigma = intercept, sigma

    def _weights(self, X):
        diff = np.asarray(X, float)[:, None, :] - self.support_vectors_[None]
        return diff, np.exp(-(diff**2).sum(-1) / self.sigma**2) * self.dual_coef_

    def decision_function(self, X):
        return self._weights(X)[1].sum(1) + self.intercept_

    def gradient(self, X):
        diff, w = self._weights(X)
        return -2.0 / self.sigma**2 * np.einsum("nc,ncd->nd", w, diff)


def make_instance(seed: int = 0):
    """(boundary, fixed, nodes0) of the benchmark instance."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(N_SV, 3))
    sv = u / np.linalg.norm(u, axis=1, keepdims=True) * (1.0 + 0.15 * rng.normal(size=(N_SV, 1)))
    v = rng.normal(size=(4 * N_SV, 3))
    x = v / np.linalg.norm(v, axis=1, keepdims=True) * rng.uniform(0.6, 1.4, (4 * N_SV, 1))
    basis = np.exp(-((x[:, None] - sv[None]) ** 2).sum(-1) / SIGMA**2)
    coef = np.linalg.lstsq(np.c_[basis, np.ones(len(x))], 1.0 - (x**2).sum(1), rcond=1e-10)[0]
    boundary = KernelExpansion(sv, coef[:-1], coef[-1], SIGMA)
    theta = np.linspace(0.3, 2.6, N_NODES)
    factor = 1.0 + 0.05 * rng.normal(size=(N_NODES, 1))
    factor[[0, -1]] = 1.0
    nodes0 = np.c_[np.cos(theta), np.sin(theta)] * np.sqrt(1.0 - Z0**2) * factor
    return boundary, np.array([Z0]), nodes0


def _solve(solver: str, instance) -> tuple[float, object]:
    boundary, fixed, nodes0 = instance
    start = time.perf_counter()
    curve = fit_contour(boundary, fixed, nodes0, alpha_ext=ALPHA_EXT, alpha_int=ALPHA_INT,
                        solver=solver)
    return (time.perf_counter() - start) * 1e3, curve


def run(repeats: int = 30) -> list[dict]:
    """One row per solver: median ms, energy E and its relative difference to IPOPT.

    Solvers take turns in every repeat, so a busy machine slows them alike. The gradient
    method (hundreds of fixed-step iterations) runs in at most 3 of the repeats.
    """
    instance = make_instance()
    solvers = available_solvers("contour")
    first = {s: _solve(s, instance)[0] for s in solvers}  # builds and caches the graphs
    times: dict[str, list[float]] = {s: [] for s in solvers}
    curves = {}
    for k in range(repeats):
        for solver in solvers:
            if solver != "gradient" or k < 3:
                ms, curves[solver] = _solve(solver, instance)
                times[solver].append(ms)
    results = {s: (float(np.median(times[s])), first[s], curves[s]) for s in solvers}
    reference = results["ipopt"][2].energy if "ipopt" in results else float("nan")
    ipopt_ms = results["ipopt"][0] if "ipopt" in results else float("nan")
    rows = []
    for solver, (median_ms, first_ms, curve) in results.items():
        rows.append({
            "problem": "contour",
            "instance": f"L={N_NODES}, {N_SV} SVs, 3-D, 1 fixed",
            "solver": solver,
            "median_ms": median_ms,
            "objective": curve.energy,
            "status": curve.info.status.value,
            "note": (f"dE/E_ipopt={curve.energy / reference - 1:+.1e}, "
                     f"{median_ms / ipopt_ms:.2f}x ipopt, {curve.info.iterations} it, "
                     f"first call {first_ms:.0f} ms"),
        })
    return rows


if __name__ == "__main__":
    from _table import print_table

    print_table(run())
