"""Import every problem module so that its backends register (packages load lazily inside)."""

import importlib

for _name in ("svm", "contour", "ellipsoid", "keep_step"):
    importlib.import_module(f"{__package__}.{_name}")
