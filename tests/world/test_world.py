"""The contact world against hand-computed geometry."""

import itertools

import numpy as np
import pytest

import pss_opt as pss
from tests.helpers import coordinate, ik2, move_hand, planar_fk

CASES = ("case1", "case2", "case3")


@pytest.fixture(scope="module")
def problems():
    return {name: pss.load_problem(name) for name in CASES}


def babble(world, steps, seed, *, reset_every=100, hook=None):
    """Random joint targets approached at the maximum step (explores the workspace)."""
    rng = np.random.default_rng(seed)
    target = None
    ys = []
    for k in range(steps):
        if k % reset_every == 0:
            ys.append(world.reset())
            target = None
        if target is None or k % 40 == 0:
            target = rng.uniform(world.arm.lower, world.arm.upper)
        before = world.true_observation()
        ys.append(world.step(target - world.theta))
        if hook is not None:
            hook(world, before)
    return np.array(ys)


@pytest.mark.parametrize("case", CASES)
def test_hand_is_pinocchio_forward_kinematics(problems, case):
    world = problems[case].make_world(seed=1)
    lengths = world.arm.link_lengths
    rng = np.random.default_rng(0)
    for _ in range(30):
        world.step(rng.uniform(-1, 1, world.n_joints))
        expected = planar_fk(world.theta, lengths, world.arm.base)
        np.testing.assert_allclose(world.hand_position(), expected, atol=1e-12)
        y = world.true_observation()
        hand = [y[world.observation_names.index(n)] for n in ("hand.x", "hand.y")]
        np.testing.assert_allclose(hand, expected, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_objects_stay_still_unless_touched(problems, case):
    """An object moves only in a step in which some other body came within the step's
    sweep of it, and after every step nothing interpenetrates."""
    world = problems[case].make_world(seed=0)
    names = ["hand", *(o.name for o in problems[case].objects)]
    lever = world.arm.reach + 1.0  # bound on how far any point of a moving body travels per rad
    moved_steps = []
    state = {}

    def gaps(w):
        return {(a, b): w.distance(a, b) for a, b in itertools.permutations(names, 2)
                if {a, b} != {"hand", w.attached}}

    def before(w):
        state.update(theta=w.theta, attached=w.attached, gaps=gaps(w),
                     pose={n: w.object_pose(n) for n in names[1:]})

    def after(w, y):
        sweep = np.abs(w.theta - state["theta"]).sum() * lever
        now = gaps(w)
        for name in names[1:]:
            if np.any(w.object_pose(name) != state["pose"][name]):
                moved_steps.append(name)
                if name == w.attached and state["attached"] == name:
                    continue  # a stuck tool moves with the hand
                assert any(state["gaps"][(other, name)] <= sweep + 1e-9 for other in names
                           if (other, name) in state["gaps"]), name
        assert min(now.values(), default=0.0) >= -1e-6
        before(w)

    rng = np.random.default_rng(3)
    for k in range(30):
        if k % 6 == 0:
            world.reset()
        before(world)
        target = rng.uniform(world.arm.lower, world.arm.upper)
        for _ in range(80):  # the floor may stop the arm short of its target
            after(world, world.step(target - world.theta))
    assert moved_steps, "the hand never touched an object: the check above tested nothing"


def test_case1_box_moves_along_the_floor_by_the_minimal_displacement(problems):
    world = problems["case1"].make_world(seed=0)
    world.reset(seed=5)
    box = world.object_pose("box")
    half = problems["case1"].objects[0].shape.size[0] / 2
    r = problems["case1"].hand.radius
    height = box[1]
    move_hand(world, [box[0] - half - r - 0.05, height])  # beside the box, at its centre height
    np.testing.assert_array_equal(world.object_pose("box"), box)  # not yet touched

    def check(w, y):
        pose = w.object_pose("box")
        assert pose[1] == box[1] and pose[2] == 0.0  # on the floor line, never rotated
        if pose[0] != box[0]:
            # Minimal displacement: hand and box just touch, they are not pushed apart.
            assert pose[0] - half - r - w.hand_position()[0] == pytest.approx(0.0, abs=1e-6)

    move_hand(world, [box[0] - half - r + 0.2, height], record=check)
    assert world.object_pose("box")[0] == pytest.approx(box[0] + 0.2, abs=1e-6)
    assert world.distance("hand", "box") == pytest.approx(0.0, abs=1e-6)


def test_case1_hand_pushing_down_on_the_box_is_stopped_by_the_floor(problems):
    world = problems["case1"].make_world(seed=0)
    box = world.object_pose("box")
    move_hand(world, [box[0], 0.45])
    move_hand(world, [box[0], 0.20])  # straight down onto the box top
    np.testing.assert_array_equal(world.object_pose("box"), box)
    assert world.distance("hand", "box") >= -1e-6


def test_case1_box_pushes_the_ball_chain(problems):
    world = problems["case1"].make_world(seed=0)
    prob = problems["case1"]
    half = prob.objects[0].shape.size[0] / 2
    r, rb = prob.hand.radius, prob.objects[1].shape.radius
    box = world.object_pose("box")
    move_hand(world, [box[0] - half - r - 0.05, 0.2])
    move_hand(world, [1.9 - rb - 2 * half - r, 0.2])  # the box's far side reaches x = 1.8
    ball = world.object_pose("ball")
    assert ball[0] == pytest.approx(1.9, abs=1e-5)
    assert ball[1] == pytest.approx(prob.floor + rb)
    # Chain: hand touches box, box touches ball, nothing interpenetrates.
    assert world.touching() >= {frozenset({"hand", "box"}), frozenset({"box", "ball"})}
    assert world.distance("box", "ball") == pytest.approx(0.0, abs=1e-6)


def test_case2_ball_moves_in_2d_and_never_overlaps_the_hand(problems):
    world = problems["case2"].make_world(seed=0)
    prob = problems["case2"]
    clearance = prob.hand.radius + prob.objects[0].shape.radius
    starts = []

    def check(w, before):
        ball = w.object_pose("ball")[:2]
        assert np.linalg.norm(w.hand_position() - ball) >= clearance - 1e-9
        starts.append(ball)

    babble(world, 3000, seed=1, hook=check)
    moved = np.array(starts) - np.asarray(prob.objects[0].start[:2])
    assert np.ptp(moved[:, 0]) > 0.05 and np.ptp(moved[:, 1]) > 0.05  # moved in x and y


def test_case2_push_is_the_minimal_displacement_along_the_centre_line(problems):
    world = problems["case2"].make_world(seed=0)
    prob = problems["case2"]
    ball0 = np.asarray(prob.objects[0].start[:2])
    clearance = prob.hand.radius + prob.objects[0].shape.radius
    move_hand(world, ball0 + [0.0, clearance + 0.05])
    move_hand(world, ball0 + [0.0, clearance - 0.1])  # push straight down by 0.1
    np.testing.assert_allclose(world.object_pose("ball")[:2], ball0 - [0.0, 0.1], atol=1e-7)


def test_case3_tool_sticks_keeps_its_relative_pose_and_pushes_the_ball(problems):
    from pss_opt.world.world import _relative

    world = problems["case3"].make_world(seed=0)
    tool0 = world.object_pose("tool")
    # Touch the middle of the handle (it lies along -x from the corner at angle 0).
    move_hand(world, tool0[:2] + [-0.3, -0.1])
    assert world.attached is None
    move_hand(world, tool0[:2] + [-0.3, 0.0])
    assert world.attached == "tool"
    assert world.distance("hand", "tool") >= -1e-6  # the pivot resolved the interference

    # Babble with resets: while stuck, the tool keeps its pose in the tip frame; the ball
    # moves only when the tool touches it.
    rng = np.random.default_rng(0)
    ball_moves, rel = 0, None
    for k in range(6000):
        if k % 100 == 0:
            world.reset()
            rel = None
        if k % 20 == 0:
            target = rng.uniform(world.arm.lower, world.arm.upper)
        ball, theta = world.object_pose("ball"), world.theta
        world.step(target - world.theta)
        sweep = np.abs(world.theta - theta).sum() * (world.arm.reach + 1.0)
        if world.attached:
            now = _relative(world.arm.tip_pose(world.theta), world.object_pose("tool"))
            rel = now if rel is None else rel
            np.testing.assert_allclose(now, rel, atol=1e-9)
        if np.any(world.object_pose("ball") != ball):
            ball_moves += 1
            assert world.attached == "tool"
            assert world.distance("tool", "ball") <= sweep  # touched during this step
        assert world.distance("tool", "ball") >= -1e-6
    assert ball_moves > 10, "the tool never pushed the ball"


def test_case3_tool_angle_is_continuous(problems):
    world = problems["case3"].make_world(seed=0)
    tool0 = world.object_pose("tool")
    move_hand(world, tool0[:2] + [-0.3, -0.1])
    move_hand(world, tool0[:2] + [-0.3, 0.0])
    angles = []
    for _ in range(200):
        world.step(np.array([0.05, 0.0]))
        angles.append(world.object_pose("tool")[2])
    assert np.max(np.abs(np.diff(angles))) < 0.051


def test_targets_needing_the_chain_are_out_of_the_hands_direct_reach(problems):
    """Sample the hand's reachable set: it can never touch the balls of case 1 and case 3,
    so case 1 task 3 (ball at 1.9) and case 3's tasks need a tool in the chain."""
    for case, ball_at in (("case1", [(1.6, 0.1), (1.9, 0.1)]), ("case3", [(1.85, 0.45)])):
        prob = problems[case]
        world = prob.make_world(seed=0)
        grids = [np.linspace(lo, hi, 240) for lo, hi in zip(world.arm.lower, world.arm.upper)]
        thetas = np.array(list(itertools.product(*grids)))
        lengths = world.arm.link_lengths
        angles = np.cumsum(thetas, axis=1)
        hands = world.arm.base + np.c_[(lengths * np.cos(angles)).sum(1),
                                       (lengths * np.sin(angles)).sum(1)]
        ball = next(o for o in prob.objects if o.name == "ball")
        contact = prob.hand.radius + ball.shape.radius
        for centre in ball_at:
            gap = np.linalg.norm(hands - centre, axis=1).min() - contact
            assert gap > 0.02, (case, centre, gap)
        # ... while the targets themselves and the tool are within the hand's reach.
        for task in prob.tasks:
            point = [task.target.get("ball.x", task.target.get("hand.x")),
                     task.target.get("ball.y", prob.floor if prob.floor is not None else 0.0)]
            if case == "case3":
                assert np.linalg.norm(hands - point, axis=1).min() < 0.05


def test_case1_box_can_carry_the_ball_to_the_task_target(problems):
    """The chain is enough: with the box in between, x = 1.9 is reachable (margin > 5 cm)."""
    prob = problems["case1"]
    world = prob.make_world(seed=0)
    half_w, height = (s / 2 for s in prob.objects[0].shape.size)
    hand_x = 1.9 - prob.objects[1].shape.radius - 2 * half_w - prob.hand.radius
    hand = np.array([hand_x, prob.floor + height])
    assert np.linalg.norm(hand - world.arm.base) < world.arm.reach - 0.05


@pytest.mark.parametrize("case", CASES)
def test_determinism_same_seed_same_observations(problems, case):
    a = babble(problems[case].make_world(seed=4), 400, seed=9)
    b = babble(problems[case].make_world(seed=4), 400, seed=9)
    np.testing.assert_array_equal(a, b)


def test_noise_is_seeded_and_gaussian(problems):
    from dataclasses import replace

    prob = replace(problems["case2"], noise=1e-3)
    ys = np.array([prob.make_world(seed=s).reset() for s in range(300)])
    truth = prob.make_world(seed=0).true_observation()
    w0 = prob.make_world(seed=0)
    again = prob.make_world(seed=0)
    np.testing.assert_array_equal(w0.reset(seed=3), again.reset(seed=3))
    # Different seeds permute differently; compare sorted per-sample to avoid the order.
    resid = np.sort(ys, axis=1) - np.sort(truth)
    assert 0.5e-3 < resid.std() < 1.5e-3


def test_reset_seeds_a_family_of_streams(problems):
    """``reset(seed=(s, r))``: start poses and noise from streams of their own (what
    ``pss.learn`` gives its run r), the same on every call; ``(s,)`` is ``s``."""
    from dataclasses import replace

    world = replace(problems["case1"], noise=1e-3).make_world(seed=0)
    a, box = world.reset(seed=(3, 1)), world.object_pose("box")  # box start: a range
    np.testing.assert_array_equal(a, world.reset(seed=(3, 1)))
    np.testing.assert_array_equal(world.object_pose("box"), box)
    np.testing.assert_array_equal(world.reset(seed=3), world.reset(seed=(3,)))
    for seed in (3, (3, 2), (1, 3)):
        assert not np.array_equal(a, world.reset(seed=seed))
        assert world.object_pose("box")[0] != box[0]


@pytest.mark.parametrize("seed", [-1, (1, -2), (), 1.5, True, "3", (1, True), [None]])
def test_reset_rejects_bad_seeds(problems, seed):
    with pytest.raises(pss.PssError, match="seed must be a non-negative int or a tuple"):
        problems["case2"].make_world(seed=0).reset(seed=seed)


@pytest.mark.parametrize("case", CASES)
def test_permutation_changes_with_seed_and_names_follow_it(problems, case):
    prob = problems[case]
    perms = {tuple(prob.make_world(seed=s).permutation) for s in range(8)}
    assert len(perms) > 1
    for seed in (0, 1, 2):
        world = prob.make_world(seed=seed)
        y = world.true_observation()
        hand = world.hand_position()
        assert y[world.observation_names.index("hand.x")] == hand[0]
        assert y[world.observation_names.index("hand.y")] == hand[1]
        for obj in prob.objects:
            pose = world.object_pose(obj.name)
            assert coordinate(world, f"{obj.name}.x") == pose[0]
        assert sorted(world.observation_names) == sorted(prob.observation_names)
        groups = world.true_groups()
        assert sorted(i for g in groups for i in g) == list(range(world.observation_dim))
        assert {world.observation_names[i] for i in groups[0]} == {"hand.x", "hand.y"}


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [0.1], [0.1, 0.2, 0.3], "ab"])
def test_bad_actions_raise_pss_error(problems, bad):
    world = problems["case2"].make_world(seed=0)
    before = world.true_observation()
    with pytest.raises(pss.PssError, match="dtheta"):
        world.step(bad)
    np.testing.assert_array_equal(world.true_observation(), before)  # nothing was changed


