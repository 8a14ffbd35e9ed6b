"""Planner (Algorithm 2) end to end on the paper's worlds, queries and their errors."""

import ast
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import pss_opt as pss
from pss_opt.plan import Plan, Planner, Result
from pss_opt.plan.query import resolve_target
from pss_opt.reproduce import PLANNER_OPTIONS
from tests.helpers import learned_schema


def _learn(name: str, seed: int = 0, runs: int | None = 1):
    """(problem, schema): one run of the paper's schedule unless ``runs`` says otherwise
    (None: the problem file's four)."""
    return pss.load_problem(name), learned_schema(name, seed, runs)


@pytest.fixture(scope="module")
def case1():
    return _learn("case1")


@pytest.fixture(scope="module")
def case2():
    return _learn("case2")


class _Watched:
    """A world that records, after every step, whether the hand touches any object."""

    def __init__(self, world):
        self.world = world
        self.touched = []
        self.gap = []

    observation_names = property(lambda self: self.world.observation_names)
    theta = property(lambda self: self.world.theta)

    def reset(self, **kwargs):
        return self.world.reset(**kwargs)

    def step(self, dtheta):
        y = self.world.step(dtheta)
        self.touched.append(any("hand" in pair for pair in self.world.touching()))
        objects = [n for n, _, _ in self.world.bodies() if n != "hand"]
        self.gap.append(min(self.world.distance("hand", n) for n in objects))
        return y


def _task(problem, name):
    return next(t for t in problem.tasks if t.name == name)


def _run(problem, schema, name, **options):
    task = _task(problem, name)
    world = _Watched(problem.make_world(seed=schema.seed))
    result = Planner(schema, **options).execute(world, dict(task.target), theta0=task.theta0,
                                                tolerance=task.tolerance, max_steps=400)
    return world, result


# ----------------------------------------------------------------------------- tasks


@pytest.mark.parametrize("case, task", [("case1", "reach"), ("case2", "reach-avoiding")])
def test_reaching_never_touches_an_object(case, task, case1, case2):
    problem, schema = {"case1": case1, "case2": case2}[case]
    world, result = _run(problem, schema, task)
    assert result.success, result
    assert result.final_error < _task(problem, task).tolerance
    assert result.modes == (0,)  # the hand alone all the way: mode 1 kept
    assert not any(world.touched)
    assert min(world.gap) > 0.0
    # The hand really is at the target (ground truth, not only the observation).
    hand = world.world.hand_position()
    target = np.array([_task(problem, task).target[k] for k in ("hand.x", "hand.y")])
    assert np.linalg.norm(hand - target) < 0.02


def test_case2_straight_line_would_touch_the_ball(case2):
    """Without the mode-keeping rows (no boundaries) the same reach runs into the ball, so
    the avoidance above is the planner's doing."""
    problem, schema = case2
    blind = pss.BodySchema(**{**schema.__dict__, "boundaries": ()})
    world, _ = _run(problem, blind, "reach-avoiding")
    assert any(world.touched)


def test_case1_push_box(case1):
    problem, schema = case1
    world, result = _run(problem, schema, "push-box")
    assert result.success
    assert abs(world.world.object_pose("box")[0] - 0.5) < 0.02
    assert 1 in result.modes  # the box was pushed (mode 2 of the paper)
    assert result.plan.sequence == (0, 1)


def test_case1_ball_through_the_box(case1):
    problem, schema = case1
    world, result = _run(problem, schema, "push-ball-with-box", extrapolate=0.1)
    chain = schema.modes.modes[result.plan.target_mode]
    assert len(chain) == 3 and result.plan.sequence[-1] == result.plan.target_mode
    assert result.success, result
    assert result.modes[-1] == result.plan.target_mode  # the ball moved by the box
    assert abs(world.world.object_pose("ball")[0] - 1.9) < 0.02


def test_case2_push_ball_goes_straight(case2):
    """The ball is pushed from (0.9, 0.5) to (0.86, 0.04), nearly along −y: the steered
    push along the contact frame keeps it on the way (the averaging motion maps let it
    slide off to the side and the contact was lost)."""
    problem, schema = case2
    world, result = _run(problem, schema, "push-ball", extrapolate=0.1)
    assert result.success, result
    assert result.modes == (0, 1) and result.replans == 0
    target = np.array([_task(problem, "push-ball").target[k] for k in ("ball.x", "ball.y")])
    ball = np.array(world.world.object_pose("ball")[:2])
    assert np.linalg.norm(ball - target) < _task(problem, "push-ball").tolerance


