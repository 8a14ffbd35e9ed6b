"""Recorded approaches (pss_opt.plan.approach) on hand-made logs with known answers."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_opt.learn.log import ExplorationLog, waypoints
from pss_opt.learn.modes import ModeStructure, Transition
from pss_opt.plan.approach import recorded_approach


def _log(episodes):
    """A log of episodes, each a list of y rows (hand x, y; body x, y)."""
    y = np.array([row for ep in episodes for row in ep], dtype=float)
    starts = np.zeros(len(y), dtype=bool)
    starts[np.cumsum([0] + [len(ep) for ep in episodes[:-1]])] = True
    zeros = np.zeros((len(y), 2))
    return ExplorationLog(zeros, zeros, y, starts, np.zeros(len(y), dtype=int))


def _modes(log, onsets):
    mode_of = np.zeros(len(log), dtype=int)
    for t in onsets:
        mode_of[t:t + 3] = 1
    return ModeStructure(groups=((0, 1), (2, 3)), modes=((0,), (0, 1)), mode_of=mode_of,
                         transitions=tuple(Transition(t, 0, 1) for t in onsets),
                         still_tol=np.full(4, 1e-6), static=())


def _episode(push, body=(1.0, 0.0), n=6):
    """The hand walks from the origin to the body and pushes it by ``push`` per step."""
    rows = [[0.2 * k, 0.0, *body] for k in range(n)]
    last = np.array(rows[-1][2:])
    for k in range(1, 4):
        rows.append([0.2 * (n - 1) + 0.01 * k, 0.0, *(last + k * np.asarray(push))])
    return rows


def test_the_onset_pushing_toward_the_target_is_chosen():
    log = _log([_episode((0.01, 0.0)), _episode((0.0, 0.01)), _episode((-0.01, 0.0))])
    modes = _modes(log, [6, 15, 24])
    y = np.array([0.0, 0.0, 1.0, 0.0])
    up = recorded_approach(log, modes, y, 1, np.array([1.0, 1.0]), tolerance=0.02)
    assert up.onset == 15 and up.start == 9 and abs(up.cosine - 1.0) < 1e-12
    right = recorded_approach(log, modes, y, 1, np.array([2.0, 0.0]), tolerance=0.02)
    assert right.onset == 6 and right.start == 0
    np.testing.assert_allclose(right.heading, [1.0, 0.0])
    np.testing.assert_allclose(right.waypoints[-1], log.y[6, :2])


def test_no_approach_from_elsewhere_or_without_onsets():
    log = _log([_episode((0.01, 0.0))])
    modes = _modes(log, [6])
    moved = np.array([0.0, 0.0, 1.5, 0.0])  # the body is no longer where episodes began
    assert recorded_approach(log, modes, moved, 1, np.array([2.0, 0.0]),
                             tolerance=0.02) is None
    assert recorded_approach(log, _modes(log, []), np.array([0.0, 0.0, 1.0, 0.0]), 1,
                             np.array([2.0, 0.0]), tolerance=0.02) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=2, max_size=40),
       st.floats(0.01, 0.5), st.integers(1, 5))
def test_waypoints_keep_the_end_and_are_spaced(points, spacing, approach):
    path = np.array(points)
    approach = min(approach, len(path) - 1)
    kept = waypoints(path, spacing, approach)
    np.testing.assert_array_equal(kept[-approach:], path[-approach:])
    head = np.vstack([path[:1], kept[:-approach]])
    assert np.all(np.linalg.norm(np.diff(head, axis=0), axis=1) >= spacing - 1e-12)
