"""Figures: the world (arm, hand, objects, floor) and, later, learned structure."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["draw_world", "save_world_figure", "plot_trajectory", "plot_boundary",
           "plot_regions", "save_schema_figures"]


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


def plot_trajectory(world, result, *, ax=None, title: str | None = None):
    """A task like the paper's Fig. 18–20, 26–27, 29–30: the world at the end of a
    planner run, the path of the hand and of every body, and the plan's subgoals (+)."""
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    names = list(world.observation_names)
    Y = result.trajectory.y
    draw_world(world, ax, title=title)
    for body in world.problem.body_names:
        if f"{body}.x" not in names:
            continue
        x = Y[:, names.index(f"{body}.x")]
        y = Y[:, names.index(f"{body}.y")] if f"{body}.y" in names else \
            np.full(len(x), world.object_pose(body)[1])
        ax.plot(x, y, "-", lw=1.2, label=f"{body} path", zorder=6)
    for goal, indices in zip(result.plan.subgoals, result.plan.subgoal_indices):
        xy = {names[a]: v for a, v in zip(indices, goal)}
        body = names[indices[0]].split(".")[0]
        if f"{body}.x" in xy and f"{body}.y" in xy:  # a subgoal of a body in the plane
            ax.plot(xy[f"{body}.x"], xy[f"{body}.y"], "+", color="magenta", ms=10, mew=2,
                    zorder=7)
    ax.legend(fontsize=7, loc="best")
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


def _label(names, idx) -> str:
    return ", ".join(names[i] if names is not None else f"y[{i}]" for i in idx)


def plot_boundary(boundary, *, level: int = 0, ax=None, names=None, grid: int = 160):
    """A mode boundary like the paper's Fig. 16–17 and 22: samples just before (o) and
    just after (x) contact near one level of y^(ℓ), the SVM's F_ij = 0, and the fitted
    curve z_ij(s) with its nodes. Needs a 2-D cause group y^(k)."""
    import matplotlib.pyplot as plt

    if len(boundary.cause_idx) != 2:
        raise ValueError("plot_boundary draws boundaries whose cause group is 2-D")
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4))
    lvl = np.asarray(boundary.levels[level], float)
    k = len(boundary.cause_idx)
    levels = np.asarray(boundary.levels, float)

    def near(X):  # the samples whose y^(ℓ) is nearest this level
        return np.argmin(np.linalg.norm(X[:, None, k:] - levels[None], axis=2), axis=1) == level

    before, after = boundary.before[near(boundary.before)], boundary.after[near(boundary.after)]
    if len(before) + len(after) == 0:
        before, after = boundary.before, boundary.after
    ax.plot(before[:, 0], before[:, 1], "o", mfc="none", color="tab:blue", ms=4,
            label="just before contact")
    ax.plot(after[:, 0], after[:, 1], "x", color="tab:red", ms=4, label="just after")
    pts = np.vstack([before[:, :k], after[:, :k]])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.15 * (hi - lo) + 1e-3
    gx, gy = np.meshgrid(np.linspace(lo[0] - pad[0], hi[0] + pad[0], grid),
                         np.linspace(lo[1] - pad[1], hi[1] + pad[1], grid))
    X = np.column_stack([gx.ravel(), gy.ravel(), np.tile(lvl, (gx.size, 1))])
    F = boundary.value(X).reshape(gx.shape)
    ax.contour(gx, gy, F, levels=[0.0], colors="k", linewidths=1)
    if boundary.curves:
        curve = boundary.curves[level]
        s = np.linspace(0, curve.s_max, 200)
        z = curve.z(s)
        ax.plot(z[:, 0], z[:, 1], "-", color="tab:green", lw=2, label="z(s)")
        nodes = getattr(curve, "nodes", None)
        if nodes is not None:
            ax.plot(nodes[:, 0], nodes[:, 1], "s", color="tab:green", ms=5)
    ax.set_xlabel(_label(names, boundary.cause_idx[:1]))
    ax.set_ylabel(_label(names, boundary.cause_idx[1:]))
    ax.set_title(f"boundary {boundary.source}→{boundary.target} at "
                 f"{_label(names, boundary.effect_idx)} = {np.round(lvl, 3).tolist()}",
                 fontsize=9)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    return ax


def _ellipse_outline(ellipsoid, n: int = 100) -> np.ndarray:
    t = np.linspace(0, 2 * np.pi, n)
    w, V = np.linalg.eigh(np.asarray(ellipsoid.shape))
    circle = np.c_[np.cos(t), np.sin(t)]
    return ellipsoid.center + (circle / np.sqrt(w)) @ V.T


def plot_regions(regions, family: int = 0, *, ax=None, names=None, interpolate: int = 7):
    """Reachable regions like the paper's Fig. 23–25: each fitted minimum-volume ellipse
    of one family with its samples, and (dashed) the interpolated φ̄(s) over its s range."""
    import matplotlib.pyplot as plt

    fam = regions.families[family]
    if fam.dim != 2:
        raise ValueError("plot_regions draws 2-D reachable regions")
    if ax is None:
        _, ax = plt.subplots(figsize=(4.5, 4))
    colours = plt.cm.viridis(np.linspace(0, 1, len(fam.ellipsoids)))
    for colour, db, ell, s in zip(colours, fam.databases, fam.ellipsoids, fam.s):
        pts = regions.databases[db].points
        ax.plot(pts[:, 0], pts[:, 1], ".", color=colour, ms=3)
        outline = _ellipse_outline(ell)
        ax.plot(outline[:, 0], outline[:, 1], "-", color=colour, lw=1.5, label=f"s = {s:.2f}")
    for s in np.linspace(*fam.s_range, interpolate):
        outline = _ellipse_outline(fam.ellipsoid(s))
        ax.plot(outline[:, 0], outline[:, 1], "--", color="0.5", lw=0.7)
    idx = regions.groups[fam.group]
    ax.set_xlabel(_label(names, idx[:1]))
    ax.set_ylabel(_label(names, idx[1:]))
    ax.set_title(f"reachable regions via modes {list(fam.sequence)} (dashed: φ̄(s))",
                 fontsize=9)
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="best")
    return ax


def save_schema_figures(schema, out_dir: str | Path, *, names=None) -> list[Path]:
    """Write every 2-D boundary (each level) and reachable-region family as PNG files."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for boundary in schema.boundaries:
        if len(boundary.cause_idx) != 2:
            continue
        for level in range(len(boundary.levels)):
            fig, ax = plt.subplots(figsize=(4.5, 4))
            plot_boundary(boundary, level=level, ax=ax, names=names)
            path = out / f"boundary_{boundary.source}_{boundary.target}_level{level}.png"
            fig.tight_layout()
            fig.savefig(path, dpi=110)
            plt.close(fig)
            written.append(path)
    regions = schema.reachable
    for n, fam in enumerate(() if regions is None else regions.families):
        if fam.dim != 2:
            continue
        fig, ax = plt.subplots(figsize=(4.5, 4))
        plot_regions(regions, n, ax=ax, names=names)
        path = out / f"regions_{'-'.join(map(str, fam.sequence))}_{n}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
