"""Rectified stereo camera: the model ``z = K_s π(oTi T⁻¹ m̲)``, its Jacobians, triangulation.

Frames: ``T = world_T_imu``; ``cam_T_imu`` (the report's ``oTi``) maps IMU coordinates
to the left camera's optical frame (x right, y down, z forward). An observation is
``z = [uL, vL, uR, vR]`` in pixels. Everything is vectorized over leading axes.

>>> import numpy as np
>>> Ks = stereo_matrix(np.array([[500., 0, 320], [0, 500, 240], [0, 0, 1]]), 0.5)
>>> pixels(Ks, np.array([1.0, 0.5, 10.0]))
array([370., 265., 345., 265.])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .lie import hat, odot

__all__ = [
    "stereo_matrix",
    "pi",
    "dpi_dq",
    "pixels_jacobian",
    "pixels",
    "observe",
    "Observation",
    "triangulate",
    "TriangulationLimits",
    "stereo_depth_std",
    "landmark_from_stereo",
]


def stereo_matrix(K, b: float) -> np.ndarray:
    """The 4x4 stereo calibration ``K_s`` from the 3x3 intrinsics ``K`` and baseline ``b`` (m):
    ``[[fsu,0,cu,0],[0,fsv,cv,0],[fsu,0,cu,-fsu·b],[0,fsv,cv,0]]``."""
    K = np.asarray(K, dtype=float)
    if K.shape != (3, 3):
        raise ValueError(f"stereo_matrix: K must be 3x3, got shape {K.shape}")
    if not b > 0:
        raise ValueError(f"stereo_matrix: baseline b must be > 0 m, got {b}")
    fsu, fsv, cu, cv = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    return np.array([
        [fsu, 0.0, cu, 0.0],
        [0.0, fsv, cv, 0.0],
        [fsu, 0.0, cu, -fsu * b],
        [0.0, fsv, cv, 0.0],
    ])


def pi(q) -> np.ndarray:
    """Projection ``π(q) = q / q₃`` of homogeneous optical-frame points, (..., 4) -> (..., 4)."""
    q = np.asarray(q, dtype=float)
    return q / q[..., 2:3]


def dpi_dq(q) -> np.ndarray:
    """Jacobian of π, (..., 4) -> (..., 4, 4): ``J[..., i, j] = ∂π_i/∂q_j`` at each
    homogeneous optical-frame point q (lesson 03, section 2).

    The report's printed matrix is wrong in its last row, and many solutions lose a
    factor common to every entry (the report's erratum 1): check against finite
    differences."""
    q = np.asarray(q, dtype=float)
    ### BEGIN SOLUTION exercise="03.1"
    ### hint="build J (..., 4, 4), vectorized over the leading axes, as in the docstring.
    ### Keep the leading 1/q₃ on every entry, and the last row is -q₄/q₃ (the report's -q₄/q₂
    ### is an erratum); q ∈ R⁴ is one homogeneous point, not a 3x4 matrix"
    inv3 = 1.0 / q[..., 2]
    J = np.zeros(q.shape[:-1] + (4, 4))
    J[..., 0, 0] = inv3
    J[..., 1, 1] = inv3
    J[..., 3, 3] = inv3
    J[..., 0, 2] = -q[..., 0] * inv3 * inv3
    J[..., 1, 2] = -q[..., 1] * inv3 * inv3
    J[..., 3, 2] = -q[..., 3] * inv3 * inv3
    ### END SOLUTION
    return J


def pixels_jacobian(KA, z, a3, q3) -> np.ndarray:
    """``K π'(q) A`` (..., r, k), the Jacobian of the pixels ``z = K π(q)`` (..., r) in
    whatever q depends on through ``dq = A dx``, without a 4 x 4 :func:`dpi_dq` per point:
    ``π'(q) = (I - π(q) e₃ᵀ) / q₃``, so ``K π'(q) A = (K A - z (e₃ᵀ A)) / q₃``. ``KA = K A``
    (..., r, k), ``a3 = e₃ᵀ A`` (..., k), the depth q₃ (...); K any r x 4 (the stereo K_s, or
    rows of it)."""
    return (KA - z[..., :, None] * a3[..., None, :]) / q3[..., None, None]


def pixels(K_s, p_cam) -> np.ndarray:
    """Stereo pixels of optical-frame points: (..., 3) -> (..., 4) ``[uL, vL, uR, vR]``."""
    p_cam = np.asarray(p_cam, dtype=float)
    q = np.concatenate([p_cam, np.ones(p_cam.shape[:-1] + (1,))], axis=-1)
    return pi(q) @ np.asarray(K_s).T


@dataclass
class Observation:
    """Predicted stereo observations of k landmarks from one pose, with Jacobians.

    z: (k, 4) predicted pixels; q: (k, 4) homogeneous optical-frame points;
    H_pose: (k, 4, 6) w.r.t. a right perturbation of ``world_T_imu`` (twist ``[v; ω]``);
    H_map: (k, 4, 3) w.r.t. the world landmark position."""

    z: np.ndarray
    q: np.ndarray
    H_pose: np.ndarray
    H_map: np.ndarray


def observe(K_s, cam_T_imu, world_T_imu, m) -> Observation:
    """Predict ``z = K_s π(oTi μ⁻¹ m̲)`` for world points m (k, 3) seen from one pose (4, 4).

    Landmark block: ``K_s dπ/dq(q) oTi μ⁻¹ Pᵀ`` (4x3);
    pose block: ``-K_s dπ/dq(q) oTi (μ⁻¹ m̲)^⊙`` (4x6)."""
    m = np.asarray(m, dtype=float)
    T = np.asarray(world_T_imu, dtype=float)
    R, p = T[:3, :3], T[:3, 3]
    s = (m - p) @ R  # μ⁻¹ m̲ in IMU coordinates, (k, 3): Rᵀ (m - p)
    s_h = np.concatenate([s, np.ones((len(s), 1))], axis=1)
    q = s_h @ np.asarray(cam_T_imu).T
    A = np.asarray(K_s) @ dpi_dq(q)  # (k, 4, 4)
    Ao = A @ np.asarray(cam_T_imu)  # K_s dπ oTi, (k, 4, 4)
    H_map = Ao[:, :, :3] @ R.T  # oTi μ⁻¹ Pᵀ = oTi[:, :3] Rᵀ
    H_pose = -Ao @ odot(s_h)
    z = pi(q) @ np.asarray(K_s).T
    return Observation(z=z, q=q, H_pose=H_pose, H_map=H_map)


@dataclass(frozen=True)
class TriangulationLimits:
    """Which stereo observations are triangulated.

    min_disparity: px; smaller disparities are rejected (``d <= 0`` always is).
    min_depth, max_depth: m; a KITTI-like rig (f ≈ 550 px, b = 0.6 m) has a depth
    standard deviation of ``z² σ_d / (f b)``, about 1.5 m at 30 m for σ_d = 1 px, so
    points beyond ``max_depth`` carry little information and mostly noise."""

    min_disparity: float = 1.0
    min_depth: float = 1.0
    max_depth: float = 60.0


def triangulate(z, K, b: float, limits: TriangulationLimits | None = None):
    """Rectified stereo triangulation of (..., 4) pixels ``[uL, vL, uR, vR]``.

    ``d = uL - uR``, ``z = fsu·b/d``, ``x = (uL-cu)·z/fsu``, ``y = (vL-cv)·z/fsv``.
    Returns ``(p_cam (..., 3), J (..., 3, 4) = dp/dz, valid (...,) bool)``; invalid
    entries (disparity or depth outside ``limits``) hold NaN in p and J."""
    limits = limits or TriangulationLimits()
    z = np.asarray(z, dtype=float)
    K = np.asarray(K, dtype=float)
    fsu, fsv, cu, cv = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    uL, vL, uR = z[..., 0], z[..., 1], z[..., 2]
    d = uL - uR
    valid = (d > 0) & (d >= limits.min_disparity)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(valid, fsu * b / np.where(valid, d, 1.0), np.nan)
        valid &= (depth >= limits.min_depth) & (depth <= limits.max_depth)
        x = (uL - cu) * depth / fsu
        y = (vL - cv) * depth / fsv
        p = np.stack([x, y, depth], axis=-1)
        J = np.zeros(z.shape[:-1] + (3, 4))
        dz_dd = -depth / d  # d(fb/d)/dd
        # x = (uL - cu) z / fsu, y = (vL - cv) z / fsv, z = fsu b / (uL - uR)
        J[..., 2, 0], J[..., 2, 2] = dz_dd, -dz_dd
        J[..., 0, 0] = depth / fsu + (uL - cu) / fsu * dz_dd
        J[..., 0, 2] = -(uL - cu) / fsu * dz_dd
        J[..., 1, 0] = (vL - cv) / fsv * dz_dd
        J[..., 1, 2] = -(vL - cv) / fsv * dz_dd
        J[..., 1, 1] = depth / fsv
    p[~valid] = np.nan
    J[~valid] = np.nan
    return p, J, valid


def stereo_depth_std(depth, f: float, b: float, sigma_px: float = 1.0):
    """Depth standard deviation of one rectified stereo pair: ``z = f b / d`` with the
    disparity ``d = uL - uR`` of two pixels of noise σ each (``σ_d = √2 σ``), so to first
    order ``σ_z = |dz/dd| σ_d = z² σ_d / (f b)``.

    >>> round(float(stereo_depth_std(30.0, 552.55, 0.6)), 2)
    3.84
    """
    return np.asarray(depth, dtype=float) ** 2 * np.sqrt(2.0) * sigma_px / (f * b)


def landmark_from_stereo(z, K, b: float, world_T_imu, imu_T_cam,
                         limits: TriangulationLimits | None = None):
    """Initialize world landmarks from stereo pixels z (k, 4) seen from ``world_T_imu``.

    ``m = μ iTc p_c(z)``. Returns ``(m (k, 3), J_pose (k, 3, 6), J_z (k, 3, 4), valid (k,))``
    with ``J_pose = R [I, -s^]`` (s = iTc p_c, right perturbation of μ) and
    ``J_z = R R_ic dp_c/dz``, so a new landmark's covariance is
    ``J_pose Σ_pp J_poseᵀ + J_z V J_zᵀ`` and its cross-covariance ``J_pose Σ_p·``."""
    p_c, J_c, valid = triangulate(z, K, b, limits)
    T = np.asarray(world_T_imu, dtype=float)
    X = np.asarray(imu_T_cam, dtype=float)
    R = T[:3, :3]
    s = p_c @ X[:3, :3].T + X[:3, 3]  # IMU coordinates
    m = s @ R.T + T[:3, 3]
    J_pose = np.zeros(s.shape[:-1] + (3, 6))
    J_pose[..., :, :3] = R
    J_pose[..., :, 3:] = -R @ hat(s)
    J_z = (R @ X[:3, :3]) @ J_c
    return m, J_pose, J_z, valid
