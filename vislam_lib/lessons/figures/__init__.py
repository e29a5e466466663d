"""Figures for the lessons (matplotlib, PNG): they draw, and compute nothing of their own.

One module per lesson or topic, in lesson order (add a module, or a section at the end of
one, for a new topic):

- :mod:`.planar` (lesson 00): 1-D tracks, Gaussians, the gain, planar SLAM from above.
- :mod:`.frames` (lesson 01): 3-D frames and screws.
- :mod:`.trajectories` (lessons 02-05, ``vislam run``): trajectories from above, errors
  against their uncertainty over time, NEES.
- :mod:`.maps` (lesson 03): landmark maps and their uncertainty, errors against depth.
- :mod:`.cost` (lesson 04): the cost of a joint EKF update.
- :mod:`.consistency` (lesson 05): ANEES sweeps, errors against σ, NIS histograms.
- :mod:`.real_data` (lesson 06): altitude and a gyro-bias estimate.
- :mod:`.optimum` (lesson 07): estimators side by side, the stereo depth against its
  Gaussian, the first-sighting Jacobian error.

Every public name is importable from here (``figures.plot_topdown``). Every ``draw_*``
function takes the axes to draw on and returns the artists it added, so that lessons and
tests can inspect what was drawn. The widgets (:mod:`vislam_lib.lessons.widgets`) and
``vislam run`` (``cli/run_job.py``, for ``save_run_figure``) import this package.
"""

# each part names its public names once, in its __all__; this package re-exports them all
from . import consistency, cost, frames, maps, optimum, planar, real_data, trajectories
from .consistency import *  # noqa: F403
from .cost import *  # noqa: F403
from .frames import *  # noqa: F403
from .maps import *  # noqa: F403
from .optimum import *  # noqa: F403
from .planar import *  # noqa: F403
from .real_data import *  # noqa: F403
from .trajectories import *  # noqa: F403

__all__ = [*planar.__all__, *frames.__all__, *trajectories.__all__, *maps.__all__,
           *cost.__all__, *consistency.__all__, *real_data.__all__,
           *optimum.__all__]  # lesson order
