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

from .checks import MetricsError, check_pose_pair, check_poses
from .consistency import (
    GATE_CHI2_4,
    anees,
    mahalanobis_sq,
    nees,
    nees_band,
    nis,
    nis_gate,
    pose_error,
    truncated_chi2_pdf,
)
from .maps import altitude_ranges, map_rmse, plane_residual, real_data_figures
from .trajectory import (
    KITTI_LENGTHS,
    ATEResult,
    ErrorStats,
    Evaluation,
    KittiResult,
    RPEResult,
    align_trajectory,
    associate,
    ate,
    evaluate,
    kitti_segment_errors,
    rpe,
    rpe_pairs,
    umeyama,
)

__all__ = [
    # checks
    "MetricsError",
    "check_poses",
    "check_pose_pair",
    # trajectory accuracy
    "KITTI_LENGTHS",
    "ErrorStats",
    "ATEResult",
    "RPEResult",
    "KittiResult",
    "umeyama",
    "align_trajectory",
    "ate",
    "rpe_pairs",
    "rpe",
    "kitti_segment_errors",
    "associate",
    "Evaluation",
    "evaluate",
    # consistency
    "GATE_CHI2_4",
    "mahalanobis_sq",
    "pose_error",
    "nees",
    "nis",
    "anees",
    "nees_band",
    "nis_gate",
    "truncated_chi2_pdf",
    # maps and flatness
    "map_rmse",
    "plane_residual",
    "altitude_ranges",
    "real_data_figures",
]
