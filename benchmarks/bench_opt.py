"""All four optimisation problems, every solver, one table (issue 3's speed targets).

Run ``python benchmarks/bench_opt.py [--quick]``. BLAS is limited to one thread (on this
2-core machine two OpenBLAS threads make small factorisations several times slower).
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
sys.path.insert(0, os.path.dirname(__file__))

import opt_contour  # noqa: E402
import opt_ellipsoid  # noqa: E402
import opt_keep_step  # noqa: E402
import opt_svm  # noqa: E402
from _table import print_table  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="fewer repeats")
    quick = parser.parse_args().quick
    for module, repeats, unit in ((opt_svm, 3 if quick else 7, "ms"),
                                  (opt_contour, 5 if quick else 30, "ms"),
                                  (opt_ellipsoid, 5 if quick else 21, "ms"),
                                  (opt_keep_step, 300 if quick else 2000, "µs")):
        print()
        print_table(module.run(repeats), unit=unit)


if __name__ == "__main__":
    main()
