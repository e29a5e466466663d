"""Figures for the lessons (matplotlib, PNG). Nothing in the library imports this module.

Sections, one per lesson topic (append new sections below the last one):

1. 3-D frames and screws (lesson 01): ``axes_3d``, ``draw_frame``, ``screw_axis``,
   ``screw_path``, ``draw_screw``, ``set_equal_3d``.

Every ``draw_*`` function takes the axes to draw on and returns the artists it added,
so that lessons and tests can inspect what was drawn.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from matplotlib.ticker import MaxNLocator

from .lie import LieShapeError, exp_se3

__all__ = [
    "FRAME_COLORS",
    "axes_3d",
    "draw_frame",
    "ScrewAxis",
    "screw_axis",
    "screw_path",
    "draw_screw",
    "set_equal_3d",
]


# =====================================================================================
# 1. 3-D frames and screws (lesson 01)
# =====================================================================================
FRAME_COLORS = ("tab:red", "tab:green", "tab:blue")  # x, y, z axes of a frame


def axes_3d(figsize=(5.5, 5.0), title: str | None = None):
    """A new figure with one 3-D axes (x, y, z labelled in metres); returns ``(fig, ax)``."""
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=figsize)
    ax = fig.add_subplot(projection="3d")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    if title:
        ax.set_title(title)
    return fig, ax


def draw_frame(ax, T, length: float = 0.5, label: str | None = None, alpha: float = 1.0,
               linewidth: float = 2.0) -> list:
    """Draw the frame of a pose ``T`` (4, 4) (e.g. ``world_T_imu``) in the axes' frame:
    its x, y, z axes as red, green, blue segments of ``length`` from its origin.

    Returns the three Line3D artists (labelled ``"{label} x"`` etc. when ``label`` is set)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise LieShapeError(f"draw_frame: expected one pose of shape (4, 4), got {T.shape}")
    o = T[:3, 3]
    lines = []
    for k, (color, name) in enumerate(zip(FRAME_COLORS, "xyz", strict=True)):
        tip = o + length * T[:3, k]
        (line,) = ax.plot(*np.stack([o, tip], axis=1), color=color, alpha=alpha,
                          linewidth=linewidth, label=f"{label} {name}" if label else None)
        lines.append(line)
    if label:
        # beside the origin, away from the x and y axes
        at = o - 0.25 * length * (T[:3, 0] + T[:3, 1])
        lines.append(ax.text(*at, label, fontsize=10, alpha=alpha, ha="center", va="center"))
    return lines


class ScrewAxis(NamedTuple):
    """The screw of a twist ``[v; ω]``: the motion ``exp(s ξ^)`` rotates about the line
    through ``point`` with unit ``direction`` and advances ``pitch`` metres per radian.
    For ``ω = 0`` (a pure translation) ``point`` is the origin, ``direction`` is
    ``v/|v|`` and ``pitch`` is ``inf``."""

    point: np.ndarray
    direction: np.ndarray
    pitch: float


def screw_axis(xi, tol: float = 1e-12) -> ScrewAxis:
    """Screw axis of one twist ``ξ = [v; ω]`` (6,): ``point = ω × v / |ω|²``,
    ``direction = ω/|ω|``, ``pitch = ωᵀv / |ω|²`` (Chasles' theorem).

    >>> screw_axis([0, 1.0, 0.5, 0, 0, 1.0])
    ScrewAxis(point=array([-1.,  0.,  0.]), direction=array([0., 0., 1.]), pitch=0.5)
    """
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (6,):
        raise LieShapeError(f"screw_axis: expected one twist of shape (6,), got {xi.shape}")
    v, w = xi[:3], xi[3:]
    w2 = float(w @ w)
    if w2 <= tol * tol:
        nv = float(np.linalg.norm(v))
        direction = v / nv if nv > tol else np.array([0.0, 0.0, 1.0])
        return ScrewAxis(np.zeros(3), direction, np.inf)
    return ScrewAxis(np.cross(w, v) / w2, w / np.sqrt(w2), float(w @ v) / w2)


