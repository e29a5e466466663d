"""A stereo visual-inertial simulator with ground truth, in the course's data format.

The model, exactly as the filters assume it (DESIGN §1):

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
  never seen again after its track ends.

>>> ds = simulate(n_steps=50, seed=1)
>>> ds.n_steps, ds.has_ground_truth
(50, True)
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..core.camera import stereo_matrix
from ..core.lie import exp_se3, exp_so3, inv_se3, log_se3, log_so3, make_pose
from .course_files import FLIP, Dataset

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
IMAGE_SIZE = (1408, 376)  # width, height (px), KITTI-360 rectified
DEPTH_RANGE = (1.5, 60.0)  # m, visible depths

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
        of the true twists between steps, held constant beyond the ends)."""

    gyro_bias: tuple = (0.0, 0.0, 0.0)
    omega_rotation: tuple = (0.0, 0.0, 0.0)
    velocity_scale: float = 1.0
    time_offset: float = 0.0

    def as_dict(self) -> dict:
        return {k: (list(map(float, v)) if isinstance(v, tuple | list | np.ndarray) else float(v))
                for k, v in dataclasses.asdict(self).items()}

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
    # segments: (kind, duration, turn angle, target speed)
    segs, total, kind = [], 0.0, "straight"
    while total < t[-1] + 30:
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


def _euler_zyx(yaw, pitch, roll):
    z = np.zeros_like(yaw)
    Rz = exp_so3(np.stack([z, z, yaw], -1))
    Ry = exp_so3(np.stack([z, pitch, z], -1))
    Rx = exp_so3(np.stack([roll, z, z], -1))
    return Rz @ Ry @ Rx


# ====================================================================== structure
@dataclass(frozen=True)
class _Scene:
    """Where the landmarks of a drive are (per metre of path, both sides together)."""

    facade_density: float = 30.0  # candidate points per m of path
    facade_lateral: tuple = (6.0, 25.0)  # m, facade distance from the path, per block
    facade_block: tuple = (15.0, 60.0)  # m, length of a block of constant facade distance
    facade_gap: float = 0.15  # probability that a block has no facade (a side street)
    facade_height: tuple = (-1.0, 12.0)  # m relative to the IMU
    pole_rate: float = 0.08  # poles per m of path
    pole_lateral: tuple = (3.5, 7.0)
    pole_points: int = 4
    pole_height: tuple = (-1.0, 5.0)
    far_density: float = 6.0  # candidate points per m
    far_lateral: tuple = (25.0, 45.0)
    far_height: tuple = (0.0, 25.0)
    clearance: float = 3.0  # m, no landmark closer than this to the path (horizontally)


def _structure(poses, arc, rng, scene: _Scene):
    """Candidate landmarks (N, 3) world and their arc positions (N,) along the path."""
    L = arc[-1]
    pts, s_all = [], []

    def place(s, lateral, height):
        k = np.clip(np.searchsorted(arc, s), 0, len(arc) - 1)
        P = poses[k]
        fwd = P[:, :3, 0]
        fwd = fwd / np.linalg.norm(fwd, axis=1, keepdims=True)
        left = np.stack([-fwd[:, 1], fwd[:, 0], np.zeros(len(s))], axis=1)
        left /= np.linalg.norm(left, axis=1, keepdims=True)
        up = np.array([0.0, 0.0, 1.0])
        p = P[:, :3, 3] + (s - arc[k])[:, None] * fwd + lateral[:, None] * left \
            + height[:, None] * up
        pts.append(p)
        s_all.append(s)

    for side in (-1.0, 1.0):  # facades: blocks of constant distance, with gaps
        edges = [-20.0]
        while edges[-1] < L + 80:
            edges.append(edges[-1] + rng.uniform(*scene.facade_block))
        edges = np.array(edges)
        dist = rng.uniform(*scene.facade_lateral, len(edges) - 1)
        gap = rng.random(len(edges) - 1) < scene.facade_gap
        n = rng.poisson(scene.facade_density / 2 * (edges[-1] - edges[0]))
        s = rng.uniform(edges[0], edges[-1], n)
        b = np.searchsorted(edges, s, side="right") - 1
        keep = ~gap[b]
        s, b = s[keep], b[keep]
        lateral = side * (dist[b] + rng.normal(0.0, 0.4, len(s)))
        place(s, lateral, rng.uniform(*scene.facade_height, len(s)))
    n_poles = rng.poisson(scene.pole_rate * (L + 100))
    s_pole = rng.uniform(-20, L + 80, n_poles)
    lat_pole = rng.choice([-1.0, 1.0], n_poles) * rng.uniform(*scene.pole_lateral, n_poles)
    k = scene.pole_points
    place(np.repeat(s_pole, k), np.repeat(lat_pole, k),
          rng.uniform(*scene.pole_height, n_poles * k))
    n_far = rng.poisson(scene.far_density * (L + 100))
    s_far = rng.uniform(-20, L + 80, n_far)
    place(s_far, rng.choice([-1.0, 1.0], n_far) * rng.uniform(*scene.far_lateral, n_far),
          rng.uniform(*scene.far_height, n_far))
    pts, s_all = np.concatenate(pts), np.concatenate(s_all)
    # keep the road clear: no point within `clearance` of the driven path
    from scipy.spatial import cKDTree

    d, _ = cKDTree(poses[:, :2, 3]).query(pts[:, :2])
    ok = d >= scene.clearance
    return pts[ok], s_all[ok]


