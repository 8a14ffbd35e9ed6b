"""Problem files: read and validate a problem TOML into frozen dataclasses.

A problem file describes one world (arm, hand, objects, constraint, noise), the
exploration schedule of the paper's section 4 and the tasks to run. Every mistake in a
file raises :class:`~pss_opt.errors.ProblemFileError` naming the file, the key and what
is expected; nothing else escapes :func:`load_problem`.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .errors import ProblemFileError, UnknownNameError

__all__ = ["ShapeSpec", "ObjectSpec", "ArmSpec", "HandSpec", "Stage", "Task", "Problem",
           "load_problem", "problem_names", "PROBLEMS_DIR", "MODELS_DIR"]

_ROOT = Path(__file__).resolve().parent.parent
PROBLEMS_DIR = _ROOT / "problems"
MODELS_DIR = _ROOT / "models"

SHAPES = ("circle", "box", "polygon", "L")
HAND_SHAPES = ("circle", "point")
PLANES = ("vertical", "horizontal")
STAGE_KINDS = ("babble", "explore")
# A point hand still needs a contact radius for the geometry engine.
POINT_HAND_RADIUS = 0.01


@dataclass(frozen=True)
class ShapeSpec:
    """Geometry of one object in its own frame.

    ``circle``: ``radius``. ``box``: ``size = (width, height)`` centred on the pose.
    ``polygon``: convex ``vertices`` around the pose. ``L``: the pose is the corner; the
    handle of length ``legs[0]`` runs along local −x, the hook of length ``legs[1]`` along
    local −y, both ``thickness`` wide.
    """

    kind: str
    radius: float = 0.0
    size: tuple[float, float] = (0.0, 0.0)
    vertices: tuple[tuple[float, float], ...] = ()
    legs: tuple[float, float] = (0.0, 0.0)
    thickness: float = 0.0

    def half_height(self) -> float:
        """Distance from the pose to the lowest point, at angle 0 (for resting on a floor)."""
        if self.kind == "circle":
            return self.radius
        if self.kind == "box":
            return self.size[1] / 2
        if self.kind == "polygon":
            return -min(v[1] for v in self.vertices)
        return self.legs[1] + self.thickness / 2


@dataclass(frozen=True)
class ObjectSpec:
    """One object: name, shape, start pose ``(x, y, angle)`` and its randomisation."""

    name: str
    shape: ShapeSpec
    start: tuple[float, float, float]
    start_low: tuple[float, float, float] | None = None
    start_high: tuple[float, float, float] | None = None
    sticky: bool = False  # on first contact it pivots about its arm-side tip and sticks to the hand


@dataclass(frozen=True)
class ArmSpec:
    """The arm: a planar revolute chain from a URDF in ``models/``."""

    urdf: Path
    base: tuple[float, float]
    theta0: tuple[float, ...]
    lower: tuple[float, ...] | None
    upper: tuple[float, ...] | None
    max_step: float  # |Δθ_i| per step, rad


@dataclass(frozen=True)
class HandSpec:
    shape: str
    radius: float


@dataclass(frozen=True)
class Stage:
    """One stage of the exploration schedule (paper section 4).

    ``babble``: random Δθ. ``explore``: reach the mode whose chain has ``depth`` bodies
    (aiming at a learned boundary) and explore it while keeping it.
    """

    kind: str
    steps: int
    reset_interval: int
    depth: int = 1
    keep: bool = True


@dataclass(frozen=True)
class Task:
    """A task of the paper: drive named observations to values within ``tolerance`` (ε_d)."""

    name: str
    target: Mapping[str, float]
    tolerance: float
    theta0: tuple[float, ...] | None = None
    description: str = ""


@dataclass(frozen=True)
class Problem:
    """A validated problem file. ``make_world(seed=...)`` builds its simulated world.

    ``schedule`` holds the stages of one exploration run (section 4), ``runs`` how many
    independent runs of them :func:`pss_opt.learn` learns from (``schedule.runs``, 1
    unless the file says).
    """

    name: str
    path: Path
    description: str
    plane: str
    floor: float | None  # objects constrained to the line y = floor (1-D motion)
    arm: ArmSpec
    hand: HandSpec
    objects: tuple[ObjectSpec, ...]
    noise: float  # σ of Gaussian observation noise
    schedule: tuple[Stage, ...]
    tasks: tuple[Task, ...]
    source: Mapping[str, Any] = field(repr=False, default_factory=dict)
    runs: int = 1  # independent runs of the whole schedule, learned together

    def coordinates(self, obj: ObjectSpec) -> tuple[str, ...]:
        """Observed coordinates of ``obj``: x on a floor line, x and y for a free circle,
        x, y and angle otherwise."""
        if self.floor is not None:
            return ("x",)
        return ("x", "y") if obj.shape.kind == "circle" else ("x", "y", "angle")

    @property
    def hand_shape(self) -> ShapeSpec:
        """The hand's contact geometry: a circle (a point hand gets a small contact radius)."""
        return ShapeSpec("circle", radius=self.hand.radius)

    @property
    def body_names(self) -> tuple[str, ...]:
        return ("hand",) + tuple(o.name for o in self.objects)

    @property
    def observation_names(self) -> tuple[str, ...]:
        """Names of the unpermuted observation vector: hand then every object."""
        names = ["hand.x", "hand.y"]
        for obj in self.objects:
            names += [f"{obj.name}.{c}" for c in self.coordinates(obj)]
        return tuple(names)

    @property
    def exploration_steps(self) -> int:
        """Steps of one run of the schedule."""
        return sum(stage.steps for stage in self.schedule)

    def make_world(self, *, seed: int = 0):
        """The simulated contact world of this problem (:class:`pss_opt.world.World`)."""
        from .world import World

        return World(self, seed=seed)


