"""The factor graph of a drive, in GTSAM: the filter's own model as factors.

Variables: the poses ``X_t = world_T_imu(t)`` (``Pose3``, key ``x t``) and the landmarks
``L_j`` (``Point3``, world, key ``l j``). Factors, with the noise of the same
:class:`~vislam_lib.core.slam.SlamConfig` the filter takes:

- a prior on ``X_0`` (``Σ0 = prior_std² I₆``);
- a between factor per step from the IMU twist: ``X_{t+1} = X_t exp(τ u^) exp(n^)``,
  ``n ~ N(0, W_t)`` with the filter's ``W_t`` (``step_noises``); GTSAM's error is
  ``Log(exp(τ u^)⁻¹ X_t⁻¹ X_{t+1})``, its tangent ordered (ω, v) where ours is (v, ω), so W
  enters permuted (:func:`to_gtsam_cov`);
- a stereo factor per observation: ``(uL, uR, (vL+vR)/2)`` with std
  ``(σ_px, σ_px, σ_px/√2)``, exactly the filter's 4 -> 3 compression
  (``core.slam.compress_stereo``), through ``Cal3_S2Stereo`` (K, b) and
  ``body_P_sensor = imu_T_cam``.

A landmark enters at its first sighting that the filter's ``TriangulationLimits`` accept,
triangulated from the pose guess of that step (``core.camera.landmark_from_stereo``); its
earlier sightings are not used, as in the filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from ..core.camera import landmark_from_stereo, pixels
from ..core.errors import FilterHealthError
from ..core.lie import exp_se3, inv_se3
from ..core.predict import check_motion
from ..core.slam import SlamConfig, step_noises

__all__ = ["X", "L", "PERM", "to_gtsam_cov", "to_our_cov", "stereo_noise_sigmas",
           "StepFactors", "DriveGraph", "camera_points",
           "gaussian_noise", "reprojection_errors"]

X = gtsam.symbol_shorthand.X
L = gtsam.symbol_shorthand.L
PERM = np.array([3, 4, 5, 0, 1, 2])
"""Index map between the tangent orders: GTSAM's ``(ω, v)[i] = ours (v, ω)[PERM[i]]``
(its own inverse)."""


def to_gtsam_cov(S) -> np.ndarray:
    """A (..., 6, 6) pose covariance in our (v, ω) order -> GTSAM's (ω, v)."""
    S = np.asarray(S, dtype=float)
    return S[..., PERM, :][..., :, PERM]


to_our_cov = to_gtsam_cov  # the permutation is its own inverse


def stereo_noise_sigmas(sigma_px: float) -> np.ndarray:
    """Std of ``(uL, uR, (vL+vR)/2)`` when each pixel has std σ: ``(σ, σ, σ/√2)``."""
    return np.array([sigma_px, sigma_px, sigma_px / np.sqrt(2.0)])


def gaussian_noise(C, what: str):
    """A GTSAM Gaussian noise model of covariance C, or FilterHealthError if C is not PD."""
    try:
        np.linalg.cholesky(C)
    except np.linalg.LinAlgError:
        raise FilterHealthError(f"{what}: the noise covariance is not positive definite "
                                f"(diagonal {np.round(np.diag(C), 12).tolist()})") from None
    return gtsam.noiseModel.Gaussian.Covariance(C)


@dataclass
class StepFactors:
    """What one step adds: the factors, the new variables' initial values, the keys it
    touches (new or observed again) and how many stereo factors it holds."""

    graph: gtsam.NonlinearFactorGraph
    values: gtsam.Values
    keys: list
    n_stereo: int


