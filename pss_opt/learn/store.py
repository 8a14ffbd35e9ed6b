"""A versioned, self-describing file format for learned objects (no pickle).

One file is one NumPy ``.npz`` archive (a zip of ``.npy`` members, deflate-compressed, as
``numpy.savez_compressed`` writes it; ``numpy.load(path, allow_pickle=False)`` reads it):

- ``__meta__.json``: a 0-d unicode array holding JSON metadata::

      {"store": 1,                       # layout of this module's encoding
       "kind": "pss_opt.BodySchema",     # what the file holds, checked on load
       "version": 2,                     # the kind's format version
       "pss_opt": "0.1.0", "numpy": "2.4.0", "python": "3.12.3",
       "created": "2025-01-01T12:00:00Z",
       "root": <tree>}

- one ``.npy`` member per distinct array, named by its place in the object
  (``log/theta``, ``kinematics/Yl_``, ``boundaries/0/svm/support_vectors_``); an array
  reachable twice (the same object) is stored once and comes back as one object.

The tree describes the object recursively; each node is one of::

    null, true/false, 12, 1.5, "text"             None, bool, int, float, str
    {"float": "nan" | "inf" | "-inf"}             non-finite floats (strict JSON)
    {"complex": [re, im]}
    {"tuple": [...]}, {"list": [...]}
    {"dict": {key: node}}, {"mappingproxy": {...}} str keys, in order
    {"array": member, "dtype": "<f8", "shape": [n, d], "writeable": false}
    {"array": member, ..., "scalar": true}        a NumPy scalar, as a 0-d array
    {"enum": "module:qualname", "name": "OPTIMAL"}
    {"dataclass": "module:qualname", "fields": {name: node}}
    {"namedtuple": "module:qualname", "fields": {name: node}}
    {"estimator": "module:qualname", "params": {...}, "learned": {...}}
    {"state": "module:qualname", "value": node}

Classes are found again by module and qualified name, and only in modules under
``pss_opt.``; anything else is refused, so loading a file never runs foreign code.

- **Dataclasses** store their ``init`` fields only and are re-created by calling the
  class, so ``__post_init__`` re-derives caches and ``init=False`` fields.
- **Estimators** (scikit-learn convention: ``__init__`` stores keyword options, ``fit``
  sets public attributes ending in ``_``) store their options and learned attributes;
  private attributes (KD-trees, caches) are not stored. When every argument of ``fit``
  is kept as a learned attribute of the same name plus ``_`` (``MotionMap.fit(Yk, Yl)``
  → ``Yk_``, ``Yl_``), loading re-runs ``fit`` on the stored data, which rebuilds the
  caches, and checks that it reproduces every other learned attribute exactly.
- A class may instead define ``_to_state(self)`` returning a storable object and a
  classmethod ``_from_state(cls, state)`` that rebuilds the instance from it.
"""

from __future__ import annotations

import dataclasses
import datetime
import enum
import importlib
import inspect
import json
import os
import platform
import re
import zipfile
import zlib
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from ..errors import InvalidInputError, SchemaFileError

__all__ = ["save", "load", "LAYOUT"]

LAYOUT = 1  # version of the tree encoding above
_META = "__meta__.json"
_PACKAGE = "pss_opt"


# --------------------------------------------------------------------------- public API


