"""Lesson 01: 3-D frames and screws.

``axes_3d`` (a 3-D axes in metres), ``draw_frame`` (a pose as its three axes), the screw of a
twist (``ScrewAxis``, ``screw_axis``, ``screw_path``) and its drawing ``draw_screw``, and
``set_equal_3d`` (equal scales, so that rotations look like rotations); ``draw_frame_2d``, a
pose seen from above (its x and y axes in the world's x-y plane).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from matplotlib.ticker import MaxNLocator

from ...core.lie import LieShapeError, exp_se3

__all__ = [
    "FRAME_COLORS",
    "axes_3d",
    "draw_frame",
    "ScrewAxis",
    "screw_axis",
    "screw_path",
    "draw_screw",
    "set_equal_3d",
    "draw_frame_2d",
]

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


def draw_frame_2d(ax, T, length: float = 0.5, label: str | None = None, alpha: float = 1.0,
                  linewidth: float = 2.0, marker: str = "o", color: str = "black") -> list:
    """Draw the pose ``T`` (4, 4) from above on 2-D axes: its x and y axes projected on the
    world's x-y plane (red, green arrows of ``length``) and its origin (a ``marker`` in
    ``color``, labelled ``label`` for the legend).

    Returns ``[origin, x arrow, y arrow]`` (a Line2D and two FancyArrow patches)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise LieShapeError(f"draw_frame_2d: expected one pose of shape (4, 4), got {T.shape}")
    o = T[:2, 3]
    (origin,) = ax.plot([o[0]], [o[1]], marker=marker, color=color, ms=7, ls="none",
                        alpha=alpha, label=label, zorder=3)
    arrows = []
    for k, axis_color in enumerate(FRAME_COLORS[:2]):
        d = length * T[:2, k]
        arrows.append(ax.arrow(o[0], o[1], d[0], d[1], color=axis_color, alpha=alpha,
                               width=0.012 * linewidth * length, head_width=0.12 * length,
                               length_includes_head=True, zorder=2))
    return [origin, *arrows]