def problem_names() -> tuple[str, ...]:
    """Names of the problem files shipped in ``problems/``."""
    return tuple(sorted(p.stem for p in PROBLEMS_DIR.glob("*.toml")))


def load_problem(name_or_path: str | Path) -> Problem:
    """Read a problem by name (a file stem in ``problems/``) or by path to a TOML file."""
    path = Path(name_or_path)
    if path.suffix != ".toml":
        if path.name not in problem_names() or len(path.parts) > 1:
            if not path.exists():
                raise UnknownNameError("problem", str(name_or_path), problem_names())
        else:
            path = PROBLEMS_DIR / f"{path.name}.toml"
    if not path.is_file():
        raise ProblemFileError(path, "(file)", "the file does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProblemFileError(path, "(file)", f"valid TOML ({exc})") from None
    return _Reader(path).problem(data)


_MISSING = object()


class _Reader:
    """Typed accessors that name the file and the dotted key in every error."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, key: str, expected: str):
        raise ProblemFileError(self.path, key, expected)

    def table(self, data: Mapping, key: str, *, required: bool = True,
              allowed: tuple[str, ...] = ()) -> Mapping:
        value = self._get(data, key, required, {})
        if not isinstance(value, Mapping):
            self.fail(key, "a table")
        if allowed:
            self.known(value, key, allowed)
        return value

    def known(self, table: Mapping, key: str, allowed: tuple[str, ...]) -> None:
        """Reject the first key of ``table`` not in ``allowed`` (typos are errors)."""
        unknown = sorted(set(table) - set(allowed))
        if unknown:
            where = f"{key}.{unknown[0]}" if key else unknown[0]
            self.fail(where, f"not a known key; allowed: {', '.join(allowed)}")

    def _get(self, data: Mapping, key: str, required: bool, default, leaf: str | None = None):
        leaf = key.rsplit(".", 1)[-1] if leaf is None else leaf
        if leaf not in data:
            if required:
                self.fail(key, "is missing")
            return default
        return data[leaf]

    def number(self, data: Mapping, key: str, *, default: float | None = None,
               positive: bool = False, nonnegative: bool = False,
               leaf: str | None = None) -> float:
        value = self._get(data, key, default is None, default, leaf)
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value)):
            self.fail(key, "a finite number")
        if positive and value <= 0:
            self.fail(key, f"a positive number, got {value}")
        if nonnegative and value < 0:
            self.fail(key, f"a non-negative number, got {value}")
        return float(value)

    def integer(self, data: Mapping, key: str, *, default: int | None = None,
                minimum: int = 0) -> int:
        value = self._get(data, key, default is None, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, "an integer")
        if value < minimum:
            self.fail(key, f"an integer ≥ {minimum}, got {value}")
        return int(value)

    def string(self, data: Mapping, key: str, *, default: str | None = None,
               choices: tuple[str, ...] = ()) -> str:
        value = self._get(data, key, default is None, default)
        if not isinstance(value, str) or not value:
            self.fail(key, "a non-empty string")
        if choices and value not in choices:
            self.fail(key, f"one of {', '.join(choices)}; got {value!r}")
        return value

    def boolean(self, data: Mapping, key: str, *, default: bool) -> bool:
        value = self._get(data, key, False, default)
        if not isinstance(value, bool):
            self.fail(key, "true or false")
        return value

    def vector(self, data: Mapping, key: str, *, length: int | None = None,
               required: bool = True, positive: bool = False,
               leaf: str | None = None) -> tuple[float, ...] | None:
        value = self._get(data, key, required, _MISSING, leaf)
        if value is _MISSING:
            return None
        if not isinstance(value, list) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
                for v in value):
            self.fail(key, "a list of finite numbers")
        if length is not None and len(value) != length:
            self.fail(key, f"a list of {length} numbers, got {len(value)}")
        if positive and any(v <= 0 for v in value):
            self.fail(key, "positive numbers")
        return tuple(float(v) for v in value)

    # -- sections -----------------------------------------------------------------------

    def problem(self, data: Mapping) -> Problem:
        top = ("name", "description", "plane", "floor", "noise", "arm", "hand", "objects",
               "schedule", "tasks")
        self.known(data, "", top)
        name = self.string(data, "name", default=self.path.stem)
        plane = self.string(data, "plane", choices=PLANES)
        floor = self.number(data, "floor") if "floor" in data else None
        noise = self.number(data, "noise", default=0.0, nonnegative=True)
        arm = self.arm(self.table(data, "arm", allowed=(
            "urdf", "base", "theta0", "lower", "upper", "max_step")))
        hand = self.hand(self.table(data, "hand", allowed=("shape", "radius")))
        raw_objects = data.get("objects")
        if not isinstance(raw_objects, list) or not raw_objects:
            self.fail("objects", "a non-empty array of tables ([[objects]])")
        objects = tuple(self.object(o, f"objects[{i}]", floor) for i, o in enumerate(raw_objects))
        names = [o.name for o in objects]
        for i, n in enumerate(names):
            if n == "hand" or names.index(n) != i:
                self.fail(f"objects[{i}].name", f"a unique name other than 'hand'; got {n!r}")
        if floor is not None and any(o.sticky for o in objects):
            self.fail("floor", "no floor line with sticky objects (a stuck tool leaves the floor)")
        raw_schedule = self.table(data, "schedule", allowed=("reset_interval", "runs", "stages"))
        schedule = self.schedule(raw_schedule)
        runs = self.integer(raw_schedule, "schedule.runs", default=1, minimum=1)
        problem = Problem(name=name, path=self.path,
                          description=self.string(data, "description", default=name),
                          plane=plane, floor=floor, arm=arm, hand=hand, objects=objects,
                          noise=noise, schedule=schedule, tasks=(), source=data, runs=runs)
        tasks = self.tasks(data.get("tasks", []), problem)
        problem = Problem(**{**problem.__dict__, "tasks": tasks})
        self.check_geometry(problem)
        return problem

    def arm(self, t: Mapping) -> ArmSpec:
        urdf = self.string(t, "arm.urdf")
        path = (MODELS_DIR / urdf) if not Path(urdf).is_absolute() else Path(urdf)
        if not path.is_file():
            path = (self.path.parent / urdf)
        if not path.is_file():
            available = ", ".join(sorted(p.name for p in MODELS_DIR.glob("*.urdf")))
            self.fail("arm.urdf", f"a URDF file in models/ ({available}) or a path; "
                                  f"{urdf!r} does not exist")
        theta0 = self.vector(t, "arm.theta0")
        n = len(theta0)
        lower = self.vector(t, "arm.lower", length=n, required=False)
        upper = self.vector(t, "arm.upper", length=n, required=False)
        if lower is not None and upper is not None and any(a >= b for a, b in zip(lower, upper)):
            self.fail("arm.lower", "each lower joint limit below its upper limit")
        return ArmSpec(urdf=path.resolve(), base=self.vector(t, "arm.base", length=2),
                       theta0=theta0, lower=lower, upper=upper,
                       max_step=self.number(t, "arm.max_step", positive=True))

    def hand(self, t: Mapping) -> HandSpec:
        shape = self.string(t, "hand.shape", choices=HAND_SHAPES)
        if shape == "circle":
            radius = self.number(t, "hand.radius", positive=True)
        else:
            radius = self.number(t, "hand.radius", default=POINT_HAND_RADIUS, positive=True)
        return HandSpec(shape, radius)

    def shape(self, t: Mapping, key: str) -> ShapeSpec:
        kind = self.string(t, f"{key}.shape", choices=SHAPES)
        if kind == "circle":
            return ShapeSpec(kind, radius=self.number(t, f"{key}.radius", positive=True))
        if kind == "box":
            return ShapeSpec(kind, size=self.vector(t, f"{key}.size", length=2, positive=True))
        if kind == "L":
            return ShapeSpec(kind, legs=self.vector(t, f"{key}.legs", length=2, positive=True),
                             thickness=self.number(t, f"{key}.thickness", positive=True))
        raw = t.get("vertices")
        if not isinstance(raw, list) or len(raw) < 3:
            self.fail(f"{key}.vertices", "a list of at least 3 [x, y] pairs")
        verts = tuple(self.vector({"v": v}, f"{key}.vertices[{i}]", length=2, leaf="v")
                      for i, v in enumerate(raw))
        if not _is_convex_ccw(verts):
            self.fail(f"{key}.vertices", "vertices of a convex polygon, counter-clockwise, "
                                         "with positive area")
        return ShapeSpec(kind, vertices=verts)

    def object(self, t, key: str, floor: float | None) -> ObjectSpec:
        if not isinstance(t, Mapping):
            self.fail(key, "a table")
        allowed = ("name", "shape", "radius", "size", "vertices", "legs", "thickness", "start",
                   "start_range", "sticky")
        self.known(t, key, allowed)
        name = self.string(t, f"{key}.name")
        if not name.isidentifier():
            self.fail(f"{key}.name", f"an identifier (letters, digits, _), got {name!r}")
        shape = self.shape(t, key)
        dim = 1 if floor is not None else (2 if shape.kind == "circle" else 3)
        what = "x on the floor line" if dim == 1 else ("[x, y]" if dim == 2 else "[x, y, angle]")
        start = self.vector(t, f"{key}.start", length=dim)
        low = high = None
        if "start_range" in t:
            rng = t["start_range"]
            if (not isinstance(rng, list) or len(rng) != dim
                    or not all(isinstance(r, list) and len(r) == 2 for r in rng)):
                self.fail(f"{key}.start_range", f"{dim} [low, high] pairs, one per coordinate "
                                                f"of {what}")
            pairs = [self.vector({"r": r}, f"{key}.start_range[{i}]", length=2,
                                 leaf="r")
                     for i, r in enumerate(rng)]
            if any(lo > hi for lo, hi in pairs):
                self.fail(f"{key}.start_range", "each low ≤ high")
            low, high = tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)
        sticky = self.boolean(t, f"{key}.sticky", default=False)
        return ObjectSpec(name, shape, _full_pose(start, shape, floor),
                          None if low is None else _full_pose(low, shape, floor),
                          None if high is None else _full_pose(high, shape, floor), sticky)

    def schedule(self, t: Mapping) -> tuple[Stage, ...]:
        default_reset = self.integer(t, "schedule.reset_interval", minimum=1)
        raw = t.get("stages")
        if not isinstance(raw, list) or not raw:
            self.fail("schedule.stages", "a non-empty array of tables ([[schedule.stages]])")
        stages = []
        for i, s in enumerate(raw):
            key = f"schedule.stages[{i}]"
            if not isinstance(s, Mapping):
                self.fail(key, "a table")
            allowed = ("kind", "steps", "reset_interval", "depth", "keep")
            self.known(s, key, allowed)
            stages.append(Stage(
                kind=self.string(s, f"{key}.kind", choices=STAGE_KINDS),
                steps=self.integer(s, f"{key}.steps", minimum=1),
                reset_interval=self.integer(s, f"{key}.reset_interval", default=default_reset,
                                            minimum=1),
                depth=self.integer(s, f"{key}.depth", default=1, minimum=1),
                keep=self.boolean(s, f"{key}.keep", default=True)))
        return tuple(stages)

    def tasks(self, raw, problem: Problem) -> tuple[Task, ...]:
        if not isinstance(raw, list):
            self.fail("tasks", "an array of tables ([[tasks]])")
        names = problem.observation_names
        tasks = []
        for i, t in enumerate(raw):
            key = f"tasks[{i}]"
            if not isinstance(t, Mapping):
                self.fail(key, "a table")
            allowed = ("name", "target", "tolerance", "theta0", "description")
            self.known(t, key, allowed)
            target = _flatten(self.table(t, f"{key}.target"))
            if not target:
                self.fail(f"{key}.target", "at least one '<body>.<coordinate>' = value")
            values = {}
            for obs in target:
                if obs not in names:
                    self.fail(f"{key}.target.{obs}", f"an observation name: {', '.join(names)}")
                values[obs] = self.number(target, f"{key}.target.{obs}", leaf=obs)
            bodies = {obs.split(".")[0] for obs in values}
            if len(bodies) != 1:
                self.fail(f"{key}.target", "coordinates of one body only")
            body = bodies.pop()
            whole = {n for n in names if n.split(".")[0] == body}
            angle = f"{body}.angle"
            if angle in whole and not next(o for o in problem.objects if o.name == body).sticky:
                # pushes translate a free body (world.geometry.push_out): its angle never
                # changes, so no exploration learns it and no plan can move it
                if angle in values:
                    self.fail(f"{key}.target.{angle}",
                              f"no angle: a non-sticky object is only ever translated by "
                              f"pushes, so its angle cannot be a target; give "
                              f"{body}.x and {body}.y alone")
                whole.discard(angle)
            if set(values) != whole:
                self.fail(f"{key}.target",
                          f"every coordinate of {body!r}: {', '.join(sorted(whole))}")
            theta0 = self.vector(t, f"{key}.theta0", length=len(problem.arm.theta0),
                                 required=False)
            tasks.append(Task(self.string(t, f"{key}.name"), MappingProxyType(values),
                              self.number(t, f"{key}.tolerance", positive=True), theta0,
                              self.string(t, f"{key}.description", default=" ")))
        if len({t.name for t in tasks}) != len(tasks):
            self.fail("tasks", "unique task names")
        return tuple(tasks)

    def check_geometry(self, problem: Problem) -> None:
        from .world.geometry import start_overlaps

        clash = start_overlaps(problem)
        if clash:
            a, b = clash
            self.fail("objects", f"start poses that do not overlap; {a!r} and {b!r} overlap "
                                 "(within their start ranges)")


def _flatten(table: Mapping, prefix: str = "") -> dict:
    """``{hand = {x = 1}}`` and ``{"hand.x" = 1}`` both become ``{"hand.x": 1}``."""
    flat = {}
    for k, v in table.items():
        if isinstance(v, Mapping):
            flat.update(_flatten(v, f"{prefix}{k}."))
        else:
            flat[f"{prefix}{k}"] = v
    return flat


def _full_pose(values: tuple[float, ...], shape: ShapeSpec,
               floor: float | None) -> tuple[float, float, float]:
    if floor is not None:
        return (values[0], floor + shape.half_height(), 0.0)
    if len(values) == 2:
        return (values[0], values[1], 0.0)
    return (values[0], values[1], values[2])


def _is_convex_ccw(vertices) -> bool:
    n = len(vertices)
    crosses = []
    for i in range(n):
        (x0, y0), (x1, y1), (x2, y2) = vertices[i], vertices[(i + 1) % n], vertices[(i + 2) % n]
        crosses.append((x1 - x0) * (y2 - y1) - (y1 - y0) * (x2 - x1))
    return all(c > 1e-12 for c in crosses)
