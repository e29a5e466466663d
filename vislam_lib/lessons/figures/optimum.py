"""Lesson 07: the filter against the optimum. Estimators on one drive (from above and their
position error against time), the stereo depth against its Gaussian approximation, and the
first-sighting Jacobian error against depth. They draw only: the numbers come from
``experiments.filter_vs_batch``."""

from __future__ import annotations

import numpy as np

__all__ = ["ESTIMATOR_COLORS", "draw_estimators", "draw_depth_histogram",
           "draw_jacobian_error"]

#: one colour per estimator of ``experiments.filter_vs_batch.ESTIMATORS``
ESTIMATOR_COLORS = {"dead reckoning": "tab:orange", "EKF": "tab:red",
                    "invariant EKF": "tab:purple", "smoother (1 s)": "tab:green",
                    "batch optimum": "tab:blue"}


def draw_estimators(axes, t, gt, rows):
    """Left axis: the true drive (dashed) and each row's positions from above; right axis:
    each row's position error (m) against time ``t`` (T,), log scale. ``rows``: the
    ``filter_vs_batch.Row`` list of ``compare``. Returns the lines of the right axis, one per
    row, labelled ``"<name>: ATE <x> m"``."""
    ax_top, ax_err = axes
    ax_top.plot(gt[:, 0, 3], gt[:, 1, 3], "k--", lw=1.2, label="ground truth")
    lines = []
    for r in rows:
        color = ESTIMATOR_COLORS.get(r.name)
        ax_top.plot(r.poses[:, 0, 3], r.poses[:, 1, 3], lw=1.1, color=color, label=r.name)
        err = np.linalg.norm(r.poses[:, :3, 3] - gt[:, :3, 3], axis=1)
        (line,) = ax_err.plot(t[1:], err[1:], lw=1.1, color=color,
                              label=f"{r.name}: ATE {r.ate_m:.2f} m")
        lines.append(line)
    ax_top.set_aspect("equal", adjustable="datalim")
    ax_top.set_xlabel("x (m)")
    ax_top.set_ylabel("y (m)")
    ax_top.set_title("from above", fontsize=10)
    ax_top.legend(fontsize=7)
    ax_err.set_yscale("log")
    ax_err.set_xlabel("time (s)")
    ax_err.set_ylabel("position error (m)")
    ax_err.set_title("distance to the ground truth", fontsize=10)
    ax_err.legend(fontsize=7)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    return lines


def draw_depth_histogram(ax, samples, depth: float, sigma_gauss: float, bias: float):
    """The histogram of triangulated depths ``samples`` of a point at ``depth`` m, the
    Gaussian a first-order propagation gives it (std ``sigma_gauss``, mean ``depth``), the
    sample mean and the second-order mean ``depth + bias``. Returns (bars, gaussian line)."""
    lo, hi = np.percentile(samples, [0.5, 99.5])
    edges = np.linspace(lo, hi, 80)
    _, _, bars = ax.hist(samples, bins=edges, density=True, color="0.7",
                         label=f"{len(samples)} triangulations")
    x = np.linspace(lo, hi, 400)
    pdf = np.exp(-0.5 * ((x - depth) / sigma_gauss) ** 2) / (np.sqrt(2 * np.pi) * sigma_gauss)
    (gauss,) = ax.plot(x, pdf, color="tab:red", lw=1.5,
                       label=f"Gaussian: {depth:g} ± {sigma_gauss:.2f} m")
    ax.axvline(depth, color="k", ls="--", lw=1.0, label=f"true depth {depth:g} m")
    ax.axvline(float(np.mean(samples)), color="tab:blue", lw=1.2,
               label=f"sample mean {np.mean(samples):.2f} m")
    ax.axvline(depth + bias, color="tab:green", ls=":", lw=1.5,
               label=f"second order {depth + bias:.2f} m")
    ax.set_xlabel("triangulated depth (m)")
    ax.set_ylabel("density")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    return bars, gauss


def draw_jacobian_error(ax, depths, errors):
    """The median relative error of the first-sighting landmark Jacobian (%) against depth.
    Returns the line."""
    (line,) = ax.plot(depths, 100 * np.asarray(errors), "o-", color="tab:red")
    ax.set_xlabel("depth of the landmark (m)")
    ax.set_ylabel("‖H(m̂) - H(m)‖ / ‖H(m)‖ (%), median")
    ax.set_title("the Jacobian the filter keeps, at its first estimate", fontsize=10)
    ax.grid(alpha=0.3)
    return line
