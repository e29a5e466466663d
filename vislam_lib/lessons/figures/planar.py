"""Lesson 00: 1-D tracks, Gaussians, the gain against the noise ratio, and planar SLAM
seen from above.

- ``plot_track_1d``: measurements, truth and estimates (with their ±nσ bands) over time.
- ``draw_gaussians``: prior, likelihood and posterior densities of one 1-D update.
- ``draw_gain_curve``: the steady-state gain against R/Q (computed by the caller).
- ``draw_planar_scene``, ``draw_landmark_std``, ``plot_planar_slam``: the planar drive,
  the estimated poses and landmarks with their ellipses at one step, and the landmarks'
  standard deviations over time.
"""

from __future__ import annotations

import numpy as np

from .common import figure_axes
from .trajectories import TRAJECTORY_STYLES, draw_ellipse_2d

__all__ = ["plot_track_1d", "draw_gaussians", "draw_gain_curve", "draw_planar_scene",
           "draw_landmark_std", "plot_planar_slam"]


def plot_track_1d(t, z, truth=None, estimates: dict | None = None, stds: dict | None = None,
                  nsigma: float = 2.0, ax=None, title: str | None = None):
    """Measurements ``z`` (T,) as dots, the ``truth`` (T,) dashed, each estimate (T,) of
    ``estimates`` {label: values} as a line with, when ``stds`` has its label, a ±nσ band.
    Returns the axes; each line carries its label."""
    fig, ax = figure_axes(ax, figsize=(8.0, 3.6))
    ax.plot(t, z, ".", color="0.55", ms=4, label="measurements")
    if truth is not None:
        ax.plot(t, truth, **TRAJECTORY_STYLES["ground truth"], lw=1.2, label="truth")
    for label, x in (estimates or {}).items():
        (line,) = ax.plot(t, x, lw=1.5, label=label)
        if stds and label in stds:
            s = nsigma * np.asarray(stds[label])
            ax.fill_between(t, x - s, x + s, color=line.get_color(), alpha=0.15, lw=0)
    ax.set_xlabel("step")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return ax


def _pdf(x, mean, var):
    return np.exp(-0.5 * (x - mean) ** 2 / var) / np.sqrt(2 * np.pi * var)


def draw_gaussians(ax, gaussians: dict, x=None):
    """The densities of 1-D Gaussians {label: (mean, var)} on ``ax`` (over ``x``, default
    ±4σ around them all). Returns the lines, in order, each with its label."""
    ms = np.array([m for m, _ in gaussians.values()], dtype=float)
    ss = np.sqrt(np.array([v for _, v in gaussians.values()], dtype=float))
    if x is None:
        x = np.linspace((ms - 4 * ss).min(), (ms + 4 * ss).max(), 400)
    lines = [ax.plot(x, _pdf(x, m, v), lw=1.6, label=f"{k}: N({m:.2f}, {v:.2f})")[0]
             for k, (m, v) in gaussians.items()]
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return lines


def draw_gain_curve(ax, ratios, gains, ratio: float | None = None, gain: float | None = None):
    """The steady-state gain (gains (n,)) against the noise ratio R/Q (ratios (n,), log x),
    and a marker at (ratio, gain). Returns the curve's line (label ``"steady-state gain"``)."""
    (line,) = ax.semilogx(ratios, gains, color="tab:blue", label="steady-state gain")
    if ratio is not None and gain is not None:
        ax.plot([ratio], [gain], "o", color="tab:red", label=f"R/Q = {ratio:.3g}: K = {gain:.3f}")
    ax.set_xlabel("R / Q")
    ax.set_ylabel("gain K")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper right", fontsize=8)
    return line


