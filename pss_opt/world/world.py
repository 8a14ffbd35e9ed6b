"""The simulated contact world: Pinocchio arm, pymunk contact geometry, observations.

Quasi-static (paper section 2): after the hand moves, a still object that interferes
with a moving body is moved by the minimal displacement that resolves the interference,
and the push propagates along the chain (hand → A → B) until nothing penetrates.
Objects never move by themselves; contact happens only at the hand (links pass through
objects). A sticky object (case 3's L) pivots about its arm-side tip on first contact to
resolve the interference and then moves rigidly with the tip frame until reset.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..errors import InvalidInputError, UnknownNameError
from .arm import Arm
from .geometry import Blocked, Body, distance, penetration, push_out

if TYPE_CHECKING:
    from ..problem import Problem

__all__ = ["World"]

_SUBSTEP = 0.05  # max displacement of any moving point per sub-step near objects, m
_MAX_PASSES = 20


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose ``a ∘ b`` of planar poses (x, y, angle)."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pose of ``b`` in the frame of ``a``: ``a⁻¹ ∘ b``."""
    c, s = np.cos(a[2]), np.sin(a[2])
    d = b[:2] - a[:2]
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], b[2] - a[2]])


class World:
    """A problem's world. ``reset() -> y``, ``step(dtheta) -> y``.

    The observation ``y`` is the hand position and every object's configuration,
    concatenated and permuted by a permutation drawn from ``seed``; ``observation_names``
    follows the permutation. Optional Gaussian noise of σ = ``problem.noise``.
    """

    def __init__(self, problem: Problem, *, seed: int = 0):
        import pymunk

        self.problem = problem
        self.seed = int(seed)
        spec = problem.arm
        self.arm = Arm(spec.urdf, spec.base, spec.lower, spec.upper)
        if len(spec.theta0) != self.arm.n_joints:
            raise InvalidInputError(f"{problem.path}: arm.theta0 has {len(spec.theta0)} values "
                                    f"but {spec.urdf.name} has {self.arm.n_joints} joints")
        self._space = pymunk.Space()
        self._hand = Body("hand", problem.hand_shape, self._space)
        self._objects = [Body(o.name, o.shape, self._space) for o in problem.objects]
        self._on_floor = problem.floor is not None
        # Independent streams: permutation [seed, 0], start poses [seed, 1], noise [seed, 2].
        self.permutation = np.random.default_rng([self.seed, 0]).permutation(
            len(problem.observation_names))
        self.observation_names = tuple(problem.observation_names[i] for i in self.permutation)
        self._slices = self._coordinate_slices()
        self.reset(seed=self.seed)

    # -- public API ----------------------------------------------------------------------

    @property
    def n_joints(self) -> int:
        return self.arm.n_joints

    @property
    def observation_dim(self) -> int:
        return len(self.observation_names)

    @property
    def theta(self) -> np.ndarray:
        return self._theta.copy()

    @property
    def max_step(self) -> float:
        return self.problem.arm.max_step

    def reset(self, *, seed: int | tuple[int, ...] | None = None, theta=None) -> np.ndarray:
        """Put arm and objects at their start (object starts drawn from their ranges).

        ``seed`` restarts the start-pose and noise streams, [*seed, 1] and [*seed, 2]: an
        int, or a tuple of ints for a family of independent streams (``pss.learn`` gives
        run r > 0 of a seed the streams (seed, r), so runs can explore in parallel).
        """
        if seed is not None:
            key = self._seed_key(seed)
            self._start_rng = np.random.default_rng([*key, 1])
            self._noise_rng = np.random.default_rng([*key, 2])
        theta = self.problem.arm.theta0 if theta is None else theta
        self._theta = self.arm.clip(self._check(theta, "theta"))
        self._attached: tuple[Body, np.ndarray] | None = None
        for body, spec in zip(self._objects, self.problem.objects):
            pose = np.array(spec.start)
            if spec.start_low is not None:
                pose = self._start_rng.uniform(spec.start_low, spec.start_high)
            body.set_pose(pose)
        self._hand.set_pose([*self.arm.hand(self._theta), 0.0])
        return self.observe()

    @staticmethod
    def _seed_key(seed) -> list[int]:
        key = list(seed) if isinstance(seed, tuple | list) else [seed]
        if not key or not all(isinstance(k, int | np.integer) and not isinstance(k, bool)
                              and k >= 0 for k in key):
            raise InvalidInputError(f"seed must be a non-negative int or a tuple of them, "
                                    f"got {seed!r}")
        return [int(k) for k in key]

    def step(self, dtheta) -> np.ndarray:
        """Apply ``u = Δθ`` (clipped to ``max_step`` and the joint limits) and resolve contacts."""
        u = np.clip(self._check(dtheta, "dtheta"), -self.max_step, self.max_step)
        target = self.arm.clip(self._theta + u)
        u = target - self._theta
        n_sub = self._substeps(u)
        for k in range(1, n_sub + 1):
            theta = self._theta + u / n_sub if k < n_sub else target
            hand = self.arm.hand(theta)
            if self._on_floor and hand[1] - self.problem.hand.radius < self.problem.floor:
                break  # the floor stops the hand
            saved = self._snapshot()
            self._theta = theta
            try:
                self._move_chain(hand)
            except Blocked:  # pressing an object into the floor: the arm stops here
                self._restore(saved)
                break
        return self.observe()

    def _snapshot(self):
        return (self._theta.copy(), self._attached,
                [b.pose.copy() for b in (self._hand, *self._objects)])

    def _restore(self, saved) -> None:
        self._theta, self._attached, poses = saved
        for body, pose in zip((self._hand, *self._objects), poses):
            body.set_pose(pose)

    def observe(self) -> np.ndarray:
        y = self.true_observation()
        if self.problem.noise > 0:
            y = y + self._noise_rng.normal(0.0, self.problem.noise, size=y.shape)
        return y

    # -- ground truth (for tests and validation; the learner never sees these) ----------

    def true_observation(self) -> np.ndarray:
        """The noise-free, permuted observation vector."""
        values = [self._hand.pose[:2]]
        for body, spec in zip(self._objects, self.problem.objects):
            values.append(body.pose[[0] if self._on_floor else
                                    ([0, 1] if spec.shape.kind == "circle" else [0, 1, 2])])
        return np.concatenate(values)[self.permutation]

    def hand_position(self) -> np.ndarray:
        """The hand (tip frame) position from Pinocchio's forward kinematics."""
        return self.arm.hand(self._theta)

    def hand_jacobian(self, theta=None) -> np.ndarray:
        return self.arm.jacobian(self._theta if theta is None else self._check(theta, "theta"))

    def object_pose(self, name: str) -> np.ndarray:
        """``(x, y, angle)`` of the named object."""
        for body in self._objects:
            if body.name == name:
                return body.pose.copy()
        raise UnknownNameError("object", name, [b.name for b in self._objects])

    @property
    def attached(self) -> str | None:
        """Name of the object stuck to the hand, if any."""
        return None if self._attached is None else self._attached[0].name

    def touching(self, tol: float = 1e-6) -> frozenset[frozenset[str]]:
        """Pairs of body names whose shapes are within ``tol`` of each other (a stuck
        tool always touches the hand)."""
        import itertools

        pairs = set()
        if self._attached is not None:
            pairs.add(frozenset(("hand", self.attached)))
        for a, b in itertools.combinations([self._hand, *self._objects], 2):
            if np.hypot(*(a.pose[:2] - b.pose[:2])) <= a.bound + b.bound + tol \
                    and distance(a, b) <= tol:
                pairs.add(frozenset((a.name, b.name)))
        return frozenset(pairs)

    def distance(self, a: str, b: str) -> float:
        """Signed distance between two named bodies' shapes (negative: interference)."""
        bodies = {body.name: body for body in (self._hand, *self._objects)}
        for name in (a, b):
            if name not in bodies:
                raise UnknownNameError("body", name, bodies)
        return distance(bodies[a], bodies[b])

    def true_groups(self) -> tuple[tuple[int, ...], ...]:
        """Indices (into the permuted y) of each body's coordinates: hand first."""
        return tuple(tuple(sorted(int(j) for j in s)) for s in self._slices)

    def bodies(self):
        """(name, shape spec, pose) of the hand and every object, for drawing."""
        out = [("hand", self.problem.hand_shape, self._hand.pose.copy())]
        out += [(b.name, b.spec, b.pose.copy()) for b in self._objects]
        return out

    # -- internals -----------------------------------------------------------------------

    def _check(self, values, name: str) -> np.ndarray:
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise InvalidInputError(f"{name} must be {self.n_joints} numbers") from None
        if arr.shape != (self.n_joints,):
            raise InvalidInputError(f"{name} must have shape ({self.n_joints},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise InvalidInputError(f"{name} contains NaN or infinite values: {arr}")
        return arr

    def _coordinate_slices(self):
        inverse = np.argsort(self.permutation)
        slices, start = [], 0
        for body in self.problem.body_names:
            n = sum(1 for name in self.problem.observation_names if name.split(".")[0] == body)
            slices.append(inverse[start:start + n])
            start += n
        return slices

    def _substeps(self, u: np.ndarray) -> int:
        """One step in free space; near objects, sub-steps short enough that no moving
        point travels more than half the thinnest width involved (no tunnelling)."""
        lever = self.arm.reach + (self._attached[0].bound * 2 if self._attached else 0.0)
        sweep = float(np.abs(u).sum()) * lever
        movers = [self._attached[0]] if self._attached else [self._hand]
        clearance = min(np.hypot(*(m.pose[:2] - b.pose[:2])) - m.bound - b.bound
                        for m in movers for b in self._objects if b is not m)
        if clearance > sweep + 1e-6:
            return 1
        width = min(b.width for b in (*movers, *self._objects))
        return max(1, int(np.ceil(sweep / min(_SUBSTEP, 0.5 * width))))

    def _move_chain(self, hand: np.ndarray) -> None:
        self._hand.set_pose([*hand, 0.0])
        if self._attached is not None:
            body, rel = self._attached
            body.set_pose(_compose(self.arm.tip_pose(self._theta), rel))
            active = [body]
        else:
            active = [self._hand]
            for obj, spec in zip(self._objects, self.problem.objects):
                if spec.sticky and penetration(self._hand, obj) is not None:
                    self._attach(obj)
                    active = [obj]
                    break
        self._resolve(active)

    def _attach(self, obj: Body) -> None:
        """Pivot ``obj`` about its vertex nearest the arm base until the hand no longer
        penetrates it (smallest rotation), then fix its pose in the tip frame."""
        verts = obj.world_vertices()
        pivot = verts[np.argmin(np.linalg.norm(verts - self.arm.base, axis=1))]
        start = obj.pose.copy()

        def rotated(phi: float) -> np.ndarray:
            c, s = np.cos(phi), np.sin(phi)
            d = start[:2] - pivot
            return np.array([pivot[0] + c * d[0] - s * d[1], pivot[1] + s * d[0] + c * d[1],
                             start[2] + phi])

        def free(phi: float) -> bool:
            obj.set_pose(rotated(phi))
            return penetration(self._hand, obj) is None

        best = None
        grid = np.linspace(0.0, np.pi, 361)[1:]
        for sign in (1.0, -1.0):
            hit = next((g for g in grid if free(sign * g)), None)
            if hit is None:
                continue
            lo, hi = hit - grid[0], hit
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if free(sign * mid) else (mid, hi)
            if best is None or hi < abs(best):
                best = sign * hi
        if best is None:
            obj.set_pose(start)
            push_out(self._hand, obj, along_x=False)
        else:
            obj.set_pose(rotated(best))
        self._attached = (obj, _relative(self.arm.tip_pose(self._theta), obj.pose))

    def _resolve(self, active: list[Body]) -> None:
        """Push bodies out of moving bodies along the chain until nothing penetrates."""
        held = {id(self._hand)} | ({id(self._attached[0])} if self._attached else set())
        for _ in range(_MAX_PASSES):
            changed = False
            i = 0
            while i < len(active):
                mover = active[i]
                for body in self._objects:
                    if id(body) in held or body is mover:
                        continue
                    if body in active and active.index(body) < i:
                        continue  # upstream bodies are not pushed back
                    if push_out(mover, body, along_x=self._on_floor):
                        changed = True
                        if body not in active:
                            active.append(body)
                i += 1
            if not changed:
                return
