"""Frame pairs and reprojection: every landmark seen at steps k and k + gap, triangulated at
k, and its stereo reprojection at k + gap through a relative pose.

:func:`reprojection_errors` is the frame-to-frame reprojection error by which every model is
judged (CONTRIBUTING.md §7); :func:`_predict` also gives the Jacobians the fits need, and
:func:`_whitening` the covariance of a residual whose both ends carry pixel noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...core.camera import TriangulationLimits, dpi_dq, stereo_matrix, triangulate
from ...core.errors import InputError
from ...core.lie import inv_se3, odot
from ...data import Dataset

__all__ = ["ALL_POINTS", "FramePairs", "frame_pairs", "reprojection_errors"]

#: every point with positive disparity (the metric of CONTRIBUTING.md §7 and data/README.md)
ALL_POINTS = TriangulationLimits(min_disparity=0.0, min_depth=0.0, max_depth=np.inf)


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
    frame-to-frame reprojection error of CONTRIBUTING.md §7."""
    z = _predict(pairs, ds, np.asarray(D, float), imu_T_cam)
    return np.linalg.norm(pairs.z1 - z, axis=1)



def _whitening(B, sigma_px):
    """(n, 4, 4) L⁻¹ with ``L Lᵀ = σ² (I + B Bᵀ)``, the residual covariance when z1 and the
    triangulated z0 both carry pixel noise σ."""
    S = sigma_px**2 * (np.eye(4) + B @ np.swapaxes(B, -1, -2))
    L = np.linalg.cholesky(S)
    return np.linalg.inv(L)
