"""Learning and planning on worlds that are not the paper's: problem files a user writes."""

import warnings

import numpy as np
import pytest

import pss_opt as pss

_HEAD = """
plane = "horizontal"
noise = 0.0
[arm]
urdf = "planar_2link.urdf"
base = [0.0, 0.0]
theta0 = [1.3464, -1.3744]
lower = [-0.5, -2.9]
upper = [3.0, -0.05]
max_step = 0.05
[hand]
shape = "circle"
radius = 0.05
[schedule]
reset_interval = 100
[[schedule.stages]]
kind = "babble"
steps = 3000
[[schedule.stages]]
kind = "explore"
depth = 2
steps = 1000
reset_interval = 50
"""

BOX = 'name = "box"' + _HEAD + """
[[objects]]
name = "box"
shape = "box"
size = [0.2, 0.2]
start = [0.9, 0.5, 0.3]
[[tasks]]
name = "push-box"
target = { "box.x" = 0.8, "box.y" = 0.35 }
tolerance = 0.02
"""

TWO_BALLS = 'name = "two-balls"' + _HEAD + """
[[objects]]
name = "a"
shape = "circle"
radius = 0.1
start = [0.9, 0.5]
[[objects]]
name = "b"
shape = "circle"
radius = 0.08
start = [0.3, 1.1]
[[tasks]]
name = "push-a"
target = { "a.x" = 0.8, "a.y" = 0.3 }
tolerance = 0.03
"""


def _learned(tmp_path, text: str, seed: int):
    path = tmp_path / "world.toml"
    path.write_text(text)
    problem = pss.load_problem(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return problem, pss.learn(problem, seed=seed, runs=1, progress=False)


def _run(problem, schema, seed: int):
    task = problem.tasks[0]
    world = problem.make_world(seed=seed)
    result = pss.Planner(schema).execute(world, target=dict(task.target),
                                         tolerance=task.tolerance)
    names = world.observation_names
    body = [names.index(n) for n in task.target]
    goal = np.array(list(task.target.values()))
    return result, np.linalg.norm(result.trajectory.y[:, body] - goal, axis=1), world


@pytest.mark.parametrize("seed", [2, 5])
def test_a_box_free_in_the_plane_is_pushed_by_its_position(tmp_path, seed):
    """A box is only ever translated by pushes: its angle is observed but joins no group,
    and its target is its x and y (the problem file may not name the angle). Seed 5
    regains a lost contact from a subgoal just under γ away, behind the hand: the go-in
    step's floor gets it there (it crept in by 0.3 mm steps and stopped, final error
    0.057; now 300 steps)."""
    problem, schema = _learned(tmp_path, BOX, seed=seed)
    result, error, world = _run(problem, schema, seed=seed)
    groups = [{world.observation_names[i] for i in g} for g in schema.modes.groups]
    assert groups == [{"hand.x", "hand.y"}, {"box.x", "box.y"}]
    assert result.success and result.modes[:2] == (0, 1), (result.final_error, result.modes)
    assert world.object_pose("box")[2] == pytest.approx(0.3)  # never rotated
    assert error[-1] < 0.02


def test_a_push_that_takes_the_body_away_is_given_up(tmp_path):
    """Seed 0 pushes ball a past the target: the hand, steered by where the ball went,
    had kept pushing it away (final error 1.14 after 600 steps, the ball 1.4 m off).
    Now a push whose last step moved the body away from its goal is not steered by
    it: the hand leaves that contact and a new plan pushes from another side."""
    problem, schema = _learned(tmp_path, TWO_BALLS, seed=0)
    result, error, _ = _run(problem, schema, seed=0)
    assert result.success and result.replans >= 1, (result.final_error, result.modes)
    assert error.max() < 0.3, error.max()  # measured 0.22 (the start); 1.42 before
