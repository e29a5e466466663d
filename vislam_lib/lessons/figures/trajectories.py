"""Lessons 02-05 (and ``vislam run``): trajectories from above, errors against their uncertainty.

- Top-down views: ``TRAJECTORY_STYLES`` (every lesson draws a series alike),
  ``draw_ellipse_2d``, ``draw_trajectory_2d``, ``plot_topdown``; the figure ``vislam run``
  writes: ``run_figure_title``, ``draw_run_figure``, ``save_run_figure``.
- Errors over time (lesson 02, again in 05): ``AXIS_COLORS``, ``draw_error_band``,
  ``plot_position_error``, ``draw_nees``, ``plot_nees``.
- Growth laws on log-log axes (lesson 02): ``draw_reference_slopes``.
"""

from __future__ import annotations

import numpy as np

from .common import figure_axes

__all__ = [
    "TRAJECTORY_STYLES",
    "draw_ellipse_2d",
    "draw_trajectory_2d",
    "plot_topdown",
    "run_figure_title",
    "draw_run_figure",
    "save_run_figure",
    "AXIS_COLORS",
    "draw_error_band",
    "plot_position_error",
    "draw_nees",
    "plot_nees",
    "draw_reference_slopes",
]


# ------------------------------------------------------------------ top-down views
#: colours of the usual trajectories, so every lesson draws them alike
TRAJECTORY_STYLES = {
    "ground truth": dict(color="black", ls="--"),
    "dead reckoning": dict(color="tab:orange"),
    "SLAM": dict(color="tab:blue"),
    "estimate": dict(color="tab:blue"),
    # lesson 06 and benchmarks/real_data.py
    "SLAM + bias state": dict(color="tab:purple"),
    "report's model": dict(color="tab:red"),
    "corrected, no bias state": dict(color="tab:olive"),
    "corrected + bias state": dict(color="tab:purple"),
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

    fig, ax = figure_axes(ax, figsize)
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


def _merit(x, unit: str = "") -> str:
    """A figure of merit for a title: 3 significant digits, "n/a" when undefined."""
    if x is None or not np.isfinite(x):
        return "n/a"
    text = f"{x:.0f}" if x == 0 or abs(x) >= 100 else f"{x:.3g}"
    return f"{text} {unit}".rstrip()


def run_figure_title(figures: dict, label: str = "estimate") -> str:
    """The line of figures of merit under the title of the ``vislam run`` figure, from the
    run's summary ``figures``: with ground truth the ATE and final drift of dead reckoning
    and of the estimate (and its mean NEES); without, the altitude range, the share the gate
    accepted and the mean NIS (the figures that judge a run on real data)."""
    g = figures.get
    same = g("mode") == "dead-reckoning"
    if g("ate_m") is not None or g("ate_dead_reckoning_m") is not None:
        parts = [f"ATE: dead reckoning {_merit(g('ate_dead_reckoning_m'), 'm')}"
                 + ("" if same else f", {label} {_merit(g('ate_m'), 'm')}"),
                 f"final drift: dead reckoning {_merit(g('final_drift_dead_reckoning_m'), 'm')}"
                 + ("" if same else f", {label} {_merit(g('final_drift_m'), 'm')}")]
        if g("mean_nees") is not None and not same:
            parts.append(f"mean NEES {_merit(g('mean_nees'))} (6 expected)")
        return "   ·   ".join(parts)
    parts = ["no ground truth",
             f"altitude range: {label} {_merit(g('altitude_range_m'), 'm')}"
             + ("" if same else f", dead reckoning "
                f"{_merit(g('altitude_range_dead_reckoning_m'), 'm')}")]
    if g("gate_accept_share") is not None:
        parts.append(f"gate accepts {100 * g('gate_accept_share'):.1f} %")
    if g("mean_nis") is not None:
        parts.append(f"mean NIS {_merit(g('mean_nis'))} (4 expected before the gate)")
    if g("nis_per_dof") is not None:
        exp = g("nis_per_dof_expected") or 1.0
        parts.append(f"mean NIS per dof {_merit(g('nis_per_dof'))} ({exp:.2f} expected "
                     "behind the gate)")
    return "   ·   ".join(parts)


#: position errors below this (m) are rounding, not error: the run figure's log axis leaves them
#: out (a pose of a 1 km drive carries about 1e-13 m of rounding)
EXACT_M = 1e-9


def draw_run_figure(ds, est, dead_reckoning=None, landmarks=None, covs=None,
                    title: str | None = None, label: str = "estimate", figures: dict | None = None):
    """The figure of ``vislam run`` (a matplotlib ``Figure``, no pyplot): the figures of
    merit under the title (:func:`run_figure_title` of the run's summary ``figures``); on
    the left, from above, the estimate ``est`` (T, 4, 4) with its position ellipses from
    ``covs``, dead reckoning, the ground truth (when ``ds`` has it) and the map; on the
    right the altitude (world z) of each against time and, with ground truth, the position
    error of dead reckoning and of the estimate against time (log scale)."""
    from matplotlib.figure import Figure  # no pyplot: works under any backend

    trajs = {}
    if ds.gt_poses is not None:
        trajs["ground truth"] = ds.gt_poses
    if dead_reckoning is not None and dead_reckoning is not est:
        trajs["dead reckoning"] = dead_reckoning
    trajs[label] = est
    has_gt = ds.gt_poses is not None
    fig = Figure(figsize=(13, 6.2), layout="constrained")
    grid = fig.add_gridspec(2, 2, width_ratios=(1.1, 1))
    top = fig.add_subplot(grid[:, 0])
    # the view is the drive's, with a margin: far landmarks would shrink the drive to a dot
    xy = np.concatenate([np.asarray(p, dtype=float)[:, :2, 3] for p in trajs.values()])
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = max(0.1 * float((hi - lo).max()), 20.0)
    lo, hi = lo - pad, hi + pad
    if landmarks is not None:
        lm = np.asarray(landmarks, dtype=float)
        lm = lm[np.isfinite(lm[:, 0])]
        out = int(np.sum(np.any((lm[:, :2] < lo) | (lm[:, :2] > hi), axis=1)))
        top.plot(lm[:, 0], lm[:, 1], ".", color="tab:green", ms=2, alpha=0.5,
                 label=f"map ({len(lm)} landmarks" + (f", {out} beyond the drive's box)" if out
                                                      else ")"), scalex=False, scaley=False)
    for name, poses in trajs.items():
        draw_trajectory_2d(top, poses, name, covs=covs if name == label else None)
    # the drive's box as data limits (not fixed limits, which the equal aspect would override)
    top.dataLim.set_points(np.array([lo, hi]))
    top.autoscale_view(tight=True)
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.set_aspect("equal", adjustable="datalim")
    top.grid(alpha=0.3)
    top.legend(loc="best", fontsize=8)
    top.set_title("from above (□ start, ○ end)", fontsize=10)
    t = np.asarray(ds.time_stamps, dtype=float)
    t = t - t[0]
    alt = fig.add_subplot(grid[0, 1] if has_gt else grid[:, 1])
    for name, poses in trajs.items():
        alt.plot(t, np.asarray(poses)[:, 2, 3], lw=1.3, label=name,
                 **TRAJECTORY_STYLES.get(name, {}))
    alt.set_ylabel("altitude z (m)")
    alt.set_title("altitude against time", fontsize=10)
    alt.grid(alpha=0.3)
    alt.legend(loc="best", fontsize=8)
    if has_gt:
        err = fig.add_subplot(grid[1, 1], sharex=alt)
        gt_p = ds.gt_poses[:, :3, 3]
        for name, poses in trajs.items():
            if name == "ground truth":
                continue
            e = np.linalg.norm(np.asarray(poses)[:, :3, 3] - gt_p, axis=1)
            # log scale: an error below EXACT_M (the start, exact up to rounding) is not drawn
            e = np.where(e > EXACT_M, e, np.nan)
            err.plot(t, e, lw=1.3, label=name, **TRAJECTORY_STYLES.get(name, {}))
        err.set_yscale("log")
        err.set_ylabel("position error (m)")
        err.set_title("distance to the ground truth against time", fontsize=10)
        err.grid(alpha=0.3, which="both")
        err.legend(loc="best", fontsize=8)
        err.set_xlabel("time (s)")
        alt.tick_params(labelbottom=False)
    else:
        alt.set_xlabel("time (s)")
    lines = [title] if title else []
    if figures:
        lines.append(run_figure_title(figures, label))
    if lines:
        fig.suptitle("\n".join(lines), fontsize=11)
    return fig


def save_run_figure(path, ds, est, dead_reckoning=None, landmarks=None, covs=None,
                    title: str | None = None, label: str = "estimate",
                    figures: dict | None = None):
    """Write :func:`draw_run_figure` as PNG to ``path`` (the figure ``vislam run`` writes);
    returns the Figure."""
    fig = draw_run_figure(ds, est, dead_reckoning, landmarks, covs, title, label, figures)
    fig.savefig(path, dpi=110)
    return fig


# ------------------------------------------------------------------ errors over time
#: colours of the x, y, z components of an error, in every figure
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
    """The world-frame position error (T, 3) (e.g. from
    ``experiments.prediction_nees.position_error``), one row per axis x, y, z, each inside its
    ``±nsigma`` envelope from ``sigma`` (T, 3). Times ``t`` (T,) in s. Returns
    ``(fig, axes)``; each row's line is labelled by its axis."""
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


# ------------------------------------------------------------------ growth laws (log-log)
def draw_reference_slopes(ax, t, t0: float, y0: float, slopes=(0.5, 1.0, 1.5)) -> list:
    """Straight lines ``y0 · (t / t0)^k`` for each exponent ``k`` of ``slopes`` over the times
    ``t`` (grey, dotted, labelled ``"∝ t^k"``): on log-log axes a curve that runs parallel to
    one of them grows like ``t^k``. Returns the lines, in the order of ``slopes``."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1 or t.size < 2 or not np.all(t > 0) or t0 <= 0 or y0 <= 0:
        raise ValueError(f"draw_reference_slopes: expected times (T,) > 0 and t0, y0 > 0, got "
                         f"t of shape {t.shape}, t0 = {t0!r}, y0 = {y0!r}")
    lines = []
    for k, shade in zip(slopes, np.linspace(0.35, 0.65, len(slopes)), strict=True):
        (line,) = ax.plot(t, y0 * (t / t0) ** k, color=str(round(shade, 2)), ls=":", lw=1.2,
                          label=f"∝ t^{k:g}")
        lines.append(line)
    return lines
