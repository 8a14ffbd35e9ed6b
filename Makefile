# Two user-facing targets; each creates .venv on a fresh machine, installs, and runs.
PYTHON ?= python3.11
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: run test

# One BLAS thread: on 2 cores, two OpenBLAS threads slow small factorisations several-fold.
export OPENBLAS_NUM_THREADS ?= 1
export OMP_NUM_THREADS ?= 1

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/pss-opt show all --out out/
	$(BIN)/pss-opt reproduce all --out out/

test: $(STAMP)
	$(BIN)/python -m pytest -q
