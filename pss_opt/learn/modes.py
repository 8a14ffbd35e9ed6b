"""Groups of observation variables and modes from motion synchronousness (paper 3.2).

The learner sees an exploration log as arrays only: observations ``Y`` (T, L_o) and a
boolean ``starts`` (T,) marking the first sample of each episode. From the time
differences Δy_a(t) (Eq. 3.1) it forms indicator sets I_C(t) of moving variables
(Eq. 3.2), partitions the variables into groups that move together (one per body,
Eq. 3.3–3.6) and labels every sample with a mode: the ordered chain of groups moving at
that time, hand first, each later group driven by the one before it (footnote 5).

Noise (footnote 4). A variable moves at t when |Δy_a(t)| exceeds a stillness threshold
``still_tol``; by default it is estimated from the data (:func:`estimate_still_tol`).
Values in the band (tol/2, tol] are *ambiguous*: they never start a new mode, and they
keep a body in the current chain (hysteresis), so near-threshold noise neither creates
spurious modes nor flickers the label.

Groups under noise (Eq. 3.3–3.6 with footnote 4). In noise-free data the variables of one
body change in exactly the same steps. With noise, a coordinate that moves less than the
threshold in a step (a push along an axis, a tool that turns slowly, the first, partial
step of a contact) looks still in that step, so "moves in the same steps" cannot be
judged step by step alone. Groups are therefore built agglomeratively from three kinds of
evidence, each judged on a group as a whole (it moves when any of its variables moves and
is still when all are), merging the clearest pair first until no pair is one body:

1. *Moving apart* (Eq. 3.2 over time): the fraction of g's clear moves (> 2 tol) in which
   h is clearly still. "Clearly still" is no change at all (the paper's exact rule), or a
   change within tol/4 that is not part of a clear displacement over the last ``_SPAN``
   steps: y(t) − y(t − k) carries the noise of one difference (σ√2) whatever k, while a
   steady motion grows with k, so a coordinate creeping within noise per step is seen
   moving over several steps. Two groups whose larger such fraction is at most
   ``separation`` move together.
2. *Contact onsets* (the moments t_1, t_2 of Eq. 3.3–3.5): h starts moving after a rest
   (``_REST`` steps with |Δ| ≤ tol/2 and no drift beyond tol/2 over them) while g has
   been moving for longer than ``_LAG`` steps. A body driven by g starts this way at
   nearly every contact (≥ 25 % of its onsets are required; 62–100 % per body in cases
   1–3), while coordinates of one body start within a step or two of each other (the
   first step of a contact is partial, so a small coordinate may cross the threshold a
   step late) and are not counted. Such asymmetric onsets keep g and h apart even when
   h moves in most of g's steps (a tool pushed for most of the exploration).
3. *Contained without contact*: over ``_SPAN`` steps h is (almost, ≤ 10 %) never seen
   moving while g is still, h was seen starting from rest at least three times and
   (almost, ≤ 10 %) never under g's motion. Then h is a coordinate of g's body whose
   motion is often within the noise (a ball pushed along x: its y looks still in most
   steps), not a body g touches, which would show contact onsets.

A pair with asymmetric contact onsets (2.) is never merged. On noise-free data 1. is the
per-step rule (exact zeros are still) and the onsets are exact: on cases 1–3 (seeds 0–4)
groups, modes and labels are those of the per-step rule, and with σ = 1e-3 the groups
and chains are the true ones there too (the per-step rule split case 3's tool and ball).

Decisions where the paper is silent:

- A body that drops out of the moving set while the bodies before it still move
  (contact broken, or momentarily still, e.g. sliding tangentially) ends the chain at
  the body before it: the sample is labelled with the shorter chain and a transition is
  recorded. Observations alone cannot tell sliding from separation; both leave the
  before/after samples on the contact boundary, so boundary data stay valid.
- A sample where nothing moves (zero action, or the first sample of an episode) has mode
  -1; the current chain is remembered, so a pause is not a transition.
- Motion of bodies without the hand (impossible in a chain; a noise artefact) is -1.
- Variables that move in fewer than ``min_count`` steps belong to no group (``static``).
- When several groups start moving in the same step, their order is that of an already
  observed chain if one fits, otherwise groups that move more often come first (in a
  chain each body moves at least whenever the next one does).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidInputError
from ..opt._base import as_finite_array

__all__ = ["Transition", "ModeStructure", "find_modes", "estimate_still_tol"]

_HALF_NORMAL_Q25 = 0.31863936396437514  # 25 % quantile of |N(0, 1)|


@dataclass(frozen=True)
class Transition:
    """An observed mode change: sample ``t`` is the first one in mode ``target``.

    ``Y[t - 1]`` is the configuration just before the change and ``Y[t]`` just after it
    (the step ``t - 1 → t`` is the first in the new mode; B_ij of Eq. 3.8).
    """

    t: int
    source: int  # i
    target: int  # j


@dataclass(frozen=True, eq=False)
class ModeStructure:
    """Groups, modes and per-sample mode labels learned by :func:`find_modes`.

    Attributes
    ----------
    groups : tuple of tuple of int
        Sorted observation indices of each group (body); group 0 is the hand.
        Numbered by first appearance in time.
    modes : tuple of tuple of int
        Each mode is a chain of group indices, hand first (footnote 5); numbered by
        first appearance in time.
    mode_of : ndarray of int, shape (T,)
        Mode of the step ending at each sample, -1 where undefined.
    transitions : tuple of Transition
        Every observed mode change, in time order (never across a reset).
    still_tol : ndarray, shape (L_o,)
        The stillness threshold used for each variable (Eq. 3.2, footnote 4).
    static : tuple of int
        Variables that never moved (in no group).
    """

    groups: tuple[tuple[int, ...], ...]
    modes: tuple[tuple[int, ...], ...]
    mode_of: np.ndarray
    transitions: tuple[Transition, ...]
    still_tol: np.ndarray
    static: tuple[int, ...]

    @property
    def tips(self) -> tuple[int, ...]:
        """T(i): the group at the tip of each mode's chain."""
        return tuple(chain[-1] for chain in self.modes)

    def indicator_set(self, mode: int) -> tuple[int, ...]:
        """I_C^(i): the sorted observation indices moving in ``mode`` (Eq. 3.5)."""
        return tuple(sorted(a for g in self.modes[mode] for a in self.groups[g]))

    def in_contact(self, cause: int, effect: int) -> np.ndarray:
        """Samples where group ``cause`` drives group ``effect`` (Eq. 3.13 data).

        True where the mode's chain has ``effect`` directly after ``cause``.
        """
        drives = np.array([any(c[n:n + 2] == (cause, effect) for n in range(len(c) - 1))
                           for c in self.modes] + [False])
        return drives[self.mode_of]  # mode -1 indexes the trailing False


