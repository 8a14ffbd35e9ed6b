"""Minimum-volume enclosing ellipsoid of a point set (paper section 3.6.2, Eq. 3.39–3.40).

The reachable region of an object is approximated by the smallest ellipsoid that contains
every observed sample (Eq. 3.40). Written as a convex program in the affine form
``‖A y + b‖ ≤ 1`` (``A`` symmetric positive definite), it reads

    maximise  log det A   subject to  ‖A y_m + b‖ ≤ 1,  m = 1..n,

whose volume ``V_d / det A`` is the paper's J(φ) of Eq. 3.40 (4.2 in 2-D).

Conventions
-----------
An :class:`Ellipsoid` is ``{y : (y − c)ᵀ M (y − c) ≤ 1}`` with centre ``c`` and symmetric
positive definite ``shape`` ``M``. The paper writes the same set with φ = (λ, ψ, d) of
Eq. 3.39: ``M = R(ψ)ᵀ diag(λ²) R(ψ)`` and ``c = d``, so ``1/λ_i`` are the semi-axis lengths.
``R(ψ)`` maps world to body coordinates; its rows are the ellipsoid's axes. We take
``R(ψ) = expm(S(ψ))ᵀ`` with ``S`` the skew matrix holding ψ below the diagonal in row-major
order of the pairs ``(i, j), i < j`` (``S[j, i] = ψ_k = −S[i, j]``). In 2-D this is
``R(ψ) = [[cos ψ, sin ψ], [−sin ψ, cos ψ]]``: the first axis points at angle ψ
(counter-clockwise from the first coordinate axis).

Solvers (``solver=``), default first: ``clarabel`` (the conic program above built by hand),
``cvxpy`` (CVXPY's ``log_det`` → Clarabel), ``todd-yildirim`` (Khachiyan's algorithm with
Kumar–Yildirim start and Todd–Yildirim away steps) and ``nelder-mead`` (the paper's fit).
"""

from __future__ import annotations

import functools
import inspect
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg

from ..errors import InvalidInputError
from ._base import (
    CVXPY_STATUS,
    SolveInfo,
    Status,
    as_finite_array,
    check_status,
    get_backend,
    register,
)

__all__ = ["Ellipsoid", "PaperParams", "AffineForm", "min_volume_ellipsoid"]

# Relative singular value below which the centred points count as lying in a lower-
# dimensional affine subspace: float64 data carry ~1e-16 relative error, and centring at an
# offset of 1e6 times the spread leaves ~1e-10, so 1e-8 separates noise from a thin cloud.
_RANK_RTOL = 1e-8


# ---------------------------------------------------------------------------------------
# Rotations R(ψ) of Eq. 3.39
# ---------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _pairs(dim: int) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i, j), i < j, in row-major order: the order of ψ."""
    return np.triu_indices(dim, k=1)


def _axes(psi: np.ndarray, dim: int) -> np.ndarray:
    """The rotation ``U = R(ψ)ᵀ = expm(S(ψ))`` whose columns are the ellipsoid's axes."""
    i, j = _pairs(dim)
    skew = np.zeros((dim, dim))
    skew[j, i] = psi
    skew[i, j] = -psi
    if dim > 3:
        return scipy.linalg.expm(skew)
    # Rodrigues' formula, exact for skew matrices up to 3 x 3 and much cheaper than expm
    # (Nelder–Mead evaluates it thousands of times).
    angle = math.sqrt(float(np.dot(psi, psi)))
    if angle < 1e-8:
        return np.eye(dim) + skew + 0.5 * skew @ skew
    return (np.eye(dim) + (math.sin(angle) / angle) * skew
            + ((1.0 - math.cos(angle)) / angle ** 2) * (skew @ skew))


def _angles(axes: np.ndarray) -> np.ndarray | None:
    """ψ with ``expm(S(ψ)) = axes`` (principal logarithm), or None if it is not real."""
    dim = axes.shape[0]
    if dim == 2:
        return np.array([math.atan2(axes[1, 0], axes[0, 0])])
    log = scipy.linalg.logm(axes)
    # A rotation by exactly π has no real principal logarithm; the caller re-signs axes.
    if np.abs(np.imag(log)).max(initial=0.0) > 1e-9:
        return None
    log = np.real(log)
    if np.abs(_axes(log[_pairs(dim)[::-1]], dim) - axes).max() > 1e-9:
        return None
    i, j = _pairs(dim)
    return 0.5 * (log[j, i] - log[i, j])


