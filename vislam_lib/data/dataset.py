"""One drive as arrays: the :class:`Dataset` and :func:`subsample`.

A :class:`Dataset` holds one drive: IMU twists, stereo features and calibration. Features are
kept sparse (one row per observation, sorted by time) because the course's dense
``4 x M x T`` array is almost all -1 (CONTRIBUTING.md §2). :func:`vislam_lib.data.load` reads
one from a course file, :func:`vislam_lib.data.sim.simulate` makes one with ground truth.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..core.camera import stereo_matrix
from ..core.lie import inv_se3

__all__ = ["Dataset", "subsample"]


@dataclass(eq=False)
class Dataset:
    """One drive.

    time_stamps: (T,) s, strictly increasing.
    obs_step, obs_landmark: (n,) int, the step and landmark index of each observation,
        sorted by step (and by landmark within a step); obs_z: (n, 4) pixels ``[uL, vL, uR, vR]``.
    n_landmarks: M, the number of feature tracks (columns of the course array).
    linear_velocity, angular_velocity: (T, 3), IMU frame (m/s, rad/s).
    K: (3, 3) left intrinsics; b: baseline (m);
    imu_T_cam: (4, 4) left optical frame -> IMU, as used (after any extrinsic fix).
    gt_poses: (T, 4, 4) world_T_imu, or None; gt_landmarks: (M, 3) world, or None.
    meta: simulator parameters (``sigma_px``, ``sigma_v``, ``sigma_w``, ...), if any; after
        :func:`load`, ``meta["extrinsic_check"]`` says which extrinsic was applied.
    name: a short label (the file's stem after :func:`load`).
    gt_outlier: (n,) bool aligned with the observation rows, True for a simulated wrong
        association, or None.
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
    gt_outlier: np.ndarray | None = None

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

    # ------------------------------------------------------------ statistics
    @property
    def observations_per_step(self) -> np.ndarray:
        """(T,) number of landmarks observed at each step."""
        return np.diff(self.step_starts)

    @property
    def observations_per_landmark(self) -> np.ndarray:
        """(M,) number of steps at which each landmark is observed."""
        return np.bincount(self.obs_landmark, minlength=self.n_landmarks)

    def summary(self) -> str:
        """One line: steps, landmarks, observations per step and per landmark."""
        per_step = self.observations_per_step
        seen = self.observations_per_landmark
        seen = seen[seen > 0]
        if not len(seen):
            seen = np.zeros(1)
        return (f"{self.name}: {self.n_steps} steps over {self.duration:.1f} s, "
                f"{self.n_landmarks} landmarks, {self.n_observations} observations "
                f"({per_step.mean():.1f} per step, at most {per_step.max()}; "
                f"a landmark is seen {np.median(seen):.0f} times (median), "
                f"{seen.mean():.1f} (mean))")


def subsample(ds: Dataset, every: int | None = None, most_observed: int | None = None,
              first: int | None = None) -> Dataset:
    """A smaller dataset: the first ``first`` steps; then every ``every``-th landmark, or the
    ``most_observed`` landmarks seen most often (in those steps). Landmarks are renumbered in
    their original order; ``gt_landmarks`` and ``gt_outlier`` stay aligned."""
    if sum(x is not None for x in (every, most_observed)) > 1:
        raise ValueError("subsample: give at most one of every= and most_observed=")
    T = ds.n_steps if first is None else int(first)
    if not 2 <= T <= ds.n_steps:
        raise ValueError(f"subsample: first must be in [2, {ds.n_steps}], got {first}")
    rows = ds.obs_step < T
    keep = _kept_landmarks(ds, rows, every, most_observed)
    new_id = np.cumsum(keep) - 1
    rows &= keep[ds.obs_landmark]
    meta = dict(ds.meta, subsample={"every": every, "most_observed": most_observed, "first": T})
    return Dataset(
        time_stamps=ds.time_stamps[:T].copy(), obs_step=ds.obs_step[rows].copy(),
        obs_landmark=new_id[ds.obs_landmark[rows]], obs_z=ds.obs_z[rows].copy(),
        n_landmarks=int(keep.sum()), linear_velocity=ds.linear_velocity[:T].copy(),
        angular_velocity=ds.angular_velocity[:T].copy(), K=ds.K.copy(), b=ds.b,
        imu_T_cam=ds.imu_T_cam.copy(),
        gt_poses=None if ds.gt_poses is None else ds.gt_poses[:T].copy(),
        gt_landmarks=None if ds.gt_landmarks is None else ds.gt_landmarks[keep].copy(),
        meta=meta, name=ds.name,
        gt_outlier=None if ds.gt_outlier is None else ds.gt_outlier[rows].copy())


def _kept_landmarks(ds: Dataset, rows, every, most_observed) -> np.ndarray:
    """(M,) bool: every ``every``-th landmark, or the ``most_observed`` landmarks seen most
    often in the observation rows ``rows``, or (neither given) all of them."""
    M = ds.n_landmarks
    if every is not None:
        if int(every) < 1:
            raise ValueError(f"subsample: every must be >= 1, got {every}")
        return np.arange(M) % int(every) == 0
    if most_observed is not None:
        if int(most_observed) < 0:
            raise ValueError(f"subsample: most_observed must be >= 0, got {most_observed}")
        counts = np.bincount(ds.obs_landmark[rows], minlength=M)
        top = np.argsort(-counts, kind="stable")[: int(most_observed)]
        keep = np.zeros(M, bool)
        keep[top] = True
        return keep
    return np.ones(M, bool)
