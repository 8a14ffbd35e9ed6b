"""Solver comparisons (pss_opt.opt.compare): tables against known answers."""

from __future__ import annotations

import math
import warnings
from dataclasses import replace

import matplotlib
import numpy as np
import pytest

import pss_opt as pss
from pss_opt.errors import PssError
from pss_opt.learn import fit_boundaries
from pss_opt.opt import Status, available_solvers
from pss_opt.opt import compare as cmp
from pss_opt.opt.keep_step import BoundaryRows

matplotlib.use("Agg")

EXACT_SVM = ("clarabel", "cvxpy", "casadi", "lsvm")


@pytest.fixture(scope="module")
def schema():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a boundary with too few events for a level
        return pss.learn(pss.load_problem("case1"), seed=0, runs=1, progress=False)


# --- the table ------------------------------------------------------------------------------

def test_svm_sweep_exact_solvers_agree_with_the_reference():
    sizes = [30, 60]
    instances = cmp.synthetic_instances("svm", sizes, seed=1)
    table = cmp.compare(instances, repeats=2)
    assert table.reference == "clarabel"
    assert table.solvers == available_solvers("svm")
    assert len(table) == len(sizes) * len(table.solvers)
    assert [i.size for i in table.instances] == sizes
    assert [len(i.args[0]) for i in instances] == sizes  # m samples as asked
    for row in table:
        assert row.status is Status.OPTIMAL and row.solution is not None
        assert 1 <= row.calls <= 2 and row.seconds > 0 and np.isfinite(row.objective)
        if row.solver in EXACT_SVM:
            assert row.difference < 1e-5  # F at the samples, F is O(1)
            ref = table.row(row.instance, "clarabel")
            assert row.objective == pytest.approx(ref.objective, rel=1e-8)
    for inst in instances:  # the reference's own difference is zero by construction
        assert table.row(inst.name, "clarabel").difference == 0.0
        # libsvm solves another problem (hinge loss, free bias): F differs, decisions agree
        X = inst.args[0]
        sk = table.row(inst.name, "sklearn").solution
        ref = table.row(inst.name, "clarabel").solution
        assert np.mean(sk.predict(X) == ref.predict(X)) > 0.9
    # ... and the table says so: each solver's own formulation
    assert {r.solver: r.formulation for r in table} == {
        s: ("c-svc" if s == "sklearn" else "lsvm") for s in table.solvers}
    assert table.column("formulation").tolist() == [r.formulation for r in table]
    head = table.to_markdown().splitlines()[0]
    assert head.startswith("| instance | size | solver | formulation | time [ms]")
    assert "| sklearn | c-svc |" in table.to_markdown()


def test_svm_same_problem_table_matches_libsvm():
    """Instances of libsvm's C-SVC dual: every solver of it solves the same problem."""
    instances = cmp.synthetic_instances("svm", [40, 80], seed=2, formulation="c-svc")
    assert all(i.options["formulation"] == "c-svc" for i in instances)
    table = cmp.compare(instances, repeats=1, options={"sklearn": {"tol": 1e-8}})
    assert table.solvers == tuple(s for s in available_solvers("svm") if s != "lsvm")
    assert set(table.column("formulation")) == {"c-svc"}
    for row in table:
        assert row.ok and row.solution.formulation_ == "c-svc"
        ref = table.row(row.instance, "clarabel")
        X = table.instance(row.instance).args[0]
        # exact solvers to round-off; libsvm to its (single-precision kernel) accuracy
        assert row.difference < (1e-5 if row.solver == "sklearn" else 1e-9)
        assert row.objective == pytest.approx(ref.objective, rel=1e-7)
        np.testing.assert_array_equal(row.solution.predict(X), ref.solution.predict(X))


def test_svm_formulation_as_a_solver_option():
    instances = cmp.synthetic_instances("svm", [40], seed=3)
    table = cmp.compare(instances, solvers=["clarabel", "sklearn"], repeats=1,
                        options={"clarabel": {"formulation": "c-svc"},
                                 "sklearn": {"tol": 1e-8}})
    assert table.column("formulation").tolist() == ["c-svc", "c-svc"]
    assert table.row(instances[0].name, "sklearn").difference < 1e-5
    with pytest.raises(PssError, match="'sklearn' does not solve"):
        cmp.compare(instances, solvers=["clarabel", "sklearn"],
                    options={"sklearn": {"formulation": "lsvm"}})


