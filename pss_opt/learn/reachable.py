"""Reachable regions of the bodies (paper section 3.6, Eq. 3.31–3.43).

Where a body can be taken depends on (i) the chain of bodies that moves it, (ii) where the
bodies were when each contact began and (iii) where on each mode boundary it began. Along
every episode of the exploration log the learner follows the transition sequence
τ = [i_1, …, i_c] of modes whose chain grew (Eq. 3.31), discretises (ii) to the nearest
level y_(b) of each boundary (Eq. 3.32) and (iii) to one of ``n_s`` bins of the boundary
parameter s (Eq. 3.33), and stores for every τ and g_τ = {s̄_τ, ȳ_τ} a database D_τ(g_τ)
of the configurations of the tip body, thinned to radius R_r (Eq. 3.34). Two estimates of
the region follow:

- raw samples (3.6.1): the union of the balls of radius R_r around D_τ(g_τ) (Eq. 3.35);
- ellipsoids (3.6.2): the minimum-volume ellipsoid of every database with at least N_d
  samples (Eq. 3.40), and a least-squares line φ(s) = φ_1 s + φ_0 through their parameters
  over the last transition's s (Eq. 3.41–3.43), which interpolates and extrapolates to
  parts of the boundary with too few samples.

Boundaries are used through a small protocol (the learned ``ModeBoundary`` satisfies it):
attributes ``source``, ``target`` (modes i, j), ``cause_idx``, ``effect_idx`` (indices into
**y** of y^(k), y^(ℓ)), ``levels`` (n_levels, dim ℓ), the y_(b) of Eq. 3.32, and a method
``parameter(y_k, y_l) -> float`` (the s of a contact at y^(k) with the effect at y^(ℓ)). An
optional ``s_range(y_l) -> (s_min, s_max)`` gives the range of s discretised at a level,
and an optional ``point(s, y_l, level=None)`` the curve's z_ij(s) at y^(ℓ) (of level index
``level``, or the nearest level's); a boundary with ``point`` takes ``level=`` in
``parameter`` too.

Decisions where the paper is silent:

- A contact that breaks (the chain shrinks to a mode already in τ) truncates τ to that
  mode; what the shorter chain does next still belongs to it and to its g_τ. A new contact
  grows τ again with a new entry of g_τ. A switch to a mode that neither grows the chain
  nor is in τ ends the sequence until the chain is back to one body (the hand alone).
- The mode an episode starts in forms a sequence of length one with an empty g_τ (for the
  hand: its workspace). It has no boundary parameter to interpolate over, so the ellipsoid
  method uses its raw region.
- Eq. 3.32's level must have a curve that passes where the contact happened: when the
  cause lies farther than ``curve_distance`` from z_ij(s) of the nearest level
  (boundaries with ``point``), the contact takes the level whose curve, carried to the
  contact's y^(ℓ), passes nearest it. A level's curve covers the parts of the body touched
  at that level, and the s of a contact elsewhere names another part. Case 1 seed 6 (four
  runs) fitted one level's curve to the box's left face alone; a push on the right face,
  0.49 from it (0.12 from another level's curve), took an s on the left face, and the
  push-box task (box to the left) was aimed at the left face and never touched the box.
- A contact's s is taken at the midpoint of the cause's configurations just before and
  just after the transition, with the effect where it was just before (it had not moved
  yet); that position of the effect is the y^(ℓ) of Eq. 3.32.
- Eq. 3.33's bins are ``n_s`` equal parts of ``s_range(level)`` when the boundary has that
  method, else of the range of s observed at the level (all in one bin when it is a single
  value, e.g. the point-like boundaries of 1-D bodies). A bin's s is the mean s of its
  contacts: the value fitted in Eq. 3.42 and aimed at by the planner.
- φ(s) is linear in (log λ, ψ, d) rather than (λ, ψ, d), so that extrapolated semi-axes
  stay positive. ψ is made continuous over s by fitting each bin's φ with the previous
  bin's as reference (:meth:`Ellipsoid.to_paper`). With a single bin φ is constant.
- A database spanning fewer dimensions than its body (collinear pushes of a 2-D body) gets
  an ellipsoid of relative thickness ``regularize`` in the missing directions.
- Thinning runs in time order, so the databases are exactly those of the online rule (3.34).
"""

from __future__ import annotations

import enum
import functools
import math
import time
import warnings
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
from scipy.spatial import cKDTree

from ..errors import InvalidInputError, SolverError, UnknownNameError
from ..opt._base import as_finite_array, frozen, get_backend
from ..opt.ellipsoid import Ellipsoid, PaperParams, min_volume_ellipsoid
from .log import ExplorationLog
from .modes import ModeStructure

__all__ = ["fit_reachable", "ReachableRegions", "BoundaryBins", "Database", "EllipsoidFamily",
           "Candidate", "NearestPoint", "RegionKind"]

_METHODS = ("raw", "ellipsoid")
_GRID = 257          # s values tried per ellipsoid family before refining (step 4')
_REFINE = 40         # golden-section steps after the grid: bracket shrinks by 0.618^40
_INSIDE_TOL = 1e-9   # F_φ(y) ≤ this counts as inside (as Ellipsoid.contains)


