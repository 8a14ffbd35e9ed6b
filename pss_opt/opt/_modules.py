"""Import every problem module so that its backends register (lazy packages inside)."""

from . import contour, ellipsoid, keep_step, svm  # noqa: F401
