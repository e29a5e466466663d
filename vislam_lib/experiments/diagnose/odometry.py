"""Visual odometry: every relative IMU pose of a drive from stereo alone, by a two-view
bundle adjustment of all step pairs at once (optionally with a global disparity offset).

One Gauss-Newton step, in named parts: :func:`_residuals` (residuals, Jacobians and Huber
weights of every correspondence), :func:`_normal_equations` (the points eliminated: the
Schur-reduced 6x6 system of each pair, and the blocks of the offset c), and
:func:`_gauss_newton_step` (solve for c, then each pair's δ, then back-substitute the points).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ...core.camera import pixels_jacobian, stereo_matrix
from ...core.lie import exp_se3, inv_se3, log_se3
from ...core.sym3 import inv_sym3
from ...data import Dataset
from .motion import compose_steps, relative_poses
from .pairs import FramePairs, frame_pairs

__all__ = ["VisualOdometry", "visual_odometry", "with_disparity_offset", "span_errors"]

#: from the second Gauss-Newton step on (at once from a given start D0), a correspondence
#: beyond _CUT Huber thresholds counts for nothing
_CUT, _CUT_AFTER = 4.0, 1

#: the columns of ``K_s`` that ``z_k = K_s [a, b, 1, ρ]`` depends on through (a, b, ρ)
_POINT_COLUMNS = [0, 1, 3]


@dataclass
class VisualOdometry:
    """Frame-to-frame relative IMU poses measured from stereo alone.

    D: (T-1, 4, 4) ``T_k⁻¹ T_{k+gap}``; info: (T-1, 6, 6) information of a right perturbation
    of D (σ_px = 1 unless given); n: (T-1,) correspondences used; valid: (T-1,) bool
    (enough points and a well-conditioned fit); inlier: (n_corr,) bool (Huber weight 1);
    twist: (T-1, 6) ``log(D)/(t_{k+gap} - t_k)``, the visual twist ``[v; ω]`` in the IMU
    frame (gap = 1 unless the pairs span more steps);
    repeated: (T-1,) bool, repeated frames (:meth:`FramePairs.repeated`), zero visual motion;
    disparity_offset, disparity_offset_sigma: the fitted c (px) and its 1σ, if estimated;
    residual_d2: (n_corr,) squared norm of each point's 8 residuals at the solution, in units
    of sigma_px; residual_dof: (n_corr,) its degrees of freedom, ``5 - 6/n_k`` (8 pixels, 3
    unknowns of the point, 6 of the pair shared by its n_k points; 0 in an invalid pair)."""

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
    residual_d2: np.ndarray | None = None
    residual_dof: np.ndarray | None = None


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
    prob = _TwoViewProblem.of(ds, pairs, sigma_px, huber)
    ok = prob.has & (pairs.counts >= min_points)
    p = _inverse_depth_points(ds, pairs.z0)
    c = 0.0
    for it in range(iterations):
        cut = None if it < _CUT_AFTER and D0 is None else prob.huber * _CUT
        ne = _normal_equations(prob, _residuals(prob, D, p, c, cut))
        good = _well_conditioned(ne.S, ok)
        delta, dp, dc = _gauss_newton_step(prob, ne, good, estimate_disparity_offset)
        D = D @ exp_se3(delta)
        p = p + dp
        c += dc
        if np.abs(delta[good]).max(initial=0.0) < 1e-9 and abs(dc) < 1e-6:
            break
    ne = _normal_equations(prob, _residuals(prob, D, p, c, prob.huber * _CUT))
    ok = _well_conditioned(ne.S, ok)
    sigma_c = _offset_sigma(ne, ok, sigma_px, huber) if estimate_disparity_offset else np.nan
    n_k = pairs.counts[pairs.step]
    dof = np.where(ok[pairs.step], 5.0 - 6.0 / np.maximum(n_k, 1), 0.0)
    return VisualOdometry(D=D, info=ne.S / sigma_px**2, n=pairs.counts, valid=ok,
                          inlier=ne.d <= huber, twist=_visual_twists(ds, D, pairs.gap),
                          sigma_px=sigma_px, repeated=pairs.repeated(), disparity_offset=c,
                          disparity_offset_sigma=float(sigma_c), residual_d2=ne.d**2,
                          residual_dof=dof)


# ---------------------------------------------------------------- the adjustment's parts
@dataclass(frozen=True)
class _TwoViewProblem:
    """What stays fixed while the adjustment runs: the correspondences (n rows, segments of
    the T-1 pairs), the camera and the robust loss."""

    pairs: FramePairs
    X: np.ndarray  # imu_T_cam
    oTi: np.ndarray  # cam_T_imu
    Ks: np.ndarray  # (4, 4) stereo matrix
    K0: np.ndarray  # (4, 3) dz_k/d(a, b, ρ), the same for every point
    has: np.ndarray  # (T-1,) bool, pairs with a correspondence
    n_pairs: int
    sigma_px: float
    huber: float

    @classmethod
    def of(cls, ds: Dataset, pairs: FramePairs, sigma_px, huber) -> _TwoViewProblem:
        Ks = stereo_matrix(ds.K, ds.b)
        return cls(pairs=pairs, X=ds.imu_T_cam, oTi=inv_se3(ds.imu_T_cam), Ks=Ks,
                   K0=Ks[:, _POINT_COLUMNS], has=pairs.counts > 0, n_pairs=ds.n_steps - 1,
                   sigma_px=sigma_px, huber=huber)

    def reduce(self, x) -> np.ndarray:
        """Sum rows of x (n, ...) over each pair's correspondences."""
        return _reduce(x, self.pairs.starts[:-1], self.has, self.n_pairs)


