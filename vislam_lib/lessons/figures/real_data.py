"""Lesson 06 (and ``benchmarks/real_data.py``): real data, altitude and a gyro-bias state.

``plot_altitude`` (altitude over time, raw and with the best-fit plane removed,
``core.metrics.altitude_ranges``), ``draw_bias_estimate`` and ``plot_bias_estimate`` (a bias
estimate inside its band, against the injected value), ``draw_against_sigma_px`` (a figure of
a filter run against the pixel noise told to the filter, ``experiments.pixel_noise``),
``draw_nis_qq`` (accepted NIS against the law the filter's pixel model gives them,
``core.slam.robust``). Their trajectory styles are in ``TRAJECTORY_STYLES``.
"""

from __future__ import annotations

import numpy as np

from ...core.metrics import altitude_ranges, plane_residual
from ...core.slam.robust import nis_quantiles
from .trajectories import AXIS_COLORS, TRAJECTORY_STYLES

__all__ = ["plot_altitude", "draw_bias_estimate", "plot_bias_estimate", "draw_against_sigma_px",
           "draw_nis_qq"]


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


def draw_against_sigma_px(ax, sigmas, values, target: float | None = None,
                          current: float | None = None, label: str = "",
                          target_label: str = "", color: str = "tab:blue"):
    """A figure of merit ``values`` (n,) of the runs told the pixel noise ``sigmas`` (n,),
    line and markers (labelled ``label``), log x axis; ``target`` as a dashed black line
    (labelled ``target_label``), the run at ``current`` ringed. Returns
    ``(line, target_line, marker)`` (None where not drawn)."""
    sigmas, values = np.asarray(sigmas, dtype=float), np.asarray(values, dtype=float)
    if sigmas.shape != values.shape or sigmas.ndim != 1:
        raise ValueError(f"draw_against_sigma_px: expected sigmas and values of one shape (n,), "
                         f"got {sigmas.shape} and {values.shape}")
    (line,) = ax.plot(sigmas, values, "o-", color=color, lw=1.3, ms=4, label=label)
    target_line = marker = None
    if target is not None:
        target_line = ax.axhline(target, color="black", ls="--", lw=1.0, label=target_label)
    if current is not None:
        k = int(np.argmin(np.abs(sigmas - current)))
        (marker,) = ax.plot(sigmas[k], values[k], "o", ms=11, mfc="none", mec="tab:red", mew=1.6)
    ax.set_xscale("log")
    ax.set_xticks(sigmas, [f"{s:g}" for s in sigmas])
    ax.minorticks_off()
    ax.set_xlabel("σ_px told to the filter (px)")
    ax.grid(alpha=0.3, which="both")
    return line, target_line, marker


def draw_nis_qq(ax, nis, dist, gate: float | None, label: str = "", color: str = "tab:blue",
                max_points: int = 2000):
    """QQ plot of accepted NIS values (n,) against ``dist`` (a frozen scipy law, e.g.
    ``robust.nis_distribution(...)``) truncated at ``gate``: sorted values against the law's
    quantiles, at most ``max_points`` evenly spaced ranks, and the diagonal. Points on the
    diagonal: the residuals follow the law. Returns ``(points, diagonal)``."""
    q, x = nis_quantiles(nis, dist, gate)
    if len(x) == 0:
        raise ValueError("draw_nis_qq: expected at least one NIS value")
    k = np.unique(np.linspace(0, len(x) - 1, min(max_points, len(x))).round().astype(int))
    (points,) = ax.plot(q[k], x[k], ".", ms=3, color=color, label=label or None)
    top = max(float(q[-1]), float(x[-1]))
    (diagonal,) = ax.plot([0, top], [0, top], "k--", lw=1.0)
    ax.set_xlabel("quantile of the model's NIS law (truncated at the gate)")
    ax.set_ylabel("accepted NIS, sorted")
    ax.grid(alpha=0.3)
    return points, diagonal
