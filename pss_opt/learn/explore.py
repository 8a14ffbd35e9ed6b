"""Exploration schedules of the paper's section 4.

Two stage kinds, both driven by the problem file's schedule:

``babble``
    Random motor babbling (section 3.1): every ``hold`` steps a joint-space target is
    drawn uniformly within the joint limits and approached at the largest step; the world
    is reset every ``reset_interval`` steps.
``explore`` (``depth`` d)
    Aim at a learned boundary, then explore the mode reached while keeping it (section 4,
    procedures 3 and 5 of each case). The boundary is aimed at through the learner's own
    experience: an observed onset of a chain of d bodies (or, before one was ever seen, of
    the deepest chain seen so far), chosen for the episode start most like the current
    one, is approached by following the hand's recorded path with the learned inverse
    kinematics G_{θ,hand} (Eq. 3.14). In the mode reached, the hand keeps pushing along
    its approach direction with a random perturbation of the direction at every step, so
    the chain's tip keeps moving (the mode is kept) while its motion varies; the episode
    restarts when the mode has been lost for ``patience`` steps (section 4.1: "explorations
    are initialized when the robot fails to keep the mode").

Everything here sees only θ, Δθ and **y** as arrays; the joint limits are the robot's own.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np

from .log import ExplorationLog
from .modes import ModeStructure, find_modes
from .motion_map import MotionMap

__all__ = ["Recorder", "babble", "explore", "Experience", "kinematics_map"]


class Recorder:
    """Steps the world and records the exploration log (with a progress bar)."""

    def __init__(self, world, *, total: int, progress: bool = True):
        self.world = world
        self._rows: dict[str, list] = {k: [] for k in ("theta", "action", "y", "starts", "stage")}
        self._bar = None
        if progress and sys.stderr.isatty():
            from tqdm.auto import tqdm

            self._bar = tqdm(total=total, desc="exploring", unit="step", leave=False)

    def _record(self, theta, action, y, start: bool, stage: int) -> np.ndarray:
        for key, value in (("theta", theta), ("action", action), ("y", y), ("starts", start),
                           ("stage", stage)):
            self._rows[key].append(value)
        return y

    def reset(self, stage: int) -> np.ndarray:
        y = self.world.reset()
        return self._record(self.world.theta, np.zeros_like(self.world.theta), y, True, stage)

    def step(self, action: np.ndarray, stage: int) -> np.ndarray:
        y = self.world.step(action)
        if self._bar is not None:
            self._bar.update(1)
        return self._record(self.world.theta, np.asarray(action, float), y, False, stage)

    @property
    def theta(self) -> np.ndarray:
        return self.world.theta

    @property
    def last_y(self) -> np.ndarray:
        return self._rows["y"][-1]

    def log(self) -> ExplorationLog:
        return ExplorationLog(*(np.array(self._rows[k]) for k in
                                ("theta", "action", "y", "starts", "stage")))

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()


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
    """
    steps = np.abs(log.action[~log.starts]).max(axis=1)
    width = float(np.median(steps[steps > 0])) if np.any(steps > 0) else None
    return MotionMap(method="local-linear", sigma1=width).fit(log.theta, log.y[:, hand])


@dataclass(frozen=True, eq=False)
class Experience:
    """What exploration so far says about reaching chains: modes, the learned inverse
    kinematics G_{θ,hand}, motion maps G_{k,ℓ} of observed contacts, and the observed
    onsets of chains (episode start, onset sample, chain)."""

    modes: ModeStructure
    inverse_kinematics: MotionMap
    maps: dict
    onsets: tuple[tuple[int, int, tuple[int, ...]], ...]
    log: ExplorationLog

    @classmethod
    def from_log(cls, log: ExplorationLog) -> Experience:
        modes = find_modes(log.y, log.starts)
        hand = list(modes.groups[0])
        ik = kinematics_map(log, hand)
        maps = {}
        for chain in modes.modes:
            for cause, effect in zip(chain[:-1], chain[1:]):
                mask = modes.in_contact(cause, effect)
                if (cause, effect) not in maps and np.count_nonzero(mask) > 2 * len(
                        modes.groups[cause]) + 2:
                    maps[cause, effect] = MotionMap().fit(
                        log.y[mask][:, list(modes.groups[cause])],
                        log.y[mask][:, list(modes.groups[effect])])
        episode_start = np.maximum.accumulate(np.where(log.starts, np.arange(len(log)), 0))
        onsets = tuple((int(episode_start[tr.t]), tr.t, modes.modes[tr.target])
                       for tr in modes.transitions
                       if len(modes.modes[tr.target]) > len(modes.modes[tr.source]))
        return cls(modes, ik, maps, onsets, log)

    def depth_now(self, y_prev: np.ndarray, y: np.ndarray) -> int:
        """How many groups moved in the last step (the depth of the current chain)."""
        moving = np.abs(y - y_prev) > self.modes.still_tol
        return sum(bool(moving[list(g)].any()) for g in self.modes.groups)

    def hand_step(self, y: np.ndarray, chain: tuple[int, ...], d_tip: np.ndarray):
        """Δhand realising Δy of the chain's tip, down the motion maps (Alg. 2, 5(c)-ii);
        None when a map of the chain is not learned yet."""
        d = d_tip
        for cause, effect in zip(chain[-2::-1], chain[:0:-1]):
            gmap = self.maps.get((cause, effect))
            if gmap is None:
                return None
            d = gmap.displacement(y[list(self.modes.groups[cause])],
                                  y[list(self.modes.groups[effect])], d)
        return d