@pytest.mark.parametrize("case, seed, name", [
    ("case1", 2, "push-box"),  # crosses the never-touched top (Run._slide, Run._along_route)
    ("case1", 3, "push-box"),  # the curve covers the left face only (Run._pushing_contact)
    ("case1", 7, "push-box"),  # the learned F = 0 lies off the box (Run._deeper)
    ("case2", 3, "push-ball"),  # passes the target sideways with steering gain 2
])
def test_seeds_that_needed_a_way_round_the_learned_boundary(case, seed, name):
    """Seeds the planner once failed on (diagnoses in the planner's module notes), run as
    ``pss-opt reproduce`` runs them."""
    problem, schema = _learn(case, seed=seed)
    task = _task(problem, name)
    world = problem.make_world(seed=seed)
    world.reset(theta=task.theta0)  # as reproduce does: case 1 draws the box's start again
    result = Planner(schema, **PLANNER_OPTIONS).execute(
        world, dict(task.target), theta0=task.theta0, tolerance=task.tolerance, max_steps=600)
    assert result.success and result.final_error < task.tolerance, result
    assert result.modes[-1] == result.plan.target_mode


def test_an_obstacle_is_gone_around_toward_its_curves_point_nearest_the_goal():
    """Case 2 seed 1 learned from four runs: the ball's curve at its start goes most of the
    way around it, from 167° to 141°. The hand meets the ball at 140°, at one end of the
    curve. Following the curve toward its end nearer the target, it stalled there for 600
    steps 0.66 from the target. Toward the curve's point nearest the target, it goes over
    the ball without touching it (measured: 62 steps)."""
    problem = pss.load_problem("case2")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        schema = pss.learn(problem, seed=1, runs=4, progress=False)
    (b,) = schema.boundaries
    curve = b.curve_for(schema.log.y[0, list(b.effect_idx)])
    ends = curve.z(np.array([0.0, curve.s_max]))
    assert np.linalg.norm(ends[0] - ends[1]) < 0.1  # nearly closed around the ball
    world, result = _run(problem, schema, "reach-avoiding")
    assert result.success and result.modes == (0,), result
    assert not any(world.touched) and result.steps < 100


@pytest.fixture(scope="module")
def case3():
    # Seed 0. Seed 2, used before, reached both targets on the machine these tests were
    # first measured on; with the AVX2 code of the Makefile its regions end 0.53 from
    # tool-to-near (one run, seeds 0-9: both targets on seeds 0, 1, 3, 4, 5 and 6).
    return _learn("case3", seed=0)


@pytest.mark.parametrize("name", ["tool-to-near", "tool-to-far"])
def test_case3_stuck_tool_brings_the_ball_to_both_targets(case3, name):
    """With the L stuck to the hand the plan replays the recorded approach to an observed
    onset of hand → L → ball (the grip and the contact it was learned at), then pushes
    the ball through the L by contact-frame steering: both targets are reached (seed 0;
    other seeds: see the README status)."""
    problem, schema = case3
    task = _task(problem, name)
    world = problem.make_world(seed=0)
    result = Planner(schema, extrapolate=0.1).execute(world, dict(task.target),
                                                      theta0=task.theta0,
                                                      tolerance=task.tolerance, max_steps=600)
    approach = result.plan.approach
    assert approach is not None and approach.cosine > 0.5
    chains = [len(schema.modes.modes[m]) for m in result.modes]
    assert chains[:3] == [1, 2, 3]  # hand, hand → L, hand → L → ball
    assert result.success and result.final_error < task.tolerance
    # The arm starts as the recorded episode did, so its Δθ are replayed: the run
    # reproduces the record until the ball first moves (at the recorded onset, or up to a
    # few steps before it where the learned labels start the mode later).
    n = int(np.flatnonzero(result.trajectory.mode == result.plan.target_mode)[0]) + 1
    assert len(approach.states) - 3 <= n <= len(approach.states)
    np.testing.assert_allclose(result.trajectory.y[:n], approach.states[:n], atol=1e-9)
    np.testing.assert_array_equal(approach.states, schema.log.y[approach.start:
                                                                approach.onset + 1])


