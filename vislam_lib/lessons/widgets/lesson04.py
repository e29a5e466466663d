"""Lesson 04: SLAM under other noise models V and W, ``draw_slam_rerun`` and the sliders
``slam_noise_explorer``; the runs are ``experiments.slam_reruns.rerun_slam``. How long to keep
a landmark, ``draw_max_age`` and ``max_age_explorer``, over the precomputed runs of
``experiments.marginalization.max_age_sweep``."""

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

__all__ = ["draw_slam_rerun", "slam_noise_explorer", "draw_max_age", "max_age_explorer"]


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


# ------------------------------------------------------------------ the marginalization age
def _pick(runs, max_age):
    for run in runs:
        if run.max_age == max_age or run.label == str(max_age):
            return run
    raise ValueError(f"no run with max_age={max_age!r}; the sweep has "
                     f"{[r.label for r in runs]}")


def draw_max_age(runs, max_age=5):
    """The runs of ``experiments.marginalization.max_age_sweep`` (a list of ``WindowRun``),
    the one with ``max_age`` highlighted (an int or its label; None or ``"keep all"``: every
    landmark kept).

    Left: the ATE (line ``"ATE"``) and the map RMSE against max_age, and, on a second axis
    (log), the mean update time per step (line ``"update time"``). Right: the state size N
    over the drive for the chosen run (line ``"N, max_age=..."``) and for keeping every
    landmark, with that run's update time per step (ms, second axis). The title gives the
    chosen run's numbers. Returns the Figure."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    run = _pick(runs, max_age)
    x = np.arange(len(runs))
    labels = [r.label for r in runs]
    i = runs.index(run)
    fig, (ax_a, ax_n) = plt.subplots(1, 2, figsize=(11.5, 4.3))
    ax_a.plot(x, [r.ate for r in runs], "o-", color="tab:blue", label="ATE")
    ax_a.plot(x, [r.map_rmse for r in runs], "s--", color="tab:purple", ms=4,
              label="map RMSE")
    ax_a.plot([i], [run.ate], "o", ms=12, mfc="none", mec="k")
    ax_a.set_xticks(x, labels)
    ax_a.set_xlabel("max_age (steps without an observation before a landmark is dropped)")
    ax_a.set_ylabel("error (m)")
    ax_a.set_ylim(bottom=0)
    ax_a.grid(alpha=0.3)
    ax_t = ax_a.twinx()
    ax_t.plot(x, [r.ms_per_step for r in runs], "^-", color="tab:red", label="update time")
    ax_t.plot([i], [run.ms_per_step], "^", ms=12, mfc="none", mec="k")
    ax_t.set_yscale("log")
    ax_t.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax_t.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))
    ax_t.set_ylabel("mean update time per step (ms)", color="tab:red")
    lines = ax_a.get_lines()[:2] + ax_t.get_lines()[:1]
    ax_a.legend(lines, [ln.get_label() for ln in lines], fontsize=8, loc="upper center")
    steps = np.arange(len(run.state_size))
    keep = next((r for r in runs if r.max_age is None), None)
    if keep is not None and keep is not run:
        ax_n.plot(steps, keep.state_size, color="0.6", lw=1, label="N, keep all")
    ax_n.plot(steps, run.state_size, color="tab:blue", label=f"N, max_age={run.label}")
    ax_n.set_xlabel("step")
    ax_n.set_ylabel("state size N")
    ax_n.grid(alpha=0.3)
    ax_n.legend(fontsize=8, loc="upper left")
    ax_m = ax_n.twinx()
    ax_m.plot(steps, run.update_time * 1e3, ".", color="tab:red", ms=2, alpha=0.6)
    ax_m.set_ylabel("update time of the step (ms)", color="tab:red")
    ax_m.set_ylim(bottom=0)
    fig.suptitle(f"max_age = {run.label}: ATE {run.ate:.3f} m, map RMSE {run.map_rmse:.2f} m, "
                 f"{run.reinitialized} landmarks re-initialized, largest N = {run.max_state}, "
                 f"{run.ms_per_step:.2f} ms per update", fontsize=10)
    fig.tight_layout()
    return fig


def max_age_explorer(runs, max_age=5, draw=None):
    """A slider over the ``max_age`` values of the precomputed ``runs`` (a ``max_age_sweep``),
    by their labels ("1", ..., "keep all"), that redraws ``draw_max_age(runs, label)`` on
    release. ``draw`` replaces the drawing callback (for tests). Returns an
    ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    controls = {"max_age": ipw.SelectionSlider(options=[r.label for r in runs],
                                               value=_pick(runs, max_age).label,
                                               description="max_age", continuous_update=False,
                                               layout=ipw.Layout(width="50%"))}

    def show(max_age):
        return redraw(draw, draw_max_age, runs, max_age)

    return explorer_box(show, controls)
