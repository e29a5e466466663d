"""A stereo visual-inertial simulator with ground truth, in the course's data format.

The model, exactly as the filters assume it (CONTRIBUTING.md §1):

- motion: ``T_{t+1} = T_t exp(τ_t u_t^)`` with ``T = world_T_imu``, ``τ_t = t_{t+1} - t_t`` and
  the true body twist ``u_t = [v_t; ω_t]`` (IMU frame: x forward, y left, z up);
- measured twist: ``v_meas = v + n_v``, ``ω_meas = ω + n_ω``, ``n_v ~ N(0, σ_v² I₃)``,
  ``n_ω ~ N(0, σ_ω² I₃)`` independently at each step, so the pose noise of one prediction is
  ``W ≈ τ² diag(σ_v² I₃, σ_ω² I₃)`` (with the defaults and τ = 0.1 s:
  ``diag(9e-4 I₃, 2.5e-5 I₃)``; see ``data/README.md`` for the dead-reckoning drift this gives);
- stereo: ``z = K_s π(oTi T_t⁻¹ m̲) + n_z``, ``n_z ~ N(0, σ_px² I₄)`` on all four pixels, so
  ``V = σ_px² I₄`` is exact; a fraction ``outlier_rate`` of observations is replaced by the
  (noisy) pixels of another landmark seen at the same step (a wrong association);
- tracking: a landmark is one feature track. It starts at a step where it is visible (in
  front of the camera, inside both 1408 x 376 images, depth in 1.5-60 m), is kept while
  visible, and is lost with probability ``dropout`` per step after ``min_track`` steps; it is
  never seen again after its track ends (the scene and the tracks: :mod:`.sim_scene`).

>>> ds = simulate(n_steps=50, seed=1)
>>> ds.n_steps, ds.has_ground_truth
(50, True)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..core.camera import stereo_matrix
from ..core.lie import exp_se3, exp_so3, inv_se3, log_se3, log_so3, make_pose
from .dataset import Dataset
from .extrinsic import FLIP
from .sim_scene import DEPTH_RANGE, IMAGE_SIZE, Scene, project, structure, tracks, visibility_runs

__all__ = [
    "Faults",
    "simulate",
    "integrate",
    "twists_from_poses",
    "scenario_poses",
    "camera_to_imu_poses",
    "K_KITTI360",
    "BASELINE",
    "IMAGE_SIZE",
    "imu_T_cam_kitti360",
    "SCENARIOS",
    "DEFAULT_SIGMA_PX",
    "DEFAULT_SIGMA_V",
    "DEFAULT_SIGMA_W",
]

K_KITTI360 = np.array([[552.554261, 0.0, 682.049453],
                       [0.0, 552.554261, 238.769549],
                       [0.0, 0.0, 1.0]])
"""Left intrinsics of the course's report (KITTI-360 rectified)."""
BASELINE = 0.6  # m

DEFAULT_SIGMA_PX = 1.0  # px, each of uL, vL, uR, vR
DEFAULT_SIGMA_V = 0.3  # m/s, each component of v, each step
DEFAULT_SIGMA_W = 0.05  # rad/s, each component of ω, each step

SCENARIOS = ("urban", "straight")

_R_CAM = np.array([[0.0, 0.0, 1.0],   # columns: camera x = -IMU y, camera y = -IMU z,
                   [-1.0, 0.0, 0.0],  # camera z (optical axis) = IMU x
                   [0.0, -1.0, 0.0]])
_TILT = np.array([-0.099, -0.038, 0.007])  # rad, camera frame: ~5.7° down, ~2.2° yaw


def imu_T_cam_kitti360() -> np.ndarray:
    """A KITTI-360-like left camera: 1.575 m forward and 0.65 m above the IMU, optical axis
    along IMU x, tilted about 5.7° down (a rounded version of the consistent extrinsic of the
    course's real 03, ``diag(1,-1,-1,1) @ imu_T_cam`` as stored there)."""
    return make_pose(_R_CAM @ exp_so3(_TILT), np.array([1.575, -0.004, 0.65]))


