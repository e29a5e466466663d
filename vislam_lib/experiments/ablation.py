"""Lesson 06's ablation: which change buys what on a drive without ground truth.

(Filled in below.) :func:`student_t_pixels` makes a simulated drive's pixel noise
heavy-tailed in the way the robust update models it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.camera import stereo_matrix
from ..core.lie import inv_se3
from ..data.sim_scene import project

__all__ = ["student_t_pixels"]


def _true_pixels(ds) -> np.ndarray:
    """(n, 4) noise-free pixels of every observation row of a simulated drive."""
    if ds.gt_poses is None or ds.gt_landmarks is None:
        raise ValueError(f"{ds.name}: expected a simulated drive with gt_poses and "
                         "gt_landmarks")
    E = np.asarray((ds.meta or {}).get("true_imu_T_cam", ds.imu_T_cam), dtype=float)
    cam_T_world = inv_se3(E) @ inv_se3(ds.gt_poses)
    z, _ = project(cam_T_world, ds.obs_step, ds.gt_landmarks[ds.obs_landmark],
                   stereo_matrix(ds.K, ds.b))
    return z


def student_t_pixels(ds, dof: float, seed: int = 0):
    """A copy of a simulated drive whose pixel noise is a multivariate Student-t with ``dof``
    degrees of freedom and scale σ_px (the simulator's Gaussian σ): the error of each
    observation ``e`` becomes ``e √(ν/g)`` with ``g ~ χ²_ν`` (one draw per observation, a
    Gaussian scale mixture). Wrong associations (``gt_outlier``) are left as they are.
    ``meta["pixel_noise"]`` records the model."""
    if not (np.isfinite(dof) and dof > 0):
        raise ValueError(f"student_t_pixels: dof must be a finite number > 0, got {dof}")
    z_true = _true_pixels(ds)
    g = np.random.default_rng(seed).chisquare(dof, len(z_true))
    scale = np.sqrt(dof / g)
    if ds.gt_outlier is not None:
        scale[np.asarray(ds.gt_outlier, bool)] = 1.0
    z = z_true + (ds.obs_z - z_true) * scale[:, None]
    meta = {**ds.meta, "pixel_noise": {"model": "student-t", "dof": float(dof),
                                       "scale_px": float(ds.meta.get("sigma_px", np.nan)),
                                       "seed": int(seed)}}
    return replace(ds, obs_z=z, meta=meta)
