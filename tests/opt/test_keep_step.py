"""The mode-keeping step (Algorithm 1, Eq. 3.44): reference QPs against every solver."""

import importlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from pss_opt.errors import InvalidInputError, SolverError, UnknownNameError
from pss_opt.opt import Status, available_solvers
from pss_opt.opt.keep_step import BoundaryRows, keep_step

# The module itself (the package may re-export the function under the same name).
module = importlib.import_module("pss_opt.opt.keep_step")

EXACT = ("clarabel", "cvxpy", "osqp")


def kkt_residuals(step, desired, rows, upper):
    """Stationarity, primal and dual feasibility, complementarity (½-objective)."""
    delta, lam, nu = step.delta, step.multipliers, step.bound_multipliers
    slack = rows.slack(delta)
    gap = upper - np.abs(delta)
    return {
        "stationarity": np.abs(delta - desired - rows.gradients.T @ lam + nu).max(),
        "primal": max(-slack.min(initial=0.0), -gap.min()),
        "dual": max(-lam.min(initial=0.0), -(nu * np.sign(delta)).min(initial=0.0)),
        "complementarity": max(np.abs(lam * slack).max(initial=0.0),
                               np.abs(nu * gap).max()),
    }


def random_instance(rng, n, r, scale=0.1):
    """Δ = 0 keeps every row, and the desired step is mostly infeasible."""
    gradients = rng.normal(size=(r, n))
    gradients[rng.random((r, n)) < 0.2] = 0.0  # structural zeros must survive updates
    rows = BoundaryRows(rng.uniform(0.03, 0.3, r), gradients, 0.02)
    return rng.normal(size=n) * 2 * scale, rows, scale


def test_solvers_listed_default_first():
    assert available_solvers("keep_step") == ("clarabel", "cvxpy", "osqp", "sampling")


# --- reference problems with known active sets ---------------------------------------------

@pytest.mark.parametrize("solver", EXACT)
def test_projection_onto_one_half_plane(solver):
    rows = BoundaryRows([1.0], [[-1.0, -1.0]], 0.0)  # F = 1 − x − y ≥ 0
    step = keep_step([1.0, 1.0], rows, max_step=2.0, solver=solver)
    np.testing.assert_allclose(step.delta, [0.5, 0.5], atol=1e-7)
    np.testing.assert_allclose(step.multipliers, [0.5], atol=1e-6)
    np.testing.assert_allclose(step.bound_multipliers, 0.0, atol=1e-6)
    assert step.active.tolist() == [True]
    assert step.info.status is Status.OPTIMAL and step.info.solver == solver
    assert step.info.objective == pytest.approx(0.25, abs=1e-7)  # ½‖Δ − d‖²


@pytest.mark.parametrize("solver", EXACT)
def test_projection_onto_intersection_of_two_half_planes_with_margin(solver):
    # x + y ≤ 1 − 0.1 and x − y ≤ 0: from (2, 0) the nearest point is the vertex.
    rows = BoundaryRows([1.0, 0.0], [[-1.0, -1.0], [-1.0, 1.0]], [0.1, 0.0])
    step = keep_step([2.0, 0.0], rows, max_step=3.0, solver=solver)
    np.testing.assert_allclose(step.delta, [0.45, 0.45], atol=1e-7)
    np.testing.assert_allclose(step.multipliers, [0.55, 1.0], atol=1e-6)
    assert step.active.all()


@pytest.mark.parametrize("solver", EXACT)
def test_box_clipping_with_per_coordinate_bounds(solver):
    step = keep_step([3.0, -0.05, -2.0], None, max_step=[1.0, 0.1, 0.5], solver=solver)
    np.testing.assert_allclose(step.delta, [1.0, -0.05, -0.5], atol=1e-7)
    np.testing.assert_allclose(step.bound_multipliers, [2.0, 0.0, -1.5], atol=1e-6)
    assert step.active.shape == (0,) and step.multipliers.shape == (0,)


