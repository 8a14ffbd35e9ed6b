# Two user-facing targets; each creates .venv on a fresh machine, installs, and runs.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test

# One BLAS thread: on 2 cores, two OpenBLAS threads slow small factorisations several-fold.
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1
# The same floating-point code on every x86-64 machine: NumPy's AVX-512 loops and
# OpenBLAS's AVX-512 kernels may round differently from the AVX2 ones, and case 3's
# exploration turns a last-digit difference into another log. (Session 11 found case 3's
# logs changed, 11,896 -> 11,900 steps on seed 0, on an AVX2 machine with packages all
# released before the last run on another machine; these settings were not yet there.)
# With them an AVX-512 machine runs the AVX2 code; on an AVX2 machine they change nothing.
export NPY_DISABLE_CPU_FEATURES ?= X86_V4 AVX512_ICL AVX512_SPR
export OPENBLAS_CORETYPE ?= Haswell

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
