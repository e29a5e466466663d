"""Datasets in the course's .npz format (DESIGN §2), with optional ground truth.

A :class:`Dataset` holds one drive: IMU twists, stereo features and calibration.
Features are kept sparse (one row per observation, sorted by time) because the
course's dense ``4 x M x T`` array is almost all -1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .camera import stereo_matrix
from .lie import inv_se3

__all__ = ["Dataset", "DataError"]


class DataError(ValueError):
    """A data file or array is malformed. The message names the file, the key,
    what was expected and what was found."""


@dataclass(eq=False)
class Dataset:
    """One drive.

    time_stamps: (T,) s, strictly increasing.
    obs_step, obs_landmark: (n,) int, the step and landmark index of each observation,
        sorted by step; obs_z: (n, 4) pixels ``[uL, vL, uR, vR]``.
    n_landmarks: M, the number of feature tracks (columns of the course array).
    linear_velocity, angular_velocity: (T, 3), IMU frame (m/s, rad/s).
    K: (3, 3) left intrinsics; b: baseline (m);
    imu_T_cam: (4, 4) left optical frame -> IMU, as used (after any extrinsic fix).
    gt_poses: (T, 4, 4) world_T_imu, or None; gt_landmarks: (M, 3) world, or None.
    meta: simulator parameters (``sigma_px``, ``sigma_v``, ``sigma_w``, ...), if any.
    """

    time_stamps: np.ndarray
    obs_step: np.ndarray
    obs_landmark: np.ndarray
    obs_z: np.ndarray
    n_landmarks: int
    linear_velocity: np.ndarray
    angular_velocity: np.ndarray
    K: np.ndarray
    b: float
    imu_T_cam: np.ndarray
    gt_poses: np.ndarray | None = None
    gt_landmarks: np.ndarray | None = None
    meta: dict = field(default_factory=dict)
    name: str = "dataset"

    # ------------------------------------------------------------ sizes
    @property
    def n_steps(self) -> int:
        return len(self.time_stamps)

    @property
    def n_observations(self) -> int:
        return len(self.obs_step)

    @property
    def duration(self) -> float:
        return float(self.time_stamps[-1] - self.time_stamps[0])

    # ------------------------------------------------------------ derived
    @property
    def tau(self) -> np.ndarray:
        """(T-1,) step durations ``t[k+1] - t[k]`` (s)."""
        return np.diff(self.time_stamps)

    @property
    def twists(self) -> np.ndarray:
        """(T, 6) body twists ``u = [v; ω]``."""
        return np.concatenate([self.linear_velocity, self.angular_velocity], axis=1)

    @property
    def K_s(self) -> np.ndarray:
        return stereo_matrix(self.K, self.b)

    @property
    def cam_T_imu(self) -> np.ndarray:
        """The report's ``oTi = imu_T_cam⁻¹``."""
        return inv_se3(self.imu_T_cam)

    @property
    def has_ground_truth(self) -> bool:
        return self.gt_poses is not None

    @cached_property
    def step_starts(self) -> np.ndarray:
        """(T+1,) offsets: the observations of step t are rows ``starts[t]:starts[t+1]``."""
        return np.searchsorted(self.obs_step, np.arange(self.n_steps + 1))

    def observations_at(self, t: int):
        """Landmark indices (k,) and pixels (k, 4) observed at step t."""
        a, b = self.step_starts[t], self.step_starts[t + 1]
        return self.obs_landmark[a:b], self.obs_z[a:b]

    @property
    def features(self) -> np.ndarray:
        """The course's dense (4, M, T) array, -1 where unobserved (built on demand)."""
        F = np.full((4, self.n_landmarks, self.n_steps), -1.0)
        F[:, self.obs_landmark, self.obs_step] = self.obs_z.T
        return F