def test_actions_are_clipped_to_max_step_and_joint_limits(problems):
    world = problems["case2"].make_world(seed=0)
    theta = world.theta
    world.step([1.0, -1.0])
    np.testing.assert_allclose(world.theta - theta, [0.05, -0.05])
    for _ in range(200):
        world.step([0.0, 1.0])
    assert world.theta[1] == pytest.approx(world.arm.upper[1])


def test_task_start_configurations_are_the_papers(problems):
    tasks = {t.name: t for t in problems["case2"].tasks}
    np.testing.assert_allclose(tasks["reach-avoiding"].theta0, [5 / 7 * np.pi, -5 / 8 * np.pi],
                               atol=1e-4)
    np.testing.assert_allclose(tasks["push-ball"].theta0, [3 / 7 * np.pi, -7 / 16 * np.pi],
                               atol=1e-4)
    world = problems["case2"].make_world(seed=0)
    world.reset(theta=tasks["reach-avoiding"].theta0)
    # Task 1's straight line to the target passes through the ball: reaching means avoiding.
    start, goal = world.hand_position(), np.array([1.4, 0.4])
    ball = world.object_pose("ball")[:2]
    s = np.clip((ball - start) @ (goal - start) / np.sum((goal - start) ** 2), 0, 1)
    clearance = problems["case2"].hand.radius + problems["case2"].objects[0].shape.radius
    assert np.linalg.norm(start + s * (goal - start) - ball) < clearance


def test_ik_helper_round_trip():
    l1 = l2 = 0.8
    theta = ik2([0.9, 0.4], [0.0, 0.0], l1, l2)
    np.testing.assert_allclose(planar_fk(theta, np.array([l1, l2])), [0.9, 0.4], atol=1e-12)