@pytest.mark.parametrize("solver", EXACT)
def test_row_and_bound_active_together(solver):
    # Keep y ≤ 0.2 (F = 0.2 − y); x is clipped at 0.5. Slides along the row to the corner.
    rows = BoundaryRows([0.2], [[0.0, -1.0]], 0.0)
    step = keep_step([1.0, 1.0], rows, max_step=0.5, solver=solver)
    np.testing.assert_allclose(step.delta, [0.5, 0.2], atol=1e-7)
    np.testing.assert_allclose(step.multipliers, [0.8], atol=1e-6)
    np.testing.assert_allclose(step.bound_multipliers, [0.5, 0.0], atol=1e-6)


@pytest.mark.parametrize("solver", (*EXACT, "sampling"))
def test_feasible_desired_step_is_returned_unchanged(solver):
    rows = BoundaryRows([1.0], [[1.0, 0.0]], 0.1)
    step = keep_step([0.05, -0.02], rows, max_step=0.1, solver=solver)
    np.testing.assert_array_equal(step.delta, [0.05, -0.02])
    assert step.info.objective == 0.0 and step.info.iterations == 0
    assert step.info.solver == solver
    assert not step.delta.flags.writeable


# --- KKT and cross-solver agreement on random instances ------------------------------------

instances = st.tuples(st.integers(1, 4), st.integers(0, 3), st.integers(0, 2**32 - 1))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(instances)
def test_exact_solvers_satisfy_kkt_and_agree(instance):
    n, r, seed = instance
    desired, rows, scale = random_instance(np.random.default_rng(seed), n, r)
    upper = np.full(n, scale)
    steps = {s: keep_step(desired, rows, max_step=scale, solver=s) for s in EXACT}
    for solver, step in steps.items():
        residuals = kkt_residuals(step, desired, rows, upper)
        assert residuals["stationarity"] < 1e-6, (solver, residuals)
        assert residuals["primal"] < 1e-7, (solver, residuals)
        assert residuals["dual"] < 1e-7, (solver, residuals)
        assert residuals["complementarity"] < 1e-7, (solver, residuals)
    reference = steps["osqp"].delta
    for step in steps.values():
        np.testing.assert_allclose(step.delta, reference, atol=1e-5)
        assert step.info.objective == pytest.approx(steps["osqp"].info.objective, abs=1e-6)


@pytest.mark.parametrize("solver", EXACT)
def test_reused_solver_gives_fresh_answers(solver, monkeypatch):
    """Stale data in an updated solver (or a dropped structural zero) would show here."""
    rng = np.random.default_rng(7)
    problems = [random_instance(rng, 3, 2) for _ in range(12)]
    problems += [random_instance(rng, 2, 1) for _ in range(4)]  # a second shape in between
    problems += [random_instance(rng, 3, 2) for _ in range(4)]

    def solve_all(order):
        return {i: keep_step(problems[i][0], problems[i][1], max_step=problems[i][2],
                             solver=solver).delta for i in order}

    forward = solve_all(range(len(problems)))
    backward = solve_all(reversed(range(len(problems))))
    for i, (desired, rows, scale) in enumerate(problems):
        monkeypatch.setattr(module, "_WORKSPACES", module._Workspaces())  # fresh solvers
        fresh = keep_step(desired, rows, max_step=scale, solver=solver).delta
        np.testing.assert_allclose(forward[i], fresh, atol=1e-7)
        np.testing.assert_allclose(backward[i], fresh, atol=1e-7)


def test_cvxpy_problem_is_built_once_and_dpp():
    qp = module._CvxpyQP(3, 2)
    assert qp.problem.is_dpp()


# --- failures -----------------------------------------------------------------------------

@pytest.mark.parametrize("solver", EXACT)
def test_infeasible_step_raises_infeasible(solver):
    rows = BoundaryRows([-1.0], [[1.0, 0.0]], 0.0)  # needs Δx ≥ 1, but |Δx| ≤ 0.5
    with pytest.raises(SolverError) as err:
        keep_step([0.0, 0.0], rows, max_step=0.5, solver=solver)
    assert err.value.status is Status.INFEASIBLE and err.value.solver == solver