def screw_path(xi, tau: float, n: int = 60) -> np.ndarray:
    """Poses ``exp(s ξ^)`` for ``n`` values of ``s`` evenly spaced in ``[0, τ]``:
    (6,) twist -> (n, 4, 4). The first pose is the identity, the last ``exp(τ ξ^)``."""
    xi = np.asarray(xi, dtype=float)
    if xi.shape != (6,):
        raise LieShapeError(f"screw_path: expected one twist of shape (6,), got {xi.shape}")
    if n < 2:
        raise ValueError(f"screw_path: expected n >= 2 samples, got {n}")
    s = np.linspace(0.0, float(tau), n)
    return exp_se3(s[:, None] * xi)


def draw_screw(ax, xi, tau: float, n: int = 60, frames: int = 5,
               frame_length: float = 0.4) -> dict:
    """Draw the motion ``s ↦ exp(s ξ^)``, ``s ∈ [0, τ]``: the path of the moving frame's
    origin (black, label ``"origin path"``), ``frames`` faded intermediate frames, and the
    screw axis (dashed grey, label ``"screw axis"``) when ``ω ≠ 0``.

    Returns ``{"path": Line3D, "axis": Line3D or None, "frames": [artists], "poses": (n,4,4)}``.
    """
    poses = screw_path(xi, tau, n)
    origins = poses[:, :3, 3]
    (path,) = ax.plot(*origins.T, color="black", linewidth=1.5, label="origin path")
    drawn = []
    for T in poses[np.linspace(0, n - 1, frames + 2).round().astype(int)[1:-1]]:
        drawn += draw_frame(ax, T, length=frame_length, alpha=0.35, linewidth=1.2)
    axis_line = None
    screw = screw_axis(xi)
    if np.isfinite(screw.pitch):
        # the part of the axis beside the path, with a margin
        t = (origins - screw.point) @ screw.direction
        t0, t1 = t.min() - 0.5, t.max() + 0.5
        ends = screw.point + np.outer([t0, t1], screw.direction)
        (axis_line,) = ax.plot(*ends.T, color="grey", linestyle="--", linewidth=1.0,
                               label="screw axis")
    return {"path": path, "axis": axis_line, "frames": drawn, "poses": poses}