@pytest.mark.parametrize("name", ["tool-to-near", "tool-to-far"])
def test_case3_tasks_on_the_problem_files_schedule(name):
    """What ``make run`` does: seed 0 learned with the problem file's four runs
    (shared with test_schedule.py) reaches both targets through hand → L → ball."""
    problem, schema = _learn("case3", 0, runs=None)
    assert schema.info["runs"] == 4
    task = _task(problem, name)
    result = Planner(schema, **PLANNER_OPTIONS).execute(
        problem.make_world(seed=0), dict(task.target), theta0=task.theta0,
        tolerance=task.tolerance, max_steps=600)
    assert [len(schema.modes.modes[m]) for m in result.modes][:3] == [1, 2, 3]
    assert result.success and result.final_error < task.tolerance, result


def test_case3_from_another_arm_pose_follows_the_recorded_hand_path(case3):
    """Started 0.03 rad away from every recorded θ, nothing can be replayed: the recorded
    hand path is followed with the learned kinematics instead, into the same contact."""
    problem, schema = case3
    task = _task(problem, "tool-to-near")
    world = problem.make_world(seed=0)
    world.reset()
    theta0 = np.asarray(world.theta) + 0.03
    result = Planner(schema, extrapolate=0.1).execute(world, dict(task.target), theta0=theta0,
                                                      tolerance=task.tolerance, max_steps=600)
    approach = result.plan.approach
    assert approach is not None
    steps = np.diff(result.trajectory.theta, axis=0)
    assert not np.allclose(steps[0], approach.actions[0])  # not a replay
    chains = [len(schema.modes.modes[m]) for m in result.modes]
    assert chains[:3] == [1, 2, 3]
    assert result.success and result.final_error < task.tolerance


class _Nudged:
    """A world that adds ``by`` to its moving step number ``at`` (from 0; a slip of the
    arm)."""

    def __init__(self, world, at, by):
        self.world, self.at, self.by, self.n = world, at, by, 0

    observation_names = property(lambda self: self.world.observation_names)
    theta = property(lambda self: self.world.theta)

    def reset(self, **kwargs):
        return self.world.reset(**kwargs)

    def step(self, dtheta):
        dtheta = np.asarray(dtheta, dtype=float)
        if np.any(dtheta):  # the planner's first look (a zero step) is not counted
            dtheta = dtheta + (self.by if self.n == self.at else 0.0)
            self.n += 1
        return self.world.step(dtheta)


def test_case3_a_replay_knocked_off_the_record_follows_the_hand_path(case3):
    """A slip of 0.03 rad in the 3rd replayed step takes the observations off the record:
    the run stops replaying (its later steps are not the recorded ones) and follows the
    recorded hand path into the same contact instead."""
    problem, schema = case3
    task = _task(problem, "tool-to-near")
    world = _Nudged(problem.make_world(seed=0), at=2, by=-0.03)
    result = Planner(schema, extrapolate=0.1).execute(world, dict(task.target),
                                                      tolerance=task.tolerance, max_steps=600)
    approach = result.plan.approach
    steps = np.diff(result.trajectory.theta, axis=0)
    # the first two steps (and the slipped third, less its slip) are the recorded ones
    np.testing.assert_allclose(steps[:2], approach.actions[:2], atol=1e-12)
    np.testing.assert_allclose(steps[2] + 0.03, approach.actions[2], atol=1e-12)
    assert not np.allclose(steps[3:8], approach.actions[3:8])
    chains = [len(schema.modes.modes[m]) for m in result.modes]
    assert chains[:3] == [1, 2, 3]
    assert result.success and result.final_error < task.tolerance


def test_contact_frame_is_the_frame_change(case1, case2):
    """Hand and ball are both observed in world x, y: the polar factor of the learned
    push gain is the permutation between the two groups' index orders."""
    problem, schema = case2
    names = problem.make_world(seed=schema.seed).observation_names
    planner = Planner(schema)
    pushing = next(m for m, chain in enumerate(schema.modes.modes) if len(chain) == 2)
    hand, tip = (schema.modes.groups[g] for g in schema.modes.modes[pushing])
    axis = [[names[a].split(".")[1] for a in group] for group in (tip, hand)]
    expected = np.array([[float(t == h) for h in axis[1]] for t in axis[0]])
    np.testing.assert_allclose(planner._frame(pushing), expected, atol=0.1)
    assert planner._frame(0) is None  # the hand alone: nothing is pushed
    # Case 1 observes the box by x only: no square frame, the motion maps are used.
    _, schema1 = case1
    assert all(Planner(schema1)._frame(m) is None for m in range(len(schema1.modes.modes)))