@dataclass
class _Residuals:
    """Every correspondence at the current estimate: residuals r0, r1 (n, 4) at k and
    k + gap (the offset c taken off the uR rows), Jacobians of r1 with respect to the point
    ``J1p`` (n, 4, 3) and to δ ``J1d`` (n, 4, 6), whitened norms d (n,), Huber weights w (n,)."""

    r0: np.ndarray
    r1: np.ndarray
    J1p: np.ndarray
    J1d: np.ndarray
    d: np.ndarray
    w: np.ndarray


@dataclass
class _NormalEquations:
    """One Gauss-Newton step with the points eliminated.

    S (T-1, 6, 6), b (T-1, 6): the Schur-reduced system of each pair's δ; Hpp_inv (n, 3, 3),
    Hpd (n, 3, 6), gp (n, 3): the point blocks, for back-substitution; d (n,): whitened
    residual norms; Hpc (n, 3), Sdc (T-1, 6), Scc (T-1,), bc (T-1,): the blocks of the global
    offset c (``dh/dc = e_3``, the uR row, in both frames)."""

    S: np.ndarray
    b: np.ndarray
    Hpp_inv: np.ndarray
    Hpd: np.ndarray
    gp: np.ndarray
    d: np.ndarray
    Hpc: np.ndarray
    Sdc: np.ndarray
    Scc: np.ndarray
    bc: np.ndarray


def _reduce(x, seg, has, n_pairs):
    """Sum rows of x (n, ...) over the pairs (contiguous segments starting at ``seg``)."""
    out = np.zeros((n_pairs,) + x.shape[1:])
    out[has] = np.add.reduceat(x, seg[has], axis=0)
    return out


def _inverse_depth_points(ds: Dataset, z0) -> np.ndarray:
    """(n, 3) points ``(a, b, ρ)`` triangulated from the pixels at k: the point in the optical
    frame at k is ``q0 = [a, b, 1, ρ] ~ [x, y, z, 1] / z``, so ``z_k = K_s q0`` is linear in
    (a, b, ρ) and the parametrization stays good far away."""
    fsu, fsv, cu, cv = ds.K[0, 0], ds.K[1, 1], ds.K[0, 2], ds.K[1, 2]
    return np.stack([(z0[:, 0] - cu) / fsu, (z0[:, 1] - cv) / fsv,
                     (z0[:, 0] - z0[:, 2]) / (fsu * ds.b)], axis=1)