def test_svm_formulation_errors():
    instances = cmp.synthetic_instances("svm", [20], formulation="c-svc")
    with pytest.raises(PssError, match="'lsvm' does not solve the formulation"):
        cmp.compare(instances, solvers=["clarabel", "lsvm"])
    with pytest.raises(PssError, match="formulation must be one of"):
        cmp.synthetic_instances("svm", [20], formulation="hinge")


def test_difference_is_the_largest_deviation_of_the_solution():
    table = cmp.compare(cmp.synthetic_instances("svm", [40]), solvers=["clarabel", "sklearn"])
    name = table.instances[0].name
    X = table.instances[0].args[0]
    sk, ref = table.row(name, "sklearn"), table.row(name, "clarabel")
    expected = np.abs(sk.solution.decision_function(X) - ref.solution.decision_function(X)).max()
    assert sk.difference == pytest.approx(expected, rel=1e-12)


def test_a_failure_is_a_row_not_an_error():
    instances = cmp.synthetic_instances("svm", [40])
    table = cmp.compare(instances, solvers=["clarabel", "lsvm"], repeats=3,
                        options={"lsvm": {"max_iter": 3}})
    row = table.row(instances[0].name, "lsvm")
    assert row.status is Status.MAX_ITERATIONS and not row.ok
    assert row.solution is None and math.isnan(row.difference) and math.isnan(row.objective)
    assert row.calls == 1 and row.iterations == 3 and "lsvm" in row.detail
    assert table.row(instances[0].name, "clarabel").ok


def test_reference_and_solvers_can_be_chosen():
    instances = cmp.synthetic_instances("ellipsoid", [20])
    table = cmp.compare(instances, solvers=["todd-yildirim", "clarabel"], reference="clarabel")
    assert table.solvers == ("todd-yildirim", "clarabel")
    assert table.row(instances[0].name, "clarabel").difference == 0.0
    assert table.row(instances[0].name, "todd-yildirim").difference < 1e-6


def test_markdown_select_and_columns():
    instances = cmp.synthetic_instances("keep_step", [1, 3])
    table = cmp.compare(instances, repeats=2, options={"sampling": {"seed": 0}})
    lines = table.to_markdown().splitlines()
    assert len(lines) == 2 + len(table)
    assert lines[0].startswith("| instance | size | solver | time [ms]")
    assert all(s in table.to_markdown() for s in table.solvers)
    assert table._repr_markdown_() == str(table)
    assert "| detail |" in table.to_markdown(detail=True).splitlines()[0]
    sub = table.select(instance=instances[1].name, solver=["clarabel", "osqp"])
    assert [(r.instance, r.solver) for r in sub] == [(instances[1].name, "clarabel"),
                                                     (instances[1].name, "osqp")]
    assert sub.instances == (instances[1],)
    assert table.column("size").tolist() == [1] * 4 + [3] * 4
    assert set(table.column("status")) <= {s.name for s in Status}
    with pytest.raises(PssError):
        table.select(solver="nope")
    with pytest.raises(PssError):
        table.column("nope")


# --- problems with known answers --------------------------------------------------------------

def test_ellipse_of_points_on_a_circle():
    angle = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    points = [1.0, -1.0] + 2.0 * np.column_stack([np.cos(angle), np.sin(angle)])
    inst = cmp.Instance("ellipsoid", "circle r=2", len(points), (points,))
    table = cmp.compare([inst])
    for row in table:
        assert row.status is Status.OPTIMAL
        np.testing.assert_allclose(row.solution.center, [1.0, -1.0], atol=1e-5)
        assert row.objective == pytest.approx(4 * np.pi, rel=1e-5)  # area πr²
        assert row.difference < 1e-4  # centre and semi-axis matrix 2·I, metres


def test_keep_step_projection_onto_a_half_plane():
    # F = 1 − Δx − Δy ≥ 0 and desired (1, 1): the nearest step is (0.5, 0.5)
    rows = BoundaryRows([1.0], [[-1.0, -1.0]], 0.0)
    inst = cmp.Instance("keep_step", "half-plane", 1, (np.array([1.0, 1.0]), rows),
                        {"max_step": 2.0})
    table = cmp.compare([inst], solvers=["clarabel", "cvxpy", "osqp"])
    for row in table:
        assert row.status is Status.OPTIMAL
        np.testing.assert_allclose(row.solution.delta, [0.5, 0.5], atol=1e-6)
        assert row.objective == pytest.approx(0.25, abs=1e-6)
        assert row.difference < 1e-6