class RegionKind(enum.Enum):
    """Which estimate of a reachable region contains a target."""

    RAW = "raw"                    # a ball of radius R_r around a stored sample (Eq. 3.35)
    FITTED = "fitted"              # the ellipsoid fitted to one bin's database (Eq. 3.40)
    INTERPOLATED = "interpolated"  # the ellipsoid family φ(s) at s† (Eq. 3.43, step 4')


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class BoundaryBins:
    """How the contacts across one boundary F_ij are discretised (Eq. 3.32–3.33).

    Attributes
    ----------
    source, target : the modes i → j.
    effect_idx : indices into **y** of y^(ℓ), ℓ = T(j).
    levels : ndarray, shape (n_levels, dim ℓ)
        The discretised y^(ℓ) values y_(b) (Eq. 3.32).
    s_range : ndarray, shape (n_levels, 2)
        The range of s divided into bins at each level; NaN where nothing was observed.
    n_bins : int
        Bins per level, n(i, j) of Eq. 3.33.
    """

    source: int
    target: int
    effect_idx: tuple[int, ...]
    levels: np.ndarray
    s_range: np.ndarray
    n_bins: int

    def level(self, y_l) -> np.ndarray:
        """Index b of the level nearest to each row of ``y_l`` (Eq. 3.32)."""
        return _nearest_level(self.levels, y_l)

    def bin(self, level, s) -> np.ndarray:
        """Bin a of parameter ``s`` at ``level`` (Eq. 3.33), clipped to the range."""
        lo, hi = self.s_range[level, 0], self.s_range[level, 1]
        width = np.where(hi > lo, hi - lo, 1.0)
        a = np.floor((np.asarray(s, dtype=float) - lo) / width * self.n_bins)
        return np.clip(np.nan_to_num(a), 0, self.n_bins - 1).astype(int)

    def centre(self, level, a) -> np.ndarray:
        """The discretised parameter s_(b)^a: the middle of bin ``a`` at ``level``."""
        lo, hi = self.s_range[level, 0], self.s_range[level, 1]
        return lo + (np.asarray(a) + 0.5) * (hi - lo) / self.n_bins


@dataclass(frozen=True, eq=False)
class Database:
    """D_τ(g_τ) of Eq. 3.34: where the tip body was seen after τ happened with g_τ.

    Attributes
    ----------
    sequence : τ = (i_1, …, i_c), modes in order.
    group : the tip body ℓ_c = T(i_c) whose configurations are stored.
    levels : b_2, …, b_c, level indices of the c − 1 transitions (Eq. 3.32).
    bins : a_{1,2}, …, a_{c−1,c}, bin indices of the transitions (Eq. 3.33).
    y_bar : ȳ_τ, the level values y_(b_e)^(ℓ_e), one array per transition (coordinates in
        the order of that boundary's ``effect_idx``).
    s_bar : ndarray, shape (c − 1,), s̄_τ: the bin centres s_(b)^a.
    s : ndarray, shape (c − 1,), the mean s of the contacts of each transition.
    points : ndarray, shape (n, dim ℓ_c), the thinned samples (Eq. 3.34).
    n_observed : samples before thinning.
    n_contacts : how many times τ with this g_τ happened.
    """

    sequence: tuple[int, ...]
    group: int
    levels: tuple[int, ...]
    bins: tuple[int, ...]
    y_bar: tuple[np.ndarray, ...] = field(repr=False)
    s_bar: np.ndarray
    s: np.ndarray
    points: np.ndarray = field(repr=False)
    n_observed: int
    n_contacts: int


