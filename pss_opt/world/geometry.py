"""Contact geometry through pymunk shapes: bodies, penetration tests, minimal pushes.

pymunk is used as a geometry engine only (no dynamics): every body is kinematic, poses
are set directly, and contacts are resolved quasi-statically by moving the touched body
the minimal distance out of the toucher (paper section 2, case 2 of section 4.2).
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # the world reads problem specs but never imports the problem module
    from ..problem import ObjectSpec, Problem, ShapeSpec

__all__ = ["Body", "Blocked", "distance", "penetration", "push_out", "start_overlaps", "TOUCH_TOL"]

TOUCH_TOL = 1e-7  # depth below which two shapes count as touching, not interfering
_MARGIN = 1e-9  # extra push so that a resolved contact is not seen again


def _make_shapes(spec: ShapeSpec, body, radius: float = 0.0):
    import pymunk

    if spec.kind == "circle":
        return [pymunk.Circle(body, spec.radius)]
    if spec.kind == "box":
        return [pymunk.Poly.create_box(body, spec.size)]
    if spec.kind == "polygon":
        return [pymunk.Poly(body, list(spec.vertices))]
    a, b = spec.legs
    t = spec.thickness / 2
    handle = [(-a, -t), (t, -t), (t, t), (-a, t)]  # along local −x from the corner
    hook = [(-t, -b), (t, -b), (t, t), (-t, t)]  # along local −y from the corner
    return [pymunk.Poly(body, handle), pymunk.Poly(body, hook)]


def _min_width(vertices: np.ndarray) -> float:
    """Smallest width of a convex polygon: over its edges, the farthest vertex from the
    edge's line."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.c_[-edges[:, 1], edges[:, 0]] / np.linalg.norm(edges, axis=1)[:, None]
    return float(np.min(np.abs((vertices[None] - vertices[:, None]) @ normals[..., None]
                               ).max(axis=1)))


class Body:
    """One rigid body in the plane: a pose ``(x, y, angle)`` and its pymunk shapes."""

    def __init__(self, name: str, spec: ShapeSpec, space):
        import pymunk

        self.name = name
        self.spec = spec
        self.pm = pymunk.Body(body_type=pymunk.Body.KINEMATIC)
        self.shapes = _make_shapes(spec, self.pm)
        self._space = space
        space.add(self.pm, *self.shapes)
        self.pose = np.zeros(3)
        # Conservative radius of the shape about its pose, for cheap far-apart tests.
        if spec.kind == "circle":
            self.bound = spec.radius
        else:
            verts = np.array([v for s in self.shapes for v in s.get_vertices()])
            self.bound = float(np.linalg.norm(verts, axis=1).max())
        self.width = 2 * spec.radius if spec.kind == "circle" else min(
            _min_width(np.array([tuple(v) for v in shape.get_vertices()]))
            for shape in self.shapes)
        self.local_vertices = (np.zeros((1, 2)) if spec.kind == "circle" else
                               np.array([tuple(v) for s in self.shapes for v in s.get_vertices()]))

    def set_pose(self, pose) -> None:
        self.pose = np.array(pose, dtype=float)
        self.pm.position = (float(self.pose[0]), float(self.pose[1]))
        self.pm.angle = float(self.pose[2])
        # Shapes keep their old geometry until re-indexed: stale poses give bogus contacts.
        self._space.reindex_shapes_for_body(self.pm)

    def world_vertices(self) -> np.ndarray:
        c, s = np.cos(self.pose[2]), np.sin(self.pose[2])
        R = np.array([[c, -s], [s, c]])
        return self.local_vertices @ R.T + self.pose[:2]


def _contact(sa, sb):
    """``(normal sa→sb, signed distance)`` of two shapes, or ``None`` for two polygons
    that do not overlap. Pairs with a circle use point queries (exact, and immune to the
    flipped distance sign pymunk's ``shapes_collide`` gives for polygon–circle pairs)."""
    import pymunk

    if isinstance(sa, pymunk.Circle) or isinstance(sb, pymunk.Circle):
        circle, other = (sa, sb) if isinstance(sa, pymunk.Circle) else (sb, sa)
        query = other.point_query(circle.body.local_to_world(circle.offset))
        towards_circle = np.array([query.gradient.x, query.gradient.y])
        normal = -towards_circle if circle is sa else towards_circle
        return normal, query.distance - circle.radius
    if not sa.bb.intersects(sb.bb):
        return None
    try:
        contact = sa.shapes_collide(sb)
    except AssertionError:  # pymunk asserts on shapes that do not touch
        return None
    if not contact.points:
        return None
    return np.array([contact.normal.x, contact.normal.y]), min(p.distance for p in contact.points)


