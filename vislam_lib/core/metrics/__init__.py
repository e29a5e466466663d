"""How good an estimate is (CONTRIBUTING.md §4), in three parts:

- :mod:`.trajectory`: accuracy against ground truth, as evo and the KITTI devkit compute it:
  ``umeyama``, ``align_trajectory``, ``ate``, ``rpe_pairs``, ``rpe``,
  ``kitti_segment_errors``, ``associate``, ``evaluate``;
- :mod:`.consistency`: whether the filter's covariance is honest: ``pose_error``, ``nees``,
  ``nis``, ``anees``, the χ² bands ``nees_band`` and ``nis_gate`` (``GATE_CHI2_4``),
  ``mahalanobis_sq``, ``truncated_chi2_pdf``;
- :mod:`.maps`: the map against ground truth (``map_rmse``) and the figures that judge SLAM
  without it: ``plane_residual``, ``altitude_ranges``, ``real_data_figures``.

Every name is importable from here (``from vislam_lib.core.metrics import ate``). All errors
of the user's input raise :class:`MetricsError` (a ValueError); :func:`check_poses` and
:func:`check_pose_pair` are the checks of a pose array the metrics share.
"""

# each part names its public names once, in its __all__; this package re-exports them all
from . import checks, consistency, maps, trajectory
from .checks import *  # noqa: F403
from .consistency import *  # noqa: F403
from .maps import *  # noqa: F403
from .trajectory import *  # noqa: F403

__all__ = [*checks.__all__, *trajectory.__all__, *consistency.__all__, *maps.__all__]
