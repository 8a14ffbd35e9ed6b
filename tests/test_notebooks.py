"""Every notebook in notebooks/ runs headless with the venv's kernel; committed ones are clean.

Notebooks are executed in memory (nothing is written back) with the working directory in a
temporary folder, ``MPLBACKEND=Agg`` and a timeout of 120 s per cell.

Inside the kernel, ``pss.learn`` on an unmodified problem file takes its schema from the
tests' schema cache (``tests.helpers.learned_schema``): learning is deterministic and the
save / load round trip exact (both tested), so the notebook gets the schema it would learn,
and the suite learns each of cases 1–3's seed-0 one-run schemas once, for all the tests,
instead of once more per notebook (this file alone, one core: 139 s → 116 s; the schemas the
suite's other tests learn anyway: 23 s of cases 1–2 and 31 s of case 3 more). A modified
problem is learned as written.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from nbformat.v4 import new_code_cell

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
EXPECTED = {"svm_dual", "boundary_contour", "min_volume_ellipse", "keep_step", "kinematics"}
TIMEOUT = 120  # seconds per cell; each notebook is written to run in well under that in total
ROOT = NOTEBOOK_DIR.parent
# Run in the kernel before the notebook: pss.learn through the tests' schema cache (above).
CACHED_LEARN = f"""\
import sys
sys.path.insert(0, {str(ROOT)!r})
import pss_opt as _pss
import pss_opt.learn as _learn_package
from tests.helpers import learned_schema as _learned_schema

_learn = _learn_package.learn


def _cached_learn(problem, *, seed=0, runs=None, n_jobs=1, progress=True):
    try:
        as_filed = problem == _pss.load_problem(problem.name)
    except Exception:
        as_filed = False
    if not as_filed:
        return _learn(problem, seed=seed, runs=runs, n_jobs=n_jobs, progress=progress)
    _learn_package.learn = _learn  # the cache learns through pss.learn itself
    try:
        return _learned_schema(problem.name, seed, runs)
    finally:
        _learn_package.learn = _cached_learn


_learn_package.learn = _cached_learn
"""


def test_the_notebooks_exist():
    assert EXPECTED <= {p.stem for p in NOTEBOOKS}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_committed_notebook_carries_no_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    assert nb.metadata.kernelspec.name == "python3"
    assert nb.cells[0].cell_type == "markdown", "the first cell says what the notebook shows"
    for k, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [], f"cell {k} of {path.name} has outputs"
            assert cell.execution_count is None, f"cell {k} of {path.name} has an execution count"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path, monkeypatch):
    monkeypatch.setenv("MPLBACKEND", "Agg")  # the kernel inherits the environment
    before = path.read_bytes()
    nb = nbformat.read(path, as_version=4)
    # jupyter_client starts the "python3" kernel (argv "python") with sys.executable; check
    # that it did, so the notebook ran against this environment's packages.
    nb.cells.insert(0, new_code_cell("import sys\nprint(sys.prefix)"))
    nb.cells.insert(1, new_code_cell(CACHED_LEARN))
    client = NotebookClient(nb, timeout=TIMEOUT, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})
    client.execute()  # raises CellExecutionError, with the traceback, if any cell fails
    assert nb.cells[0].outputs[0]["text"].strip() == sys.prefix
    for k, cell in enumerate(nb.cells):
        errors = [o for o in cell.get("outputs", []) if o.get("output_type") == "error"]
        assert not errors, f"cell {k} of {path.name} raised {errors[0].get('ename')}"
    assert path.read_bytes() == before, "executing must not write the notebook back"
