"""Figures for the lessons (matplotlib, PNG). Nothing in the library imports this module.

Sections, one per lesson topic (append new sections below the last one):

1. 3-D frames and screws (lesson 01): ``axes_3d``, ``draw_frame``, ``screw_axis``,
   ``screw_path``, ``draw_screw``, ``set_equal_3d``.
2. Top-down trajectories and maps (lessons 02-05): ``draw_trajectory_2d``, ``plot_topdown``.
3. Errors against their uncertainty over time (lesson 02): ``draw_error_band``,
   ``plot_position_error``, ``draw_nees``, ``plot_nees``.
4. The cost of a joint EKF update (lesson 04): ``update_cost``, ``syrk_seconds``,
   ``plot_update_cost``.
5. Landmark maps and their uncertainty (lesson 03): ``ellipse_axes``, ``window_mask``,
   ``draw_landmark_ellipses``, ``plot_landmark_map``, ``stereo_depth_std``,
   ``plot_error_vs_depth``.
6. Consistency over Monte Carlo runs (lesson 05): ``plot_anees_sweep``,
   ``draw_rms_error_vs_sigma``, ``truncated_chi2_pdf``, ``plot_nis_histogram``.
7. Real data: altitude and a gyro-bias state (lesson 06): ``altitude_ranges``,
   ``plot_altitude``, ``draw_bias_estimate``, ``plot_bias_estimate``.

Every ``draw_*`` function takes the axes to draw on and returns the artists it added,
so that lessons and tests can inspect what was drawn.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from matplotlib.ticker import MaxNLocator

from ..core.lie import LieShapeError, exp_se3
from ..core.metrics import altitude_ranges, plane_residual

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
                    title: str | None = None, label: str = "estimate") -> None:
    """The figure of ``vislam run``: estimate, dead reckoning, ground truth (when the data
    has it) and the map, from above; written as PNG to ``path``."""
    from matplotlib.figure import Figure  # no pyplot: works under any backend

    trajs = {}
    if ds.gt_poses is not None:
        trajs["ground truth"] = ds.gt_poses
    if dead_reckoning is not None and dead_reckoning is not est:
        trajs["dead reckoning"] = dead_reckoning
    trajs[label] = est
    fig = Figure(figsize=(7, 6))
    plot_topdown(trajs, covs={label: covs} if covs is not None else None,
                 landmarks=landmarks, ax=fig.add_subplot(), title=title)
    fig.savefig(path, dpi=110, bbox_inches="tight")


# =====================================================================================
# 3. Errors against their uncertainty, over time (lesson 02)
# =====================================================================================
__all__ += ["draw_error_band", "plot_position_error", "draw_nees", "plot_nees"]

AXIS_COLORS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}


def draw_error_band(ax, t, err, sigma, nsigma: float = 3.0, label: str | None = None,
                    color: str = "tab:blue"):
    """An error over time ``err`` (T,) (a line) inside its ``±nsigma·sigma`` envelope (T,)
    (a shaded band, labelled ``"±{nsigma}σ"`` after ``label``). Returns ``(line, band)``."""
    t, err, sigma = (np.asarray(a, dtype=float) for a in (t, err, sigma))
    if not t.shape == err.shape == sigma.shape or t.ndim != 1:
        raise ValueError(f"draw_error_band: expected t, err, sigma of one shape (T,), got "
                         f"{t.shape}, {err.shape}, {sigma.shape}")
    band = ax.fill_between(t, -nsigma * sigma, nsigma * sigma, color=color, alpha=0.18, lw=0,
                           label=f"{label + ' ' if label else ''}±{nsigma:g}σ")
    (line,) = ax.plot(t, err, color=color, lw=1.2, label=label)
    return line, band


def plot_position_error(t, err, sigma, nsigma: float = 3.0, axes=None, title: str | None = None,
                        figsize=(7, 5.5)):
    """The world-frame position error (T, 3) (e.g. from ``consistency.position_error``),
    one row per axis x, y, z, each inside its ``±nsigma`` envelope from ``sigma`` (T, 3).
    Times ``t`` (T,) in s. Returns ``(fig, axes)``; each row's line is labelled by its axis."""
    import matplotlib.pyplot as plt

    err, sigma = np.asarray(err, dtype=float), np.asarray(sigma, dtype=float)
    if err.ndim != 2 or err.shape[1] != 3 or sigma.shape != err.shape:
        raise ValueError(f"plot_position_error: expected err and sigma of shape (T, 3), got "
                         f"{err.shape} and {sigma.shape}")
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=figsize, sharex=True)
    else:
        fig = axes[0].figure
    for k, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        draw_error_band(ax, t, err[:, k], sigma[:, k], nsigma, label=f"error {name}",
                        color=AXIS_COLORS[name])
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title)
    return fig, axes


