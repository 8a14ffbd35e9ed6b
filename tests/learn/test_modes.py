"""Groups and modes from motion synchronousness (paper 3.2) on the synthetic worlds."""

from __future__ import annotations

import ast
import functools
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pss_opt.errors import InvalidInputError
from pss_opt.learn.modes import ModeStructure, estimate_still_tol, find_modes
from tests.learn import synthetic

TRUE_CHAINS = {"push2d": {(0,), (0, 1)}, "chain1d": {(0,), (0, 1), (0, 1, 2)}}


@functools.cache
def log(world: str, noise: float = 0.0, seed: int = 0, p_zero: float = 0.0) -> synthetic.Log:
    return synthetic.simulate(world, 6000, seed=seed, noise=noise, perm_seed=seed + 7,
                              p_zero=p_zero)


def true_chains(found: ModeStructure, truth: synthetic.Log) -> set[tuple[int, ...]]:
    """The discovered chains written with the true group numbers."""
    index = {g: i for i, g in enumerate(truth.groups)}
    return {tuple(index[found.groups[g]] for g in chain) for chain in found.modes}


@pytest.mark.parametrize("noise", [0.0, 1e-3])
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("world", ["push2d", "chain1d"])
def test_groups_and_modes_are_the_true_ones(world, noise, seed):
    truth = log(world, noise, seed)
    found = find_modes(truth.y, truth.starts)
    assert set(found.groups) == set(truth.groups)
    assert found.groups[0] == truth.groups[0]  # the hand
    assert found.static == truth.static
    assert true_chains(found, truth) == TRUE_CHAINS[world]
    assert all(chain[0] == 0 for chain in found.modes)
    assert found.tips == tuple(chain[-1] for chain in found.modes)


@pytest.mark.parametrize("world", ["push2d", "chain1d"])
def test_noise_labels_agree_with_noise_free_labels(world):
    noisy = log(world, 1e-3)
    clean = find_modes(noisy.clean[:, noisy.perm], noisy.starts)
    found = find_modes(noisy.y, noisy.starts)
    assert found.modes == clean.modes
    # Disagreements are steps whose motion is within noise (measured ~97 % agreement).
    assert np.mean(found.mode_of == clean.mode_of) > 0.95


def test_still_tol_estimate_follows_the_noise():
    # Δy of a still variable has σ√2; the threshold is 6 of those.
    for sigma in (1e-4, 1e-3, 3e-3):
        truth = synthetic.simulate("chain1d", 3000, noise=sigma, seed=3)
        assert estimate_still_tol(truth.y, truth.starts) == pytest.approx(
            6 * np.sqrt(2) * sigma, rel=0.15)
    truth = log("chain1d")
    assert 0 < estimate_still_tol(truth.y, truth.starts) < 1e-8


def test_transitions_are_consistent_with_labels():
    truth = log("chain1d")
    found = find_modes(truth.y, truth.starts)
    episode = np.cumsum(truth.starts)
    for tr in found.transitions:
        assert found.mode_of[tr.t] == tr.target and tr.source != tr.target
        before = np.flatnonzero((found.mode_of[:tr.t] >= 0)
                                & (episode[:tr.t] == episode[tr.t]))
        assert found.mode_of[before[-1]] == tr.source  # never across a reset
    # The box starts moving exactly when the hand reaches it (noise-free ground truth).
    box = found.modes.index((0, found.groups.index(truth.groups[1])))
    onsets = [tr.t for tr in found.transitions if tr.source == 0 and tr.target == box]
    gap = truth.clean[onsets, 2] - truth.clean[onsets, 0]
    assert len(onsets) > 10
    np.testing.assert_allclose(gap, synthetic.HAND_RADIUS + synthetic.BOX_HALF_WIDTH)


def test_contact_breaking_returns_to_the_shorter_chain():
    truth = log("push2d")
    found = find_modes(truth.y, truth.starts)
    pairs = {(found.modes[tr.source], found.modes[tr.target]) for tr in found.transitions}
    assert pairs == {((0,), (0, 1)), ((0, 1), (0,))}
    assert (found.mode_of[found.in_contact(0, 1)] == found.modes.index((0, 1))).all()


def test_zero_actions_have_no_mode_and_are_no_transition():
    truth = log("push2d", p_zero=0.3)
    found = find_modes(truth.y, truth.starts)
    still = np.all(np.diff(truth.theta, axis=0) == 0, axis=1) & ~truth.starts[1:]
    assert still.sum() > 1000
    assert (found.mode_of[1:][still] == -1).all()
    assert (found.mode_of[truth.starts] == -1).all()
    assert true_chains(found, truth) == TRUE_CHAINS["push2d"]
    # A pause inside a contact is not a mode change.
    for tr in found.transitions:
        assert tr.source != tr.target


def _footnote5_log():
    """Hand (2 variables), objects A and B (1 each): the chains of footnote 5."""
    rng = np.random.default_rng(0)
    # (hand, A, B) moving per step, one list per episode.
    episodes = [[(1, 0, 0)] * 5 + [(1, 1, 0)] * 10 + [(1, 1, 1)] * 5,   # hand, A, A-B
                [(1, 0, 0)] * 5 + [(1, 0, 1)] * 10 + [(1, 1, 1)] * 5,   # B, B-A
                [(1, 0, 0)] * 5 + [(1, 1, 1)] * 5 + [(1, 1, 0)] * 5,    # A and B at once
                [(1, 0, 0)] * 5 + [(0, 0, 0)] * 3 + [(1, 0, 0)] * 5]    # a pause
    rows, starts = [], []
    for flags in episodes:
        f = np.array([(0, 0, 0)] + flags, dtype=float)
        f = np.column_stack([f[:, 0], f[:, 0], f[:, 1], f[:, 2]])  # the hand has 2 variables
        rows.append(np.cumsum(f * rng.uniform(0.5, 1.0, f.shape) * rng.choice([-1, 1], f.shape),
                              axis=0))
        starts.append(np.arange(len(f)) == 0)
    return np.vstack(rows), np.concatenate(starts)


def test_footnote5_chains_and_order():
    Y, starts = _footnote5_log()
    found = find_modes(Y, starts, still_tol=0.0)
    assert found.groups == ((0, 1), (2,), (3,))
    assert found.modes == ((0,), (0, 1), (0, 1, 2), (0, 2), (0, 2, 1))
    # Episodes start at samples 0, 21, 42 and 58.
    assert (found.mode_of[48:53] == 2).all()  # A and B join at once: the known chain decides
    assert (found.mode_of[53:58] == 1).all()  # B stops: back to hand-A
    assert found.indicator_set(2) == (0, 1, 2, 3)
    assert (found.mode_of[64:67] == -1).all()  # the pause
    assert (found.mode_of[[0, 21, 42, 58]] == -1).all()
    assert [tr.t for tr in found.transitions if tr.t >= 58] == []  # a pause is no change
    assert [(tr.t, tr.source, tr.target) for tr in found.transitions if 42 <= tr.t < 58] == \
        [(48, 0, 2), (53, 2, 1)]


def _noisy_tool_log(seed: int = 0, episodes: int = 200, noise: float = 1e-3):
    """Hand (2 variables) → tool (x, y, angle) → ball (x, y), observed with noise.

    Made so that step-by-step judgement fails: the tool's angle turns by less than the
    stillness threshold in most steps, and at each contact it moves a step before the
    position (the first step of a contact is partial); the ball is pushed along x (its y
    creeping within noise) in half of the pushes, obliquely in the others.
    Returns Y, starts and the true groups (columns: hand 0-1, tool 2-4, ball 5-6).
    """
    rng = np.random.default_rng(seed)
    rows, starts = [], []
    for _ in range(episodes):
        n_hand, n_tool = rng.integers(15, 25), rng.integers(10, 30)
        n_ball = rng.integers(0, 2) * rng.integers(8, 20)
        n = n_hand + n_tool + n_ball
        heading = rng.uniform(0, 2 * np.pi) + np.cumsum(rng.normal(0, 0.1, n))
        speed = rng.uniform(0.01, 0.03)
        hand = speed * np.column_stack([np.cos(heading), np.sin(heading)])
        tool = np.zeros((n, 3))
        tool[n_hand:, :2] = hand[n_hand:]
        tool[n_hand, :2] *= 0.05                     # partial first step of the contact
        tool[n_hand:, 2] = rng.choice([-1, 1]) * rng.uniform(0.002, 0.008, n - n_hand)
        tool[n_hand, 2] = 0.02                       # the turn leads at the contact
        ball = np.zeros((n, 2))
        if n_ball:  # along x with y creeping, or oblique
            angle = rng.choice([0.02, rng.uniform(0.3, 1.3)]) * rng.choice([-1, 1])
            ball[n - n_ball:] = speed * np.array([np.cos(angle), np.sin(angle)])
        steps = np.vstack([np.zeros((1, 7)), np.hstack([hand, tool, ball])])
        rows.append(rng.uniform(-1, 1, 7) + np.cumsum(steps, axis=0))
        starts.append(np.arange(n + 1) == 0)
    Y = np.vstack(rows)
    Y += rng.normal(0, noise, Y.shape)
    return Y, np.concatenate(starts), ((0, 1), (2, 3, 4), (5, 6))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slow_coordinates_stay_with_their_body_under_noise(seed):
    """Step by step, the tool's angle and the ball's y look still while their body moves
    (the code before the multi-step evidence split both off); over several steps, at the
    onsets, and by containment they are found with their bodies."""
    Y, starts, truth = _noisy_tool_log(seed)
    found = find_modes(Y, starts)
    assert set(found.groups) == set(truth)
    assert found.groups[0] == truth[0]
    index = {g: i for i, g in enumerate(truth)}
    assert {tuple(index[found.groups[g]] for g in c) for c in found.modes} == \
        {(0,), (0, 1), (0, 1, 2)}
    # Step by step the evidence is missing: the angle is within the threshold in most of
    # the tool's moves, and the ball's y in most of the ball's.
    tol = found.still_tol
    dy = np.abs(np.diff(Y, axis=0))[~starts[1:]]
    tool_moves = dy[:, 2] > 2 * tol[2]
    assert np.mean(dy[tool_moves, 4] <= tol[4]) > 0.5
    ball_moves = dy[:, 5] > 2 * tol[5]
    assert np.mean(dy[ball_moves, 6] <= tol[6]) > 0.5
    # Noise-free, the same structure (the exact rule of Eq. 3.2).
    clean = find_modes(*_noisy_tool_log(seed, noise=0.0)[:2])
    assert clean.groups == found.groups and clean.modes == found.modes


