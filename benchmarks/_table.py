"""One table printer for every benchmark's rows (dicts with the same keys)."""

from __future__ import annotations


def print_table(rows: list[dict], *, unit: str = "ms") -> None:
    """Print rows with keys problem, instance, solver, median_ms, objective, status, note."""
    scale = {"ms": 1.0, "µs": 1e3, "s": 1e-3}[unit]
    width = {k: max(len(k), *(len(str(r[k])) for r in rows)) for k in ("instance", "solver")}
    print(f"{'problem':<10} {'instance':<{width['instance']}} {'solver':<{width['solver']}} "
          f"{'median ' + unit:>11} {'objective':>14} {'status':<9} note")
    for r in rows:
        print(f"{r['problem']:<10} {r['instance']:<{width['instance']}} "
              f"{r['solver']:<{width['solver']}} {r['median_ms'] * scale:>11.3f} "
              f"{r['objective']:>14.8g} {r['status']:<9} {r['note']}")
