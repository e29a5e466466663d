"""The correction steps of the joint filter: the update with the observations of known
landmarks, adding new landmarks, and marginalizing old ones.

The update (the report's eq. (9)-(11), corrected):

1. predict each observation and its Jacobians, ``H = [H_pose, H_map]`` per observation;
2. gate each on its own NIS ``rᵢᵀ Sᵢ⁻¹ rᵢ`` (χ²₄), ``Sᵢ = Hᵢ Σ_(pose, j) Hᵢᵀ + V``;
3. compress the stereo rows 4 -> 3 (exact when vL and vR have equal noise);
4. ``H Σ`` from the touched rows of Σ only, Cholesky ``L Lᵀ = S = H Σ Hᵀ + V``,
   ``Bᵀ = Σ Hᵀ L⁻ᵀ`` (one triangular solve), ``δ = Bᵀ L⁻¹ r``, ``Σ ← Σ - Bᵀ B``
   (a symmetric downdate: never ``(I - K H) Σ``, never ``inv(S)``);
5. retract: apply δ to the means, as the error model says.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_triangular
from scipy.linalg.blas import dtrsm

from ..camera import landmark_from_stereo, observe
from ..errors import FilterHealthError
from ..kalman import innovation_cholesky
from .state import JointState

__all__ = ["H_times", "stereo_rows", "stereo_noise", "compress_stereo", "observation_nis",
           "joint_update", "update", "add_landmarks", "marginalize"]


def H_times(Hp, Hm, X) -> np.ndarray:
    """``H X`` for the stacked H of k observations (r rows each: a pose block Hp (k, r, 6)
    and one landmark block Hm (k, r, 3) per observation) and X (6 + 3k, n') whose rows
    are [pose, landmark of observation 1, ...]: returns (r k, n').
    With ``X = Σ[touched, :]`` this is ``H Σ`` from the touched rows only."""
    k, r = Hp.shape[:2]
    out = Hp.reshape(k * r, 6) @ X[:6]
    out += np.matmul(Hm, X[6:].reshape(k, 3, -1)).reshape(k * r, -1)
    return out


def stereo_rows(X):
    """``P X`` along axis 1 of stereo rows X (k, 4, ...): the rows ``[uL; uR; (vL + vR)/2]``
    of :func:`compress_stereo`."""
    return np.concatenate([X[:, [0, 2]], 0.5 * (X[:, 1:2] + X[:, 3:4])], axis=1)


def stereo_noise(V) -> np.ndarray:
    """(3,) the noise of :func:`stereo_rows` for a diagonal V (4, 4) with ``V_vL = V_vR``:
    ``[V_uL, V_uR, V_v / 2]``."""
    V = np.asarray(V)
    return np.array([V[0, 0], V[2, 2], 0.5 * V[1, 1]])


def compress_stereo(Hp, Hm, r, V):
    """Exact 4 -> 3 row reduction of stereo observations when vL and vR have the same noise
    (V (4, 4) diagonal with V_vL = V_vR, or one V (k, 4, 4) per observation whose vL and vR
    rows agree): K_s predicts vL = vR with identical Jacobian rows, so the two rows are
    one measurement of their mean ``P z``, ``P = [e_uL; e_uR; (e_vL + e_vR)/2]``, with
    noise ``P V Pᵀ``, and their difference carries no information (a sufficient statistic).
    Returns (Hp (k, 3, 6), Hm (k, 3, 3), r (k, 3), noise): the noise diagonal (3,) for one
    V, the blocks (k, 3, 3) for per-observation V; or the inputs and None when V does not
    allow it."""
    f = stereo_rows
    V = np.asarray(V)
    if V.ndim == 3:
        same = np.allclose(V[:, 1, [0, 1, 2]], V[:, 3, [0, 3, 2]], rtol=1e-12, atol=0)
        if not same:
            return Hp, Hm, r, None
        return f(Hp), f(Hm), f(r), f(np.swapaxes(f(V), 1, 2))
    if np.count_nonzero(V - np.diag(np.diag(V))) or V[1, 1] != V[3, 3]:
        return Hp, Hm, r, None
    return f(Hp), f(Hm), f(r), stereo_noise(V)


def observation_nis(st: JointState, rows, Hp, Hm, r, V, t: int = 0) -> np.ndarray:
    """(k,) NIS ``rᵢᵀ Sᵢ⁻¹ rᵢ`` of each observation on its own, ``Sᵢ = Hᵢ Σᵢ Hᵢᵀ + V`` with
    Σᵢ the (9, 9) block of the pose and observation i's landmark (rows (k, 3)).
    Raises :class:`FilterHealthError` when an Sᵢ is not positive definite."""
    S_ = st.Sigma
    Spp = S_[:6, :6]
    Spm = np.moveaxis(S_[:6][:, rows], 0, 1)  # (k, 6, 3)
    Smm = S_[rows[:, :, None], rows[:, None, :]]  # (k, 3, 3)
    X = Hp @ Spm @ np.swapaxes(Hm, 1, 2)
    Si = Hp @ Spp @ np.swapaxes(Hp, 1, 2) + X + np.swapaxes(X, 1, 2)
    Si += Hm @ Smm @ np.swapaxes(Hm, 1, 2) + V
    try:
        Li = np.linalg.cholesky(Si)
    except np.linalg.LinAlgError as err:
        raise FilterHealthError(f"step {t}: an observation's innovation covariance is not "
                                "positive definite") from err
    yi = np.linalg.solve(Li, r[..., None])[..., 0]
    return np.einsum("ki,ki->k", yi, yi)


def joint_update(st: JointState, model, rows, Hp, Hm, r, V, t: int = 0) -> int:
    """One EKF update of the whole state with k observations (landmark rows (k, 3),
    Jacobians Hp (k, 4, 6), Hm (k, 4, 3), residuals r (k, 4), pixel noise V (4, 4), or
    (k, 4, 4) one per observation).
    Moves Σ and, through ``model.retract``, the means. Returns the rows m of H."""
    k = len(rows)
    touched = np.concatenate([np.arange(6), rows.ravel()])
    Hp, Hm, r, Vd = compress_stereo(Hp, Hm, r, V)
    m = Hp.shape[0] * Hp.shape[1]
    HS = H_times(Hp, Hm, st.Sigma[touched])  # (m, N) = H Σ
    S = H_times(Hp, Hm, HS[:, touched].T)  # H Σ Hᵀ
    d = m // k
    diag_blocks = (np.arange(k), slice(None), np.arange(k), slice(None))
    if Vd is None:
        S.reshape(k, d, k, d)[diag_blocks] += V  # (4, 4), or (k, 4, 4) per observation
    elif Vd.ndim == 1:
        S.flat[::m + 1] += np.tile(Vd, k)
    else:
        S.reshape(k, d, k, d)[diag_blocks] += Vd
    L = innovation_cholesky(S, f"step {t}: the update of {k} observations")
    Bt = dtrsm(1.0, L, HS.T, side=1, lower=1, trans_a=1, overwrite_b=1)  # (N, m), F-order
    y = solve_triangular(L, r.reshape(m), lower=True, check_finite=False)
    delta = Bt @ y
    if not np.isfinite(delta).all():
        raise FilterHealthError(f"step {t}: the state correction is not finite")
    st.Sigma -= Bt @ Bt.T  # numpy computes a product with its own transpose by syrk
    model.retract(st, delta)
    return m


def update(st: JointState, model, slots, z, K_s, cam_T_imu, V, gate, t: int = 0,
           min_depth: float = 1.0):
    """Gate the observations z (k, 4) of the landmarks in ``slots`` (k,), then one
    :func:`joint_update` with the accepted ones. Returns (NIS of the accepted,
    post-update reprojection error of the accepted, #gated, #too close, rows of H)."""
    obs = observe(K_s, cam_T_imu, st.mu, st.lm[slots])
    front = obs.q[:, 2] > min_depth  # near the camera plane H blows up like 1/q₃²
    r = z - obs.z
    Hp, Hm = model.jacobians(st, obs)
    rows = st.landmark_rows(slots)
    nis = np.full(len(slots), np.nan)
    if front.any():
        nis[front] = observation_nis(st, rows[front], Hp[front], Hm[front], r[front], V, t)
    ok = front & np.isfinite(nis)
    if gate is not None:
        ok &= nis <= gate
    n_gate = int((front & ~ok).sum())
    n_geom = int((~front).sum())
    if not ok.any():
        return nis[ok], np.zeros(0), n_gate, n_geom, 0
    a = np.flatnonzero(ok)
    m = joint_update(st, model, rows[a], Hp[a], Hm[a], r[a], V, t)
    post = observe(K_s, cam_T_imu, st.mu, st.lm[slots[a]]).z
    return nis[a], np.linalg.norm(z[a] - post, axis=1), n_gate, n_geom, m


def add_landmarks(st: JointState, model, ids, z, K, b, imu_T_cam, V, limits, t: int) -> int:
    """Append landmarks seen for the first time, with full covariance and cross-covariance:
    ``Σ_new,new = J_x Σ_pp J_xᵀ + J_z V J_zᵀ`` (new landmarks correlate through the pose),
    ``Σ_new,· = J_x Σ_p·``. Returns how many entered (the others fail the limits)."""
    m0, Jx, Jz, valid = landmark_from_stereo(z, K, b, st.mu, imu_T_cam, limits)
    if not valid.any():
        return 0
    Jx = model.new_landmark_jacobian(Jx)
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


def marginalize(st: JointState, model, drop, out_lm, out_cov) -> int:
    """Drop the rows and columns of the landmark slots in ``drop`` (bool, one per slot):
    exact in covariance form. Their means and marginal covariances (world coordinates)
    go to the final map ``out_lm`` (M, 3), ``out_cov`` (M, 3, 3). Returns how many."""
    if not drop.any():
        return 0
    d = np.flatnonzero(drop)
    out_lm[st.ids[d]] = st.lm[d]
    out_cov[st.ids[d]] = model.landmark_covariance(st, d)
    keep = np.flatnonzero(~drop)
    idx = np.concatenate([np.arange(st.landmark_start), st.landmark_rows(keep).ravel()])
    st.Sigma = st.Sigma[np.ix_(idx, idx)]
    st.slot_of[st.ids[d]] = -1
    st.lm, st.ids, st.last_seen = st.lm[keep], st.ids[keep], st.last_seen[keep]
    st.slot_of[st.ids] = np.arange(len(keep))
    return len(d)
