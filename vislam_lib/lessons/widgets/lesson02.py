"""Lesson 02: the uncertainty of the prediction for a W scale and a time step,
``draw_prediction`` and the sliders ``prediction_explorer``."""

from __future__ import annotations

import numpy as np

from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_prediction", "prediction_explorer"]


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
