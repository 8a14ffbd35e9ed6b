"""Motion maps G_{k,ℓ} between two groups of observation variables (paper 3.4).

A :class:`MotionMap` is fitted to paired samples (y_a^(k), y_a^(ℓ)), a = 1..n_g
(Eq. 3.13), observed while O^k drives O^ℓ in contact: joint angles θ and the hand (the
arm's own kinematics), or the hand and an object it pushes. Given the current y^(k)(t),
y^(ℓ)(t) and a desired displacement Δy^(ℓ) it returns the displacement Δy^(k) that
realises it (:meth:`MotionMap.displacement`).

``method="paper"`` is Eq. 3.14–3.17. The ℓ-kernel ω_a (σ2) selects the samples whose
y^(ℓ) is at the target; when they are plenty (s_ω ≫ ξ) g(s_ω, ·) → the k-kernel (σ1), so
w_a is a product of both kernels and, among redundant samples that realise the target,
those nearest the current y^(k) win: the smallest displacement of footnote 8. For a
locally linear map y^(ℓ) ≈ J y^(k) over uniformly spread samples the product of the two
Gaussians gives exactly the damped least-squares step Δy^(k) = Jᵀ(JJᵀ + λ²I)⁻¹Δy^(ℓ)
with λ = σ2/σ1, i.e. the minimum-norm step, shrunk along directions of gain ≲ λ.
When few samples are near the target (s_ω ≪ ξ) g → 1 and only ω counts.

``method="local-linear"`` fits y^(ℓ) ≈ c + J (y^(k) - y^(k)(t)) by least squares weighted
with both kernels around the current state and takes the damped pseudo-inverse step
Δy^(k) = Jᵀ(JJᵀ + λ²I)⁻¹(y^(ℓ)(t) + Δy^(ℓ) - c), λ = ``damping`` · ‖J‖₂: minimum norm
(footnote 8) without the shrinkage. It assumes y^(ℓ) is locally a function of y^(k),
as for kinematics; for pushing, where the contact point depends on history, the fit has
no well-defined slope and ``"paper"`` is the method to use.

Kernels are evaluated on the samples within a truncation radius found with a KD-tree
(exact to a relative 4e-6 of the largest kernel value), in blocks of queries.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ..errors import InvalidInputError
from ..opt._base import as_finite_array

__all__ = ["MotionMap", "contact_frame"]

_METHODS = ("paper", "local-linear")
_CUTOFF = 5.0  # kernels are truncated below exp(-5²/2) ≈ 4e-6 of their peak
_BLOCK = 128  # queries per block: bounds the memory of the (query, sample) pairs
_WIDEN = (2.0, 4.0, 8.0)  # a local fit that does not spread (min_spread) is refitted this wider


def _positive(name: str, value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not (np.isfinite(number) and number > 0):
        raise InvalidInputError(f"{name} must be a positive number, got {value!r}")
    return number


def _bandwidth(Y: np.ndarray) -> float:
    """Scott's rule: mean spread times n^(-1/(d+4))."""
    n, d = Y.shape
    spread = float(np.mean(np.std(Y, axis=0)))
    return spread * n ** (-1.0 / (d + 4))


