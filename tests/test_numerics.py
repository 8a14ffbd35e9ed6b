"""The floating-point code the tests were measured with (the Makefile's pins).

Case 3's exploration turns a difference in the last digit into another log (OpenBLAS's
Sandybridge kernels instead of its Haswell ones: 11,901 exploration steps on seed 0
against 11,900). On another x86-64 machine the measured figures hold only if NumPy and
OpenBLAS run the same code; this test says so directly when they do not, instead of a
case 3 test failing somewhere downstream.
"""

import platform

import numpy  # noqa: F401  (loads OpenBLAS, for threadpoolctl to see)
import pytest
import threadpoolctl

pytestmark = pytest.mark.skipif(platform.machine() != "x86_64",
                                reason="the pins are for x86-64 machines")


def test_openblas_runs_its_haswell_kernels():
    blas = [i for i in threadpoolctl.threadpool_info() if i["internal_api"] == "openblas"]
    assert blas, "NumPy is not linked to OpenBLAS"
    assert {i.get("architecture") for i in blas} == {"Haswell"}, \
        "set OPENBLAS_CORETYPE=Haswell before NumPy is imported (the Makefile does)"


def test_numpy_runs_no_avx512_loops():
    from numpy._core._multiarray_umath import __cpu_features__ as features  # NumPy 2

    on = [name for name in ("X86_V4", "AVX512_ICL", "AVX512_SPR") if features.get(name)]
    assert not on, f"NumPy dispatches {on}: set NPY_DISABLE_CPU_FEATURES (the Makefile does)"
