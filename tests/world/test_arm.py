"""Pinocchio's arm against hand-computed planar kinematics."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_opt.problem import MODELS_DIR
from pss_opt.world import Arm
from tests.helpers import planar_fk, planar_jacobian

ARMS = {"planar_2link.urdf": np.array([0.8, 0.8]), "planar_3link.urdf": np.array([0.6, 0.5, 0.5])}


@pytest.mark.parametrize("urdf", sorted(ARMS))
def test_link_lengths_come_from_the_urdf(urdf):
    arm = Arm(MODELS_DIR / urdf)
    np.testing.assert_allclose(arm.link_lengths, ARMS[urdf])
    assert arm.reach == pytest.approx(ARMS[urdf].sum())


@pytest.mark.parametrize("urdf", sorted(ARMS))
@settings(max_examples=40, deadline=None)
@given(data=st.data())
def test_forward_kinematics_and_jacobian_match_hand_computation(urdf, data):
    lengths = ARMS[urdf]
    theta = np.array(data.draw(st.lists(st.floats(-3.1, 3.1), min_size=len(lengths),
                                        max_size=len(lengths))))
    arm = Arm(MODELS_DIR / urdf, base=(0.3, -0.2))
    np.testing.assert_allclose(arm.hand(theta), planar_fk(theta, lengths, (0.3, -0.2)),
                               atol=1e-12)
    np.testing.assert_allclose(arm.jacobian(theta), planar_jacobian(theta, lengths), atol=1e-12)
    pose = arm.tip_pose(theta)
    assert pose[2] == pytest.approx(theta.sum())  # continuous, never wrapped


def test_jacobian_matches_finite_differences():
    arm = Arm(MODELS_DIR / "planar_2link.urdf")
    theta = np.array([0.4, -1.1])
    eps = 1e-6
    fd = np.column_stack([(arm.hand(theta + eps * e) - arm.hand(theta - eps * e)) / (2 * eps)
                          for e in np.eye(2)])
    np.testing.assert_allclose(arm.jacobian(theta), fd, atol=1e-8)


def test_problem_limits_narrow_the_urdf_limits():
    arm = Arm(MODELS_DIR / "planar_2link.urdf", lower=[-0.5, -2.9], upper=[3.0, -0.05])
    np.testing.assert_allclose(arm.clip(np.array([-1.0, 0.5])), [-0.5, -0.05])
