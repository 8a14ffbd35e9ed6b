"""Exploration schedules of the paper's section 4.

Two stage kinds, both driven by the problem file's schedule:

``babble``
    Random motor babbling (section 3.1): every ``hold`` steps a joint-space target is
    drawn uniformly within the joint limits and approached at the largest step; the world
    is reset every ``reset_interval`` steps.
``explore`` (``depth`` d)
    Aim at a learned boundary, then explore the mode reached while keeping it (section 4,
    procedures 3 and 5 of each case). The boundary is aimed at through the learner's own
    experience. Each episode first picks a push direction d of the chain's tip toward the
    frontier of where the tip was seen so far (the least-visited ray from its current
    configuration), then an observed onset of a chain of d bodies (or, before one was
    ever seen, of the deepest chain seen so far) from an episode start like the current
    one, whose first tip motion points most along d and whose recorded hand path is short
    enough to leave half the episode for the push. That path is followed with the learned
    inverse kinematics G_{θ,hand} (Eq. 3.14). In the mode reached the tip is pushed along
    d, slowly and randomly turning, by steering the hand in the chain's learned contact
    frame so the push stays straight instead of sliding off the body; the episode
    restarts when the mode has been lost for ``patience`` steps (section 4.1:
    "explorations are initialized when the robot fails to keep the mode"). Pushes toward
    the frontier in every direction, pulls toward the robot included, spread the
    reachable regions (section 3.6) over the space the chain can actually cover.

    Where the hand pushes the tip directly (a chain of two groups whose tip has as many
    coordinates as the hand, the learned-structure condition of the planner's contact
    frames) the one frontier score (:meth:`Experience.frontier`) takes three options: each
    onset's ray is as long as the rest of the episode can push after its hand path,
    a configuration counts as visited only for pushes the same way (within 60°) in any
    mode the tip moves in, and an onset replayed n times weighs 1/(1 + n); the onset is
    drawn among those within 10 % of the best score. Other chains (a tip of another
    dimension, or one pushed through a body) keep one ray of 0.6 over the tip's own
    modes and an onset whose first move is about the best aligned with d (cosine within
    0.1 of the best). Measured: case 2 push-ball 6/10 -> 9/10 on seeds 0-9 (12/20 ->
    19/20 on 0-19), reach-avoiding 10/10 kept; cases 1 and 3 explore exactly as before.

    Chains through a body with more coordinates than the hand (a held tool, whose angle
    is observed too: case 3's hand → tool, paper 4.3 step 3, and hand → tool → ball,
    step 5) can be re-reached exactly: the world is deterministic, so replaying the recorded joint
    actions Δθ of an onset's episode from a start equal to its own (θ and **y** within the
    modes' stillness tolerance) grasps the tool at the recorded point and meets the ball
    at the recorded contact, where following the hand path with G_{θ,hand} often grasps
    the tool elsewhere and misses the ball. Replays only repeat old contacts, while the
    small misses of following vary them, so an episode replays with probability 1 − (the
    fraction of the last 10 followed episodes that reached the chain; 0.5 before any),
    at most 0.9, and follows otherwise. Without the cap one followed episode that
    missed made every later one a replay, and the hit rate could never recover: case 3
    seed 2 followed once in its 70 stage-5 episodes, while the other seeds' pulls toward
    the robot come mostly from followed episodes (seed 0: 17 of its 40 took the ball
    below x = 1.6, 5 of its 28 replays, 4 of those going around a contact). The cap
    changes only the seeds that reached that state (2, 8, 9 and 12 of seeds 0-19): over
    every pair of seeds 0-9, tool -> ball held out 0.911 → 0.920 (worst pair 0.607 →
    0.700), hand -> tool 0.914 → 0.913, ball regions 0.789 → 0.803 (seed 2's 0.81 →
    0.96), tool -> ball nodes within 20 mm on 8 → 9 of 10 seeds (seed 2: 28 → 8 mm);
    both case 3 tasks on seed 12 1 → 2 of 2 (seeds 2, 8 and 9 still reach neither
    target). In a fraction ``discover`` (0.3) of the episodes it looks for
    a new contact instead: half replay to just before a recorded contact and go *around*
    it in joint space (sideways, past it, back across, so the hook meets the ball from
    another side and can pull it toward the robot), half replay a recorded grasp of the
    tool and babble until the ball moves; the contact made is pushed on (:func:`_push`).
    Measured on case 3, seeds 0-4 / 5-9, HEAD e87b3f4 → this: targets (two per seed)
    with a mode-3 sample within 0.05 3/10 → 6/10 and 3/10 → 5/10; mode-3 samples of the
    sparsest seed 80 → 1481 and 221 → 710; seed 0's ball regions hold 0.74 → 0.93 of
    seed 3's ball positions (tool 0.94 → 0.95); a planner that pushes from the onset at
    the ball's start whose first move points most at the target (contact frame, gain 4)
    succeeds 7/10 → 6/10 and 3/10 → 4/10 following the hand path, 8/10 → 10/10 and
    5/10 → 7/10 replaying the recorded actions. Cases 1 and 2 explore exactly as before.
    The grasp of the tool (hand → tool, a chain of two) is replayed and looked around the
    same way (no shorter chain is held before it, so every look goes around a recorded
    grasp and the tip meets the tool elsewhere). Measured on case 3 against 0715766, over
    every pair of seeds 0-9 (one seed's F on another's B_ij): tool → ball 0.927 → 0.936
    (worst pair 0.758 → 0.805), hand → tool 0.895 → 0.908 (0.661 → 0.645); both tasks
    reached 16/20 → 16/20 on seeds 0-9 and 11/20 → 16/20 on seeds 10-19; seed 0's ball
    regions hold 0.97 → 1.00 of seed 3's ball positions, but over all pairs 0.87 → 0.79
    (seed 9 pushes the ball in 787 samples and its regions hold 0.02-0.22 of the others').

Everything here sees only θ, Δθ and **y** as arrays; the joint limits are the robot's own.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .log import ExplorationLog, path_steps, waypoints
from .modes import ModeStructure, find_modes
from .motion_map import MotionMap, contact_frame

_FAST = 0.06  # hand step (per control step) between the waypoints of a recorded path
_MIN_SPREAD = 0.14  # with 3+ joints, G_{θ,hand}'s local fits spread this x σ1 every way
_MAX_REPLAY = 0.9  # the chance to replay, at most: following is still tried after misses

__all__ = ["Recorder", "babble", "explore", "Experience", "kinematics_map",
           "schedule_samples"]


def schedule_samples(schedule) -> int:
    """Samples one run of ``schedule`` records: a babbling stage's steps plus its resets,
    an explore stage's steps (each of its episodes counts its reset as one of them)."""
    return sum(stage.steps + (-(-stage.steps // stage.reset_interval)
                              if stage.kind == "babble" else 0) for stage in schedule)


class Recorder:
    """Steps the world and records one run's exploration log, advancing a progress
    ``bar`` (a tqdm-like object, or None) by one per sample; resets are samples too."""

    def __init__(self, world, *, bar=None):
        self.world = world
        self._rows: dict[str, list] = {k: [] for k in ("theta", "action", "y", "starts", "stage")}
        self._bar = bar

    def _record(self, theta, action, y, start: bool, stage: int) -> np.ndarray:
        for key, value in (("theta", theta), ("action", action), ("y", y), ("starts", start),
                           ("stage", stage)):
            self._rows[key].append(value)
        if self._bar is not None:
            self._bar.update(1)
        return y

    def reset(self, stage: int) -> np.ndarray:
        y = self.world.reset()
        return self._record(self.world.theta, np.zeros_like(self.world.theta), y, True, stage)

    def step(self, action: np.ndarray, stage: int) -> np.ndarray:
        y = self.world.step(action)
        return self._record(self.world.theta, np.asarray(action, float), y, False, stage)

    @property
    def theta(self) -> np.ndarray:
        return self.world.theta

    @property
    def last_y(self) -> np.ndarray:
        return self._rows["y"][-1]

    @property
    def previous_y(self) -> np.ndarray:
        return self._rows["y"][-2]

    def recent(self, n: int) -> np.ndarray:
        """The last ``n`` recorded observations **y**, (n, dim)."""
        return np.array(self._rows["y"][-n:])

    def log(self) -> ExplorationLog:
        """The log recorded so far (what this run's exploration may learn from)."""
        return ExplorationLog(*(np.array(self._rows[k]) for k in
                                ("theta", "action", "y", "starts", "stage")))


def babble(rec: Recorder, *, steps: int, reset_interval: int, stage: int,
           rng: np.random.Generator, lower: np.ndarray, upper: np.ndarray,
           max_step: float, hold: int = 20) -> None:
    """Random joint-space targets approached along straight lines in θ (section 3.1).

    The step is scaled, not clipped per joint: clipped steps move the joints by ±max_step
    together, so Σθ (the tip's orientation) would be still in half of the steps and
    separate a stuck tool's angle from its position.
    """
    target = None
    for k in range(steps):
        if k % reset_interval == 0:
            rec.reset(stage)
        if k % hold == 0:
            target = rng.uniform(lower, upper)
        delta = target - rec.theta
        rec.step(delta * min(1.0, max_step / max(np.abs(delta).max(), 1e-12)), stage)


def kinematics_map(log: ExplorationLog, hand) -> MotionMap:
    """G_{θ,hand} with local-linear inverse steps and a kernel width of one control step.

    The width is the median largest joint step |Δθ| of the log: the babbling paths lie
    about that far apart, so the local fits stay local (Scott's rule gives ~3× wider and
    a 5× larger forward error on case 2).

    With three or more joints the same number of steps leaves most neighbourhoods on one
    babbling path (a line through a 3-D joint space: 57 % of the explored configurations
    of a 3-link arm, 7.5 % for 2 links), whose fit knows no slope across it, so there
    the fits widen until their samples spread ``_MIN_SPREAD`` σ1 every way
    (``MotionMap(min_spread=)``). Measured on a 3-link arm (case 2's world and schedule,
    seeds 0–2, ``validate.kinematics``): the 5 % quantile of the inverse step's cosine
    −0.15, −0.09, −0.23 → 0.69, 0.80, 0.73 (median 0.998 → 0.995), its hand-motion error
    RMS 225 %, 317 %, 477 % → 56 %, 42 %, 68 %, Δθ − J⁺d RMS 0.076, 0.121, 0.080 → 0.027,
    0.030, 0.018 rad; the forward error RMS 10.2, 9.1, 9.8 → 10.9, 7.4, 8.3 mm (max 85,
    65, 81 → 133, 109, 63 mm: the wider fits are smoother, also where the data were
    right). Two joints keep one width: the rule would change the paper's logs, and with
    them case 3's planning chaotically (seeds 0–9 16 → 13 of 20, seeds 10–19 11 → 15,
    seed 0 failing both).
    """
    steps = np.abs(log.action[~log.starts]).max(axis=1)
    width = float(np.median(steps[steps > 0])) if np.any(steps > 0) else None
    spread = _MIN_SPREAD if log.theta.shape[1] >= 3 else None
    return MotionMap(method="local-linear", sigma1=width, min_spread=spread).fit(
        log.theta, log.y[:, hand])


@dataclass(frozen=True, eq=False)
class Experience:
    """What exploration so far says about reaching chains: modes, the learned inverse
    kinematics G_{θ,hand}, the contact frame of every chain (:meth:`frame`) and the
    observed onsets of chains (episode start, onset sample, chain)."""

    modes: ModeStructure
    inverse_kinematics: MotionMap
    frames: dict
    onsets: tuple[tuple[int, int, tuple[int, ...]], ...]
    log: ExplorationLog

    @classmethod
    def from_log(cls, log: ExplorationLog) -> Experience:
        modes = find_modes(log.y, log.starts)
        hand = list(modes.groups[0])
        ik = kinematics_map(log, hand)
        frames = {chain: frame for index, chain in enumerate(modes.modes)
                  if (frame := contact_frame(log, modes, index)) is not None}
        episode_start = log.episode_start
        onsets = tuple((int(episode_start[tr.t]), tr.t, modes.modes[tr.target])
                       for tr in modes.transitions
                       if len(modes.modes[tr.target]) > len(modes.modes[tr.source]))
        return cls(modes, ik, frames, onsets, log)

    def frame(self, chain: tuple[int, ...]) -> np.ndarray | None:
        """The chain's :func:`~pss_opt.learn.motion_map.contact_frame` (None before
        enough steps were seen)."""
        return self.frames.get(chain)

    def first_move(self, onset: int, tip: list[int], steps: int = 3) -> np.ndarray:
        """How the tip moved over the first ``steps`` steps of an onset (same episode)."""
        later = np.flatnonzero(self.log.starts[onset + 1:onset + steps])
        end = onset + (int(later[0]) if len(later) else steps - 1)
        end = min(end, len(self.log) - 1)
        return self.log.y[end, tip] - self.log.y[onset - 1, tip]

    def frontier(self, chain: tuple[int, ...], tip_now: np.ndarray, first_moves: np.ndarray,
                 rng: np.random.Generator, *, reach: np.ndarray | float = 0.6,
                 weights: np.ndarray | None = None, headed: bool = False,
                 by_score: bool = False, candidates: int = 24,
                 radius: float = 0.05) -> tuple[np.ndarray, int]:
        """A push direction of the chain's tip toward where it was seldom seen, and the
        onset (index into ``first_moves``) to push it from.

        Random unit directions are scored, for every onset, by the fraction of points
        along a ray from ``tip_now`` farther than ``radius`` from every visited
        configuration of the tip (novelty), times (1 + cos)/2 with that onset's first
        move (a direction the contact does not start toward is less likely to be
        pushable), times the onset's ``weights`` (default 1). The best direction d has
        the best score over the onsets; the onset is drawn at random among the near-best.

        Parameters
        ----------
        reach : float or (onsets,) array
            Length of the scored ray, one for all onsets or one per onset (how far the
            rest of the episode can push after that onset's hand path).
        headed : bool
            False: the visited configurations are those of modes whose tip is this
            chain's tip. True: those of every mode the tip moves in, paired with the
            direction it moved, so a ray point counts as seen only where the tip was
            pushed the same way (within 60°).
        by_score : bool
            How the onset is drawn: False, among those whose cosine with d is within 0.1
            of the best; True, among those whose score for d is within 10 % of the best.
        """
        tip = list(self.modes.groups[chain[-1]])
        y = self.log.y
        if headed:
            moving_tip = np.array([m >= 0 and chain[-1] in self.modes.modes[m]
                                   for m in self.modes.mode_of])
            moving_tip[0] = False
            steps = np.flatnonzero(moving_tip)
            motion = y[steps][:, tip] - y[steps - 1][:, tip]
            motion /= np.maximum(np.linalg.norm(motion, axis=1, keepdims=True), 1e-12)
            # (tip, radius · unit motion): two headings radius · u lie within radius of
            # each other for angles up to 60°, so a ray point is seen only near a visit
            # that moved the same way
            visited = np.hstack([y[steps][:, tip], radius * motion])
        else:
            moving_tip = np.array([m >= 0 and self.modes.modes[m][-1] == chain[-1]
                                   for m in self.modes.mode_of])
            visited = y[moving_tip][:, tip]
        dirs = rng.normal(size=(candidates, len(tip)))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        reach = np.atleast_1d(np.maximum(reach, radius))  # (1,) or (onsets,)
        r = np.arange(1, int(reach.max() / radius) + 1) * radius
        points = tip_now + r[:, None, None] * dirs[None]  # (n_r, candidates, dim)
        if len(visited):
            query = points.reshape(-1, len(tip))
            if headed:
                query = np.hstack([query, np.broadcast_to(radius * dirs[None], points.shape)
                                   .reshape(-1, len(tip))])
            far = cKDTree(visited).query(query)[0].reshape(len(r), candidates) > radius
        else:
            far = np.ones((len(r), candidates), dtype=bool)
        within = r[:, None] <= reach[None] + 1e-9  # (n_r, 1 or onsets)
        # novelty (candidates, 1 or onsets): the unseen fraction of each onset's ray
        novelty = (far[:, :, None] & within[:, None]).sum(axis=0) / within.sum(axis=0)
        cosine = dirs @ first_moves.T  # (candidates, onsets)
        score = novelty * (1.0 + cosine) / 2.0
        if weights is not None:
            score = score * weights
        k = int(np.argmax(score.max(axis=1)))
        if by_score:
            best = score[k].max()
            near = np.flatnonzero(score[k] >= best - 0.1 * max(best, 1e-12))
        else:
            near = np.flatnonzero(cosine[k] >= cosine[k].max() - 0.1)
        return dirs[k], int(rng.choice(near))

    def depth_now(self, y_prev: np.ndarray, y: np.ndarray) -> int:
        """How many groups moved in the last step (the depth of the current chain)."""
        moving = np.abs(y - y_prev) > self.modes.still_tol
        return sum(bool(moving[list(g)].any()) for g in self.modes.groups)


def explore(rec: Recorder, *, steps: int, reset_interval: int,
            depth: int, stage: int, rng: np.random.Generator, lower: np.ndarray,
            upper: np.ndarray, max_step: float, speed: float = 0.04, wobble: float = 0.05,
            patience: int = 8, gain: float = 2.0, candidates: int = 24,
            discover: float = 0.3) -> None:
    """Aim at the onset of a ``depth``-body chain, then explore that mode keeping it.

    Each episode picks a push direction d of the chain's tip toward the frontier of its
    visited configurations (:meth:`Experience.frontier`), then the recorded onset whose
    first tip motion points most along d, follows its hand path and pushes the tip along
    d (:func:`_push`). ``speed`` is the step γ of the hand (Algorithm 2, 5(c)-i),
    ``wobble`` the standard deviation (rad) of the random turn of d per step, ``gain``
    the steering gain that keeps the tip moving along d, ``candidates`` the number of
    random directions scored per episode. Chains through a body with more coordinates
    than the hand replay recorded joint actions to their onsets and look for new
    contacts in a fraction ``discover`` of their episodes (the module notes).
    """
    done, tried = 0, {}  # onset sample -> times replayed (weight 1 / (1 + times))
    hits: list[bool] = []  # whether the last followed deep-chain episodes reached the chain
    while done < steps:
        experience = Experience.from_log(rec.log())  # refit: the last episode taught more
        budget = min(reset_interval, steps - done)
        y = rec.reset(stage)
        onsets = [o for o in experience.onsets if len(o[2]) == depth] or \
            [o for o in experience.onsets
             if len(o[2]) == max((len(o[2]) for o in experience.onsets), default=1)]
        if not onsets:  # nothing to aim at yet: babble this episode
            babble(rec, steps=budget - 1, reset_interval=budget, stage=stage, rng=rng,
                   lower=lower, upper=upper, max_step=max_step)
            done += budget
            continue
        chain = onsets[int(rng.integers(len(onsets)))][2]
        onsets = [o for o in onsets if o[2] == chain]
        hand = list(experience.modes.groups[0])
        tip = list(experience.modes.groups[chain[-1]])
        others = np.setdiff1d(np.arange(len(y)), hand)
        log_y = experience.log.y
        # A chain through a body with more coordinates than the hand (a held tool: its
        # angle too): onsets of episodes that started exactly like this one are reached
        # by replaying their joint actions (the module notes).
        deep = any(len(experience.modes.groups[g]) > len(hand) for g in chain)
        same = np.array([_same_start(experience, s, rec.theta, y) for s, _, _ in onsets]) \
            if deep else np.zeros(len(onsets), dtype=bool)
        replayable = [o for o, keep in zip(onsets, same, strict=True) if keep]
        replay = False
        if replayable:
            replay = bool(rng.random() < _replay_chance(hits))
        if replay:
            onsets = replayable
        # Onsets of episodes that started like this one (object starts vary) whose hand
        # path leaves at least half the episode for the push, and the direction each
        # first moved the tip in.
        gap = np.array([np.linalg.norm(log_y[s, others] - y[others]) for s, _, _ in onsets])
        if replay:  # steps of the replayed joint actions
            length = np.array([float(t - s) for s, t, _ in onsets])
        else:
            length = np.array([np.linalg.norm(np.diff(log_y[s:t + 1][:, hand], axis=0),
                                              axis=1).sum() for s, t, _ in onsets]) / _FAST
        similar = np.flatnonzero(gap <= gap.min() + 0.05)
        cheap = similar[length[similar] <= budget / 2]
        if len(cheap) == 0:
            cheap = similar[np.argsort(length[similar], kind="stable")[:3]]
        first_moves = np.array([_unit(experience.first_move(onsets[k][1], tip))
                                for k in cheap])
        # The hand pushes the tip directly (two groups, as many coordinates): score
        # per-onset reaches, headed visits and replay weights (the module docstring).
        direct = len(chain) == 2 and len(hand) == len(tip)
        if direct:
            options = dict(reach=speed * np.maximum(budget - length[cheap], 1.0),
                           weights=1.0 / (1.0 + np.array([tried.get(onsets[k][1], 0)
                                                          for k in cheap])),
                           headed=True, by_score=True)
        else:
            options = {}
        direction, n = experience.frontier(chain, y[tip], first_moves, rng,
                                           candidates=candidates, **options)
        # Look for a new contact instead in a fraction ``discover`` of the episodes.
        if replayable and rng.random() < discover:
            short = sorted(replayable, key=lambda o: o[1] - o[0])
            short = [o for o in short if o[1] - o[0] <= budget / 2] or short[:3]
            used = _discover(rec, experience, chain, short, budget, stage, rng, lower,
                             upper, speed, wobble, patience, max_step, gain)
            done += used + 1
            continue
        first, onset, _ = onsets[cheap[n]]
        tried[onset] = tried.get(onset, 0) + 1
        if replay:
            used = _replay(rec, experience, first, onset, budget, stage)
        else:
            used = _follow(rec, experience, log_y[first:onset + 1][:, hand], budget, stage,
                           max_step, hand)
        used += _push(rec, experience, chain, direction,
                      log_y[onset, hand] - log_y[onset - 1, hand], budget - used, stage, rng,
                      speed, wobble, patience, max_step, gain)
        if deep and not replay:
            episode = rec.recent(used + 1)
            hits.append(any(experience.depth_now(a, b) >= len(chain)
                            for a, b in zip(episode[:-1], episode[1:])))
        done += used + 1  # the reset sample counts as one of the episode's steps


def _replay_chance(hits: list[bool]) -> float:
    """The chance to replay a recorded onset: as often as following the hand path failed
    in the last 10 followed episodes (``hits``: whether each reached the chain), 0.5
    before any, at most ``_MAX_REPLAY`` so that following is still tried (module notes)."""
    if not hits:
        return 0.5
    return min(1.0 - float(np.mean(hits[-10:])), _MAX_REPLAY)


def _same_start(experience, first: int, theta: np.ndarray, y: np.ndarray) -> bool:
    """Whether the episode starting at sample ``first`` started as this one (θ and **y**
    within the modes' stillness tolerance), so replaying its actions reproduces it."""
    tol = np.asarray(experience.modes.still_tol, float)
    return bool(np.all(np.abs(experience.log.theta[first] - theta) <= 1e-9)
                and np.all(np.abs(experience.log.y[first] - y) <= tol))


def _replay(rec, experience, first: int, last: int, budget: int, stage: int) -> int:
    """Replay the recorded joint actions Δθ of samples first + 1 … last (at most
    ``budget`` − 1 of them)."""
    actions = experience.log.action[first + 1:last + 1][:max(budget - 1, 0)]
    for action in actions:
        rec.step(action, stage)
    return len(actions)


def _discover(rec, experience, chain, onsets, budget, stage, rng, lower, upper, speed,
              wobble, patience, max_step, gain) -> int:
    """Look for a new contact of the chain's tip: either replay to just before a recorded
    onset and go around it in joint space (:func:`_around`), or replay a recorded grasp
    of the chain's prefix and babble until the tip moves (:func:`_reach_on`)."""
    log = experience.log
    y = rec.last_y
    grasps = [o for o in experience.onsets if o[2] == chain[:-1]
              and _same_start(experience, o[0], rec.theta, y) and o[1] - o[0] <= budget / 3]
    if grasps and rng.random() >= 0.5:
        hand = list(experience.modes.groups[0])
        first, onset, _ = grasps[_spread_choice(log.y[[o[1] - 1 for o in grasps]][:, hand],
                                                rng)]
        used = _replay(rec, experience, first, onset, budget, stage)
        return used + _reach_on(rec, experience, chain, budget - used, stage, rng, lower,
                                upper, speed, wobble, patience, max_step, gain)
    first, onset, _ = onsets[int(rng.integers(len(onsets)))]
    used = _replay(rec, experience, first, onset - 1, budget, stage)
    return used + _around(rec, experience, chain, onset, budget - used, stage, rng, lower,
                          upper, speed, wobble, patience, max_step, gain)


def _go_to(rec, theta, budget, stage, max_step, *, until=None, limit: int = 60
           ) -> tuple[int, bool]:
    """Step straight to the joint configuration ``theta`` (within ``budget`` steps, at most
    ``limit``); stop early when ``until(y_prev, y)`` holds. Returns (steps, stopped)."""
    used, y = 0, rec.last_y
    while used < min(budget, limit):
        delta = theta - rec.theta
        if np.abs(delta).max() < 1e-9:
            break
        y_prev = y
        y = rec.step(delta * min(1.0, max_step / np.abs(delta).max()), stage)
        used += 1
        if until is not None and until(y_prev, y):
            return used, True
    return used, False


def _spread_choice(points: np.ndarray, rng, radius: float = 0.05) -> int:
    """A random row of ``points``, each drawn with probability ∝ 1 / (rows within
    ``radius`` of it): uniform over the distinct places rather than over the records
    (replays repeat one contact many times)."""
    crowd = np.array([len(n) for n in cKDTree(points).query_ball_point(points, radius)])
    weight = 1.0 / crowd
    return int(rng.choice(len(points), p=weight / weight.sum()))


def _joined(experience, chain):
    return lambda y_prev, y: experience.depth_now(y_prev, y) >= len(chain)


def _push_on(rec, experience, chain, budget, stage, rng, speed, wobble, patience, max_step,
             gain) -> int:
    """:func:`_push` from a contact just made, along the tip's and the hand's last motion."""
    hand = list(experience.modes.groups[0])
    tip = list(experience.modes.groups[chain[-1]])
    y_prev, y = rec.previous_y, rec.last_y
    return _push(rec, experience, chain, y[tip] - y_prev[tip], y[hand] - y_prev[hand], budget,
                 stage, rng, speed, wobble, patience, max_step, gain)


def _around(rec, experience, chain, onset, budget, stage, rng, lower, upper, speed, wobble,
            patience, max_step, gain, *, side=(0.2, 0.7), past=(0.3, 0.9),
            back: float = 0.3) -> int:
    """From just before a recorded contact (θ_c = θ(onset − 1), joint step u into it), go
    around it in joint space: to θ_c + a w (w ⊥ u, |a| ∈ ``side`` rad, random sign), θ_c +
    a w + b u (b ∈ ``past``), θ_c + b u and θ_c − ``back`` u, so the tip body is met from
    another side; once it moves, :func:`_push` keeps the mode along the tip's own motion."""
    log_theta = experience.log.theta
    centre = log_theta[onset - 1]
    u = _unit(log_theta[onset] - centre)
    w = rng.normal(size=len(u))
    w = _unit(w - (w @ u) * u) if len(u) > 1 else w
    a = rng.choice([-1.0, 1.0]) * rng.uniform(*side)
    b = rng.uniform(*past)
    used = 0
    for point in (centre + a * w, centre + a * w + b * u, centre + b * u, centre - back * u):
        steps, touched = _go_to(rec, np.clip(point, lower, upper), budget - 1 - used, stage,
                                max_step, until=_joined(experience, chain))
        used += steps
        if touched:
            return used + _push_on(rec, experience, chain, budget - used, stage, rng, speed,
                                   wobble, patience, max_step, gain)
        if used >= budget - 1:
            break
    return used


def _reach_on(rec, experience, chain, budget, stage, rng, lower, upper, speed, wobble,
              patience, max_step, gain, *, hold: int = 20) -> int:
    """With the chain's prefix held (a sticky tool), babble in joint space (random targets
    every ``hold`` steps, as :func:`babble`) until the chain's tip body moves, then push it
    on (:func:`_push`)."""
    used = 0
    while used < budget - 1:
        target = rng.uniform(lower, upper)
        steps, touched = _go_to(rec, target, budget - 1 - used, stage, max_step,
                                until=_joined(experience, chain), limit=hold)
        used += steps
        if touched:
            return used + _push_on(rec, experience, chain, budget - used, stage, rng, speed,
                                   wobble, patience, max_step, gain)
        if steps == 0:
            break
    return used


def _ik_step(ik: MotionMap, theta, hand_now, d_hand, max_step):
    """Δθ for Δhand, scaled (not clipped per joint, see :func:`babble`) to ``max_step``."""
    step = ik.displacement(theta, hand_now, d_hand)
    return step * min(1.0, max_step / max(np.abs(step).max(), 1e-12))


def _follow(rec, experience, path, budget, stage, max_step, hand, *, fast: float = _FAST,
            slow: float = 0.02, approach: int = 4) -> int:
    """Follow a recorded hand path with the learned inverse kinematics: quickly through
    its thinned waypoints, slowly along its last ``approach`` samples."""
    ik = experience.inverse_kinematics
    steps = path_steps(waypoints(path, 0.2, approach), approach, fast=fast, slow=slow)
    next(steps)
    used, y = 0, rec.last_y
    while used < budget - 1:
        try:
            d_hand = steps.send(y[hand])
        except StopIteration:
            break
        y = rec.step(_ik_step(ik, rec.theta, y[hand], d_hand, max_step), stage)
        used += 1
    return used


def _unit(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v)
    return v / norm if norm > 0 else np.ones_like(v) / np.sqrt(len(v))


def _turn(direction: np.ndarray, rng, wobble: float) -> np.ndarray:
    if len(direction) == 1:
        return -direction if rng.random() < wobble / 10 else direction
    if len(direction) == 2:
        c, s = np.cos(t := rng.normal(0.0, wobble)), np.sin(t)
        return np.array([c * direction[0] - s * direction[1],
                         s * direction[0] + c * direction[1]])
    direction = direction + rng.normal(0.0, wobble, size=len(direction))
    return direction / np.linalg.norm(direction)


def _push(rec, experience, chain, direction, hand_direction, budget, stage, rng, speed,
          wobble, patience, max_step, gain) -> int:
    """Move the chain's tip along a slowly, randomly turning direction d while the chain
    keeps moving; stop after ``patience`` steps without the whole chain moving.

    The hand moves along Qᵀ v, Q the chain's contact frame (:meth:`Experience.frame`) and
    v = d + gain (m - d), m the direction the tip moved in the last step: a pushed body
    moves along the contact normal, so steering the hand toward the side the tip escapes
    to turns that normal back onto d (stable for gain > 1) and the push goes straight
    instead of sliding off. Before a frame is learned the hand keeps its approach.
    """
    hand = list(experience.modes.groups[0])
    tip = list(experience.modes.groups[chain[-1]])
    frame = experience.frame(chain)
    direction, hand_direction = _unit(direction), _unit(hand_direction)
    used, lost, y = 0, 0, rec.last_y
    moved = direction
    while used < budget - 1 and lost < patience:
        direction = _turn(direction, rng, wobble)
        if frame is None:
            hand_direction = _turn(hand_direction, rng, wobble)
        else:
            hand_direction = _unit(frame.T @ (direction + gain * (moved - direction)))
        y_prev = y
        y = rec.step(_ik_step(experience.inverse_kinematics, rec.theta, y[hand],
                              speed * hand_direction, max_step), stage)
        used += 1
        if experience.depth_now(y_prev, y) >= len(chain):
            lost, moved = 0, _unit(y[tip] - y_prev[tip])
        else:
            lost, moved = lost + 1, direction
    return used
