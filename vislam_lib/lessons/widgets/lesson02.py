"""Lesson 02: the uncertainty of the prediction for a W scale and a time step,
``draw_prediction`` and the sliders ``prediction_explorer``; how the position std of dead
reckoning grows with time (a predict-then-move experiment), ``draw_growth`` and
``growth_explorer``."""

from __future__ import annotations

import numpy as np

from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_prediction", "prediction_explorer", "draw_growth", "growth_explorer"]


def draw_prediction(ds, w_scale: float = 1.0, every: int = 1, nsigma: float = 2.0,
                    ellipses: int = 8):
    """Dead reckoning of ``ds`` (with ground truth) against the truth, for a W scale and a
    time step: ``prediction_nees.coarse_dead_reckoning(ds, every, w_scale)`` keeps every
    ``every``-th velocity sample (τ' ≈ every·τ) and uses ``W = w_scale · τ'² diag(σ_v², σ_ω²)``.

    Left: the top-down view with ``nsigma`` position ellipses; right: the world x and y
    position errors inside their ``±nsigma`` envelopes. Returns the Figure; its left axes
    hold the line ``"dead reckoning"``, its right axes the lines ``"error x"``, ``"error y"``."""
    import matplotlib.pyplot as plt

    from ...experiments.prediction_nees import coarse_dead_reckoning, position_error

    if ds.gt_poses is None:
        raise ValueError("draw_prediction: the dataset has no ground truth to compare with")
    run = coarse_dead_reckoning(ds, every=every, w_scale=w_scale)
    err, sigma = position_error(run.poses, run.gt, run.covs)
    tau = float(np.median(np.diff(run.t)))
    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(11, 4.6),
                                         gridspec_kw={"width_ratios": [1.1, 1]})
    figures.plot_topdown({"ground truth": run.gt}, ax=ax_map)
    figures.draw_trajectory_2d(ax_map, run.poses, "dead reckoning", covs=run.covs,
                               ellipses=ellipses, nsigma=nsigma)
    ax_map.legend(loc="best", fontsize=8)
    ax_map.set_title(f"{nsigma:g}σ position ellipses", fontsize=10)
    for k, name in enumerate("xy"):
        figures.draw_error_band(ax_err, run.t, err[:, k], sigma[:, k], nsigma,
                                label=f"error {name}", color=figures.AXIS_COLORS[name])
    inside = np.mean(np.all(np.abs(err[1:, :2]) <= nsigma * sigma[1:, :2], axis=1))
    ax_err.set_xlabel("time (s)")
    ax_err.set_ylabel("position error, world (m)")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="upper left", fontsize=8)
    ax_err.set_title(f"x and y inside ±{nsigma:g}σ at {inside:.0%} of the steps", fontsize=10)
    fig.suptitle(f"τ' = {tau:.2f} s ({every} sample{'s' if every > 1 else ''} per step),  "
                 f"W = {w_scale:.3g} · τ'² diag(σ_v² I, σ_ω² I)", fontsize=11)
    fig.tight_layout()
    return fig


def prediction_explorer(ds, w_scale: float = 1.0, every: int = 1, draw=None):
    """Sliders for the W scale (log, 0.01 .. 100) and the time step (every 1 .. 20 velocity
    samples) that redraw ``draw_prediction(ds, ...)`` on release. ``draw`` replaces the
    drawing callback (for tests). Returns an ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw

    controls = {
        "w_scale": ipw.FloatLogSlider(value=float(w_scale), base=10, min=-2, max=2, step=0.25,
                                      description="W scale", continuous_update=False,
                                      readout_format=".3g"),
        "every": ipw.IntSlider(value=int(every), min=1, max=20, step=1,
                               description="τ' / τ", continuous_update=False),
    }

    def show(w_scale, every):
        return redraw(draw, draw_prediction, ds, w_scale, every)

    return explorer_box(show, controls)


def draw_growth(sigma_w: float = 0.05, speed: float = 10.0, horizon: float = 1000.0,
                sigma_v: float = 0.3, tau: float = 0.1):
    """The position std of dead reckoning against time on log-log axes, for a straight drive
    at ``speed`` m/s with white noise ``sigma_v`` (m/s), ``sigma_w`` (rad/s) on each velocity
    sample (``covariance_growth.straight_drive_std``): the along-track and the lateral std
    (the vertical one equals the lateral), reference slopes ½, 1 and 3/2 from the first
    step, and the knee ``t* = √3 σ_v / (|v| σ_ω)`` (``covariance_growth.knee_time``) when it
    falls inside the horizon.

    The title gives the lateral slope over the first and the last decade of the horizon.
    Returns the Figure; its axes hold the lines ``"along-track σ"``, ``"lateral σ"``,
    ``"∝ t^0.5"``, ``"∝ t^1"``, ``"∝ t^1.5"`` and, when drawn, ``"knee t* = ... s"``."""
    import matplotlib.pyplot as plt

    from ...experiments.covariance_growth import knee_time, loglog_slope, straight_drive_std

    g = straight_drive_std(speed, sigma_v, sigma_w, horizon, tau)
    knee = knee_time(speed, sigma_v, sigma_w)
    t0, t1 = g.t[0], g.t[-1]
    early = loglog_slope(g.t, g.lateral, t0, 10 * t0)
    late = loglog_slope(g.t, g.lateral, t1 / 10, t1)
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ax.plot(g.t, g.along, color=figures.AXIS_COLORS["x"], lw=2.0, label="along-track σ")
    ax.plot(g.t, g.lateral, color=figures.AXIS_COLORS["y"], lw=2.0, label="lateral σ")
    figures.draw_reference_slopes(ax, g.t, t0, g.lateral[0])
    if t0 <= knee <= t1:
        ax.axvline(knee, color="tab:purple", ls="--", lw=1.0, label=f"knee t* = {knee:.3g} s")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(t0, t1)
    ax.set_ylim(0.5 * g.along[0], 2 * max(g.lateral[-1], g.along[-1]))
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position std (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(f"σ_v = {sigma_v:g} m/s, σ_ω = {sigma_w:.3g} rad/s, v = {speed:g} m/s:\n"
                 f"lateral slope {early:.2f} over {t0:g}-{10 * t0:g} s, {late:.2f} over "
                 f"{t1 / 10:g}-{t1:g} s", fontsize=10)
    fig.tight_layout()
    return fig


def growth_explorer(sigma_w: float = 0.05, speed: float = 10.0, horizon: float = 1000.0,
                    sigma_v: float = 0.3, draw=None):
    """Sliders for σ_ω (log, 1e-4 .. 0.1 rad/s), the speed (0 .. 30 m/s) and the horizon
    (log, 10 .. 1000 s) that redraw ``draw_growth(sigma_w, speed, horizon, sigma_v)`` on
    release. ``draw`` replaces the drawing callback (for tests). Returns an
    ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw

    controls = {
        "sigma_w": ipw.FloatLogSlider(value=float(sigma_w), base=10, min=-4, max=-1, step=0.1,
                                      description="σ_ω (rad/s)", continuous_update=False,
                                      readout_format=".2g"),
        "speed": ipw.FloatSlider(value=float(speed), min=0.0, max=30.0, step=1.0,
                                 description="v (m/s)", continuous_update=False,
                                 readout_format=".0f"),
        "horizon": ipw.FloatLogSlider(value=float(horizon), base=10, min=1, max=3, step=0.5,
                                      description="horizon (s)", continuous_update=False,
                                      readout_format=".0f"),
    }

    def show(sigma_w, speed, horizon):
        return redraw(draw, draw_growth, sigma_w, speed, horizon, sigma_v)

    return explorer_box(show, controls)
