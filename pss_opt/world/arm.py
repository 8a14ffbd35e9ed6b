"""The arm: a planar revolute chain loaded by Pinocchio from a URDF in ``models/``.

Pinocchio style: an immutable model separate from its scratch data. The model is the
only place the link lengths live; the world reads them back from it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ProblemFileError

__all__ = ["Arm"]


class Arm:
    """Forward kinematics and Jacobian of the tip frame ``tip``, offset by ``base``.

    Parameters
    ----------
    urdf : path of a URDF whose joints are revolute about z and whose chain ends in a
        frame named ``tip``.
    base : the base position in the world plane.
    lower, upper : optional joint limits that narrow the URDF's own.
    """

    def __init__(self, urdf: Path, base=(0.0, 0.0), lower=None, upper=None):
        import pinocchio as pin

        self._pin = pin
        self.model = pin.buildModelFromUrdf(str(urdf))
        self.data = self.model.createData()
        kinds = [self.model.joints[i].shortname() for i in range(1, self.model.njoints)]
        if not kinds or any(k != "JointModelRZ" for k in kinds):
            raise ProblemFileError(urdf, "joint", "revolute joints about z only (a planar arm); "
                                                  f"got {kinds}")
        if not self.model.existFrame("tip"):
            raise ProblemFileError(urdf, "tip", "a frame named 'tip' at the end of the chain")
        self.tip = self.model.getFrameId("tip")
        self.base = np.asarray(base, dtype=float)
        self.n_joints = self.model.nq
        lo = np.array(self.model.lowerPositionLimit, dtype=float)
        hi = np.array(self.model.upperPositionLimit, dtype=float)
        self.lower = lo if lower is None else np.maximum(lo, lower)
        self.upper = hi if upper is None else np.minimum(hi, upper)
        placements = [self.model.jointPlacements[i].translation
                      for i in range(2, self.model.njoints)]
        placements.append(self.model.frames[self.tip].placement.translation)
        self.link_lengths = np.array([np.linalg.norm(p[:2]) for p in placements])

    @property
    def reach(self) -> float:
        """Σ link lengths: no hand position is further than this from the base."""
        return float(self.link_lengths.sum())

    def _place(self, theta: np.ndarray):
        self._pin.framesForwardKinematics(self.model, self.data, theta)
        return self.data.oMf[self.tip]

    def hand(self, theta: np.ndarray) -> np.ndarray:
        """Tip position in the plane (Pinocchio forward kinematics)."""
        return self.base + self._place(np.asarray(theta, float)).translation[:2]

    def tip_pose(self, theta: np.ndarray) -> np.ndarray:
        """Tip ``(x, y, angle)``; the angle is continuous (Σθ about z), never wrapped."""
        theta = np.asarray(theta, float)
        placement = self._place(theta)
        raw = np.arctan2(placement.rotation[1, 0], placement.rotation[0, 0])
        total = theta.sum()
        angle = total + (raw - total + np.pi) % (2 * np.pi) - np.pi
        return np.array([*(self.base + placement.translation[:2]), angle])

    def jacobian(self, theta: np.ndarray) -> np.ndarray:
        """∂(hand)/∂θ, shape (2, N), in the world frame."""
        pin = self._pin
        J = pin.computeFrameJacobian(self.model, self.data, np.asarray(theta, float), self.tip,
                                     pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return np.array(J[:2])

    def clip(self, theta: np.ndarray) -> np.ndarray:
        return np.clip(theta, self.lower, self.upper)
