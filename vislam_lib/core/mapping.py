"""Landmark mapping by EKF update with known poses (the report's part II-B, corrected).

With the poses known, the landmarks are independent: the map covariance is
block-diagonal (one 3x3 block per landmark), and the update of a step runs per
landmark, vectorized over the k landmarks observed, O(k) per step. The dense textbook
update over the full 3M state is kept for teaching and as the reference in tests.
``map_landmarks(..., record=)`` reports every step (a :class:`MapStep`), so that the map's
history (``experiments.map_history``) comes from this one loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .camera import TriangulationLimits, landmark_from_stereo, observe
from .errors import FilterHealthError, InputError
from .lie import LieShapeError, as_poses
from .metrics import GATE_CHI2_4

__all__ = [
    "MapResult",
    "OUTCOMES",
    "MapStep",
    "update_landmarks",
    "map_landmarks",
    "dense_update",
    "map_landmarks_dense",
    "checked_poses",
]


@dataclass
class MapResult:
    """The map after a pass over the data.

    means: (M, 3) world positions (NaN where never initialized); covs: (M, 3, 3);
    initialized: (M,) bool; nis: (n_used,) NIS of each accepted residual.
    Counts: ``used`` updates applied, ``rejected_gate`` residuals outside the gate,
    ``rejected_geometry`` observations that could not be used (bad disparity or depth
    on first sight, or a landmark behind the camera), ``initialized_count``."""

    means: np.ndarray
    covs: np.ndarray
    initialized: np.ndarray
    nis: np.ndarray
    used: int = 0
    rejected_gate: int = 0
    rejected_geometry: int = 0
    stats: dict = field(default_factory=dict)

    @property
    def n_initialized(self) -> int:
        return int(self.initialized.sum())


OUTCOMES = ("initialized", "updated", "gated", "geometry")
"""What became of one observation in the mapping filter: it started its landmark
(triangulated), updated it, was rejected by the χ² gate, or could not be used (bad
disparity or depth on first sight, or a landmark behind the camera). ``MapResult`` counts
them as ``n_initialized``, ``used``, ``rejected_gate`` and ``rejected_geometry``."""


@dataclass(frozen=True)
class MapStep:
    """What one step of :func:`map_landmarks` did, for a ``record`` callback (e.g. to keep
    the map's history). Rows are the step's k observations, in the order of the data.

    ids: (k,) landmarks observed; means: (k, 3) and covs: (k, 3, 3) their state after the
    step (NaN mean while not initialized); outcome: (k,) int8 index into :data:`OUTCOMES`;
    nis: (k,) the NIS of the residual (NaN where no update was tried)."""

    step: int
    ids: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    outcome: np.ndarray
    nis: np.ndarray


def update_landmarks(m, P, z, pose, K_s, cam_T_imu, V, gate: float | None = GATE_CHI2_4,
                     min_depth: float = 1.0):
    """EKF update of k independent landmarks observed from one known pose.

    m: (k, 3) means, P: (k, 3, 3) covariances, z: (k, 4) pixels, pose: (4, 4) world_T_imu,
    V: (4, 4) pixel noise. For each landmark ``H = K_s dπ/dq(q) oTi μ⁻¹ Pᵀ`` (4x3),
    ``S = H P Hᵀ + V``, ``K = P Hᵀ S⁻¹``, ``m ← m + K r``, ``P ← P - K S Kᵀ``.
    Returns ``(m_new, P_new, accepted (k,), nis (k,), in_front (k,))``; rejected landmarks
    (outside the χ² gate, or predicted closer than ``min_depth`` m in front of the camera:
    ``in_front`` False, NIS NaN) keep their prior. Near the camera plane H grows like
    1/q₃², so a drifting landmark would pass the gate and collapse P: it is not used."""
    ### BEGIN SOLUTION exercise="03.2"
    ### hint="for all k landmarks at once: predict z and H_map with observe(), the residual r,
    ### S = H P Hᵀ + V and its Cholesky factor L (raise FilterHealthError if it fails), the NIS
    ### |L⁻¹ r|²; accept a landmark if it is in front of the camera (q₃ > min_depth; use S = I
    ### for the others, so that their Cholesky cannot fail) and its NIS is
    ### within the gate (None: no gate); then m ← m + K r and P ← P - K S Kᵀ (as Bᵀ B with
    ### B = L⁻¹ H P, never inv(S)) for the accepted ones, the prior for the others"
    obs = observe(K_s, cam_T_imu, pose, m)
    H = obs.H_map
    r = z - obs.z
    PHt = P @ np.swapaxes(H, 1, 2)  # (k, 3, 4)
    S = H @ PHt + V
    in_front = obs.q[:, 2] > min_depth
    S[~in_front] = np.eye(4)  # not used: keeps the Cholesky of the others meaningful
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError as err:
        raise FilterHealthError("landmark update: an innovation covariance S = H P Hᵀ + V is "
                                "not positive definite") from err
    # B = L⁻¹ (P Hᵀ)ᵀ, y = L⁻¹ r; then K r = Bᵀ y and K S Kᵀ = Bᵀ B (symmetric downdate)
    B = np.linalg.solve(L, np.swapaxes(PHt, 1, 2))  # (k, 4, 3)
    y = np.linalg.solve(L, r[..., None])[..., 0]  # (k, 4)
    nis = np.where(in_front, np.einsum("ki,ki->k", y, y), np.nan)
    ok = in_front.copy()
    if gate is not None:
        ok &= nis <= gate
    dm = np.einsum("kij,ki->kj", B, y)
    m_new = np.where(ok[:, None], m + dm, m)
    P_new = np.where(ok[:, None, None], P - np.swapaxes(B, 1, 2) @ B, P)
    ### END SOLUTION
    return m_new, P_new, ok, nis, in_front


def checked_poses(ds, poses):
    """The known poses, one per step of ``ds``, checked by :func:`~vislam_lib.core.lie.as_poses`."""
    try:
        return as_poses(poses, "map_landmarks: poses", n=ds.n_steps, rot_tol=None)
    except LieShapeError as err:
        raise InputError(str(err)) from None


def map_landmarks(ds, poses, sigma_px: float = 1.0, gate: float | None = GATE_CHI2_4,
                  limits: TriangulationLimits | None = None, record=None) -> MapResult:
    """Map every landmark of a Dataset from known poses (T, 4, 4) world_T_imu.

    A landmark enters on its first valid stereo observation with the covariance of its
    triangulation ``J_z V J_zᵀ``; each later observation updates it (``update_landmarks``).
    V = ``sigma_px² I₄``. ``record``: a callable that gets a :class:`MapStep` after each
    step with observations (what became of each, the state of the landmarks seen), e.g.
    to keep the map's history; it changes nothing of the result."""
    poses = checked_poses(ds, poses)
    V = sigma_px**2 * np.eye(4)
    min_depth = (limits or TriangulationLimits()).min_depth
    M = ds.n_landmarks
    means = np.full((M, 3), np.nan)
    covs = np.zeros((M, 3, 3))
    init = np.zeros(M, dtype=bool)
    K_s, cTi = ds.K_s, ds.cam_T_imu
    started, updated, gated, unusable = range(len(OUTCOMES))
    counts = np.zeros(len(OUTCOMES), dtype=int)  # observations per outcome
    nis_all = []
    for t in range(ds.n_steps):
        ids, z = ds.observations_at(t)
        if len(ids) == 0:
            continue
        known = init[ids]
        outcome = np.full(len(ids), unusable, dtype=np.int8)
        nis_t = np.full(len(ids), np.nan)
        if known.any():
            j = ids[known]
            m_new, P_new, ok, nis, front = update_landmarks(means[j], covs[j], z[known], poses[t],
                                                            K_s, cTi, V, gate, min_depth)
            means[j], covs[j] = m_new, P_new
            outcome[known] = np.where(ok, updated, np.where(front, gated, unusable))
            nis_t[known] = nis
            nis_all.append(nis[ok])
        new = ~known
        if new.any():
            j = ids[new]
            m0, _, Jz, valid = landmark_from_stereo(z[new], ds.K, ds.b, poses[t], ds.imu_T_cam,
                                                    limits)
            jv = j[valid]
            means[jv] = m0[valid]
            covs[jv] = Jz[valid] @ V @ np.swapaxes(Jz[valid], 1, 2)
            init[jv] = True
            outcome[new] = np.where(valid, started, unusable)
        counts += np.bincount(outcome, minlength=len(OUTCOMES))
        if record is not None:
            record(MapStep(t, ids, means[ids], covs[ids], outcome, nis_t))
    nis = np.concatenate(nis_all) if nis_all else np.zeros(0)
    return MapResult(means=means, covs=covs, initialized=init, nis=nis, used=int(counts[updated]),
                     rejected_gate=int(counts[gated]), rejected_geometry=int(counts[unusable]))


# ------------------------------------------------------------------ the dense textbook form
def dense_update(mu, Sigma, ids, z, pose, K_s, cam_T_imu, V):
    """The report's update over the whole map, for teaching and as a reference.

    mu: (3M,) stacked landmarks, Sigma: (3M, 3M), ids: (k,) observed landmarks, z: (k, 4).
    Full ``H`` (4k x 3M), ``K = Σ Hᵀ (H Σ Hᵀ + I⊗V)⁻¹`` (by a solve, never inv),
    ``μ ← μ + K r``, Joseph form ``Σ ← (I - K H) Σ (I - K H)ᵀ + K (I⊗V) Kᵀ``.
    Cost O(M² k + M k²) per step, against O(k) for ``update_landmarks``."""
    M3 = len(mu)
    k = len(ids)
    m = mu.reshape(-1, 3)[ids]
    obs = observe(K_s, cam_T_imu, pose, m)
    H = np.zeros((4 * k, M3))
    for i, j in enumerate(ids):
        H[4 * i:4 * i + 4, 3 * j:3 * j + 3] = obs.H_map[i]
    r = (z - obs.z).reshape(-1)
    Rn = np.kron(np.eye(k), V)
    S = H @ Sigma @ H.T + Rn
    K = np.linalg.solve(S, H @ Sigma).T  # Σ Hᵀ S⁻¹ (S and Σ symmetric)
    IKH = np.eye(M3) - K @ H
    return mu + K @ r, IKH @ Sigma @ IKH.T + K @ Rn @ K.T


def map_landmarks_dense(ds, poses, sigma_px: float = 1.0,
                        limits: TriangulationLimits | None = None):
    """``map_landmarks`` with the dense update and no gating: (means (M, 3), Sigma (3M, 3M))."""
    poses = checked_poses(ds, poses)
    V = sigma_px**2 * np.eye(4)
    M = ds.n_landmarks
    mu = np.zeros(3 * M)
    Sigma = np.eye(3 * M)  # placeholder prior for landmarks not yet seen (never observed)
    init = np.zeros(M, dtype=bool)
    for t in range(ds.n_steps):
        ids, z = ds.observations_at(t)
        if len(ids) == 0:
            continue
        known = init[ids]
        if known.any():
            mu, Sigma = dense_update(mu, Sigma, ids[known], z[known], poses[t], ds.K_s,
                                     ds.cam_T_imu, V)
        if (~known).any():
            j = ids[~known]
            m0, _, Jz, valid = landmark_from_stereo(z[~known], ds.K, ds.b, poses[t],
                                                    ds.imu_T_cam, limits)
            for jj, mm, J in zip(j[valid], m0[valid], Jz[valid], strict=True):
                sl = slice(3 * jj, 3 * jj + 3)
                mu[sl] = mm
                Sigma[sl, :] = 0.0
                Sigma[:, sl] = 0.0
                Sigma[sl, sl] = J @ V @ J.T
                init[jj] = True
    means = mu.reshape(-1, 3).copy()
    means[~init] = np.nan
    return means, Sigma