class DriveGraph:
    """Builds the factor graph of a Dataset step by step (batch and smoother alike).

    ``step(t, pose_guess)`` returns the :class:`StepFactors` of step t: the prior (t = 0) or
    the between factor from t-1, and the stereo factors of step t; new landmarks are
    triangulated from ``pose_guess`` (the initial value of X_t, (4, 4))."""

    def __init__(self, ds, config: SlamConfig | None = None):
        self.config = config or SlamConfig()
        self.twists, self.tau = check_motion(ds.twists, ds.tau)
        self.ds = ds
        self.motion = exp_se3(self.tau[:, None] * self.twists[:-1])  # (T-1, 4, 4)
        self.W = step_noises(ds, self.config, self.tau)
        self.K = gtsam.Cal3_S2Stereo(ds.K[0, 0], ds.K[1, 1], 0.0, ds.K[0, 2], ds.K[1, 2],
                                     ds.b)  # no skew, as K_s
        self.body_P_sensor = gtsam.Pose3(ds.imu_T_cam)
        if not self.config.sigma_px > 0:
            raise FilterHealthError(f"the pixel noise must be > 0 for the stereo factors, got "
                                    f"sigma_px = {self.config.sigma_px}")
        self.pixel_noise = gtsam.noiseModel.Diagonal.Sigmas(
            stereo_noise_sigmas(self.config.sigma_px))
        self.known = np.zeros(ds.n_landmarks, dtype=bool)
        self.first_seen = np.full(ds.n_landmarks, -1)

    def prior(self, T0) -> gtsam.PriorFactorPose3:
        s = self.config.prior_std
        return gtsam.PriorFactorPose3(X(0), gtsam.Pose3(T0),
                                      gaussian_noise(s**2 * np.eye(6), "the prior on X_0"))

    def between(self, t: int) -> gtsam.BetweenFactorPose3:
        """The factor X_t -> X_{t+1} of the twist measured at step t."""
        noise = gaussian_noise(to_gtsam_cov(self.W[t]), f"step {t} -> {t + 1}")
        return gtsam.BetweenFactorPose3(X(t), X(t + 1), gtsam.Pose3(self.motion[t]), noise)

    def stereo(self, t: int, j: int, z) -> gtsam.GenericStereoFactor3D:
        """The factor of landmark j seen at step t with pixels z = [uL, vL, uR, vR]."""
        meas = gtsam.StereoPoint2(z[0], z[2], 0.5 * (z[1] + z[3]))
        return gtsam.GenericStereoFactor3D(meas, self.pixel_noise, X(t), L(j), self.K,
                                           self.body_P_sensor)

    def step(self, t: int, pose_guess) -> StepFactors:
        g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
        g.add(self.prior(pose_guess) if t == 0 else self.between(t - 1))
        v.insert(X(t), gtsam.Pose3(np.asarray(pose_guess, dtype=float)))
        keys = [X(t)]
        ids, z = self.ds.observations_at(t)
        new = ~self.known[ids]
        if new.any():
            m0, _, _, ok = landmark_from_stereo(z[new], self.ds.K, self.ds.b, pose_guess,
                                                self.ds.imu_T_cam, self.config.limits)
            for j, m in zip(ids[new][ok], m0[ok], strict=True):
                v.insert(L(int(j)), gtsam.Point3(m))
            self.known[ids[new][ok]] = True
            self.first_seen[ids[new][ok]] = t
        use = self.known[ids]
        for j, zj in zip(ids[use], z[use], strict=True):
            g.add(self.stereo(t, int(j), zj))
            keys.append(L(int(j)))
        return StepFactors(g, v, keys, int(use.sum()))


def camera_points(ds, poses, landmarks, known) -> tuple[np.ndarray, np.ndarray]:
    """The observation rows (bool, (n,)) of the landmarks in ``known`` and each one's point
    ``oTi X_t⁻¹ m̲`` in the left optical frame, (k, 3)."""
    rows = known[ds.obs_landmark]
    t, j = ds.obs_step[rows], ds.obs_landmark[rows]
    c_T_w = ds.cam_T_imu @ inv_se3(poses)  # (T, 4, 4) world -> left optical
    return rows, np.einsum("kij,kj->ki", c_T_w[t, :3, :3], landmarks[j]) + c_T_w[t, :3, 3]


def reprojection_errors(ds, poses, landmarks, known) -> np.ndarray:
    """Pixel error norm ``|z - K_s π(oTi X_t⁻¹ m̲)|`` of every observation of a landmark in
    ``known`` (all four pixels), in observation order."""
    rows, p_cam = camera_points(ds, poses, landmarks, known)
    return np.linalg.norm(ds.obs_z[rows] - pixels(ds.K_s, p_cam), axis=1)
