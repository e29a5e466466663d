"""Diagnose the motion model of a drive from its stereo observations (issue 10).

The report's model drives the IMU pose with the measured twist, ``T_{k+1} = T_k exp(τ_k u_k^)``
(``u = [v; ω]``, right perturbation). On the course's real data this model is inconsistent
with the camera (DESIGN §7). This module measures how:

1. :func:`frame_pairs` — every landmark seen at two consecutive steps (and the steps whose
   observations are exact copies of the step before: :meth:`FramePairs.repeated`);
2. :func:`visual_odometry` — for every step the relative IMU pose ``ΔT_k = T_k⁻¹ T_{k+1}``
   from stereo alone (a two-view bundle adjustment of all steps at once, optionally with a
   global disparity offset of the stereo pair);
3. :func:`fit_motion_model` — a robust least-squares fit over the whole drive of the
   parameters of a :class:`MotionModel` (gyro bias, a rotation between the frames of ω and v,
   a velocity scale, a time offset, a residual extrinsic rotation) to the visual twists, with
   1σ from the Jacobian and from a block bootstrap over steps; :func:`fit_reprojection` fits
   the same parameters to the frame-to-frame reprojection error directly;
4. :func:`fit_level_drift` — a check that needs no camera: a car's roll and pitch stay
   within a few degrees, so the integrated ω_x, ω_y must not drift.

:func:`reprojection_errors` and :func:`dead_reckon` judge any model by the median
frame-to-frame reprojection error and the dead-reckoned altitude range; the Jacobian a
filter with a gyro-bias state needs is :func:`vislam_lib.core.predict.gyro_bias_jacobian`.

The measurement model the parameters describe (every frame is the IMU frame the extrinsic
defines; "true" is what moves the camera)::

    ω_meas(t) = R_e R ω(t - δt) + b,   v_meas(t) = s R_e v(t - δt),

with ``R = exp(omega_rotation^)`` (the gyro frame is rotated from the velocity frame),
``R_e = exp(extrinsic_rotation^)`` (both velocity frames are rotated from the frame the
extrinsic gives, i.e. a residual extrinsic rotation), ``b = gyro_bias`` in the gyro's own
frame, ``s = velocity_scale`` and ``δt = time_offset``. The corrected twist that drives
``t_k -> t_{k+1}`` inverts it::

    ω = Rᵀ R_eᵀ (ω_meas(t_k + δt) - b),   v = R_eᵀ v_meas(t_k + δt) / s,

with ``u_meas(t_k + δt) ≈ u_{k+j} + δt u̇_{k+j}`` (``j = sample_shift``, an integer shift of
the samples; ``u̇`` a smoothed derivative). With noisy velocities the fitted δt is shrunk
towards 0 a little (noise in u̇): the simulated tests recover an injected offset within 2σ
when σ_v ≈ 0.05 m/s; the real 03 changes fast enough for this not to matter.
:func:`vislam_lib.data.sim.simulate` with ``Faults(time_offset=a)`` samples the velocities at
``t + a``, which this model recovers as ``δt = -a``. The default :class:`MotionModel` is
the report's model.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from ..core.camera import TriangulationLimits, dpi_dq, stereo_matrix, triangulate
from ..core.errors import InputError
from ..core.lie import exp_se3, exp_so3, inv_se3, left_jacobian_se3, log_se3, odot
from ..data import Dataset

__all__ = [
    "MotionModel",
    "PARAMETERS",
    "ALL_POINTS",
    "FramePairs",
    "frame_pairs",
    "VisualOdometry",
    "visual_odometry",
    "with_disparity_offset",
    "corrected_twists",
    "relative_poses",
    "reprojection_errors",
    "dead_reckon",
    "compose_steps",
    "span_errors",
    "altitude_range",
    "ModelFit",
    "fit_motion_model",
    "fit_reprojection",
    "fit_level_drift",
]

#: every point with positive disparity (the metric of DESIGN §7 and data/README.md)
ALL_POINTS = TriangulationLimits(min_disparity=0.0, min_depth=0.0, max_depth=np.inf)


# ---------------------------------------------------------------- the model
@dataclass(frozen=True)
class MotionModel:
    """Corrections of the measured twists (the equations are in the module docstring).

    gyro_bias: (3,) rad/s, in the gyro frame, ``ω_meas = ... + b``;
    omega_rotation: (3,) rotation vector of R, ``ω_meas = R ω`` (gyro frame vs velocity frame);
    velocity_scale: s, ``v_meas = s v``;
    time_offset: δt (s): the twist over ``[t_k, t_{k+1}]`` is ``u_meas(t_k + δt)`` (δt > 0:
    the velocities are reported δt late);
    extrinsic_rotation: (3,) rotation vector of R_e, rotating both v and ω (the camera is at
    ``R_e⁻¹ imu_T_cam``);
    sample_shift: integer j, the twist over ``[t_k, t_{k+1}]`` starts from sample ``k + j``
    (clamped to the drive).
    """

    gyro_bias: tuple = (0.0, 0.0, 0.0)
    omega_rotation: tuple = (0.0, 0.0, 0.0)
    velocity_scale: float = 1.0
    time_offset: float = 0.0
    extrinsic_rotation: tuple = (0.0, 0.0, 0.0)
    sample_shift: int = 0

    def as_dict(self) -> dict:
        return {f.name: np.atleast_1d(np.asarray(getattr(self, f.name), float))
                for f in fields(self)}


#: the parameters a fit can free: for a vector, the components fitted (the others keep the
#: base value); None for a scalar. Left out: a roll of R_e (v is almost along x, and for ω a
#: roll of R_e is a roll of R) and a rotation of R about z (it mixes ω_x and ω_y only,
#: which a car hardly excites: the fit is then degenerate)
PARAMETERS = {
    "gyro_bias": (0, 1, 2),
    "omega_rotation": (0, 1),
    "velocity_scale": None,
    "time_offset": None,
    "extrinsic_rotation": (1, 2),
}

#: typical sizes of the parameters (finite-difference steps and convergence)
_X_SCALE = {"gyro_bias": 1e-2, "omega_rotation": 1e-1, "velocity_scale": 1e-2,
            "time_offset": 1e-2, "extrinsic_rotation": 1e-2}


def _size(name) -> int:
    comps = PARAMETERS[name]
    return 1 if comps is None else len(comps)


def _model_from_vector(theta, free, base: MotionModel) -> MotionModel:
    kw, i = {}, 0
    for name in free:
        n = _size(name)
        x = np.asarray(theta[i:i + n], float)
        i += n
        comps = PARAMETERS[name]
        if comps is None:
            kw[name] = float(x[0])
        else:
            vec = np.array(getattr(base, name), float)
            vec[list(comps)] = x
            kw[name] = tuple(float(c) for c in vec)
    return replace(base, **kw)


def _vector_from_model(model: MotionModel, free) -> np.ndarray:
    d = model.as_dict()
    out = [d[name] if PARAMETERS[name] is None else d[name][list(PARAMETERS[name])]
           for name in free]
    return np.concatenate(out) if out else np.zeros(0)


def _labels(free) -> list:
    out = []
    for name in free:
        comps = PARAMETERS[name]
        out += [name] if comps is None else [f"{name}[{i}]" for i in comps]
    return out


def _check_free(free) -> tuple:
    free = (free,) if isinstance(free, str) else tuple(free)
    bad = [f for f in free if f not in PARAMETERS]
    if bad:
        raise InputError(f"unknown model parameter(s) {bad}; expected some of {list(PARAMETERS)}")
    return free


def _u_dot(ds: Dataset) -> np.ndarray:
    """(T, 6) smoothed time derivative of the measured twists: a Savitzky-Golay derivative
    over 15 samples (quadratic). Filtering only the derivative, and strongly, keeps the noise
    of the samples out of a time-offset fit (noise in the regressor would shrink δt)."""
    from scipy.signal import savgol_filter

    if ds.n_steps < 15:
        raise InputError(f"a time offset needs at least 15 steps, got {ds.n_steps}")
    return savgol_filter(ds.twists, 15, 2, deriv=1, delta=float(np.median(ds.tau)), axis=0)


def _twist_at(ds: Dataset, dt: float, shift: int = 0, u_dot=None) -> np.ndarray:
    """(T-1, 6) measured twists for the steps: sample ``k + shift`` moved by a time offset,
    ``u + δt u̇`` (first order; u̇ from :func:`_u_dot` unless given)."""
    rows = np.clip(np.arange(ds.n_steps - 1) + int(shift), 0, ds.n_steps - 1)
    u = ds.twists
    if dt == 0.0:
        return u[rows]
    u_dot = _u_dot(ds) if u_dot is None else u_dot
    return (u + dt * u_dot)[rows]


def corrected_twists(ds: Dataset, model: MotionModel | None = None, u_dot=None) -> np.ndarray:
    """(T-1, 6) twists ``[v; ω]`` (IMU frame) that drive step k -> k+1 under ``model``
    (``u_dot``: a precomputed :func:`_u_dot`, to save time in fits)."""
    model = model or MotionModel()
    u = _twist_at(ds, float(model.time_offset), int(model.sample_shift), u_dot)
    Re = exp_so3(np.asarray(model.extrinsic_rotation, float))
    R = exp_so3(np.asarray(model.omega_rotation, float))
    v = u[:, :3] @ Re / float(model.velocity_scale)  # R_eᵀ v / s, row-wise
    w = (u[:, 3:] - np.asarray(model.gyro_bias, float)) @ Re @ R  # Rᵀ R_eᵀ (ω - b)
    return np.concatenate([v, w], axis=1)


def relative_poses(ds: Dataset, model: MotionModel | None = None, still=None) -> np.ndarray:
    """(T-1, 4, 4) model relative poses ``ΔT_k = exp(τ_k u_k^) = T_k⁻¹ T_{k+1}``; steps where
    the (T-1,) bool mask ``still`` is True do not move (e.g. repeated frames)."""
    u = corrected_twists(ds, model)
    if still is not None:
        u = np.where(np.asarray(still, bool)[:, None], 0.0, u)
    return exp_se3(ds.tau[:, None] * u)


def compose_steps(D, gap: int) -> np.ndarray:
    """(T-1, 4, 4) products ``D_k D_{k+1} ... D_{k+gap-1}`` of (T-1, 4, 4) relative poses
    (identity where the product would run past the end): the relative pose of k and k + gap."""
    D = np.asarray(D, float)
    out = np.broadcast_to(np.eye(4), D.shape).copy()
    n = len(D) - int(gap) + 1
    if n > 0:
        acc = D[:n].copy()
        for j in range(1, int(gap)):
            acc = acc @ D[j:j + n]
        out[:n] = acc
    return out


def dead_reckon(ds: Dataset, model: MotionModel | None = None, still=None) -> np.ndarray:
    """(T, 4, 4) world_T_imu from integrating the model from the identity."""
    D = relative_poses(ds, model, still)
    poses = np.empty((len(D) + 1, 4, 4))
    poses[0] = np.eye(4)
    for k in range(len(D)):
        poses[k + 1] = poses[k] @ D[k]
    return poses


def altitude_range(poses) -> float:
    """Range (m) of the world z of the positions of (T, 4, 4) poses."""
    z = np.asarray(poses)[:, 2, 3]
    return float(z.max() - z.min())


# ---------------------------------------------------------------- frame pairs
@dataclass
class FramePairs:
    """Landmarks seen at steps k and k+1 (n rows, sorted by k).

    step: (n,) k; landmark: (n,) index; z0, z1: (n, 4) pixels at k and k+1;
    p0: (n, 3) point triangulated at k in the left optical frame; J0: (n, 3, 4) dp0/dz0;
    starts: (T,) offsets, pair k holds rows ``starts[k]:starts[k+1]``;
    gap: the pairs relate steps k and k + gap (1: consecutive steps)."""

    step: np.ndarray
    landmark: np.ndarray
    z0: np.ndarray
    z1: np.ndarray
    p0: np.ndarray
    J0: np.ndarray
    starts: np.ndarray
    gap: int = 1

    @property
    def counts(self) -> np.ndarray:
        """(T-1,) number of correspondences of each step pair."""
        return np.diff(self.starts)

    def repeated(self) -> np.ndarray:
        """(T-1,) bool: step pairs whose every correspondence has ``z_{k+1} == z_k`` exactly
        (a repeated frame: the observations say the camera did not move)."""
        same = np.all(self.z1 == self.z0, axis=1).astype(float)
        n = self.counts
        s = np.zeros(len(n))
        has = n > 0
        s[has] = np.add.reduceat(same, self.starts[:-1][has])
        return has & (s == n)


def frame_pairs(ds: Dataset, limits: TriangulationLimits | None = ALL_POINTS,
                gap: int = 1) -> FramePairs:
    """Find every landmark observed at steps k and k + ``gap`` (consecutive steps by default)
    with positive disparity at both and a valid triangulation (``limits``) at k; triangulate
    it there. Pair k then relates the poses k and k + gap."""
    if int(gap) < 1:
        raise InputError(f"frame_pairs: gap must be >= 1 step, got {gap}")
    M = int(ds.n_landmarks)
    key = ds.obs_step.astype(np.int64) * M + ds.obs_landmark
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    nxt = key_s + int(gap) * M
    j = np.searchsorted(key_s, nxt)
    j_c = np.minimum(j, len(key_s) - 1)
    hit = (j < len(key_s)) & (key_s[j_c] == nxt)
    i0, i1 = order[hit], order[j_c[hit]]
    z0, z1 = ds.obs_z[i0], ds.obs_z[i1]
    p0, J0, valid = triangulate(z0, ds.K, ds.b, limits)
    valid &= (z1[:, 0] - z1[:, 2]) > 0
    i0, i1 = i0[valid], i1[valid]
    step = ds.obs_step[i0]
    o = np.argsort(step, kind="stable")
    step = step[o]
    starts = np.searchsorted(step, np.arange(ds.n_steps))
    return FramePairs(step=step, landmark=ds.obs_landmark[i0][o], z0=z0[valid][o],
                      z1=z1[valid][o], p0=p0[valid][o], J0=J0[valid][o], starts=starts,
                      gap=int(gap))


def _predict(pairs: FramePairs, ds: Dataset, D, imu_T_cam=None, with_jacobians=False):
    """Reproject the points of ``pairs`` at k+1 through relative IMU poses D (T-1, 4, 4).

    Returns the (n, 4) predicted pixels and, with Jacobians, ``H`` (n, 4, 6) = dz/dδ for
    ``ΔT exp(δ^)`` and ``B`` (n, 4, 4) = dz/dz0 (through the triangulation)."""
    X = ds.imu_T_cam if imu_T_cam is None else imu_T_cam
    oTi = inv_se3(X)
    Ks = stereo_matrix(ds.K, ds.b)
    s = pairs.p0 @ X[:3, :3].T + X[:3, 3]  # IMU coordinates at k
    Di = inv_se3(D)[pairs.step]  # (n, 4, 4)
    s1 = np.einsum("nij,nj->ni", Di[:, :3, :3], s) + Di[:, :3, 3]
    q = s1 @ oTi[:3, :3].T + oTi[:3, 3]
    qh = np.concatenate([q, np.ones((len(q), 1))], axis=1)
    z = (qh / qh[:, 2:3]) @ Ks.T
    if not with_jacobians:
        return z
    A = Ks @ dpi_dq(qh)  # (n, 4, 4)
    H = -(A @ oTi) @ odot(s1)  # (n, 4, 6)
    Rc = oTi[:3, :3] @ Di[:, :3, :3] @ X[:3, :3]  # optical k -> optical k+1 rotation
    B = A[:, :, :3] @ Rc @ pairs.J0
    return z, H, B


def reprojection_errors(pairs: FramePairs, ds: Dataset, D, imu_T_cam=None) -> np.ndarray:
    """(n,) norms (px) of the 4-D stereo residuals ``z_{k+1} - K_s π(oTi ΔT_k⁻¹ iTc p_k)``
    of every frame pair under the relative poses D (T-1, 4, 4). Their median is the
    frame-to-frame reprojection error of DESIGN §7."""
    z = _predict(pairs, ds, np.asarray(D, float), imu_T_cam)
    return np.linalg.norm(pairs.z1 - z, axis=1)


# ---------------------------------------------------------------- visual odometry
@dataclass
class VisualOdometry:
    """Frame-to-frame relative IMU poses measured from stereo alone.

    D: (T-1, 4, 4) ``T_k⁻¹ T_{k+gap}``; info: (T-1, 6, 6) information of a right perturbation
    of D (σ_px = 1 unless given); n: (T-1,) correspondences used; valid: (T-1,) bool
    (enough points and a well-conditioned fit); inlier: (n_corr,) bool (Huber weight 1);
    twist: (T-1, 6) ``log(D)/(t_{k+gap} - t_k)``, the visual twist ``[v; ω]`` in the IMU
    frame (gap = 1 unless the pairs span more steps);
    repeated: (T-1,) bool, repeated frames (:meth:`FramePairs.repeated`), zero visual motion;
    disparity_offset, disparity_offset_sigma: the fitted c (px) and its 1σ, if estimated."""

    D: np.ndarray
    info: np.ndarray
    n: np.ndarray
    valid: np.ndarray
    inlier: np.ndarray
    twist: np.ndarray
    sigma_px: float
    repeated: np.ndarray
    disparity_offset: float = 0.0
    disparity_offset_sigma: float = np.nan


def _whitening(B, sigma_px):
    """(n, 4, 4) L⁻¹ with ``L Lᵀ = σ² (I + B Bᵀ)``, the residual covariance when z1 and the
    triangulated z0 both carry pixel noise σ."""
    S = sigma_px**2 * (np.eye(4) + B @ np.swapaxes(B, -1, -2))
    L = np.linalg.cholesky(S)
    return np.linalg.inv(L)


def _reduce(x, seg, has, n_pairs):
    """Sum rows of x (n, ...) over the pairs (contiguous segments starting at ``seg``)."""
    out = np.zeros((n_pairs,) + x.shape[1:])
    out[has] = np.add.reduceat(x, seg[has], axis=0)
    return out


def visual_odometry(ds: Dataset, pairs: FramePairs | None = None, D0=None, sigma_px: float = 1.0,
                    huber: float = 3.0, iterations: int = 5, min_points: int = 6,
                    estimate_disparity_offset: bool = False) -> VisualOdometry:
    """Estimate every relative IMU pose ``ΔT_k`` from the stereo points seen at k and k+1
    (k and k + gap for ``frame_pairs(..., gap=gap)``).

    A two-view stereo bundle adjustment for every pair at once: the unknowns are ``ΔT_k``
    (``ΔT ← ΔT exp(δ^)``) and each point in the left optical frame at k, in inverse depth
    ``q = [a, b, 1, ρ] ~ [x, y, z, 1]/z``; the residuals are the 8 pixels
    ``z_k - K_s q`` and ``z_{k+1} - K_s π(oTi ΔT⁻¹ iTc q)``, Huber-weighted at ``huber`` σ
    (σ = ``sigma_px``) per point. Each Gauss-Newton step eliminates the points (3x3 blocks,
    Schur complement) and solves one 6x6 system per pair. Unlike reprojecting a triangulated
    point, this has no O(σ²/d²) bias from the noise of the disparity d.

    estimate_disparity_offset: also fit one global offset c (px) of the right image's u,
    ``uR_meas = uR + c`` (so the true disparity is ``d_meas + c``): the stereo depth must then
    agree with the depth from motion parallax over the whole drive. Apply it with
    :func:`with_disparity_offset`. D0 (T-1, 4, 4) is the start (default: the report's model);
    ``info`` is the Schur-reduced information of δ (at c fixed)."""
    if pairs is None:
        pairs = frame_pairs(ds)
    D = compose_steps(relative_poses(ds), pairs.gap) if D0 is None else np.array(D0, float)
    X = ds.imu_T_cam
    oTi = inv_se3(X)
    Ks = stereo_matrix(ds.K, ds.b)
    n_pairs = ds.n_steps - 1
    counts = pairs.counts
    seg = pairs.starts[:-1]
    has = counts > 0
    ok = has & (counts >= min_points)
    step = pairs.step
    # inverse-depth points in the optical frame at k: q0 = [a, b, 1, ρ] ~ [x, y, z, 1] / z,
    # so z_k = K_s q0 is linear in (a, b, ρ) and the parametrization stays good far away
    fsu, fsv, cu, cv = ds.K[0, 0], ds.K[1, 1], ds.K[0, 2], ds.K[1, 2]
    z0 = pairs.z0
    p = np.stack([(z0[:, 0] - cu) / fsu, (z0[:, 1] - cv) / fsv,
                  (z0[:, 0] - z0[:, 2]) / (fsu * ds.b)], axis=1)
    cols = [0, 1, 3]
    J0p = np.broadcast_to(Ks[:, cols], (len(p), 4, 3))
    c = 0.0

    def linearize(D, p, c):
        q0 = np.stack([p[:, 0], p[:, 1], np.ones(len(p)), p[:, 2]], axis=1)
        r0 = z0 - q0 @ Ks.T
        C = oTi @ inv_se3(D)[step] @ X  # optical k -> optical k+1, (n, 4, 4)
        q1 = np.einsum("nij,nj->ni", C, q0)
        A1 = Ks @ dpi_dq(q1)
        r1 = pairs.z1 - (q1 / q1[:, 2:3]) @ Ks.T
        r0[:, 2] -= c
        r1[:, 2] -= c
        s1 = q1 @ X.T  # homogeneous IMU coordinates at k+1, [s; ρ]
        J1p = A1 @ C[:, :, cols]
        J1d = -(A1 @ oTi) @ odot(s1)
        d = np.sqrt(np.sum(r0**2, 1) + np.sum(r1**2, 1)) / sigma_px
        w = np.where(d <= huber, 1.0, huber / np.maximum(d, 1e-12))
        wT = lambda J: np.swapaxes(J, 1, 2) * w[:, None, None]  # noqa: E731
        Hpp = wT(J0p) @ J0p + wT(J1p) @ J1p
        Hpd = wT(J1p) @ J1d
        Hdd = wT(J1d) @ J1d
        gp = np.einsum("nij,nj->ni", wT(J0p), r0) + np.einsum("nij,nj->ni", wT(J1p), r1)
        gd = np.einsum("nij,nj->ni", wT(J1d), r1)
        Hpp_inv = np.linalg.inv(Hpp)
        HdpHi = np.swapaxes(Hpd, 1, 2) @ Hpp_inv  # (n, 6, 3)
        S = _reduce(Hdd - HdpHi @ Hpd, seg, has, n_pairs)
        b = _reduce(gd - np.einsum("nij,nj->ni", HdpHi, gp), seg, has, n_pairs)
        # the global offset c: dh/dc = e_3 (the uR row) in both frames
        Hpc = w[:, None] * (J0p[:, 2, :] + J1p[:, 2, :])
        Hdc = w[:, None] * J1d[:, 2, :]
        PiHpc = np.einsum("nij,nj->ni", Hpp_inv, Hpc)
        Sdc = _reduce(Hdc - np.einsum("nji,nj->ni", Hpd, PiHpc), seg, has, n_pairs)
        Scc = _reduce(2 * w - np.sum(Hpc * PiHpc, 1), seg, has, n_pairs)
        bc = _reduce(w * (r0[:, 2] + r1[:, 2]) - np.sum(PiHpc * gp, 1), seg, has, n_pairs)
        return S, b, Hpp_inv, Hpd, gp, d, (Hpc, Sdc, Scc, bc)

    def solve_c(S, b, cblk, good):
        _, Sdc, Scc, bc = cblk
        SiSdc = np.linalg.solve(S[good], Sdc[good][..., None])[..., 0]
        Sibd = np.linalg.solve(S[good], b[good][..., None])[..., 0]
        info_c = np.sum(Scc[good] - np.sum(Sdc[good] * SiSdc, 1))
        return np.sum(bc[good] - np.sum(Sdc[good] * Sibd, 1)) / info_c, info_c

    for _ in range(iterations):
        S, b, Hpp_inv, Hpd, gp, _d, cblk = linearize(D, p, c)
        good = ok & (np.linalg.cond(np.where(ok[:, None, None], S, np.eye(6))) < 1e12)
        dc = solve_c(S, b, cblk, good)[0] if estimate_disparity_offset else 0.0
        delta = np.zeros((n_pairs, 6))
        delta[good] = np.linalg.solve(S[good], (b[good] - cblk[1][good] * dc)[..., None])[..., 0]
        dp = np.einsum("nij,nj->ni", Hpp_inv,
                       gp - np.einsum("nij,nj->ni", Hpd, delta[step]) - cblk[0] * dc)
        D = D @ exp_se3(delta)
        p = p + dp
        c += dc
        if np.abs(delta[good]).max(initial=0.0) < 1e-9 and abs(dc) < 1e-6:
            break
    S, b, _, _, _, d, cblk = linearize(D, p, c)
    ok &= np.linalg.cond(np.where(ok[:, None, None], S, np.eye(6))) < 1e12
    sigma_c = np.nan
    if estimate_disparity_offset:
        # robust residual scale of the inliers, so σ_c does not hinge on sigma_px
        s_hat = float(np.sqrt(np.mean(np.minimum(d, huber) ** 2) / 8)) * sigma_px
        sigma_c = s_hat / np.sqrt(solve_c(S, b, cblk, ok)[1])
    t = ds.time_stamps
    span = t[np.minimum(np.arange(n_pairs) + pairs.gap, n_pairs)] - t[:-1]
    twist = log_se3(D) / span[:, None]
    return VisualOdometry(D=D, info=S / sigma_px**2, n=counts, valid=ok, inlier=d <= huber,
                          twist=twist, sigma_px=sigma_px, repeated=pairs.repeated(),
                          disparity_offset=c, disparity_offset_sigma=float(sigma_c))


def with_disparity_offset(ds: Dataset, c: float) -> Dataset:
    """A copy of ``ds`` whose right-image u is corrected by a disparity offset c (px):
    ``uR ← uR - c``, so every disparity grows by c (see :func:`visual_odometry`)."""
    z = ds.obs_z.copy()
    z[:, 2] -= c
    return replace(ds, obs_z=z, meta={**ds.meta, "disparity_offset": float(c)})


def span_errors(vo: VisualOdometry, D_model, gap: int) -> tuple[np.ndarray, np.ndarray]:
    """Disagreement of a model with stereo over spans of ``gap`` steps: for every valid pair
    of ``vo`` (from ``frame_pairs(..., gap=gap)``), the translation (m) and rotation (rad)
    norms of ``log(ΔT_model⁻¹ ΔT_vis)``, ``ΔT_model`` the product of the model's (T-1, 4, 4)
    one-step poses ``D_model``. Returns two (T-1,) arrays, NaN where the pair is invalid."""
    e = log_se3(inv_se3(compose_steps(D_model, gap)) @ vo.D)
    tr = np.where(vo.valid, np.linalg.norm(e[:, :3], axis=1), np.nan)
    rot = np.where(vo.valid, np.linalg.norm(e[:, 3:], axis=1), np.nan)
    return tr, rot


# ---------------------------------------------------------------- the fits
@dataclass
class ModelFit:
    """A fitted :class:`MotionModel`.

    free: the names fitted; labels: (p,) names of the components (``"gyro_bias[0]"``...);
    theta: (p,) values; sigma: (p,) 1σ from the Jacobian (``(JᵀWJ)⁻¹`` times the robust
    residual variance); cov: (p, p); sigma_boot: (p,) 1σ from a block bootstrap over steps
    (NaN unless asked); noise: (6,) robust std of the twist residuals ``[v; ω]``;
    cost: final robust cost; used: (T-1,) steps used."""

    model: MotionModel
    free: tuple
    labels: list
    theta: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    noise: np.ndarray
    sigma_boot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cost: float = np.nan
    used: np.ndarray | None = None

    def value(self, label: str) -> tuple[float, float]:
        """(value, σ) of one component, e.g. ``fit.value("gyro_bias[0]")``; σ is the
        bootstrap one when it was run, else the Jacobian one."""
        i = self.labels.index(label)
        s = self.sigma_boot[i] if self.sigma_boot.size and np.isfinite(self.sigma_boot[i]) \
            else self.sigma[i]
        return float(self.theta[i]), float(s)


def _mad(x, axis=0):
    """Robust standard deviation: 1.4826 · median |x - median x|."""
    return 1.4826 * np.median(np.abs(x - np.median(x, axis=axis)), axis=axis)


def _irls(fun, jac, theta0, x_scale, huber: float, group: int = 1, iterations: int = 30):
    """Robust Gauss-Newton (iteratively reweighted): minimize ``Σ ρ(|r_g|)`` over groups of
    ``group`` residuals, ρ the Huber loss at ``huber``. ``fun(θ)`` -> (m,) residuals,
    ``jac(θ)`` -> (m, p). Returns θ, the residuals, J, the weights and the cost."""
    theta = np.array(theta0, float)
    for _ in range(iterations):
        r, J = fun(theta), jac(theta)
        n = np.linalg.norm(r.reshape(-1, group), axis=1)
        w = np.repeat(np.where(n <= huber, 1.0, huber / np.maximum(n, 1e-12)), group)
        A = J.T @ (w[:, None] * J)
        step = -np.linalg.lstsq(A, J.T @ (w * r), rcond=None)[0]
        theta = theta + step
        if np.all(np.abs(step) < 1e-7 * x_scale):
            break
    r, J = fun(theta), jac(theta)
    n = np.linalg.norm(r.reshape(-1, group), axis=1)
    w_g = np.where(n <= huber, 1.0, huber / np.maximum(n, 1e-12))
    cost = float(np.sum(np.where(n <= huber, 0.5 * n**2, huber * n - 0.5 * huber**2)))
    return theta, r, J, np.repeat(w_g, group), cost


def _fd_jac(fun, theta, x_scale):
    """Central finite differences of fun at θ, steps 1e-5 · x_scale."""
    cols = []
    for i in range(len(theta)):
        h = 1e-5 * x_scale[i]
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        cols.append((fun(tp) - fun(tm)) / (2 * h))
    return np.stack(cols, axis=-1)


def fit_motion_model(ds: Dataset, vo: VisualOdometry, free=("gyro_bias",),
                     base: MotionModel | None = None, bootstrap: int = 0, block: int = 25,
                     rng=None, huber: float = 2.0, gate: float = 8.0, trim_ends: int = 3
                     ) -> ModelFit:
    """Fit the ``free`` parameters of a :class:`MotionModel` to the visual twists.

    Residual of step k, per component c of ``[v; ω]``: ``(log(ΔT_vis,k)/τ_k - u_k(θ)) / σ_c``,
    σ_c the robust (MAD) spread of the residuals; Huber loss at ``huber`` σ on each. Steps
    used: valid visual odometry, no repeated frame, not within ``trim_ends`` of the ends, and
    not a gross failure (a residual beyond ``gate`` σ in a first fit). The fixed parameters
    come from ``base`` (e.g. a ``sample_shift``). ``bootstrap`` > 0 refits on resampled blocks
    of ``block`` steps (the residuals are correlated in time) for ``sigma_boot``."""
    free = _check_free(free)
    base = base or MotionModel()
    used = vo.valid & ~vo.repeated
    if trim_ends:
        used[:trim_ends] = False  # the derivative of a time offset is one-sided at the ends
        used[-trim_ends:] = False
    xi = vo.twist
    labels = _labels(free)
    x_scale = np.array([_X_SCALE[lab.split("[")[0]] for lab in labels])

    u_dot = _u_dot(ds) if "time_offset" in free or base.time_offset else None

    def resid_all(theta):
        return xi - corrected_twists(ds, _model_from_vector(theta, free, base), u_dot)

    def solve(rows, scale, theta_start, iterations=30):
        def fun(theta):
            return (resid_all(theta)[rows] / scale).ravel()

        if not len(theta_start):
            r = fun(theta_start)
            return theta_start, r, np.zeros((r.size, 0)), np.ones(r.size), 0.5 * float(r @ r)
        return _irls(fun, lambda th: _fd_jac(fun, th, x_scale), theta_start, x_scale, huber,
                     iterations=iterations)

    theta0 = _vector_from_model(base, free)
    idx = np.flatnonzero(used)
    scale = _mad(resid_all(theta0)[idx])
    theta = solve(idx, scale, theta0)[0]
    r1 = resid_all(theta)
    scale = _mad(r1[idx])
    gross = np.any(np.abs(r1 - np.median(r1[idx], axis=0)) > gate * scale, axis=1)
    used &= ~gross
    idx = np.flatnonzero(used)
    theta, f, J, w, cost = solve(idx, scale, theta)
    p = len(theta)
    s2 = float(_mad(f) ** 2)  # ≈ 1 when the MAD scales describe the residuals
    cov = np.linalg.pinv(J.T @ (w[:, None] * J)) * s2 if p else np.zeros((0, 0))
    sigma_boot = np.full(p, np.nan)
    if bootstrap and p:
        rng = np.random.default_rng(rng)
        nb = max(1, len(idx) // block)
        draws = []
        for _ in range(bootstrap):
            starts = rng.integers(0, max(1, len(idx) - block + 1), nb)
            rows = idx[(starts[:, None] + np.arange(block)).ravel() % len(idx)]
            draws.append(solve(rows, scale, theta, iterations=8)[0])
        sigma_boot = np.std(np.array(draws), axis=0, ddof=1)
    return ModelFit(model=_model_from_vector(theta, free, base), free=free, labels=labels,
                    theta=theta, sigma=np.sqrt(np.diag(cov)), cov=cov, noise=scale,
                    sigma_boot=sigma_boot, cost=cost, used=used)


def fit_reprojection(ds: Dataset, pairs: FramePairs, free=("gyro_bias",),
                     base: MotionModel | None = None, sigma_px: float = 1.0,
                     huber: float = 3.0, exclude=None) -> ModelFit:
    """Fit the ``free`` parameters to the frame-to-frame stereo reprojection error itself:
    minimize ``Σ ρ(|L⁻¹ (z_{k+1} - K_s π(oTi exp(τ u_k(θ)^)⁻¹ iTc p_k))|)`` over the drive,
    ``L Lᵀ = σ²(I + B Bᵀ)`` the covariance of the residual (noise of z_{k+1} and of the
    triangulation of p_k, fixed at ``base``), ρ the Huber loss at ``huber`` per point.
    ``exclude`` (T-1,) bool drops steps (e.g. ``vo.repeated``). The Jacobian is chained:
    ``dz/dδ`` (analytic) times ``dδ/dθ = τ J_r(τu) du/dθ`` (``du/dθ`` by finite differences)."""
    free = _check_free(free)
    base = base or MotionModel()
    labels = _labels(free)
    x_scale = np.array([_X_SCALE[lab.split("[")[0]] for lab in labels])
    tau = ds.tau
    keep = np.ones(len(pairs.step), bool) if exclude is None else \
        ~np.asarray(exclude, bool)[pairs.step]
    _, _, B = _predict(pairs, ds, relative_poses(ds, base), with_jacobians=True)
    Li = _whitening(B, sigma_px)[keep]
    z1 = pairs.z1[keep]
    sub = replace(pairs, step=pairs.step[keep], p0=pairs.p0[keep], z1=z1, z0=pairs.z0[keep],
                  J0=pairs.J0[keep], landmark=pairs.landmark[keep])

    u_dot = _u_dot(ds) if "time_offset" in free or base.time_offset else None

    def twists(theta):
        return corrected_twists(ds, _model_from_vector(theta, free, base), u_dot)

    def fun(theta):
        z = _predict(sub, ds, exp_se3(tau[:, None] * twists(theta)))
        return np.einsum("nij,nj->ni", Li, z1 - z).ravel()

    def jac(theta):
        u = twists(theta)
        _, H, _ = _predict(sub, ds, exp_se3(tau[:, None] * u), with_jacobians=True)
        dU = _fd_jac(lambda th: twists(th).ravel(), theta, x_scale).reshape(u.shape + (-1,))
        dDelta = tau[:, None, None] * (left_jacobian_se3(-tau[:, None] * u) @ dU)  # J_r
        return (-(Li @ H) @ dDelta[sub.step]).reshape(-1, len(theta))

    theta, r, J, w, cost = _irls(fun, jac, _vector_from_model(base, free), x_scale, huber,
                                 group=4, iterations=15)
    s2 = float(np.mean(np.minimum(np.linalg.norm(r.reshape(-1, 4), axis=1), huber) ** 2) / 4)
    cov = np.linalg.pinv(J.T @ (w[:, None] * J)) * s2
    return ModelFit(model=_model_from_vector(theta, free, base), free=free, labels=labels,
                    theta=theta, sigma=np.sqrt(np.diag(cov)), cov=cov,
                    noise=np.full(6, np.nan), cost=cost)


def fit_level_drift(ds: Dataset) -> dict:
    """A camera-free estimate of the gyro's x/y bias and tilt, from the fact that a car's
    roll and pitch stay within a few degrees.

    With ``ω_meas ≈ ω + r × ω + b`` and ω mostly yaw, the integrated rates are
    ``∫ω_x = φ + r_y ψ + b_x t`` and ``∫ω_y = θ - r_x ψ + b_y t`` (ψ = ∫ω_z); a least-squares
    fit with the roll φ and pitch θ as the residual gives b_x, b_y, r_x, r_y. Returns a dict
    with ``gyro_bias_xy`` (2,), ``omega_rotation_xy`` (2,) and ``residual_range`` (2,) rad, the
    attitude excursion left unexplained (a bound on φ, θ; a bias error of δb leaves a
    residual ramp of δb·T)."""
    t = ds.time_stamps - ds.time_stamps[0]
    w = ds.angular_velocity
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(w[:-1] * ds.tau[:, None], axis=0)])
    A = np.c_[cum[:, 2], t, np.ones(len(t))]
    cx, *_ = np.linalg.lstsq(A, cum[:, 0], rcond=None)
    cy, *_ = np.linalg.lstsq(A, cum[:, 1], rcond=None)
    res = np.stack([cum[:, 0] - A @ cx, cum[:, 1] - A @ cy])
    return {"gyro_bias_xy": np.array([cx[1], cy[1]]),
            "omega_rotation_xy": np.array([-cy[0], cx[0]]),
            "residual_range": np.ptp(res, axis=1)}