def test_sampling_gives_up_with_max_iterations():
    rows = BoundaryRows([-1.0], [[1.0, 0.0]], 0.0)
    with pytest.raises(SolverError) as err:
        keep_step([0.0, 0.0], rows, max_step=0.5, solver="sampling", seed=0)
    assert err.value.status is Status.MAX_ITERATIONS


@pytest.mark.parametrize("kwargs, match", [
    ({"desired": [np.nan, 0.0]}, "NaN"),
    ({"desired": [[0.1, 0.0]]}, "1-dimensional"),
    ({"desired": [0.1, 0.0, 0.0]}, "gradient columns"),
    ({"max_step": 0.0}, "> 0"),
    ({"max_step": -1.0}, "> 0"),
    ({"max_step": [0.1, 0.1, 0.1]}, "scalar or 2"),
    ({"max_step": float("inf")}, "finite"),
    ({"rows": [[1.0, 0.0]]}, "BoundaryRows"),
])
def test_invalid_inputs_are_rejected(kwargs, match):
    call = {"desired": [0.1, 0.0], "rows": BoundaryRows([1.0], [[1.0, 0.0]], 0.1),
            "max_step": 0.1, **kwargs}
    with pytest.raises(InvalidInputError, match=match):
        keep_step(call.pop("desired"), call.pop("rows"), **call)


@pytest.mark.parametrize("args, match", [
    (([np.nan], [[1.0, 0.0]], 0.1), "NaN"),
    (([1.0], [[1.0, np.inf]], 0.1), "NaN or infinite"),
    (([1.0, 2.0], [[1.0, 0.0]], 0.1), "shape"),
    (([1.0], [[1.0, 0.0]], [0.1, 0.2]), "margins"),
    (([1.0], [1.0, 0.0], 0.1), "2-dimensional"),
])
def test_invalid_rows_are_rejected(args, match):
    with pytest.raises(InvalidInputError, match=match):
        BoundaryRows(*args)


def test_unknown_solver_lists_choices():
    with pytest.raises(UnknownNameError, match="clarabel"):
        keep_step([0.1], None, max_step=0.1, solver="gurobi")


def test_rows_are_immutable_copies():
    gradients = np.array([[1.0, 0.0]])
    rows = BoundaryRows([1.0], gradients, 0.1)
    gradients[0, 0] = 5.0
    assert rows.gradients[0, 0] == 1.0 and not rows.gradients.flags.writeable


# --- Eq. 3.44: the row into the next mode is dropped near the subgoal ---------------------

def transition_rows(position, *, eps_p=0.05, max_step=0.1):
    # Row 0: an irrelevant boundary far away. Row 1: the boundary into the next mode j,
    # x ≤ 0.3 (F = 0.3 − x at the current x = position[0]); subgoal y† on it at (0.3, 0).
    values = [1.0, 0.3 - position[0]]
    gradients = [[0.0, 1.0], [-1.0, 0.0]]
    return BoundaryRows.from_boundaries(values, gradients, 0.02, transition=1,
                                        position=position, subgoal=[0.3, 0.0], eps_p=eps_p,
                                        max_step=max_step)


def test_transition_row_is_kept_far_from_the_subgoal():
    rows = transition_rows([0.2, 0.5])  # 0.5 away in y: no step reaches the ε_p ball
    assert rows.n_rows == 2 and rows.index.tolist() == [0, 1]
    step = keep_step([0.1, 0.0], rows, max_step=0.1)
    assert step.delta[0] == pytest.approx(0.08, abs=1e-7)  # stops ε_b before the boundary
    assert step.active.tolist() == [False, True]


def test_transition_row_is_dropped_near_the_subgoal():
    rows = transition_rows([0.2, 0.12])  # a step of 0.1 per axis lands within ε_p of y†
    assert rows.n_rows == 1 and rows.index.tolist() == [0]
    step = keep_step([0.1, -0.1], rows, max_step=0.1)
    np.testing.assert_allclose(step.delta, [0.1, -0.1])  # may now cross into mode j


def test_transition_exception_uses_reach_of_the_step():
    # Distance from y† to the box of reachable positions, not from y: 0.12 − 0.1 < ε_p.
    assert transition_rows([0.2, 0.12], max_step=0.1).n_rows == 1
    assert transition_rows([0.2, 0.12], max_step=0.0).n_rows == 2   # paper: ‖y − y†‖ ≤ ε_p
    assert transition_rows([0.27, 0.04], max_step=0.0).n_rows == 1