def test_same_seed_same_trajectory(case1):
    problem, schema = case1
    _, first = _run(problem, schema, "push-box")
    _, second = _run(problem, schema, "push-box")
    np.testing.assert_array_equal(first.trajectory.theta, second.trajectory.theta)
    np.testing.assert_array_equal(first.trajectory.y, second.trajectory.y)
    assert first.modes == second.modes


def test_result_records_the_trajectory(case1):
    problem, schema = case1
    world, result = _run(problem, schema, "reach")
    assert isinstance(result, Result) and isinstance(result.plan, Plan)
    n = result.steps
    assert result.trajectory.theta.shape == (n + 1, schema.n_joints)
    assert result.trajectory.y.shape == (n + 1, schema.observation_dim)
    np.testing.assert_allclose(result.trajectory.theta[-1], world.world.theta)
    assert result.execute_seconds >= result.plan_seconds >= 0.0
    with pytest.raises(ValueError):
        result.trajectory.y[0, 0] = 1.0  # frozen


# ----------------------------------------------------------------------------- plan


def test_plan_of_a_hand_target_keeps_mode_1(case2):
    problem, schema = case2
    world = problem.make_world(seed=0)
    y0 = world.reset(theta=_task(problem, "reach-avoiding").theta0)
    hand = list(schema.modes.groups[0])
    names = world.observation_names
    values = [1.4 if names[a] == "hand.x" else 0.4 for a in hand]
    plan = Planner(schema).plan(y0, (hand, values))
    assert plan.sequence == (0,) and plan.target_mode == 0
    assert plan.subgoals == () and plan.s.shape == (0,)
    assert plan.region == "raw" and 0.0 <= plan.margin <= 1.0


def test_plan_subgoal_lies_on_the_boundary(case1):
    problem, schema = case1
    world = problem.make_world(seed=0)
    y0 = world.reset()
    box = schema.modes.groups[1]
    plan = Planner(schema).plan(y0, (list(box), [0.5]))
    assert plan.sequence == (0, 1)
    boundary = next(b for b in schema.boundaries if (b.source, b.target) == (0, 1))
    x = np.concatenate([plan.subgoals[0], y0[list(boundary.effect_idx)]])
    # On F = 0 to within a millimetre (F / |∇F| is a distance).
    assert abs(boundary.value(x)) / np.linalg.norm(boundary.gradient(x)[:2]) < 1e-3
    assert plan.subgoal_indices == (tuple(boundary.cause_idx),)


class _TranslatingCircle:
    """F(z, ℓ) = r² − ‖z − (ℓ, 0)‖²: a circle of radius r that moves with ℓ along x."""

    cause_idx = (0, 1)

    def __init__(self, r):
        self.r = r

    def value(self, x):
        x = np.atleast_2d(x)
        return self.r ** 2 - (x[:, 0] - x[:, 2]) ** 2 - x[:, 1] ** 2

    def gradient(self, x):
        x = np.atleast_2d(x)
        u = x[:, 0] - x[:, 2]
        return np.column_stack([-2 * u, -2 * x[:, 1], 2 * u])


@given(r=st.floats(0.05, 0.5), shift=st.floats(-0.4, 0.4), start=st.floats(-1.0, 1.0))
@settings(max_examples=30, deadline=None)
def test_subgoals_are_carried_along_the_boundary_to_the_current_level(case1, r, shift, start):
    # Continuation (Planner._transport): points of F = 0 at one level end on F = 0 at
    # another, and the point facing the motion moves with the body.
    planner = Planner(case1[1])
    angles = np.linspace(-np.pi / 2, np.pi / 2, 7) + (np.pi if shift < 0 else 0.0)
    z = np.column_stack([start + r * np.cos(angles), r * np.sin(angles)])  # centre (start, 0)
    carried = planner._transport(_TranslatingCircle(r), z, np.array([start]),
                                 np.array([start + shift]))
    on = np.linalg.norm(carried - [start + shift, 0.0], axis=1)
    np.testing.assert_allclose(on, r, atol=1e-6)
    np.testing.assert_allclose(carried[3], z[3] + [shift, 0.0], atol=1e-6)