def draw_nees(ax, t, anees, band, dof: int = 6, label: str | None = None,
              color: str = "tab:blue"):
    """The average NEES over runs (T,) against its χ² band (2,) (``metrics.nees_band``):
    the band shaded grey, the expected value ``dof`` dashed, a log y axis.
    Returns ``(line, band_patch)``."""
    anees = np.asarray(anees, dtype=float)
    lo, hi = np.asarray(band, dtype=float)
    patch = ax.axhspan(lo, hi, color="0.6", alpha=0.3, lw=0, label=f"95% band [{lo:.2f}, {hi:.2f}]")
    ax.axhline(dof, color="0.3", ls="--", lw=1.0, label=f"expected {dof}")
    (line,) = ax.plot(t, anees, color=color, lw=1.3, label=label)
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    return line, patch


def plot_nees(t, anees: dict, band, dof: int = 6, title: str | None = None, figsize=None):
    """Side by side, one panel per entry of ``anees`` {label: (T,) average NEES}, each with
    the same band and y range, so a consistent and a mis-tuned filter can be compared.
    Returns ``(fig, axes)``."""
    import matplotlib.pyplot as plt

    n = len(anees)
    if n == 0:
        raise ValueError("plot_nees: expected at least one NEES curve")
    fig, axes = plt.subplots(1, n, figsize=figsize or (3.6 * n, 3.4), sharey=True,
                             squeeze=False)
    axes = axes[0]
    colors = ("tab:orange", "tab:blue", "tab:purple", "tab:red", "tab:green")
    for k, (ax, (label, a)) in enumerate(zip(axes, anees.items(), strict=True)):
        _, patch = draw_nees(ax, t, a, band, dof, label=label, color=colors[k % len(colors)])
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("time (s)")
    axes[0].set_ylabel("average NEES")
    expected = next(ln for ln in axes[0].lines if ln.get_label().startswith("expected"))
    fig.legend(handles=[patch, expected], loc="lower center", ncol=2, fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    return fig, axes


# =====================================================================================
# 4. The cost of a joint EKF update (lesson 04, benchmarks/slam.py)
# =====================================================================================
__all__ += ["update_cost", "syrk_seconds", "plot_update_cost"]


def update_cost(state_size, update_rows, update_time):
    """The steps of a SLAM run that had a joint update, as ``(N, m, seconds)`` arrays.

    Inputs are (T,) per step, as in ``SlamResult.state_size``, ``update_rows``,
    ``update_time``. ``N`` is the state dimension the update ran on: the size after the
    previous step (new landmarks enter, and old ones leave, after the update); ``m`` the
    rows of its H (3k for k stereo observations after the exact 4 -> 3 compression)."""
    size = np.asarray(state_size)
    rows = np.asarray(update_rows)
    secs = np.asarray(update_time, dtype=float)
    if not size.shape == rows.shape == secs.shape or size.ndim != 1:
        raise ValueError(f"update_cost: expected three (T,) arrays, got shapes {size.shape}, "
                         f"{rows.shape}, {secs.shape}")
    before = np.r_[size[:1], size[:-1]]
    had = rows > 0
    return before[had].astype(int), rows[had].astype(int), secs[had]


def syrk_seconds(N: int, m: int, repeats: int = 5, seed: int = 0) -> float:
    """Median wall time (s) of one BLAS ``dsyrk`` forming ``B Bᵀ`` (N x N, one triangle)
    from a random (N, m) Fortran-ordered B: the ``N² m`` multiply-adds of the symmetric
    downdate, the physical limit of one joint update (DESIGN §3). It runs on the threads
    BLAS has now: wrap it in ``threadpoolctl.threadpool_limits`` to match the filter."""
    import time

    from scipy.linalg.blas import dsyrk

    B = np.asfortranarray(np.random.default_rng(seed).standard_normal((int(N), int(m))))
    times = []
    for _ in range(max(1, int(repeats))):
        t0 = time.perf_counter()
        dsyrk(1.0, B)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def plot_update_cost(runs: dict, reference=None, axes=None, figsize=(11, 4)):
    """Two panels for SLAM runs {label: SlamResult}: the state size N per step (left), and
    each step's update time against ``N² m`` (right, log-log), the flop count of the
    symmetric downdate. ``reference``: optional ``(N, m, seconds)`` arrays of ``syrk``
    timings, drawn as black crosses. Returns ``(fig, (ax_size, ax_time))``; the scatter
    of run ``label`` carries that label."""
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=figsize)
    else:
        fig = axes[0].figure
    ax_n, ax_t = axes
    for label, res in runs.items():
        (line,) = ax_n.plot(np.asarray(res.state_size), lw=1.2, label=label)
        N, m, secs = update_cost(res.state_size, res.update_rows, res.update_time)
        ax_t.scatter(N.astype(float) ** 2 * m, secs * 1e3, s=6, alpha=0.5,
                     color=line.get_color(), label=label)
    if reference is not None:
        N, m, secs = (np.asarray(a) for a in reference)
        ax_t.scatter(N.astype(float) ** 2 * m, secs * 1e3, s=25, marker="x", color="black",
                     label="one syrk (B Bᵀ), same N, m")
    ax_n.set_xlabel("step")
    ax_n.set_ylabel("state dimension N")
    ax_n.grid(alpha=0.3)
    ax_n.legend(fontsize=8)
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel("N² m  (multiply-adds of the downdate Σ − BᵀB)")
    ax_t.set_ylabel("update time (ms)")
    ax_t.grid(alpha=0.3, which="both")
    ax_t.legend(fontsize=8)
    fig.tight_layout()
    return fig, (ax_n, ax_t)


