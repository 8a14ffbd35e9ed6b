"""Learned kinematics against Pinocchio (pss_opt.validate.kinematics)."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest

import pss_opt as pss
from pss_opt import validate
from pss_opt.errors import InvalidInputError
from pss_opt.learn.modes import find_modes
from pss_opt.learn.motion_map import MotionMap
from pss_opt.learn.schema import BodySchema
from tests.learn.test_store import babble

SEED = 3  # a world whose observation vector lists hand.y before hand.x


@pytest.fixture(scope="module")
def problem():
    return pss.load_problem("case2")


@pytest.fixture(scope="module")
def schema(problem) -> BodySchema:
    """θ → hand learned from 3000 babbling steps of case 2 (no contact modes needed)."""
    log = babble(problem, 3000, seed=SEED)
    modes = find_modes(log.y, log.starts)
    # Narrower than the default Scott width and the local-linear step: see the report.
    kinematics = MotionMap(sigma1=0.05, method="local-linear").fit(
        log.theta, log.y[:, list(modes.groups[0])])
    return BodySchema(log.y.shape[1], log.theta.shape[1], SEED, log, modes, kinematics)


class Exact:
    """A perfect learner: Pinocchio's FK and J⁺d, in the learned coordinate order.

    ``order[j]`` is the Pinocchio coordinate (0 = x, 1 = y) of learned column j.
    """

    def __init__(self, arm, order):
        self.arm, self.order = arm, list(order)

    def predict(self, theta):
        return np.array([self.arm.hand(q) for q in theta])[:, self.order]

    def displacement(self, theta, hand, d):
        world_d = np.empty_like(d)
        world_d[:, self.order] = d
        return np.array([np.linalg.pinv(self.arm.jacobian(q)) @ v
                         for q, v in zip(theta, world_d, strict=True)])


def exact_schema(schema, problem, seed, *, swap=False):
    world = problem.make_world(seed=seed)
    hand = world.true_groups()[0]
    order = [("hand.x", "hand.y").index(world.observation_names[i]) for i in hand]
    modes = dataclasses.replace(schema.modes, groups=world.true_groups())
    return dataclasses.replace(schema, seed=seed, modes=modes,
                               kinematics=Exact(world.arm, order[::-1] if swap else order))


def test_learned_kinematics_match_pinocchio(schema, problem):
    report = validate.kinematics(schema, problem, n=1000)
    # Measured: forward RMS 2.2 mm (max ~40 mm at the joint limits, where the data are
    # one-sided); inverse-step cosine median 0.999, 5 % quantile 0.99.
    assert report.forward_rms < 0.01
    assert report.cosine_median >= 0.95 and report.cosine_q05 >= 0.9
    assert report.step_error_rms < 0.5
    assert report.dtheta_error_rms < report.dtheta_rms


@pytest.mark.parametrize("seed", [0, SEED])  # hand.x first / hand.y first in y
def test_exact_map_scores_zero_in_either_coordinate_order(schema, problem, seed):
    report = validate.kinematics(exact_schema(schema, problem, seed), problem, n=200)
    assert report.forward_rms < 1e-12 and report.forward_max < 1e-12
    assert report.step_error_max < 1e-9 and report.cosine_q05 > 1 - 1e-12
    assert report.dtheta_error_rms < 1e-9 * report.dtheta_rms
    swapped = validate.kinematics(exact_schema(schema, problem, seed, swap=True), problem,
                                  n=200)
    assert swapped.forward_rms > 0.3 and swapped.cosine_median < 0.5


def test_wrong_kinematics_gives_large_errors(schema, problem):
    rng = np.random.default_rng(0)
    wrong = MotionMap(sigma1=0.05, method="local-linear").fit(
        rng.permutation(schema.log.theta), schema.kinematics.Yl_)
    report = validate.kinematics(dataclasses.replace(schema, kinematics=wrong), problem)
    assert report.forward_rms > 0.1
    assert report.cosine_median < 0.5 and report.step_error_rms > 1.0


def test_report_is_deterministic_and_printable(schema, problem):
    a = validate.kinematics(schema, problem, n=100, seed=1)
    assert a == validate.kinematics(schema, problem, n=100, seed=1)
    assert a != validate.kinematics(schema, problem, n=100, seed=2)
    text = str(a)
    assert len(text.splitlines()) <= 5 and "forward" in text and "case2" in text
    data = a.as_dict()
    assert list(data) == [f.name for f in dataclasses.fields(a)]
    assert json.loads(json.dumps(data)) == data
    assert (data["n"], data["seed"], data["step"]) == (100, 1, 0.01)


@pytest.mark.parametrize("kwargs", [dict(n=0), dict(n=-5), dict(n=2.5), dict(n=True),
                                    dict(step=0.0), dict(step=float("nan")), dict(step="1"),
                                    dict(seed=1.5)])
def test_bad_arguments(schema, problem, kwargs):
    with pytest.raises(InvalidInputError):
        validate.kinematics(schema, problem, **kwargs)


def test_schema_of_another_problem_is_refused(schema, problem):
    with pytest.raises(InvalidInputError, match="learned on"):
        validate.kinematics(schema, pss.load_problem("case3"))
    groups = schema.modes.groups
    wrong = dataclasses.replace(schema.modes, groups=(groups[1], groups[0]))
    with pytest.raises(InvalidInputError, match="hand group"):
        validate.kinematics(dataclasses.replace(schema, modes=wrong), problem)


THREE_LINKS = """
name = "three-links"
plane = "horizontal"
[arm]
urdf = "planar_3link.urdf"
base = [0.0, 0.0]
theta0 = [1.0, -0.8, -0.6]
lower = [-0.5, -2.9, -2.9]
upper = [3.0, -0.05, 2.9]
max_step = 0.05
[hand]
shape = "circle"
radius = 0.05
[[objects]]
name = "ball"
shape = "circle"
radius = 0.1
start = [0.9, 0.5]
[schedule]
reset_interval = 100
[[schedule.stages]]
kind = "babble"
steps = 3000
"""


def test_a_three_link_arm_widens_its_thin_local_fits(tmp_path):
    """With three joints most neighbourhoods of the babbling log lie on one path, so the
    learned kinematics widen their thin local fits (``explore.kinematics_map``). Against
    the same samples at one width: measured 5 % cosine quantile 0.62 against -0.56, the
    hand-motion error RMS 0.63 against 1.65."""
    path = tmp_path / "three.toml"
    path.write_text(THREE_LINKS)
    problem = pss.load_problem(path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        schema = pss.learn(problem, seed=0, runs=1, progress=False)
    assert schema.kinematics.min_spread == pytest.approx(0.14)
    report = validate.kinematics(schema, problem)
    plain = MotionMap(method="local-linear", sigma1=schema.kinematics.sigma1_).fit(
        schema.kinematics.Yk_, schema.kinematics.Yl_)
    before = validate.kinematics(dataclasses.replace(schema, kinematics=plain), problem)
    assert report.cosine_q05 > 0.5 and before.cosine_q05 < 0.3, (report, before)
    assert report.step_error_rms < 0.7 * before.step_error_rms
    assert report.cosine_median > 0.99
