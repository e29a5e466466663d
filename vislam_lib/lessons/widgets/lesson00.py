"""Lesson 00: the gain against the noise ratio R/Q (``draw_gain``, ``gain_explorer``) and the
planar robot whose landmark ellipses shrink as it drives (``draw_planar_map``,
``planar_map_explorer``)."""

from __future__ import annotations

import numpy as np

from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_gain", "gain_explorer", "draw_planar_map",
           "planar_map_explorer"]


def draw_gain(z, truth, ratio: float = 1.0, q: float = 1.0):
    """The 1-D filter (random walk with process variance ``q`` per step, measurement
    variance ``R = ratio·q``) on the measurements ``z`` (T,) of ``truth`` (T,).

    Left: the steady-state gain against R/Q with the current ratio marked, and (inset) the
    gain of each step, from 1 at the first measurement until it settles. Right: the
    measurements, the truth and the filter's estimate with its ±2σ band. Returns the
    Figure; its right axes hold the line ``"estimate"``, its left the ``"gain per step"``."""
    import matplotlib.pyplot as plt

    from ...core.kalman import kf_1d

    z = np.asarray(z, dtype=float)
    est, var, gains = kf_1d(z, q, ratio * q)
    std = np.sqrt(var)
    ratios = np.logspace(-2, 3, 120)
    fig, (ax_k, ax_t) = plt.subplots(1, 2, figsize=(11, 4.0),
                                     gridspec_kw={"width_ratios": [1, 1.4]})
    steady = kf_1d(np.zeros((400, len(ratios))), 1.0, ratios)[2][-1]  # the gain settles
    figures.draw_gain_curve(ax_k, ratios, steady, ratio, gains[-1])
    inset = ax_k.inset_axes([0.1, 0.12, 0.42, 0.35])
    inset.plot(np.arange(len(gains)), gains, color="tab:red", lw=1.2, label="gain per step")
    inset.set_ylim(0, 1.05)
    inset.set_title("gain per step", fontsize=7)
    inset.tick_params(labelsize=6)
    t = np.arange(len(z))
    figures.plot_track_1d(t, z, truth, {"estimate": est}, {"estimate": std},
                          ax=ax_t, title=f"R/Q = {ratio:.3g}: K at the last step = {gains[-1]:.3f}")
    fig.tight_layout()
    return fig


def gain_explorer(z, truth, ratio: float = 1.0, q: float = 1.0, draw=None):
    """A log slider for R/Q (0.01 .. 1000) that redraws ``draw_gain(z, truth, ratio, q)`` on
    release. ``draw`` replaces the drawing callback (for tests). Returns an
    ``ipywidgets.VBox``: the slider, then the figure."""
    import ipywidgets as ipw

    controls = {"ratio": ipw.FloatLogSlider(value=float(ratio), base=10, min=-2, max=3,
                                            step=0.25, description="R / Q",
                                            continuous_update=False, readout_format=".3g")}

    def show(ratio):
        return redraw(draw, draw_gain, z, truth, ratio, q)

    return explorer_box(show, controls)


def draw_planar_map(drive, slam, step: int, dead_reckoning=None, nsigma: float = 2.0):
    """The planar SLAM run ``slam`` (``kalman.PlanarSlamResult``) of ``drive``
    (``planar_sim.PlanarDrive``) at ``step``: the scene from above with the landmark
    ellipses, and every landmark's standard deviation over time
    (``figures.plot_planar_slam``). Returns the Figure."""
    return figures.plot_planar_slam(drive, slam, step, dead_reckoning, nsigma)


def planar_map_explorer(drive, slam, dead_reckoning=None, step: int | None = None, draw=None):
    """A slider for the step (1 .. T, by 5) that redraws ``draw_planar_map`` on release.
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    T = len(slam.poses) - 1
    controls = {"step": ipw.IntSlider(value=int(T if step is None else step), min=1, max=T,
                                      step=5, description="step", continuous_update=False)}

    def show(step):
        return redraw(draw, draw_planar_map, drive, slam, step, dead_reckoning)

    return explorer_box(show, controls)
