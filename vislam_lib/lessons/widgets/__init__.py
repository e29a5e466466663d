"""Interactive figures for the lessons (ipywidgets), built on :mod:`vislam_lib.lessons.figures`.

Each widget is two functions: a pure drawing function (``draw_*``, returns a matplotlib
Figure; tested without a kernel) and a builder (``*_explorer``) that wires sliders to it.
Sliders use ``continuous_update=False``: the figure is redrawn when a slider is released.
Widgets draw only: what they show is computed in ``core`` and ``experiments`` (the map's
history in ``experiments.map_history``, the SLAM re-runs in ``experiments.slam_reruns``).

One module per lesson, in lesson order:

- :mod:`.lesson00`: the gain against the noise ratio, ``draw_gain``, ``gain_explorer``; the
  planar robot's shrinking landmark ellipses, ``draw_planar_map``, ``planar_map_explorer``.
- :mod:`.lesson01`: twists and screws, ``draw_twist``, ``twist_explorer``; one twist on the
  right and on the left of a pose, ``draw_perturbation``, ``perturbation_explorer``.
- :mod:`.lesson02`: the uncertainty of the prediction, ``draw_prediction``,
  ``prediction_explorer``; how the position std grows with time, ``draw_growth``,
  ``growth_explorer``.
- :mod:`.lesson03`: the map over time, ``draw_map_step``, ``map_explorer``; the misprinted
  ``dπ/dq`` against depth, ``dpi_dq_as_printed``, ``dpi_dq_without_leading``,
  ``draw_jacobian_depth``, ``jacobian_depth_explorer``.
- :mod:`.lesson04`: SLAM under other noise models, ``draw_slam_rerun``, ``slam_noise_explorer``;
  the marginalization age against the ATE and the update time, ``draw_max_age``,
  ``max_age_explorer``.
- :mod:`.lesson05`: the single Monte Carlo runs behind an ANEES, ``NEES_BLOCKS``,
  ``draw_nees_runs``, ``nees_explorer``; the ANEES band against the number of runs,
  ``BAND_RUNS``, ``draw_anees_band``, ``anees_band_explorer``.
- :mod:`.lesson06`: tuning the gyro-bias state, ``draw_bias_filter``, ``bias_explorer``; the
  pixel noise against the gate and the NIS, ``draw_pixel_noise``, ``pixel_noise_explorer``.
- :mod:`.lesson07`: the smoother's lag against the filter and the batch, ``draw_lag``,
  ``lag_explorer``.
"""

from .lesson00 import draw_gain, draw_planar_map, gain_explorer, planar_map_explorer
from .lesson01 import draw_perturbation, draw_twist, perturbation_explorer, twist_explorer
from .lesson02 import draw_growth, draw_prediction, growth_explorer, prediction_explorer
from .lesson03 import (
    dpi_dq_as_printed,
    dpi_dq_without_leading,
    draw_jacobian_depth,
    draw_map_step,
    jacobian_depth_explorer,
    map_explorer,
)
from .lesson04 import draw_max_age, draw_slam_rerun, max_age_explorer, slam_noise_explorer
from .lesson05 import (
    BAND_RUNS,
    NEES_BLOCKS,
    anees_band_explorer,
    draw_anees_band,
    draw_nees_runs,
    nees_explorer,
)
from .lesson06 import bias_explorer, draw_bias_filter, draw_pixel_noise, pixel_noise_explorer
from .lesson07 import draw_lag, lag_explorer

__all__ = [
    "draw_gain",
    "gain_explorer",
    "draw_planar_map",
    "planar_map_explorer",
    "draw_twist",
    "twist_explorer",
    "draw_perturbation",
    "perturbation_explorer",
    "draw_prediction",
    "prediction_explorer",
    "draw_growth",
    "growth_explorer",
    "draw_map_step",
    "map_explorer",
    "dpi_dq_as_printed",
    "dpi_dq_without_leading",
    "draw_jacobian_depth",
    "jacobian_depth_explorer",
    "draw_slam_rerun",
    "slam_noise_explorer",
    "draw_max_age",
    "max_age_explorer",
    "NEES_BLOCKS",
    "draw_nees_runs",
    "nees_explorer",
    "BAND_RUNS",
    "draw_anees_band",
    "anees_band_explorer",
    "draw_bias_filter",
    "bias_explorer",
    "draw_pixel_noise",
    "pixel_noise_explorer",
    "draw_lag",
    "lag_explorer",
]
