"""Interactive figures for the lessons (ipywidgets), built on :mod:`vislam_lib.lessons.figures`.

Each widget is two functions: a pure drawing function (``draw_*``, returns a matplotlib
Figure; tested without a kernel) and a builder (``*_explorer``) that wires sliders to it.
Sliders use ``continuous_update=False``: the figure is redrawn when a slider is released.
Widgets draw only: what they show is computed in ``core`` and ``experiments`` (the map's
history in ``experiments.map_history``, the SLAM re-runs in ``experiments.slam_reruns``).

One module per lesson, in lesson order:

- :mod:`.lesson00`: the gain against the noise ratio, ``draw_gain``, ``gain_explorer``; the
  planar robot's shrinking landmark ellipses, ``draw_planar_map``, ``planar_map_explorer``.
- :mod:`.lesson01`: twists and screws, ``draw_twist``, ``twist_explorer``.
- :mod:`.lesson02`: the uncertainty of the prediction, ``draw_prediction``,
  ``prediction_explorer``.
- :mod:`.lesson03`: the map over time, ``draw_map_step``, ``map_explorer``.
- :mod:`.lesson04`: SLAM under other noise models, ``draw_slam_rerun``, ``slam_noise_explorer``.
- :mod:`.lesson05`: the single Monte Carlo runs behind an ANEES, ``NEES_BLOCKS``,
  ``draw_nees_runs``, ``nees_explorer``.
- :mod:`.lesson06`: tuning the gyro-bias state, ``draw_bias_filter``, ``bias_explorer``.
"""

from .lesson00 import draw_gain, draw_planar_map, gain_explorer, planar_map_explorer
from .lesson01 import draw_twist, twist_explorer
from .lesson02 import draw_prediction, prediction_explorer
from .lesson03 import draw_map_step, map_explorer
from .lesson04 import draw_slam_rerun, slam_noise_explorer
from .lesson05 import NEES_BLOCKS, draw_nees_runs, nees_explorer
from .lesson06 import bias_explorer, draw_bias_filter

__all__ = [
    "draw_gain",
    "gain_explorer",
    "draw_planar_map",
    "planar_map_explorer",
    "draw_twist",
    "twist_explorer",
    "draw_prediction",
    "prediction_explorer",
    "draw_map_step",
    "map_explorer",
    "draw_slam_rerun",
    "slam_noise_explorer",
    "NEES_BLOCKS",
    "draw_nees_runs",
    "nees_explorer",
    "draw_bias_filter",
    "bias_explorer",
]