class MotionMap:
    """Learned displacement map Δy^(ℓ) → Δy^(k) between two groups (Eq. 3.13–3.17).

    Parameters
    ----------
    sigma1 : float, optional
        σ1 of Eq. 3.15, the kernel width in the cause space y^(k); also the width of the
        local fits of :meth:`predict` and :meth:`jacobian`. Default: Scott's bandwidth of
        the y^(k) samples (mean spread · n^(-1/(d+4))).
    sigma2 : float, optional
        σ2 of Eq. 3.16, the kernel width in the effect space y^(ℓ). Default: a quarter
        of Scott's bandwidth of the y^(ℓ) samples, so that the damping λ = σ2/σ1 implied
        by the paper's product of kernels stays below the typical gain of the map (on
        the 2-link arm: median step gain 0.9, 99 % of directions within cos ≥ 0.95).
        Kernels are isotropic, as in the paper: give groups with mixed units (position
        and angle) explicit widths or rescaled columns.
    zeta, xi : float
        ζ (slope) and ξ (midpoint, in effective samples) of g(s, β), Eq. 3.17.
    method : {"paper", "local-linear"}
        The inverse step of :meth:`displacement` (see the module docstring).
    damping : float
        Relative damping of the local-linear pseudo-inverse, λ = damping · ‖J‖₂.
    min_spread : float, optional
        Local fits (:meth:`predict`, :meth:`jacobian`, local-linear steps) whose weighted
        samples spread less than this × σ1 in some direction of y^(k) are refitted with
        kernels 2, 4 or 8 times wider. Default None: σ1 everywhere.

    Attributes
    ----------
    Yk_, Yl_ : ndarray, shapes (n_g, n_k) and (n_g, n_ℓ)
        The paired samples of Eq. 3.13.
    sigma1_, sigma2_ : float
        The kernel widths in use.
    """

    def __init__(self, *, sigma1: float | None = None, sigma2: float | None = None,
                 zeta: float = 1.0, xi: float = 5.0, method: str = "paper",
                 damping: float = 1e-2, min_spread: float | None = None):
        self.sigma1 = sigma1
        self.sigma2 = sigma2
        self.zeta = zeta
        self.xi = xi
        self.method = method
        self.damping = damping
        self.min_spread = min_spread

    # -- fitting ---------------------------------------------------------------------

    def fit(self, Yk, Yl) -> MotionMap:
        """Store the paired samples y_a^(k), y_a^(ℓ) (rows) and the kernel widths."""
        if self.method not in _METHODS:
            raise InvalidInputError(f"method must be one of {_METHODS}, got {self.method!r}")
        for name in ("zeta", "xi", "damping"):
            _positive(name, getattr(self, name))
        if self.min_spread is not None:
            _positive("min_spread", self.min_spread)
        Yk = as_finite_array(Yk, "Yk", ndim=2, min_rows=2)
        Yl = as_finite_array(Yl, "Yl", ndim=2, shape=(Yk.shape[0], None))
        if Yk.shape[0] <= Yk.shape[1]:
            raise InvalidInputError(f"a motion map needs more samples than cause variables "
                                    f"({Yk.shape[1]}), got {Yk.shape[0]}")
        self.Yk_, self.Yl_ = Yk, Yl
        self.sigma1_ = self._width("sigma1", Yk, 1.0)
        self.sigma2_ = self._width("sigma2", Yl, 0.25)
        uk, ul = Yk / self.sigma1_, Yl / self.sigma2_
        self._tree_k, self._tree_l = cKDTree(uk), cKDTree(ul)
        self._tree_kl = cKDTree(np.hstack([uk, ul]))
        return self

    def _width(self, name: str, Y: np.ndarray, factor: float) -> float:
        value = getattr(self, name)
        if value is None:
            value = factor * _bandwidth(Y)
            if not value > 0:
                raise InvalidInputError(f"the samples do not spread; set {name} explicitly")
        return _positive(name, value)

    # -- queries ---------------------------------------------------------------------

    def displacement(self, yk_now, yl_now, dyl) -> np.ndarray:
        """Δy^(k) that realises the desired Δy^(ℓ) from the current state (Eq. 3.14).

        Parameters
        ----------
        yk_now : array, shape (m, n_k) or (n_k,)
            Current y^(k)(t).
        yl_now : array, shape (m, n_ℓ) or (n_ℓ,)
            Current y^(ℓ)(t).
        dyl : array, broadcastable to (m, n_ℓ)
            Desired displacement Δy^(ℓ).

        Returns
        -------
        ndarray, shape (m, n_k), or (n_k,) when all inputs are single vectors.
        """
        self._check_fitted()
        single = all(np.ndim(a) <= 1 for a in (yk_now, yl_now, dyl))
        yk = self._queries(yk_now, "yk_now", self.Yk_.shape[1])
        yl = self._queries(yl_now, "yl_now", self.Yl_.shape[1])
        if yk.shape[0] != yl.shape[0]:
            raise InvalidInputError(f"yk_now and yl_now must have the same number of rows, "
                                    f"got {yk.shape[0]} and {yl.shape[0]}")
        dyl = as_finite_array(dyl, "dyl")
        try:
            target = yl + dyl
        except ValueError:
            raise InvalidInputError(f"dyl of shape {dyl.shape} does not broadcast to yl_now's "
                                    f"shape {yl.shape}") from None
        if target.shape != yl.shape:
            raise InvalidInputError(f"dyl must broadcast to {yl.shape}, got {dyl.shape}")
        if self.method == "paper":
            out = _blocks(self._paper_step, yk, target)
        else:
            c, J = _blocks(self._local_fit, yk, yl)
            out = _damped_solve(J, target - c, self.damping)
        return out[0] if single else out

    def predict(self, yk) -> np.ndarray:
        """Forward map y^(ℓ)(y^(k)) by locally weighted linear regression (σ1)."""
        self._check_fitted()
        q = self._queries(yk, "yk", self.Yk_.shape[1])
        c, _ = _blocks(self._local_fit, q, None)
        return c[0] if np.ndim(yk) <= 1 else c

    def jacobian(self, yk) -> np.ndarray:
        """Local Jacobian ∂y^(ℓ)/∂y^(k), shape (m, n_ℓ, n_k) (or (n_ℓ, n_k) for one query)."""
        self._check_fitted()
        q = self._queries(yk, "yk", self.Yk_.shape[1])
        _, J = _blocks(self._local_fit, q, None)
        return J[0] if np.ndim(yk) <= 1 else J

    # -- kernels ---------------------------------------------------------------------

    def _paper_step(self, yk: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Eq. 3.14–3.17 over the samples whose y^(ℓ) is near each target."""
        qi, si, d2l, indptr = _neighbours(self._tree_l, target / self.sigma2_)
        log_omega = -0.5 * d2l
        s_omega = np.bincount(qi, np.exp(log_omega), minlength=len(yk))  # s_ω, Eq. 3.16
        log_k1 = -0.5 * np.sum(((yk[qi] - self.Yk_[si]) / self.sigma1_) ** 2, axis=1)
        # log g(s_ω, K1), Eq. 3.17: K1 + (1 - K1)(1 - sigmoid(ζ(s_ω - ξ))), in the log
        # domain so that neither far targets nor s_ω ≫ ξ underflow.
        log_rest = -np.logaddexp(0.0, self.zeta * (s_omega - self.xi))[qi]
        with np.errstate(divide="ignore"):
            log_g = np.logaddexp(log_k1, np.log(-np.expm1(log_k1)) + log_rest)
        log_w = log_omega + log_g  # Eq. 3.15
        w = np.exp(log_w - np.maximum.reduceat(log_w, indptr[:-1])[qi])
        W = sparse.csr_array((w, si, indptr), shape=(len(yk), len(self.Yk_)))
        return (W @ self.Yk_) / W.sum(axis=1)[:, None] - yk  # Eq. 3.14

    def _local_fit(self, yk: np.ndarray, yl: np.ndarray | None):
        """Weighted least squares y^(ℓ) ≈ c + J(y^(k) - yk) around each query.

        Weights: the k-kernel (σ1), times the ℓ-kernel (σ2) around ``yl`` when given
        (relations that are not functions of y^(k), e.g. pushing, need the joint state).
        With ``min_spread``, a neighbourhood that does not spread in every direction of
        y^(k) (the smallest standard deviation of its weighted samples below
        ``min_spread`` σ1: one babbling path through a joint space of three dimensions)
        leaves J unknown across it, so such a query is fitted again with its kernels
        ``_WIDEN`` times wider (up to 8 times), until it spreads.
        """
        c, J, spread = self._fit_at(yk, yl, 1.0)
        if self.min_spread is None:
            return c, J
        for factor in _WIDEN:
            thin = np.flatnonzero(spread < self.min_spread ** 2)
            if len(thin) == 0:
                break
            c[thin], J[thin], spread[thin] = self._fit_at(
                yk[thin], None if yl is None else yl[thin], factor)
        return c, J

    def _fit_at(self, yk: np.ndarray, yl: np.ndarray | None, factor: float):
        """(c, J, the smallest variance of the weighted neighbourhood in units of σ1²)
        of :meth:`_local_fit` with kernels ``factor`` times wider."""
        if yl is None:
            qi, si, d2, indptr = _neighbours(self._tree_k, yk / self.sigma1_, factor)
        else:
            qi, si, d2, indptr = _neighbours(
                self._tree_kl, np.hstack([yk / self.sigma1_, yl / self.sigma2_]), factor)
        w = np.exp(-0.5 * (d2 - np.minimum.reduceat(d2, indptr[:-1])[qi]))
        m, n_k = yk.shape
        n_pairs = len(qi)
        X = np.ones((n_pairs, n_k + 1))
        X[:, 1:] = (self.Yk_[si] - yk[qi]) / self.sigma1_
        # Per-query sums of per-pair terms: a sparse (queries × pairs) weight matrix.
        S = sparse.csr_array((w, np.arange(n_pairs), indptr), shape=(m, n_pairs))
        G = (S @ (X[:, :, None] * X[:, None, :]).reshape(n_pairs, -1)).reshape(m, n_k + 1, -1)
        total = S.sum(axis=1)
        mean = G[:, 0, 1:] / total[:, None]
        spread = np.linalg.eigvalsh(G[:, 1:, 1:] / total[:, None, None]
                                    - mean[:, :, None] * mean[:, None, :])[:, 0]
        # A tiny ridge on the slopes keeps degenerate neighbourhoods (a line of samples,
        # a single sample far away) solvable without changing well-posed fits.
        G[:, 1:, 1:] += 1e-8 * total[:, None, None] * np.eye(n_k)
        B = S @ (X[:, :, None] * self.Yl_[si][:, None, :]).reshape(n_pairs, -1)
        beta = np.linalg.solve(G, B.reshape(m, n_k + 1, -1))
        return beta[:, 0, :], np.swapaxes(beta[:, 1:, :], 1, 2) / self.sigma1_, spread

    # -- validation ------------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "Yk_"):
            raise InvalidInputError("this MotionMap is not fitted yet; call fit(Yk, Yl) first")

    @staticmethod
    def _queries(x, name: str, dim: int) -> np.ndarray:
        x = as_finite_array(x, name)
        if x.ndim == 1:
            x = x[None]
        if x.ndim != 2 or x.shape[1] != dim:
            raise InvalidInputError(f"{name} must have shape (m, {dim}) or ({dim},), "
                                    f"got {x.shape}")
        return x


def _damped_solve(J: np.ndarray, rhs: np.ndarray, damping: float) -> np.ndarray:
    """Δ = Jᵀ(JJᵀ + λ²I)⁻¹ rhs per row, λ = damping · ‖J‖₂ (minimum-norm step)."""
    lam2 = (damping * np.linalg.norm(J, ord=2, axis=(1, 2))) ** 2
    JJt = J @ np.swapaxes(J, 1, 2) + lam2[:, None, None] * np.eye(J.shape[1])
    # Guard the all-zero Jacobian (no motion in the data): the step is then zero.
    JJt[lam2 == 0] += np.eye(J.shape[1])
    return np.einsum("mji,mj->mi", J, np.linalg.solve(JJt, rhs[..., None])[..., 0])


def _neighbours(tree: cKDTree, points: np.ndarray, factor: float = 1.0):
    """Pairs (query, sample) within the kernel truncation radius, grouped by query.

    Returns query index, sample index and squared scaled distance of every pair (in
    units of the kernel width, ``factor`` times the tree's scale), and the CSR ``indptr``
    of the grouping. The radius is ``nearest + _CUTOFF`` widths: a sample outside it has
    a kernel at most exp(-_CUTOFF²/2) times that of the nearest sample, so the
    truncation is exact to that tolerance even for queries far from the data.
    """
    nearest, _ = tree.query(points, k=1)
    lists = tree.query_ball_point(points, nearest + _CUTOFF * factor)
    counts = np.fromiter(map(len, lists), dtype=np.int64, count=len(lists))
    si = np.concatenate(lists).astype(np.int64)
    qi = np.repeat(np.arange(len(points)), counts)
    d2 = np.sum((tree.data[si] - points[qi]) ** 2, axis=1) / factor ** 2
    return qi, si, d2, np.concatenate([[0], np.cumsum(counts)])


def _blocks(func, a: np.ndarray, b: np.ndarray | None):
    """``func`` over blocks of query rows, results concatenated (tuples element-wise)."""
    parts = [func(a[i:i + _BLOCK], None if b is None else b[i:i + _BLOCK])
             for i in range(0, len(a), _BLOCK)]
    if isinstance(parts[0], tuple):
        return tuple(np.concatenate(p) for p in zip(*parts, strict=True))
    return np.concatenate(parts)


def contact_frame(log, modes, mode: int) -> np.ndarray | None:
    """Q, the orthogonal polar factor of the least-squares gain A of Δtip ≈ A Δhand over
    the logged steps in ``mode`` (None with too few steps).

    A pushed body moves along the contact normal, so A is the frame change from the
    hand's coordinates to the tip's times a symmetric positive gain (the mean of the
    normals' outer products); its polar factor is that frame change alone, whatever the
    mix of contact directions seen.
    """
    chain = modes.modes[mode]
    hand, tip = list(modes.groups[chain[0]]), list(modes.groups[chain[-1]])
    steps = np.flatnonzero((modes.mode_of == mode) & ~np.asarray(log.starts))
    steps = steps[steps > 0]
    if len(steps) <= 2 * len(tip) + 2:
        return None
    return polar_gain(log.y, steps, hand, tip)


def polar_gain(Y: np.ndarray, steps: np.ndarray, driver, driven) -> np.ndarray:
    """The orthogonal polar factor of the least-squares gain A of Δy[driven] ≈ A Δy[driver]
    over the steps ending at ``steps`` (shape (dim driven, dim driver))."""
    d_driver = Y[steps][:, driver] - Y[steps - 1][:, driver]
    d_driven = Y[steps][:, driven] - Y[steps - 1][:, driven]
    gain = np.linalg.lstsq(d_driver, d_driven, rcond=None)[0].T
    u, _, vt = np.linalg.svd(gain, full_matrices=False)
    return u @ vt