def test_contour_sweep_sizes_and_agreement():
    sizes = [5, 9]
    table = cmp.compare(cmp.synthetic_instances("contour", sizes, seed=0),
                        solvers=["sqp", "ipopt"], repeats=1)
    assert [i.size for i in table.instances] == sizes
    for inst in table.instances:
        sqp, ipopt = table.row(inst.name, "sqp"), table.row(inst.name, "ipopt")
        assert sqp.ok and ipopt.ok
        assert sqp.solution.nodes.shape == (inst.size, 2)
        assert ipopt.difference < 1e-4
        assert ipopt.objective == pytest.approx(sqp.objective, rel=1e-6)
        # the end nodes are held at the start's
        np.testing.assert_array_equal(sqp.solution.nodes[[0, -1]], inst.args[2][[0, -1]])


def test_keep_step_sweep_rows_and_feasible_origin():
    instances = cmp.synthetic_instances("keep_step", [1, 8, 32], seed=0, n_vars=3)
    assert [i.args[1].n_rows for i in instances] == [1, 8, 32]
    for inst in instances:
        desired, rows = inst.args
        assert rows.n_vars == 3 and np.all(rows.slack(np.zeros(3)) > 0)  # Δ = 0 is feasible
        assert np.linalg.norm(desired) == pytest.approx(2 * inst.options["max_step"])
    table = cmp.compare(instances, solvers=["clarabel", "osqp"], repeats=1)
    assert all(r.ok and r.difference < 1e-6 for r in table)


# --- instances from a learned schema ----------------------------------------------------------

