"""The simulators of lesson 00: a 1-D constant-velocity track and a planar drive among
point landmarks, observed by range and bearing. Seeded: the same arguments give the same
arrays. The models are those of :mod:`vislam_lib.core.kalman`, so a filter with the stated
noise is matched to the data.

>>> drive = simulate_planar_drive(n_steps=50, seed=1)
>>> drive.gt_poses.shape, drive.controls.shape, drive.obs_z.shape[1]
((51, 3), (50, 2), 2)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.kalman import constant_velocity_model, range_bearing, unicycle_motion, wrap_angle

__all__ = ["simulate_track", "PlanarDrive", "simulate_planar_drive"]


def simulate_track(n_steps: int, dt: float = 1.0, q: float = 0.01, sigma_z: float = 1.0,
                   x0=(0.0, 1.0), runs: int | None = None, seed: int = 0):
    """A constant-velocity track ``[position, velocity]`` driven by white-noise acceleration
    of spectral density ``q`` (``constant_velocity_model``), its position measured with noise
    of std ``sigma_z``. Returns (truth (T, 2), z (T, 1)), or with ``runs`` R independent
    runs (truth (T, R, 2), z (T, R, 1)).

    >>> truth, z = simulate_track(5, q=0.0, sigma_z=0.0)
    >>> truth[:, 0], z[:, 0]
    (array([1., 2., 3., 4., 5.]), array([1., 2., 3., 4., 5.]))
    """
    rng = np.random.default_rng(seed)
    F, Q = constant_velocity_model(dt, q)
    batch = () if runs is None else (runs,)
    Lq = np.linalg.cholesky(Q) if q > 0 else np.zeros((2, 2))
    x = np.broadcast_to(np.asarray(x0, dtype=float), (*batch, 2)).copy()
    truth = np.empty((n_steps, *batch, 2))
    for k in range(n_steps):
        x = x @ F.T + rng.standard_normal((*batch, 2)) @ Lq.T
        truth[k] = x
    z = truth[..., :1] + sigma_z * rng.standard_normal((n_steps, *batch, 1))
    return truth, z


@dataclass
class PlanarDrive:
    """A simulated planar drive of T steps of ``dt`` seconds.

    ``gt_poses`` (T+1, 3) true ``[px, py, θ]``; ``controls`` (T, 2) the measured ``[v, ω]``
    (true control plus noise of std ``sigma_v``, ``sigma_w``); ``landmarks`` (M, 2) true
    positions; the observations row by row: ``obs_step`` (n,) in 1..T (taken at the pose
    after step t), ``obs_id`` (n,), ``obs_z`` (n, 2) range and bearing with noise of std
    ``sigma_r``, ``sigma_b``. ``M`` and ``R`` are the matched noise covariances."""

    dt: float
    gt_poses: np.ndarray
    controls: np.ndarray
    landmarks: np.ndarray
    obs_step: np.ndarray
    obs_id: np.ndarray
    obs_z: np.ndarray
    sigma_v: float
    sigma_w: float
    sigma_r: float
    sigma_b: float
    max_range: float
    meta: dict = field(default_factory=dict)

    @property
    def M(self) -> np.ndarray:
        """(2, 2) covariance of the control noise."""
        return np.diag([self.sigma_v**2, self.sigma_w**2])

    @property
    def R(self) -> np.ndarray:
        """(2, 2) covariance of one range-bearing observation."""
        return np.diag([self.sigma_r**2, self.sigma_b**2])


def simulate_planar_drive(n_steps: int = 400, dt: float = 0.1, n_landmarks: int = 12,
                          speed: float = 1.0, lap_steps: int = 300, sigma_v: float = 0.1,
                          sigma_w: float = 0.1, sigma_r: float = 0.1, sigma_b: float = 0.02,
                          max_range: float = 5.0, seed: int = 0) -> PlanarDrive:
    """A robot starting at the origin heading along x drives a wavy loop (one lap in about
    ``lap_steps`` steps, at ``speed`` m/s) among ``n_landmarks`` landmarks scattered around
    the loop, and observes by range and bearing every landmark within ``max_range``.
    Returns a :class:`PlanarDrive`."""
    rng = np.random.default_rng(seed)
    w0 = 2 * np.pi / (lap_steps * dt)
    t = np.arange(n_steps) * dt
    u_true = np.stack([np.full(n_steps, speed), w0 * (1 + 0.6 * np.sin(3 * w0 * t))], axis=1)
    poses = np.empty((n_steps + 1, 3))
    poses[0] = 0.0
    for k in range(n_steps):
        poses[k + 1] = unicycle_motion(poses[k], u_true[k], dt)
    radius = speed / w0
    center = np.array([0.0, radius])
    ang = np.linspace(0, 2 * np.pi, n_landmarks, endpoint=False) + rng.uniform(-0.2, 0.2,
                                                                               n_landmarks)
    rad = radius + rng.choice([-1.0, 1.0], n_landmarks) * rng.uniform(1.5, 3.0, n_landmarks)
    landmarks = center + rad[:, None] * np.stack([np.sin(ang), -np.cos(ang)], axis=1)
    controls = u_true + rng.standard_normal((n_steps, 2)) * [sigma_v, sigma_w]
    z = range_bearing(poses[1:, None, :], landmarks[None])  # (T, M, 2)
    seen = z[..., 0] <= max_range
    steps, ids = np.nonzero(seen)
    zs = z[steps, ids] + rng.standard_normal((len(steps), 2)) * [sigma_r, sigma_b]
    zs[:, 1] = wrap_angle(zs[:, 1])
    meta = dict(n_steps=n_steps, dt=dt, n_landmarks=n_landmarks, speed=speed,
                lap_steps=lap_steps, seed=seed)
    return PlanarDrive(dt, poses, controls, landmarks, steps + 1, ids, zs, sigma_v, sigma_w,
                       sigma_r, sigma_b, max_range, meta)