# =====================================================================================
# 5. Landmark maps and their uncertainty (lesson 03)
# =====================================================================================
__all__ += ["ellipse_axes", "window_mask", "LandmarkEllipses", "draw_landmark_ellipses",
            "plot_landmark_map", "stereo_depth_std", "plot_error_vs_depth"]

MAP_CMAP = "viridis"  # landmark error colours: dark = small error, yellow = large


def ellipse_axes(covs, nsigma: float = 2.0):
    """The ``nsigma`` ellipses of the x-y marginals of covariances (n, 3, 3) (or (n, 2, 2)):
    full ``width`` along the major axis, ``height`` along the minor one (both (n,), in the
    units of the covariance's square root) and the ``angle`` (n,) of the major axis from x,
    in degrees, as :class:`matplotlib.patches.Ellipse` takes them.

    >>> w, h, a = ellipse_axes(np.diag([4.0, 1.0, 9.0])[None], nsigma=1.0)
    >>> float(w[0]), float(h[0]), float(a[0]) % 180
    (4.0, 2.0, 0.0)
    """
    C = np.asarray(covs, dtype=float)
    if C.ndim != 3 or C.shape[1:] not in ((2, 2), (3, 3)):
        raise ValueError(f"ellipse_axes: expected covariances of shape (n, 3, 3) or (n, 2, 2), "
                         f"got {C.shape}")
    vals, vecs = np.linalg.eigh(C[:, :2, :2])  # ascending eigenvalues
    vals = np.clip(vals, 0.0, None)
    width = 2 * nsigma * np.sqrt(vals[:, 1])
    height = 2 * nsigma * np.sqrt(vals[:, 0])
    angle = np.degrees(np.arctan2(vecs[:, 1, 1], vecs[:, 0, 1]))
    return width, height, angle


