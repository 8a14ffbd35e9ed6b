"""The simulated contact world (Pinocchio arm + pymunk contact geometry)."""

from .arm import Arm
from .world import World

__all__ = ["Arm", "World"]
