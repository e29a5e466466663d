"""Lesson 03: the map over time, its landmark ellipses shrinking: ``draw_map_step`` and the
slider ``map_explorer``, over a ``MapHistory`` (``experiments.map_history.record_mapping``);
the two misprinted forms of ``dπ/dq`` against depth: ``dpi_dq_as_printed``,
``dpi_dq_without_leading``, ``draw_jacobian_depth`` and ``jacobian_depth_explorer``."""

from __future__ import annotations

import numpy as np

from ...core.camera import dpi_dq
from ...experiments.map_history import MapHistory
from ...experiments.projection_jacobian import jacobian_errors, pixel_shifts
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_map_step", "map_explorer", "dpi_dq_as_printed", "dpi_dq_without_leading",
           "JACOBIANS", "draw_jacobian_depth", "jacobian_depth_explorer"]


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


# ------------------------------------------------------------------ the misprinted dπ/dq
def dpi_dq_as_printed(q) -> np.ndarray:
    """WRONG, for teaching: ``dπ/dq`` as the report prints it, with ``-q₄/q₂`` in the last
    row instead of ``-q₄/q₃`` (erratum 1). (..., 4) -> (..., 4, 4)."""
    q = np.asarray(q, dtype=float)
    J = np.array(dpi_dq(q))
    J[..., 3, 2] = -q[..., 3] / (q[..., 1] * q[..., 2])  # (1/q₃)·(-q₄/q₂)
    return J


def dpi_dq_without_leading(q) -> np.ndarray:
    """WRONG, for teaching: ``dπ/dq`` without its leading factor ``1/q₃``, the most common
    bug of public solutions (erratum 1): ``q₃`` times the right Jacobian."""
    q = np.asarray(q, dtype=float)
    return q[..., 2, None, None] * dpi_dq(q)


JACOBIANS = {"dpi_dq (library)": dpi_dq, "report: -q4/q2": dpi_dq_as_printed,
             "without the leading 1/q3": dpi_dq_without_leading}
_JACOBIAN_COLORS = {"dpi_dq (library)": "tab:green", "report: -q4/q2": "tab:orange",
                    "without the leading 1/q3": "tab:red"}


def draw_jacobian_depth(K_s, depth: float = 12.0, y: float = 1.5, x: float = 2.0,
                        max_depth: float = 60.0, move: float = 0.02):
    """The three Jacobians of ``JACOBIANS`` for a point ``(x, y, depth)`` of the optical frame.

    Left: their relative error against finite differences of ``π`` for depths 1 ..
    ``max_depth`` m (log scale; one line each, labelled as in ``JACOBIANS``), the current
    depth marked. Right: the point moved by ``move·depth`` along each axis: its exact pixel
    shift and the first-order shift ``K_s J δq`` of each Jacobian (px, symmetric log scale).
    The titles give the errors at ``depth``. Returns the Figure."""
    import matplotlib.pyplot as plt

    depths = np.union1d(np.linspace(1.0, max_depth, 150), [y, depth])  # exact where q₃ = q₂
    errors = jacobian_errors(JACOBIANS, depths, x, y)
    here = jacobian_errors(JACOBIANS, [depth], x, y)
    exact, lin = pixel_shifts(JACOBIANS, K_s, depth, x, y, move)
    fig, (ax_e, ax_p) = plt.subplots(1, 2, figsize=(11.5, 4.2),
                                     gridspec_kw={"width_ratios": [1.15, 1]})
    for label, err in errors.items():
        ax_e.plot(depths, np.maximum(err, 1e-16), label=label, color=_JACOBIAN_COLORS[label])
        ax_e.plot([depth], [max(here[label][0], 1e-16)], "o", color=_JACOBIAN_COLORS[label])
    ax_e.axvline(depth, color="0.5", lw=0.8, ls="--")
    ax_e.set_yscale("log")
    ax_e.set_xlabel("depth q₃ (m)")
    ax_e.set_ylabel("‖J - J_fd‖ / ‖J_fd‖")
    ax_e.grid(alpha=0.3, which="both")
    ax_e.legend(fontsize=8, loc="lower right")
    ax_e.set_title(f"point ({x:g}, {y:g}, {depth:g}) m: relative error "
                   f"{here['report: -q4/q2'][0]:.2g} (report), "
                   f"{here['without the leading 1/q3'][0]:.3g} (no 1/q3)", fontsize=9)
    names = ["uL", "vL", "uR", "vR"]
    bars = {"exact": exact, **lin}
    width = 0.8 / len(bars)
    for i, (label, shift) in enumerate(bars.items()):
        ax_p.bar(np.arange(4) + (i - (len(bars) - 1) / 2) * width, shift, width, label=label,
                 color=_JACOBIAN_COLORS.get(label, "0.3"))
    ax_p.set_xticks(np.arange(4), names)
    ax_p.set_yscale("symlog", linthresh=1.0)
    ax_p.axhline(0.0, color="k", lw=0.6)
    ax_p.set_ylabel("pixel shift (px)")
    ax_p.grid(alpha=0.3, axis="y")
    top = max(np.abs(s).max() for s in bars.values())
    ax_p.set_ylim(-top * 3 if min(s.min() for s in bars.values()) < 0 else 0, top * 3)
    ax_p.legend(fontsize=7, loc="upper left", ncol=2)
    off = {label: abs(s[2] - exact[2]) for label, s in lin.items()}
    ax_p.set_title(f"moved {move * depth:.2g} m along x, y, z: uR off by "
                   f"{off['report: -q4/q2']:.2g} px (report), "
                   f"{off['without the leading 1/q3']:.3g} px (no 1/q3)", fontsize=9)
    fig.tight_layout()
    return fig


def jacobian_depth_explorer(K_s, depth: float = 12.0, y: float = 1.5, draw=None):
    """Sliders for the depth of the point (1 .. 60 m) and its height below the optical axis
    ``y`` (0.25 .. 3 m) that redraw ``draw_jacobian_depth(K_s, depth, y)`` on release.
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    controls = {
        "depth": ipw.FloatSlider(value=float(depth), min=1.0, max=60.0, step=0.5,
                                 description="depth (m)", continuous_update=False,
                                 readout_format=".1f", layout=ipw.Layout(width="50%")),
        "y": ipw.FloatSlider(value=float(y), min=0.25, max=3.0, step=0.25,
                             description="y (m)", continuous_update=False,
                             readout_format=".2f"),
    }

    def show(depth, y):
        return redraw(draw, draw_jacobian_depth, K_s, depth, y)

    return explorer_box(show, controls)