def set_equal_3d(ax, points, margin: float = 0.3) -> None:
    """Make the 3-D axes a cube around ``points`` (N, 3) (plus ``margin`` metres) with
    equal scales, so that rotations look like rotations."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    lo, hi = points.min(axis=0), points.max(axis=0)
    center, half = (lo + hi) / 2, (hi - lo).max() / 2 + margin
    ax.set_xlim(center[0] - half, center[0] + half)
    ax.set_ylim(center[1] - half, center[1] + half)
    ax.set_zlim(center[2] - half, center[2] + half)
    ax.set_box_aspect((1, 1, 1))
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))


# =====================================================================================
# 2. Top-down trajectories and maps (lessons 02-05, `vislam run`)
# =====================================================================================
__all__ += ["TRAJECTORY_STYLES", "draw_trajectory_2d", "draw_ellipse_2d", "plot_topdown",
            "save_run_figure"]

#: colours of the usual trajectories, so every lesson draws them alike
TRAJECTORY_STYLES = {
    "ground truth": dict(color="black", ls="--"),
    "dead reckoning": dict(color="tab:orange"),
    "SLAM": dict(color="tab:blue"),
    "estimate": dict(color="tab:blue"),
}


def draw_ellipse_2d(ax, mean, cov, nsigma: float = 2.0, **kw):
    """The ``nsigma`` ellipse of a 2-D Gaussian (mean (2,), cov (2, 2)) on ``ax``."""
    from matplotlib.patches import Ellipse

    vals, vecs = np.linalg.eigh(np.asarray(cov, dtype=float))
    vals = np.clip(vals, 0.0, None)
    angle = np.degrees(np.arctan2(vecs[1, 1], vecs[0, 1]))
    e = Ellipse(mean, 2 * nsigma * np.sqrt(vals[1]), 2 * nsigma * np.sqrt(vals[0]),
                angle=angle, fill=False, lw=1.0, **kw)
    ax.add_patch(e)
    return e


def draw_trajectory_2d(ax, poses, label: str, covs=None, arrows: int = 12,
                       ellipses: int = 8, nsigma: float = 2.0, **style):
    """Draw a (T, 4, 4) world_T_imu trajectory seen from above, in the look of the course's
    ``visualize_trajectory_2d``: the path, a start (square) and end (circle) marker,
    ``arrows`` heading arrows (the IMU x axis) and, with covs (T, 6, 6) in the right
    perturbation, ``ellipses`` position ellipses (world x-y, ``nsigma``). Returns the line."""
    poses = np.asarray(poses, dtype=float)
    p = poses[:, :3, 3]
    style = {**TRAJECTORY_STYLES.get(label, {}), **style}
    (line,) = ax.plot(p[:, 0], p[:, 1], label=label, lw=1.5, **style)
    c = line.get_color()
    ax.plot(*p[0, :2], "s", color=c, ms=6, mfc="none")
    ax.plot(*p[-1, :2], "o", color=c, ms=6, mfc="none")
    if arrows:
        idx = np.linspace(0, len(p) - 1, arrows).astype(int)
        h = poses[idx, :3, 0]
        ax.quiver(p[idx, 0], p[idx, 1], h[:, 0], h[:, 1], color=c, angles="xy", width=0.004,
                  scale=25, scale_units="width")
    if covs is not None and ellipses:
        covs = np.asarray(covs, dtype=float)
        for t in np.linspace(0, len(p) - 1, ellipses + 1).astype(int)[1:]:
            R = poses[t, :3, :3]
            cov_world = R @ covs[t, :3, :3] @ R.T  # position error R δp, to first order
            draw_ellipse_2d(ax, p[t, :2], cov_world[:2, :2], nsigma, color=c)
    return line


def plot_topdown(trajectories: dict, covs: dict | None = None, landmarks=None, ax=None,
                 title: str | None = None, figsize=(7, 6)):
    """Overlay trajectories {label: (T, 4, 4)} seen from above, with optional covariances
    {label: (T, 6, 6)} and a map (M, 3) of landmarks. Axes in metres, equal aspect, legend.
    Returns ``(fig, ax)``."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    if landmarks is not None:
        lm = np.asarray(landmarks, dtype=float)
        lm = lm[np.isfinite(lm[:, 0])]
        ax.plot(lm[:, 0], lm[:, 1], ".", color="tab:green", ms=1.5, alpha=0.5,
                label=f"landmarks ({len(lm)})")
    for label, poses in trajectories.items():
        draw_trajectory_2d(ax, poses, label, covs=(covs or {}).get(label))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title)
    return fig, ax


def save_run_figure(path, ds, est, dead_reckoning=None, landmarks=None, covs=None,
                    title: str | None = None) -> None:
    """The figure of ``vislam run``: estimate, dead reckoning, ground truth (when the data
    has it) and the map, from above; written as PNG to ``path``."""
    from matplotlib.figure import Figure  # no pyplot: works under any backend

    trajs = {}
    if ds.gt_poses is not None:
        trajs["ground truth"] = ds.gt_poses
    if dead_reckoning is not None and dead_reckoning is not est:
        trajs["dead reckoning"] = dead_reckoning
    trajs["estimate"] = est
    fig = Figure(figsize=(7, 6))
    plot_topdown(trajs, covs={"estimate": covs} if covs is not None else None,
                 landmarks=landmarks, ax=fig.add_subplot(), title=title)
    fig.savefig(path, dpi=110, bbox_inches="tight")
