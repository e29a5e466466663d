"""Lesson 06: tuning the gyro-bias state, ``draw_bias_filter`` and the sliders
``bias_explorer`` (the runs are ``experiments.slam_reruns.rerun_bias_filter``); the pixel
noise told to the filter against the gate and the NIS on heavy-tailed pixels,
``draw_pixel_noise`` and ``pixel_noise_explorer`` (precomputed runs,
``experiments.pixel_noise.sigma_px_sweep``)."""

from __future__ import annotations

from functools import partial

import numpy as np

from ...core.metrics import nis_gate
from ...experiments.slam_reruns import rerun_bias_filter
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_bias_filter", "bias_explorer", "draw_pixel_noise", "pixel_noise_explorer"]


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


def draw_pixel_noise(sweep: dict, sigma_px: float):
    """The runs of ``sweep`` ({σ_px: ``pixel_noise.NoiseRun``}, as ``sigma_px_sweep``
    returns) against the σ_px told to the filter: the share the gate accepts (against 90 %),
    the mean NIS of the accepted residuals (against 4), each with the run at ``sigma_px``
    ringed, and that run's NIS histogram against χ²₄ truncated at the 95 % gate. The title
    gives that run's acceptance, mean NIS and ATE. Returns the Figure; its first two axes
    hold the lines ``"gate accepts"`` and ``"mean NIS"``."""
    import matplotlib.pyplot as plt

    sigmas = np.array(sorted(sweep), dtype=float)
    run = sweep[float(sigmas[np.argmin(np.abs(sigmas - sigma_px))])]
    runs = [sweep[s] for s in sigmas]
    fig, (ax_a, ax_n, ax_h) = plt.subplots(1, 3, figsize=(13, 3.8))
    figures.draw_against_sigma_px(ax_a, sigmas, [r.gate_accept_share for r in runs], 0.90,
                                  run.sigma_px, label="gate accepts", target_label="90 %")
    ax_a.set_ylabel("share of tested observations accepted")
    ax_a.legend(fontsize=8, loc="lower right")
    figures.draw_against_sigma_px(ax_n, sigmas, [r.mean_nis for r in runs], 4.0, run.sigma_px,
                                  label="mean NIS", target_label="4 (consistent)",
                                  color="tab:orange")
    ax_n.set_ylabel("mean NIS of the accepted residuals")
    ax_n.legend(fontsize=8, loc="upper right")
    gate = nis_gate(4)
    bins = np.linspace(0.0, gate, 41)
    counts, _ = np.histogram(run.nis, bins=bins)
    figures.plot_nis_histogram(counts, bins, dof=4, gate=gate, ax=ax_h,
                               title=f"NIS at σ_px = {run.sigma_px:g} px")
    head = (f"σ_px = {run.sigma_px:g} px told to the filter: gate accepts "
            f"{run.gate_accept_share:.1%}, mean NIS {run.mean_nis:.2f}")
    if run.ate is not None:
        head += f", ATE {run.ate:.2f} m"
    fig.suptitle(head, fontsize=10)
    fig.tight_layout()
    return fig


def pixel_noise_explorer(sweep: dict, sigma_px: float | None = None, draw=None):
    """A slider over the σ_px of the precomputed runs ``sweep`` (``sigma_px_sweep``; default:
    the smallest) that redraws ``draw_pixel_noise(sweep, sigma_px)`` on release; nothing is
    run when it moves. ``draw`` replaces the drawing callback (for tests). Returns an
    ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    sigmas = sorted(float(s) for s in sweep)
    value = sigmas[0] if sigma_px is None else min(sigmas, key=lambda s: abs(s - sigma_px))
    controls = {"sigma_px": ipw.SelectionSlider(options=[(f"{s:g}", s) for s in sigmas],
                                                value=value, description="σ_px (px)",
                                                continuous_update=False)}

    def show(sigma_px):
        return redraw(draw, draw_pixel_noise, sweep, sigma_px)

    return explorer_box(show, controls)
