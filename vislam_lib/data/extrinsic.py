"""The extrinsic check: which reading of a stored ``imu_T_cam`` makes a file self-consistent.

A course file stores the extrinsic ``imu_T_cam`` (left optical frame -> IMU). Three readings
of an .npz file's are tested (:data:`NPZ_READINGS`): as stored, with the flip
``diag(1,-1,-1,1)`` on the IMU side, or on the camera side; the newest year's .npy files store
IMU -> camera transforms whose camera frame may be the optical one or a body-like frame
(x forward, y left, z up) that needs the camera-to-optical rotation (:data:`NPY_READINGS`:
raw or "optical"). For each, every landmark seen at two consecutive steps is
triangulated at the first, moved with the measured twist and reprojected at the second; the
reading with the smallest median frame-to-frame error wins. The course's real 03 file needs
``diag(1,-1,-1,1) @ imu_T_cam`` (CONTRIBUTING.md §2).
"""

from __future__ import annotations

import numpy as np

from ..core.camera import TriangulationLimits, pixels, triangulate
from ..core.lie import exp_se3, inv_se3
from .dataset import Dataset

__all__ = [
    "FLIP",
    "OPTICAL",
    "NPZ_READINGS",
    "NPY_READINGS",
    "EXTRINSIC_CANDIDATES",
    "EXTRINSIC_READINGS",
    "CHECK_LIMITS",
    "extrinsic_candidates",
    "frame_to_frame_pairs",
    "frame_to_frame_errors",
    "check_extrinsic",
]

FLIP = np.diag([1.0, -1.0, -1.0, 1.0])
"""``diag(1,-1,-1,1)``: a rotation by π about x (y and z negated)."""

OPTICAL = np.array([[0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [1.0, 0.0, 0.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0]])
"""``optical_T_camera``: a camera frame x forward, y left, z up to the optical frame x right,
y down, z forward (the rotation the newest year's starter code applies before projecting)."""

EXTRINSIC_CANDIDATES = {
    "raw": "imu_T_cam as stored",
    "flip": "diag(1,-1,-1,1) @ imu_T_cam (IMU-side flip)",
    "flip_camera": "imu_T_cam @ diag(1,-1,-1,1) (camera-side flip)",
}
"""The readings of an .npz file's extrinsic (:data:`NPZ_READINGS`)."""
EXTRINSIC_READINGS = {
    **EXTRINSIC_CANDIDATES,
    "optical": "imu_T_cam @ optical_T_camera⁻¹ (the camera frame x forward, y left, z up "
               "turned into the optical frame)",
}
"""Every reading, the newest year's "optical" included."""
NPZ_READINGS = ("raw", "flip", "flip_camera")
NPY_READINGS = ("raw", "optical")


def extrinsic_candidates(imu_T_cam, names=NPZ_READINGS) -> dict:
    """The readings ``names`` of a stored extrinsic (default: raw, IMU-side flip, camera-side
    flip; also "optical")."""
    E = np.asarray(imu_T_cam, dtype=float)
    every = {"raw": E, "flip": FLIP @ E, "flip_camera": E @ FLIP, "optical": E @ OPTICAL.T}
    return {k: every[k] for k in names}


def frame_to_frame_pairs(ds: Dataset):
    """Row indices (i, j) of the observations of one landmark at consecutive steps t, t+1."""
    M = max(ds.n_landmarks, 1)
    key = ds.obs_step.astype(np.int64) * M + ds.obs_landmark  # sorted
    nxt = key + M
    j = np.searchsorted(key, nxt)
    j_c = np.minimum(j, len(key) - 1)
    ok = (j < len(key)) & (key[j_c] == nxt)
    i = np.nonzero(ok)[0]
    return i, j_c[ok]


CHECK_LIMITS = TriangulationLimits(min_disparity=1.0, min_depth=1.0, max_depth=np.inf)
"""Pairs used by the extrinsic check: every disparity above 1 px. Far points are kept on
purpose: their pixels move with the rotation only, which is what a wrong extrinsic gets wrong."""


def frame_to_frame_errors(ds: Dataset, imu_T_cam, limits: TriangulationLimits = CHECK_LIMITS
                          ) -> np.ndarray:
    """Pixel error norms of each frame-to-frame pair under one extrinsic.

    The landmark is triangulated at step t (valid disparity and depth), moved into the
    IMU frame of step t+1 with the measured twist, ``T_{t+1} = T_t exp(τ_t u_t^)``, so
    ``s_{t+1} = exp(τ_t u_t^)⁻¹ s_t``, and projected; returns (n_pairs,) ``|z_pred - z|``."""
    i, j = frame_to_frame_pairs(ds)
    p_cam, _, valid = triangulate(ds.obs_z[i], ds.K, ds.b, limits)
    i, j, p_cam = i[valid], j[valid], p_cam[valid]
    if len(i) == 0:
        return np.zeros(0)
    steps = ds.obs_step[i]
    rel_inv = inv_se3(exp_se3(ds.tau[:, None] * ds.twists[:-1]))  # (T-1, 4, 4)
    E = np.asarray(imu_T_cam, dtype=float)
    A = rel_inv @ E  # camera(t) -> IMU(t+1), per step
    full = inv_se3(E) @ A  # camera(t) -> camera(t+1)
    G = full[steps]
    q = np.einsum("nij,nj->ni", G[:, :3, :3], p_cam) + G[:, :3, 3]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):  # inf, marked below
        z_pred = pixels(ds.K_s, q)
        err = np.linalg.norm(z_pred - ds.obs_z[j], axis=1)
    err[~np.isfinite(err) | (q[:, 2] <= 0)] = np.inf
    return err


def check_extrinsic(ds: Dataset, limits: TriangulationLimits = CHECK_LIMITS,
                    names=None) -> dict:
    """Which reading of ``ds.imu_T_cam`` makes the file self-consistent.

    For each candidate ("raw", "flip" = ``diag(1,-1,-1,1) @ imu_T_cam``, "flip_camera" =
    ``imu_T_cam @ diag(1,-1,-1,1)``) the median frame-to-frame stereo reprojection error
    (:func:`frame_to_frame_errors`) over all pairs with a disparity above
    ``limits.min_disparity``; the smallest median wins. On the course's real 03:
    flip 3.1 px, raw 8.8 px, flip_camera 12.7 px (with points up to 60 m only: 3.9, 11.4, 25.1).
    ``names``: the readings tested (default: ``ds.meta["extrinsic_readings"]``, which the
    newest year's loader sets to :data:`NPY_READINGS`, else :data:`NPZ_READINGS`).
    Returns ``{"medians": {name: px}, "choice": name, "n_pairs": n}`` (JSON-ready)."""
    if names is None:
        names = tuple(ds.meta.get("extrinsic_readings", NPZ_READINGS))
    cands = extrinsic_candidates(ds.imu_T_cam, names)
    medians, n = {}, 0
    for name_, E in cands.items():
        err = frame_to_frame_errors(ds, E, limits)
        n = len(err)
        medians[name_] = float(np.median(err)) if n else float("nan")
    choice = min(medians, key=lambda k: medians[k]) if n else "raw"
    return {"medians": medians, "choice": choice, "n_pairs": int(n)}
