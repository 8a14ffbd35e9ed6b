"""The BodySchema file format (pss_opt.learn.store): exact round trips, clear errors."""

from __future__ import annotations

import dataclasses
import fractions
import io
import json
import math
import zipfile
from types import MappingProxyType

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays

import pss_opt as pss
from pss_opt.errors import InvalidInputError, SchemaFileError
from pss_opt.learn import store
from pss_opt.learn.log import ExplorationLog
from pss_opt.learn.modes import find_modes
from pss_opt.learn.motion_map import MotionMap
from pss_opt.learn.schema import FORMAT, VERSION, BodySchema
from pss_opt.opt import Ellipsoid, Status, fit_contour, fit_svm, min_volume_ellipsoid

META = "__meta__.json"


# --------------------------------------------------------------------------- objects


def babble(problem, steps: int, seed: int) -> ExplorationLog:
    """Joint-space babbling: a new uniform θ target every 20 steps, reset every 100."""
    world = problem.make_world(seed=seed)
    rng = np.random.default_rng(seed)
    rows = []
    for k in range(steps):
        if k % 100 == 0:
            y = world.reset()
            rows.append((world.theta, np.zeros(world.n_joints), y, True))
        if k % 20 == 0:
            target = rng.uniform(world.arm.lower, world.arm.upper)
        before = world.theta
        y = world.step(target - before)
        rows.append((world.theta, world.theta - before, y, False))
    theta, action, y, starts = map(np.array, zip(*rows, strict=True))
    return ExplorationLog(theta, action, y, starts, np.zeros(len(y), dtype=np.int64))


@pytest.fixture(scope="module")
def schema() -> BodySchema:
    """A real schema of case 2, with boundary, curve and ellipsoids inside containers."""
    log = babble(pss.load_problem("case2"), 1000, seed=0)
    modes = find_modes(log.y, log.starts)
    kinematics = MotionMap().fit(log.theta, log.y[:, list(modes.groups[0])])
    rng = np.random.default_rng(0)
    X = rng.normal(size=(60, 2))
    svm = fit_svm(X, np.where(np.linalg.norm(X, axis=1) < 1, 1, -1), sigma=1.0, nu=10.0)
    arc = np.linspace(0.3, 2.5, 6)
    curve = fit_contour(svm, np.zeros(0), np.c_[np.cos(arc), np.sin(arc)], alpha_ext=1.0,
                        alpha_int=0.01)
    ellipse = min_volume_ellipsoid(X)
    reachable = {"ellipsoids": (ellipse, Ellipsoid(np.zeros(2), np.eye(2))),
                 "paper": [ellipse.to_paper()], "s": np.linspace(0.0, 1.0, 5)}
    info = MappingProxyType({"steps": log.steps, "seconds": 1.25, "status": Status.OPTIMAL,
                             "scale": np.float32(0.5), "none": None, "nan": math.nan})
    return BodySchema(log.y.shape[1], 2, 0, log, modes, kinematics,
                      boundaries=({"svm": svm, "curves": (curve,)},), reachable=reachable,
                      info=info)


def assert_same(a, b, where: str = "obj") -> None:
    """Exactly the same object graph: types, arrays bit for bit with flags, values."""
    assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
    if isinstance(a, np.ndarray | np.generic):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), where
        assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), where
        if isinstance(a, np.ndarray):
            assert a.flags.writeable == b.flags.writeable, where
    elif dataclasses.is_dataclass(a):
        for f in dataclasses.fields(a):  # init=False fields are re-derived: compare them too
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif isinstance(a, tuple | list):
        assert len(a) == len(b), where
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            assert_same(u, v, f"{where}[{i}]")
    elif isinstance(a, dict | MappingProxyType):
        assert list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, float | complex):
        if np.all(np.isnan(np.asarray(a))):  # any NaN (payloads are not kept)
            assert np.all(np.isnan(np.asarray(b))), where
        else:
            assert np.asarray(a).tobytes() == np.asarray(b).tobytes(), where  # -0.0
    elif isinstance(a, MotionMap):
        public = sorted(k for k in vars(a) if not k.startswith("_"))
        assert public == sorted(k for k in vars(b) if not k.startswith("_")), where
        for k in public:
            assert_same(getattr(a, k), getattr(b, k), f"{where}.{k}")
    else:
        assert a == b, where


