"""Lesson 04: SLAM under other noise models V and W, ``draw_slam_rerun`` and the sliders
``slam_noise_explorer``; the runs are ``experiments.slam_reruns.rerun_slam``."""

from __future__ import annotations

import numpy as np

from ...experiments.slam_reruns import (
    dead_reckoning_from_truth,
    position_errors,
    rerun_slam,
    scaled_noise,
)
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_slam_rerun", "slam_noise_explorer"]


def draw_slam_rerun(ds, sigma_px: float = 1.0, v_scale: float = 1.0, w_scale: float = 1.0):
    """``rerun_slam(ds, ...)`` drawn: left, ground truth, dead reckoning and SLAM from above
    with SLAM's 2σ position ellipses and its map; right, the position error (m, no alignment:
    both start at the true pose) of dead reckoning and SLAM per step. The title gives both
    ATEs and the filter's mean NIS. Returns the Figure; its left axes hold the line
    ``"SLAM"`` (absent, and the error in the title, if the filter broke down)."""
    import matplotlib.pyplot as plt

    from ...core.errors import FilterHealthError

    sv, sw = scaled_noise(ds, v_scale, w_scale)
    fig, (ax_map, ax_err) = plt.subplots(1, 2, figsize=(11, 4.6),
                                         gridspec_kw={"width_ratios": [1.2, 1]})
    steps = np.arange(ds.n_steps)
    gt = ds.gt_poses
    try:
        run = rerun_slam(ds, sigma_px, v_scale, w_scale)
    except FilterHealthError as err:
        dr = dead_reckoning_from_truth(ds)
        figures.plot_topdown({"ground truth": gt, "dead reckoning": dr}, ax=ax_map)
        ax_err.plot(steps, position_errors(dr, gt), label="dead reckoning",
                    **figures.TRAJECTORY_STYLES["dead reckoning"])
        ax_map.set_title(f"the filter broke down: {err}"[:90], fontsize=9, color="tab:red")
    else:
        res = run.result
        figures.plot_topdown({"ground truth": gt, "dead reckoning": run.dead_reckoning,
                              "SLAM": res.poses}, covs={"SLAM": res.pose_covs},
                             landmarks=res.landmarks, ax=ax_map)
        for label, poses in (("dead reckoning", run.dead_reckoning), ("SLAM", res.poses)):
            ax_err.plot(steps, position_errors(poses, gt), label=label,
                        **figures.TRAJECTORY_STYLES[label])
        ax_map.set_title(f"ATE: SLAM {run.ate_slam:.2f} m, dead reckoning "
                         f"{run.ate_dead_reckoning:.2f} m;  mean NIS {run.mean_nis:.1f} (4 if "
                         "consistent)", fontsize=9)
    ax_err.set_xlabel("step")
    ax_err.set_ylabel("position error (m)")
    ax_err.grid(alpha=0.3)
    ax_err.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"V = ({sigma_px:.3g} px)² I,  W = τ² diag(({sv:.3g} m/s)² I, "
                 f"({sw:.3g} rad/s)² I)", fontsize=11)
    fig.tight_layout()
    return fig


def slam_noise_explorer(ds, sigma_px: float = 1.0, v_scale: float = 1.0,
                        w_scale: float = 1.0, draw=None):
    """Sliders for the pixel noise σ_px (0.25 .. 4 px) and the scales of σ_v and σ_ω
    (log, 0.1 .. 10 times the dataset's values) that re-run SLAM on ``ds`` and redraw
    ``draw_slam_rerun`` on release (keep ``ds`` small: a subsample of a lesson dataset).
    ``draw`` replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    def log_slider(value, description):
        return ipw.FloatLogSlider(value=float(value), base=10, min=-1, max=1, step=0.1,
                                  description=description, continuous_update=False,
                                  readout_format=".2g")

    controls = {
        "sigma_px": ipw.FloatSlider(value=float(sigma_px), min=0.25, max=4.0, step=0.25,
                                    description="σ_px", continuous_update=False,
                                    readout_format=".2f"),
        "v_scale": log_slider(v_scale, "σ_v ×"),
        "w_scale": log_slider(w_scale, "σ_ω ×"),
    }

    def show(sigma_px, v_scale, w_scale):
        return redraw(draw, draw_slam_rerun, ds, sigma_px, v_scale, w_scale)

    return explorer_box(show, controls)
