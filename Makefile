# Two user-facing targets; each creates .venv on a fresh machine, installs, and runs.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test

# One BLAS thread: on 2 cores, two OpenBLAS threads slow small factorisations several-fold.
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
# The same floating-point code on every x86-64 machine: OpenBLAS picks its kernels by CPU
# (Haswell for AVX2, SkylakeX for AVX-512), NumPy its loops, and case 3's exploration turns
# a last-digit difference into another log. Measured on an AVX2 machine, case 3 seed 0:
# 11,900 exploration steps with the Haswell kernels, 11,901 and another log with
# OPENBLAS_CORETYPE=Sandybridge (NumPy without its AVX2 loops: unchanged). Session 11 found
# 11,900 where the machine of session 10 gave 11,896, with the same package versions.
# With these an AVX-512 machine runs the AVX2 code; on an AVX2 machine they change nothing.
ifeq ($(shell uname -m),x86_64)
export NPY_DISABLE_CPU_FEATURES ?= X86_V4 AVX512_ICL AVX512_SPR
export OPENBLAS_CORETYPE ?= Haswell
endif

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# constraints.txt pins every package to the versions the tests were measured with.
$(STAMP): pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/pss-opt show all --out out/
	$(BIN)/pss-opt reproduce all --out out/

# Two workers, one test file each at a time (files share their learned schemas).
test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile
