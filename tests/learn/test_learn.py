"""pss.learn on the paper's three settings: the structure found from observations alone."""

from dataclasses import replace

import numpy as np
import pytest

import pss_opt as pss
from pss_opt.learn import fit_schema
from pss_opt.learn.log import ExplorationLog
from tests.helpers import TRUE_CHAINS, group_of, learned_schema, named_chains, tip_positions


@pytest.fixture(scope="module")
def one_run():
    """(schema, world) of one run of the paper's schedule, with observation noise σ."""
    cache = {}

    def get(case, seed, noise=0.0):
        key = (case, seed, noise)
        if key not in cache:
            problem = replace(pss.load_problem(case), noise=noise)
            schema = learned_schema(case, seed, runs=1) if noise == 0.0 else \
                pss.learn(problem, seed=seed, runs=1, progress=False)
            cache[key] = schema, problem.make_world(seed=seed)
        return cache[key]

    return get


@pytest.mark.parametrize("case,seed", [("case1", 0), ("case1", 1), ("case2", 0), ("case2", 2),
                                       ("case3", 0), ("case3", 3)])
def test_groups_and_mode_chains_are_the_worlds(one_run, case, seed):
    schema, world = one_run(case, seed)
    assert sorted(schema.modes.groups) == sorted(world.true_groups())
    assert schema.hand_indices == world.true_groups()[0]
    assert named_chains(schema, world) == TRUE_CHAINS[case]
    # Tips T(i) are the last body of each chain.
    for chain, tip in zip(schema.modes.modes, schema.modes.tips):
        assert tip == chain[-1]


@pytest.mark.parametrize("case", ["case1", "case2", "case3"])
def test_groups_and_modes_survive_observation_noise(one_run, case):
    schema, world = one_run(case, 0, 1e-3)
    assert sorted(schema.modes.groups) == sorted(world.true_groups())
    assert named_chains(schema, world) == TRUE_CHAINS[case]


def test_exploration_follows_the_schedule(one_run):
    schema, _ = one_run("case1", 0)
    problem = pss.load_problem("case1")
    log = schema.log
    per_stage = [int(np.count_nonzero(log.stage == k)) for k in range(len(problem.schedule))]
    # Every stage's steps are samples (the reset samples are extra, one per episode).
    for stage, count in zip(problem.schedule, per_stage):
        assert stage.steps <= count <= stage.steps + stage.steps // 10 + 1
    assert schema.exploration_steps == int(np.count_nonzero(~log.starts))
    # Episodes are never longer than the reset interval.
    lengths = np.diff(np.flatnonzero(np.r_[log.starts, True]))
    assert lengths.max() <= problem.schedule[0].reset_interval + 1
    # The explore stages reach the chains they aim at.
    depth = np.array([len(schema.modes.modes[m]) if m >= 0 else 0 for m in schema.modes.mode_of])
    assert np.count_nonzero(depth[log.stage == 1] >= 2) > 50
    assert np.count_nonzero(depth[log.stage == 2] == 3) > 10


def test_same_seed_same_schema_and_different_seed_differs(one_run):
    a, _ = one_run("case2", 0)
    b = pss.learn(pss.load_problem("case2"), seed=0, runs=1, progress=False)
    np.testing.assert_array_equal(a.log.y, b.log.y)
    np.testing.assert_array_equal(a.log.theta, b.log.theta)
    assert a.modes.groups == b.modes.groups and a.modes.modes == b.modes.modes
    c, _ = one_run("case2", 2)
    assert not np.array_equal(a.log.y[:100], c.log.y[:100])


def test_runs_explore_independently_and_are_learned_together(monkeypatch):
    """``runs``: the first run is the one-run exploration, the next starts over (its aims
    come from its own samples only), and the schema is fitted on all of them."""
    from pss_opt.learn.explore import Experience

    problem = pss.load_problem("case2")
    problem = replace(problem, schedule=tuple(replace(s, steps=600) for s in problem.schedule))
    one = pss.learn(problem, seed=1, runs=1, progress=False)
    seen, real = [], Experience.from_log.__func__

    def spy(cls, log):
        seen.append(len(log))
        return real(cls, log)

    monkeypatch.setattr(Experience, "from_log", classmethod(spy))
    two = pss.learn(problem, seed=1, runs=2, progress=False)
    n = len(one.log)
    assert two.log.starts[n] and two.info["runs"] == 2
    for k, stage in enumerate(problem.schedule):  # the second run is the whole schedule
        count = np.count_nonzero(two.log.stage[n:] == k)
        assert stage.steps <= count <= stage.steps + stage.steps // 10 + 1
    np.testing.assert_array_equal(two.log.y[:n], one.log.y)
    np.testing.assert_array_equal(two.log.theta[:n], one.log.theta)
    assert not np.allclose(two.log.theta[n:n + 200], one.log.theta[:200])  # its own babbling
    # the explore stage's aims in each run read that run's samples alone
    drops = np.flatnonzero(np.diff(seen) < 0)
    assert len(drops) == 1 and max(seen) < n and max(seen[drops[0] + 1:]) < n
    assert sorted(two.modes.groups) == sorted(one.modes.groups)
    # the same seed and runs: the same log
    again = pss.learn(problem, seed=1, runs=2, progress=False)
    np.testing.assert_array_equal(again.log.y, two.log.y)


def test_runs_explored_side_by_side_give_the_same_schema():
    """``n_jobs``: the runs explore in processes, each from its own streams (run r > 0:
    the world's (seed, r)), so the log and schema are those of one process."""
    from pss_opt.learn import explore_run

    problem = pss.load_problem("case1")
    short = replace(problem, schedule=tuple(replace(s, steps=300) for s in problem.schedule))
    one = pss.learn(short, seed=2, runs=3, progress=False)
    two = pss.learn(short, seed=2, runs=3, n_jobs=2, progress=False)
    runs = [explore_run(short, seed=2, run=r) for r in range(3)]
    for field in ("y", "theta", "action", "starts", "stage"):
        np.testing.assert_array_equal(getattr(two.log, field), getattr(one.log, field))
        np.testing.assert_array_equal(np.concatenate([getattr(r, field) for r in runs]),
                                      getattr(one.log, field))
    world = short.make_world(seed=2)
    for r in (1, 2):  # as make_world(seed=) draws one start, the run's episodes the next
        world.reset(seed=(2, r))
        np.testing.assert_array_equal(runs[r].y[0], world.reset())
    assert not np.array_equal(runs[1].y[0], runs[2].y[0])  # the box starts elsewhere
    assert two.modes.groups == one.modes.groups and two.modes.modes == one.modes.modes
    assert len(two.boundaries) == len(one.boundaries) >= 2
    for a, b in zip(one.boundaries, two.boundaries):
        x = one.log.y[:, list(a.x_idx)]
        np.testing.assert_array_equal(b.value(x), a.value(x))


def test_a_function_calling_pss_learn_reaches_joblib_workers():
    """A user's sweep ``Parallel()(delayed(f)(seed) ...)`` pickles ``f`` with cloudpickle,
    and with it the module ``pss.learn`` (also a function): by name, as plain modules."""
    import pickle

    import cloudpickle  # joblib's own dependency
    from joblib import Parallel, delayed

    def steps(seed):
        return pss.learn is not None and pss.learn.__name__ == "pss_opt.learn" and seed

    assert cloudpickle.loads(cloudpickle.dumps(steps))(3) == 3
    assert pickle.loads(pickle.dumps(pss.learn)) is pss.learn
    assert Parallel(n_jobs=2)(delayed(steps)(s) for s in (1, 2)) == [1, 2]


@pytest.mark.parametrize("n_jobs", [0, 1.5, True, "2"])
def test_n_jobs_must_be_a_non_zero_integer(n_jobs):
    with pytest.raises(pss.PssError, match="n_jobs must be a non-zero integer"):
        pss.learn(pss.load_problem("case2"), n_jobs=n_jobs, progress=False)


def test_runs_default_to_the_problem_files():
    """``pss.learn`` without ``runs`` runs the schedule as often as ``schedule.runs`` says."""
    problem = pss.load_problem("case2")
    short = replace(problem, schedule=tuple(replace(s, steps=300) for s in problem.schedule))
    assert problem.runs == 4
    default = pss.learn(replace(short, runs=3), seed=2, progress=False)
    explicit = pss.learn(short, seed=2, runs=3, progress=False)
    assert default.info["runs"] == 3 and default.log.starts.sum() == explicit.log.starts.sum()
    np.testing.assert_array_equal(default.log.y, explicit.log.y)
    one = pss.learn(replace(short, runs=1), seed=2, progress=False)
    assert one.info["runs"] == 1 and 2.9 < len(default.log) / len(one.log) < 3.1


def test_case3_stage_3_replays_and_looks_around_the_tools_grasps(one_run):
    """Stage 3 (hand -> tool, a chain through a body with a pose) starts episodes with
    the exact joint steps of an earlier episode: replays of a recorded grasp, or the way to
    just before one, to go around it (learn/explore.py)."""
    schema, _ = one_run("case3", 0)
    log = schema.log
    firsts = np.flatnonzero(log.starts)
    opening = {k: log.action[k + 1:k + 6].tobytes() for k in firsts}  # first 5 steps
    stage3 = [k for k in firsts if log.stage[k] == 1]
    replayed = [k for k in stage3 if any(opening[j] == opening[k] for j in firsts if j < k)]
    # measured: 5 of 31 (following the grasp's hand path reaches the tool on most
    # episodes, so replays are rare; none when only chains of three were replayed)
    assert len(replayed) >= 3, (len(replayed), len(stage3))


@pytest.mark.parametrize("hits,chance", [([], 0.5), ([True], 0.0), ([True, False], 0.5),
                                         ([False], 0.9), ([False] * 10, 0.9),
                                         ([False] * 5 + [True] * 10, 0.0),
                                         ([True] * 9 + [False] * 2, 0.2)])
def test_replays_never_stop_following(hits, chance):
    """An onset is replayed as often as following the hand path failed in the last 10
    followed episodes, at most 9 times in 10: with no cap one miss made every later episode
    a replay, so no hit could ever be recorded again (case 3 seed 2 followed once in its 70
    stage-5 episodes; 9 times with the cap)."""
    from pss_opt.learn.explore import _replay_chance

    assert _replay_chance(hits) == pytest.approx(chance)


@pytest.mark.parametrize("terminal,progress,shown,n_jobs", [
    (True, True, True, 1), (True, True, True, 2), (True, False, False, 1),
    (False, True, False, 1)])
def test_progress_bar_only_on_a_terminal_and_it_ends_full(monkeypatch, terminal, progress,
                                                          shown, n_jobs):
    import sys

    import tqdm.auto

    bars = []

    class Bar:  # records what pss.learn asks of tqdm
        def __init__(self, total, **_):
            self.total, self.n, self.closed = total, 0, False
            bars.append(self)

        def update(self, n):
            self.n += n

        def close(self):
            self.closed = True

    monkeypatch.setattr(tqdm.auto, "tqdm", Bar)
    monkeypatch.setattr(sys.stderr, "isatty", lambda: terminal, raising=False)
    problem = pss.load_problem("case1")
    problem = replace(problem, schedule=tuple(replace(s, steps=250) for s in problem.schedule))
    schema = pss.learn(problem, seed=0, runs=2, n_jobs=n_jobs, progress=progress)
    assert len(bars) == shown
    if shown:  # one bar over both runs, full at the end: every recorded sample
        (bar,) = bars
        assert bar.closed and bar.n == len(schema.log) == bar.total


@pytest.mark.parametrize("runs", [0, -1, 1.5, True, "2"])
def test_runs_must_be_a_positive_integer(runs):
    with pytest.raises(pss.PssError, match="runs must be an integer >= 1"):
        pss.learn(pss.load_problem("case2"), runs=runs, progress=False)


def test_permuting_the_observations_permutes_the_structure(one_run):
    """The learner reads arrays only: the same exploration with y's columns permuted gives
    the same modes, with group indices mapped through the permutation."""
    schema, _ = one_run("case1", 0)
    log = schema.log
    perm = np.random.default_rng(5).permutation(log.y.shape[1])
    permuted = ExplorationLog(log.theta, log.action, log.y[:, perm], log.starts, log.stage)
    other = fit_schema(permuted)
    inverse = np.argsort(perm)
    mapped = sorted(tuple(sorted(int(inverse[i]) for i in g)) for g in schema.modes.groups)
    assert sorted(other.modes.groups) == mapped
    np.testing.assert_array_equal(other.modes.mode_of, schema.modes.mode_of)
    assert len(other.modes.transitions) == len(schema.modes.transitions)


def test_motion_maps_exist_for_every_contact_of_every_chain(one_run):
    schema, _ = one_run("case1", 0)
    pairs = {(g.cause, g.effect) for g in schema.motion_maps}
    expected = {(c[n], c[n + 1]) for c in schema.modes.modes for n in range(len(c) - 1)}
    assert pairs == expected


def test_learned_inverse_kinematics_moves_the_hand_as_asked(one_run):
    schema, world = one_run("case2", 0)
    rng = np.random.default_rng(0)
    arm = world.arm
    cosines = []
    for theta in schema.log.theta[rng.choice(len(schema.log), 200, replace=False)]:
        hand = arm.hand(theta)
        d = rng.normal(size=2)
        d *= 0.01 / np.linalg.norm(d)
        # The learned map works in the hand group's own coordinate order.
        order = [world.observation_names[i] for i in schema.hand_indices]
        d_group = np.array([d[0] if n == "hand.x" else d[1] for n in order])
        hand_group = np.array([hand[0] if n == "hand.x" else hand[1] for n in order])
        dtheta = schema.kinematics.displacement(theta, hand_group, d_group)
        moved = arm.hand(theta + dtheta) - hand
        cosines.append(moved @ d / (np.linalg.norm(moved) * np.linalg.norm(d)))
    assert np.median(cosines) >= 0.95


# Case 3's regions, trained on seed 0, held out seed 3 (measured): the tool, carried by the
# hand, 0.98 inside the ellipsoids (raw samples 0.52: a 3-D pose is sparse at the thinning
# radius; 0.95 before the hand -> tool boundary's own frame); the ball, pushed through the
# tool, 1.00 of seed 3's 873 positions (0.97 of 1,719 before stage 3 replayed the tool's
# grasps; 0.91 before the tool -> ball boundary's surface samples moved its curves onto
# the L, 0.74 before exploration replayed its onsets and looked for new contacts around
# them, learn/explore.py).
@pytest.mark.parametrize("body,quiet,rate", [("tool", ("ball",), 0.9), ("ball", (), 0.9)])
def test_case3_regions_contain_held_out_positions(one_run, body, quiet, rate):
    schema, world = one_run("case3", 0)
    other, other_world = one_run("case3", 3)
    names = world.observation_names
    group = group_of(world, schema.modes, body)
    columns = [names[i] for i in schema.modes.groups[group]]
    points = tip_positions(other.log, other_world.observation_names, body, columns, quiet)
    inside = schema.reachable.contains(group, points, method="ellipsoid")
    assert len(points) > 800 and np.mean(inside) >= rate, np.mean(inside)