@settings(max_examples=10, deadline=None)
@given(st.permutations(range(6)))
def test_permuting_observations_permutes_groups(perm):
    truth = log("chain1d", 1e-3)
    base = find_modes(truth.y, truth.starts)
    perm = np.array(perm)
    moved = find_modes(truth.y[:, perm], truth.starts)
    where = np.argsort(perm)  # old column a is new column where[a]
    assert moved.groups == tuple(tuple(sorted(int(where[a]) for a in g)) for g in base.groups)
    assert moved.modes == base.modes
    np.testing.assert_array_equal(moved.mode_of, base.mode_of)
    assert moved.transitions == base.transitions


def test_deterministic():
    truth = log("push2d", 1e-3)
    a, b = find_modes(truth.y, truth.starts), find_modes(truth.y.copy(), truth.starts.copy())
    assert (a.groups, a.modes, a.transitions, a.static) == (b.groups, b.modes, b.transitions,
                                                           b.static)
    np.testing.assert_array_equal(a.mode_of, b.mode_of)
    np.testing.assert_array_equal(a.still_tol, b.still_tol)
    assert not a.mode_of.flags.writeable


def test_invalid_input():
    truth = log("push2d")
    Y, starts = truth.y, truth.starts
    bad = Y.copy()
    bad[5, 1] = np.nan
    with pytest.raises(InvalidInputError, match="NaN"):
        find_modes(bad, starts)
    with pytest.raises(InvalidInputError, match="starts"):
        find_modes(Y, starts.astype(int))
    with pytest.raises(InvalidInputError, match="starts"):
        find_modes(Y, starts[:-1])
    with pytest.raises(InvalidInputError, match="still_tol"):
        find_modes(Y, starts, still_tol=-1.0)
    with pytest.raises(InvalidInputError, match="still_tol"):
        find_modes(Y, starts, still_tol="median")
    with pytest.raises(InvalidInputError, match="still_tol"):
        find_modes(Y, starts, still_tol=np.ones(3))
    with pytest.raises(InvalidInputError, match="separation"):
        find_modes(Y, starts, separation=1.5)
    with pytest.raises(InvalidInputError, match="2-dimensional"):
        find_modes(Y[:, 0], starts)


def _imported_modules(path: Path, package: str) -> set[str]:
    """Absolute names of every module an import statement in ``path`` may load."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parent = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(parent + ([node.module] if node.module else []))
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def test_learn_imports_nothing_from_world_or_problem():
    learn = Path(__file__).parents[2] / "pss_opt" / "learn"
    files = sorted(learn.glob("*.py"))
    assert {"modes.py", "motion_map.py"} <= {f.name for f in files}
    for path in files:
        for name in _imported_modules(path, "pss_opt.learn"):
            parts = name.split(".")
            assert parts[:2] not in (["pss_opt", "world"], ["pss_opt", "problem"]), \
                f"{path.name} imports {name}"
    # The parser resolves relative imports (else the check above would test nothing).
    assert "pss_opt.opt._base" in _imported_modules(learn / "modes.py", "pss_opt.learn")