def _sign_canonical(axes: np.ndarray) -> np.ndarray:
    """Flip axes so column j < d−1 has ``U[j, j] > 0`` (ties: first nonzero entry > 0) and
    the last column makes ``det U = +1``. In 2-D this puts ψ in (−π/2, π/2]."""
    axes = axes.copy()
    dim = axes.shape[0]
    for j in range(dim - 1):
        col = axes[:, j]
        key = col[j] if abs(col[j]) > 1e-12 else col[np.flatnonzero(np.abs(col) > 1e-12)[0]]
        if key < 0:
            axes[:, j] = -col
    if np.linalg.det(axes) < 0:
        axes[:, -1] = -axes[:, -1]
    return axes


def _even_sign_flips(dim: int):
    """Diagonal sign patterns with det +1, identity first."""
    for mask in range(2 ** dim):
        signs = np.where([(mask >> k) & 1 for k in range(dim)], -1.0, 1.0)
        if np.prod(signs) > 0:
            yield signs


def _volume(shape: np.ndarray) -> float:
    dim = shape.shape[0]
    log_unit_ball = 0.5 * dim * math.log(math.pi) - math.lgamma(0.5 * dim + 1)
    return math.exp(log_unit_ball - 0.5 * np.linalg.slogdet(shape)[1])


