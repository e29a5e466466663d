"""Lesson 06: tuning the gyro-bias state, ``draw_bias_filter`` and the sliders
``bias_explorer``; the runs are ``experiments.slam_reruns.rerun_bias_filter``."""

from __future__ import annotations

from functools import partial

from ...experiments.slam_reruns import rerun_bias_filter
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_bias_filter", "bias_explorer"]


def draw_bias_filter(ds, bias_walk: float = 1e-4, bias_prior_std: float = 0.015,
                     truth=None, sigma_px: float | None = None):
    """``rerun_bias_filter(ds, bias_walk, bias_prior_std, sigma_px)`` drawn: SLAM with a
    gyro-bias state (random walk ``bias_walk`` rad/s/√s, prior std ``bias_prior_std`` rad/s)
    on ``ds``, its bias estimate (mrad/s, ±2σ) against ``truth`` (3,) rad/s. The title
    gives the ATE against ground truth and the gate's acceptance. Returns the Figure; a
    filter that breaks down is drawn as its message."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7, 5.5))
    axes = fig.subplots(3, 1, sharex=True)
    try:
        run = rerun_bias_filter(ds, bias_walk, bias_prior_std, sigma_px)
    except ArithmeticError as err:
        axes[0].text(0.5, 0.5, f"the filter stopped: {err}", ha="center", wrap=True,
                     transform=axes[0].transAxes)
        return fig
    r = run.result
    t = ds.time_stamps - ds.time_stamps[0]
    figures.plot_bias_estimate(t, r.gyro_bias, r.gyro_bias_std, truth=truth, axes=axes)
    head = (f"bias walk {bias_walk:.1e} rad/s/√s, prior {1e3 * bias_prior_std:.1f} mrad/s: "
            f"gate accepts {run.gate_accept_share:.1%}")
    if run.ate is not None:
        head += f", ATE {run.ate:.2f} m"
    fig.suptitle(head, fontsize=9)
    return fig


def bias_explorer(ds, truth=None, bias_walk: float = 1e-4, bias_prior_std: float = 0.015,
                  draw=None):
    """Log sliders for the bias random walk (1e-6 .. 1e-2 rad/s/√s) and its prior std
    (0.1 .. 100 mrad/s) that re-run ``draw_bias_filter`` on release (keep ``ds`` small).
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    controls = {
        "bias_walk": ipw.FloatLogSlider(value=float(bias_walk), base=10, min=-6, max=-2,
                                        step=0.25, description="bias walk",
                                        continuous_update=False, readout_format=".1e"),
        "bias_prior_std": ipw.FloatLogSlider(value=float(bias_prior_std), base=10, min=-4,
                                             max=-1, step=0.25, description="bias prior",
                                             continuous_update=False, readout_format=".1e"),
    }

    def show(bias_walk, bias_prior_std):
        return redraw(draw, partial(draw_bias_filter, truth=truth), ds, bias_walk,
                      bias_prior_std)

    return explorer_box(show, controls)
