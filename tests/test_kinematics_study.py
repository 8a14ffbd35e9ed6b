"""Error maps and learning curves of the learned kinematics (pss_opt.kinematics_study)."""

from __future__ import annotations

import warnings

import matplotlib
import numpy as np
import pytest
from scipy.spatial import cKDTree

import pss_opt as pss
from pss_opt import kinematics_study as ks
from pss_opt.errors import PssError

matplotlib.use("Agg")


@pytest.fixture(scope="module")
def problem():
    return pss.load_problem("case1")


@pytest.fixture(scope="module")
def schema(problem):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pss.learn(problem, seed=0, runs=1, progress=False)


def test_last_point_of_the_learning_curve_is_the_validation_report(schema, problem):
    total = schema.log.steps
    curve = ks.learning_curve(schema, problem, steps=[200, 1000, total], n=300, seed=4)
    report = pss.validate.kinematics(schema, problem, n=300, seed=4)
    # the full log refitted with kinematics_map is the schema's own map, on the same draws
    assert curve.forward_rms[-1] == pytest.approx(report.forward_rms, rel=1e-10)
    assert curve.forward_max[-1] == pytest.approx(report.forward_max, rel=1e-10)
    assert curve.steps.tolist() == [200, 1000, total]
    assert curve.samples[-1] == len(schema.log)
    prefix_steps = np.cumsum(~schema.log.starts)
    assert [prefix_steps[s - 1] for s in curve.samples] == curve.steps.tolist()


def test_error_falls_as_exploration_covers_the_workspace(schema, problem):
    curve = ks.learning_curve(schema, problem, n=400)
    assert np.all(np.diff(curve.coverage) >= 0) and curve.coverage[-1] > 0.9
    assert curve.forward_rms[-1] < 0.1 * curve.forward_rms[0]
    assert curve.jacobian_rms[-1] < 0.5 * curve.jacobian_rms[0]
    assert curve.forward_rms[-1] < 0.01  # under a centimetre over the explored region
    assert curve.jacobian_rms[-1] < 0.2


def test_theta_map_is_masked_to_the_explored_region(schema, problem):
    emap = ks.error_map(schema, problem, space="theta", resolution=30)
    assert emap.forward.shape == emap.jacobian.shape == (30, 30)
    world = problem.make_world(seed=schema.seed)
    grid = np.stack(np.meshgrid(emap.x, emap.y), axis=-1).reshape(-1, 2)
    near = cKDTree(schema.log.theta).query(grid)[0] <= world.max_step
    assert np.array_equal(emap.explored.ravel(), near)
    assert 0 < near.mean() < 1
    assert np.all(emap.forward[emap.explored] >= 0)
    # Spot check one explored cell against Pinocchio directly.
    cell = int(np.flatnonzero(near)[len(np.flatnonzero(near)) // 2])
    theta = grid[cell]
    xy = ks.hand_columns(schema, world)
    expected = np.linalg.norm(schema.kinematics.predict(theta)[xy] - world.arm.hand(theta))
    assert emap.forward.ravel()[cell] == pytest.approx(expected, rel=1e-9)


def test_hand_map_covers_the_reached_workspace(schema, problem):
    emap = ks.error_map(schema, problem, space="hand", resolution=20, n=1500)
    assert emap.forward.shape == (20, 20) and 0 < emap.explored.mean() < 1
    finite = emap.forward[emap.explored]
    assert np.all(finite >= 0) and np.median(finite) < 0.01
    assert np.array_equal(np.isfinite(emap.jacobian), emap.explored)
    ax = emap.plot(quantity="jacobian")
    assert ax.get_xlabel() == "hand x [m]"


def test_bad_arguments(schema, problem):
    with pytest.raises(PssError):
        ks.error_map(schema, problem, space="cartesian")
    with pytest.raises(PssError):
        ks.error_map(schema, problem, resolution=1)
    with pytest.raises(PssError):
        ks.learning_curve(schema, problem, steps=[0, 10])
    with pytest.raises(PssError):
        ks.learning_curve(schema, problem, steps=[schema.log.steps + 1])
    with pytest.raises(PssError):
        ks.error_map(schema, pss.load_problem("case3"))  # another problem's world