def _residuals(prob: _TwoViewProblem, D, p, c, cut=None) -> _Residuals:
    """Residuals, Jacobians and Huber weights at relative poses D, points p and offset c;
    a correspondence beyond ``cut`` (whitened) gets weight ~0 (a wrong association: Huber's
    bounded weight would still let thousands of them pull the global offset c)."""
    X, oTi, Ks = prob.X, prob.oTi, prob.Ks
    q0 = np.stack([p[:, 0], p[:, 1], np.ones(len(p)), p[:, 2]], axis=1)
    r0 = prob.pairs.z0 - q0 @ Ks.T
    C_pair = oTi @ inv_se3(D) @ X  # optical k -> optical k+1, (T-1, 4, 4)
    C, KC = C_pair[prob.pairs.step], (Ks @ C_pair)[prob.pairs.step]  # (n, 4, 4)
    q1 = np.einsum("nij,nj->ni", C, q0)
    z1 = np.einsum("nij,nj->ni", KC, q0) / q1[:, 2, None]  # K_s π(q1)
    r1 = prob.pairs.z1 - z1
    r0[:, 2] -= c
    r1[:, 2] -= c
    s1 = q1 @ X.T  # homogeneous IMU coordinates at k+1, [s; ρ]
    # K_s π'(q1) A = (K_s A - z1 e₃ᵀA) / q1₃ (camera.pixels_jacobian): the products with C's
    # point columns and with oTi need no 4 x 4 Jacobian per point
    J1p = pixels_jacobian(KC, z1, C[:, 2], q1[:, 2])[:, :, _POINT_COLUMNS]
    # (n, 4, 3): the first 3 columns of K_s π'(q1) oTi (odot's last row is zero, so its last
    # column multiplies nothing)
    M = pixels_jacobian((Ks @ oTi)[:, :3], z1, oTi[2, :3], q1[:, 2])
    # -M [ρ I, -s^] (odot(s1)): a row m of M gives [-ρ m, -m s^ = m × s]
    J1d = np.empty((len(M), 4, 6))
    J1d[:, :, :3] = -s1[:, 3, None, None] * M
    s = s1[:, None, :3]
    J1d[:, :, 3] = M[:, :, 1] * s[:, :, 2] - M[:, :, 2] * s[:, :, 1]
    J1d[:, :, 4] = M[:, :, 2] * s[:, :, 0] - M[:, :, 0] * s[:, :, 2]
    J1d[:, :, 5] = M[:, :, 0] * s[:, :, 1] - M[:, :, 1] * s[:, :, 0]
    d = np.sqrt(np.sum(r0**2, 1) + np.sum(r1**2, 1)) / prob.sigma_px
    w = np.where(d <= prob.huber, 1.0, prob.huber / np.maximum(d, 1e-12))
    if cut is not None:  # (a tiny weight keeps the point's own 3x3 block invertible)
        w = np.where(d <= cut, w, 1e-9)
    return _Residuals(r0=r0, r1=r1, J1p=J1p, J1d=J1d, d=d, w=w)