@dataclass(frozen=True)
class Faults:
    """Sensor faults added to the measured velocities (for the real-data lessons).

    gyro_bias: (3,) rad/s added to the measured ω at every step.
    omega_rotation: (3,) rotation vector r: ω is reported in a frame rotated from the frame
        of v, ``ω_meas = exp(r^) ω_true``.
    velocity_scale: ``v_meas = s v_true``.
    time_offset: s; the velocities are sampled at ``t + time_offset`` (linear interpolation
        of the true twists between steps, held constant beyond the ends).
    disparity_offset: px added to every right-image u, ``uR_meas = uR + c`` (a stereo
        calibration fault: every measured disparity is c too small).
    repeated_frames: steps t (>= 1) whose camera frame repeats the one of t-1: every landmark
        seen at t-1 keeps exactly its pixels of t-1, the others are seen where they were at
        t-1 (with the pixel noise of their row)."""

    gyro_bias: tuple = (0.0, 0.0, 0.0)
    omega_rotation: tuple = (0.0, 0.0, 0.0)
    velocity_scale: float = 1.0
    time_offset: float = 0.0
    disparity_offset: float = 0.0
    repeated_frames: tuple = ()

    def as_dict(self) -> dict:
        """JSON-ready; the two newer fields only when set (older files' meta stay the same)."""
        d = {k: (list(map(float, v)) if isinstance(v, tuple | list | np.ndarray) else float(v))
             for k, v in dataclasses.asdict(self).items()}
        d["repeated_frames"] = [int(t) for t in self.repeated_frames]
        for k in ("disparity_offset", "repeated_frames"):
            if not d[k]:
                del d[k]
        return d

    @property
    def any(self) -> bool:
        return self != Faults()


# ====================================================================== motion
def integrate(T0, twists, tau) -> np.ndarray:
    """Poses (T, 4, 4) from ``T_{t+1} = T_t exp(τ_t u_t^)``; twists (≥T-1, 6), tau (T-1,)."""
    tau = np.asarray(tau, dtype=float)
    steps = exp_se3(tau[:, None] * np.asarray(twists, dtype=float)[: len(tau)])
    poses = np.empty((len(tau) + 1, 4, 4))
    poses[0] = T0
    for k in range(len(tau)):
        poses[k + 1] = poses[k] @ steps[k]
    return poses


def twists_from_poses(poses, time_stamps) -> np.ndarray:
    """(T, 6) body twists ``u_t = log(T_t⁻¹ T_{t+1}) / τ_t``; the last step repeats the one
    before (it moves nothing, but a sensor still reports it)."""
    poses = np.asarray(poses, dtype=float)
    tau = np.diff(np.asarray(time_stamps, dtype=float))
    u = log_se3(inv_se3(poses[:-1]) @ poses[1:]) / tau[:, None]
    return np.concatenate([u, u[-1:]], axis=0)


def camera_to_imu_poses(poses) -> np.ndarray:
    """Re-express optical-frame poses (x right, y down, z forward; e.g. KITTI odometry's
    ``poses/XX.txt``) in the IMU convention (x forward, y left, z up), world included:
    ``C⁻¹ T C`` with ``C`` the rotation taking IMU axes to camera axes."""
    C = make_pose(_R_CAM.T, np.zeros(3))  # cam_T_imu rotation
    return inv_se3(C) @ np.asarray(poses, dtype=float) @ C


def _smooth(x, n):
    """Centred moving average over n samples, edges held."""
    if n <= 1:
        return x
    pad = np.concatenate([np.full(n, x[0]), x, np.full(n, x[-1])])
    k = np.hanning(n + 2)[1:-1]
    return np.convolve(pad, k / k.sum(), mode="same")[n:-n]


