"""Test-wide settings."""

import os

# Two OpenBLAS threads on this 2-core machine make small dense factorisations several
# times slower (measured: 300×300 Cholesky 1.2 ms with one thread, 7 ms with two).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")
