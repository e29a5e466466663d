"""The textbook joint EKF over the full 3M+6 state, for teaching and as the reference the
fast filter is tested against (small M only): full F and H, ``K = Σ Hᵀ S⁻¹`` by a solve,
the Joseph form, every landmark kept. The same gating and initialization as ``run_slam``."""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg import block_diag

from ..camera import landmark_from_stereo, observe
from ..lie import exp_se3
from ..predict import check_motion, error_transition
from .config import SlamConfig, SlamResult, step_noises
from .robust import gate_threshold, weight_function
from .second_order import pi_hessians, point_jacobians, second_order_noise, second_order_shift

__all__ = ["run_slam_dense", "dense_joint_predict", "dense_joint_update", "dense_add_landmarks"]


def dense_joint_predict(mu, Sigma, u, tau: float, W):
    """``μ exp(τ u^)`` and ``F Σ Fᵀ + W`` with the full (N, N) ``F = diag(Ad(exp(-τ u^)), I)``."""
    N = Sigma.shape[0]
    F = np.eye(N)
    F[:6, :6] = error_transition(u, tau)
    Wf = np.zeros((N, N))
    Wf[:6, :6] = W
    return mu @ exp_se3(tau * u), F @ Sigma @ F.T + Wf


def dense_joint_update(mu, x, Sigma, ids, z, K_s, cam_T_imu, V, gate, weigh=None,
                       second_order: bool = False):
    """Gate and update with observations z (k, 4) of the initialized landmarks ids (k,):
    x (3M,) the stacked landmarks; ``weigh`` (NIS -> w, ``core.slam.robust``) makes the
    noise of accepted observation i ``V / wᵢ``; ``second_order`` adds to V the term
    ``½ tr(∇²zₐ Σ_q ∇²zᵦ Σ_q)`` of each optical point's covariance Σ_q and shifts the
    predicted pixels by ``½ tr(∇²zₐ Σ_q)`` (``core.slam.second_order``).
    Returns (μ, x, Σ, NIS of the accepted)."""
    N = Sigma.shape[0]
    obs = observe(K_s, cam_T_imu, mu, x.reshape(-1, 3)[ids])
    r = z - obs.z
    H_all = np.zeros((len(ids), 4, N))
    H_all[:, :, :6] = obs.H_pose
    for i, j in enumerate(ids):
        H_all[i, :, 6 + 3 * j:9 + 3 * j] = obs.H_map[i]
    Vi = np.repeat(np.asarray(V, dtype=float)[None], len(ids), axis=0)
    if second_order:  # Σ_q = Q Σ Qᵀ with the full rows Q = ∂q/∂x of each optical point
        Qp, Qm = point_jacobians(cam_T_imu, mu, obs.q)
        Q = np.zeros((len(ids), 3, N))
        Q[:, :, :6] = Qp
        for i, j in enumerate(ids):
            Q[i, :, 6 + 3 * j:9 + 3 * j] = Qm[i]
        Sq = Q @ Sigma @ np.swapaxes(Q, 1, 2)
        Hz = pi_hessians(K_s, obs.q)
        Vi += second_order_noise(Hz, Sq)
        r = r - second_order_shift(Hz, Sq)
    Si = H_all @ Sigma @ np.swapaxes(H_all, 1, 2) + Vi
    nis = np.einsum("ki,ki->k", r, np.linalg.solve(Si, r[..., None])[..., 0])
    ok = obs.q[:, 2] > 0
    if gate is not None:
        ok &= nis <= gate
    if not ok.any():
        return mu, x, Sigma, nis[ok]
    H = H_all[ok].reshape(-1, N)
    w = np.ones(int(ok.sum())) if weigh is None else weigh(nis[ok])
    Rn = block_diag(*(Vi[ok] / w[:, None, None]))
    S = H @ Sigma @ H.T + Rn
    K = np.linalg.solve(S, H @ Sigma).T
    d = K @ r[ok].reshape(-1)
    IKH = np.eye(N) - K @ H
    Sigma = IKH @ Sigma @ IKH.T + K @ Rn @ K.T
    return mu @ exp_se3(d[:6]), x + d[6:], Sigma, nis[ok]


def dense_add_landmarks(mu, x, Sigma, init, ids, z, ds, V, limits) -> None:
    """Initialize landmarks ids (k,) from their stereo observations z (k, 4), in place:
    their means into x, ``J_x Σ_p·`` and ``J_x Σ_pp J_xᵀ + J_z V J_zᵀ`` into Σ."""
    m0, Jx, Jz, valid = landmark_from_stereo(z, ds.K, ds.b, mu, ds.imu_T_cam, limits)
    jn = ids[valid]
    if not len(jn):
        return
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


def run_slam_dense(ds, config: SlamConfig | None = None, T0=None) -> SlamResult:
    """The textbook joint EKF over a whole Dataset (see the module docstring)."""
    config = config or SlamConfig()
    twists, tau = check_motion(ds.twists, ds.tau)
    Ws = step_noises(ds, config, tau)
    V = config.sigma_px**2 * np.eye(4)
    M, T = ds.n_landmarks, ds.n_steps
    N = 6 + 3 * M
    gate, weigh = gate_threshold(config), weight_function(config)
    if T0 is None:
        T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
    mu = np.array(T0, dtype=float)
    x = np.zeros(3 * M)
    Sigma = np.zeros((N, N))
    Sigma[:6, :6] = np.eye(6) * config.prior_std**2
    init = np.zeros(M, dtype=bool)
    poses, pose_covs = np.empty((T, 4, 4)), np.empty((T, 6, 6))
    nis_all = []
    start = time.perf_counter()
    for t in range(T):
        if t > 0:
            mu, Sigma = dense_joint_predict(mu, Sigma, twists[t - 1], tau[t - 1], Ws[t - 1])
        ids, z = ds.observations_at(t)
        known = init[ids]
        if known.any():
            mu, x, Sigma, nis = dense_joint_update(mu, x, Sigma, ids[known], z[known], ds.K_s,
                                                   ds.cam_T_imu, V, gate, weigh,
                                                   config.second_order)
            if len(nis):
                nis_all.append(nis)
        if (~known).any():
            dense_add_landmarks(mu, x, Sigma, init, ids[~known], z[~known], ds, V,
                                config.limits)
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