# ---------------------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class PaperParams:
    """The paper's ellipsoid parameters φ = (λ, ψ, d) of Eq. 3.39 (Eq. 4.1 in 2-D).

    Attributes
    ----------
    lambdas : ndarray, shape (dim,)
        λ_1..λ_dim > 0, inverse semi-axis lengths.
    psi : ndarray, shape (dim (dim − 1) / 2,)
        ψ, rotation parameters of R(ψ) (see the module docstring); in 2-D one angle.
    d : ndarray, shape (dim,)
        The centre **d**.
    """

    lambdas: np.ndarray
    psi: np.ndarray
    d: np.ndarray

    def __post_init__(self):
        lambdas = as_finite_array(self.lambdas, "lambdas", ndim=1)
        dim = lambdas.size
        if dim == 0 or np.any(lambdas <= 0):
            raise InvalidInputError(f"lambdas must be a non-empty vector of positive numbers, "
                                    f"got {lambdas}")
        psi = as_finite_array(self.psi, "psi", ndim=1, shape=(dim * (dim - 1) // 2,))
        center = as_finite_array(self.d, "d", ndim=1, shape=(dim,))
        for name, value in (("lambdas", lambdas), ("psi", psi), ("d", center)):
            value = value.copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        return self.lambdas.size

    def as_vector(self) -> np.ndarray:
        """φ = [λ_1..λ_dim, ψ, dᵀ] as one vector (the row of A_φ in Eq. 3.42)."""
        return np.concatenate([self.lambdas, self.psi, self.d])

    @classmethod
    def from_vector(cls, phi) -> PaperParams:
        """Split φ = [λ, ψ, d]; the dimension follows from its length dim (dim + 3) / 2."""
        phi = as_finite_array(phi, "phi", ndim=1)
        dim = int(round((math.sqrt(9 + 8 * phi.size) - 3) / 2))
        if dim < 1 or dim * (dim + 3) // 2 != phi.size:
            raise InvalidInputError(f"phi must have dim (dim + 3) / 2 entries (2, 5, 9, ... for "
                                    f"dim = 1, 2, 3), got {phi.size}")
        n_psi = dim * (dim - 1) // 2
        return cls(phi[:dim], phi[dim:dim + n_psi], phi[dim + n_psi:])


class AffineForm(NamedTuple):
    """The ellipsoid as ``{y : ‖A y + b‖ ≤ 1}``."""

    A: np.ndarray
    b: np.ndarray


@dataclass(frozen=True, eq=False)
class Ellipsoid:
    """The ellipsoid ``{y : (y − c)ᵀ M (y − c) ≤ 1}``.

    Attributes
    ----------
    center : ndarray, shape (dim,)
        The centre ``c`` (the paper's **d**).
    shape : ndarray, shape (dim, dim)
        Symmetric positive definite ``M = R(ψ)ᵀ diag(λ²) R(ψ)`` (Eq. 3.39).
    info : SolveInfo or None
        How the fit went (``objective`` is the volume); None if built from parameters.
    """

    center: np.ndarray
    shape: np.ndarray
    info: SolveInfo | None = None

    def __post_init__(self):
        center = as_finite_array(self.center, "center", ndim=1)
        dim = center.size
        shape = as_finite_array(self.shape, "shape", ndim=2, shape=(dim, dim))
        if dim == 0 or not np.allclose(shape, shape.T, rtol=1e-10,
                                       atol=1e-12 * np.abs(shape).max(initial=0.0)):
            raise InvalidInputError(f"shape must be a symmetric ({dim}, {dim}) matrix")
        shape = 0.5 * (shape + shape.T)
        try:
            np.linalg.cholesky(shape)
        except np.linalg.LinAlgError:
            raise InvalidInputError("shape must be positive definite (the ellipsoid needs a "
                                    "positive extent along every axis)") from None
        for name, value in (("center", center), ("shape", shape)):
            value = value.copy()
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        return self.center.size

    @property
    def volume(self) -> float:
        """``V_dim / sqrt(det M)`` with ``V_dim`` the unit ball's volume (J of Eq. 3.40)."""
        return _volume(self.shape)

    def evaluate(self, y) -> np.ndarray | float:
        """F_φ(y) = (y − c)ᵀ M (y − c) − 1 of Eq. 3.39 over the last axis of ``y``:
        negative inside, zero on the boundary."""
        y = as_finite_array(y, "y")
        if y.ndim == 0 or y.shape[-1] != self.dim:
            raise InvalidInputError(f"y must have shape (..., {self.dim}), got {y.shape}")
        diff = y - self.center
        value = np.einsum("...i,ij,...j->...", diff, self.shape, diff) - 1.0
        return float(value) if value.ndim == 0 else value

    def contains(self, y, *, tol: float = 1e-9) -> np.ndarray | bool:
        """Whether each row of ``y`` (shape (dim,) or (..., dim)) satisfies F_φ(y) ≤ tol."""
        inside = np.asarray(self.evaluate(y)) <= tol
        return bool(inside) if inside.ndim == 0 else inside

    # -- the paper's parameters φ = (λ, ψ, d), Eq. 3.39 ------------------------------------

    def to_paper(self, *, reference: PaperParams | None = None) -> PaperParams:
        """φ = (λ, ψ, d) of Eq. 3.39.

        The same ellipsoid has several φ (axes can be reordered and flipped). Without
        ``reference`` the canonical one is returned: λ ascending (the first axis is the
        longest), each axis signed as in the module docstring, ψ the principal logarithm; in
        2-D ψ ∈ (−π/2, π/2]. With ``reference`` (e.g. the fit at the neighbouring boundary
        parameter s), the axes are matched to the reference's and, in 2-D, ψ is unwrapped
        to within π/4 of it, so that φ varies continuously for the linear fit of Eq. 3.41–3.42.
        """
        eigvals, axes = np.linalg.eigh(self.shape)
        lambdas = np.sqrt(eigvals)
        if reference is None:
            axes = _sign_canonical(axes)
        else:
            if reference.dim != self.dim:
                raise InvalidInputError(f"reference has dimension {reference.dim}, the "
                                        f"ellipsoid {self.dim}")
            from scipy.optimize import linear_sum_assignment

            ref_axes = _axes(reference.psi, self.dim)
            align = ref_axes.T @ axes  # align[i, j] = cos of angle between ref axis i, axis j
            _, order = linear_sum_assignment(-np.abs(align))
            axes, lambdas = axes[:, order], lambdas[order]
            cosines = np.einsum("ij,ij->j", ref_axes, axes)
            axes = axes * np.where(cosines < 0, -1.0, 1.0)
            if np.linalg.det(axes) < 0:
                weakest = np.argmin(np.abs(cosines))
                axes[:, weakest] = -axes[:, weakest]
        for signs in _even_sign_flips(self.dim):
            psi = _angles(axes * signs)
            if psi is not None:
                break
        if reference is not None and self.dim == 2:
            psi = psi + 2 * np.pi * np.round((reference.psi - psi) / (2 * np.pi))
        return PaperParams(lambdas, psi, self.center)

    @classmethod
    def from_paper(cls, params: PaperParams | np.ndarray) -> Ellipsoid:
        """The ellipsoid of φ = (λ, ψ, d) (a :class:`PaperParams` or the vector φ)."""
        if not isinstance(params, PaperParams):
            params = PaperParams.from_vector(params)
        axes = _axes(params.psi, params.dim)
        return cls(params.d, (axes * params.lambdas ** 2) @ axes.T)

    # -- the affine form ‖A y + b‖ ≤ 1 ------------------------------------------------------

    def to_affine(self) -> AffineForm:
        """``(A, b)`` with ``A = M^{1/2}`` symmetric positive definite and ``b = −A c``."""
        eigvals, axes = np.linalg.eigh(self.shape)
        root = (axes * np.sqrt(eigvals)) @ axes.T
        return AffineForm(root, -root @ self.center)

    @classmethod
    def from_affine(cls, A, b) -> Ellipsoid:
        """The ellipsoid ``‖A y + b‖ ≤ 1`` for any nonsingular square ``A``:
        ``M = AᵀA``, ``c = −A⁻¹ b``."""
        A = as_finite_array(A, "A", ndim=2)
        b = as_finite_array(b, "b", ndim=1, shape=(A.shape[0],))
        if A.shape[0] != A.shape[1] or np.linalg.matrix_rank(A) < A.shape[0]:
            raise InvalidInputError(f"A must be a nonsingular square matrix, got shape "
                                    f"{A.shape}")
        return cls(-np.linalg.solve(A, b), A.T @ A)


# ---------------------------------------------------------------------------------------
# The problem
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Fit:
    """A backend's answer in the normalised coordinates it was given."""

    center: np.ndarray
    shape: np.ndarray
    info: SolveInfo


def min_volume_ellipsoid(points, *, solver: str = "clarabel", hull: bool = True,
                         regularize: float | None = None, allow_inaccurate: bool = False,
                         **options: Any) -> Ellipsoid:
    """The minimum-volume ellipsoid containing every row of ``points`` (Eq. 3.40).

    Parameters
    ----------
    points : array_like, shape (n, dim)
        The samples y_m (any dim ≥ 1; for 1-D data pass shape (n, 1)).
    solver : str
        One of ``available_solvers("ellipsoid")``: ``"clarabel"`` (default), ``"cvxpy"``,
        ``"todd-yildirim"``, ``"nelder-mead"``.
    hull : bool
        Solve over the convex-hull vertices only (the same ellipsoid, fewer constraints).
    regularize : float, optional
        Points that span fewer than dim dimensions (collinear, fewer than dim + 1 distinct
        points) have no enclosing ellipsoid of minimum volume and raise
        :class:`InvalidInputError` by default. With ``regularize=eps`` the ellipsoid is fitted
        in the points' affine hull and given semi-axes ``eps`` times its largest one along the
        missing directions.
    allow_inaccurate : bool
        Accept an almost-optimal solve (with a warning) instead of raising.
    **options
        Solver options: ``settings`` (dict of Clarabel settings) for ``clarabel`` and
        ``solver_options`` (dict passed to ``Problem.solve``) for ``cvxpy``, both with
        ``polish`` (default True: Newton steps on the dual sharpen the interior-point
        shape from ~1e-5 to ~1e-12 relative accuracy); ``tol`` and
        ``max_iter`` for ``todd-yildirim``; ``xatol``, ``fatol``, ``max_iter``, ``restarts``
        for ``nelder-mead``.

    Returns
    -------
    Ellipsoid
        Contains every point: each solver's answer is finally scaled about its centre so
        that the farthest point lies on the boundary (a change at the solver's tolerance for
        the exact solvers, the containment mechanism of Nelder–Mead). ``info.objective`` is
        the volume and ``info.seconds`` the time of the whole call.

    Notes
    -----
    The MVEE is affine equivariant, so every solver works on centred, whitened points
    (unit covariance) and the result is mapped back: data at 1e-6 or 1e6 scale, or thin
    clouds, are as well conditioned as a unit disc.
    """
    start = time.perf_counter()
    backend = get_backend("ellipsoid", solver)
    _check_options(backend.func, solver, options)
    y = as_finite_array(points, "points", ndim=2, min_rows=1)
    n, dim = y.shape
    if dim == 0:
        raise InvalidInputError("points must have at least one column (shape (n, dim))")
    if regularize is not None and not 0 < regularize <= 1:
        raise InvalidInputError(f"regularize must be in (0, 1], got {regularize}")

    # Normalise: z = (y − μ) T has unit covariance in the rank directions of the data.
    mean = y.mean(axis=0)
    _, sing, basis = np.linalg.svd(y - mean, full_matrices=False)
    rank = int(np.sum(sing > _RANK_RTOL * sing[0])) if sing[0] > 0 else 0
    if rank == 0:
        raise InvalidInputError("all points coincide; an enclosing ellipsoid needs points "
                                "that span at least one direction")
    if rank < dim and regularize is None:
        raise InvalidInputError(
            f"the points span only {rank} of {dim} dimensions (collinear, coplanar or fewer "
            f"than {dim + 1} distinct points), so no ellipsoid of minimum volume exists; pass "
            f"regularize=eps to inflate the thin directions, or drop the redundant coordinates")
    scale = sing[:rank] / math.sqrt(n)
    transform = basis[:rank].T / scale  # T, (dim, rank)
    z = (y - mean) @ transform
    if hull:
        z = z[_hull_vertices(z)]

    fit = backend.func(z, **options)
    check_status(fit.info, allow_inaccurate=allow_inaccurate,
                 detail=f"minimum-volume ellipsoid of {n} points in {dim}-D")

    # Map back: z − c_z = Tᵀ (y − c), so M = T M_z Tᵀ.
    center = mean + (fit.center * scale) @ basis[:rank]
    shape = transform @ fit.shape @ transform.T
    if rank < dim:
        longest = 1.0 / math.sqrt(np.linalg.eigvalsh(shape)[dim - rank])
        thin = scipy.linalg.null_space(basis[:rank])  # basis may have fewer than dim rows
        shape = shape + thin @ thin.T / (regularize * longest) ** 2
    diff = y - center
    shape = shape / np.max(np.einsum("ni,ij,nj->n", diff, shape, diff))
    info = replace(fit.info, objective=_volume(shape), seconds=time.perf_counter() - start)
    return Ellipsoid(center, shape, info)


def _check_options(func, solver: str, options: Mapping[str, Any]) -> None:
    accepted = [p.name for p in inspect.signature(func).parameters.values()
                if p.kind is inspect.Parameter.KEYWORD_ONLY]
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise InvalidInputError(f"ellipsoid solver {solver!r} has no option "
                                f"{', '.join(map(repr, unknown))}; its options are "
                                f"{', '.join(map(repr, accepted)) or '(none)'}")


def _hull_vertices(z: np.ndarray) -> np.ndarray:
    """Indices of the convex-hull vertices: the MVEE of a set is that of its hull."""
    if z.shape[1] == 1:
        return np.unique([np.argmin(z[:, 0]), np.argmax(z[:, 0])])
    from scipy.spatial import ConvexHull, QhullError

    try:
        return ConvexHull(z).vertices
    except QhullError:  # whitened data are full-dimensional; never expected, never wrong
        return np.arange(z.shape[0])


# ---------------------------------------------------------------------------------------
# Backends. Each takes normalised points z (m, dim) and returns a _Fit.
# ---------------------------------------------------------------------------------------

@functools.lru_cache(maxsize=8)
def _conic_structure(dim: int):
    """Variable layout and the point-independent rows of the conic program.

    x = [A (upper triangle), b, Z (lower triangle), t]. log det A ≥ Σ t_i through
    [[A, Z], [Zᵀ, diag Z]] ⪰ 0 with Z lower triangular and t_i ≤ log Z_ii (exponential
    cones (t_i, 1, Z_ii)), the standard construction (Ben-Tal & Nemirovski).
    """
    n_tri = dim * (dim + 1) // 2
    sym = np.empty((dim, dim), dtype=int)
    iu = np.triu_indices(dim)
    sym[iu] = np.arange(n_tri)
    sym[iu[::-1]] = np.arange(n_tri)
    b_idx = n_tri + np.arange(dim)
    low = np.full((dim, dim), -1)
    il = np.tril_indices(dim)
    low[il] = n_tri + dim + np.arange(n_tri)
    t_idx = 2 * n_tri + dim + np.arange(dim)
    n_var = 2 * n_tri + 2 * dim

    rows, cols, vals, rhs = [], [], [], []
    # PSD cone on X = [[A, Z], [Zᵀ, diag Z]]: upper triangle, column-major, off-diagonals ×√2.
    row = 0
    for jj in range(2 * dim):
        for ii in range(jj + 1):
            weight = 1.0 if ii == jj else math.sqrt(2.0)
            if jj < dim:
                var = sym[ii, jj]
            elif ii < dim:
                var = low[ii, jj - dim]
            else:
                var = low[ii - dim, ii - dim] if ii == jj else -1
            if var >= 0:
                rows.append(row)
                cols.append(var)
                vals.append(-weight)
            row += 1
    rhs += [0.0] * row
    # Exponential cones (t_i, 1, Z_ii): t_i ≤ log Z_ii.
    for i in range(dim):
        rows += [row, row + 2]
        cols += [t_idx[i], low[i, i]]
        vals += [-1.0, -1.0]
        rhs += [0.0, 1.0, 0.0]
        row += 3
    fixed = (np.array(rows), np.array(cols), np.array(vals), np.array(rhs))
    return sym, b_idx, t_idx, n_var, fixed


@register("ellipsoid", "clarabel", requires=("clarabel",),
          description="max log det A s.t. ‖A y + b‖ ≤ 1 as a conic program (PSD, exponential "
                      "and second-order cones) handed to Clarabel directly")
def _solve_clarabel(z: np.ndarray, *, settings: Mapping[str, Any] | None = None,
                    polish: bool = True) -> _Fit:
    import clarabel
    import scipy.sparse as sp

    from ._clarabel import make_settings, solve_conic

    m, dim = z.shape
    sym, b_idx, t_idx, n_var, (f_rows, f_cols, f_vals, f_rhs) = _conic_structure(dim)

    # Second-order cones (1, A z_m + b), one per point; row 1 + i holds Σ_j A_ij z_mj + b_i.
    block = dim + 1
    point, i, j = np.meshgrid(np.arange(m), np.arange(dim), np.arange(dim), indexing="ij")
    soc_rows = np.concatenate([(point * block + 1 + i).ravel(),
                               (np.arange(m)[:, None] * block + 1 + np.arange(dim)).ravel()])
    soc_cols = np.concatenate([sym[i, j].ravel(), np.tile(b_idx, m)])
    soc_vals = np.concatenate([-z[point, j].ravel(), -np.ones(m * dim)])
    soc_rhs = np.zeros(m * block)
    soc_rhs[::block] = 1.0

    n_soc = m * block
    A = sp.csc_matrix((np.concatenate([soc_vals, f_vals]),
                       (np.concatenate([soc_rows, f_rows + n_soc]),
                        np.concatenate([soc_cols, f_cols]))),
                      shape=(n_soc + f_rhs.size, n_var))
    q = np.zeros(n_var)
    q[t_idx] = -1.0  # maximise Σ t_i
    cones = ([clarabel.SecondOrderConeT(block)] * m + [clarabel.PSDTriangleConeT(2 * dim)]
             + [clarabel.ExponentialConeT()] * dim)
    sol = solve_conic(sp.csc_matrix((n_var, n_var)), q, A, np.concatenate([soc_rhs, f_rhs]),
                      cones, solver_name="clarabel",
                      settings=make_settings(**(settings or {})))
    fit = _affine_fit(sol.x[sym], sol.x[b_idx], sol.info)
    return _polish(z, fit) if polish else fit


def _affine_fit(root: np.ndarray, offset: np.ndarray, info: SolveInfo) -> _Fit:
    """(c, M) from the affine form ‖A z + b‖ ≤ 1; an identity stand-in if A is unusable
    (the status then says why and the caller raises)."""
    root = 0.5 * (root + root.T)
    if info.status in (Status.OPTIMAL, Status.ALMOST_OPTIMAL) and np.all(np.isfinite(root)):
        try:
            np.linalg.cholesky(root)
            return _Fit(-np.linalg.solve(root, offset), root @ root, info)
        except np.linalg.LinAlgError:
            info = replace(info, status=Status.NUMERICAL_ERROR,
                           raw_status=f"{info.raw_status} (A not positive definite)")
    dim = root.shape[0]
    return _Fit(np.zeros(dim), np.eye(dim), info)




@register("ellipsoid", "cvxpy", requires=("cvxpy", "clarabel"),
          description="CVXPY log_det with second-order cones, solved by Clarabel")
def _solve_cvxpy(z: np.ndarray, *, solver_options: Mapping[str, Any] | None = None,
                 polish: bool = True) -> _Fit:
    import cvxpy as cp

    m, dim = z.shape
    root = cp.Variable((dim, dim), PSD=True)
    offset = cp.Variable(dim)
    problem = cp.Problem(cp.Maximize(cp.log_det(root)),
                         [cp.SOC(np.ones(m), root @ z.T + offset[:, None], axis=0)])
    start = time.perf_counter()
    try:
        problem.solve(solver=cp.CLARABEL, **(solver_options or {}))
        raw = problem.status
    except cp.error.SolverError as exc:
        raw = f"solver_error: {exc}"
    seconds = time.perf_counter() - start
    stats = problem.solver_stats
    iterations = (stats.num_iters or 0) if stats is not None else 0
    value = problem.value if problem.value is not None else math.nan
    info = SolveInfo("cvxpy", CVXPY_STATUS.get(raw, Status.ERROR), str(raw),
                     float(value), int(iterations), seconds)
    if root.value is None or offset.value is None:
        return _Fit(np.zeros(dim), np.eye(dim), replace(info, status=Status.ERROR)
                    if info.status is Status.OPTIMAL else info)
    fit = _affine_fit(root.value, offset.value, info)
    return _polish(z, fit) if polish else fit


def _polish(z: np.ndarray, fit: _Fit, *, max_iter: int = 20) -> _Fit:
    """Newton on the dual over the points an interior-point answer puts on its boundary.

    The volume is flat at the optimum, so an interior-point solve stopping at a duality gap
    of 1e-8 fixes M only to ~1e-5. The dual, max log det Σ u_i q_i q_iᵀ over the simplex
    (q_i = (z_i, 1)), is smooth: started from the weights that explain the solver's answer,
    a few equality-constrained Newton steps on its support reach machine precision. The
    polished ellipsoid is kept only if it satisfies the optimality conditions (ω_i ≤ n for
    every point, = n on the support); otherwise the solver's answer is returned unchanged.
    """
    from scipy.optimize import nnls

    if fit.info.status is not Status.OPTIMAL:
        return fit
    m, dim = z.shape
    n = dim + 1
    diff = z - fit.center
    level = np.einsum("ni,ij,nj->n", diff, fit.shape, diff)
    support = np.flatnonzero(level > 1.0 - 1e-3 * level.max())
    lifted = np.hstack([z, np.ones((m, 1))])

    # Weights u ≥ 0 with Σ u q qᵀ = [[M⁻¹/d + c cᵀ, c], [cᵀ, 1]] (the upper triangle).
    target = np.empty((n, n))
    target[:dim, :dim] = np.linalg.inv(fit.shape) / dim + np.outer(fit.center, fit.center)
    target[:dim, dim] = target[dim, :dim] = fit.center
    target[dim, dim] = 1.0
    iu = np.triu_indices(n)
    outer = np.einsum("ki,kj->kij", lifted[support], lifted[support])[:, iu[0], iu[1]]
    weights, _ = nnls(outer.T, target[iu])
    keep = weights > 1e-9
    support, weights = support[keep], weights[keep] / weights[keep].sum()

    for _ in range(max_iter):
        q = lifted[support]
        gram = q @ np.linalg.inv((q.T * weights) @ q) @ q.T
        grad = np.diag(gram)  # ω_i, = n on the support at the optimum
        if np.abs(grad - n).max() < 1e-12 * n:
            break
        # Maximise the quadratic model on Σ Δ = 0: [[H, 1], [1ᵀ, 0]] [Δ; ν] = [ω; 0].
        k = support.size
        kkt = np.block([[gram ** 2, np.ones((k, 1))], [np.ones((1, k)), np.zeros((1, 1))]])
        step = np.linalg.lstsq(kkt, np.concatenate([grad, [0.0]]), rcond=None)[0][:k]
        shrinking = step < 0
        ratios = weights[shrinking] / -step[shrinking]
        alpha = min(1.0, ratios.min(initial=np.inf))
        weights = weights + alpha * step
        alive = weights > 1e-14 if alpha < 1.0 else weights > 0
        support, weights = support[alive], weights[alive] / weights[alive].sum()

    inverse = np.linalg.inv((lifted[support].T * weights) @ lifted[support])
    omega = np.einsum("ij,jk,ik->i", lifted, inverse, lifted)
    if omega.max() > n * (1 + 1e-9) or np.abs(omega[support] - n).max() > 1e-9 * n:
        return fit  # support misidentified: keep the interior-point answer
    center = z[support].T @ weights
    scatter = (z[support].T * weights) @ z[support] - np.outer(center, center)
    return _Fit(center, np.linalg.inv(scatter) / dim,
                replace(fit.info, raw_status=f"{fit.info.raw_status} (polished)"))


def _kumar_yildirim(z: np.ndarray) -> np.ndarray:
    """Kumar–Yildirim start: the extreme points along dim mutually orthogonal directions."""
    m, dim = z.shape
    chosen = []
    basis = np.zeros((0, dim))
    for _ in range(dim):
        residual = np.eye(dim) - basis.T @ basis
        direction = residual[:, np.argmax(np.linalg.norm(residual, axis=0))]
        proj = z @ direction
        hi, lo = int(np.argmax(proj)), int(np.argmin(proj))
        chosen += [hi, lo]
        span = z[hi] - z[lo]
        span = span - basis.T @ (basis @ span)
        basis = np.vstack([basis, span / np.linalg.norm(span)])
    weights = np.zeros(m)
    np.add.at(weights, chosen, 1.0)
    return weights / weights.sum()


@register("ellipsoid", "todd-yildirim",
          description="Khachiyan's algorithm with Kumar–Yildirim start and Todd–Yildirim "
                      "away steps on the dual weights")
def _solve_todd_yildirim(z: np.ndarray, *, tol: float = 1e-8,
                         max_iter: int = 100_000) -> _Fit:
    """Frank–Wolfe on the dual: max log det Σ u_i q_i q_iᵀ over the simplex, q_i = (z_i, 1).

    Stops when ε = max(ω_max / n − 1, 1 − ω_min,support / n) ≤ ``tol`` (ω_i = q_iᵀ X⁻¹ q_i,
    n = dim + 1); the ellipsoid scaled by 1 + ``tol`` then contains every point and its
    volume is within a factor (1 + tol)^{n/2} of the optimum (Todd & Yildirim 2007).
    """
    start = time.perf_counter()
    m, dim = z.shape
    n = dim + 1
    lifted = np.hstack([z, np.ones((m, 1))])
    weights = _kumar_yildirim(z)

    def refresh(weights):
        inverse = np.linalg.inv((lifted.T * weights) @ lifted)
        return inverse, np.einsum("ij,jk,ik->i", lifted, inverse, lifted)

    inverse, omega = refresh(weights)
    status, iterations = Status.MAX_ITERATIONS, max_iter
    for it in range(max_iter):
        up = int(np.argmax(omega))
        support = np.flatnonzero(weights > 0)
        away = int(support[np.argmin(omega[support])])
        eps_up, eps_away = omega[up] / n - 1.0, 1.0 - omega[away] / n
        if max(eps_up, eps_away) <= tol:
            inverse, omega = refresh(weights)  # confirm without accumulated update error
            if max(omega.max() / n - 1.0, 1.0 - omega[support].min() / n) <= tol:
                status, iterations = Status.OPTIMAL, it
                break
            continue
        if eps_up >= eps_away:  # toward step: move weight onto the farthest point
            idx = up
            step = (omega[up] - n) / (n * (omega[up] - 1.0))
            weights *= 1.0 - step
            weights[up] += step
        else:  # away step: move weight off the nearest support point (drop it if needed)
            idx = away
            keep = weights[away] / (1.0 - weights[away])
            step = -min((n - omega[away]) / (n * (omega[away] - 1.0)), keep)
            weights *= 1.0 - step
            weights[away] = 0.0 if -step == keep else weights[away] + step
        # Sherman–Morrison for X ← (1 − step) X + step q qᵀ.
        h = inverse @ lifted[idx]
        g = lifted @ h
        denom = (1.0 - step) + step * omega[idx]
        omega = (omega - step * g ** 2 / denom) / (1.0 - step)
        inverse = (inverse - step * np.outer(h, h) / denom) / (1.0 - step)

    center = z.T @ weights
    scatter = (z.T * weights) @ z - np.outer(center, center)
    shape = np.linalg.inv(scatter) / dim
    info = SolveInfo("todd-yildirim", status, "converged" if status is Status.OPTIMAL
                     else "max_iter reached", math.nan, iterations,
                     time.perf_counter() - start)
    return _Fit(center, shape, info)


@register("ellipsoid", "nelder-mead", requires=("scipy",),
          description="the paper's fit: Nelder–Mead over φ = (λ, ψ, d) of Eq. 3.39 "
                      "minimising the volume J (Eq. 3.40, 4.2)")
def _solve_nelder_mead(z: np.ndarray, *, xatol: float = 1e-8, fatol: float = 1e-12,
                       max_iter: int | None = None, restarts: int = 2) -> _Fit:
    """Nelder–Mead over x = (log λ_2/λ_1 .. log λ_dim/λ_1, ψ, d).

    The containment constraint of Eq. 3.40 is met by rescaling rather than a penalty: for
    any shape and centre, dividing M by ρ = max_m F_φ(z_m) + 1 gives the smallest such
    ellipsoid that contains every point, with volume ∝ ρ^{dim/2} / Πλ. Nelder–Mead minimises
    the log of that, so every iterate (and the answer) contains all points, and the overall
    scale λ_1 drops out. Restarts from the best point with a fresh simplex help on this
    non-smooth objective; the answer is still only a local optimum.
    """
    from scipy.optimize import minimize

    start = time.perf_counter()
    m, dim = z.shape
    n_psi = dim * (dim - 1) // 2

    def unpack(x):
        log_lambdas = np.concatenate([[0.0], x[:dim - 1]])
        axes = _axes(x[dim - 1:dim - 1 + n_psi], dim)
        center = x[dim - 1 + n_psi:]
        return log_lambdas, (axes * np.exp(2 * log_lambdas)) @ axes.T, center

    def log_volume(x):
        log_lambdas, shape, center = unpack(x)
        diff = z - center
        worst = np.max(np.einsum("ni,ij,nj->n", diff, shape, diff))
        return 0.5 * dim * math.log(worst) - log_lambdas.sum()

    x = np.zeros(2 * dim - 1 + n_psi)  # whitened data: start from the unit ball at 0
    max_iter = max_iter or 1000 * x.size
    iterations, success = 0, False
    for _ in range(1 + restarts):
        simplex = np.vstack([x, x + 0.25 * np.eye(x.size)])
        res = minimize(log_volume, x, method="Nelder-Mead",
                       options={"xatol": xatol, "fatol": fatol, "maxiter": max_iter,
                                "initial_simplex": simplex, "adaptive": dim > 2})
        x, iterations, success = res.x, iterations + res.nit, res.success
    _, shape, center = unpack(x)
    diff = z - center
    shape = shape / np.max(np.einsum("ni,ij,nj->n", diff, shape, diff))
    status = Status.OPTIMAL if success else Status.MAX_ITERATIONS
    info = SolveInfo("nelder-mead", status, str(res.message), float(res.fun), iterations,
                     time.perf_counter() - start)
    return _Fit(center, shape, info)