def test_without_transition_every_row_is_kept():
    rows = BoundaryRows.from_boundaries([1.0, 0.5], [[1.0, 0.0], [0.0, 1.0]], 0.02)
    assert rows.n_rows == 2
    np.testing.assert_array_equal(rows.margins, [0.02, 0.02])


def test_transition_needs_position_and_subgoal():
    with pytest.raises(InvalidInputError, match="position"):
        BoundaryRows.from_boundaries([1.0], [[1.0, 0.0]], 0.02, transition=0)
    with pytest.raises(InvalidInputError, match="row index"):
        BoundaryRows.from_boundaries([1.0], [[1.0, 0.0]], 0.02, transition=3,
                                     position=[0, 0], subgoal=[0, 0])


# --- sampling: the paper's Algorithm 1 ----------------------------------------------------

@settings(max_examples=30, deadline=None)
@given(instances)
def test_sampling_returns_a_step_keeping_every_row(instance):
    n, r, seed = instance
    desired, rows, scale = random_instance(np.random.default_rng(seed), n, r)
    step = keep_step(desired, rows, max_step=scale, solver="sampling", seed=seed)
    assert (rows.slack(step.delta) >= 0).all()
    assert (np.abs(step.delta) <= scale).all()
    nearest = keep_step(desired, rows, max_step=scale)
    assert step.info.objective >= nearest.info.objective - 1e-9  # feasible, not nearer


def test_sampling_is_deterministic_for_a_seed():
    # Without repairs the answer is the first random draw with x ≤ 0: it depends on the seed.
    rows = BoundaryRows([0.0], [[-1.0, 0.0]], 0.0)

    def sample(**options):
        return keep_step([0.05, 0.0], rows, max_step=0.1, solver="sampling", n_repair=0,
                         **options).delta

    np.testing.assert_array_equal(sample(seed=11), sample(seed=11))
    np.testing.assert_array_equal(sample(seed=11), sample(rng=np.random.default_rng(11)))
    assert len({tuple(sample(seed=s)) for s in range(5)}) > 1
    assert all(sample(seed=s)[0] <= 0 for s in range(5))
    with pytest.raises(InvalidInputError, match="seed"):
        sample(seed=1, rng=np.random.default_rng(1))


def test_sampling_repair_fixes_a_violated_row():
    # The desired step crosses x ≤ 0.05 (F = 0.05 − x); with no random spread only the
    # gradient repair (Algorithm 1, 2(c)) can fix it.
    rows = BoundaryRows([0.05], [[-1.0, 0.0]], 0.01)
    step = keep_step([0.1, 0.02], rows, max_step=0.2, solver="sampling", seed=0,
                     n_draws=1, spread=0.0)
    assert rows.slack(step.delta)[0] >= 0
    assert step.delta[1] == pytest.approx(0.02)  # the repair moves along ∇F only
    assert step.multipliers is None


@pytest.mark.parametrize("solver", ["clarabel", "cvxpy"])
def test_step_does_not_depend_on_the_solves_before_it(solver, monkeypatch):
    """One Clarabel solver per shape is updated in place (CVXPY's warm start does the
    same), and update() keeps the equilibration of the problem it was built for; with it
    on (``equilibrate_enable=True``; CVXPY ``warm_start=True``; measured: this test fails)
    a step depended on which problem of that shape the process solved first, and the
    planner's trajectories on the tasks run before them."""
    rng = np.random.default_rng(3)
    first = random_instance(rng, 3, 2, scale=10.0)  # another scale: another equilibration
    later = random_instance(rng, 3, 2)
    steps = []
    for earlier in ((), (first,)):
        monkeypatch.setattr(module, "_WORKSPACES", module._Workspaces())  # a fresh process
        for desired, rows, max_step in (*earlier, later):
            step = keep_step(desired, rows, max_step=max_step, solver=solver)
        steps.append(step.delta)
    np.testing.assert_array_equal(steps[0], steps[1])