def save(obj: Any, path: str | os.PathLike, *, kind: str, version: int) -> Path:
    """Write ``obj`` to ``path`` (exactly that name, no suffix added).

    The file is written to a temporary name and renamed, so a failed save never leaves
    a half-written file under ``path``.

    Parameters
    ----------
    obj : a storable object (see the module docstring).
    path : the file to write; an existing file is replaced.
    kind : what the file holds (``"pss_opt.BodySchema"``); :func:`load` checks it.
    version : the format version of ``kind`` that ``obj`` is written in.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    InvalidInputError
        ``obj`` holds something that cannot be stored (a class from outside
        ``pss_opt``, a dict with non-string keys, an object array, a cycle).
    """
    if not isinstance(kind, str) or not kind:
        raise InvalidInputError(f"kind must be a non-empty string, got {kind!r}")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise InvalidInputError(f"version must be a positive integer, got {version!r}")
    path = Path(path)
    if not path.parent.is_dir():
        raise InvalidInputError(f"{path}: the directory {path.parent} does not exist; "
                                f"create it first")
    encoder = _Encoder()
    root = encoder.node(obj, ())
    from .. import __version__

    meta = {"store": LAYOUT, "kind": kind, "version": version, "pss_opt": __version__,
            "numpy": np.__version__, "python": platform.python_version(),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "root": root}
    members = {_META: np.array(json.dumps(meta, allow_nan=False)), **encoder.arrays}
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        # What numpy.savez_compressed writes, without its keyword arguments (a member
        # named "file" would clash) and with allow_pickle=False on the writing side too.
        with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as archive:
            for name, arr in members.items():
                with archive.open(name + ".npy", "w", force_zip64=True) as file:
                    np.lib.format.write_array(file, arr, allow_pickle=False)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def load(path: str | os.PathLike, *, kind: str, version: int, oldest: int | None = None
         ) -> Any:
    """Read an object written by :func:`save` with the same ``kind``.

    ``version`` is the newest format version this code reads, ``oldest`` (default
    ``version``) the oldest: newer files are refused (upgrade pss_opt), and so are older
    ones (re-create them).

    Raises
    ------
    SchemaFileError
        The file is missing, truncated or corrupt, not written by ``pss_opt``, holds
        another kind, was written by a newer ``pss_opt``, or refers to an array or a
        class that does not exist.
    """
    path = Path(path)
    if not path.is_file():
        raise SchemaFileError(f"{path}: no such file; check the path (files are written "
                              f"by save())")
    if not zipfile.is_zipfile(path):
        raise SchemaFileError(f"{path}: not an npz (zip) archive: the file is truncated or "
                              f"corrupt, or is not a pss_opt file; save it again")
    try:
        with np.load(path, allow_pickle=False) as archive:
            meta = _read_meta(path, archive)
            _check_versions(path, meta, kind, version, version if oldest is None else oldest)
            return _Decoder(path, archive, meta).node(meta["root"], ())
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as exc:
        raise SchemaFileError(f"{path}: the file is truncated or corrupt ({exc}); save it "
                              f"again") from exc


# --------------------------------------------------------------------------- metadata


def _read_meta(path: Path, archive) -> dict:
    if _META not in archive.files:
        raise SchemaFileError(f"{path}: an npz archive without {_META}: not written by "
                              f"pss_opt (a foreign file); load it with numpy.load instead")
    text = archive[_META]
    try:
        if text.shape != () or text.dtype.kind != "U":
            raise ValueError(f"a {text.dtype} array of shape {text.shape}")
        meta = json.loads(text.item())
        if not isinstance(meta, dict) or "root" not in meta:
            raise ValueError("no 'root' entry")
    except ValueError as exc:
        raise SchemaFileError(f"{path}: unreadable {_META} ({exc}); the file is corrupt, "
                              f"save it again") from None
    return meta


def _check_versions(path: Path, meta: dict, kind: str, version: int, oldest: int) -> None:
    if meta.get("kind") != kind:
        raise SchemaFileError(f"{path}: holds a {meta.get('kind')!r} file, not a {kind!r} "
                              f"file; pass a file of the right kind")
    written_by = meta.get("pss_opt", "an unknown version")
    for what, found, supported, low in (("file layout", meta.get("store"), LAYOUT, LAYOUT),
                                        (f"{kind} format", meta.get("version"), version,
                                         oldest)):
        if not isinstance(found, int) or isinstance(found, bool):
            raise SchemaFileError(f"{path}: {_META} has no valid {what} version "
                                  f"({found!r}); the file is corrupt, save it again")
        if found > supported:
            raise SchemaFileError(f"{path}: {what} version {found} was written by a newer "
                                  f"pss_opt ({written_by}); this one reads up to version "
                                  f"{supported}: upgrade pss_opt")
        if found < low:
            raise SchemaFileError(f"{path}: {what} version {found} (pss_opt {written_by}) "
                                  f"is older than this pss_opt reads (version {low}); "
                                  f"re-create the file")


# --------------------------------------------------------------------------- encoding


