"""Learned results against the world's ground truth.

The learner never sees the world's internals; this module is where its results meet
them. :func:`kinematics` compares the learned map G_{θ,hand} (paper 3.4) with the arm's
Pinocchio model: the forward map θ → hand and one learned inverse step Δhand → Δθ
against the Jacobian pseudo-inverse step.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError

__all__ = ["KinematicsReport", "kinematics"]

_HAND = ("hand.x", "hand.y")  # Pinocchio's hand coordinates, in its order


@dataclass(frozen=True)
class KinematicsReport:
    """How well the learned θ ↔ hand map matches Pinocchio's (lengths in metres).

    Attributes
    ----------
    problem : name of the problem the schema was validated on.
    n : number of configurations θ tested.
    seed : seed of the random configurations and directions.
    step : length ‖d‖ of the desired hand displacement of the inverse step.
    forward_rms, forward_max : ‖G(θ) − FK(θ)‖, learned forward map against Pinocchio.
    step_error_rms, step_error_max : ‖J Δθ − d‖ / ‖d‖, how far the hand motion realised
        by the learned step Δθ (to first order, J = ∂FK/∂θ) is from the desired d.
    cosine_median, cosine_q05 : cos∠(J Δθ, d), median and 5 % quantile.
    dtheta_error_rms : RMS of ‖Δθ − J⁺d‖ (rad), against the minimum-norm step.
    dtheta_rms : RMS of ‖J⁺d‖ (rad), the scale of the previous number.
    """

    problem: str
    n: int
    seed: int
    step: float
    forward_rms: float
    forward_max: float
    step_error_rms: float
    step_error_max: float
    cosine_median: float
    cosine_q05: float
    dtheta_error_rms: float
    dtheta_rms: float

    def __str__(self) -> str:
        mm = 1e3
        return (f"learned kinematics vs Pinocchio, {self.problem}, {self.n} explored "
                f"configurations (seed {self.seed})\n"
                f"  forward error     RMS {self.forward_rms * mm:.2f} mm, "
                f"max {self.forward_max * mm:.2f} mm\n"
                f"  inverse step of {self.step * mm:g} mm: hand motion error RMS "
                f"{self.step_error_rms:.1%}, max {self.step_error_max:.1%}; "
                f"cosine median {self.cosine_median:.4f}, 5 % {self.cosine_q05:.4f}\n"
                f"  Δθ − J⁺d          RMS {self.dtheta_error_rms:.2e} rad "
                f"(‖J⁺d‖ RMS {self.dtheta_rms:.2e} rad)")

    def as_dict(self) -> dict[str, float | int | str]:
        """The fields as JSON-able scalars (for ``report.json``)."""
        return dataclasses.asdict(self)


def kinematics(schema, problem, *, n: int = 1000, seed: int = 0,
               step: float = 0.01) -> KinematicsReport:
    """Validate ``schema.kinematics`` against the arm's Pinocchio model.

    Configurations are drawn inside the explored workspace: explored θ samples (uniformly
    from ``schema.log.theta``) moved by Gaussian noise of σ = half the world's maximum
    step per joint, then clipped to the joint limits, so each lies within about one
    control step of where the arm has been, but is not a training sample. At each θ:

    - forward: ``schema.kinematics.predict(θ)`` against FK(θ);
    - inverse: for a random direction, d = ``step`` · unit vector, the learned
      Δθ = ``schema.kinematics.displacement(θ, FK(θ), d)`` against J(θ)⁺d.

    The learned hand coordinates are those of ``schema.hand_indices`` in **y**; they are
    matched to Pinocchio's (x, y) through the observation names of the world the schema
    was learned in, ``problem.make_world(seed=schema.seed)`` (validation may read names;
    the learner may not).

    Parameters
    ----------
    schema : BodySchema
    problem : Problem
        The problem the schema was learned on.
    n : int
        Number of configurations.
    seed : int
        Seed of the configurations and directions.
    step : float
        Length ‖d‖ of the desired hand displacement, in metres.

    Returns
    -------
    KinematicsReport

    Raises
    ------
    InvalidInputError
        Bad ``n`` or ``step``, or a schema that does not fit the problem (other sizes, or
        a hand group that is not the world's hand).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise InvalidInputError(f"n must be a positive integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise InvalidInputError(f"seed must be an integer, got {seed!r}")
    if not (isinstance(step, int | float | np.floating) and np.isfinite(step) and step > 0):
        raise InvalidInputError(f"step must be a positive length in metres, got {step!r}")
    world = problem.make_world(seed=schema.seed)
    xy = hand_columns(schema, world)
    arm = world.arm

    rng = np.random.default_rng(seed)
    explored = schema.log.theta
    theta = explored[rng.integers(len(explored), size=n)]
    theta = arm.clip(theta + rng.normal(0.0, 0.5 * world.max_step, theta.shape))
    d = rng.normal(size=(n, len(xy)))
    d *= step / np.linalg.norm(d, axis=1, keepdims=True)

    # Pinocchio evaluates one configuration per call.
    hand = np.array([arm.hand(q) for q in theta])
    J = np.array([arm.jacobian(q) for q in theta])

    learned = schema.kinematics
    forward = np.linalg.norm(learned.predict(theta)[:, xy] - hand, axis=1)
    to_learned = np.argsort(xy)  # (x, y) columns → the learned column order
    dtheta = learned.displacement(theta, hand[:, to_learned], d[:, to_learned])
    moved = np.einsum("mij,mj->mi", J, dtheta)
    speed = np.linalg.norm(moved, axis=1)
    cosine = np.einsum("mi,mi->m", moved, d) / np.where(speed > 0, speed * step, 1.0)
    reference = np.einsum("mij,mj->mi", np.linalg.pinv(J), d)  # J⁺d, minimum-norm step
    error = np.linalg.norm(moved - d, axis=1) / step

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2)))

    return KinematicsReport(
        problem=problem.name, n=int(n), seed=int(seed), step=float(step),
        forward_rms=rms(forward), forward_max=float(forward.max()),
        step_error_rms=rms(error), step_error_max=float(error.max()),
        cosine_median=float(np.median(cosine)), cosine_q05=float(np.quantile(cosine, 0.05)),
        dtheta_error_rms=rms(np.linalg.norm(dtheta - reference, axis=1)),
        dtheta_rms=rms(np.linalg.norm(reference, axis=1)))


def hand_columns(schema, world) -> np.ndarray:
    """Which learned hand coordinate is Pinocchio's x and which its y."""
    if (schema.n_joints, schema.observation_dim) != (world.n_joints, world.observation_dim):
        raise InvalidInputError(f"the schema has {schema.n_joints} joints and "
                                f"{schema.observation_dim} observations, the problem "
                                f"{world.n_joints} and {world.observation_dim}: validate it "
                                f"on the problem it was learned on")
    names = [world.observation_names[i] for i in schema.hand_indices]
    if sorted(names) != sorted(_HAND):
        raise InvalidInputError(f"the schema's hand group is {tuple(names)} in the world of "
                                f"seed {schema.seed}, not {_HAND}: the learned groups are "
                                f"wrong, or the schema was learned on another problem")
    return np.array([names.index(c) for c in _HAND])