def scenario_poses(scenario: str, n_steps: int, rng, dt: float = 0.1):
    """Ground-truth time stamps (T,) and poses (T, 4, 4) of a built-in drive.

    "urban": straight stretches (6-25 s at 9-13 m/s), ~90° left and right turns (5-7 s, slowing
    to 5-7 m/s) and gentle curves (0.1-0.4 rad), nearly flat: pitch and roll stay below about
    1° (the altitude changes by about a metre). "straight": a straight road with the same speed
    changes. The body twists are then ``log(T_t⁻¹ T_{t+1}) / τ_t`` and the car's velocity is
    along its x axis."""
    if scenario not in SCENARIOS:
        raise ValueError(f"simulate: unknown scenario {scenario!r}; expected one of {SCENARIOS}")
    n = n_steps + 1  # one more attitude than steps, for the last twist
    tau = dt + rng.uniform(-0.002, 0.002, n - 1)
    t = np.concatenate([[0.0], np.cumsum(tau)])
    segs = _segments(scenario, t[-1] + 30, rng)
    t0 = np.concatenate([[0.0], np.cumsum([s[1] for s in segs])])
    idx = np.searchsorted(t0, t, side="right") - 1
    dur = np.array([s[1] for s in segs])[idx]
    angle = np.array([s[2] for s in segs])[idx]
    local = t - t0[idx]
    yaw_rate = angle / dur * (1 - np.cos(2 * np.pi * local / dur))  # integrates to angle
    speed = _smooth(np.array([s[3] for s in segs])[idx], int(round(4.0 / dt)))
    speed *= 1 + 0.03 * np.sin(2 * np.pi * t / 17.0 + rng.uniform(0, 2 * np.pi))
    ph = rng.uniform(0, 2 * np.pi, 9)

    def wave(amplitudes, periods, phases):
        return sum(a * np.sin(2 * np.pi * t / p + f)
                   for a, p, f in zip(amplitudes, periods, phases, strict=True))

    yaw_rate = yaw_rate + wave((0.02, 0.015), (7.3, 3.1), ph[:2])  # lane keeping: ±0.4 m
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (yaw_rate[1:] + yaw_rate[:-1]) * tau)])
    # slow road grade plus suspension pitch (±0.15°, ~0.02 rad/s); roll likewise, and the
    # body leans out of a turn (~0.7° at 2.4 m/s²)
    pitch = wave((0.006, 0.004, 0.0015, 0.001), (23.0, 61.0, 1.1, 0.7), ph[2:6])
    roll = wave((0.004, 0.003, 0.0015), (13.0, 37.0, 1.7), ph[6:9]) - 0.004 * speed * yaw_rate
    R = _euler_zyx(yaw, pitch, roll)
    omega = log_so3(np.swapaxes(R[:-1], -1, -2) @ R[1:]) / tau[:, None]
    v = np.zeros((n - 1, 3))
    v[:, 0] = 0.5 * (speed[1:] + speed[:-1])
    u = np.concatenate([v, omega], axis=1)
    stamps = 1.5e9 + 1000.0 * rng.integers(0, 100000) + t[:n_steps]
    poses = integrate(make_pose(R[0], np.zeros(3)), u[: n_steps - 1], np.diff(stamps))
    return stamps, poses, u[:n_steps]


def _segments(scenario: str, duration: float, rng) -> list:
    """The drive as segments ``(kind, duration, turn angle, target speed)`` covering at least
    ``duration`` s: straight stretches, then (urban) a turn or a curve after each."""
    segs, total, kind = [], 0.0, "straight"
    while total < duration:
        if kind == "straight":
            d = rng.uniform(6, 25)
            segs.append(("straight", d, 0.0, rng.uniform(9, 13)))
            kind = ("turn" if rng.random() < 0.55 else "curve") if scenario == "urban" \
                else "straight"
        elif kind == "turn":
            d = rng.uniform(5, 7)
            segs.append(("turn", d, rng.choice([-1, 1]) * rng.uniform(0.45, 0.55) * np.pi,
                         rng.uniform(5, 7)))
            kind = "straight"
        else:
            d = rng.uniform(6, 15)
            segs.append(("curve", d, rng.choice([-1, 1]) * rng.uniform(0.1, 0.4),
                         rng.uniform(8, 11)))
            kind = "straight"
        total += d
    return segs


def _euler_zyx(yaw, pitch, roll):
    z = np.zeros_like(yaw)
    Rz = exp_so3(np.stack([z, z, yaw], -1))
    Ry = exp_so3(np.stack([z, pitch, z], -1))
    Rx = exp_so3(np.stack([roll, z, z], -1))
    return Rz @ Ry @ Rx



# ====================================================================== simulate
class _Streams(NamedTuple):
    """The independent random streams of one seed, in the order they are spawned."""

    traj: np.random.Generator
    struct: np.random.Generator
    track: np.random.Generator
    pix: np.random.Generator
    out: np.random.Generator
    vel: np.random.Generator

    @classmethod
    def of(cls, seed) -> _Streams:
        ss = np.random.SeedSequence(int(seed))
        return cls(*(np.random.default_rng(s) for s in ss.spawn(6)))