def _deltas(Y: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """|Δy(t)| (Eq. 3.1) and the mask of samples where it is defined (no reset before)."""
    absdy = np.zeros_like(Y)
    absdy[1:] = np.abs(np.diff(Y, axis=0))
    valid = ~starts
    valid[0] = False
    return absdy, valid


def _validate(Y, starts) -> tuple[np.ndarray, np.ndarray]:
    Y = as_finite_array(Y, "Y", ndim=2, min_rows=2)
    starts = np.asarray(starts)
    if starts.shape != (Y.shape[0],) or starts.dtype != bool:
        raise InvalidInputError(f"starts must be a boolean array of shape ({Y.shape[0]},) "
                                f"marking the first sample of each episode, got "
                                f"{starts.dtype} {starts.shape}")
    return Y, starts


def estimate_still_tol(Y, starts, *, k: float = 6.0) -> float:
    """A stillness threshold for Eq. 3.2 estimated from the data (footnote 4).

    The noise of Δy is estimated from the variable that is still most often: its lower
    quartile of |Δy| over the quartile of a half-normal gives the noise scale σ_Δ
    (robust while the variable is still in at least about a third of the steps). The
    threshold is ``k * σ_Δ`` (6σ: a still variable is taken as moving with probability
    ~2e-9 per step), floored at 1e-9 times the data scale so that noise-free data give
    Eq. 3.2's exact "nonzero change".

    Assumes every variable carries the same noise level and at least one is mostly still
    (an object); pass an explicit per-variable ``still_tol`` to :func:`find_modes` if not.
    """
    Y, starts = _validate(Y, starts)
    if not k > 0:
        raise InvalidInputError(f"k must be positive, got {k}")
    absdy, valid = _deltas(Y, starts)
    if not valid.any():
        raise InvalidInputError("the log has no two consecutive samples in one episode")
    sigma = np.min(np.quantile(absdy[valid], 0.25, axis=0)) / _HALF_NORMAL_Q25
    floor = 1e-9 * max(1.0, float(np.max(np.abs(Y))))
    return float(max(k * sigma, floor))


def find_modes(Y, starts, *, still_tol: float | np.ndarray | str = "auto",
               min_count: int = 3, separation: float = 0.4) -> ModeStructure:
    """Groups of variables and modes from motion synchronousness (Eq. 3.1–3.7).

    Parameters
    ----------
    Y : array, shape (T, L_o)
        Observations in time order.
    starts : bool array, shape (T,)
        True at the first sample of each episode (a reset happened before it); no Δy is
        taken across a reset. The first sample always starts an episode.
    still_tol : float, array of shape (L_o,), or "auto"
        |Δy_a| above which variable a moves (Eq. 3.2; 0 is the paper's exact rule);
        "auto" uses :func:`estimate_still_tol`.
    min_count : int
        Variables moving in fewer steps are taken as never moving (glitches).
    separation : float
        Two groups are one body when neither is clearly still (see the module notes,
        evidence 1) in more than this fraction of the steps in which the other clearly
        moves (|Δy| > 2 tol), unless contact onsets keep them apart. Coordinates of one
        body are still together only for pushes aligned with an axis (a few percent of
        the steps); a body and the one it drives separate in every step in which only
        the first moves.

    Returns
    -------
    ModeStructure
    """
    Y, starts = _validate(Y, starts)
    if isinstance(still_tol, str):
        if still_tol != "auto":
            raise InvalidInputError(f"still_tol must be a number, an array or 'auto', "
                                    f"got {still_tol!r}")
        still_tol = estimate_still_tol(Y, starts)
    tol = as_finite_array(still_tol, "still_tol")
    if tol.shape not in ((), Y.shape[1:]) or np.any(tol < 0):
        raise InvalidInputError(f"still_tol must be non-negative, a number or one per "
                                f"variable (shape ({Y.shape[1]},)), got {tol}")
    tol = np.broadcast_to(tol, Y.shape[1:]).copy()
    if not (isinstance(min_count, int | np.integer) and min_count >= 1):
        raise InvalidInputError(f"min_count must be a positive integer, got {min_count!r}")
    if not 0 < separation < 1:
        raise InvalidInputError(f"separation must lie in (0, 1), got {separation}")

    absdy, valid = _deltas(Y, starts)
    # Motion in units of the threshold; exact zeros stay still when still_tol = 0.
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = _in_units(absdy, tol)
    ratio[~valid] = 0.0

    groups, static = _group_variables(Y, starts, ratio, tol, min_count, separation)
    if len(groups) > 62:
        raise InvalidInputError(f"found {len(groups)} groups of variables; at most 62 are "
                                f"supported (is still_tol too small for the noise?)")
    # R[t, g]: strongest motion of group g's variables, in threshold units.
    R = np.stack([ratio[:, list(g)].max(axis=1) for g in groups], axis=1) if groups else \
        np.zeros((Y.shape[0], 0))
    groups, R = _number_groups(groups, R)
    modes, mode_of, transitions = _label_modes(R, starts, valid)
    mode_of.setflags(write=False)
    tol.setflags(write=False)
    return ModeStructure(tuple(tuple(g) for g in groups), modes, mode_of, transitions, tol,
                         static)


_SPAN = 8   # steps over which co-motion is judged (apart, Eq. 3.1 over several steps)
_REST = 10  # samples of clear stillness before a start of motion counts as an onset
_LAG = 2    # coordinates of one body may start up to this many steps apart (partial steps)
# Per-sample indicators of a group (first axis of _group_features), as 0/1 floats so that
# co-occurrence counts are matrix products.
(_STRONG, _MOVING, _STILL, _STRONG_SPAN, _MOVING_SPAN, _STILL_SPAN, _ONSET,
 _DRIVING) = range(8)


def _group_variables(Y: np.ndarray, starts: np.ndarray, ratio: np.ndarray, tol: np.ndarray,
                     min_count: int, separation: float):
    """Partition the variables that move into groups that move synchronously.

    Agglomerative: every moving variable starts as its own group; the pair of groups with
    the clearest joint motion (lowest :func:`_pair_evidence` score) among those that the
    evidence calls one body is merged, until no pair is. A group's signals are the
    strongest of its variables' (it moves when any coordinate moves, is still when all
    are), so evidence of a body is judged on the body, e.g. the hand is at rest only when
    all of its coordinates are.
    """
    moving = ratio > 1.0
    counts = moving.sum(axis=0)
    active = np.flatnonzero(counts >= min_count)
    static = tuple(int(a) for a in np.flatnonzero(counts < min_count))
    episode = np.cumsum(starts)
    # |y(t) - y(t - _SPAN)| in threshold units, where both samples lie in one episode.
    span = np.full(Y.shape, np.nan)
    same_episode = episode[_SPAN:] == episode[:-_SPAN]
    with np.errstate(divide="ignore", invalid="ignore"):
        span[_SPAN:][same_episode] = _in_units(np.abs(Y[_SPAN:] - Y[:-_SPAN])[same_episode],
                                                tol)
        # |y(t-1) - y(t-1-_REST)|: the drift over the rest window before t.
        drift = np.full(Y.shape, np.inf)
        same_episode = episode[_REST + 1:] == episode[:-_REST - 1]
        drift[_REST + 1:][same_episode] = _in_units(
            np.abs(Y[_REST:-1] - Y[:-_REST - 1])[same_episode], tol)

    groups = [[int(a)] for a in active]
    F = _group_features(ratio[:, active], drift[:, active], span[:, active])
    while len(groups) > 1:
        same, score = _pair_evidence(F, min_count, separation)
        if not same.any():
            break
        i, j = divmod(int(np.argmin(np.where(same, score, np.inf))), len(groups))
        i, j = min(i, j), max(i, j)
        groups[i] = sorted(groups[i] + groups[j])
        del groups[j]
        F[:, i] = _group_features(*(np.fmax.reduce(x[:, groups[i]], axis=1, keepdims=True)
                                    for x in (ratio, drift, span)))[:, 0]
        F = np.delete(F, j, axis=1)
    return [tuple(g) for g in groups], static


def _in_units(absdy: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """|Δy| over the threshold; exact zeros stay still when still_tol = 0."""
    return np.where(absdy > 0, absdy / tol, 0.0)


def _group_features(r: np.ndarray, drift: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Per-sample indicators (8, n, T) of n groups from their motion per step ``r``, drift
    over the rest window before each sample and motion over ``_SPAN`` steps, each (T, n)
    in threshold units (NaN: undefined)."""
    moving = r > 1.0
    # Clearly still: no change at all (Eq. 3.2), or |Δ| <= tol/4 and no clear motion over
    # the last _SPAN steps either (a slow coordinate moves within noise per step, not
    # over several steps).
    still = (r == 0.0) | ((r <= 0.25) & ~(span > 1.0))
    # An onset: the first clear move after a rest (_REST quiet steps, |Δ| <= tol/2, and no
    # drift over them). The group drives another's onset when it moves in this step and
    # the one before and did not itself start within ±_LAG steps.
    rest = (_window_count(r <= 0.5, _REST) == _REST) & (drift <= 0.5)
    first = moving & (_window_count(moving, _REST) == 0)
    near = first.copy()
    for s in range(1, _LAG + 1):
        near[s:] |= first[:-s]
        near[:-s] |= first[s:]
    through = np.zeros_like(moving)
    through[1:] = moving[1:] & moving[:-1]
    flags = np.stack([r > 2.0, moving, still, span > 2.0, span > 1.0, span <= 0.25,
                      moving & rest, through & ~near])
    return np.ascontiguousarray(flags.transpose(0, 2, 1), dtype=np.float64)


def _pair_evidence(F: np.ndarray, min_count: int, separation: float):
    """Which pairs of groups are one body, and how clearly (lower is clearer).

    F : (8, n, T) the groups' :func:`_group_features`. Returns ``same`` (n, n) and the
    score: the larger of the two moving-apart fractions.
    """
    n = F.shape[1]
    need = max(3, min_count)

    def count(a, b):  # [g, h]: samples with indicator a of g and b of h
        return np.rint(F[a] @ F[b].T).astype(np.int64)

    # (1) Moving apart: fraction of g's clear moves (> 2 tol) in which h is clearly still
    # rather than moving (> tol), per step and over _SPAN steps.
    both_steps = count(_STRONG, _MOVING)
    apart = _fraction(count(_STRONG, _STILL), both_steps)
    apart_span = _fraction(count(_STRONG_SPAN, _STILL_SPAN), count(_STRONG_SPAN, _MOVING_SPAN))
    # (2) Contact onsets: h starts to move while g has been moving.
    under = count(_DRIVING, _ONSET)
    n_onsets = np.rint(F[_ONSET].sum(axis=1)).astype(np.int64)
    share = under / np.maximum(n_onsets, 1)[None, :]  # of h's onsets, under g's motion
    drives = (under >= need) & (share >= 0.25) & (under.T <= 0.2 * under)
    driven = drives | drives.T
    # (3) Contained without contact: over _SPAN steps h is (almost) never seen moving
    # without g, and h's starts were seen, (almost) none under g's motion: h is a
    # coordinate of g's body whose motion per step is often within noise, not a body g
    # touches.
    contained = (apart_span.T <= 0.1) & (n_onsets[None, :] >= need) & (share <= 0.1)
    score = np.maximum(apart, apart.T)
    same = (both_steps >= min_count) & ~driven & ((score <= separation) | contained
                                                   | contained.T)
    same[np.diag_indices(n)] = False
    return same, score


def _fraction(alone: np.ndarray, both: np.ndarray) -> np.ndarray:
    """alone / (alone + both), 1 where neither was seen."""
    total = alone + both
    return np.where(total > 0, alone / np.maximum(total, 1), 1.0)


def _window_count(flags: np.ndarray, length: int) -> np.ndarray:
    """Number of True among the ``length`` samples before each sample (per column)."""
    csum = np.vstack([np.zeros((1, flags.shape[1]), dtype=np.int64),
                      np.cumsum(flags, axis=0, dtype=np.int64)])
    out = np.zeros(flags.shape, dtype=np.int64)
    out[length:] = csum[length:-1] - csum[:-length - 1]
    return out


def _number_groups(groups, R):
    """Hand first (it moves in most steps), then by first motion, ties by motion count."""
    if not groups:
        return groups, R
    moving = R > 1.0
    counts = moving.sum(axis=0)
    first = np.where(moving.any(axis=0), moving.argmax(axis=0), R.shape[0])
    hand = int(np.argmax(counts))
    order = sorted(range(len(groups)),
                   key=lambda g: (g != hand, first[g], -counts[g], groups[g][0]))
    return [groups[g] for g in order], R[:, order]


def _label_modes(R: np.ndarray, starts: np.ndarray, valid: np.ndarray):
    """Mode chains and per-sample labels by following each episode's moving sets.

    Loops over runs of identical moving sets (far fewer than samples).
    """
    T, n_groups = R.shape
    mode_of = np.full(T, -1, dtype=np.int64)
    if n_groups == 0:
        return (), mode_of, ()
    bits = 1 << np.arange(n_groups, dtype=np.int64)
    moving_code = (R > 1.0).astype(np.int64) @ bits
    possible_code = (R > 0.5).astype(np.int64) @ bits
    counts = (R > 1.0).sum(axis=0)

    change = np.ones(T, dtype=bool)
    change[1:] = ((moving_code[1:] != moving_code[:-1]) | (possible_code[1:] != possible_code[:-1])
                  | starts[1:])
    run_starts = np.flatnonzero(change)
    run_ends = np.append(run_starts[1:], T)

    modes: list[tuple[int, ...]] = []
    index: dict[tuple[int, ...], int] = {}
    transitions: list[Transition] = []
    chain: tuple[int, ...] = ()
    last = -1
    for a, b in zip(run_starts, run_ends, strict=True):
        if starts[a]:
            chain, last = (), -1
        if not valid[a]:  # only the first sample of an episode (or of the log)
            continue
        new = _next_chain(chain, _members(moving_code[a]), _members(possible_code[a]),
                          modes, counts)
        if new is None:
            continue
        chain = new
        if chain not in index:
            index[chain] = len(modes)
            modes.append(chain)
        label = index[chain]
        mode_of[a:b] = label
        if last >= 0 and label != last:
            transitions.append(Transition(int(a), last, label))
        last = label
    return tuple(modes), mode_of, tuple(transitions)


def _members(code: np.int64) -> frozenset[int]:
    code = int(code)
    return frozenset(g for g in range(code.bit_length()) if code >> g & 1)


def _next_chain(chain, moving, possible, modes, counts):
    """The chain after a step with clearly ``moving`` and ``possible`` (> tol/2) groups.

    None when the step has no mode (nothing moves, or the hand does not move).
    """
    if chain and moving <= set(chain) <= possible:
        return chain  # ambiguous motion keeps the current chain
    keep = 0  # the bodies of the current chain that may still move stay in it
    while keep < len(chain) and chain[keep] in possible:
        keep += 1
    new = chain[:keep]
    if not new and 0 not in moving:
        return None
    rest = set(moving) - set(new)
    while rest:
        new += (_next_group(new, rest, modes, counts),)
        rest.discard(new[-1])
    if new not in modes:
        # A new mode needs clear evidence: prefer a known chain that continues the kept
        # bodies and that the ambiguous groups explain.
        for known in modes:
            if known[:keep] == chain[:keep] and moving <= set(known) <= possible:
                return known
    return new


def _next_group(prefix, rest, modes, counts) -> int:
    for known in modes:  # an observed chain continuing this prefix decides the order
        if len(known) > len(prefix) and known[:len(prefix)] == prefix \
                and known[len(prefix)] in rest:
            return known[len(prefix)]
    return min(rest, key=lambda g: (-counts[g], g))