def _project(cam_T_world, steps, pts, K_s):
    """Stereo pixels (n, 4) and depth (n,) of points pts (n, 3) seen at steps (n,)."""
    G = cam_T_world[steps]
    q = np.einsum("nij,nj->ni", G[:, :3, :3], pts) + G[:, :3, 3]
    depth = q[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x, y = q[:, 0] / depth, q[:, 1] / depth
        fb = -K_s[2, 3]  # fsu·b
        uL = K_s[0, 0] * x + K_s[0, 2]
        vL = K_s[1, 1] * y + K_s[1, 2]
        uR = uL - fb / depth
    return np.stack([uL, vL, uR, vL], axis=1), depth


def _visible(z, depth):
    W, H = IMAGE_SIZE
    return ((depth >= DEPTH_RANGE[0]) & (depth <= DEPTH_RANGE[1])
            & (z[:, 0] >= 0) & (z[:, 0] < W) & (z[:, 2] >= 0) & (z[:, 2] < W)
            & (z[:, 1] >= 0) & (z[:, 1] < H))


def _visibility_runs(cam_T_world, arc, pts, s_pts, K_s, back=75.0, ahead=15.0,
                     chunk=4000):
    """For each candidate, its longest run of consecutive visible steps.

    Returns (first_step (N,), length (N,)), length 0 when never visible. Only the steps whose
    arc position is within ``[s - back, s + ahead]`` of the point's are tested."""
    N = len(pts)
    lo = np.searchsorted(arc, s_pts - back)
    hi = np.searchsorted(arc, s_pts + ahead, side="right")
    first = np.zeros(N, np.int64)
    length = np.zeros(N, np.int64)
    for c0 in range(0, N, chunk):
        c1 = min(N, c0 + chunk)
        cnt = np.maximum(hi[c0:c1] - lo[c0:c1], 0)
        tot = int(cnt.sum())
        if tot == 0:
            continue
        cand = np.repeat(np.arange(c0, c1), cnt)
        offs = np.concatenate([[0], np.cumsum(cnt)[:-1]])
        steps = lo[cand] + (np.arange(tot) - np.repeat(offs, cnt))
        z, depth = _project(cam_T_world, steps, pts[cand], K_s)
        vis = _visible(z, depth)
        same_prev = np.concatenate([[False], cand[1:] == cand[:-1]])
        same_next = np.concatenate([cand[1:] == cand[:-1], [False]])
        prev_vis = np.concatenate([[False], vis[:-1]]) & same_prev
        next_vis = np.concatenate([vis[1:], [False]]) & same_next
        starts = np.nonzero(vis & ~prev_vis)[0]
        ends = np.nonzero(vis & ~next_vis)[0]
        if len(starts) == 0:
            continue
        run_len = ends - starts + 1
        run_cand = cand[starts]
        order = np.lexsort((-run_len, run_cand))  # per candidate, longest (then first) run
        run_cand, run_len, run_start = run_cand[order], run_len[order], steps[starts][order]
        u, i = np.unique(run_cand, return_index=True)
        first[u] = run_start[i]
        length[u] = run_len[i]
    return first, length


def _tracks(first, length, n_steps, rng, new_tracks, dropout, min_track):
    """Choose the feature tracks: about ``new_tracks`` new ones per step among the candidates.

    Each usable candidate (visible for ≥ min_track steps) gets a start step uniform in its
    visible run and a length ``min_track - 1 + Geometric(dropout)`` cut at the end of the run;
    at each step a Poisson(new_tracks) number of the candidates starting there is kept.
    Returns (candidate index, start, length) of the kept tracks, ordered by start."""
    # a candidate already visible at step 0 may have been tracked since before the drive
    # starts: its run is extended back by `lead` steps, and tracks are cut at step 0
    lead = 4 * int(np.ceil(1 / dropout))
    ok = np.nonzero((length >= min_track) | ((first == 0) & (length > 0)))[0]
    f, n = first[ok].copy(), length[ok].copy()
    f[f == 0] -= lead
    n[f < 0] += lead
    start = f + np.floor(rng.random(len(ok)) * np.maximum(n - min_track + 1, 1)).astype(np.int64)
    want = min_track - 1 + rng.geometric(dropout, len(ok))
    L = np.minimum(want, f + n - start)
    tie = rng.random(len(ok))
    order = np.lexsort((tie, start))
    ok, start, L = ok[order], start[order], L[order]
    slot = np.clip(start + lead, 0, n_steps + lead - 1)  # steps -lead .. n_steps-1
    counts = np.bincount(slot, minlength=n_steps + lead)
    bounds = np.concatenate([[0], np.cumsum(counts)])
    rank = np.arange(len(start)) - bounds[slot]
    quota = rng.poisson(new_tracks, n_steps + lead)
    keep = (start < n_steps) & (rank < quota[slot])
    cut = np.maximum(-start, 0)  # steps before the drive
    L = L - cut
    start = start + cut
    keep &= L >= min_track
    return ok[keep], start[keep], L[keep]


# ====================================================================== simulate
def simulate(scenario: str = "urban", n_steps: int | None = 1000, seed: int = 0,
             sigma_px: float = DEFAULT_SIGMA_PX, sigma_v: float = DEFAULT_SIGMA_V,
             sigma_w: float = DEFAULT_SIGMA_W, outlier_rate: float = 0.0,
             dropout: float = 0.08, min_track: int = 5, new_tracks: float = 6.5,
             flip_extrinsic: bool = False, faults: Faults | None = None,
             trajectory=None, time_stamps=None, dt: float = 0.1,
             name: str | None = None) -> Dataset:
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
    faults: :class:`Faults` applied to the measured velocities.

    Deterministic for a seed: independent random streams drive the trajectory, the
    structure, the tracks, the pixel noise, the outliers and the velocity noise, so changing
    one noise level leaves the rest of the drive unchanged."""
    faults = faults or Faults()
    if not 0 <= outlier_rate < 1:
        raise ValueError(f"simulate: outlier_rate must be in [0, 1), got {outlier_rate}")
    if not 0 < dropout <= 1:
        raise ValueError(f"simulate: dropout must be in (0, 1], got {dropout}")
    if min(sigma_px, sigma_v, sigma_w) < 0:
        raise ValueError("simulate: noise standard deviations must be >= 0")
    ss = np.random.SeedSequence(int(seed))
    r_traj, r_struct, r_track, r_pix, r_out, r_vel = (np.random.default_rng(s)
                                                      for s in ss.spawn(6))
    if trajectory is None:
        if n_steps is None or n_steps < 2:
            raise ValueError(f"simulate: n_steps must be >= 2, got {n_steps}")
        stamps, gt, u = scenario_poses(scenario, int(n_steps), r_traj, dt)
        source = scenario
    else:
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
        gt = integrate(P[0], u, np.diff(stamps))
        source = "trajectory"
    T = len(stamps)
    E_true = imu_T_cam_kitti360()
    K_s = stereo_matrix(K_KITTI360, BASELINE)
    cam_T_world = inv_se3(E_true) @ inv_se3(gt)  # (T, 4, 4)

    # ------------------------------------------------ landmarks and tracks
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0),
                                                          axis=1))])
    pts, s_pts = _structure(gt, arc, r_struct, _Scene())
    first, length = _visibility_runs(cam_T_world, arc, pts, s_pts, K_s)
    cand, start, L = _tracks(first, length, T, r_track, new_tracks, dropout, min_track)
    landmarks = pts[cand]  # landmark j = track j, numbered by start step
    M = len(cand)
    if M == 0:
        raise ValueError(f"simulate: no landmark is tracked in {T} steps (a track lasts at "
                         f"least min_track = {min_track} steps); simulate more steps")
    rep = np.repeat(np.arange(M), L)
    offs = np.concatenate([[0], np.cumsum(L)[:-1]])
    step = start[rep] + (np.arange(int(L.sum())) - np.repeat(offs, L))
    order = np.lexsort((rep, step))
    obs_step, obs_landmark = step[order], rep[order]
    z_true, _ = _project(cam_T_world, obs_step, landmarks[obs_landmark], K_s)
    z = z_true + sigma_px * r_pix.standard_normal(z_true.shape)

    # ------------------------------------------------ wrong associations
    n_obs = len(obs_step)
    outlier = r_out.random(n_obs) < outlier_rate
    if outlier.any():
        starts = np.searchsorted(obs_step, np.arange(T + 1))
        cnt = (starts[1:] - starts[:-1])[obs_step]
        rows = np.nonzero(outlier & (cnt > 1))[0]
        outlier[:] = False
        outlier[rows] = True
        s0 = starts[obs_step[rows]]
        shift = 1 + np.floor(r_out.random(len(rows)) * (cnt[rows] - 1)).astype(np.int64)
        other = s0 + (rows - s0 + shift) % cnt[rows]
        z[rows] = z_true[other] + sigma_px * r_out.standard_normal((len(rows), 4))
    z = z.astype(np.float32).astype(np.float64)  # what the file stores

    # ------------------------------------------------ measured velocities
    u_meas = u.copy()
    if faults.time_offset:
        ts = stamps + faults.time_offset
        u_meas = np.stack([np.interp(ts, stamps, u[:, i]) for i in range(6)], axis=1)
    v = faults.velocity_scale * u_meas[:, :3] + sigma_v * r_vel.standard_normal((T, 3))
    w = (u_meas[:, 3:] @ exp_so3(np.asarray(faults.omega_rotation, float)).T
         + np.asarray(faults.gyro_bias, float) + sigma_w * r_vel.standard_normal((T, 3)))

    stored_E = FLIP @ E_true if flip_extrinsic else E_true
    tau_med = float(np.median(np.diff(stamps)))
    meta = {
        "generator": "vislam_lib.data.sim.simulate",
        "scenario": source, "seed": int(seed), "n_steps": int(T),
        "sigma_px": float(sigma_px), "sigma_v": float(sigma_v), "sigma_w": float(sigma_w),
        "W_diag": [float(tau_med**2 * sigma_v**2)] * 3 + [float(tau_med**2 * sigma_w**2)] * 3,
        "outlier_rate": float(outlier_rate), "dropout": float(dropout),
        "min_track": int(min_track), "new_tracks": float(new_tracks),
        "flip_extrinsic": bool(flip_extrinsic), "faults": faults.as_dict(),
        "true_imu_T_cam": np.round(E_true, 12).tolist(),
        "image_size": list(IMAGE_SIZE), "depth_range": list(DEPTH_RANGE),
    }
    return Dataset(time_stamps=stamps, obs_step=obs_step.astype(np.int64),
                   obs_landmark=obs_landmark.astype(np.int64), obs_z=z, n_landmarks=int(M),
                   linear_velocity=v, angular_velocity=w, K=K_KITTI360.copy(), b=BASELINE,
                   imu_T_cam=stored_E, gt_poses=gt, gt_landmarks=landmarks, meta=meta,
                   name=name or f"sim-{source}-{seed}", gt_outlier=outlier)