def _where(path: tuple) -> str:
    """``obj.log.theta``, ``obj.info['a b']``, ``obj.boundaries[0]``: where in the object."""
    return "obj" + "".join(f".{p}" if isinstance(p, str) and p.isidentifier() else f"[{p!r}]"
                           for p in path)


def _class_path(cls: type, path: tuple) -> str:
    module = cls.__module__
    if not (module == _PACKAGE or module.startswith(_PACKAGE + ".")) \
            or "<locals>" in cls.__qualname__:
        raise InvalidInputError(f"{_where(path)}: cannot store a {module}.{cls.__qualname__}; "
                                f"only containers, arrays, scalars and classes defined at "
                                f"the top of a pss_opt module are storable")
    return f"{module}:{cls.__qualname__}"


class _Encoder:
    """Turns an object into a JSON tree, collecting its arrays as npz members."""

    def __init__(self):
        self.arrays: dict[str, np.ndarray] = {}
        self._seen: dict[int, str] = {}  # id(array) -> member name
        self._active: set[int] = set()  # containers on the current path (cycle check)

    def node(self, obj, path: tuple):
        if obj is None or type(obj) in (bool, int, str):
            return obj
        if type(obj) is float:
            return obj if np.isfinite(obj) else {"float": repr(obj)}
        if type(obj) is complex:
            return {"complex": [self.node(obj.real, path), self.node(obj.imag, path)]}
        if isinstance(obj, enum.Enum):
            return {"enum": _class_path(type(obj), path), "name": obj.name}
        if type(obj) is np.ndarray:
            return self._array(obj, path)
        if isinstance(obj, np.generic):
            return {**self._array(np.asarray(obj), path), "scalar": True}
        if id(obj) in self._active:
            raise InvalidInputError(f"{_where(path)}: the object contains itself; cannot store "
                                    f"a cycle")
        self._active.add(id(obj))
        try:
            return self._composite(obj, path)
        finally:
            self._active.discard(id(obj))

    def _composite(self, obj, path: tuple):
        cls = type(obj)
        if cls in (tuple, list):
            return {cls.__name__: [self.node(v, (*path, i)) for i, v in enumerate(obj)]}
        if cls in (dict, MappingProxyType):
            bad = [k for k in obj if type(k) is not str]
            if bad:
                raise InvalidInputError(f"{_where(path)}: dict keys must be strings to be "
                                        f"stored, got {bad[0]!r}")
            tag = "dict" if cls is dict else "mappingproxy"
            return {tag: {k: self.node(v, (*path, k)) for k, v in obj.items()}}
        name = _class_path(cls, path)
        if callable(getattr(cls, "_to_state", None)) and callable(getattr(cls, "_from_state",
                                                                           None)):
            return {"state": name, "value": self.node(obj._to_state(), path)}
        if dataclasses.is_dataclass(obj):
            return {"dataclass": name, "fields": self._fields(
                {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init},
                path)}
        if isinstance(obj, tuple) and hasattr(cls, "_fields"):
            return {"namedtuple": name, "fields": self._fields(obj._asdict(), path)}
        params = _init_params(cls, path)
        missing = [p for p in params if not hasattr(obj, p)]
        if missing or not hasattr(obj, "__dict__"):
            raise InvalidInputError(f"{_where(path)}: cannot store a {cls.__qualname__}: it "
                                    f"keeps no attribute for the options {missing} of its "
                                    f"__init__; define _to_state() and _from_state() for it")
        learned = {k: v for k, v in vars(obj).items() if k.endswith("_")
                   and not k.startswith("_")}
        private = [k for k in vars(obj) if k.startswith("_")]
        if private and not _refits(cls, learned):
            raise InvalidInputError(f"{_where(path)}: cannot store a {cls.__qualname__}: its "
                                    f"private attributes {private} are not stored and fit() "
                                    f"cannot rebuild them; define _to_state() and "
                                    f"_from_state() for it")
        return {"estimator": name,
                "params": self._fields({p: getattr(obj, p) for p in params}, path),
                "learned": self._fields(learned, path)}

    def _fields(self, values: dict, path: tuple) -> dict:
        return {k: self.node(v, (*path, k)) for k, v in values.items()}

    def _array(self, arr: np.ndarray, path: tuple) -> dict:
        if arr.dtype.hasobject:
            raise InvalidInputError(f"{_where(path)}: cannot store an array of Python objects "
                                    f"(dtype {arr.dtype}); use a numeric or string dtype")
        member = self._seen.get(id(arr))
        if member is None:
            # Readable names from the path, restricted to characters every zip reader
            # keeps (dict keys may hold anything).
            member = re.sub(r"[^A-Za-z0-9_./-]", "_", "/".join(map(str, path))) or "root"
            while member in self.arrays or member == _META:
                member += "'"
            self.arrays[member] = arr
            self._seen[id(arr)] = member  # self.arrays keeps arr alive: its id stays unique
        return {"array": member, "dtype": arr.dtype.str, "shape": list(arr.shape),
                "writeable": bool(arr.flags.writeable)}