def simulate(scenario: str = "urban", n_steps: int | None = 1000, seed: int = 0,
             sigma_px: float = DEFAULT_SIGMA_PX, sigma_v: float = DEFAULT_SIGMA_V,
             sigma_w: float = DEFAULT_SIGMA_W, outlier_rate: float = 0.0,
             dropout: float = 0.08, min_track: int = 5, new_tracks: float = 6.5,
             flip_extrinsic: bool = False, faults: Faults | None = None,
             trajectory=None, time_stamps=None, dt: float = 0.1,
             name: str | None = None, K=None, baseline: float | None = None,
             pixel_dof: float | None = None) -> Dataset:
    """Simulate a stereo-inertial drive with ground truth.

    scenario: a built-in drive ("urban", "straight"), unless ``trajectory`` (T, 4, 4)
        world_T_imu poses are given (with ``time_stamps`` (T,), default ``1.5e9 + dt·k``);
        their body twists are ``log(T_t⁻¹ T_{t+1}) / τ_t`` and the ground truth is re-integrated
        from them (it matches the given poses to rounding).
    n_steps: T (for a trajectory: at most T, None for all).
    sigma_px (px), sigma_v (m/s), sigma_w (rad/s): noise std per component per step; the pose
        noise of one prediction is ``W ≈ τ² diag(σ_v² I₃, σ_ω² I₃)``.
    outlier_rate: fraction of observations replaced by a wrong association (ground truth in
        ``gt_outlier``). dropout: probability per step that a track is lost (after min_track
        steps). new_tracks: mean number of tracks started per step.
    flip_extrinsic: store ``diag(1,-1,-1,1) @ imu_T_cam`` as the real 03 file does (the
        returned dataset then carries the stored, flipped matrix, as a raw load would; the
        true one is in ``meta["true_imu_T_cam"]``).
    faults: :class:`Faults` applied to the measured velocities (and the pixels).
    K (3, 3), baseline (m): the stereo camera (default :data:`K_KITTI360`, :data:`BASELINE`).
    pixel_dof: Student-t pixels with ν = pixel_dof and scale σ_px: each observation's noise
        times ``√(ν/g)``, ``g ~ χ²_ν`` (a Gaussian scale mixture; ``meta["pixel_dof"]``).

    Deterministic for a seed: independent random streams drive the trajectory, the
    structure, the tracks, the pixel noise, the outliers and the velocity noise, so changing
    one noise level leaves the rest of the drive unchanged."""
    faults = faults or Faults()
    _check_arguments(outlier_rate, dropout, sigma_px, sigma_v, sigma_w)
    rng = _Streams.of(seed)
    stamps, gt, u, source = _ground_truth(scenario, n_steps, trajectory, time_stamps, dt,
                                          rng.traj)
    T = len(stamps)
    E_true = imu_T_cam_kitti360()
    K = K_KITTI360.copy() if K is None else np.asarray(K, float).copy()
    b = BASELINE if baseline is None else float(baseline)
    K_s = stereo_matrix(K, b)
    cam_T_world = inv_se3(E_true) @ inv_se3(gt)  # (T, 4, 4)
    landmarks, start, L = _feature_tracks(gt, cam_T_world, K_s, rng, new_tracks, dropout,
                                          min_track)
    obs_step, obs_landmark = _observation_rows(start, L)
    z_true, _ = project(cam_T_world, obs_step, landmarks[obs_landmark], K_s)
    z = z_true + sigma_px * rng.pix.standard_normal(z_true.shape)
    if pixel_dof is not None:
        if not (np.isfinite(pixel_dof) and pixel_dof > 0):
            raise ValueError(f"simulate: pixel_dof must be a finite number > 0, got {pixel_dof}")
        z = z_true + (z - z_true) * np.sqrt(pixel_dof / rng.pix.chisquare(pixel_dof, len(z)))[
            :, None]
    z, outlier = _wrong_associations(z, z_true, obs_step, T, outlier_rate, sigma_px, rng.out)
    z[:, 2] += faults.disparity_offset
    if faults.repeated_frames:
        z = _repeat_frames(z, z_true, obs_step, obs_landmark, cam_T_world,
                           landmarks, K_s, faults.repeated_frames, T)
    z = z.astype(np.float32).astype(np.float64)  # what the file stores
    v, w = _measured_velocities(u, stamps, faults, sigma_v, sigma_w, rng.vel)
    meta = _meta(source=source, seed=seed, stamps=stamps, sigma_px=sigma_px, sigma_v=sigma_v,
                 sigma_w=sigma_w, outlier_rate=outlier_rate, dropout=dropout,
                 min_track=min_track, new_tracks=new_tracks, flip_extrinsic=flip_extrinsic,
                 faults=faults, E_true=E_true)
    if pixel_dof is not None:
        meta["pixel_dof"] = float(pixel_dof)
    stored_E = FLIP @ E_true if flip_extrinsic else E_true
    return Dataset(time_stamps=stamps, obs_step=obs_step.astype(np.int64),
                   obs_landmark=obs_landmark.astype(np.int64), obs_z=z,
                   n_landmarks=len(landmarks), linear_velocity=v, angular_velocity=w,
                   K=K, b=b, imu_T_cam=stored_E, gt_poses=gt,
                   gt_landmarks=landmarks, meta=meta, name=name or f"sim-{source}-{seed}",
                   gt_outlier=outlier)