# --------------------------------------------------------------------------- round trips


def test_body_schema_round_trip_is_exact(schema, tmp_path):
    path = schema.save(tmp_path / "case2.schema")
    assert path == tmp_path / "case2.schema"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["case2.schema"]  # no temp file
    loaded = BodySchema.load(path)
    assert_same(schema, loaded)
    assert loaded.hand_indices == schema.hand_indices
    # The KD-trees are rebuilt: queries give bit-identical answers.
    q = schema.log.theta[::97]
    for method in ("predict", "jacobian"):
        assert getattr(loaded.kinematics, method)(q).tobytes() == \
            getattr(schema.kinematics, method)(q).tobytes()
    hand = schema.kinematics.predict(q)
    assert np.array_equal(loaded.kinematics.displacement(q, hand, 0.01),
                          schema.kinematics.displacement(q, hand, 0.01))
    x = np.random.default_rng(1).normal(size=(7, 2))
    svm, svm2 = schema.boundaries[0]["svm"], loaded.boundaries[0]["svm"]
    assert np.array_equal(svm.decision_function(x), svm2.decision_function(x))


def test_file_is_a_plain_npz_with_self_describing_metadata(schema, tmp_path):
    path = schema.save(tmp_path / "s")
    with np.load(path, allow_pickle=False) as archive:  # every member loads without pickle
        members = {name: archive[name] for name in archive.files}
    meta = json.loads(members.pop(META).item())
    assert (meta["kind"], meta["version"], meta["store"]) == (FORMAT, VERSION, store.LAYOUT)
    assert meta["pss_opt"] == pss.__version__ and meta["created"]
    assert meta["root"]["dataclass"] == "pss_opt.learn.schema:BodySchema"
    assert np.array_equal(members["log/y"], schema.log.y)
    assert "kinematics/Yk_" not in members  # deduplicated with log/theta


def test_unfitted_estimator_and_plain_values_round_trip(tmp_path):
    obj = (MotionMap(sigma1=0.1, method="local-linear"), 3, -0.0, 2**70, 1 + 2j, "μ",
           math.inf, True, None, [], {})
    path = store.save(obj, tmp_path / "x", kind="test", version=1)
    back = store.load(path, kind="test", version=1)
    assert_same(obj, back)
    assert back[0].method == "local-linear" and not hasattr(back[0], "Yk_")


def readonly_sometimes(pair):
    arr, frozen = pair
    arr.setflags(write=not frozen)
    return arr


DTYPES = st.sampled_from(["<f8", "<f4", ">f8", "<i8", "|i1", "<u2", "|b1", "<c16", "<U3"])
ARRAYS = st.tuples(arrays(DTYPES, array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4)),
                   st.booleans()).map(readonly_sometimes)
LEAVES = (st.none() | st.booleans() | st.integers() | st.floats() | st.complex_numbers()
          | st.text(max_size=8) | ARRAYS | arrays(DTYPES, ()).map(lambda a: a[()]))
TREES = st.recursive(
    LEAVES,
    lambda inner: (st.lists(inner, max_size=3) | st.lists(inner, max_size=3).map(tuple)
                   | st.dictionaries(st.text(max_size=6), inner, max_size=3)
                   | st.dictionaries(st.text(max_size=6), inner, max_size=3)
                   .map(MappingProxyType)),
    max_leaves=12)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    return tmp_path_factory.mktemp("hypothesis")


@settings(max_examples=80, deadline=None)
@given(TREES)
def test_nested_containers_round_trip(scratch, tree):
    path = store.save(tree, scratch / "tree", kind="test", version=1)
    assert_same(tree, store.load(path, kind="test", version=1))


# --------------------------------------------------------------------------- load errors