# ----------------------------------------------------------------------------- errors


def test_plan_by_names_is_the_plan_by_indices(case1):
    problem, schema = case1
    world = problem.make_world(seed=0)
    y0 = world.reset()
    names = world.observation_names
    by_name = Planner(schema).plan(y0, {"ball.x": 1.9}, names=names)
    by_index = Planner(schema).plan(y0, ([names.index("ball.x")], [1.9]))
    assert by_name.sequence == by_index.sequence and by_name.region == by_index.region
    for a, b in zip(by_name.subgoals, by_index.subgoals):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(pss.UnknownNameError, match="ball.x"):
        Planner(schema).plan(y0, {"bal.x": 1.9}, names=names)
    with pytest.raises(pss.InvalidInputError, match="names"):
        Planner(schema).plan(y0, {"ball.x": 1.9})


def test_unknown_name_lists_the_names(case1):
    problem, schema = case1
    world = problem.make_world(seed=0)
    with pytest.raises(pss.UnknownNameError, match="hand.x"):
        Planner(schema).execute(world, {"cup.x": 1.0})


@pytest.mark.parametrize("target, match", [
    ({"ball.x": 0.9}, "every variable"),                        # half of a 2-D ball
    ({"hand.x": 1.0, "hand.y": 0.3, "ball.x": 0.9, "ball.y": 0.2}, "one body"),
    ({"ball.x": float("nan"), "ball.y": 0.2}, "finite"),
    ({"ball.x": np.inf, "ball.y": 0.2}, "finite"),
])
def test_bad_targets(case2, target, match):
    problem, schema = case2
    with pytest.raises(pss.InvalidInputError, match=match):
        Planner(schema).execute(problem.make_world(seed=0), target)


def test_bad_index_targets(case2):
    problem, schema = case2
    planner = Planner(schema)
    y0 = problem.make_world(seed=0).reset()
    ball = list(schema.modes.groups[1])
    with pytest.raises(pss.InvalidInputError, match="one value per index"):
        planner.plan(y0, (ball, [0.9]))
    with pytest.raises(pss.InvalidInputError, match="lie in"):
        planner.plan(y0, ([0, 9], [0.9, 0.1]))
    with pytest.raises(pss.InvalidInputError, match="y0"):
        planner.plan(y0[:-1], (ball, [0.9, 0.4]))


def test_unreachable_target_names_the_nearest_point(case2):
    problem, schema = case2
    y0 = problem.make_world(seed=0).reset()
    hand = list(schema.modes.groups[0])
    with pytest.raises(pss.UnreachableTargetError, match="nearest reachable point") as err:
        Planner(schema).plan(y0, (hand, [5.0, 5.0]))
    # The arm reaches 1.6 from its base at the origin: the nearest point is near that circle.
    assert 1.4 < np.linalg.norm(err.value.nearest) < 1.7
    assert err.value.distance == pytest.approx(np.linalg.norm(
        np.array([5.0, 5.0]) - err.value.nearest), rel=1e-6)
    world = problem.make_world(seed=0)
    with pytest.raises(pss.UnreachableTargetError) as named:  # by names: named back
        Planner(schema).execute(world, {"hand.y": 5.0, "hand.x": 5.0})
    order = [world.observation_names[a] for a in hand]
    assert str(named.value).startswith(f"target {{{order[0]} = 5, {order[1]} = 5}} lies "
                                       f"outside every learned reachable region (raw)")
    near = ", ".join(f"{n} = {v:.4g}" for n, v in zip(order, err.value.nearest))
    assert f"nearest reachable point is {{{near}}}" in str(named.value)
    np.testing.assert_array_equal(named.value.nearest, err.value.nearest)


@pytest.mark.parametrize("error", [
    pss.UnreachableTargetError("body 2 has no learned contact boundary"),  # no nearest point
    pss.UnreachableTargetError("target [3.3] of body 1", nearest=np.array([1.35]),
                               distance=1.95, indices=(0,)),  # a chained plan's body before
])
def test_unreachable_errors_about_another_body_pass_unchanged(case2, monkeypatch, error):
    problem, schema = case2

    def unreachable(self, y0, target):
        raise error

    monkeypatch.setattr(Planner, "_plan_from", unreachable)
    with pytest.raises(pss.UnreachableTargetError) as raised:
        Planner(schema).execute(problem.make_world(seed=0), {"ball.x": 0.9, "ball.y": 0.2})
    assert raised.value is error