def _init_params(cls: type, path: tuple) -> list[str]:
    """The keyword options of ``cls.__init__`` (scikit-learn's ``get_params`` rule)."""
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    if any(p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD) for p in params):
        raise InvalidInputError(f"{_where(path)}: cannot store a {cls.__qualname__}: its "
                                f"__init__ takes *args or **kwargs; define _to_state() and "
                                f"_from_state() for it")
    return [p.name for p in params]


def _refits(cls: type, learned: dict) -> list[str] | None:
    """The required arguments of ``cls.fit`` if each is kept as a learned ``<name>_``."""
    fit = getattr(cls, "fit", None)
    if not callable(fit) or not learned:
        return None
    args = [p.name for p in list(inspect.signature(fit).parameters.values())[1:]
            if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    return args if args and all(f"{a}_" in learned for a in args) else None


# --------------------------------------------------------------------------- decoding


class _Decoder:
    """Rebuilds the object from the tree, reading arrays from the archive."""

    def __init__(self, path: Path, archive, meta: dict):
        self.path = path
        self.archive = archive
        self.written_by = meta.get("pss_opt", "an unknown version")
        self._arrays: dict[str, np.ndarray] = {}

    def fail(self, where: tuple, message: str) -> SchemaFileError:
        return SchemaFileError(f"{self.path}: {_where(where)}: {message}")

    def node(self, node, path: tuple):
        if node is None or type(node) in (bool, int, float, str):
            return node
        if type(node) is not dict or len(node) < 1:
            raise self.fail(path, f"unreadable entry {node!r}; the file is corrupt")
        tag = next(iter(node))
        handler = getattr(self, f"_{tag}", None)
        if handler is None:
            raise self.fail(path, f"unknown entry type {tag!r}; the file is corrupt or was "
                                  f"written by a newer pss_opt (upgrade)")
        try:
            return handler(node, path)
        except (KeyError, TypeError, IndexError, AttributeError, ValueError) as exc:
            raise self.fail(path, f"malformed {tag!r} entry ({exc}); the file is "
                                  f"corrupt") from None

    def _float(self, node, path):
        value = float(node["float"])
        if np.isfinite(value):
            raise self.fail(path, f"a tagged float must be nan or ±inf, got {value}")
        return value

    def _complex(self, node, path):
        re, im = node["complex"]
        return complex(self.node(re, path), self.node(im, path))

    def _tuple(self, node, path):
        return tuple(self.node(v, (*path, i)) for i, v in enumerate(node["tuple"]))

    def _list(self, node, path):
        return [self.node(v, (*path, i)) for i, v in enumerate(node["list"])]

    def _dict(self, node, path):
        return {k: self.node(v, (*path, k)) for k, v in node["dict"].items()}

    def _mappingproxy(self, node, path):
        return MappingProxyType(self._dict({"dict": node["mappingproxy"]}, path))

    def _array(self, node, path):
        member = node["array"]
        arr = self._arrays.get(member)
        if arr is None:
            if member not in self.archive.files:
                raise self.fail(path, f"array {member!r} is missing from the archive; the "
                                      f"file is incomplete or was edited, save it again")
            arr = self.archive[member]
            if arr.dtype.str != node["dtype"] or list(arr.shape) != node["shape"]:
                raise self.fail(path, f"array {member!r} is {arr.dtype.str} {arr.shape}, the "
                                      f"metadata says {node['dtype']} {tuple(node['shape'])}; "
                                      f"the file was edited, save it again")
            arr.setflags(write=bool(node["writeable"]))
            self._arrays[member] = arr
        return arr[()] if node.get("scalar") else arr

    def _enum(self, node, path):
        cls = self._class(node["enum"], path, enum.Enum)
        try:
            return cls[node["name"]]
        except KeyError:
            raise self.fail(path, f"{cls.__qualname__} has no member {node['name']!r} any "
                                  f"more (file written by pss_opt {self.written_by})") from None

    def _dataclass(self, node, path):
        cls = self._class(node["dataclass"], path)
        if not dataclasses.is_dataclass(cls):
            raise self.fail(path, f"{node['dataclass']} is no longer a dataclass (file written "
                                  f"by pss_opt {self.written_by})")
        return self._create(cls, path, **self._fields(node["fields"], path))

    def _namedtuple(self, node, path):
        cls = self._class(node["namedtuple"], path, tuple)
        return self._create(cls, path, **self._fields(node["fields"], path))

    def _state(self, node, path):
        cls = self._class(node["state"], path)
        if not callable(getattr(cls, "_from_state", None)):
            raise self.fail(path, f"{node['state']} has no _from_state() any more (file "
                                  f"written by pss_opt {self.written_by})")
        return self._call(cls._from_state, cls, path, self.node(node["value"], path))

    def _estimator(self, node, path):
        cls = self._class(node["estimator"], path)
        obj = self._create(cls, path, **self._fields(node["params"], path))
        learned = self._fields(node["learned"], path)
        fit_args = _refits(cls, learned)
        if fit_args:
            # Re-fitting rebuilds what is not stored (KD-trees, caches); it must reproduce
            # the stored learned attributes, or the file and the code disagree.
            self._call(obj.fit, cls, path, *(learned[f"{a}_"] for a in fit_args))
            for name, value in learned.items():
                if not _equal(getattr(obj, name, _MISSING), value):
                    raise self.fail(path, f"re-fitting {cls.__qualname__} does not reproduce "
                                          f"its stored {name}; the file (pss_opt "
                                          f"{self.written_by}) and this code disagree")
        vars(obj).update(learned)
        return obj

    def _fields(self, fields: dict, path: tuple) -> dict:
        return {k: self.node(v, (*path, k)) for k, v in fields.items()}

    def _class(self, name: str, path: tuple, base: type = object) -> type:
        module, _, qualname = name.partition(":")
        if not (module == _PACKAGE or module.startswith(_PACKAGE + ".")):
            raise self.fail(path, f"refusing to create {name!r}: only classes from pss_opt "
                                  f"modules are loaded; the file was tampered with")
        try:
            cls = importlib.import_module(module)
            for part in qualname.split("."):
                cls = getattr(cls, part)
        except (ImportError, AttributeError, ValueError):
            raise self.fail(path, f"class {name!r} no longer exists (file written by pss_opt "
                                  f"{self.written_by}); load it with that version") from None
        if not (isinstance(cls, type) and issubclass(cls, base)
                and f"{cls.__module__}:{cls.__qualname__}" == name):
            raise self.fail(path, f"{name!r} is not a storable pss_opt class; the file was "
                                  f"tampered with")
        return cls

    def _create(self, cls: type, path: tuple, **kwargs):
        return self._call(cls, cls, path, **kwargs)

    def _call(self, func, cls: type, path: tuple, *args, **kwargs):
        try:
            return func(*args, **kwargs)
        except SchemaFileError:
            raise
        except Exception as exc:  # the class changed: report which and what it said
            raise self.fail(path, f"cannot re-create {cls.__qualname__} ({type(exc).__name__}: "
                                  f"{exc}); the file was written by pss_opt {self.written_by}"
                                  f", load it with that version") from exc


_MISSING = object()


def _equal(a, b) -> bool:
    """Exact equality of stored values (arrays bit for bit, NaN equal to NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return (type(a) is type(b) and a.dtype == b.dtype and a.shape == b.shape
                and a.tobytes() == b.tobytes())
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (a != a and b != b)
    if type(a) in (tuple, list) and type(a) is type(b):
        return len(a) == len(b) and all(map(_equal, a, b))
    return type(a) is type(b) and bool(a == b)