def window_mask(points, center=None, half_width: float | None = None) -> np.ndarray:
    """(n,) bool: the points (n, ≥2) with a finite x-y inside the square of side
    ``2·half_width`` around ``center`` (2,) (everything finite if either is None)."""
    p = np.asarray(points, dtype=float)
    ok = np.isfinite(p[:, :2]).all(axis=1)
    if center is not None and half_width is not None:
        c = np.asarray(center, dtype=float)[:2]
        ok &= (np.abs(p[:, :2] - c) <= half_width).all(axis=1)
    return ok


class LandmarkEllipses(NamedTuple):
    """What :func:`draw_landmark_ellipses` drew: the ``collection`` (gid
    ``"landmark ellipses"``, one patch per landmark, in input order), the ``ellipses``
    (matplotlib Ellipse patches with their width, height and angle) and the ``means``
    scatter (gid ``"landmark means"``)."""

    collection: object
    ellipses: list
    means: object


def draw_landmark_ellipses(ax, means, covs, errors=None, nsigma: float = 2.0,
                           vmax: float | None = None, highlight=None,
                           linewidth: float = 0.8) -> LandmarkEllipses:
    """Landmarks seen from above: the ``nsigma`` ellipse of each x-y marginal covariance and a
    dot at each mean. means: (n, 3) world (m); covs: (n, 3, 3); errors: (n,) distances to the
    true landmarks (m) that colour the ellipses and dots (``MAP_CMAP`` from 0 to ``vmax``,
    default the largest error), or None for plain green; highlight: (n,) bool, drawn with
    three times the line width (e.g. the landmarks observed at this step)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Ellipse

    means = np.asarray(means, dtype=float).reshape(-1, 3)
    covs = np.asarray(covs, dtype=float).reshape(-1, 3, 3)
    if len(means) != len(covs):
        raise ValueError(f"draw_landmark_ellipses: {len(means)} means but {len(covs)} "
                         "covariances")
    width, height, angle = ellipse_axes(covs, nsigma) if len(covs) else (np.zeros(0),) * 3
    ellipses = [Ellipse(tuple(c), w, h, angle=a)
                for c, w, h, a in zip(means[:, :2], width, height, angle, strict=True)]
    lw = np.full(len(means), linewidth)
    if highlight is not None:
        lw[np.asarray(highlight, dtype=bool)] = 3 * linewidth
    if errors is not None:
        errors = np.asarray(errors, dtype=float).reshape(-1)
        if errors.shape != (len(means),):
            raise ValueError(f"draw_landmark_ellipses: expected {len(means)} errors, got "
                             f"{errors.shape}")
        top = vmax if vmax is not None else (float(np.nanmax(errors)) if len(errors) else 1.0)
        coll = PatchCollection(ellipses, facecolor="none", linewidths=lw, cmap=MAP_CMAP)
        coll.set_array(errors)
        coll.set_clim(0.0, top)
        dots = ax.scatter(means[:, 0], means[:, 1], c=errors, s=3, cmap=MAP_CMAP, vmin=0.0,
                          vmax=top, zorder=3)
    else:
        coll = PatchCollection(ellipses, facecolor="none", edgecolor="tab:green",
                               linewidths=lw)
        dots = ax.scatter(means[:, 0], means[:, 1], color="tab:green", s=3, zorder=3)
    coll.set_gid("landmark ellipses")
    dots.set_gid("landmark means")
    ax.add_collection(coll)
    return LandmarkEllipses(coll, ellipses, dots)


def plot_landmark_map(means, covs, errors=None, trajectories: dict | None = None,
                      center=None, half_width: float | None = None, nsigma: float = 2.0,
                      vmax: float | None = None, highlight=None, ax=None,
                      title: str | None = None, figsize=(7, 6)):
    """A map from above: the landmarks inside the window (``center`` (2,), ``half_width``
    m; all finite ones without a window) as ``nsigma`` covariance ellipses coloured by their
    error (with a colour bar), over trajectories {label: (T, 4, 4)} drawn in the series'
    styles. Returns ``(fig, ax)``; the drawn ellipses are the collection with gid
    ``"landmark ellipses"``, in the order of the selected landmarks."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    means = np.asarray(means, dtype=float).reshape(-1, 3)
    sel = window_mask(means, center, half_width)
    for label, poses in (trajectories or {}).items():
        draw_trajectory_2d(ax, poses, label, arrows=0)
    drawn = draw_landmark_ellipses(
        ax, means[sel], np.asarray(covs, dtype=float).reshape(-1, 3, 3)[sel],
        None if errors is None else np.asarray(errors, dtype=float)[sel], nsigma, vmax,
        None if highlight is None else np.asarray(highlight, dtype=bool)[sel])
    if errors is not None:
        fig.colorbar(drawn.collection, ax=ax, shrink=0.8,
                     label="landmark error |m̂ − m| (m)")
    if center is not None and half_width is not None:
        ax.set_xlim(center[0] - half_width, center[0] + half_width)
        ax.set_ylim(center[1] - half_width, center[1] + half_width)
        ax.set_aspect("equal", adjustable="box")
    else:
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    if trajectories:
        ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