def explore(rec: Recorder, *, steps: int, reset_interval: int,
            depth: int, stage: int, rng: np.random.Generator, lower: np.ndarray,
            upper: np.ndarray, max_step: float, speed: float = 0.02, wobble: float = 0.3,
            patience: int = 8) -> None:
    """Aim at the onset of a ``depth``-body chain, then explore that mode keeping it.

    ``speed`` is the step γ of the chain's tip (Algorithm 2, 5(c)-i), ``wobble`` the
    standard deviation (rad) of the random turn of its direction per step.
    """
    done = 0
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
        hand = list(experience.modes.groups[0])
        others = np.setdiff1d(np.arange(len(y)), hand)
        log_y = experience.log.y
        # A recorded onset whose episode started like this one (object starts vary), of
        # those one reached by a short hand path.
        gap = np.array([np.linalg.norm(log_y[s, others] - y[others]) for s, _, _ in onsets])
        length = np.array([np.linalg.norm(np.diff(log_y[s:t + 1][:, hand], axis=0),
                                          axis=1).sum() for s, t, _ in onsets])
        similar = np.flatnonzero(gap <= gap.min() + 0.05)
        shortest = similar[np.argsort(length[similar], kind="stable")[:3]]
        first, onset, chain = onsets[int(rng.choice(shortest))]
        used = _follow(rec, experience, log_y[first:onset + 1][:, hand], budget, stage,
                       max_step, hand)
        tip = list(experience.modes.groups[chain[-1]])
        used += _push(rec, experience, chain, log_y[onset, tip] - log_y[onset - 1, tip],
                      log_y[onset, hand] - log_y[onset - 1, hand], budget - used, stage, rng,
                      speed, wobble, patience, max_step)
        done += used + 1  # the reset sample counts as one of the episode's steps


def _ik_step(ik: MotionMap, theta, hand_now, d_hand, max_step):
    return np.clip(ik.displacement(theta, hand_now, d_hand), -max_step, max_step)


def _waypoints(path: np.ndarray, spacing: float, approach: int) -> np.ndarray:
    """Thin a recorded path to points ``spacing`` apart, keeping its last ``approach``."""
    kept, last = [], path[0]
    for point in path[1:-approach]:
        if np.linalg.norm(point - last) >= spacing:
            kept.append(point)
            last = point
    return np.array(kept + list(path[-approach:]))


def _follow(rec, experience, path, budget, stage, max_step, hand, *, fast: float = 0.06,
            slow: float = 0.02, approach: int = 4) -> int:
    """Follow a recorded hand path with the learned inverse kinematics: quickly through
    its thinned waypoints, slowly along its last ``approach`` samples."""
    ik = experience.inverse_kinematics
    points = _waypoints(path, 0.2, approach)
    used, y = 0, rec.last_y
    for n, waypoint in enumerate(points):
        speed = slow if n >= len(points) - approach else fast
        for _ in range(5):
            if used >= budget - 1:
                return used
            error = waypoint - y[hand]
            if np.linalg.norm(error) < 0.5 * slow:
                break
            d_hand = error * min(1.0, speed / np.linalg.norm(error))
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
          wobble, patience, max_step) -> int:
    """Move the chain's tip along a slowly, randomly turning direction (through the
    motion maps when learned; else the hand continues its approach) while the chain
    keeps moving; stop after ``patience`` steps without the whole chain moving."""
    hand = list(experience.modes.groups[0])
    direction, hand_direction = _unit(direction), _unit(hand_direction)
    used, lost, y = 0, 0, rec.last_y
    while used < budget - 1 and lost < patience:
        direction = _turn(direction, rng, wobble)
        d_hand = experience.hand_step(y, chain, speed * direction)
        if d_hand is None or not np.all(np.isfinite(d_hand)):
            # No map of this contact yet: the hand keeps on along its approach.
            hand_direction = _turn(hand_direction, rng, wobble)
            d_hand = speed * hand_direction
        y_prev = y
        y = rec.step(_ik_step(experience.inverse_kinematics, rec.theta, y[hand], d_hand,
                              max_step), stage)
        used += 1
        lost = 0 if experience.depth_now(y_prev, y) >= len(chain) else lost + 1
    return used
