"""Lesson 03: the map over time, its landmark ellipses shrinking: ``draw_map_step`` and the
slider ``map_explorer``, over a ``MapHistory`` (``experiments.map_history.record_mapping``)."""

from __future__ import annotations

import numpy as np

from ...experiments.map_history import MapHistory
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_map_step", "map_explorer"]


def draw_map_step(history: MapHistory, step: int, half_width: float = 40.0,
                  nsigma: float = 2.0, vmax: float = 2.0, figsize=(7.5, 6)):
    """The map at the end of ``step``, from above, in a window of ``±half_width`` m ahead of
    the vehicle: each landmark initialized so far as its ``nsigma`` x-y ellipse, coloured by
    its error against ground truth (0 .. ``vmax`` m; green without ground truth), the ones
    observed at this step drawn thicker; the trajectory up to the step. Returns the Figure;
    its axes hold the collection ``"landmark ellipses"`` (the window's landmarks in index
    order) and the title gives their count and median ellipse width."""
    import matplotlib.pyplot as plt

    ids, means, covs, _ = history.state_at(step)
    T = history.poses[step]
    heading = T[:2, 0] / max(np.linalg.norm(T[:2, 0]), 1e-12)
    center = T[:2, 3] + 0.5 * half_width * heading  # the camera looks ahead
    errors = history.landmark_errors(ids, means)
    seen = np.isin(ids, history.used_at(step))
    trajs = {}
    if history.gt_poses is not None and not np.array_equal(history.gt_poses, history.poses):
        trajs["ground truth"] = history.gt_poses[: step + 1]
    trajs["estimate" if trajs else "ground truth"] = history.poses[: step + 1]
    fig, ax = plt.subplots(figsize=figsize)
    sel = figures.window_mask(means, center, half_width)
    width, _, _ = figures.ellipse_axes(covs[sel], nsigma) if sel.any() else (np.zeros(1),) * 3
    figures.plot_landmark_map(means, covs, errors, trajs, center=center, half_width=half_width,
                              nsigma=nsigma, vmax=vmax, highlight=seen, ax=ax,
                              title=f"step {step}: {int(sel.sum())} landmarks in view "
                                    f"({int((seen & sel).sum())} seen now), median "
                                    f"{nsigma:g}σ ellipse {np.median(width):.2f} m")
    ax.plot(*T[:2, 3], marker=(3, 0, np.degrees(np.arctan2(heading[1], heading[0])) - 90),
            color="tab:red", ms=12, ls="none", label="vehicle")
    fig.tight_layout()
    return fig


def map_explorer(history: MapHistory, step: int = 100, half_width: float = 40.0, draw=None):
    """A slider over the steps (and one for the window's half width, 10 .. 150 m) that
    redraws ``draw_map_step(history, step, half_width)`` on release. ``draw`` replaces the
    drawing callback (for tests). Returns an ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw

    controls = {
        "step": ipw.IntSlider(value=int(step), min=0, max=history.n_steps - 1, step=1,
                              description="step", continuous_update=False,
                              layout=ipw.Layout(width="60%")),
        "half_width": ipw.FloatSlider(value=float(half_width), min=10.0, max=150.0, step=5.0,
                                      description="window ±m", continuous_update=False,
                                      readout_format=".0f"),
    }

    def show(step, half_width):
        return redraw(draw, draw_map_step, history, step, half_width)

    return explorer_box(show, controls)
