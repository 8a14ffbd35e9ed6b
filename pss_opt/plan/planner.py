"""Trajectory generation and control through modes (paper 3.7, Algorithm 2, Eq. 3.44).

:meth:`Planner.plan` is steps 1–4 (4'): the target body k* gives the target mode i*
(T(i*) = k*), the reachable regions give a transition sequence τ† through it and the
boundary parameters s† of its transitions, and the subgoals are the boundary points
z_ij(s†). :meth:`Planner.execute` is step 5 in closed loop on a world: the tip of the
current mode's chain moves toward the current subgoal (or the target, in the target mode)
by steps that keep the mode (:func:`pss_opt.opt.keep_step` with every neighbouring
boundary, and Eq. 3.44's exception for the next boundary near its subgoal); the tip's
step is converted down the chain of motion maps to the hand and through the learned
kinematics to Δθ (5(c)-ii). Modes are detected from which groups moved; a lost contact
triggers a new plan from where the bodies are.

Everything here sees arrays only: θ and **y** (observation names are translated to
indices at the API boundary, :mod:`pss_opt.plan.query`).

Decisions where the paper is silent:

- Boundary rows are normalised, F/‖∇_k F‖ ≥ ε_b, so ε_b is a distance in the units of
  y^(k) (about the distance to the boundary near it) rather than SVM units.
- Only boundaries *out of* the current mode are kept (the paper's F_{i,h}). The boundary
  back to the previous mode (losing the contact) is not a row: linearised in the tip's
  variables with the driver held still, it would forbid pushing the tip away from its
  driver, i.e. pushing at all; contact is kept by the motion maps instead.
- Subgoals are recomputed at every step at the current y^(ℓ) (5(a): b_0 is the level
  nearest y^(ℓ)(t)) and carried onto F([z; y^(ℓ)(t)]) = 0 by continuation from the curve's
  level (carried along the boundary's contact frame when it has one,
  :meth:`~pss_opt.learn.boundary.ModeBoundary.curve_for`; then predictor along the
  implicit function F(z, ℓ) = 0, Newton corrector along ∇_k F),
  so a curve fitted at another level still gives a point of the boundary where the body
  is now. Going around the boundary into the next mode follows the planned level's curve
  carried the same way (the current level's curve may cover only part of the body).
  Past the route's end, while the kept step makes little progress toward a subgoal
  beyond it, the tip goes on along the level set of F through it, in the route's
  direction at its end (:meth:`_Run._beyond`): the boundary continues past the contacts
  its curve was traced through.
- A contact that was just lost is regained where it was: while the effect body is still
  where the last step in contact left it, the subgoal is the tip's configuration at that
  step (an observed point of the boundary at exactly this level), unless that step moved
  the body away from its target.
  A boundary without curves (too few events per level) gets its subgoal the same way, from
  the median contact configuration of its events.
- Where the logged pushes from near the planned subgoal (within ε_p, carried along the
  contact frame to the body's place now) took the target body away from its target, the
  subgoal is the carried logged contact nearest to it among those that pushed the body
  within 45° of the direction to its target (:meth:`_Run._pushing_contact`; logged
  steps in the boundary's target mode that were in contact before the step). Case 1
  seed 3: the one level's curve covers the box's left face only (4 of the 47 contacts
  are on the right face, at other box places), s† is its top-left end, and pushes from
  there move the box away from x = 0.5; now the hand goes to a logged right-face
  contact (past the route's end, see above) and pushes the box there (68 steps).
- Close to its subgoal the tip keeps moving into the boundary (along −∇_k F): the subgoal
  lies on the learned F = 0, and the contact may begin a little further in. The step in
  is (γ − ‖goal − tip‖), at least 0.3 γ (``_PROGRESS``): alone it vanishes at a tip just
  under γ from a goal behind it (a box's lost contact regained: the hand crept in by
  0.3 mm steps and stopped). Cases 1–3, seeds 0–9: the same successes and steps but for
  two of case 1's runs (push-box seed 2: 107 → 106 steps, push-ball-with-box seed 4:
  76 → 77); the final errors differ in 7 runs (case 1 seeds 2–4 and 7–9, case 2 seed 0).
- A target body without any learned reachable region (its transitions had no curve levels,
  e.g. case 1's box → ball), or whose only regions were learned with the bodies at other
  levels than now (Eq. 3.32) or are only near the target (``extrapolate``), is planned by
  backward chaining: the subgoal on the boundary into its mode becomes the target of the
  body before it. Such a plan has region ``"chained"``: reachability is not checked by data.
- In the target mode of a direct push (hand → tip, both of one dimension) the tip's step
  is not converted by the motion map (Eq. 3.14 averages the pushes it has seen and cannot
  push beyond them: the body slides off the hand) but steered along the learned contact
  frame, as in exploration (:meth:`_Run._push`). Longer chains keep the motion maps.
  The steering gain is g = 3 (``_STEER``): with g = 2 the ball of case 2 seed 3 drifts
  10 cm off the line, is pushed past the target and lost (final error 1.1); g = 3, 4
  and 6 all reach the target on seeds 0–9 (10/10 each, against 9/10 with g = 2).
  A step whose last push moved the tip away from its goal (m · d < 0) is not steered by
  it: a face that only translates (a box, not a ball) cannot be turned back by steering,
  and the hand had pushed the body on and on (a box free in the plane pushed past the
  target's foot point, 0.6 m on; a ball of a two-ball world, final error 1.14). The hand
  then moves along d, leaves that contact and the lost contact brings a new plan. It never
  applies on the paper's cases (cases 2 and 3, seeds 0–9: identical runs).
- A tip within 1.25 γ of its subgoal that is already past the learned F = 0 of the next
  boundary without contact goes on into it along −∇_k F, by γ per step and without that
  boundary's row, while it stays past F = 0 and within ``_REACH`` of the subgoal
  (:meth:`_Run._deeper`). The learned F = 0 may lie off the body (case 1 seed 7: fitted
  at boxes 0.68–1.07 with the paper's kernel, it lies 15 cm right of the box at 0.648),
  and 5(c)'s go-in step (γ − ‖goal − tip‖) ∇ shrinks to nothing at ‖goal − tip‖ = γ,
  where the tip stalled for good; now the contact is reached 13 cm further in (61 steps).
- A target mode whose chain holds a body stuck to the hand between hand and tip (more
  coordinates than the hand; case 3's L) is entered the way exploration entered it: the
  plan replays the recorded Δθ of an observed onset from an episode that started as this
  one (or, from another arm pose or once off the record, follows its recorded hand path
  with the learned kinematics; :mod:`pss_opt.plan.approach`, ``Plan.approach``), the
  onset whose first step in contact moved the effect most toward the target. A subgoal
  z(s†) is a pose of the stuck body seen under some grip, and under this episode's grip it
  is in general unreachable; the same path gives the same grip and the same contact. In
  that mode the effect is pushed by contact-frame steering with gain g = 8, and a lost
  contact is pushed on for up to 8 steps before a re-plan (it is regained as the ball
  rolls along the L). The ball meets a face of the L, not a round hand, and drifts off d
  along it; measured on case 3 seeds 0–9 (both tasks, with the exploration of
  :mod:`pss_opt.learn.explore`): g = 2, 3, 4, 6, 8, 12 reach 10, 13, 15, 16, 16, 16 of
  the 20 targets; the 4 left are outside every learned region (Algorithm 2 then raises
  UnreachableTargetError). Before (subgoals approached by the grip's Jacobian): 1/20.
- Margins widen by ε_b for every step in which the commanded tip moved nothing (a learned
  F = 0 that lies inside the body, e.g. over a box top that was never touched), until a
  step moves the tip freely again. The step after one that moved nothing slides along
  the level set of the next boundary's F through the tip, the way the planned route runs
  to the subgoal (the route's direction minus its part along ∇_k F,
  :meth:`_Run._slide`): the blocked straight line is left. Case 1 seed 2 pressed the box
  top (its F = 0 4.5–9 cm inside the top, never touched) for 600 steps; now it slides
  over it and reaches the right face (101 steps).
- A boundary that blocks the straight way and is not the one into the next mode (an
  obstacle: case 2's ball on the way to a hand target) is followed along its curve toward
  the curve's point nearest the goal, not toward the curve end nearer the goal: a curve
  around most of a body has both ends on the same side of it. Case 2 with four runs
  (``pss.learn(runs=4)``), seeds 1 and 4: the ball's curve at its start runs from 167° to
  141° (seed 4: 174° to 151°) around it, the hand met it at 140°, at an end, and stalled
  there for 600 steps, 0.66 from the target; now it goes over the ball (62 steps, no
  contact). Cases 1–3 with one run and with four runs, seeds 0–9, every task: otherwise
  the same successes, steps within one.
- When the keep-step QP is infeasible (already inside a margin), the step retries with
  zero margins, then moves straight back out along the violated rows' gradients; each
  counts as a fallback.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import lsq_linear

from ..errors import InvalidInputError, SolverError, UnknownNameError, UnreachableTargetError
from ..learn.log import path_steps
from ..learn.motion_map import contact_frame
from ..opt import BoundaryRows, keep_step
from ..opt._base import as_finite_array, frozen
from .approach import RecordedApproach, recorded_approach
from .query import Target, resolve_target

__all__ = ["Planner", "Plan", "Result", "Trajectory"]

_NEWTON = 20  # Newton steps moving a subgoal onto F = 0
_GAMMA = 0.02  # the default γ when the observations are (nearly) noise-free
_MAX_STALLS = 10  # margins widen by ε_b per step that moved nothing, up to this many
_REACH = 0.3  # farthest a subgoal may move onto F = 0, units of y^(k)
_ROUTE_POINTS = 41  # samples of a curve followed around a boundary (Run._route)
_LEVEL_STEP = 0.02  # continuation step of a subgoal between levels, units of y^(ℓ)
_DEEPER = 1.25  # within this many γ of its subgoal a tip past F = 0 goes on in (Run._deeper)
_SLIDE_TURNS = 4  # a slide turns out from F's level set by 90°/this per stalled step
_STEER = 3.0  # g of the push steering (Run._push), > 1 for a straight push
_STEER_GRIPPED = 8.0  # g of a push through a body stuck to the hand (module notes)
_PATIENCE = 8  # steps a push through a stuck body may lose its contact before a re-plan
_FOLLOW = (0.06, 0.02)  # hand step along a recorded path: on the way, into the contact
_WAYPOINT_STEPS = 5  # steps spent at most on one waypoint of a recorded path
_INTO_CONTACT = 10  # steps along the recorded heading after the path, if no contact yet
_GRIP_MIN = 4  # steps in a mode before its tip's Jacobian in θ is fitted (Run._grip_step)
_GRIP_WINDOW = 8  # the latest steps it is fitted to (it varies with θ)
_GRIP_PROGRESS = 0.3  # below this fraction of the desired step, go into the next boundary
_PROGRESS = 0.3  # a kept step this short a fraction of the desired one "makes little progress"


@dataclass(frozen=True, eq=False)
class Plan:
    """Steps 1–4 (4') of Algorithm 2: how the target is to be reached.

    Attributes
    ----------
    target : Target
        k* and y*^(k*) (group index and values in the group's index order).
    target_mode : int
        i*, the mode whose chain has k* at its tip.
    sequence : tuple of int
        τ†, the modes to go through, ending in i*.
    s : ndarray, shape (len(sequence) − 1,)
        s†: the boundary parameter aimed at on each transition.
    levels : tuple of int
        The level b of each transition's curve that s† belongs to (Eq. 3.32; −1: the
        level nearest the effect body wherever it is).
    subgoals : tuple of ndarray
        z_ij(s†) of each transition at the start configuration, in the coordinates of the
        transition's cause group (the tip of mode i).
    region : str
        Which region made the target reachable: ``"raw"`` (3.6.1), ``"fitted"`` or
        ``"interpolated"`` (3.6.2, step 4'), ``"extrapolated"`` (outside every region but
        within the planner's ``extrapolate`` distance of one) or ``"chained"`` (no region
        learned for the target body; see the module notes).
    margin : float
        How deep inside that region the target is (0 on its surface, 1 at its centre;
        minus the distance to the nearest region for ``"extrapolated"``, NaN for
        ``"chained"``).
    subgoal_indices : tuple of tuple of int
        The indices into **y** of each subgoal's coordinates.
    approach : RecordedApproach or None
        For a target mode whose chain holds a body stuck to the hand (more coordinates
        than the hand): the observed onset whose recorded hand path is followed into it
        (:mod:`pss_opt.plan.approach`); None: the subgoals are approached directly.
    """

    target: Target
    target_mode: int
    sequence: tuple[int, ...]
    s: np.ndarray
    levels: tuple[int, ...]
    subgoals: tuple[np.ndarray, ...]
    region: str
    margin: float

    subgoal_indices: tuple[tuple[int, ...], ...] = ()
    approach: RecordedApproach | None = None

    @property
    def transitions(self) -> tuple[tuple[int, int], ...]:
        """The mode transitions (i, j) of τ†, in order."""
        return tuple(zip(self.sequence[:-1], self.sequence[1:]))


@dataclass(frozen=True, eq=False)
class Trajectory:
    """What happened at every control step (row 0: the start).

    Attributes
    ----------
    theta : ndarray (n + 1, n_joints)
    y : ndarray (n + 1, L_o)
    mode : ndarray of int (n + 1,), the mode detected after each step (-1: none moved).
    """

    theta: np.ndarray
    y: np.ndarray
    mode: np.ndarray


@dataclass(frozen=True, eq=False)
class Result:
    """The outcome of :meth:`Planner.execute`.

    Attributes
    ----------
    success : bool
        ‖y^(k*) − y*‖ < ε_d was reached.
    final_error : float
        ‖y^(k*) − y*‖ at the end.
    steps : int
        Control steps taken.
    modes : tuple of int
        Modes visited, in order, without repeats of consecutive ones.
    trajectory : Trajectory
    plan : Plan
        The plan in force at the end (the first one unless ``replans > 0``).
    replans : int
        New plans made after a contact was lost or an unplanned mode was entered.
    fallbacks : int
        Steps whose keep-step QP was infeasible (see the module notes).
    unplanned : int
        Transitions into modes that were not next in the plan.
    plan_seconds, execute_seconds : float
        Time of the first plan query (steps 1–4) and of the whole execution.
    keep_steps : tuple of (desired, BoundaryRows, max_step)
        Every mode-keeping QP met on the way (Alg. 1 / Eq. 3.44), for solver comparisons.
    """

    success: bool
    final_error: float
    steps: int
    modes: tuple[int, ...]
    trajectory: Trajectory = field(repr=False)
    plan: Plan = field(repr=False)
    replans: int
    fallbacks: int
    unplanned: int
    plan_seconds: float
    execute_seconds: float
    keep_steps: tuple = field(default=(), repr=False)


class Planner:
    """Plans and executes tasks through the modes of a learned body schema (Algorithm 2).

    Parameters
    ----------
    schema : BodySchema
        From :func:`pss_opt.learn`; needs its boundaries and reachable regions.
    region : {"raw", "ellipsoid"}
        Reachable regions of step 4 (raw samples, 3.6.1) or 4' (ellipsoids interpolated
        over s, 3.6.2).
    solver : str
        Solver of the mode-keeping step (``available_solvers("keep_step")``).
    gamma : float, optional
        γ of 5(c)-i: length of the tip's desired step, units of **y**. Default 0.02, or
        twice the largest stillness tolerance of the learned modes (``still_tol``) when
        that is larger: with observation noise a smaller move reads as no motion, and
        contact reads as lost (case 2 at noise σ = 2e-3 learns a tolerance of 0.02; at
        γ = 0.02 its push-ball re-planned 109 times and ended 0.38 off, at 0.04 it
        reaches the target). Without noise the tolerance is ~1e-9: 0.02.
    eps_b : float
        ε_b: distance to keep from every boundary out of the current mode (units of the
        tip's variables; rows are normalised, see the module notes).
    eps_p : float
        ε_p of Eq. 3.44: within this distance of its subgoal the next boundary may be
        crossed.
    tolerance : float
        ε_d, default stopping distance to the target (a task may give its own).
    extrapolate : float
        Accept a target up to this distance outside every learned reachable region,
        planned through the region nearest to it (``Plan.region == "extrapolated"``);
        0 (the default) is Algorithm 2's rule: such a target is unreachable.
    horizon : float
        Boundaries whose linearised distance |F|/‖∇_k F‖ exceeds this are not rows of the
        step: they are out of reach of one step, or F is flat there (far from its data).
    max_joint_step : float, optional
        Largest |Δθ_i| per step; default the largest step in the exploration log.
    """

    def __init__(self, schema, *, region: str = "raw", solver: str = "clarabel",
                 gamma: float | None = None, eps_b: float = 0.02, eps_p: float = 0.05,
                 tolerance: float = 0.02, extrapolate: float = 0.0, horizon: float = 0.1,
                 max_joint_step: float | None = None):
        self.schema = schema
        self.region = region
        self.solver = solver
        self.gamma = max(_GAMMA, 2.0 * float(np.max(schema.modes.still_tol))) \
            if gamma is None else gamma
        self.eps_b = eps_b
        self.eps_p = eps_p
        self.tolerance = tolerance
        self.extrapolate = extrapolate
        self.horizon = horizon
        self.max_joint_step = max_joint_step
        self._frames: dict[int, np.ndarray | None] = {}
        self._pushes: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._check_options()

    def _check_options(self) -> None:
        if self.region not in ("raw", "ellipsoid"):
            raise InvalidInputError(f"region must be 'raw' or 'ellipsoid', got {self.region!r}")
        for name in ("gamma", "eps_p", "tolerance", "horizon"):
            value = getattr(self, name)
            if not (np.isscalar(value) and np.isfinite(value) and value > 0):
                raise InvalidInputError(f"{name} must be a positive number, got {value!r}")
        for name in ("eps_b", "extrapolate"):
            value = getattr(self, name)
            if not (np.isscalar(value) and np.isfinite(value) and value >= 0):
                raise InvalidInputError(f"{name} must be a non-negative number, got {value!r}")
        if self.schema.reachable is None:
            raise InvalidInputError("the schema has no reachable regions; learn it with "
                                    "every stage (pss_opt.learn)")
        if self.max_joint_step is None:
            steps = np.abs(self.schema.log.action)
            self._joint_step = float(steps.max()) if steps.size else 0.0
        else:
            self._joint_step = float(self.max_joint_step)
        theta = np.asarray(self.schema.log.theta, float)
        self._theta_range = (theta.min(axis=0), theta.max(axis=0))
        if not self._joint_step > 0:
            raise InvalidInputError("max_joint_step must be positive (the exploration log "
                                    "has no motion)")

    # ------------------------------------------------------------------ steps 1–4 (4')

    def plan(self, y0, target, *, names=None) -> Plan:
        """τ†, s† and the subgoals that reach ``target`` from ``y0`` (steps 1–4, 4').

        Parameters
        ----------
        y0 : array, shape (L_o,)
            The observation at the start.
        target : ``(indices, values)``, or mapping name → value with ``names``
            Indices into **y** covering exactly one learned body, and its values.
        names : sequence of str, optional
            The observation names (``world.observation_names``), for a target by names.

        Raises
        ------
        InvalidInputError
            A malformed target or ``y0``.
        UnreachableTargetError
            The target lies outside every learned reachable region; names the nearest
            reachable point and its distance.
        """
        y0 = as_finite_array(y0, "y0", ndim=1, shape=(self.schema.observation_dim,))
        target = target if isinstance(target, Target) else resolve_target(
            target, self.schema.modes.groups, self.schema.observation_dim,
            names=None if names is None else tuple(names))
        with _named_errors(target, None if names is None else tuple(names), self.region):
            return self._plan_from(y0, target)

    def _plan_from(self, y0: np.ndarray, target: Target) -> Plan:
        """:meth:`_plan`, with the recorded approach into a target mode through a stuck
        body when the bodies are where an episode with such an onset started."""
        plan = self._plan(y0, target)
        if len(plan.sequence) < 2 or len(self.schema.modes.modes[plan.sequence[0]]) != 1 \
                or not self._stuck(plan.target_mode):
            return plan
        approach = recorded_approach(self.schema.log, self.schema.modes, y0, plan.target_mode,
                                     plan.target.values, tolerance=self.eps_b)
        return plan if approach is None else replace(plan, approach=approach)

    def _plan(self, y0: np.ndarray, target: Target) -> Plan:
        reachable = self.schema.reachable
        try:
            found = reachable.find(target.group, target.values, method=self.region, y0=y0)
        except UnknownNameError:  # no region learned for this body
            return self._chained(y0, target)
        near = None
        if not found:
            near = reachable.nearest(target.group, target.values)
            if near.distance <= self.extrapolate:  # aim through the nearest region
                stored = reachable.databases[near.database].points
                sample = stored[_nearest(stored, near.point)]
                found = reachable.find(target.group, sample, method=self.region, y0=y0)
        if not found:
            near = near or reachable.nearest(target.group, target.values)
            raise UnreachableTargetError(
                f"target {target.values.tolist()} of body {target.group} (observation "
                f"indices {list(target.indices)}) lies outside every learned reachable "
                f"region ({self.region}); the nearest reachable point is "
                f"{np.round(near.point, 4).tolist()} at distance {near.distance:.4f}",
                nearest=near.point, distance=near.distance, indices=target.indices)
        best = found[0]
        if (best.level_mismatches or near is not None) and len(best.sequence) > 2:
            # Learned where the bodies were elsewhere: chaining through the last contact
            # lets the earlier transitions use the levels of the current configuration.
            try:
                return self._chained(y0, target, best)
            except UnreachableTargetError:
                pass
        sequence = tuple(int(m) for m in best.sequence)
        s = np.asarray(best.s, dtype=float)[:len(sequence) - 1]
        levels = tuple(int(b) for b in best.levels)[:len(sequence) - 1]
        region, margin = ("extrapolated", -near.distance) if near is not None else \
            (best.kind.value, float(best.margin))
        return Plan(target, sequence[-1], sequence, frozen(s, float), levels,
                    self._subgoals(sequence, s, levels, y0), region, margin,
                    self._subgoal_indices(sequence))

    def _chained(self, y0: np.ndarray, target: Target, found=None) -> Plan:
        """Backward chaining through the boundary into the target body's mode.

        ``found`` (a region candidate learned at other levels) gives the last transition's
        s† and curve level; without one s† is the middle of the boundary (paper 4.3).
        """
        modes = self.schema.modes
        if found is not None:
            into = [self._boundary(*found.sequence[-2:])]
        else:
            into = [b for b in self.schema.boundaries if b.effect == target.group]
        if not into:
            raise UnreachableTargetError(
                f"body {target.group} (observation indices {list(target.indices)}) has no "
                f"learned reachable region and no learned contact boundary; explore it more")
        boundary = min(into, key=lambda b: len(modes.modes[b.target]))
        level = -1
        if found is not None:
            last = len(found.sequence) - 2
            s, level = float(found.s[last]), int(found.levels[last])
        else:
            s = 0.5 * boundary.curve_for(y0[list(boundary.effect_idx)]).s_max \
                if len(boundary.curves) else 0.0
        subgoal = self._subgoal(boundary, s, y0, level)
        before = self._plan(y0, Target(boundary.cause, boundary.cause_idx, frozen(subgoal, float)))
        sequence = before.sequence + (boundary.target,)
        if before.sequence[-1] != boundary.source:
            raise UnreachableTargetError(
                f"body {target.group}: the plan to bring body {boundary.cause} to its "
                f"contact {np.round(subgoal, 4).tolist()} ends in mode "
                f"{before.sequence[-1]}, not in mode {boundary.source}")
        s_all = np.append(before.s, s)
        return Plan(target, boundary.target, sequence, frozen(s_all, float),
                    before.levels + (level,), before.subgoals + (frozen(subgoal, float),),
                    "chained", float("nan"), self._subgoal_indices(sequence))

    def _boundary(self, source: int, target: int):
        for b in self.schema.boundaries:
            if (b.source, b.target) == (source, target):
                return b
        raise InvalidInputError(f"no boundary was learned for the transition {source} -> "
                                f"{target}")

    def _subgoal_indices(self, sequence) -> tuple[tuple[int, ...], ...]:
        return tuple(tuple(int(a) for a in self._boundary(i, j).cause_idx)
                     for i, j in zip(sequence[:-1], sequence[1:]))

    def _subgoals(self, sequence, s, levels, y) -> tuple[np.ndarray, ...]:
        pairs = zip(sequence[:-1], sequence[1:])
        return tuple(frozen(self._subgoal(self._boundary(i, j), float(s_e), y, b), float)
                     for (i, j), s_e, b in zip(pairs, s, levels))

    def _subgoal(self, boundary, s: float, y: np.ndarray, level: int = -1) -> np.ndarray:
        """z_ij(s) on the curve of ``level`` (−1: the level nearest the current y^(ℓ)),
        moved onto F([z; y^(ℓ)]) = 0 at the current y^(ℓ) (module notes)."""
        y_l = y[list(boundary.effect_idx)]
        dk = len(boundary.cause_idx)
        if len(boundary.curves):
            curve = boundary.curve_for(y_l, level=level if level >= 0 else None)
            z = np.asarray(curve.z(float(np.clip(s, 0.0, curve.s_max))), float)
            fixed = np.asarray(curve.fixed, float)
        else:  # midway between the free and the in-contact configurations of the events
            z = np.median(0.5 * (boundary.before[:, :dk] + boundary.after[:, :dk]), axis=0)
            fixed = np.median(boundary.after[:, dk:], axis=0)
        start = z.copy()
        z = self._transport(boundary, z[None], fixed, y_l)[0]
        # Kept only when it lands near where it started and closer to F = 0: far from
        # the data F may have no zero nearby (boundaries fitted to few events).
        f0 = abs(float(boundary.value(np.concatenate([start, y_l]))))
        f1 = abs(float(boundary.value(np.concatenate([z, y_l]))))
        moved = float(np.linalg.norm(z - start))
        reach = _REACH + float(np.linalg.norm(y_l - fixed))
        return z if np.all(np.isfinite(z)) and f1 <= f0 and moved < reach else start

    def _transport(self, boundary, z: np.ndarray, fixed: np.ndarray, y_l: np.ndarray
                   ) -> np.ndarray:
        """Points z (n, dim k) of F = 0 at level ``fixed`` carried to F = 0 at ``y_l``.

        Continuation along the boundary manifold in steps of ``_LEVEL_STEP``: predictor
        dz = −∇_k F (∇_ℓ F · dℓ)/‖∇_k F‖² (the implicit function F(z, ℓ) = 0), corrector
        Newton steps along ∇_k F, each at most γ long.
        """
        dk = len(boundary.cause_idx)
        z = np.array(z, dtype=float)
        d_level = np.asarray(y_l, float) - fixed
        n_levels = max(1, int(np.ceil(float(np.linalg.norm(d_level)) / _LEVEL_STEP)))
        for a in np.linspace(0.0, 1.0, n_levels + 1)[1:]:
            level = np.broadcast_to(fixed + a * d_level, (len(z), len(fixed)))
            if n_levels > 1:
                g_all = boundary.gradient(np.hstack([z, level]))
                g, g2 = g_all[:, :dk], np.sum(g_all[:, :dk] ** 2, axis=1)
                rate = np.where(g2 > 0.0, (g_all[:, dk:] @ d_level) / n_levels
                                / np.maximum(g2, 1e-300), 0.0)
                z = z - g * rate[:, None]
            for _ in range(_NEWTON):
                x = np.hstack([z, level])
                f, g = np.atleast_1d(boundary.value(x)), boundary.gradient(x)[:, :dk]
                g2 = np.sum(g ** 2, axis=1)
                busy = (g2 > 0.0) & (np.abs(f) >= 1e-9 * np.sqrt(g2))
                if not busy.any():
                    break
                step = np.where(busy[:, None], -(f / np.maximum(g2, 1e-300))[:, None] * g, 0.0)
                norm = np.linalg.norm(step, axis=1)
                z = z + step * np.minimum(1.0, self.gamma / np.maximum(norm, 1e-300))[:, None]
        return z

    # ------------------------------------------------------------------ step 5

    def execute(self, world, target, *, max_steps: int = 500, theta0=None,
                tolerance: float | None = None) -> Result:
        """Reach ``target`` on ``world`` in closed loop (Algorithm 2, step 5).

        Parameters
        ----------
        world
            Anything with ``step(dtheta) -> y``, ``theta`` and ``observation_names``
            (and ``reset(theta=...)`` when ``theta0`` is given).
        target : mapping name → value, or ``(indices, values)``
            E.g. ``{"ball.x": 1.9}``; the names of one body, all of its coordinates.
        max_steps : int
            Control steps before giving up.
        theta0 : array, optional
            Reset the world with the arm at θ0 first (objects at their start).
        tolerance : float, optional
            ε_d; default the planner's ``tolerance``.
        """
        clock = time.perf_counter()
        eps_d = self.tolerance if tolerance is None else tolerance
        if not (np.isscalar(eps_d) and np.isfinite(eps_d) and eps_d > 0):
            raise InvalidInputError(f"tolerance must be a positive number, got {eps_d!r}")
        if not (isinstance(max_steps, int | np.integer) and max_steps >= 0):
            raise InvalidInputError(f"max_steps must be a non-negative integer, got "
                                    f"{max_steps!r}")
        names = tuple(world.observation_names)
        if len(names) != self.schema.observation_dim:
            raise InvalidInputError(f"the world observes {len(names)} variables but the "
                                    f"schema was learned on {self.schema.observation_dim}")
        goal = resolve_target(target, self.schema.modes.groups, self.schema.observation_dim,
                              names=names)
        if theta0 is not None:
            y = np.asarray(world.reset(theta=theta0), dtype=float)
        else:  # observe without moving
            y = np.asarray(world.step(np.zeros(self.schema.n_joints)), dtype=float)
        planned = time.perf_counter()
        with _named_errors(goal, names, self.region):
            plan = self._plan_from(y, goal)
        plan_seconds = time.perf_counter() - planned

        run = _Run(self, plan, y, np.asarray(world.theta, dtype=float))
        for _ in range(max_steps):
            if goal.error(run.y) < eps_d:
                break
            dtheta = run.control(eps_d)
            y_new = np.asarray(world.step(dtheta), dtype=float)
            run.observe(np.asarray(world.theta, dtype=float), y_new)
        error = goal.error(run.y)
        modes = tuple(int(m) for n, m in enumerate(run.visited)
                      if n == 0 or m != run.visited[n - 1])
        trajectory = Trajectory(*(frozen(a, float) for a in (run.thetas, run.ys)),
                                frozen(run.mode_log, dtype=int))
        return Result(bool(error < eps_d), error, len(run.ys) - 1, modes, trajectory,
                      run.plan, run.replans, run.fallbacks, run.unplanned, plan_seconds,
                      time.perf_counter() - clock, tuple(run.keep_calls))

    # ------------------------------------------------------------------ helpers

    def _frame(self, mode: int) -> np.ndarray | None:
        """The :func:`~pss_opt.learn.motion_map.contact_frame` of ``mode``, cached; None
        unless the hand pushes the tip directly or through bodies stuck to it (chains
        whose tip has the hand's dimension, and nothing between them but stuck bodies:
        through a pushed third body the normal is not the hand's)."""
        if mode not in self._frames:
            modes = self.schema.modes
            chain = modes.modes[mode]
            hand, tip = modes.groups[chain[0]], modes.groups[chain[-1]]
            frame = None
            if len(hand) == len(tip) and (len(chain) == 2 or self._stuck(mode)):
                frame = contact_frame(self.schema.log, modes, mode)
            self._frames[mode] = frame
        return self._frames[mode]

    def _logged_pushes(self, boundary) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Logged steps in ``boundary``'s target mode that were in contact before the step:
        y^(k)(t − 1), y^(ℓ)(t − 1) and Δy^(ℓ)(t), cached (:meth:`_Run._pushing_contact`)."""
        key = id(boundary)
        if key not in self._pushes:
            log, mode_of = self.schema.log, np.asarray(self.schema.modes.mode_of)
            t = np.flatnonzero((mode_of == boundary.target) & ~np.asarray(log.starts))
            t = t[(t > 0) & (mode_of[np.maximum(t - 1, 0)] == boundary.target)]
            y = np.asarray(log.y, float)
            effect = list(boundary.effect_idx)
            self._pushes[key] = (y[t - 1][:, list(boundary.cause_idx)], y[t - 1][:, effect],
                                 y[t][:, effect] - y[t - 1][:, effect])
        return self._pushes[key]

    def _stuck(self, mode: int) -> bool:
        """Whether ``mode``'s chain holds, between the hand and the tip, a body with more
        coordinates than the hand: one stuck to it, whose pose is a function of θ at a grip
        that varies per episode."""
        modes = self.schema.modes
        chain = modes.modes[mode]
        return max(len(modes.groups[g]) for g in chain[1:-1] or chain[:1]) \
            > len(modes.groups[chain[0]])

    def _detect(self, dy: np.ndarray) -> int | None:
        """The mode whose chain is exactly the set of groups that moved (None: no motion,
        or a set that is no learned chain)."""
        modes = self.schema.modes
        tol = modes.still_tol
        moved = frozenset(g for g, idx in enumerate(modes.groups)
                          if np.any(np.abs(dy[list(idx)]) > tol[list(idx)]))
        if not moved:
            return None
        for m, chain in enumerate(modes.modes):
            if frozenset(chain) == moved:
                return m
        return None

    def _rows(self, mode: int, y: np.ndarray, next_mode: int | None, subgoal,
              extra: float = 0.0):
        """Eq. 3.44 rows for the boundaries out of ``mode``, normalised to distances.

        Returns the rows (None without any), the boundary of each row, and −∇_k F/‖∇_k F‖
        of the boundary into ``next_mode`` (None when it is not a row).
        """
        values, grads, used, transition = [], [], [], None
        for b in self.schema.boundaries:
            if b.source != mode:
                continue
            dk = len(b.cause_idx)
            x = y[list(b.x_idx)]
            g = b.gradient(x)[:dk]
            norm = float(np.linalg.norm(g))
            if not (np.isfinite(norm) and norm > 0.0):
                continue  # F overflows or is flat here, far from its data: no row
            distance = float(b.value(x)) / norm
            if not abs(distance) < self.horizon + extra:
                continue  # out of reach of this step, or F is flat here (no data)
            if b.target == next_mode:
                transition = len(values)
            values.append(distance)
            grads.append(g / norm)
            used.append(b)
        if not values:
            return None, (), None
        into = None if transition is None else -grads[transition]
        rows = BoundaryRows.from_boundaries(
            np.array(values), np.array(grads), self.eps_b + extra, transition=transition,
            position=None if transition is None else y[list(used[0].cause_idx)],
            subgoal=None if transition is None else subgoal, eps_p=self.eps_p,
            max_step=self.gamma)
        return rows, tuple(used), into


class _Run:
    """The state of one closed-loop execution: plan, stage, counters, records."""

    def __init__(self, planner: Planner, plan: Plan, y: np.ndarray, theta: np.ndarray):
        self.p = planner
        self.plan = plan
        self.stage = 0  # index into plan.sequence of the current mode
        self.y = y
        self.theta = theta
        self.follow = None  # (boundary, direction of s) while going around a boundary
        self.stalls = 0  # steps that moved nothing since the last free step: widen margins
        self.thetas, self.ys, self.mode_log = [theta], [y], [plan.sequence[0]]
        self.visited = [plan.sequence[0]]
        self.replans = self.fallbacks = self.unplanned = 0
        self.keep_calls = []  # (desired, rows, max_step) of every keep-step QP
        self._routes = {}  # the last route of _route and its key
        self.contacts = {}  # id(boundary) -> (y^(k), y^(ℓ)) of the last step in its target
        self.path, self.into = None, 0  # path_steps along plan.approach, steps past it
        self.replayed = self._replayable(plan.approach, theta, y)  # Δθ replayed so far
        self.lost = 0  # steps a push through a stuck body has been out of contact
        self._cache = {}  # (name, id(boundary)) -> (key, value) of _cached
        self._deep = None  # (replans, stage) while Run._deeper goes on into a boundary

    @property
    def mode(self) -> int:
        return self.plan.sequence[self.stage]

    def control(self, eps_d: float) -> np.ndarray:
        """Δθ for one control step (5(a)–(c))."""
        if self.plan.approach is not None and self.mode != self.plan.target_mode:
            dtheta = self._follow()
            if dtheta is not None:
                return dtheta
        p, plan, y = self.p, self.plan, self.y
        modes = p.schema.modes
        chain = modes.modes[self.mode]
        tip = list(modes.groups[chain[-1]])
        if self.mode == plan.target_mode:
            goal, next_mode = plan.target.values, None
        else:
            next_mode = plan.sequence[self.stage + 1]
            boundary = p._boundary(self.mode, next_mode)
            goal = self._last_contact(boundary)
            if goal is None:
                goal = self._planned_subgoal(boundary)
        error = goal - y[tip]
        distance = float(np.linalg.norm(error))
        desired = error * min(1.0, p.gamma / max(distance, 1e-12))  # 5(c)-i
        rows, used, into = p._rows(self.mode, y, next_mode, goal, p.eps_b * self.stalls)
        if into is not None and distance < p.gamma:  # on the subgoal: go in
            # A subgoal outside the tip (the learned F = 0 lies off the contact) must not
            # hold it back: only the part of the error along the boundary is kept then.
            # The go-in step keeps a floor: (γ − ‖goal − tip‖) alone vanishes as the tip
            # nears ‖goal − tip‖ = γ from inside, with the goal behind it (a lost contact
            # regained: a box's hand crept in by 0.3 mm steps and stopped).
            desired = desired - min(float(desired @ into), 0.0) * into \
                + max(p.gamma - distance, _PROGRESS * p.gamma) * into
        step = self._around(desired, rows, used, y[tip], goal, next_mode)
        hand = list(modes.groups[chain[0]])
        frame = p._frame(self.mode) if self.mode == plan.target_mode else None
        if frame is None and max(len(modes.groups[g]) for g in chain) > len(hand):
            grip = self._grip_step(step, tip, next_mode)
            if grip is not None:
                dtheta, jac = grip
                return self._within_range(dtheta, lambda: jac)
        if frame is not None:
            step = self._push(frame, step, tip,
                              _STEER_GRIPPED if p._stuck(self.mode) else _STEER)
        else:  # 5(c)-ii: down the chain of motion maps to the hand, then to θ.
            for cause, effect in zip(chain[-2::-1], chain[:0:-1]):
                step = p.schema.motion_map(cause, effect).displacement(
                    y[list(modes.groups[cause])], y[list(modes.groups[effect])], step)
        return self._hand_step(step)

    def _hand_step(self, step: np.ndarray) -> np.ndarray:
        """Δθ for the hand's displacement ``step`` (learned kinematics, Eq. 3.14), within
        the largest joint step and the explored joint range."""
        p = self.p
        hand = list(p.schema.modes.groups[0])
        dtheta = p.schema.kinematics.displacement(self.theta, self.y[hand], step)
        largest = float(np.max(np.abs(dtheta)))
        if not np.isfinite(largest):
            return np.zeros_like(self.theta)
        dtheta = dtheta * min(1.0, p._joint_step / max(largest, 1e-300))
        return self._within_range(dtheta, lambda: p.schema.kinematics.jacobian(self.theta))

    def _replayable(self, approach: RecordedApproach | None, theta: np.ndarray,
                    y: np.ndarray) -> int | None:
        """0 when the recorded Δθ of ``approach`` can be replayed from here (θ as recorded,
        every observation within ε_b of the record, no recorded step beyond the planner's
        largest joint step), else None (:mod:`.approach`)."""
        if approach is None or not np.allclose(theta, approach.theta, rtol=0.0, atol=1e-9):
            return None
        if len(approach.actions) and np.max(np.abs(approach.actions)) > self.p._joint_step:
            return None
        return 0 if np.max(np.abs(y - approach.states[0])) <= self.p.eps_b else None

    def _follow(self) -> np.ndarray | None:
        """The next step along the plan's recorded hand path (:mod:`.approach`): quickly
        through its waypoints, slowly along the way into the contact, then along the
        recorded heading; None once that is done without the contact."""
        approach, hand = self.plan.approach, list(self.p.schema.modes.groups[0])
        if self.replayed is not None:
            if self.replayed < len(approach.actions):
                self.replayed += 1
                return np.array(approach.actions[self.replayed - 1], dtype=float)
            self._follow_from(len(approach.waypoints))  # replayed: on into the contact
        if self.path is None:
            self._follow_from(0)
        try:
            return self._hand_step(self.path.send(self.y[hand]))
        except StopIteration:
            pass
        if self.into < _INTO_CONTACT:
            self.into += 1
            return self._hand_step(_FOLLOW[1] * approach.heading)
        return None

    def _follow_from(self, waypoint: int) -> None:
        """Follow the plan's recorded hand path on from its waypoint number ``waypoint``."""
        approach = self.plan.approach
        self.replayed, self.into = None, 0
        self.path = path_steps(approach.waypoints[waypoint:], approach.close,
                               fast=_FOLLOW[0], slow=_FOLLOW[1], per_point=_WAYPOINT_STEPS)
        next(self.path)

    def _within_range(self, dtheta: np.ndarray, jacobian) -> np.ndarray:
        """Δθ kept inside the joint range seen in exploration, as close as it allows.

        At a joint's end of range the arm does not move that joint, so the Δθ that asks
        for it moves nothing at all (a fully stretched arm stalls); instead the
        bounded least-squares Δθ realises the nearest displacement J Δθ the other joints
        can give. ``jacobian()`` gives J; it is evaluated only for a step out of range.
        """
        lo, hi = self.p._theta_range
        low, high = np.minimum(lo - self.theta, 0.0), np.maximum(hi - self.theta, 0.0)
        if np.all((dtheta >= low) & (dtheta <= high)):
            return dtheta
        jac = jacobian()
        bounded = lsq_linear(jac, jac @ dtheta, bounds=(low, high + 1e-15))
        return bounded.x if bounded.success else np.clip(dtheta, low, high)

    def _last_contact(self, boundary) -> np.ndarray | None:
        """y^(k) of the last step in ``boundary``'s target mode, while the effect body is
        still where that contact left it (a contact just lost is regained there)."""
        seen = self.contacts.get(id(boundary))
        if seen is None:
            return self._pushing_contact(boundary)
        y_k, y_l, moved = seen
        if np.linalg.norm(self.y[list(boundary.effect_idx)] - y_l) > self.p.eps_b:
            return self._pushing_contact(boundary)
        target = self.plan.target
        if target.group == boundary.effect and float(moved @ (target.values - y_l)) <= 0.0:
            return self._pushing_contact(boundary)  # that contact took the body away
        return y_k

    def _pushing_contact(self, boundary) -> np.ndarray | None:
        """:meth:`_logged_pushing_contact`, cached on what it depends on (the subgoal's key;
        the target is the run's)."""
        return self._cached("pushing", boundary, lambda: self._logged_pushing_contact(boundary))

    def _logged_pushing_contact(self, boundary) -> np.ndarray | None:
        """A logged contact that pushed the target body toward its target, carried to where
        the body is now, when the logged pushes from near the planned subgoal took it away
        (None otherwise: the planned subgoal stands).

        The steps of the exploration log in ``boundary``'s target mode give, per step, the
        cause's configuration y^(k)(t − 1) in contact, carried along the contact frame D
        to the current y^(ℓ), and the effect's displacement Δy^(ℓ)(t). A curve that covers
        only part of the body (case 1 seed 3: the box's left face) may hold s† at an end
        whose pushes go the wrong way; the subgoal is then the carried contact nearest to
        it among those whose push was within 45° of the direction to the target.
        """
        p, target = self.p, self.plan.target
        shift = getattr(boundary.svm, "shift", None)
        if target.group != boundary.effect or shift is None or not np.any(shift):
            return None
        y_l = self.y[list(boundary.effect_idx)]
        toward = target.values - y_l
        if not float(np.linalg.norm(toward)) > 0.0:
            return None
        cause_at, effect_at, moved = p._logged_pushes(boundary)
        if not len(moved):
            return None
        carried = cause_at + (y_l - effect_at) @ np.asarray(shift).T
        along = moved @ toward / np.maximum(np.linalg.norm(moved, axis=1), 1e-300) \
            / float(np.linalg.norm(toward))
        subgoal = self._planned_subgoal(boundary)
        near = np.linalg.norm(carried - subgoal, axis=1) < p.eps_p
        good = along > np.sqrt(0.5)
        if not good.any() or not near.any() or float(np.mean(along[near])) > 0.0:
            return None
        found = carried[good]
        return found[_nearest(found, subgoal)]

    def _planned_subgoal(self, boundary) -> np.ndarray:
        """:meth:`Planner._subgoal` of the stage in force, cached on what it depends on."""
        return self._cached("subgoal", boundary, lambda: self.p._subgoal(
            boundary, self.plan.s[self.stage], self.y, self.plan.levels[self.stage]))

    def _cached(self, name: str, boundary, compute):
        """``compute()``, recomputed only when the boundary, s†, the level, the target or
        the effect's y^(ℓ) change (still while the effect is not pushed)."""
        stage = self.stage
        key = (id(boundary), float(self.plan.s[stage]), self.plan.levels[stage],
               self.y[list(boundary.effect_idx)].tobytes(), self.plan.target.values.tobytes())
        slot = (name, id(boundary))
        if self._cache.get(slot, (None,))[0] != key:
            self._cache[slot] = (key, compute())
        return self._cache[slot][1]

    def _grip_step(self, step: np.ndarray, tip: list[int], next_mode: int | None
                   ) -> tuple[np.ndarray, np.ndarray] | None:
        """Δθ moving the tip along ``step`` through its Jacobian in θ for the grip in force
        (and that Jacobian).

        Through a body with more coordinates than the hand (e.g. one stuck to it at a grip
        that differs per episode) the tip's pose is a function of θ alone on a manifold of
        the arm's dimension, which the motion maps, averaged over every grip, do not know.
        J = ∂y^(tip)/∂θ is fitted by least squares to the steps since the mode was entered
        (None until there are enough of them). Where the least-squares step makes little
        progress (the subgoal is off that manifold), the tip goes into the next boundary
        along −Jᵀ∇F instead, i.e. toward contact wherever this grip allows it.
        """
        mode_log = np.asarray(self.mode_log)
        other = np.flatnonzero((mode_log != self.mode) & (mode_log != -1))
        first = int(other[-1]) + 1 if other.size else 1
        first = max(first, len(self.ys) - _GRIP_WINDOW)
        if len(self.ys) - first <= _GRIP_MIN:
            return None
        thetas, ys = np.asarray(self.thetas[first:]), np.asarray(self.ys[first:])
        d_theta, d_tip = np.diff(thetas, axis=0), np.diff(ys[:, tip], axis=0)
        gram = d_theta.T @ d_theta
        if np.linalg.matrix_rank(gram, tol=1e-6 * max(float(np.trace(gram)), 1e-300)) \
                < len(self.theta):
            return None
        jac = np.linalg.solve(gram, d_theta.T @ d_tip).T  # (tip, θ)
        dtheta = np.linalg.lstsq(jac, step, rcond=None)[0]
        achieved = jac @ dtheta
        length = float(np.linalg.norm(step))
        if next_mode is not None and float(achieved @ step) < _GRIP_PROGRESS * length ** 2:
            b = self.p._boundary(self.mode, next_mode)
            descent = -jac.T @ b.gradient(self.y[list(b.x_idx)])[:len(tip)]  # −Jᵀ∇_k F
            norm = float(np.linalg.norm(descent))
            if norm > 0.0:
                dtheta = descent / norm * self.p._joint_step
        largest = float(np.max(np.abs(dtheta)))
        if not np.isfinite(largest) or largest == 0.0:
            return None
        return dtheta * min(1.0, self.p._joint_step / largest), jac

    def _push(self, frame: np.ndarray, step: np.ndarray, tip: list[int],
              gain: float = _STEER) -> np.ndarray:
        """The hand's step that pushes the tip along ``step``, steered by its last motion.

        The hand moves along Qᵀ v, Q the orthogonal factor of the least-squares gain
        Δtip ≈ A Δhand of the mode (:meth:`Planner._frame`) and v = d + g (m − d), d the
        desired direction of the tip and m the direction it moved in the last step. A
        pushed body moves along the contact normal, so steering the hand toward the side
        the tip escapes to turns that normal back onto d (stable for g > 1): the push goes
        straight where the averaging motion maps slide off the body. A last motion away
        from the goal (m · d < 0) is not steered on: m = d (see the module notes).
        """
        length = float(np.linalg.norm(step))
        if length == 0.0:
            return np.zeros(frame.shape[1])
        d = step / length
        m = d
        if len(self.ys) > 1 and self.mode_log[-1] == self.mode:
            moved = self.ys[-1][tip] - self.ys[-2][tip]
            norm = float(np.linalg.norm(moved))
            if norm > 0.0:
                m = moved / norm
        if float(m @ d) < 0.0:
            # The last push took the tip away from its goal: no steering can bring a face
            # that only translates back round (a box pushed past the target's foot point),
            # so the hand moves along d and leaves this contact for a new plan.
            m = d
        v = d + gain * (m - d)
        return length * (frame.T @ v) / max(float(np.linalg.norm(v)), 1e-300)

    def _around(self, desired, rows, used, position, goal, next_mode) -> np.ndarray:
        """The mode-keeping step, going around a boundary that blocks the way.

        Where the nearest step keeping every row makes little progress toward the goal (a
        boundary lies across the straight way), the tip follows that boundary's curve
        z(s) at the current level (toward the subgoal on the boundary into the next mode;
        elsewhere toward the curve's point nearest the goal) until the straight step is
        free again.
        """
        p = self.p
        deeper = self._deeper(next_mode, position, goal)
        if deeper is not None:  # kept off every boundary but the one it goes into
            self.follow = None
            if rows is not None:
                keep = np.array([used[k].target != next_mode for k in rows.index], bool)
                rows = BoundaryRows(rows.values[keep], rows.gradients[keep],
                                    rows.margins[keep], rows.index[keep])
            return self._keep(deeper, rows)[0]
        slide = self._slide(next_mode, position, goal)
        if slide is not None:
            self.follow = None
            return self._keep(slide, rows)[0]
        step, active = self._keep(desired, rows)
        if not active.any():
            self.follow = None
            return step
        length = float(np.linalg.norm(desired))
        if self.follow is None and float(step @ desired) < _PROGRESS * length ** 2:
            blocking = [used[k] for k in rows.index[active] if len(used[k].curves)]
            if blocking:
                b = blocking[0]
                self.follow = (b, self._direction(b, position, goal))
        if self.follow is None:
            return step
        b, sign = self.follow
        if b not in used:
            self.follow = None
            return step
        if b.target == next_mode and len(b.curves):
            return self._along_route(b, rows, step, position, goal)
        curve = b.curve_for(self.y[list(b.effect_idx)])
        s_now = float(curve.nearest_parameter(position))
        tangent = sign * np.asarray(curve.dz(min(s_now, curve.s_max)), dtype=float)
        norm = float(np.linalg.norm(tangent))
        end = float(curve.nearest_parameter(goal))  # the subgoal, or nearest the goal
        if norm == 0.0 or sign * (end - s_now) <= 0.0:
            self.follow, self.stalls = None, 0  # at s†, or at the point nearest the goal
            return step
        return self._keep(p.gamma * tangent / norm, rows)[0]

    def _deeper(self, next_mode, position, goal) -> np.ndarray | None:
        """γ along −∇_k F of the boundary into ``next_mode`` while the tip is past the
        learned F = 0 without contact, from within ``_DEEPER`` γ of its subgoal on
        (then up to ``_REACH`` from it); None otherwise, and after a step that moved
        nothing (pressing a corner of the body into the floor, case 1 seed 13).

        The learned F = 0 may lie off the body (fitted at other levels): the contact is
        further in, and the go-in step of 5(c) shrinks to nothing at ‖goal − tip‖ = γ.
        """
        key = (self.replans, self.stage)
        latched, self._deep = self._deep == key, None
        if next_mode is None or self.mode_log[-1] == -1:
            return None  # nothing moved: something unlearned blocks the way in
        p = self.p
        distance = float(np.linalg.norm(goal - position))
        if distance > (_REACH if latched else _DEEPER * p.gamma):
            return None
        b = p._boundary(self.mode, next_mode)
        n = self._normal(b)
        if n is None or not float(b.value(self.y[list(b.x_idx)])) < 0.0:
            return None
        self._deep = key
        return -p.gamma * n

    def _slide(self, next_mode, position, goal) -> np.ndarray | None:
        """After a step that moved nothing, γ along the level set of F through the tip,
        the way the planned route runs to the subgoal, turned out of it toward +∇_k F by
        90°/``_SLIDE_TURNS`` per stalled step (None otherwise).

        Something unlearned blocks the way (a learned F = 0 inside the body, e.g. over a
        box top that was never touched, so that nothing moves): the route's direction
        with its component along ∇_k F removed keeps the tip's distance to the learned
        boundary and leaves the blocked straight line; where that is blocked too, the
        turn outward leaves the body.
        """
        if next_mode is None or len(self.ys) < 2 or self.mode_log[-1] != -1:
            return None
        b = self.p._boundary(self.mode, next_mode)
        if not len(b.curves):
            return None
        route = self._route(b)
        i_now, i_goal = _nearest(route, position), _nearest(route, goal)
        if i_now == i_goal:
            return None
        found = self._level_set(b, _chord(route, i_now, i_goal))
        if found is None:
            return None
        tangent, n = found
        angle = min(self.stalls, _SLIDE_TURNS) * np.pi / (2 * _SLIDE_TURNS)
        return self.p.gamma * (np.cos(angle) * tangent + np.sin(angle) * n)

    def _normal(self, b) -> np.ndarray | None:
        """The unit ∇_k F of ``b`` at the bodies' configuration now; None where it
        overflows or vanishes."""
        g = np.asarray(b.gradient(self.y[list(b.x_idx)]), float)[:len(b.cause_idx)]
        norm = float(np.linalg.norm(g))
        return g / norm if np.isfinite(norm) and norm > 0.0 else None

    def _level_set(self, b, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The unit part of ``direction`` along the level set of ``b``'s F through the tip
        (``direction`` minus its part along ∇_k F) and the unit ∇_k F; None where ∇_k F
        overflows or vanishes, or ``direction`` is along it."""
        n = self._normal(b)
        if n is None:
            return None
        tangent = direction - float(direction @ n) * n
        length = float(np.linalg.norm(tangent))
        return None if length == 0.0 else (tangent / length, n)

    def _along_level_set(self, b, direction: np.ndarray, rows) -> np.ndarray | None:
        """The kept step of γ along F's level set through the tip, the way of ``direction``
        (:meth:`_level_set`); None where that has no direction."""
        found = self._level_set(b, direction)
        return None if found is None else self._keep(self.p.gamma * found[0], rows)[0]

    def _along_route(self, b, rows, step, position, goal) -> np.ndarray:
        """Toward the subgoal along the curve of the planned level, carried to the
        current level (:meth:`Planner._transport`): where the bodies are now, the curve
        of their own level may cover only the part of the boundary seen there. Where the
        kept step toward the route's next points makes little progress (the route turns a
        corner closer than the margin ε_b allows), the tip slides along F's level set
        through it instead, the way the route runs (case 1 seed 2: the hand stalled for 570
        steps 2.6 cm off the box's top-left corner)."""
        route = self._route(b)
        i_now, i_goal = _nearest(route, position), _nearest(route, goal)
        if i_now == i_goal:
            beyond = self._beyond(b, rows, route, i_goal, step, position, goal)
            if beyond is not None:
                return beyond
            self.follow, self.stalls = None, 0
            return step
        k = i_now + int(np.sign(i_goal - i_now)) * min(2, abs(i_goal - i_now))
        ahead = goal if k == i_goal else route[k]
        heading = ahead - position
        norm = float(np.linalg.norm(heading))
        if norm == 0.0:
            return step
        kept = self._keep(self.p.gamma * heading / norm, rows)[0]
        if float(kept @ heading) >= _PROGRESS * self.p.gamma * norm:
            return kept
        # The way to the route's next point cuts a corner of the kept margin (the route
        # runs on F = 0, the tip is held ε_b off it): along F's level set through the tip,
        # the way the route runs here.
        slid = self._along_level_set(b, _chord(route, i_now, i_goal), rows)
        return kept if slid is None else slid

    def _beyond(self, b, rows, route, i_end, step, position, goal) -> np.ndarray | None:
        """Past the end of the route, where the kept step makes little progress toward a
        subgoal beyond it: γ along the level set of F through the tip, continuing the
        route's direction at its end (None otherwise: the route is done).

        The curve covers only the contacts seen at its level (case 1 seed 3: the box's
        left face); the boundary goes on past them, and so does the tip, until the
        straight way to the subgoal is free.
        """
        if i_end not in (0, len(route) - 1):
            return None
        error = goal - position
        if float(step @ error) >= _PROGRESS * self.p.gamma * float(np.linalg.norm(error)):
            return None
        return self._along_level_set(b, route[i_end] - route[1 if i_end == 0 else -2], rows)

    def _route(self, b) -> np.ndarray:
        """Points along the planned level's curve of ``b`` carried to the current level."""
        y_l = self.y[list(b.effect_idx)]
        level = self.plan.levels[self.stage]
        key = (id(b), level, tuple(np.round(y_l, 3)))
        if self._routes.get("key") != key:
            curve = b.curve_for(y_l, level=level if level >= 0 else None)
            points = np.asarray(curve.z(np.linspace(0.0, curve.s_max, _ROUTE_POINTS)), float)
            self._routes = {"key": key, "route": self.p._transport(
                b, points, np.asarray(curve.fixed, float), y_l)}
        return self._routes["route"]

    def _direction(self, boundary, position, goal) -> float:
        """+1 or −1: the way along the boundary's curve toward its point nearest the goal."""
        curve = boundary.curve_for(self.y[list(boundary.effect_idx)])
        s_now = float(curve.nearest_parameter(position))
        return 1.0 if float(curve.nearest_parameter(goal)) >= s_now else -1.0

    def _keep(self, desired: np.ndarray, rows) -> tuple[np.ndarray, np.ndarray]:
        """keep_step with the fallbacks of the module notes; the step and active rows."""
        p = self.p
        if rows is None or rows.n_rows == 0:
            return desired, np.zeros(0, dtype=bool)
        self.keep_calls.append((np.array(desired, dtype=float), rows, p.gamma))
        try:
            found = keep_step(desired, rows, max_step=p.gamma, solver=p.solver)
            return found.delta, found.active
        except SolverError:
            self.fallbacks += 1
        # Inside a margin already: back out toward it by at most half a step per row,
        # which a step within the bounds can always do.
        eased = BoundaryRows(rows.values, rows.gradients,
                             np.minimum(rows.margins, rows.values + 0.5 * p.gamma), rows.index)
        try:
            found = keep_step(desired, eased, max_step=p.gamma, solver=p.solver)
            return found.delta, found.active
        except SolverError:
            return np.zeros_like(desired), np.ones(rows.n_rows, dtype=bool)

    def observe(self, theta: np.ndarray, y: np.ndarray) -> None:
        """Record the step, detect the mode reached and follow or re-plan (5(d))."""
        detected = self.p._detect(y - self.y)
        for b in self.p.schema.boundaries:
            if b.target == detected:
                effect = list(b.effect_idx)
                self.contacts[id(b)] = (y[list(b.cause_idx)], y[effect],
                                        y[effect] - self.y[effect])
        if detected is None:  # commanded but nothing moved: something unlearned blocks
            self.stalls = min(self.stalls + 1, _MAX_STALLS)
        elif np.linalg.norm(y - self.y) > 0.5 * self.p.gamma:
            self.stalls = 0  # a free step again
        self.theta, self.y = theta, y
        self.thetas.append(theta)
        self.ys.append(y)
        if self.replayed is not None and self.replayed == len(self.ys) - 1 \
                and np.max(np.abs(y - self.plan.approach.states[self.replayed])) > self.p.eps_b:
            self._follow_from(self._nearest_waypoint())  # off the record
        self.mode_log.append(-1 if detected is None else detected)
        if self.mode == self.plan.target_mode and self.p._stuck(self.mode) \
                and self.p._frame(self.mode) is not None:
            # A push through a stuck body loses and regains its contact as the body rolls
            # along the tool; it keeps pushing for a while (as exploration does, 4.1).
            self.lost = 0 if detected == self.mode else self.lost + 1
            if self.lost <= _PATIENCE:
                if detected is not None and detected != self.mode:
                    self.visited.append(detected)
                return
        if detected is None or detected == self.mode:
            return
        self.visited.append(detected)
        self.follow, self.stalls = None, 0
        sequence = self.plan.sequence
        if self.stage + 1 < len(sequence) and detected == sequence[self.stage + 1]:
            self.stage += 1  # the planned transition
            return
        if detected not in sequence[:self.stage]:
            self.unplanned += 1
        self._replan(detected)

    def _replan(self, detected: int) -> None:
        """A contact was lost, or an unplanned mode entered: plan again from here."""
        self.replans += 1
        self.lost, self.replayed = 0, None
        try:
            self.plan = self.p._plan_from(self.y, self.plan.target)
        except UnreachableTargetError:
            pass  # from here the regions say no: keep the old plan
        self.path = None
        if self.plan.approach is not None:  # its hand path, on from the nearest waypoint
            self._follow_from(self._nearest_waypoint())
        modes = self.p.schema.modes.modes
        chain = modes[detected]
        # Control the deepest planned mode whose chain the detected one starts with.
        fits = [n for n, m in enumerate(self.plan.sequence) if chain[:len(modes[m])] == modes[m]]
        self.stage = max(fits) if fits else 0

    def _nearest_waypoint(self) -> int:
        return _nearest(self.plan.approach.waypoints, self.y[list(self.p.schema.modes.groups[0])])


@contextmanager
def _named_errors(target: Target, names: tuple[str, ...] | None, region: str):
    """Re-raise an :class:`UnreachableTargetError` about ``target`` itself with its
    observation names (the planner sees indices only); others (a chained plan's body
    before it, a boundary without regions) and any without ``names`` pass unchanged."""
    try:
        yield
    except UnreachableTargetError as err:
        if names is None or err.nearest is None or err.indices != target.indices:
            raise

        def named(values) -> str:
            return "{" + ", ".join(f"{names[a]} = {v:.4g}" for a, v in
                                   zip(target.indices, values, strict=True)) + "}"

        raise UnreachableTargetError(
            f"target {named(target.values)} lies outside every learned reachable region "
            f"({region}); "
            f"the nearest reachable point is {named(err.nearest)} at distance "
            f"{err.distance:.4f} (explore more, choose a target nearer to it, or let the "
            f"planner aim through that region: Planner(schema, extrapolate=<distance>))",
            nearest=err.nearest, distance=err.distance, indices=err.indices) from None


def _chord(route: np.ndarray, i_now: int, i_goal: int) -> np.ndarray:
    """The route's step from point ``i_now`` one point toward ``i_goal`` (≠ i_now)."""
    return route[i_now + int(np.sign(i_goal - i_now))] - route[i_now]


def _nearest(points: np.ndarray, point: np.ndarray) -> int:
    """Index of the row of ``points`` nearest to ``point``."""
    return int(np.argmin(np.linalg.norm(points - point, axis=1)))

