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
from scipy.sparse.csgraph import connected_components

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
        Two variables belong to different groups when one is clearly still (|Δy| <=
        tol/4) in more than this fraction of the steps in which the other clearly moves
        (|Δy| > 2 tol) and the first is not ambiguous. Coordinates of one body are still
        together only for pushes aligned with an axis (a few percent of the steps); a
        body and the one it drives separate in every step in which only the first moves.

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
        ratio = np.where(absdy > 0, absdy / tol, 0.0)
    ratio[~valid] = 0.0

    groups, static = _group_variables(ratio[valid], min_count, separation)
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


def _group_variables(ratio: np.ndarray, min_count: int, separation: float):
    """Partition the variables that move into groups that move synchronously."""
    moving = ratio > 1.0
    active = np.flatnonzero(moving.sum(axis=0) >= min_count)
    static = tuple(int(a) for a in np.flatnonzero(moving.sum(axis=0) < min_count))
    r = ratio[:, active]
    # Wide margins on both sides keep noise out of the evidence: a clearly moves (> 2 tol)
    # while b clearly moves (> tol) or is clearly still (<= tol/4).
    strong = (r > 2.0).astype(np.int64)
    both = strong.T @ (r > 1.0).astype(np.int64)
    alone = strong.T @ (r <= 0.25).astype(np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        apart = np.where(alone + both > 0, alone / (alone + both), 1.0)
    # A driver is already moving when what it drives starts to move after a rest (contact
    # onset); the reverse never happens. Counting such onsets (after `_REST` samples of
    # clear stillness) separates the two even when the driven body moves in most steps
    # (a tool stuck to the hand for most of the exploration). Coordinates of one body
    # start together, and clear rests of one coordinate while the other moves are rare.
    onset = (r > 1.0) & _after_rest(r <= 0.25, _REST)
    through = np.zeros_like(onset)
    through[1:] = (r[1:] > 1.0) & (r[:-1] > 1.0)
    starts_under = through.T.astype(np.int64) @ onset.astype(np.int64)  # [a, b]: b starts, a moves
    driven = (np.maximum(starts_under, starts_under.T) >= max(3, min_count)) & (
        np.minimum(starts_under, starts_under.T) <= 0.2 * np.maximum(starts_under,
                                                                     starts_under.T))
    same = (both >= min_count) & (np.maximum(apart, apart.T) <= separation) & ~driven
    n, labels = connected_components(same, directed=False)
    groups = [tuple(int(a) for a in active[labels == c]) for c in range(n)]
    return groups, static


_REST = 10  # samples of clear stillness before a start of motion counts as an onset


def _after_rest(still: np.ndarray, length: int) -> np.ndarray:
    """True at samples preceded by ``length`` still samples (per column)."""
    csum = np.vstack([np.zeros((1, still.shape[1]), dtype=np.int64),
                      np.cumsum(still, axis=0, dtype=np.int64)])
    out = np.zeros_like(still)
    out[length:] = (csum[length:-1] - csum[:-length - 1]) == length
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