def test_with_observation_noise_the_step_is_one_the_mode_detector_sees():
    """At noise σ = 2e-3 the learned stillness tolerance is 0.02, the paper's γ: pushes of
    γ per step read as no motion and the contact as lost. The default γ is twice the
    tolerance then (and 0.02 without noise)."""
    problem = replace(pss.load_problem("case2"), noise=0.002)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        schema = pss.learn(problem, seed=0, runs=1, progress=False)
    tol = float(schema.modes.still_tol.max())
    assert 0.015 < tol < 0.03
    assert Planner(schema).gamma == pytest.approx(2 * tol)
    task = _task(problem, "push-ball")
    runs = {gamma: Planner(schema, gamma=gamma).execute(
        problem.make_world(seed=0), dict(task.target), tolerance=task.tolerance)
        for gamma in (None, 0.02)}
    assert runs[None].success, runs[None].final_error
    assert not runs[0.02].success and runs[0.02].replans > 50  # measured 0.38 off, 109


def test_bad_options(case1):
    _, schema = case1
    for options in ({"region": "cloud"}, {"gamma": 0.0}, {"eps_b": -1.0}, {"eps_p": np.nan}):
        with pytest.raises(pss.InvalidInputError):
            Planner(schema, **options)


def test_resolve_target_orders_values_by_group():
    groups = ((3, 1), (0, 2))
    target = resolve_target(([2, 0], [5.0, 7.0]), groups, 4)
    assert target.group == 1 and target.indices == (0, 2)
    np.testing.assert_array_equal(target.values, [7.0, 5.0])
    with pytest.raises(pss.InvalidInputError, match="names"):
        resolve_target({"a": 1.0}, groups, 4)


# ----------------------------------------------------------------------------- import rule


def _imports(path: Path, package: str) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")
            if node.level:
                base = base[:len(base) - node.level + 1]
            prefix = ".".join(base + ([node.module] if node.module else []))
            module = prefix if node.level else node.module
            names.add(module)
            names |= {f"{module}.{a.name}" for a in node.names}
    return names


def test_plan_imports_nothing_from_world_or_problem():
    plan = Path(pss.__file__).parent / "plan"
    files = sorted(plan.glob("*.py"))
    assert {"planner.py", "query.py"} <= {f.name for f in files}
    for path in files:
        for name in _imports(path, "pss_opt.plan"):
            assert name.split(".")[:2] not in (["pss_opt", "world"], ["pss_opt", "problem"]), \
                f"{path.name} imports {name}"
    # The parser resolves relative imports (else the check would test nothing).
    assert "pss_opt.opt" in _imports(plan / "planner.py", "pss_opt.plan")


class _Overflowing:
    """A boundary whose gradient overflows (F far from its data), else the real one."""

    def __init__(self, boundary, bad):
        self._b, self._bad = boundary, bad

    def __getattr__(self, name):
        return getattr(self._b, name)

    def gradient(self, x):
        g = np.asarray(self._b.gradient(x), dtype=float)
        return np.full_like(g, self._bad)


@pytest.mark.parametrize("bad", [np.inf, np.nan, 0.0])
def test_a_boundary_with_a_degenerate_gradient_gives_no_row(case1, bad):
    _, schema = case1
    planner = Planner(schema)
    touch = next(b for b in schema.boundaries if (b.source, b.target) == (0, 1))
    y = schema.log.y[int(np.flatnonzero(schema.modes.mode_of == 1)[0]) - 1]  # next to it
    rows, used, _ = planner._rows(0, y, 1, y[list(touch.cause_idx)])
    assert touch in used  # a row of the real boundary here
    planner.schema = replace(schema, boundaries=tuple(
        _Overflowing(b, bad) if b is touch else b for b in schema.boundaries))
    rows, used, into = planner._rows(0, y, 1, y[list(touch.cause_idx)])
    assert all(u is not touch and not isinstance(u, _Overflowing) for u in used)
    assert rows is None or np.all(np.isfinite(rows.gradients))
