"""The map against ground truth, and the figures that judge SLAM without ground truth.

- :func:`map_rmse`: RMSE of the estimated landmarks against the true ones;
- :func:`plane_residual` and :func:`altitude_ranges`: how flat the drive is, as estimated
  (a car in a flat city stays within a few metres of a plane);
- :func:`real_data_figures`: the filter's own figures on real data (CONTRIBUTING.md §7):
  mean NIS, the gate's acceptance, the altitude range, the reprojection error.
"""

from __future__ import annotations

import numpy as np

from .checks import MetricsError

__all__ = ["map_rmse", "plane_residual", "altitude_ranges", "real_data_figures"]


def map_rmse(landmarks, gt_landmarks, mask=None) -> float:
    """RMSE (m) of the estimated landmarks (M, 3) against ground truth, over those estimated
    (finite; or over ``mask`` (M,) bool). NaN when there is none."""
    ok = np.isfinite(landmarks[:, 0]) if mask is None else mask
    if not ok.any():
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((landmarks[ok] - gt_landmarks[ok]) ** 2, axis=1))))


def plane_residual(p) -> np.ndarray:
    """(T,) world z of positions p (T, 3) minus their least-squares plane ``a x + b y + c``."""
    A = np.c_[p[:, 0], p[:, 1], np.ones(len(p))]
    coef = np.linalg.lstsq(A, p[:, 2], rcond=None)[0]
    return p[:, 2] - A @ coef


def altitude_ranges(poses) -> tuple[float, float]:
    """``(raw, flat)`` for (T, 4, 4) world_T_imu poses: the range (m) of the world z of the
    positions, and the same after removing their least-squares plane ``z ≈ a x + b y + c``.
    The world frame of a course file is the first IMU frame, which need not be level: a
    constant tilt of a few degrees adds tens of metres to ``raw`` over a kilometre and
    nothing to ``flat``."""
    poses = np.asarray(poses, dtype=float)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) < 3:
        raise MetricsError(f"altitude_ranges: expected poses of shape (T >= 3, 4, 4), got "
                           f"{poses.shape}")
    p = poses[:, :3, 3]
    return float(np.ptp(p[:, 2])), float(np.ptp(plane_residual(p)))


def real_data_figures(result) -> dict:
    """The figures that judge SLAM where there is no ground truth (CONTRIBUTING.md §7), from a
    ``SlamResult``: ``mean_nis`` of the accepted residuals, ``gate_accept_share`` of the tested
    observations, ``altitude_range_m`` (the raw range of :func:`altitude_ranges`, as
    estimated) and ``median_reprojection_px`` after the update."""
    s = result.stats
    tested = s["accepted"] + s["rejected_gate"]
    return {
        "mean_nis": float(np.mean(result.nis)) if len(result.nis) else float("nan"),
        "gate_accept_share": float(s["accepted"] / tested) if tested else float("nan"),
        "altitude_range_m": altitude_ranges(result.poses)[0],
        "median_reprojection_px": float(np.median(result.reprojection))
        if len(result.reprojection) else float("nan"),
    }