def _check_arguments(outlier_rate, dropout, sigma_px, sigma_v, sigma_w) -> None:
    if not 0 <= outlier_rate < 1:
        raise ValueError(f"simulate: outlier_rate must be in [0, 1), got {outlier_rate}")
    if not 0 < dropout <= 1:
        raise ValueError(f"simulate: dropout must be in (0, 1], got {dropout}")
    for name, x in (("sigma_px", sigma_px), ("sigma_v", sigma_v), ("sigma_w", sigma_w)):
        if not (isinstance(x, int | float | np.integer | np.floating) and not isinstance(x, bool)
                and np.isfinite(x) and x >= 0):
            raise ValueError(f"simulate: {name} must be a finite number >= 0 (a noise std), "
                             f"got {x!r}")


def _ground_truth(scenario, n_steps, trajectory, time_stamps, dt, rng):
    """Time stamps (T,), poses (T, 4, 4), true twists (T, 6) and the source's name: a built-in
    scenario, or the given trajectory re-integrated from its twists."""
    if trajectory is None:
        if (n_steps is None or isinstance(n_steps, bool)
                or not isinstance(n_steps, int | float | np.integer | np.floating)
                or not float(n_steps).is_integer() or n_steps < 2):
            raise ValueError(f"simulate: n_steps must be a whole number >= 2, got {n_steps!r}")
        stamps, gt, u = scenario_poses(scenario, int(n_steps), rng, dt)
        return stamps, gt, u, scenario
    P = np.asarray(trajectory, dtype=float)
    if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) < 2:
        raise ValueError(f"simulate: trajectory must be (T, 4, 4) poses with T >= 2, "
                         f"got shape {P.shape}")
    stamps = (1.5e9 + dt * np.arange(len(P)) if time_stamps is None
              else np.asarray(time_stamps, dtype=float).reshape(-1))
    if stamps.shape != (len(P),) or not (np.diff(stamps) > 0).all():
        raise ValueError("simulate: time_stamps must be (T,) and strictly increasing")
    T_use = len(P) if n_steps is None else min(int(n_steps), len(P))
    P, stamps = P[:T_use], stamps[:T_use]
    u = twists_from_poses(P, stamps)
    return stamps, integrate(P[0], u, np.diff(stamps)), u, "trajectory"


def _feature_tracks(gt, cam_T_world, K_s, rng: _Streams, new_tracks, dropout, min_track):
    """The scene along the path and the feature tracks chosen in it: landmarks (M, 3) world
    (landmark j = track j, numbered by start step), start steps (M,) and lengths (M,)."""
    T = len(gt)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0),
                                                          axis=1))])
    pts, s_pts = structure(gt, arc, rng.struct, Scene())
    first, length = visibility_runs(cam_T_world, arc, pts, s_pts, K_s)
    cand, start, L = tracks(first, length, T, rng.track, new_tracks, dropout, min_track)
    if len(cand) == 0:
        raise ValueError(f"simulate: no landmark is tracked in {T} steps (a track lasts at "
                         f"least min_track = {min_track} steps); simulate more steps")
    return pts[cand], start, L


def _observation_rows(start, L):
    """(obs_step, obs_landmark) of every step of every track, sorted by step, then landmark."""
    rep = np.repeat(np.arange(len(L)), L)
    offs = np.concatenate([[0], np.cumsum(L)[:-1]])
    step = start[rep] + (np.arange(int(L.sum())) - np.repeat(offs, L))
    order = np.lexsort((rep, step))
    return step[order], rep[order]