def _normal_equations(prob: _TwoViewProblem, res: _Residuals) -> _NormalEquations:
    """The weighted normal equations with the 3x3 point blocks eliminated (Schur complement),
    summed over each pair, and the blocks of the offset c."""
    K0, J1p, J1d, r0, r1, w = prob.K0, res.J1p, res.J1d, res.r0, res.r1, res.w
    W1p = np.swapaxes(J1p, 1, 2) * w[:, None, None]  # J1pᵀ W, (n, 3, 4)
    W1d = np.swapaxes(J1d, 1, 2) * w[:, None, None]  # J1dᵀ W, (n, 6, 4)
    Hpp = w[:, None, None] * (K0.T @ K0) + W1p @ J1p  # dr0/dp = -K0 at every point
    Hpd = W1p @ J1d
    Hdd = W1d @ J1d
    gp = w[:, None] * (r0 @ K0) + np.einsum("nij,nj->ni", W1p, r1)
    gd = np.einsum("nij,nj->ni", W1d, r1)
    Hpp_inv = inv_sym3(Hpp)
    HdpHi = np.swapaxes(Hpd, 1, 2) @ Hpp_inv  # (n, 6, 3)
    S = prob.reduce(Hdd - HdpHi @ Hpd)
    b = prob.reduce(gd - np.einsum("nij,nj->ni", HdpHi, gp))
    # the global offset c: dh/dc = e_3 (the uR row) in both frames
    Hpc = w[:, None] * (K0[2] + J1p[:, 2, :])
    Hdc = w[:, None] * J1d[:, 2, :]
    PiHpc = np.einsum("nij,nj->ni", Hpp_inv, Hpc)
    Sdc = prob.reduce(Hdc - np.einsum("nji,nj->ni", Hpd, PiHpc))
    Scc = prob.reduce(2 * w - np.sum(Hpc * PiHpc, 1))
    bc = prob.reduce(w * (r0[:, 2] + r1[:, 2]) - np.sum(PiHpc * gp, 1))
    return _NormalEquations(S=S, b=b, Hpp_inv=Hpp_inv, Hpd=Hpd, gp=gp, d=res.d, Hpc=Hpc,
                            Sdc=Sdc, Scc=Scc, bc=bc)


def _well_conditioned(S, ok) -> np.ndarray:
    """(T-1,) bool: the pairs of ``ok`` whose reduced system S is finite and well
    conditioned."""
    ok = ok & np.all(np.isfinite(S), axis=(1, 2))
    return ok & (np.linalg.cond(np.where(ok[:, None, None], S, np.eye(6))) < 1e12)


def _solve_offset(ne: _NormalEquations, good):
    """The step of the offset c (with every δ eliminated) over the pairs ``good``, and its
    information."""
    S, b, Sdc = ne.S[good], ne.b[good], ne.Sdc[good]
    SiSdc = np.linalg.solve(S, Sdc[..., None])[..., 0]
    Sibd = np.linalg.solve(S, b[..., None])[..., 0]
    info_c = np.sum(ne.Scc[good] - np.sum(Sdc * SiSdc, 1))
    return np.sum(ne.bc[good] - np.sum(Sdc * Sibd, 1)) / info_c, info_c


def _gauss_newton_step(prob: _TwoViewProblem, ne: _NormalEquations, good, with_offset: bool):
    """The steps of c, then of each good pair's δ (T-1, 6) (zero elsewhere), then of the
    points dp (n, 3) by back-substitution. Returns (δ, dp, dc)."""
    dc = _solve_offset(ne, good)[0] if with_offset else 0.0
    delta = np.zeros((prob.n_pairs, 6))
    delta[good] = np.linalg.solve(ne.S[good], (ne.b[good] - ne.Sdc[good] * dc)[..., None])[..., 0]
    dp = np.einsum("nij,nj->ni", ne.Hpp_inv,
                   ne.gp - np.einsum("nij,nj->ni", ne.Hpd, delta[prob.pairs.step]) - ne.Hpc * dc)
    return delta, dp, dc


def _offset_sigma(ne: _NormalEquations, ok, sigma_px, huber) -> float:
    """1σ of the offset c, from the robust residual scale of the inliers (so that it does not
    hinge on sigma_px)."""
    s_hat = float(np.sqrt(np.mean(np.minimum(ne.d, huber) ** 2) / 8)) * sigma_px
    return s_hat / np.sqrt(_solve_offset(ne, ok)[1])


def _visual_twists(ds: Dataset, D, gap: int) -> np.ndarray:
    """(T-1, 6) ``log(D_k) / (t_{k+gap} - t_k)``."""
    n_pairs = ds.n_steps - 1
    t = ds.time_stamps
    span = t[np.minimum(np.arange(n_pairs) + gap, n_pairs)] - t[:-1]
    return log_se3(D) / span[:, None]


# ---------------------------------------------------------------- using the result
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