def rewrite(path, *, meta=None, drop=()):
    """The archive at ``path`` with ``meta(dict)`` applied to its metadata, members dropped."""
    with zipfile.ZipFile(path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    with np.load(path, allow_pickle=False) as archive:
        data = json.loads(archive[META].item())
    if meta is not None:
        meta(data)
    buffer = io.BytesIO()
    np.lib.format.write_array(buffer, np.array(json.dumps(data)))
    members[META + ".npy"] = buffer.getvalue()
    with zipfile.ZipFile(path, "w") as archive:
        for name, raw in members.items():
            if name not in drop:
                archive.writestr(name, raw)


def edit_kinematics(edit):
    def edit_meta(meta):
        edit(meta["root"]["fields"]["kinematics"])
    return edit_meta


def set_class(name: str):
    return edit_kinematics(lambda node: node.update(estimator=name))


def unknown_entry(node):
    node.clear()
    node["shape"] = [1]


def set_info_status(name: str):
    def edit(meta):
        meta["root"]["fields"]["info"]["mappingproxy"]["status"]["name"] = name
    return edit


def set_learned(name: str, scale: float):
    return edit_kinematics(lambda node: node["learned"].update({name: node["learned"][name]
                                                                 * scale}))


@pytest.mark.parametrize(("tamper", "message"), [
    (dict(meta=lambda m: m.update(version=VERSION + 1)), "newer pss_opt"),
    (dict(meta=lambda m: m.update(store=store.LAYOUT + 1)), "upgrade pss_opt"),
    (dict(meta=lambda m: m.update(version=0)), "older"),
    (dict(meta=lambda m: m.update(version="1")), "no valid"),
    (dict(meta=lambda m: m.update(kind="pss_opt.Other")), "not a 'pss_opt.BodySchema'"),
    (dict(meta=lambda m: m.pop("root")), "unreadable"),
    (dict(drop=("log/theta.npy",)), "'log/theta' is missing"),
    (dict(meta=set_class("pss_opt.learn.motion_map:Gone")), "no longer exists"),
    (dict(meta=set_class("pss_opt.gone:MotionMap")), "no longer exists"),
    (dict(meta=set_class("os:system")), "refusing"),
    (dict(meta=set_class("builtins:dict")), "refusing"),
    (dict(meta=set_class("pss_opt.learn.store:np.ndarray")), "not a storable"),
    (dict(meta=set_class("pss_opt.opt._base:Status")), "cannot re-create"),
    (dict(meta=edit_kinematics(unknown_entry)), "unknown entry type 'shape'"),
    (dict(meta=set_info_status("GONE")), "no member 'GONE'"),
    (dict(meta=set_learned("sigma1_", 2.0)), "does not reproduce its stored sigma1_"),
])
def test_tampered_file_is_a_clear_error(schema, tmp_path, tamper, message):
    path = schema.save(tmp_path / "s")
    rewrite(path, **tamper)
    with pytest.raises(SchemaFileError, match=message):
        BodySchema.load(path)


def test_version_1_file_reads_without_min_spread(schema, tmp_path):
    """A schema saved before MotionMap had ``min_spread`` (format version 1) loads with
    it None, the fixed-width fits it was learned with."""
    path = schema.save(tmp_path / "s")

    def as_version_1(meta):
        assert meta["version"] == VERSION == 2
        meta["version"] = 1
        meta["root"]["fields"]["kinematics"]["params"].pop("min_spread")

    rewrite(path, meta=as_version_1)
    old = BodySchema.load(path)
    assert old.kinematics.min_spread is None
    q = schema.log.theta[:50]
    np.testing.assert_array_equal(old.kinematics.jacobian(q), schema.kinematics.jacobian(q))


@pytest.mark.parametrize("keep", [0.0, 0.3, 0.9, 0.999])
def test_truncated_file_is_a_clear_error(schema, tmp_path, keep):
    path = schema.save(tmp_path / "s")
    raw = path.read_bytes()
    path.write_bytes(raw[:int(keep * len(raw))])
    with pytest.raises(SchemaFileError, match="truncated or corrupt"):
        BodySchema.load(path)


def test_corrupt_member_is_a_clear_error(schema, tmp_path):
    path = schema.save(tmp_path / "s")
    with zipfile.ZipFile(path) as archive:
        info = archive.getinfo("log/y.npy")
    raw = bytearray(path.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra) + 64
    raw[start:start + 16] = bytes(16)  # zero some compressed bytes of log/y
    path.write_bytes(bytes(raw))
    with pytest.raises(SchemaFileError, match="truncated or corrupt"):
        BodySchema.load(path)


def test_missing_foreign_and_wrong_files(schema, tmp_path):
    with pytest.raises(SchemaFileError, match="no such file"):
        BodySchema.load(tmp_path / "nothing")
    (tmp_path / "text").write_text("not an archive")
    with pytest.raises(SchemaFileError, match="not an npz"):
        BodySchema.load(tmp_path / "text")
    with open(tmp_path / "foreign.npz", "wb") as file:
        np.savez(file, a=np.arange(3))
    with pytest.raises(SchemaFileError, match="foreign file"):
        BodySchema.load(tmp_path / "foreign.npz")
    store.save(schema, tmp_path / "other", kind="pss_opt.Other", version=1)
    with pytest.raises(SchemaFileError, match="holds a 'pss_opt.Other' file"):
        BodySchema.load(tmp_path / "other")
    store.save(schema.log, tmp_path / "log", kind=FORMAT, version=VERSION)
    with pytest.raises(SchemaFileError, match="holds a ExplorationLog"):
        BodySchema.load(tmp_path / "log")
    # PssError: the CLI prints it as one line.
    assert issubclass(SchemaFileError, pss.PssError)


# --------------------------------------------------------------------------- save errors


class Probe:
    """A pss_opt-style class with the _to_state / _from_state protocol."""

    def __init__(self, data):
        self.data = np.asarray(data)
        self._cache = self.data.sum()

    def _to_state(self):
        return {"data": self.data}

    @classmethod
    def _from_state(cls, state):
        return cls(state["data"])


class Cached:
    """An estimator whose private cache fit() cannot rebuild from stored attributes."""

    def __init__(self, *, width: float = 1.0):
        self.width = width

    def fit(self, X):
        self.mean_ = np.mean(X)
        self._tree = object()
        return self


@pytest.fixture
def probes(monkeypatch):
    for cls in (Probe, Cached):  # pretend they live in a pss_opt module
        monkeypatch.setattr(cls, "__module__", "pss_opt.learn.store")
        monkeypatch.setattr(store, cls.__name__, cls, raising=False)


def test_state_protocol_round_trips(probes, tmp_path):
    path = store.save((Probe([1.0, 2.0]),), tmp_path / "p", kind="test", version=1)
    (back,) = store.load(path, kind="test", version=1)
    assert type(back) is Probe and np.array_equal(back.data, [1.0, 2.0]) and back._cache == 3


def cycle():
    items = []
    items.append(items)
    return items


@pytest.mark.parametrize(("obj", "message"), [
    ({"ratio": fractions.Fraction(1, 3)}, r"obj.ratio: cannot store a fractions.Fraction"),
    ([np.array([object()])], r"obj\[0\]: cannot store an array of Python objects"),
    ({1: 2}, "dict keys must be strings"),
    (cycle(), "contains itself"),
    (np.ma.masked_array([1.0]), "cannot store a numpy.ma"),
])
def test_unstorable_objects_are_refused(tmp_path, obj, message):
    with pytest.raises(InvalidInputError, match=message):
        store.save(obj, tmp_path / "x", kind="test", version=1)
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_estimator_with_unrebuildable_cache_is_refused(probes, tmp_path):
    with pytest.raises(InvalidInputError, match=r"private attributes \['_tree'\]"):
        store.save(Cached().fit([1.0, 2.0]), tmp_path / "x", kind="test", version=1)


@pytest.mark.parametrize(("kwargs", "message"), [
    (dict(kind="", version=1), "kind"), (dict(kind="k", version=0), "version"),
    (dict(kind="k", version=True), "version"),
])
def test_bad_save_arguments(tmp_path, kwargs, message):
    with pytest.raises(InvalidInputError, match=message):
        store.save(1, tmp_path / "x", **kwargs)
    with pytest.raises(InvalidInputError, match="does not exist"):
        store.save(1, tmp_path / "no" / "x", kind="k", version=1)