@dataclass(frozen=True, eq=False)
class EllipsoidFamily:
    """Ellipsoids over the last transition's s for one τ, ȳ_τ and s̄_τ⁰ (Eq. 3.37–3.43).

    Attributes
    ----------
    sequence, group, levels : τ, its tip body and the level indices b_e (as in Database).
    prefix_bins : the bins of every transition but the last (s̄_τ⁰ of Eq. 3.37).
    prefix_s : ndarray, shape (c − 2,), the mean s of those transitions.
    databases : indices into ``ReachableRegions.databases`` of the fitted bins, by s.
    s : ndarray, shape (n_d,), the s of each fitted bin (mean of its contacts).
    ellipsoids : the minimum-volume ellipsoid of each fitted bin (Eq. 3.40).
    phi : ndarray, shape (n_d, n_p), rows [log λ, ψ, d] of the fitted ellipsoids.
    slope, intercept : ndarray, shape (n_p,), φ̄_1 and φ̄_0 of Eq. 3.42 (in log λ, ψ, d).
    s_range : ndarray, shape (2,), where φ̄(s) is searched for a target (step 4').
    """

    sequence: tuple[int, ...]
    group: int
    levels: tuple[int, ...]
    prefix_bins: tuple[int, ...]
    prefix_s: np.ndarray
    databases: tuple[int, ...]
    s: np.ndarray
    ellipsoids: tuple[Ellipsoid, ...] = field(repr=False)
    phi: np.ndarray = field(repr=False)
    slope: np.ndarray
    intercept: np.ndarray
    s_range: np.ndarray

    @property
    def dim(self) -> int:
        return self.ellipsoids[0].dim

    def params(self, s: float) -> PaperParams:
        """φ̄(s) = φ̄_1 s + φ̄_0 (Eq. 3.41) as (λ, ψ, d)."""
        phi = self.slope * float(s) + self.intercept
        dim = self.dim
        return PaperParams(np.exp(phi[:dim]), phi[dim:-dim], phi[-dim:])

    def ellipsoid(self, s: float) -> Ellipsoid:
        """The interpolated (or extrapolated) region at ``s``: F_φ̄(s)(y) ≤ 0 (Eq. 3.43)."""
        return Ellipsoid.from_paper(self.params(s))

    def _forms(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centres (m, dim) and shapes (m, dim, dim) of φ̄(s) for every entry of ``s``:
        ``M = U diag(λ²) Uᵀ`` with ``U = R(ψ)ᵀ`` as in :mod:`pss_opt.opt.ellipsoid`."""
        phi = s[:, None] * self.slope + self.intercept
        dim = self.dim
        axes = _axes(phi[:, dim:-dim], dim)
        shapes = np.einsum("mik,mk,mjk->mij", axes, np.exp(2.0 * phi[:, :dim]), axes)
        return phi[:, -dim:], shapes

    def evaluate(self, y, s) -> np.ndarray:
        """F_φ̄(s)(y) of Eq. 3.39 for every row of ``y`` (n, dim) and entry of ``s`` (m,):
        an (n, m) array, negative inside."""
        centres, shapes = self._forms(np.atleast_1d(np.asarray(s, dtype=float)))
        diff = np.atleast_2d(y)[:, None, :] - centres[None]
        return np.einsum("nmi,mij,nmj->nm", diff, shapes, diff) - 1.0

    def best_parameter(self, y) -> tuple[np.ndarray, np.ndarray]:
        """s† minimising F_φ̄(s)(y) over ``s_range`` for each row of ``y``, and that minimum.

        A grid of s seeds a golden-section search in the bracket around the best grid
        point, vectorised over the rows.
        """
        y = np.atleast_2d(y)
        lo, hi = self.s_range
        if not hi > lo:
            return np.full(len(y), lo), self.evaluate(y, [lo])[:, 0]
        grid = np.linspace(lo, hi, _GRID)
        values = self.evaluate(y, grid)
        k = np.argmin(values, axis=1)
        best_s, best_f = grid[k], values[np.arange(len(y)), k]
        a, b = grid[np.maximum(k - 1, 0)], grid[np.minimum(k + 1, _GRID - 1)]

        def paired(s):
            centres, shapes = self._forms(s)
            diff = y - centres
            return np.einsum("ni,nij,nj->n", diff, shapes, diff) - 1.0

        ratio = (math.sqrt(5.0) - 1.0) / 2.0
        c, d = b - ratio * (b - a), a + ratio * (b - a)
        fc, fd = paired(c), paired(d)
        for _ in range(_REFINE):
            left = fc < fd  # the minimum is in [a, d]: d becomes the upper end
            a, b = np.where(left, a, c), np.where(left, d, b)
            probe = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
            value = paired(probe)
            c, fc, d, fd = (np.where(left, probe, d), np.where(left, value, fd),
                            np.where(left, c, probe), np.where(left, fc, value))
        s = 0.5 * (a + b)
        f = paired(s)
        better = f < best_f
        return np.where(better, s, best_s), np.where(better, f, best_f)


@dataclass(frozen=True, eq=False)
class Candidate:
    """A way to reach a target (Algorithm 2 steps 3–4 and 4'): τ† and g_τ†.

    Attributes
    ----------
    sequence : τ†, the modes to go through.
    levels, y_bar : level indices b_e and values ȳ_τ† of the transitions (Eq. 3.32).
    bins : bin indices a of the transitions (for an interpolated candidate, the last one is
        the bin of s†).
    s_bar : ndarray, shape (c − 1,), the discretised parameters s̄_τ† (bin centres).
    s : ndarray, shape (c − 1,), the boundary parameters to aim at: each bin's mean contact
        parameter, and s† for the last transition of an interpolated candidate.
    kind : which region contains the target.
    database : index into ``ReachableRegions.databases`` (RAW, FITTED), else None.
    family : index into ``ReachableRegions.families`` (FITTED, INTERPOLATED), else None.
    margin : how deep inside the target is, in [0, 1]: 1 − distance / R_r to the nearest
        stored sample (RAW), 1 − √(F_φ + 1) (ellipsoids; 1 at the centre, 0 on the surface).
    level_mismatches : transitions whose level is not the one nearest to the start
        configuration ``y0`` (0 without ``y0``; Algorithm 2 step 4).
    """

    sequence: tuple[int, ...]
    levels: tuple[int, ...]
    y_bar: tuple[np.ndarray, ...] = field(repr=False)
    bins: tuple[int, ...]
    s_bar: np.ndarray
    s: np.ndarray
    kind: RegionKind
    database: int | None
    family: int | None
    margin: float
    level_mismatches: int


@dataclass(frozen=True, eq=False)
class NearestPoint:
    """The reachable point nearest to a target (for an "unreachable target" error).

    Attributes
    ----------
    point : ndarray, the nearest point of the raw regions (Eq. 3.35); the target if inside.
    distance : its distance to the target (0 inside).
    sequence : τ of the region it belongs to.
    database : index into ``ReachableRegions.databases``.
    """

    point: np.ndarray
    distance: float
    sequence: tuple[int, ...]
    database: int


@dataclass(frozen=True, eq=False)
class ReachableRegions:
    """Learned reachable regions of every body (section 3.6), queried by the planner.

    Attributes
    ----------
    observation_dim : size of **y**.
    groups : indices into **y** of each body's group (from :class:`ModeStructure`).
    modes : the mode chains (group indices, hand first).
    radius : R_r of Eq. 3.34–3.35.
    min_samples : N_d, the database size from which an ellipsoid is fitted.
    bins : the discretisation of every boundary used (Eq. 3.32–3.33).
    databases : every D_τ(g_τ) (Eq. 3.34), sorted by τ and g_τ.
    families : the ellipsoid families (Eq. 3.40–3.43).
    skipped : transitions (i, j) that were observed but had no boundary; sequences through
        them are not stored.
    info : fit statistics (``seconds``, ``n_samples``, ``n_ellipsoids``).
    """

    observation_dim: int
    groups: tuple[tuple[int, ...], ...]
    modes: tuple[tuple[int, ...], ...]
    radius: float
    min_samples: int
    bins: tuple[BoundaryBins, ...]
    databases: tuple[Database, ...]
    families: tuple[EllipsoidFamily, ...]
    skipped: tuple[tuple[int, int], ...] = ()
    info: Mapping[str, Any] = field(default_factory=dict)

    def __repr__(self) -> str:
        return (f"ReachableRegions({len(self.sequences)} sequences, {len(self.databases)} "
                f"databases of {sum(len(d.points) for d in self.databases)} samples, "
                f"{sum(len(f.ellipsoids) for f in self.families)} ellipsoids in "
                f"{len(self.families)} families, radius={self.radius:g})")

    # -- what is there --------------------------------------------------------------------

    @property
    def sequences(self) -> tuple[tuple[int, ...], ...]:
        """𝒯, the memorised transition sequences (Eq. 3.31)."""
        return tuple(dict.fromkeys(d.sequence for d in self.databases))

    def sequences_to(self, group: int) -> tuple[tuple[int, ...], ...]:
        """The sequences τ whose last mode has ``group`` at its tip (Algorithm 2 step 3)."""
        self._check_group(group)
        return tuple(dict.fromkeys(d.sequence for d in self.databases if d.group == group))

    # -- queries --------------------------------------------------------------------------

    def find(self, group: int, target, *, method: str = "raw",
             y0=None) -> tuple[Candidate, ...]:
        """Every τ and g_τ whose region contains ``target`` (steps 3–4, or 4'), best first.

        Parameters
        ----------
        group : the body to move (a group index).
        target : array, shape (dim,), its desired configuration y_*.
        method : ``"raw"`` (balls around samples, 3.6.1, step 4) or ``"ellipsoid"``
            (fitted ellipsoids, and the interpolated family at the best s† where no fitted
            ellipsoid of the family contains the target, 3.6.2, step 4'). Sequences of
            length one have no boundary parameter and always use their raw region.
        y0 : array, shape (observation_dim,), optional
            The observation at the start. Candidates whose levels are those nearest to it
            (b_e = argmin_b ‖y_(b) − y^(ℓ_e)(0)‖) come first.

        Returns
        -------
        tuple of Candidate
            Ordered by ``level_mismatches``, then by decreasing ``margin``; empty when the
            target is outside every region (see :meth:`nearest`).
        """
        self._check_group(group)
        target = self._check_points(group, target, "target", single=True)
        method = _check_method(method)
        start = None if y0 is None else as_finite_array(y0, "y0", ndim=1,
                                                        shape=(self.observation_dim,))
        found = []
        for index, db in enumerate(self.databases):
            if db.group != group or (method == "ellipsoid" and len(db.sequence) > 1):
                continue
            dist = float(np.min(np.linalg.norm(db.points - target, axis=1)))
            if dist <= self.radius:
                found.append(self._candidate(db, RegionKind.RAW, 1.0 - dist / self.radius,
                                             start, database=index))
        if method == "ellipsoid":
            for index, fam in enumerate(self.families):
                if fam.group == group:
                    found += self._family_candidates(index, fam, target, start)
        return tuple(sorted(found, key=lambda c: (c.level_mismatches, -c.margin)))

    def contains(self, group: int, y, *, method: str = "raw") -> np.ndarray | bool:
        """Whether each row of ``y`` (shape (dim,) or (n, dim)) lies in some region of
        ``group`` (for the ellipsoid method: a fitted ellipsoid, or a family at some s)."""
        self._check_group(group)
        single = np.ndim(y) == 1
        y = self._check_points(group, y, "y", single=False)
        method = _check_method(method)
        inside = np.zeros(len(y), dtype=bool)
        for db, tree in zip(self.databases, self._trees, strict=True):
            if db.group == group and (method == "raw" or len(db.sequence) == 1):
                inside |= tree.query(y, distance_upper_bound=self.radius)[0] <= self.radius
        if method == "ellipsoid":
            for fam in self.families:
                if fam.group != group:
                    continue
                for ell in fam.ellipsoids:
                    inside |= np.asarray(ell.evaluate(y)) <= _INSIDE_TOL
                if len(fam.ellipsoids) > 1 and not inside.all():
                    rest = np.flatnonzero(~inside)
                    inside[rest] = fam.best_parameter(y[rest])[1] <= _INSIDE_TOL
        return bool(inside[0]) if single else inside

    def nearest(self, group: int, target) -> NearestPoint:
        """The point of ``group``'s raw regions (Eq. 3.35) nearest to ``target``."""
        self._check_group(group)
        target = self._check_points(group, target, "target", single=True)
        tree, owner = self._raw_index[group]
        dist, k = tree.query(target)
        points = tree.data
        db = int(owner[k])
        if dist <= self.radius:
            return NearestPoint(target, 0.0, self.databases[db].sequence, db)
        point = points[k] + (target - points[k]) * (self.radius / dist)
        return NearestPoint(point, float(dist - self.radius), self.databases[db].sequence, db)

    # -- helpers --------------------------------------------------------------------------

    @functools.cached_property
    def _trees(self) -> tuple[cKDTree, ...]:
        return tuple(cKDTree(d.points) for d in self.databases)

    @functools.cached_property
    def _raw_index(self) -> dict[int, tuple[cKDTree, np.ndarray]]:
        """Per group: a KD-tree of all its stored samples and the database of each."""
        out = {}
        for g in {d.group for d in self.databases}:
            which = [i for i, d in enumerate(self.databases) if d.group == g]
            out[g] = (cKDTree(np.concatenate([self.databases[i].points for i in which])),
                      np.concatenate([np.full(len(self.databases[i].points), i)
                                      for i in which]))
        return out

    @functools.cached_property
    def _bins_by_pair(self) -> dict[tuple[int, int], BoundaryBins]:
        return {(b.source, b.target): b for b in self.bins}

    def _check_group(self, group) -> None:
        known = sorted({d.group for d in self.databases})
        if not isinstance(group, int | np.integer) or int(group) not in known:
            raise UnknownNameError("group (no reachable region learned)", group, known)

    def _check_points(self, group: int, y, name: str, *, single: bool) -> np.ndarray:
        dim = len(self.groups[group])
        y = as_finite_array(y, name)
        if single and y.shape != (dim,):
            raise InvalidInputError(f"{name} must have shape ({dim},) for group {group} "
                                    f"(observation indices {self.groups[group]}), got {y.shape}")
        if not single and (y.ndim not in (1, 2) or y.shape[-1] != dim):
            raise InvalidInputError(f"{name} must have shape ({dim},) or (n, {dim}) for group "
                                    f"{group}, got {y.shape}")
        return y if single else np.atleast_2d(y)

    def _mismatches(self, sequence, levels, start) -> int:
        if start is None:
            return 0
        pairs = zip(sequence[:-1], sequence[1:], strict=True)
        return sum(int(b.level(start[list(b.effect_idx)])[0]) != level
                   for b, level in zip((self._bins_by_pair[p] for p in pairs), levels,
                                       strict=True))

    def _candidate(self, db: Database, kind: RegionKind, margin: float, start, *,
                   database: int | None = None, family: int | None = None) -> Candidate:
        return Candidate(db.sequence, db.levels, db.y_bar, db.bins, db.s_bar, db.s, kind,
                         database, family, float(margin),
                         self._mismatches(db.sequence, db.levels, start))

    def _family_candidates(self, index: int, fam: EllipsoidFamily, target, start):
        values = np.array([ell.evaluate(target) for ell in fam.ellipsoids])
        inside = np.flatnonzero(values <= _INSIDE_TOL)
        if inside.size:  # backed by data: the fitted bins
            return [self._candidate(self.databases[fam.databases[k]], RegionKind.FITTED,
                                    _depth(values[k]), start, database=fam.databases[k],
                                    family=index) for k in inside]
        if len(fam.ellipsoids) < 2:
            return []
        s_dagger, value = (float(v[0]) for v in fam.best_parameter(target))
        if value > _INSIDE_TOL:
            return []
        last = self._bins_by_pair[fam.sequence[-2:]]
        level = fam.levels[-1]
        a = int(last.bin(level, s_dagger))
        like = self.databases[fam.databases[0]]
        return [Candidate(fam.sequence, fam.levels, like.y_bar, (*fam.prefix_bins, a),
                          np.append(like.s_bar[:-1], last.centre(level, a)),
                          np.append(fam.prefix_s, s_dagger), RegionKind.INTERPOLATED, None,
                          index, _depth(value), self._mismatches(fam.sequence, fam.levels,
                                                                 start))]


def _axes(psi: np.ndarray, dim: int) -> np.ndarray:
    """``U = expm(S(ψ))`` for each row of ``psi`` (m, dim (dim − 1) / 2): (m, dim, dim).

    The skew matrix S holds ψ below the diagonal in the row-major order of the pairs
    (i, j), i < j, as in :mod:`pss_opt.opt.ellipsoid`; Rodrigues' formula is exact up to 3-D.
    """
    i, j = np.triu_indices(dim, k=1)
    skew = np.zeros((len(psi), dim, dim))
    skew[:, j, i] = psi
    skew[:, i, j] = -psi
    if dim > 3:
        return scipy.linalg.expm(skew)
    angle = np.sqrt(np.sum(psi ** 2, axis=1))[:, None, None]
    small = angle < 1e-8
    safe = np.where(small, 1.0, angle)
    first = np.where(small, 1.0, np.sin(safe) / safe)
    second = np.where(small, 0.5, (1.0 - np.cos(safe)) / safe ** 2)
    return np.eye(dim) + first * skew + second * (skew @ skew)


def _nearest_level(levels: np.ndarray, y_l) -> np.ndarray:
    y_l = np.atleast_2d(np.asarray(y_l, dtype=float))
    return np.argmin(np.linalg.norm(y_l[:, None, :] - levels[None], axis=-1), axis=1)


def _depth(value: float) -> float:
    return float(1.0 - math.sqrt(max(value + 1.0, 0.0)))


def _check_method(method: str) -> str:
    if method not in _METHODS:
        raise InvalidInputError(f"method must be one of {_METHODS}, got {method!r}")
    return method


# ---------------------------------------------------------------------------------------
# Fitting
# ---------------------------------------------------------------------------------------

class _Contact(NamedTuple):
    """One observed transition as an entry of g_τ."""

    t: int
    level: int   # b (Eq. 3.32)
    bin: int     # a (Eq. 3.33)
    s: float


def fit_reachable(log: ExplorationLog, modes: ModeStructure, boundaries: Sequence[Any], *,
                  radius: float = 0.05, n_s: int = 8, min_samples: int = 5,
                  regularize: float | None = 0.1, curve_distance: float | None = 0.1,
                  ellipsoid_solver: str = "clarabel") -> ReachableRegions:
    """Learn the reachable regions of every body from an exploration log (section 3.6).

    Parameters
    ----------
    log : ExplorationLog
        The observations ``y`` (T, L_o) and episode ``starts`` (T,).
    modes : ModeStructure
        Groups, modes, per-sample labels and transitions found in ``log``.
    boundaries : sequence of mode boundaries
        One per transition i → j to be used (the protocol in the module docstring).
        Sequences through a transition without a boundary, or whose boundary has no
        levels, are not stored (``skipped``).
    radius : float
        R_r of Eq. 3.34–3.35, in the units of **y**: the thinning distance of the databases
        and the radius of the raw regions.
    n_s : int
        Bins of the boundary parameter per level, n(i, j) of Eq. 3.33.
    min_samples : int
        N_d: a bin's database gets an ellipsoid when it holds at least this many samples.
    regularize : float or None
        Relative thickness given to ellipsoids of databases spanning fewer dimensions than
        their body (see :func:`~pss_opt.opt.min_volume_ellipsoid`); None raises instead.
    curve_distance : float or None
        In the units of **y**: a contact farther than this from the nearest level's
        z_ij(s) takes the level whose curve passes nearest it (module notes); None:
        always the nearest level (Eq. 3.32 alone).
    ellipsoid_solver : str
        Solver of the minimum-volume ellipsoids (``available_solvers("ellipsoid")``).

    Returns
    -------
    ReachableRegions
    """
    start = time.perf_counter()
    Y = as_finite_array(log.y, "log.y", ndim=2, min_rows=1)
    starts = np.asarray(log.starts, dtype=bool)
    if starts.shape != (len(Y),) or np.shape(modes.mode_of) != (len(Y),):
        raise InvalidInputError(f"log.starts and modes.mode_of must have one entry per sample "
                                f"({len(Y)}), got {starts.shape} and {np.shape(modes.mode_of)}")
    if not (isinstance(radius, int | float | np.floating) and math.isfinite(radius)
            and radius > 0):
        raise InvalidInputError(f"radius must be a positive number, got {radius!r}")
    if regularize is not None and not (isinstance(regularize, int | float | np.floating)
                                       and 0 < regularize <= 1):
        raise InvalidInputError(f"regularize must be None or in (0, 1], got {regularize!r}")
    if curve_distance is not None and not (
            isinstance(curve_distance, int | float | np.floating)
            and not isinstance(curve_distance, bool) and curve_distance > 0):
        raise InvalidInputError(f"curve_distance must be None or a positive number (units "
                                f"of y), got {curve_distance!r}")
    if not (isinstance(n_s, int | np.integer) and n_s >= 1):
        raise InvalidInputError(f"n_s must be a positive integer, got {n_s!r}")
    if not (isinstance(min_samples, int | np.integer) and min_samples >= 2):
        raise InvalidInputError(f"min_samples must be an integer >= 2 (an ellipsoid needs "
                                f"two distinct points at least), got {min_samples!r}")
    get_backend("ellipsoid", ellipsoid_solver)  # an unknown solver fails before any work

    by_pair = _index_boundaries(boundaries, modes, Y.shape[1])
    bins, contacts, relevelled = _discretise(Y, modes, by_pair, int(n_s), curve_distance)
    segments, skipped = _sequences(modes, starts, contacts)
    databases = _databases(Y, modes, segments, bins, float(radius))
    families = _families(databases, bins, int(min_samples), regularize, ellipsoid_solver)
    info = {"seconds": time.perf_counter() - start,
            "n_samples": int(sum(len(d.points) for d in databases)),
            "n_observed": int(sum(d.n_observed for d in databases)),
            "n_ellipsoids": int(sum(len(f.ellipsoids) for f in families)),
            "relevelled": relevelled}
    return ReachableRegions(int(Y.shape[1]), tuple(tuple(g) for g in modes.groups),
                            tuple(tuple(m) for m in modes.modes), float(radius),
                            int(min_samples), tuple(bins[p] for p in sorted(bins)),
                            tuple(databases), tuple(families), skipped, info)


def _index_boundaries(boundaries, modes: ModeStructure, n_obs: int) -> dict:
    by_pair, seen = {}, set()
    for bd in boundaries:
        try:
            pair = (int(bd.source), int(bd.target))
            cause, effect = tuple(map(int, bd.cause_idx)), tuple(map(int, bd.effect_idx))
            levels = as_finite_array(bd.levels, "boundary.levels", ndim=2)
        except AttributeError as exc:
            raise InvalidInputError(f"a boundary must have source, target, cause_idx, "
                                    f"effect_idx, levels and parameter(y_k, y_l) ({exc})") from None
        if pair in seen:
            raise InvalidInputError(f"two boundaries for the transition {pair[0]} -> {pair[1]}")
        seen.add(pair)
        if not all(0 <= m < len(modes.modes) for m in pair):
            raise InvalidInputError(f"boundary {pair[0]} -> {pair[1]} names a mode that does "
                                    f"not exist ({len(modes.modes)} modes)")
        if not all(0 <= a < n_obs for a in cause + effect):
            raise InvalidInputError(f"boundary {pair[0]} -> {pair[1]}: cause_idx/effect_idx "
                                    f"must index y (size {n_obs})")
        if levels.shape[1] != len(effect):
            raise InvalidInputError(f"boundary {pair[0]} -> {pair[1]}: levels must have shape "
                                    f"(n_levels, {len(effect)}), got {levels.shape}")
        if len(levels):  # without levels nothing can be discretised: as if absent
            by_pair[pair] = (bd, cause, effect, levels)
    return by_pair


def _discretise(Y, modes: ModeStructure, by_pair, n_s: int, curve_distance: float | None):
    """BoundaryBins per boundary, the level, bin and s of every transition across one, and
    how many took a level other than the nearest (module notes)."""
    t_all = np.array([tr.t for tr in modes.transitions], dtype=int)
    pair_all = [(tr.source, tr.target) for tr in modes.transitions]
    bins, contacts, relevelled = {}, {}, 0
    for pair, (bd, cause, effect, levels) in by_pair.items():
        t = t_all[np.array([p == pair for p in pair_all], dtype=bool)]
        y_k = 0.5 * (Y[t - 1][:, list(cause)] + Y[t][:, list(cause)])
        y_l = Y[t - 1][:, list(effect)]
        # One call per contact: the protocol promises single rows (contacts are few).
        s = np.array([float(bd.parameter(a, b)) for a, b in zip(y_k, y_l, strict=True)])
        if not np.all(np.isfinite(s)):
            raise InvalidInputError(f"boundary {pair[0]} -> {pair[1]}: parameter() returned "
                                    f"a non-finite s")
        level = _nearest_level(levels, y_l)
        if curve_distance is not None and hasattr(bd, "point") and len(levels) > 1:
            for n in range(len(t)):
                nearest = _gap(bd, y_k[n], y_l[n], int(level[n]))
                if nearest[0] > curve_distance:
                    gaps = [nearest if b == level[n] else _gap(bd, y_k[n], y_l[n], b)
                            for b in range(len(levels))]
                    best = int(np.argmin([g for g, _ in gaps]))
                    if best != level[n]:
                        level[n], s[n], relevelled = best, gaps[best][1], relevelled + 1
        s_range = np.full((len(levels), 2), np.nan)
        s_range_of = getattr(bd, "s_range", None)
        for b in np.unique(level):
            if s_range_of is not None:
                s_range[b] = np.asarray(s_range_of(levels[b]), dtype=float).reshape(2)
            else:
                s_range[b] = s[level == b].min(), s[level == b].max()
        grid = BoundaryBins(*pair, effect, frozen(levels, float), frozen(s_range, float), n_s)
        bins[pair] = grid
        contacts.update({int(tt): _Contact(int(tt), int(bb), int(aa), float(ss))
                         for tt, bb, aa, ss in zip(t, level, grid.bin(level, s), s,
                                                   strict=True)})
    return bins, contacts, relevelled


def _gap(bd, y_k: np.ndarray, y_l: np.ndarray, level: int) -> tuple[float, float]:
    """(distance, s): the contact y^(k) at y^(ℓ) against the curve of ``level``."""
    s = float(bd.parameter(y_k, y_l, level=level))
    return float(np.linalg.norm(np.asarray(bd.point(s, y_l, level=level), float) - y_k)), s


def _sequences(modes: ModeStructure, starts: np.ndarray, contacts):
    """Follow τ and g_τ through every episode (Eq. 3.31).

    Returns the segments ``(t_from, t_to, τ, g, begun)`` during which the samples of τ's
    last mode belong to D_τ(g_τ) (``begun``: τ with this g_τ starts at ``t_from``, rather
    than being returned to after a contact broke), and the transitions that had no
    boundary. Loops over episodes and transitions, not samples.
    """
    sets = [frozenset(modes.indicator_set(m)) for m in range(len(modes.modes))]
    root = [len(chain) == 1 for chain in modes.modes]
    episode = np.cumsum(starts)
    labelled = np.flatnonzero(np.asarray(modes.mode_of) >= 0)
    _, first = np.unique(episode[labelled], return_index=True)
    events = [(int(t), -1, int(modes.mode_of[t])) for t in labelled[first]]
    events += [(tr.t, tr.source, tr.target) for tr in modes.transitions]
    events.sort()  # an episode's first labelled sample is never a transition

    segments, skipped = [], set()
    tau, g = None, []
    for n, (t, source, target) in enumerate(events):
        begun = True
        if source == -1:                          # an episode's first mode
            tau, g = [target], []
        elif tau is not None and sets[target] > sets[tau[-1]]:   # the chain grew (3.31)
            tau, g = tau + [target], g + [contacts.get(t)]
            if g[-1] is None:
                skipped.add((source, target))
        elif tau is not None and target in tau:   # a contact broke: back to a prefix
            k = tau.index(target)
            tau, g, begun = tau[:k + 1], g[:k], False
        elif root[target]:
            tau, g = [target], []
        else:
            tau = None
        if tau is not None and None not in g:
            end = events[n + 1][0] if n + 1 < len(events) else len(starts)
            segments.append((t, end, tuple(tau), tuple(g), begun))
    return segments, tuple(sorted(skipped))


def _databases(Y, modes: ModeStructure, segments, bins, radius: float) -> list[Database]:
    """D_τ(g_τ) for every τ and discretised g_τ, thinned in time order (Eq. 3.34)."""
    samples, begins = defaultdict(list), defaultdict(list)
    for t_from, t_to, tau, g, begun in segments:
        key = (tau, tuple(c.level for c in g), tuple(c.bin for c in g))
        span = np.arange(t_from, t_to)
        samples[key].append(span[modes.mode_of[t_from:t_to] == tau[-1]])
        if begun:
            begins[key].append([c.s for c in g])
    out = []
    for key in sorted(samples, key=lambda k: (len(k[0]), k)):
        tau, levels, bin_idx = key
        group = modes.modes[tau[-1]][-1]
        idx = np.concatenate(samples[key])
        points = Y[idx][:, list(modes.groups[group])]
        points = points[_thin(points, radius)]
        pairs = list(zip(tau[:-1], tau[1:], strict=True))
        s_bar = [float(bins[p].centre(b, a)) for p, b, a in zip(pairs, levels, bin_idx,
                                                              strict=True)]
        y_bar = tuple(frozen(bins[p].levels[b], float) for p, b in zip(pairs, levels, strict=True))
        s_mean = np.mean(begins[key], axis=0) if pairs else np.zeros(0)
        out.append(Database(tau, group, levels, bin_idx, y_bar, frozen(s_bar, float),
                            frozen(s_mean, float), frozen(points, float), int(idx.size),
                            len(begins[key])))
    return out


def _thin(points: np.ndarray, radius: float) -> np.ndarray:
    """Indices kept by Eq. 3.34 in order: a point is stored iff no stored point is within R_r.

    The neighbour pairs come from a KD-tree; the loop runs once per stored point.
    """
    n = len(points)
    pairs = cKDTree(points).query_pairs(radius, output_type="ndarray")  # i < j, d <= R_r
    order = np.argsort(pairs[:, 0], kind="stable")
    later, first = pairs[order, 1], np.searchsorted(pairs[order, 0], np.arange(n + 1))
    alive = np.ones(n, dtype=bool)
    kept = []
    i = 0
    while i < n:
        kept.append(i)
        alive[later[first[i]:first[i + 1]]] = False
        rest = alive[i + 1:]
        i = i + 1 + int(np.argmax(rest)) if rest.any() else n
    return np.array(kept, dtype=int)


# Used when the chosen solver fails: the first-order method always returns an answer.
FALLBACK_SOLVER = "todd-yildirim"


def _ellipsoid(points: np.ndarray, solver: str, regularize) -> Ellipsoid:
    """Eq. 3.40 with ``solver``; if it fails, warn and solve with the fallback solver, so
    that one ill-conditioned database does not stop the whole fit."""
    try:
        return min_volume_ellipsoid(points, solver=solver, regularize=regularize)
    except SolverError as exc:
        if solver == FALLBACK_SOLVER:
            raise
        warnings.warn(f"{exc}; solved again with {FALLBACK_SOLVER!r}", RuntimeWarning,
                      stacklevel=3)
        return min_volume_ellipsoid(points, solver=FALLBACK_SOLVER, regularize=regularize)


def _families(databases, bins, min_samples: int, regularize, solver) -> list[EllipsoidFamily]:
    """Ellipsoids per bin (Eq. 3.40) and their linear fit over s (Eq. 3.41–3.42)."""
    members = defaultdict(list)
    for index, db in enumerate(databases):
        if len(db.sequence) > 1 and len(db.points) >= min_samples:
            members[(db.sequence, db.levels, db.bins[:-1])].append(index)
    out = []
    for (tau, levels, prefix), which in members.items():
        which = sorted(which, key=lambda i: databases[i].s[-1])
        ellipsoids, rows, reference = [], [], None
        for i in which:
            ell = _ellipsoid(databases[i].points, solver, regularize)
            reference = ell.to_paper(reference=reference)
            ellipsoids.append(ell)
            rows.append(np.concatenate([np.log(reference.lambdas), reference.psi,
                                        reference.d]))
        phi = np.array(rows)
        s = np.array([databases[i].s[-1] for i in which])
        if np.ptp(s) > 0:  # Eq. 3.42: [φ̄_1 φ̄_0]ᵀ = S⁺ A_φ
            slope, intercept = np.linalg.lstsq(np.column_stack([s, np.ones_like(s)]), phi,
                                               rcond=None)[0]
        else:
            slope, intercept = np.zeros(phi.shape[1]), phi.mean(axis=0)
        last = bins[tau[-2:]]
        lo, hi = last.s_range[levels[-1]]
        weights = np.array([databases[i].n_contacts for i in which], dtype=float)
        prefix_s = (np.array([databases[i].s[:-1] for i in which]).T @ weights / weights.sum()
                    if len(tau) > 2 else np.zeros(0))
        out.append(EllipsoidFamily(tau, databases[which[0]].group, levels, prefix,
                                   frozen(prefix_s, float), tuple(which), frozen(s, float),
                                   tuple(ellipsoids), frozen(phi, float), frozen(slope, float),
                                   frozen(intercept, float),
                                   frozen([min(lo, s.min()), max(hi, s.max())], float)))
    return out


