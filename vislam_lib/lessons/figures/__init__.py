"""Figures for the lessons (matplotlib, PNG): they draw, and compute nothing of their own.

One module per lesson or topic, in lesson order (add a module, or a section at the end of
one, for a new topic):

- :mod:`.frames` (lesson 01): 3-D frames and screws.
- :mod:`.trajectories` (lessons 02-05, ``vislam run``): trajectories from above, errors
  against their uncertainty over time, NEES.
- :mod:`.maps` (lesson 03): landmark maps and their uncertainty, errors against depth.
- :mod:`.cost` (lesson 04): the cost of a joint EKF update.
- :mod:`.consistency` (lesson 05): ANEES sweeps, errors against σ, NIS histograms.
- :mod:`.real_data` (lesson 06): altitude and a gyro-bias estimate.

Every public name is importable from here (``figures.plot_topdown``). Every ``draw_*``
function takes the axes to draw on and returns the artists it added, so that lessons and
tests can inspect what was drawn. The widgets (:mod:`vislam_lib.lessons.widgets`) and
``vislam run`` (``cli/run_job.py``, for ``save_run_figure``) import this package.
"""

from .consistency import draw_rms_error_vs_sigma, plot_anees_sweep, plot_nis_histogram
from .cost import plot_update_cost
from .frames import (
    FRAME_COLORS,
    ScrewAxis,
    axes_3d,
    draw_frame,
    draw_screw,
    screw_axis,
    screw_path,
    set_equal_3d,
)
from .maps import (
    MAP_CMAP,
    LandmarkEllipses,
    draw_landmark_ellipses,
    ellipse_axes,
    plot_error_vs_depth,
    plot_landmark_map,
    window_mask,
)
from .real_data import draw_bias_estimate, plot_altitude, plot_bias_estimate
from .trajectories import (
    AXIS_COLORS,
    TRAJECTORY_STYLES,
    draw_ellipse_2d,
    draw_error_band,
    draw_nees,
    draw_trajectory_2d,
    plot_nees,
    plot_position_error,
    plot_topdown,
    save_run_figure,
)

__all__ = [
    # lesson 01: frames and screws
    "FRAME_COLORS",
    "axes_3d",
    "draw_frame",
    "ScrewAxis",
    "screw_axis",
    "screw_path",
    "draw_screw",
    "set_equal_3d",
    # lessons 02-05: trajectories from above, errors over time
    "TRAJECTORY_STYLES",
    "draw_ellipse_2d",
    "draw_trajectory_2d",
    "plot_topdown",
    "save_run_figure",
    "AXIS_COLORS",
    "draw_error_band",
    "plot_position_error",
    "draw_nees",
    "plot_nees",
    # lesson 03: landmark maps
    "MAP_CMAP",
    "ellipse_axes",
    "window_mask",
    "LandmarkEllipses",
    "draw_landmark_ellipses",
    "plot_landmark_map",
    "plot_error_vs_depth",
    # lesson 04: the cost of an update
    "plot_update_cost",
    # lesson 05: consistency
    "plot_anees_sweep",
    "draw_rms_error_vs_sigma",
    "plot_nis_histogram",
    # lesson 06: real data
    "plot_altitude",
    "draw_bias_estimate",
    "plot_bias_estimate",
]