def penetration(a: Body, b: Body):
    """Deepest interference of ``a`` into ``b``: ``(normal a→b, depth)`` or ``None``."""
    if np.hypot(*(a.pose[:2] - b.pose[:2])) > a.bound + b.bound + TOUCH_TOL:
        return None
    best = None
    for sa, sb in itertools.product(a.shapes, b.shapes):
        hit = _contact(sa, sb)
        if hit is not None and -hit[1] > TOUCH_TOL and (best is None or -hit[1] > best[1]):
            best = (hit[0], -hit[1])
    return best


def _shape_distance(sa, sb) -> float:
    """Signed distance between two shapes (negative when they overlap)."""
    hit = _contact(sa, sb)
    if hit is not None:
        return hit[1]
    # Separated convex polygons: the closest pair involves a vertex of one of them.
    return min(min(sb.point_query(sa.body.local_to_world(v)).distance for v in sa.get_vertices()),
               min(sa.point_query(sb.body.local_to_world(v)).distance for v in sb.get_vertices()))


def distance(a: Body, b: Body) -> float:
    """Signed distance between two bodies' shapes (negative when they interfere)."""
    return min(_shape_distance(sa, sb) for sa in a.shapes for sb in b.shapes)


def _free(a: Body, b: Body, pose) -> bool:
    b.set_pose(pose)
    return penetration(a, b) is None


class Blocked(Exception):
    """A push into the floor: the body cannot move, so the mover must stop."""


# A floor body pushed more steeply than this (|n_x| below it) presses into the floor.
MIN_FLOOR_PUSH = 0.5


def push_out(mover: Body, body: Body, *, along_x: bool, max_iter: int = 16) -> bool:
    """Move ``body`` the minimal distance out of ``mover``; returns whether it moved.

    Free bodies move along the contact normal by the depth (the minimal translation for
    convex pairs; repeated for concave unions). Bodies on a floor line move along x only,
    by the smallest shift that resolves the interference (bisection on the geometry);
    a push steeper than 60° from horizontal presses into the floor and raises
    :class:`Blocked`.
    """
    hit = penetration(mover, body)
    if hit is None:
        return False
    if along_x:
        normal, depth = hit
        if abs(normal[0]) < MIN_FLOOR_PUSH:
            raise Blocked(body.name)
        direction = np.sign(normal[0])
        start = body.pose.copy()
        lo, hi = 0.0, depth / max(abs(normal[0]), 1e-3)
        shift = np.array([direction, 0.0, 0.0])
        while not _free(mover, body, start + hi * shift):
            lo, hi = hi, 2 * hi
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            if _free(mover, body, start + mid * shift):
                hi = mid
            else:
                lo = mid
            if hi - lo < 1e-10:
                break
        body.set_pose(start + (hi + _MARGIN) * shift)
        return True
    for _ in range(max_iter):
        normal, depth = hit
        body.set_pose(body.pose + np.array([*(normal * (depth + _MARGIN)), 0.0]))
        hit = penetration(mover, body)
        if hit is None:
            return True
    return True


def _start_poses(obj: ObjectSpec, n: int = 9):
    if obj.start_low is None:
        return [np.array(obj.start)]
    axes = [np.linspace(lo, hi, n) if hi > lo else [lo]
            for lo, hi in zip(obj.start_low, obj.start_high)]
    return [np.array(p) for p in itertools.product(*axes)]


def start_overlaps(problem: Problem):
    """The first pair of bodies whose start poses (over their start ranges) overlap."""
    import pymunk

    from .arm import Arm

    space = pymunk.Space()
    arm = Arm(problem.arm.urdf, problem.arm.base, problem.arm.lower, problem.arm.upper)
    hand = Body("hand", problem.hand_shape, space)
    hand.set_pose([*arm.hand(np.array(problem.arm.theta0)), 0.0])
    bodies = [(hand, [hand.pose])]
    for obj in problem.objects:
        bodies.append((Body(obj.name, obj.shape, space), _start_poses(obj)))
    for (a, poses_a), (b, poses_b) in itertools.combinations(bodies, 2):
        for pa, pb in itertools.product(poses_a, poses_b):
            a.set_pose(pa)
            b.set_pose(pb)
            if penetration(a, b) is not None:
                return a.name, b.name
    return None