def test_learned_svm_instances_reproduce_the_learned_boundaries(schema):
    """The instances are B_ij alone (Eq. 3.8). Case 1's boundaries are trained on their
    sustained pushes too (learn/boundary.py's notes), so B_ij alone separates about as
    the learned F does; boundaries fitted on B_ij alone (the paper's kernel, folds=0)
    are the same problem and reproduce exactly."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        paper = replace(schema, boundaries=tuple(fit_boundaries(schema.log, schema.modes,
                                                                folds=0)))
    for learned, exact in ((schema, False), (paper, True)):
        instances = cmp.learned_instances("svm", learned, label="case1")
        assert len(instances) == len(learned.boundaries) == 2
        table = cmp.compare(instances, solvers=["clarabel", "casadi"], repeats=1)
        for inst, boundary in zip(instances, learned.boundaries):
            X, labels = inst.args
            assert inst.name.startswith("case1 F_") and inst.size == 2 * boundary.n_events
            assert (labels > 0).sum() == len(boundary.before)
            assert inst.options == {"sigma": boundary.svm.sigma, "nu": boundary.svm.nu}
            x = np.vstack([boundary.before, boundary.after])
            # in the learner's kernel coordinates u = T x (the contact frame: D, w)
            np.testing.assert_allclose(X, boundary.svm.transform(x), atol=1e-12)
            assert exact or boundary.svm.uses_frame
            for solver in ("clarabel", "casadi"):
                row = table.row(inst.name, solver)
                assert row.ok
                f = row.solution.decision_function(X)
                if exact:  # the same problem, in the learner's kernel coordinates u = T x
                    np.testing.assert_allclose(f, boundary.value(x), atol=1e-6)
                else:
                    assert np.mean(np.sign(f) == np.sign(boundary.value(x))) >= 0.9
                    assert np.abs(f - boundary.value(x)).max() > 1e-3  # not the same problem


def test_learned_contour_keep_step_and_ellipsoid_instances(schema):
    contours = cmp.learned_instances("contour", schema, seed=0)
    curves = [(b, lvl, c) for b in schema.boundaries for lvl, c in zip(b.levels, b.curves)
              if hasattr(c, "energy")]
    assert len(contours) == len(curves)
    for inst, (boundary, level, curve) in zip(contours, curves):
        svm, fixed, nodes0 = inst.args
        assert svm is boundary.svm and np.array_equal(fixed, level)
        np.testing.assert_array_equal(nodes0[[0, -1]], curve.nodes[[0, -1]])
        assert not np.allclose(nodes0, curve.nodes)  # the interior starts displaced

    steps = cmp.learned_instances("keep_step", schema, seed=0, per_boundary=3)
    assert 0 < len(steps) <= 3 * len(schema.boundaries)
    for inst in steps:
        desired, rows = inst.args
        assert rows.n_rows == 1 and rows.values[0] > 0  # sampled in mode i, F > 0
        assert np.all(np.abs(desired) <= np.sqrt(len(desired)) * inst.options["max_step"] + 1e-12)

    regions = cmp.learned_instances("ellipsoid", schema, min_points=50)
    assert regions and all(i.size >= 50 for i in regions)
    table = cmp.compare(regions, solvers=["clarabel", "cvxpy"], repeats=1)
    for row in table:
        assert row.ok and row.difference < 1e-6
        assert np.all(row.solution.contains(table.instance(row.instance).args[0], tol=1e-7))


def test_plots_draw_every_solution(schema):
    import matplotlib.pyplot as plt

    for problem, sizes in (("svm", [30]), ("contour", [5]), ("ellipsoid", [10]),
                           ("keep_step", [4])):
        table = cmp.compare(cmp.synthetic_instances(problem, sizes), repeats=1,
                            options={"gradient": {"max_iter": 200}} if problem == "contour"
                            else None)
        fig, (left, right) = plt.subplots(1, 2)
        table.plot_time_vs_size(left)
        table.plot_solutions(table.instances[0].name, right)
        labels = right.get_legend_handles_labels()[1]
        for row in table:
            if row.ok:
                assert any(row.solver in label for label in labels)
        plt.close(fig)


# --- bad input ------------------------------------------------------------------------------

def test_bad_input_is_a_clear_error():
    svm = cmp.synthetic_instances("svm", [20])
    ell = cmp.synthetic_instances("ellipsoid", [20])
    with pytest.raises(PssError, match="mix problems"):
        cmp.compare(svm + ell)
    with pytest.raises(PssError, match="distinct"):
        cmp.compare(svm + svm)
    with pytest.raises(PssError, match="non-empty"):
        cmp.compare([])
    with pytest.raises(PssError):
        cmp.compare(svm, solvers=["gurobi"])
    with pytest.raises(PssError, match="reference"):
        cmp.compare(svm, solvers=["clarabel"], reference="lsvm")
    with pytest.raises(PssError, match="repeats"):
        cmp.compare(svm, repeats=0)
    with pytest.raises(PssError, match="options given"):
        cmp.compare(svm, solvers=["clarabel"], options={"lsvm": {}})
    with pytest.raises(PssError, match="already set"):
        cmp.compare(svm, options={"lsvm": {"nu": 5.0}})
    with pytest.raises(PssError, match="unknown option"):
        cmp.compare(svm, solvers=["clarabel"], options={"clarabel": {"bogus": 1}})
    with pytest.raises(PssError, match="budget"):
        cmp.compare(svm, budget=-1)
    with pytest.raises(PssError, match="sizes"):
        cmp.synthetic_instances("svm", [0])
    with pytest.raises(PssError, match="unknown option"):
        cmp.synthetic_instances("svm", [10], bogus=1)
    with pytest.raises(PssError):
        cmp.synthetic_instances("lasso", [10])


def test_keep_step_instances_met_while_executing_a_task():
    """The QPs the planner solved pushing case 2's ball: exact solvers agree on them."""
    problem = pss.load_problem("case2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        schema = pss.learn(problem, seed=0, runs=1, progress=False)
    task = next(t for t in problem.tasks if t.name == "reach-avoiding")
    result = pss.Planner(schema).execute(problem.make_world(seed=0), dict(task.target),
                                         theta0=task.theta0, tolerance=task.tolerance)
    assert result.success and result.keep_steps  # avoiding the ball needs its boundary row
    instances = cmp.executed_instances(result, label="case2 reach", most=10)
    assert 1 <= len(instances) <= 10
    assert all(i.problem == "keep_step" and i.size == i.args[1].n_rows for i in instances)
    table = cmp.compare(instances, solvers=["clarabel", "osqp"], reference="clarabel",
                        repeats=1)
    osqp = [r for r in table.rows if r.solver == "osqp"]
    assert osqp and all(r.status is Status.OPTIMAL and r.difference < 1e-5 for r in osqp)
