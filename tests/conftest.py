"""Test-wide settings."""

import os
import platform

import pytest
from hypothesis import settings

# Two OpenBLAS threads on this 2-core machine make small dense factorisations several
# times slower (measured: 300×300 Cholesky 1.2 ms with one thread, 7 ms with two).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
if platform.machine() == "x86_64":  # the Makefile's AVX2 code, for a bare `pytest` too
    os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")
    os.environ.setdefault("OPENBLAS_CORETYPE", "Haswell")
os.environ.setdefault("MPLBACKEND", "Agg")

# Property tests draw the same examples on every run (a CI run cannot fail on a draw no
# earlier run saw); HYPOTHESIS_PROFILE=explore draws new ones, to look for failures.
settings.register_profile("deterministic", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "deterministic"))


@pytest.fixture(scope="session", autouse=True)
def _shared_schemas(tmp_path_factory):
    """The folder where ``tests.helpers.learned_schema`` keeps the schemas this session learned:
    one for all xdist workers (their temporary folders' parent)."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent
    os.environ["PSS_TEST_SCHEMAS"] = str(base / "schemas")
