"""Recorded approaches (pss_opt.plan.approach) on hand-made logs with known answers."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_opt.errors import InvalidInputError
from pss_opt.learn.log import ExplorationLog, waypoints
from pss_opt.learn.modes import ModeStructure, Transition
from pss_opt.plan.approach import recorded_approach


def _log(episodes):
    """A log of episodes, each a list of y rows (hand x, y; body x, y); θ and Δθ of
    sample k are (k, −k) and (k, k)·1e-3, so a wrong slice shows."""
    y = np.array([row for ep in episodes for row in ep], dtype=float)
    starts = np.zeros(len(y), dtype=bool)
    starts[np.cumsum([0] + [len(ep) for ep in episodes[:-1]])] = True
    k = np.arange(len(y), dtype=float)
    return ExplorationLog(np.c_[k, -k], np.c_[k, k] * 1e-3, y, starts,
                          np.zeros(len(y), dtype=int))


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
    # what a replay needs: θ at the start, the Δθ of samples 1..6, the y of samples 0..6
    np.testing.assert_array_equal(up.theta, log.theta[9])
    np.testing.assert_array_equal(up.actions, log.action[10:16])
    np.testing.assert_array_equal(up.states, log.y[9:16])
    assert not up.states.flags.writeable and not up.waypoints.flags.writeable


def test_only_the_first_onset_of_an_episode_counts():
    """A second contact in the same episode (here pushing straight at the target) starts
    from a state a replay would pass through the first contact to reach: not a
    candidate."""
    first = _episode((0.0, 0.01))
    again = [[row[0] + 0.02, 0.0, row[2], row[3]] for row in first[-3:]]
    rows = first + [[first[-1][0] - 0.2, 0.0, *first[-1][2:]]] * 2 + again
    log = _log([rows])
    mode_of = np.zeros(len(rows), dtype=int)
    mode_of[6:9] = 1
    mode_of[11:14] = 1
    modes = ModeStructure(groups=((0, 1), (2, 3)), modes=((0,), (0, 1)), mode_of=mode_of,
                          transitions=(Transition(6, 0, 1), Transition(11, 0, 1)),
                          still_tol=np.full(4, 1e-6), static=())
    found = recorded_approach(log, modes, np.array([0.0, 0.0, 1.0, 0.0]), 1,
                              np.array([2.0, 0.0]), tolerance=1.0)
    assert found.onset == 6


def test_bad_queries_raise():
    log = _log([_episode((0.01, 0.0))])
    modes = _modes(log, [6])
    y = np.array([0.0, 0.0, 1.0, 0.0])
    with pytest.raises(InvalidInputError, match="mode"):
        recorded_approach(log, modes, y, 5, np.zeros(2), tolerance=0.02)
    with pytest.raises(InvalidInputError):
        recorded_approach(log, modes, y[:3], 1, np.zeros(2), tolerance=0.02)
    with pytest.raises(InvalidInputError):
        recorded_approach(log, modes, y, 1, np.array([np.nan, 0.0]), tolerance=0.02)


def test_no_approach_from_elsewhere_or_without_onsets():
    log = _log([_episode((0.01, 0.0))])
    modes = _modes(log, [6])
    moved = np.array([0.0, 0.0, 1.5, 0.0])  # the body is no longer where episodes began
    assert recorded_approach(log, modes, moved, 1, np.array([2.0, 0.0]),
                             tolerance=0.02) is None
    assert recorded_approach(log, _modes(log, []), np.array([0.0, 0.0, 1.0, 0.0]), 1,
                             np.array([2.0, 0.0]), tolerance=0.02) is None


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=2, max_size=40,
                unique=True),
       st.floats(0.01, 0.5), st.integers(1, 5))
def test_waypoints_keep_the_end_and_are_spaced(points, spacing, approach):
    path = np.array(points)
    approach = min(approach, len(path) - 1)
    kept = waypoints(path, spacing, approach)
    np.testing.assert_array_equal(kept[-approach:], path[-approach:])
    head = np.vstack([path[:1], kept[:-approach]])
    assert np.all(np.linalg.norm(np.diff(head, axis=0), axis=1) >= spacing - 1e-12)
    # every kept point is a point of the path, in order; every dropped one lies within
    # ``spacing`` of the last point kept before it
    rows = [int(np.flatnonzero(np.all(path == p, axis=1))[0]) for p in kept[:-approach]]
    assert rows == sorted(rows)
    last = path[0]
    for i in range(1, len(path) - approach):
        if i in rows:
            last = path[i]
        else:
            assert np.linalg.norm(path[i] - last) < spacing
