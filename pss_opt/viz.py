"""Figures: the world (arm, hand, objects, floor) and, later, learned structure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["draw_world", "save_world_figure"]


def _outline(spec, pose, n: int = 48) -> list[np.ndarray]:
    """Closed outlines (world coordinates) of a shape at ``pose``."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    if spec.kind == "circle":
        t = np.linspace(0, 2 * np.pi, n)
        return [pose[:2] + spec.radius * np.c_[np.cos(t), np.sin(t)]]
    if spec.kind == "box":
        w, h = spec.size[0] / 2, spec.size[1] / 2
        polys = [[(-w, -h), (w, -h), (w, h), (-w, h)]]
    elif spec.kind == "polygon":
        polys = [list(spec.vertices)]
    else:
        a, b = spec.legs
        t = spec.thickness / 2
        polys = [[(-a, t), (t, t), (t, -b), (-t, -b), (-t, -t), (-a, -t)]]
    return [np.asarray(p) @ R.T + pose[:2] for p in polys]


def draw_world(world, ax=None, *, title: str | None = None):
    """Draw the arm (from Pinocchio joint placements), hand, objects and floor on ``ax``."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(5, 4))
    arm = world.arm
    joints = [arm.base]
    angle = 0.0
    for q, length in zip(world.theta, arm.link_lengths):
        angle += q
        joints.append(joints[-1] + length * np.array([np.cos(angle), np.sin(angle)]))
    joints = np.array(joints)
    ax.plot(joints[:, 0], joints[:, 1], "-o", color="0.3", lw=3, ms=5, zorder=3)
    colours = iter(["tab:orange", "tab:blue", "tab:green", "tab:purple", "tab:brown"])
    for name, spec, pose in world.bodies():
        colour = "0.2" if name == "hand" else next(colours)
        for outline in _outline(spec, pose):
            ax.fill(outline[:, 0], outline[:, 1], color=colour, alpha=0.6, zorder=4)
        if name != "hand":
            ax.annotate(name, pose[:2], ha="center", va="center", fontsize=8, zorder=5)
    problem = world.problem
    reach = arm.reach
    if problem.floor is not None:
        ax.axhline(problem.floor, color="k", lw=1)
    circle = np.linspace(0, 2 * np.pi, 200)
    ax.plot(arm.base[0] + reach * np.cos(circle), arm.base[1] + reach * np.sin(circle), ":",
            color="0.6", lw=0.8, label="reach of the tip")
    for task in problem.tasks:
        body = next(iter(task.target)).split(".")[0]
        if {f"{body}.x", f"{body}.y"} <= set(task.target):
            ax.plot(task.target[f"{body}.x"], task.target[f"{body}.y"], "x", color="red")
        elif f"{body}.x" in task.target:
            ax.plot(task.target[f"{body}.x"], problem.floor or 0.0, "x", color="red")
    ax.set_aspect("equal")
    ax.set_title(title or f"{problem.name}: {problem.description}", fontsize=9)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]" if problem.plane == "horizontal" else "height [m]")
    return ax


def save_world_figure(world, path: str | Path) -> Path:
    """Draw ``world`` and write it to ``path`` (PNG, PDF, ... by suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    draw_world(world, ax)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