def stereo_depth_std(depth, f: float, b: float, sigma_px: float = 1.0):
    """Depth standard deviation of one rectified stereo pair: ``z = f b / d`` with the
    disparity ``d = uL - uR`` of two pixels of noise σ each (``σ_d = √2 σ``), so to first
    order ``σ_z = |dz/dd| σ_d = z² σ_d / (f b)``.

    >>> round(float(stereo_depth_std(30.0, 552.55, 0.6)), 2)
    3.84
    """
    return np.asarray(depth, dtype=float) ** 2 * np.sqrt(2.0) * sigma_px / (f * b)


def plot_error_vs_depth(depth, errors, f: float, b: float, sigma_px: float = 1.0,
                        bins: int = 12, ax=None, xlabel: str = "closest depth seen (m)",
                        title: str | None = None, figsize=(7, 4.2)):
    """Landmark errors (n,) (m) against a depth (n,) (m): a scatter, the RMS error per
    depth bin (line ``"RMS error per bin"``) and the one-pair stereo depth std
    :func:`stereo_depth_std` (dashed line ``"σ_z of one stereo pair"``), on a log y axis.
    Returns ``(fig, ax)``."""
    import matplotlib.pyplot as plt

    depth = np.asarray(depth, dtype=float).reshape(-1)
    errors = np.asarray(errors, dtype=float).reshape(-1)
    if depth.shape != errors.shape:
        raise ValueError(f"plot_error_vs_depth: expected depth and errors of one shape (n,), "
                         f"got {depth.shape} and {errors.shape}")
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    ok = np.isfinite(depth) & np.isfinite(errors) & (errors > 0)
    depth, errors = depth[ok], errors[ok]
    ax.scatter(depth, errors, s=2, alpha=0.25, color="tab:blue", label="one landmark")
    edges = np.linspace(depth.min(), depth.max(), bins + 1) if len(depth) else np.zeros(2)
    idx = np.clip(np.searchsorted(edges, depth, side="right") - 1, 0, bins - 1)
    count = np.bincount(idx, minlength=bins)
    rms = np.sqrt(np.bincount(idx, weights=errors**2, minlength=bins) / np.maximum(count, 1))
    mid = 0.5 * (edges[1:] + edges[:-1])
    has = count > 0
    ax.plot(mid[has], rms[has], "o-", color="black", lw=1.5, ms=4, label="RMS error per bin")
    zz = np.linspace(max(edges[0], 1e-3), edges[-1], 200)
    ax.plot(zz, stereo_depth_std(zz, f, b, sigma_px), "--", color="tab:red", lw=1.5,
            label="σ_z of one stereo pair")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("error |m̂ − m| (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


# =====================================================================================
# 6. Consistency over Monte Carlo runs: NEES sweeps, errors against σ, NIS (lesson 05)
# =====================================================================================
__all__ += ["plot_anees_sweep", "draw_rms_error_vs_sigma", "truncated_chi2_pdf",
            "plot_nis_histogram"]


def plot_anees_sweep(values, anees: dict, band, dof: int = 6, xlabel: str = "",
                     slope: float | None = None, ax=None, title: str | None = None,
                     figsize=(5.0, 3.6)):
    """ANEES against a parameter (e.g. σ_px), one line per filter {label: (n,)} at
    ``values`` (n,), log-log, with the χ² band (2,) shaded and the expected ``dof`` dashed;
    ``slope`` adds a reference ``∝ value^slope`` through the first line's first point.
    Returns ``(fig, ax)``."""
    import matplotlib.pyplot as plt

    values = np.asarray(values, dtype=float)
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    lo, hi = np.asarray(band, dtype=float)
    ax.axhspan(lo, hi, color="0.6", alpha=0.3, lw=0, label=f"95% band [{lo:.2f}, {hi:.2f}]")
    ax.axhline(dof, color="0.3", ls="--", lw=1.0, label=f"expected {dof}")
    colors = ("tab:red", "tab:blue", "tab:orange", "tab:green", "tab:purple")
    first = None
    for k, (label, a) in enumerate(anees.items()):
        a = np.asarray(a, dtype=float)
        if a.shape != values.shape:
            raise ValueError(f"plot_anees_sweep: {label!r} has shape {a.shape}, the values "
                             f"{values.shape}")
        ax.plot(values, a, "o-", color=colors[k % len(colors)], label=label)
        first = a if first is None else first
    if slope is not None and first is not None:
        ref = first[0] * (values / values[0]) ** slope
        ax.plot(values, ref, ":", color="0.2", lw=1.0, label=f"∝ {xlabel or 'x'}^{slope:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("ANEES")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


def draw_rms_error_vs_sigma(ax, t, err, std, label: str, color: str = "tab:blue",
                            scale: float = 1.0):
    """Over R runs: the RMS of the errors ``err`` (R, T) (solid) and the RMS of the filter's
    standard deviations ``std`` (R, T) (dashed), both times ``scale`` (e.g. 180/π for
    degrees). A consistent filter has the two on top of each other.
    Returns ``(error_line, sigma_line)``."""
    err, std = np.asarray(err, dtype=float), np.asarray(std, dtype=float)
    if err.ndim != 2 or err.shape != std.shape or err.shape[1] != len(t):
        raise ValueError(f"draw_rms_error_vs_sigma: expected err and std of shape (R, T) with "
                         f"T = len(t) = {len(t)}, got {err.shape} and {std.shape}")
    rms_err = scale * np.sqrt(np.mean(err**2, axis=0))
    rms_std = scale * np.sqrt(np.mean(std**2, axis=0))
    (line_e,) = ax.plot(t, rms_err, color=color, lw=1.4, label=f"{label}: RMS error")
    (line_s,) = ax.plot(t, rms_std, color=color, lw=1.2, ls="--", label=f"{label}: filter σ")
    return line_e, line_s


def truncated_chi2_pdf(x, dof: int = 4, gate: float | None = None) -> np.ndarray:
    """Density of a χ²_dof variable conditioned on being at most ``gate`` (None: the χ²
    density itself): ``pdf(x) / cdf(gate)`` on ``[0, gate]``, 0 above."""
    from scipy.stats import chi2

    x = np.asarray(x, dtype=float)
    if gate is None:
        return chi2.pdf(x, dof)
    return np.where(x <= gate, chi2.pdf(x, dof) / chi2.cdf(gate, dof), 0.0)


def plot_nis_histogram(counts, bins, dof: int = 4, gate: float | None = None, ax=None,
                       label: str = "accepted NIS", title: str | None = None,
                       figsize=(5.0, 3.4)):
    """A histogram of NIS values given as ``counts`` (n_bins,) or (R, n_bins) (summed over
    runs) on the edges ``bins`` (n_bins + 1,), normalized to a density, against the χ²_dof
    density truncated at ``gate`` (default: the last edge). Returns ``(fig, ax)``."""
    import matplotlib.pyplot as plt

    counts = np.asarray(counts, dtype=float)
    counts = counts.sum(axis=0) if counts.ndim == 2 else counts
    bins = np.asarray(bins, dtype=float)
    if counts.ndim != 1 or bins.shape != (len(counts) + 1,):
        raise ValueError(f"plot_nis_histogram: expected counts (n,) or (R, n) and bins "
                         f"(n + 1,), got {counts.shape} and {bins.shape}")
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize)
    else:
        fig = ax.figure
    gate = float(bins[-1]) if gate is None else gate
    density = counts / (counts.sum() * np.diff(bins))
    ax.stairs(density, bins, fill=True, alpha=0.45, color="tab:blue",
              label=f"{label} ({int(counts.sum())})")
    x = np.linspace(bins[0], bins[-1], 300)
    ax.plot(x, truncated_chi2_pdf(x, dof, gate), color="black", lw=1.3,
            label=f"$\\chi^2_{{{dof}}}$ truncated at {gate:.3g}")
    ax.set_xlabel("NIS")
    ax.set_ylabel("density")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


# =====================================================================================
# 7. Real data: altitude and a gyro-bias state (lesson 06, benchmarks/real_data.py)
# =====================================================================================
__all__ += ["plot_altitude", "draw_bias_estimate", "plot_bias_estimate"]

#: the trajectories of lesson 06 and benchmarks/real_data.py, drawn alike everywhere
TRAJECTORY_STYLES.update({
    "SLAM + bias state": dict(color="tab:purple"),
    "report's model": dict(color="tab:red"),
    "corrected, no bias state": dict(color="tab:olive"),
    "corrected + bias state": dict(color="tab:purple"),
})


def plot_altitude(t, trajectories: dict, flat: bool = True, axes=None,
                  title: str | None = None, figsize=(10, 3.4)):
    """Altitude over time ``t`` (T,) s of trajectories {label: (T, 4, 4)}: world z (left)
    and, with ``flat``, z minus each trajectory's best-fit plane (right; see
    :func:`altitude_ranges`). Each legend entry carries its range. Returns ``(fig, axes)``."""
    import matplotlib.pyplot as plt

    t = np.asarray(t, dtype=float)
    n = 2 if flat else 1
    if axes is None:
        fig, axes = plt.subplots(1, n, figsize=figsize if flat else (figsize[0] / 2, figsize[1]),
                                 squeeze=False)
        axes = axes[0]
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    if len(axes) != n:
        raise ValueError(f"plot_altitude: expected {n} axes, got {len(axes)}")
    for label, poses in trajectories.items():
        poses = np.asarray(poses, dtype=float)
        if len(poses) != len(t):
            raise ValueError(f"plot_altitude: {label!r} has {len(poses)} poses for {len(t)} "
                             "times")
        style = TRAJECTORY_STYLES.get(label, {})
        raw, fl = altitude_ranges(poses)
        z = poses[:, 2, 3]
        axes[0].plot(t, z - z[0], lw=1.3, label=f"{label} (range {raw:.1f} m)", **style)
        if flat:
            axes[1].plot(t, plane_residual(poses[:, :3, 3]), lw=1.3,
                         label=f"{label} (range {fl:.1f} m)", **style)
    axes[0].set_ylabel("z − z₀ (m)")
    axes[0].set_title("altitude in the world frame (the first IMU frame)", fontsize=10)
    if flat:
        axes[1].set_ylabel("z − best-fit plane (m)")
        axes[1].set_title("altitude with a constant tilt removed", fontsize=10)
    for ax in axes:
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig, axes


def draw_bias_estimate(ax, t, est, std, truth: float | None = None, nsigma: float = 2.0,
                       label: str | None = None, color: str = "tab:blue", scale: float = 1.0,
                       truth_label: str = "injected"):
    """One component of a bias estimate over time, ``est`` (T,), inside its
    ``±nsigma·std`` band (T,), both times ``scale`` (e.g. 1e3 for mrad/s); ``truth`` (a
    number, same unit as est) as a dashed black line labelled ``truth_label``.
    Returns ``(line, band, truth_line)`` (truth_line None without a truth)."""
    t, est, std = (np.asarray(a, dtype=float) for a in (t, est, std))
    if not t.shape == est.shape == std.shape or t.ndim != 1:
        raise ValueError(f"draw_bias_estimate: expected t, est, std of one shape (T,), got "
                         f"{t.shape}, {est.shape}, {std.shape}")
    band = ax.fill_between(t, scale * (est - nsigma * std), scale * (est + nsigma * std),
                           color=color, alpha=0.2, lw=0, label=f"±{nsigma:g}σ")
    (line,) = ax.plot(t, scale * est, color=color, lw=1.3, label=label or "estimate")
    truth_line = None
    if truth is not None:
        truth_line = ax.axhline(scale * float(truth), color="black", ls="--", lw=1.0,
                                label=truth_label)
    return line, band, truth_line


def plot_bias_estimate(t, est, std, truth=None, nsigma: float = 2.0, axes=None,
                       title: str | None = None, scale: float = 1e3, unit: str = "mrad/s",
                       truth_label: str = "injected", figsize=(7, 5.5)):
    """The estimated gyro bias (T, 3) (e.g. ``SlamResult.gyro_bias``) and its std (T, 3),
    one row per axis x, y, z, each with its ``±nsigma`` band and, if given, the true value
    ``truth`` (3,) (labelled ``truth_label``). Values times ``scale`` in ``unit``.
    Returns ``(fig, axes)``."""
    import matplotlib.pyplot as plt

    est, std = np.asarray(est, dtype=float), np.asarray(std, dtype=float)
    if est.ndim != 2 or est.shape[1] != 3 or std.shape != est.shape:
        raise ValueError(f"plot_bias_estimate: expected est and std of shape (T, 3), got "
                         f"{est.shape} and {std.shape}")
    truth = None if truth is None else np.asarray(truth, dtype=float).reshape(3)
    if axes is None:
        fig, axes = plt.subplots(3, 1, figsize=figsize, sharex=True)
    else:
        fig = axes[0].figure
    for k, (ax, name) in enumerate(zip(axes, "xyz", strict=True)):
        draw_bias_estimate(ax, t, est[:, k], std[:, k], None if truth is None else truth[k],
                           nsigma, label=f"b_{name}", color=AXIS_COLORS[name], scale=scale,
                           truth_label=truth_label)
        ax.set_ylabel(f"b_{name} ({unit})")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time (s)")
    if title:
        axes[0].set_title(title, fontsize=10)
    fig.tight_layout()
    return fig, axes
