"""Where and how fast the learned kinematics G_{θ,hand} (paper 3.4) approach Pinocchio's.

:func:`pss_opt.validate.kinematics` gives one-number summaries; this module gives the
pictures behind them:

- :func:`error_map`: the forward error ‖G(θ) − FK(θ)‖ and the Jacobian error
  ‖Ĵ(θ) − J(θ)‖_F / ‖J(θ)‖_F over a grid of joint angles θ (masked to within one control
  step of an explored θ) or over a grid of hand positions (from configurations drawn around
  the explored ones);
- :func:`learning_curve`: the same errors for the map fitted on growing prefixes of the
  exploration log, with :func:`pss_opt.learn.explore.kinematics_map` (the learner's own fit),
  on one fixed set of test configurations spread over everything the full log explored.

Like :mod:`pss_opt.validate`, this module meets the world's ground truth; the learner never
does. Ĵ is the slope of the learned local-linear fit (``MotionMap.jacobian``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from .errors import InvalidInputError, UnknownNameError
from .learn.explore import kinematics_map
from .learn.log import ExplorationLog
from .validate import hand_columns

__all__ = ["ErrorMap", "LearningCurve", "error_map", "learning_curve"]

_SPACES = ("theta", "hand")
_QUANTITIES = ("forward", "jacobian")


@dataclass(frozen=True, eq=False)
class ErrorMap:
    """Learned-kinematics errors on a 2-D grid; NaN where nothing was explored.

    Attributes
    ----------
    space : ``"theta"`` (axes θ_1, θ_2 in rad) or ``"hand"`` (hand x, y in m).
    x, y : ndarray (n_x,), (n_y,)
        Grid cell centres along the two axes.
    forward : ndarray (n_y, n_x)
        ‖G(θ) − FK(θ)‖ in metres (in ``"hand"`` space: the mean over the configurations
        whose hand falls in the cell).
    jacobian : ndarray (n_y, n_x)
        ‖Ĵ(θ) − J(θ)‖_F / ‖J(θ)‖_F, likewise.
    samples : ndarray (m, 2)
        The explored points of the map's space (θ of the log, or FK of them), for overlays.
    """

    space: str
    x: np.ndarray
    y: np.ndarray
    forward: np.ndarray = field(repr=False)
    jacobian: np.ndarray = field(repr=False)
    samples: np.ndarray = field(repr=False)

    @property
    def explored(self) -> np.ndarray:
        """Cells with a value (inside the explored region)."""
        return np.isfinite(self.forward)

    def plot(self, ax=None, *, quantity: str = "forward", samples: bool = True,
             vmax: float | None = None):
        """Draw ``quantity`` (``"forward"`` in mm or ``"jacobian"`` in %) with a colour bar."""
        import matplotlib.pyplot as plt

        if quantity not in _QUANTITIES:
            raise UnknownNameError("quantity", quantity, _QUANTITIES)
        if ax is None:
            _, ax = plt.subplots(figsize=(5, 4))
        scale, unit = (1e3, "mm") if quantity == "forward" else (100.0, "%")
        values = scale * getattr(self, quantity)
        if vmax is None:
            vmax = float(np.nanquantile(values, 0.98)) if np.isfinite(values).any() else 1.0
        mesh = ax.pcolormesh(self.x, self.y, values, shading="nearest", cmap="magma_r",
                             vmin=0.0, vmax=vmax)
        if samples:
            ax.plot(self.samples[:, 0], self.samples[:, 1], ".", color="tab:cyan", ms=0.6,
                    alpha=0.5)
        label = ("forward error ‖G(θ) − FK(θ)‖" if quantity == "forward"
                 else "Jacobian error ‖Ĵ − J‖_F / ‖J‖_F")
        ax.figure.colorbar(mesh, ax=ax, label=f"{label} [{unit}]")
        if self.space == "theta":
            ax.set_xlabel("θ₁ [rad]")
            ax.set_ylabel("θ₂ [rad]")
        else:
            ax.set_xlabel("hand x [m]")
            ax.set_ylabel("hand y [m]")
            ax.set_aspect("equal")
        return ax


@dataclass(frozen=True, eq=False)
class LearningCurve:
    """Errors of G_{θ,hand} fitted on the first ``samples`` rows of the log.

    Attributes
    ----------
    steps : ndarray of int
        Exploration steps (actions) in each prefix.
    samples : ndarray of int
        Rows of the log in each prefix.
    forward_rms, forward_max : ndarray
        ‖G(θ) − FK(θ)‖ over the test configurations, metres.
    jacobian_rms : ndarray
        RMS of ‖Ĵ − J‖_F / ‖J‖_F.
    coverage : ndarray
        Fraction of the test configurations within one control step (‖Δθ‖ ≤ max step)
        of a θ in the prefix: how much of the final explored region the prefix has seen.
    n : int
        Number of test configurations.
    """

    steps: np.ndarray
    samples: np.ndarray
    forward_rms: np.ndarray
    forward_max: np.ndarray
    jacobian_rms: np.ndarray
    coverage: np.ndarray
    n: int

    def plot(self, ax=None):
        """Forward RMS / max (mm) and Jacobian RMS (%) against exploration steps, log–log."""
        import matplotlib.pyplot as plt

        if ax is None:
            _, ax = plt.subplots(figsize=(5, 3.5))
        ax.loglog(self.steps, 1e3 * self.forward_rms, "o-", label="forward RMS [mm]")
        ax.loglog(self.steps, 1e3 * self.forward_max, "s--", label="forward max [mm]")
        ax.loglog(self.steps, 100 * self.jacobian_rms, "^-", label="Jacobian RMS [%]")
        ax.set_xlabel("exploration steps")
        ax.set_title("learned kinematics vs Pinocchio on growing prefixes", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7)
        return ax


def error_map(schema, problem, *, space: str = "theta", resolution: int = 60,
              n: int = 4000, seed: int = 0) -> ErrorMap:
    """The learned map's forward and Jacobian errors against Pinocchio on a 2-D grid.

    Parameters
    ----------
    schema : BodySchema
    problem : Problem
        The problem the schema was learned on (its arm is the ground truth).
    space : {"theta", "hand"}
        ``"theta"``: a ``resolution``² grid over the joint limits, each point evaluated
        directly, masked to within one control step (the world's maximum step, ‖Δθ‖) of an
        explored θ. ``"hand"``: ``n`` configurations drawn around explored θ (as
        :func:`pss_opt.validate.kinematics` draws them), their errors averaged in a
        ``resolution``² grid of hand positions; cells no configuration reaches are NaN.
    resolution : int
        Cells per axis.
    n : int
        Configurations drawn for ``space="hand"``.
    seed : int
        Seed of those configurations.

    Returns
    -------
    ErrorMap

    Raises
    ------
    InvalidInputError
        Unknown space, a resolution below 2, or an arm that does not have two joints.
    """
    if space not in _SPACES:
        raise UnknownNameError("space", space, _SPACES)
    _positive_int(resolution, "resolution", low=2)
    _positive_int(n, "n")
    world, xy = _ground_truth(schema, problem)
    arm = world.arm
    if world.n_joints != 2:
        raise InvalidInputError(f"error maps are drawn over two joint angles; this arm has "
                                f"{world.n_joints}")
    explored = np.asarray(schema.log.theta, float)

    if space == "theta":
        t1 = np.linspace(arm.lower[0], arm.upper[0], resolution)
        t2 = np.linspace(arm.lower[1], arm.upper[1], resolution)
        grid = np.stack(np.meshgrid(t1, t2), axis=-1).reshape(-1, 2)
        near = cKDTree(explored).query(grid)[0] <= world.max_step
        forward, jac = np.full(len(grid), np.nan), np.full(len(grid), np.nan)
        forward[near], jac[near] = _errors(schema.kinematics, arm, xy, grid[near])
        shape = (resolution, resolution)
        return ErrorMap("theta", t1, t2, forward.reshape(shape), jac.reshape(shape), explored)

    theta = _test_configurations(explored, world, n, seed)
    forward, jac = _errors(schema.kinematics, arm, xy, theta)
    hand = np.array([arm.hand(q) for q in theta])
    reached = np.array([arm.hand(q) for q in explored])
    lo, hi = hand.min(axis=0), hand.max(axis=0)
    edges = [np.linspace(lo[k], hi[k], resolution + 1) for k in range(2)]
    counts = np.histogram2d(hand[:, 0], hand[:, 1], bins=edges)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = [np.histogram2d(hand[:, 0], hand[:, 1], bins=edges, weights=w)[0] / counts
                for w in (forward, jac)]
    centres = [0.5 * (e[1:] + e[:-1]) for e in edges]
    return ErrorMap("hand", centres[0], centres[1], mean[0].T, mean[1].T, reached)


def learning_curve(schema, problem, *, steps: Sequence[int] | None = None, n: int = 1000,
                   seed: int = 0) -> LearningCurve:
    """Errors of the kinematics map fitted on growing prefixes of ``schema.log``.

    Each prefix is fitted with :func:`pss_opt.learn.explore.kinematics_map` (the learner's
    own fit of G_{θ,hand}) and tested on the same ``n`` configurations, drawn around the
    *full* log's θ as :func:`pss_opt.validate.kinematics` draws them (same ``seed``, same
    configurations: the last point of a full-length curve is that report's forward error).

    Parameters
    ----------
    schema : BodySchema
    problem : Problem
    steps : sequence of int, optional
        Exploration steps of the prefixes; default 8 values spaced geometrically from 100
        to the whole log.
    n, seed : int
        Test configurations and their seed.
    """
    _positive_int(n, "n")
    world, xy = _ground_truth(schema, problem)
    log = schema.log
    moving = np.cumsum(~np.asarray(log.starts))  # steps taken up to each row
    total = int(moving[-1])
    if steps is None:
        steps = np.unique(np.geomspace(min(100, total), total, 8).astype(int))
    steps = np.asarray(steps)
    if (steps.ndim != 1 or len(steps) == 0 or not np.issubdtype(steps.dtype, np.integer)
            or steps.min() < 1 or steps.max() > total):
        raise InvalidInputError(f"steps must be integers in [1, {total}] (the log's "
                                f"exploration steps), got {steps.tolist()}")
    theta = _test_configurations(np.asarray(log.theta, float), world, n, seed)
    hand = list(schema.hand_indices)
    rows, rms, worst, jac_rms, coverage = [], [], [], [], []
    for k in steps:
        end = int(np.searchsorted(moving, k, side="left")) + 1  # rows holding k steps
        prefix = ExplorationLog(*(getattr(log, f)[:end] for f in
                                  ("theta", "action", "y", "starts", "stage")))
        forward, jac = _errors(kinematics_map(prefix, hand), world.arm, xy, theta)
        rows.append(end)
        rms.append(_rms(forward))
        worst.append(float(forward.max()))
        jac_rms.append(_rms(jac))
        coverage.append(float(np.mean(cKDTree(prefix.theta).query(theta)[0] <= world.max_step)))
    return LearningCurve(steps, np.array(rows), np.array(rms), np.array(worst),
                         np.array(jac_rms), np.array(coverage), int(n))


def _ground_truth(schema, problem):
    """The world the schema was learned in and the learned columns of hand x and y."""
    world = problem.make_world(seed=schema.seed)
    return world, hand_columns(schema, world)


def _test_configurations(explored: np.ndarray, world, n: int, seed: int) -> np.ndarray:
    """Explored θ moved by N(0, (max_step/2)²) per joint and clipped: the draws of
    :func:`pss_opt.validate.kinematics` (same generator calls in the same order)."""
    rng = np.random.default_rng(seed)
    theta = explored[rng.integers(len(explored), size=n)]
    return world.arm.clip(theta + rng.normal(0.0, 0.5 * world.max_step, theta.shape))


def _errors(learned, arm, xy: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per configuration: ‖G(θ) − FK(θ)‖ and ‖Ĵ − J‖_F / ‖J‖_F (rows in (x, y) order)."""
    # Pinocchio evaluates one configuration per call.
    fk = np.array([arm.hand(q) for q in theta])
    J = np.array([arm.jacobian(q) for q in theta])
    forward = np.linalg.norm(learned.predict(theta)[:, xy] - fk, axis=1)
    J_learned = learned.jacobian(theta)[:, xy, :]
    jac = np.linalg.norm(J_learned - J, axis=(1, 2)) / np.linalg.norm(J, axis=(1, 2))
    return forward, jac


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x**2)))


def _positive_int(value, name: str, *, low: int = 1) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < low:
        raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
