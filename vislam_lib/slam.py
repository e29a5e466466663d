"""Joint visual-inertial SLAM with an EKF on SE(3) (the report's part II-C, corrected).

State: the IMU pose ``μ = world_T_imu`` (perturbed on the right) and the *active*
landmarks ``m_j`` (world, additive), with the full joint covariance

    Σ = [[Σ_pp, Σ_pm], [Σ_mp, Σ_mm]],  pose in rows/columns 0:6, landmark slot s in 6+3s:9+3s.

One step (DESIGN §1, §3):
1. predict: ``μ ← μ exp(τ u^)``, ``Σ_pp ← F Σ_pp Fᵀ + W``, ``Σ_pm ← F Σ_pm`` (O(N));
2. gate each observation of a known landmark on its own NIS ``rᵢᵀ Sᵢ⁻¹ rᵢ`` (χ²₄);
3. update with the accepted ones: ``Σ Hᵀ`` from the observed columns only, Cholesky of
   ``S = H Σ Hᵀ + I⊗V``, ``B = L⁻¹ (Σ Hᵀ)ᵀ``, ``δ = Bᵀ L⁻¹ r``, ``Σ ← Σ - Bᵀ B``;
   the pose moves on the manifold ``μ ← μ exp(δ_p^)``, landmarks additively (erratum 4);
4. a landmark seen for the first time enters with its triangulation's full covariance
   and cross-covariance ``J_x Σ_x·``;
5. a landmark not seen for ``max_age`` steps is marginalized exactly: its rows and
   columns are dropped; it keeps its mean and marginal covariance for the final map.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import LinAlgError, cholesky, solve_triangular
from scipy.linalg.blas import dtrsm
from threadpoolctl import threadpool_limits

from .camera import TriangulationLimits, landmark_from_stereo, observe
from .errors import FilterHealthError, InputError
from .lie import adjoint, exp_se3, exp_so3, hat, inv_se3, left_jacobian_se3, left_jacobian_so3
from .mapping import GATE_CHI2_4
from .predict import check_motion, motion_noise

__all__ = ["SlamConfig", "SlamResult", "run_slam", "run_slam_dense", "default_noise"]


@dataclass(frozen=True)
class SlamConfig:
    """Parameters of the joint filter, stated once (erratum 7).

    sigma_px: pixel noise std, ``V = sigma_px² I₄``.
    sigma_v, sigma_w: velocity noise std per step (m/s, rad/s); ``W = τ² diag(σ_v², σ_ω²)``.
        None takes the dataset's simulator values (``ds.meta``) or the defaults of
        ``default_noise``.
    W: a constant (6, 6) pose noise per step instead (the report's form); overrides sigmas.
    prior_std: std of the initial pose (position m, rotation rad), ``Σ0 = prior_std² I``.
    gate: χ² gate of one stereo residual (None: accept all).
    max_age: steps without an observation after which a landmark is marginalized;
        None keeps every landmark (the teaching form, cost grows with the map).
    limits: which stereo observations may initialize a landmark.
    health_every: every this many steps, also check the whole Σ: symmetric and positive
        semi-definite (smallest eigenvalue >= -1e-9 of the largest); costs O(N³), so off
        by default. The cheap checks (finite state, non-negative variances) run every step.
    gyro_bias: estimate a constant-plus-random-walk gyro bias b (rad/s) in the state
        (rows 6:9), ``ω = ω_meas - b`` (lesson 06: what the real 03 needs). Its prior std
        is ``bias_prior_std`` (rad/s) and its random walk ``bias_walk`` (rad/s/√s).
    invariant: use the right-invariant EKF (Barrau & Bonnabel) instead of the standard
        one: the error ``X = exp(ξ^) X̂`` lives on SE_{1+K}(3) (pose and landmarks in
        one group), its propagation Jacobian is the identity and its observation
        Jacobian does not depend on the estimated rotation, so the unobservable
        directions stay unobservable in the linearized filter.
    blas_threads: BLAS threads during the run. The matrices of one step are small
        (N ≈ 400), where a second thread costs more in synchronisation than it gives:
        one thread runs the real 03 about 5x faster on a 2-core machine. None: leave as is."""

    sigma_px: float = 1.0
    sigma_v: float | None = None
    sigma_w: float | None = None
    W: np.ndarray | None = None
    prior_std: float = 1e-3
    gate: float | None = GATE_CHI2_4
    max_age: int | None = 5
    limits: TriangulationLimits = field(default_factory=TriangulationLimits)
    blas_threads: int | None = 1
    invariant: bool = False
    health_every: int | None = None
    gyro_bias: bool = False
    bias_prior_std: float = 0.02
    bias_walk: float = 1e-4


@dataclass
class SlamResult:
    """Output of a run.

    poses: (T, 4, 4) updated world_T_imu; pose_covs: (T, 6, 6);
    landmarks: (M, 3) final means (NaN if never initialized), landmark_covs: (M, 3, 3)
    marginals; initialized: (M,) bool; nis: NIS of every accepted residual;
    reprojection: post-update pixel error norm of every accepted observation;
    state_size: (T,) dimension N of the joint state after each step;
    update_time: (T,) seconds spent in the joint update of each step (0 without one);
    update_rows: (T,) rows m of that update's H: 3k for k accepted stereo observations
        (4k when V does not allow the exact 4 -> 3 compression);
    gyro_bias, gyro_bias_std: (T, 3) the estimated gyro bias and its std (with gyro_bias);
    stats: counts and timing."""

    poses: np.ndarray
    pose_covs: np.ndarray
    landmarks: np.ndarray
    landmark_covs: np.ndarray
    initialized: np.ndarray
    nis: np.ndarray
    reprojection: np.ndarray
    state_size: np.ndarray
    stats: dict
    update_time: np.ndarray | None = None
    update_rows: np.ndarray | None = None
    gyro_bias: np.ndarray | None = None
    gyro_bias_std: np.ndarray | None = None


def default_noise(ds) -> tuple[float, float]:
    """(σ_v, σ_ω) for a dataset: the simulator's values when known, else 0.1 m/s, 0.01 rad/s."""
    meta = getattr(ds, "meta", None) or {}
    return float(meta.get("sigma_v", 0.1)), float(meta.get("sigma_w", 0.01))


def _step_noises(ds, config: SlamConfig, tau):
    if config.W is not None:
        W = np.asarray(config.W, dtype=float)
        if W.shape != (6, 6):
            raise InputError(f"SlamConfig.W must be 6x6, got {W.shape}")
        return np.broadcast_to(W, (len(tau), 6, 6))
    sv, sw = default_noise(ds)
    sv = sv if config.sigma_v is None else config.sigma_v
    sw = sw if config.sigma_w is None else config.sigma_w
    return motion_noise(sv, sw, tau)


class _JointState:
    """Pose, active landmarks and their covariance in one compact (N, N) array."""

    def __init__(self, pose0, prior_std, n_landmarks, invariant=False, bias_std=None):
        self.invariant = invariant
        self.mu = np.array(pose0, dtype=float)
        self.off = 6 if bias_std is None else 9  # first landmark row
        self.bias = np.zeros(3)
        self.Sigma = np.diag(np.r_[np.full(6, prior_std**2),
                                   np.full(self.off - 6, (bias_std or 0.0) ** 2)])
        self.lm = np.zeros((0, 3))  # means of the active landmarks, slot order
        self.ids = np.zeros(0, dtype=np.intp)  # landmark id of each slot
        self.last_seen = np.zeros(0, dtype=np.intp)
        self.slot_of = np.full(n_landmarks, -1, dtype=np.intp)

    @property
    def n(self) -> int:
        return self.Sigma.shape[0]


def run_slam(ds, config: SlamConfig | None = None, progress=None, T0=None) -> SlamResult:
    """Run the joint EKF over a whole Dataset. ``progress`` wraps the step range
    (e.g. ``tqdm``); ``T0`` is the initial pose (default: ground truth's first, else I)."""
    config = config or SlamConfig()
    if config.blas_threads is None:
        return _run_slam(ds, config, progress, T0)
    with threadpool_limits(limits=config.blas_threads, user_api="blas"):
        return _run_slam(ds, config, progress, T0)


def _run_slam(ds, config: SlamConfig, progress, T0) -> SlamResult:
    twists, tau = check_motion(ds.twists, ds.tau)
    Ws = _step_noises(ds, config, tau)
    V = config.sigma_px**2 * np.eye(4)
    K_s, cTi, iTc = ds.K_s, ds.cam_T_imu, ds.imu_T_cam
    if T0 is None:
        T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
    if config.gyro_bias and config.invariant:
        raise InputError("SlamConfig: gyro_bias is implemented for the standard EKF only")
    st = _JointState(T0, config.prior_std, ds.n_landmarks, config.invariant,
                     config.bias_prior_std if config.gyro_bias else None)
    Qb = config.bias_walk**2 * tau if config.gyro_bias else None
    T = ds.n_steps
    M = ds.n_landmarks
    out_lm = np.full((M, 3), np.nan)
    out_cov = np.zeros((M, 3, 3))
    poses = np.empty((T, 4, 4))
    pose_covs = np.empty((T, 6, 6))
    sizes = np.empty(T, dtype=np.intp)
    upd_time, upd_rows = np.zeros(T), np.zeros(T, dtype=np.intp)
    biases, bias_std = np.zeros((T, 3)), np.zeros((T, 3))
    nis_all, reproj_all = [], []
    counts = dict(observations=0, accepted=0, rejected_gate=0, rejected_geometry=0,
                  initialized=0, marginalized=0, reinitialized=0)
    t_update = 0.0
    steps = range(T) if progress is None else progress(range(T))
    start = time.perf_counter()
    for t in steps:
        if t > 0:
            _predict(st, twists[t - 1], tau[t - 1], Ws[t - 1],
                     None if Qb is None else Qb[t - 1])
        ids, z = ds.observations_at(t)
        counts["observations"] += len(ids)
        if len(ids):
            slots = st.slot_of[ids]
            known = slots >= 0
            if known.any():
                t0 = time.perf_counter()
                nis, rep, n_gate, n_geom, rows = _update(st, slots[known], z[known], K_s, cTi, V,
                                                   config.gate, t, config.limits.min_depth)
                upd_time[t] = time.perf_counter() - t0
                upd_rows[t] = rows
                t_update += upd_time[t]
                st.last_seen[slots[known]] = t
                nis_all.append(nis)
                reproj_all.append(rep)
                counts["accepted"] += len(nis)
                counts["rejected_gate"] += n_gate
                counts["rejected_geometry"] += n_geom
            new = ~known
            if new.any():
                counts["reinitialized"] += int(np.isfinite(out_lm[ids[new], 0]).sum())
                n_init = _initialize(st, ids[new], z[new], ds.K, ds.b, iTc, V, config.limits, t)
                counts["initialized"] += n_init
                counts["rejected_geometry"] += int(new.sum()) - n_init
        if config.max_age is not None:
            counts["marginalized"] += _marginalize(st, t - st.last_seen > config.max_age,
                                                   out_lm, out_cov)
        _check_health(st, t, full=bool(config.health_every) and t % config.health_every == 0)
        poses[t] = st.mu
        pose_covs[t] = _pose_cov_right(st)
        if st.off == 9:
            biases[t], bias_std[t] = st.bias, np.sqrt(np.diagonal(st.Sigma)[6:9])
        sizes[t] = st.n
    runtime = time.perf_counter() - start
    _marginalize(st, np.ones(len(st.ids), dtype=bool), out_lm, out_cov)
    counts.update(runtime_s=runtime, update_s=t_update, steps=T, max_state=int(sizes.max()))
    return SlamResult(
        poses=poses, pose_covs=pose_covs, landmarks=out_lm, landmark_covs=out_cov,
        initialized=np.isfinite(out_lm[:, 0]),
        nis=np.concatenate(nis_all) if nis_all else np.zeros(0),
        reprojection=np.concatenate(reproj_all) if reproj_all else np.zeros(0),
        state_size=sizes, stats=counts, update_time=upd_time, update_rows=upd_rows,
        gyro_bias=biases if st.off == 9 else None, gyro_bias_std=bias_std if st.off == 9 else None,
    )


# ------------------------------------------------------------------ the pieces of a step
def _predict(st: _JointState, u, tau, W, Qb=None):
    """Standard EKF: only the pose rows and columns, Σ_pp ← F Σ_pp Fᵀ + W, Σ_pm ← F Σ_pm.
    With a gyro bias b (rows 6:9), ``ω = ω_meas - b`` and the pose error also picks up
    ``F_pb δb`` with ``F_pb = -τ J_r(τ u)[:, ω]``; b follows a random walk (Qb per step).
    Invariant EKF: F = I, and the body-frame noise enters through
    ``G = [Ad(μ⁺); m̂_j^ R⁺ [0 I]]``: Σ ← Σ + G W Gᵀ."""
    S = st.Sigma
    if st.invariant:
        st.mu = st.mu @ exp_se3(tau * u)
        G = np.zeros((st.n, 6))
        G[:6] = adjoint(st.mu)
        G[6:, 3:] = (hat(st.lm) @ st.mu[:3, :3]).reshape(-1, 3)
        S += (G @ W) @ G.T
        return
    if st.off == 9:
        u = u - np.r_[0.0, 0.0, 0.0, st.bias]
    F = adjoint(exp_se3(-tau * u))
    if st.off == 9:  # A = [F, F_pb]: rows 0:6 of the state transition
        F = np.hstack([F, -tau * left_jacobian_se3(-tau * u)[:, 3:]])
    k = F.shape[1]
    S[:6, :] = F @ S[:k, :]
    S[:, :6] = S[:, :k] @ F.T
    S[:6, :6] += W
    if st.off == 9:
        S[6:9, 6:9] += Qb * np.eye(3)
    st.mu = st.mu @ exp_se3(tau * u)


def _pose_cov_right(st: _JointState) -> np.ndarray:
    """The pose covariance in the series' convention (right perturbation, μ exp(δ^))."""
    if not st.invariant:
        return st.Sigma[:6, :6].copy()
    A = adjoint(inv_se3(st.mu))  # δ = Ad(μ⁻¹) ξ
    return A @ st.Sigma[:6, :6] @ A.T


def _landmark_cols(slots, off: int = 6):
    return off + 3 * slots[:, None] + np.arange(3)  # (k, 3)


def _jacobians(st: _JointState, obs):
    """(H_pose (k, 4, 6), H_map (k, 4, 3)) in the filter's error coordinates."""
    if not st.invariant:
        return obs.H_pose, obs.H_map
    # invariant: y = Rᵀ(m - p) ≈ ŷ + R̂ᵀ(ζ - ρ), no dependence on the rotation error
    Hp = np.zeros_like(obs.H_pose)
    Hp[:, :, :3] = -obs.H_map
    return Hp, obs.H_map


def _retract(invariant: bool, mu, lm, delta):
    """Apply a correction δ = [δ_pose (6); δ_landmarks (3k)] to a pose and k landmarks.
    Standard: ``μ exp(δ_p^)``, ``m + δ_m``. Invariant: ``X ← exp(δ^) X`` on SE_{1+k}(3)."""
    dm = delta[6:].reshape(-1, 3)
    if invariant:
        phi = delta[3:6]
        return (exp_se3(delta[:6]) @ mu,
                lm @ exp_so3(phi).T + dm @ left_jacobian_so3(phi).T)
    return mu @ exp_se3(delta[:6]), lm + dm


def _stacked(Hp, Hm, X, k):
    """``H X`` for the structured H (pose block, one landmark block per observation, r rows
    each) and a (6 + 3k, n') matrix X of rows at [pose, landmark of obs 1, ...]: (r k, n').
    With X = Σ[touched, :] this is H Σ from the touched rows only."""
    m = Hp.shape[0] * Hp.shape[1]
    out = Hp.reshape(m, 6) @ X[:6]
    out += np.matmul(Hm, X[6:].reshape(k, 3, -1)).reshape(m, -1)
    return out


def _compress_stereo(Hp, Hm, r, V):
    """Exact 4 -> 3 row reduction of stereo observations when V is diagonal with equal
    vL and vR noise: K_s predicts vL = vR with identical Jacobian rows, so the two rows are
    one measurement of their mean with variance V_vv / 2 (a sufficient statistic).
    Returns (Hp (k, 3, 6), Hm (k, 3, 3), r (k, 3), noise diagonal (3,)), or the
    inputs and None when V does not allow it."""
    if np.count_nonzero(V - np.diag(np.diag(V))) or V[1, 1] != V[3, 3]:
        return Hp, Hm, r, None
    keep = [0, 2]

    def f(X):
        return np.concatenate([X[:, keep], 0.5 * (X[:, 1:2] + X[:, 3:4])], axis=1)

    return f(Hp), f(Hm), f(r), np.array([V[0, 0], V[2, 2], 0.5 * V[1, 1]])


def _cholesky(S, t, what):
    try:
        return cholesky(S, lower=True, check_finite=False)
    except LinAlgError as err:
        raise FilterHealthError(f"step {t}: the innovation covariance S = H Σ Hᵀ + V of "
                                f"{what} ({S.shape[0]}x{S.shape[0]}) is not positive definite"
                                ) from err


def _update(st: _JointState, slots, z, K_s, cTi, V, gate, t, min_depth: float = 1.0):
    """Gate, then one joint update with the accepted observations.
    Returns (nis of accepted, post-update reprojection of accepted, #gated, #behind,
    rows of the update)."""
    S_ = st.Sigma
    obs = observe(K_s, cTi, st.mu, st.lm[slots])
    front = obs.q[:, 2] > min_depth  # near the camera plane H blows up like 1/q₃²
    r = z - obs.z
    Hp, Hm = _jacobians(st, obs)
    cols = _landmark_cols(slots, st.off)
    # per-observation innovation covariance Sᵢ = Hᵢ Σ_(pose, j) Hᵢᵀ + V, for gating and NIS
    Spp = S_[:6, :6]
    Spm = np.moveaxis(S_[:6][:, cols], 0, 1)  # (k, 6, 3)
    Smm = S_[cols[:, :, None], cols[:, None, :]]  # (k, 3, 3)
    X = Hp @ Spm @ np.swapaxes(Hm, 1, 2)
    Si = Hp @ Spp @ np.swapaxes(Hp, 1, 2) + X + np.swapaxes(X, 1, 2)
    Si += Hm @ Smm @ np.swapaxes(Hm, 1, 2) + V
    Si[~front] = np.eye(4)  # not used
    try:
        Li = np.linalg.cholesky(Si)
    except np.linalg.LinAlgError as err:
        raise FilterHealthError(f"step {t}: an observation's innovation covariance is not "
                                "positive definite") from err
    yi = np.linalg.solve(Li, r[..., None])[..., 0]
    nis = np.einsum("ki,ki->k", yi, yi)
    ok = front & np.isfinite(nis)
    if gate is not None:
        ok &= nis <= gate
    n_gate = int((front & ~ok).sum())
    n_geom = int((~front).sum())
    if not ok.any():
        return nis[ok], np.zeros(0), n_gate, n_geom, 0
    a = np.flatnonzero(ok)
    k = len(a)
    touched = np.concatenate([np.arange(6), cols[a].ravel()])
    z_a = z[a]
    Hp_a, Hm_a, r_a, Vd = _compress_stereo(Hp[a], Hm[a], r[a], V)
    m = Hp_a.shape[0] * Hp_a.shape[1]
    # H Σ from the touched rows only, Cholesky of S = H Σ Hᵀ + V, then Bᵀ = Σ Hᵀ L⁻ᵀ by one
    # in-place triangular solve, and the symmetric downdate Σ - Bᵀ B
    HS = _stacked(Hp_a, Hm_a, S_[touched], k)  # (m, N) = H Σ[touched, :]
    S = _stacked(Hp_a, Hm_a, HS[:, touched].T, k)
    if Vd is not None:
        S.flat[::m + 1] += np.tile(Vd, k)
    else:
        S.reshape(k, 4, k, 4)[np.arange(k), :, np.arange(k), :] += V
    L = _cholesky(S, t, f"{k} observations")
    Bt = dtrsm(1.0, L, HS.T, side=1, lower=1, trans_a=1, overwrite_b=1)  # (N, m), F-order
    y = solve_triangular(L, r_a.reshape(m), lower=True, check_finite=False)
    delta = Bt @ y
    if not np.isfinite(delta).all():
        raise FilterHealthError(f"step {t}: the state correction is not finite")
    st.Sigma -= Bt @ Bt.T  # numpy computes a product with its own transpose by syrk
    if st.off == 9:
        st.bias += delta[6:9]
    st.mu, st.lm = _retract(st.invariant, st.mu, st.lm, np.r_[delta[:6], delta[st.off:]])
    post = observe(K_s, cTi, st.mu, st.lm[slots[a]]).z
    reproj = np.linalg.norm(z_a - post, axis=1)
    return nis[a], reproj, n_gate, n_geom, m


def _initialize(st: _JointState, ids, z, K, b, iTc, V, limits, t) -> int:
    """Append landmarks seen for the first time, with full covariance and cross-covariance:
    ``Σ_new,new = J_x Σ_pp J_xᵀ + J_z V J_zᵀ`` (new landmarks correlate through the pose),
    ``Σ_new,· = J_x Σ_p·``."""
    m0, Jx, Jz, valid = landmark_from_stereo(z, K, b, st.mu, iTc, limits)
    if not valid.any():
        return 0
    if st.invariant:  # ζ = m - m̂ - φ^ m̂ = ρ + R̂ δy: J_x = [I 0]
        Jx = np.zeros_like(Jx)
        Jx[:, :, :3] = np.eye(3)
    ids, m0, Jx, Jz = ids[valid], m0[valid], Jx[valid], Jz[valid]
    c, n = len(ids), st.n
    Jx_f = Jx.reshape(3 * c, 6)
    cross = Jx_f @ st.Sigma[:6, :]  # (3c, n)
    new_block = Jx_f @ cross[:, :6].T
    JzVJz = Jz @ V @ np.swapaxes(Jz, 1, 2)  # (c, 3, 3)
    idx = np.arange(c)
    new_block.reshape(c, 3, c, 3)[idx, :, idx, :] += JzVJz
    S = np.empty((n + 3 * c, n + 3 * c))
    S[:n, :n] = st.Sigma
    S[n:, :n] = cross
    S[:n, n:] = cross.T
    S[n:, n:] = new_block
    st.Sigma = S
    first = len(st.ids)
    st.lm = np.concatenate([st.lm, m0])
    st.ids = np.concatenate([st.ids, ids])
    st.last_seen = np.concatenate([st.last_seen, np.full(c, t)])
    st.slot_of[ids] = first + idx
    return c


def _marginalize(st: _JointState, drop, out_lm, out_cov) -> int:
    """Drop the rows and columns of the landmarks in ``drop`` (slots); exact in covariance
    form. Their means and marginal covariances go to the final map."""
    if not drop.any():
        return 0
    d = np.flatnonzero(drop)
    cols = _landmark_cols(d, st.off)
    out_lm[st.ids[d]] = st.lm[d]
    Szz = st.Sigma[cols[:, :, None], cols[:, None, :]]
    if st.invariant:  # δm = ζ - m̂^ φ
        Mh = hat(st.lm[d])
        Sfz = np.moveaxis(st.Sigma[3:6][:, cols], 0, 1)  # (d, 3, 3): Σ_φζ
        Szz = Szz - Mh @ Sfz - np.swapaxes(Mh @ Sfz, 1, 2) - Mh @ st.Sigma[3:6, 3:6] @ Mh
    out_cov[st.ids[d]] = Szz
    keep = np.flatnonzero(~drop)
    idx = np.concatenate([np.arange(st.off), _landmark_cols(keep, st.off).ravel()])
    st.Sigma = st.Sigma[np.ix_(idx, idx)]
    st.slot_of[st.ids[d]] = -1
    st.lm, st.ids, st.last_seen = st.lm[keep], st.ids[keep], st.last_seen[keep]
    st.slot_of[st.ids] = np.arange(len(keep))
    return len(d)


def _check_health(st: _JointState, t: int, full: bool = False) -> None:
    """Every step: finite pose and a finite, non-negative diagonal of Σ. With ``full``:
    Σ symmetric and positive semi-definite."""
    d = np.diagonal(st.Sigma)
    if not (np.isfinite(st.mu).all() and np.isfinite(d).all() and np.isfinite(st.lm).all()):
        raise FilterHealthError(f"step {t}: the state holds non-finite values")
    if (d < 0).any():
        i = int(np.argmin(d))
        raise FilterHealthError(f"step {t}: Σ has a negative variance {d[i]:.3g} at index {i}")
    if full:
        asym = np.abs(st.Sigma - st.Sigma.T).max()
        if asym > 1e-9 * max(d.max(), 1e-300):
            raise FilterHealthError(f"step {t}: Σ is not symmetric (max |Σ - Σᵀ| = {asym:.3g})")
        w = np.linalg.eigvalsh(st.Sigma)
        if w[0] < -1e-9 * w[-1]:
            raise FilterHealthError(f"step {t}: Σ is not positive semi-definite "
                                    f"(smallest eigenvalue {w[0]:.3g}, largest {w[-1]:.3g})")


# ------------------------------------------------------------------ the dense textbook filter
def run_slam_dense(ds, config: SlamConfig | None = None, T0=None) -> SlamResult:
    """The textbook joint EKF over the full 3M+6 state: full H, ``K = Σ Hᵀ S⁻¹`` (solve),
    Joseph form, every landmark kept. The same gating and initialization as ``run_slam``.
    For teaching and as the reference the fast filter is tested against (small M only)."""
    config = config or SlamConfig()
    twists, tau = check_motion(ds.twists, ds.tau)
    Ws = _step_noises(ds, config, tau)
    V = config.sigma_px**2 * np.eye(4)
    K_s, cTi = ds.K_s, ds.cam_T_imu
    M = ds.n_landmarks
    N = 6 + 3 * M
    mu = np.array(ds.gt_poses[0] if T0 is None and ds.gt_poses is not None
                  else (np.eye(4) if T0 is None else T0), dtype=float)
    x = np.zeros(3 * M)  # stacked landmarks
    Sigma = np.zeros((N, N))
    Sigma[:6, :6] = np.eye(6) * config.prior_std**2
    init = np.zeros(M, dtype=bool)
    T = ds.n_steps
    poses, pose_covs = np.empty((T, 4, 4)), np.empty((T, 6, 6))
    nis_all = []
    start = time.perf_counter()
    for t in range(T):
        if t > 0:
            F = np.eye(N)
            F[:6, :6] = adjoint(exp_se3(-tau[t - 1] * twists[t - 1]))
            Wf = np.zeros((N, N))
            Wf[:6, :6] = Ws[t - 1]
            Sigma = F @ Sigma @ F.T + Wf
            mu = mu @ exp_se3(tau[t - 1] * twists[t - 1])
        ids, z = ds.observations_at(t)
        known = init[ids]
        if known.any():
            j = ids[known]
            obs = observe(K_s, cTi, mu, x.reshape(-1, 3)[j])
            r = z[known] - obs.z
            H_all = np.zeros((len(j), 4, N))
            H_all[:, :, :6] = obs.H_pose
            for i, jj in enumerate(j):
                H_all[i, :, 6 + 3 * jj:9 + 3 * jj] = obs.H_map[i]
            Si = H_all @ Sigma @ np.swapaxes(H_all, 1, 2) + V
            nis = np.einsum("ki,ki->k", r, np.linalg.solve(Si, r[..., None])[..., 0])
            ok = obs.q[:, 2] > 0
            if config.gate is not None:
                ok &= nis <= config.gate
            if ok.any():
                H = H_all[ok].reshape(-1, N)
                Rn = np.kron(np.eye(int(ok.sum())), V)
                S = H @ Sigma @ H.T + Rn
                K = np.linalg.solve(S, H @ Sigma).T
                d = K @ r[ok].reshape(-1)
                IKH = np.eye(N) - K @ H
                Sigma = IKH @ Sigma @ IKH.T + K @ Rn @ K.T
                mu = mu @ exp_se3(d[:6])
                x += d[6:]
                nis_all.append(nis[ok])
        new = ~known
        if new.any():
            m0, Jx, Jz, valid = landmark_from_stereo(z[new], ds.K, ds.b, mu, ds.imu_T_cam,
                                                     config.limits)
            jn = ids[new][valid]
            if len(jn):
                cols = (6 + 3 * jn[:, None] + np.arange(3)).ravel()
                Jx_f = Jx[valid].reshape(-1, 6)
                Sigma[cols, :] = Jx_f @ Sigma[:6, :]
                Sigma[:, cols] = Sigma[cols, :].T
                blk = Jx_f @ Sigma[:6, :6] @ Jx_f.T
                for i, J in enumerate(Jz[valid]):
                    blk[3 * i:3 * i + 3, 3 * i:3 * i + 3] += J @ V @ J.T
                Sigma[np.ix_(cols, cols)] = blk
                x.reshape(-1, 3)[jn] = m0[valid]
                init[jn] = True
        poses[t], pose_covs[t] = mu, Sigma[:6, :6]
    lm = x.reshape(-1, 3).copy()
    lm[~init] = np.nan
    idx = 6 + 3 * np.arange(M)[:, None] + np.arange(3)
    return SlamResult(
        poses=poses, pose_covs=pose_covs, landmarks=lm,
        landmark_covs=Sigma[idx[:, :, None], idx[:, None, :]], initialized=init,
        nis=np.concatenate(nis_all) if nis_all else np.zeros(0),
        reprojection=np.zeros(0), state_size=np.full(T, N),
        stats=dict(runtime_s=time.perf_counter() - start, steps=T, max_state=N),
    )