def draw_planar_scene(ax, gt_poses, landmarks, slam, step: int, dead_reckoning=None,
                      nsigma: float = 2.0, max_range: float | None = None):
    """The planar drive from above at ``step``: the true path (dashed) and landmarks (black
    crosses), the SLAM path up to ``step`` with its pose's nσ ellipse, each landmark seen so
    far at its estimate with its nσ ellipse, and the dead-reckoned path. ``slam`` and
    ``dead_reckoning`` are ``kalman.PlanarSlamResult``. Returns the landmark ellipses
    (patches, in landmark order, of the seen ones)."""
    gt = np.asarray(gt_poses)
    ax.plot(gt[:, 0], gt[:, 1], **TRAJECTORY_STYLES["ground truth"], lw=1.0,
            label="ground truth")
    ax.plot(landmarks[:, 0], landmarks[:, 1], "x", color="black", ms=6, label="landmarks")
    if dead_reckoning is not None:
        dr = dead_reckoning.poses[:step + 1]
        ax.plot(dr[:, 0], dr[:, 1], **TRAJECTORY_STYLES["dead reckoning"], lw=1.2,
                label="dead reckoning")
    est = slam.poses[:step + 1]
    ax.plot(est[:, 0], est[:, 1], **TRAJECTORY_STYLES["SLAM"], lw=1.5, label="SLAM")
    draw_ellipse_2d(ax, est[-1, :2], slam.pose_covs[step, :2, :2], nsigma, color="tab:blue")
    ax.plot(*est[-1, :2], "o", color="tab:blue", ms=4)
    if max_range is not None:
        from matplotlib.patches import Circle

        ax.add_patch(Circle(gt[step, :2], max_range, fill=False, ls=":", color="0.6", lw=0.8))
    seen = np.isfinite(slam.landmarks[step, :, 0])
    patches = [draw_ellipse_2d(ax, m, C, nsigma, color="tab:green")
               for m, C in zip(slam.landmarks[step, seen], slam.landmark_covs[step, seen],
                               strict=True)]
    if seen.any():
        ax.plot(*slam.landmarks[step, seen].T, ".", color="tab:green", ms=5,
                label="landmark estimates")
    ax.set_aspect("equal")
    pts = np.concatenate([gt[:, :2], landmarks])
    lo, hi = pts.min(axis=0) - 1.5, pts.max(axis=0) + 1.5
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=7)
    return patches


def draw_landmark_std(ax, slam, step: int | None = None, dt: float | None = None):
    """Each landmark's standard deviation ``√tr Σ_m`` over the steps (one thin line each,
    starting when it is first seen) and the pose's ``√tr Σ_xy`` (thick), with a vertical
    line at ``step``. Returns the pose's line (label ``"pose"``)."""
    T = len(slam.poses)
    x = np.arange(T) * (dt if dt else 1.0)
    std = np.sqrt(np.trace(slam.landmark_covs, axis1=2, axis2=3))  # (T+1, M)
    ax.plot(x, std, color="tab:green", lw=0.8, alpha=0.8)
    (pose,) = ax.plot(x, np.sqrt(np.trace(slam.pose_covs[:, :2, :2], axis1=1, axis2=2)),
                      color="tab:blue", lw=2.0, label="pose")
    ax.plot([], [], color="tab:green", lw=0.8, label="landmarks")
    if step is not None:
        ax.axvline(x[step], color="tab:red", lw=1.0)
    ax.set_yscale("log")
    ax.set_xlabel("time (s)" if dt else "step")
    ax.set_ylabel("std (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper right", fontsize=8)
    return pose


def plot_planar_slam(drive, slam, step: int | None = None, dead_reckoning=None,
                     nsigma: float = 2.0, figsize=(11.0, 4.8)):
    """Both panels for a ``planar_sim.PlanarDrive``: :func:`draw_planar_scene` at ``step``
    (default the last) and :func:`draw_landmark_std`. Returns the Figure."""
    import matplotlib.pyplot as plt

    step = len(slam.poses) - 1 if step is None else int(step)
    fig, (ax_map, ax_std) = plt.subplots(1, 2, figsize=figsize,
                                         gridspec_kw={"width_ratios": [1.15, 1]})
    draw_planar_scene(ax_map, drive.gt_poses, drive.landmarks, slam, step, dead_reckoning,
                      nsigma, drive.max_range)
    ax_map.set_title(f"step {step}: {nsigma:g}σ ellipses", fontsize=10)
    draw_landmark_std(ax_std, slam, step, drive.dt)
    ax_std.set_title("uncertainty: landmarks (thin), pose (thick)", fontsize=10)
    fig.tight_layout()
    return fig