def _wrong_associations(z, z_true, obs_step, T, outlier_rate, sigma_px, rng):
    """Replace a fraction ``outlier_rate`` of the observations by the noisy pixels of another
    landmark seen at the same step. Returns the pixels and the (n,) bool outlier mask."""
    outlier = rng.random(len(obs_step)) < outlier_rate
    if outlier.any():
        starts = np.searchsorted(obs_step, np.arange(T + 1))
        cnt = (starts[1:] - starts[:-1])[obs_step]
        rows = np.nonzero(outlier & (cnt > 1))[0]
        outlier[:] = False
        outlier[rows] = True
        s0 = starts[obs_step[rows]]
        shift = 1 + np.floor(rng.random(len(rows)) * (cnt[rows] - 1)).astype(np.int64)
        other = s0 + (rows - s0 + shift) % cnt[rows]
        z[rows] = z_true[other] + sigma_px * rng.standard_normal((len(rows), 4))
    return z, outlier


def _repeat_frames(z, z_true, obs_step, obs_landmark, cam_T_world, landmarks, K_s, steps, T):
    """The pixels with the frames of ``steps`` repeated (:class:`Faults`): at a repeated step t
    a landmark seen at t-1 keeps its pixels of t-1; one first seen at t is where it was at t-1
    (its true pixels there plus the noise of its row)."""
    steps = sorted(int(t) for t in steps)
    if steps[0] < 1 or steps[-1] >= T:
        raise ValueError(f"simulate: Faults.repeated_frames must be steps in [1, {T - 1}], "
                         f"got {steps}")
    z = z.copy()
    M = int(obs_landmark.max()) + 1 if len(obs_landmark) else 1
    key = obs_step.astype(np.int64) * M + obs_landmark  # sorted
    for t in steps:
        rows = np.flatnonzero(obs_step == t)
        prev = key[rows] - M
        j = np.minimum(np.searchsorted(key, prev), len(key) - 1)
        seen = key[j] == prev
        z[rows[seen]] = z[j[seen]]
        new = rows[~seen]
        if len(new):
            zp, _ = project(cam_T_world, np.full(len(new), t - 1), landmarks[obs_landmark[new]],
                            K_s)
            z[new] = zp + (z[new] - z_true[new])
    return z


def _measured_velocities(u, stamps, faults: Faults, sigma_v, sigma_w, rng):
    """(T, 3) v and (T, 3) ω as the sensors report them: the true twists with the
    :class:`Faults` applied, plus noise (v's draws first, then ω's)."""
    T = len(stamps)
    u_meas = u.copy()
    if faults.time_offset:
        ts = stamps + faults.time_offset
        u_meas = np.stack([np.interp(ts, stamps, u[:, i]) for i in range(6)], axis=1)
    v = faults.velocity_scale * u_meas[:, :3] + sigma_v * rng.standard_normal((T, 3))
    w = (u_meas[:, 3:] @ exp_so3(np.asarray(faults.omega_rotation, float)).T
         + np.asarray(faults.gyro_bias, float) + sigma_w * rng.standard_normal((T, 3)))
    return v, w


def _meta(*, source, seed, stamps, sigma_px, sigma_v, sigma_w, outlier_rate, dropout,
          min_track, new_tracks, flip_extrinsic, faults: Faults, E_true) -> dict:
    """The simulator's parameters, as stored in the file's ``meta_json``."""
    tau_med = float(np.median(np.diff(stamps)))
    return {
        "generator": "vislam_lib.data.sim.simulate",
        "scenario": source, "seed": int(seed), "n_steps": len(stamps),
        "sigma_px": float(sigma_px), "sigma_v": float(sigma_v), "sigma_w": float(sigma_w),
        "W_diag": [float(tau_med**2 * sigma_v**2)] * 3 + [float(tau_med**2 * sigma_w**2)] * 3,
        "outlier_rate": float(outlier_rate), "dropout": float(dropout),
        "min_track": int(min_track), "new_tracks": float(new_tracks),
        "flip_extrinsic": bool(flip_extrinsic), "faults": faults.as_dict(),
        "true_imu_T_cam": np.round(E_true, 12).tolist(),
        "image_size": list(IMAGE_SIZE), "depth_range": list(DEPTH_RANGE),
    }
