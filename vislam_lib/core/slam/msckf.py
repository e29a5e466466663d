"""A multi-state constraint Kalman filter (MSCKF, Mourikis & Roumeliotis 2007) with the
right-invariant error of the joint filter: delayed, multi-view use of every feature track.

The state is the current IMU pose and a sliding window of W pose clones, one per step,
each with the invariant error ``T = exp(ξ^) T̂`` (world frame, ``ξ = [ρ; φ]``). No landmark
enters the state. When a track ends, or when the clone it started on leaves the window, the
feature is triangulated from all its stereo observations at the clones (Gauss–Newton on
the pixels, clones held at their estimates), and its stacked residual

    r = z - h(T̂, f̂) ≈ H_x ξ + H_f δf + n,   H_ξ,c = [-H_f,c, H_f,c f̂^]   (per clone c)

is projected onto the left null space of H_f (``Q₂ᵀ``, from a QR of H_f): ``Q₂ᵀ r ≈ Q₂ᵀ H_x ξ +
Q₂ᵀ n``, which no longer depends on the feature. That is the update: its linearization
point is the multi-view estimate of the point, not a first stereo sighting, and a global
rigid motion of the world (``ξ_c = g`` for every clone, ``δf = ρ_g + φ_g × f``) gives
``H_x g + H_f δf = 0`` at any estimate, so the filter never gains information about it.
Equivalent to the EKF update with the feature in the state under a flat prior, then
marginalized (Yang et al. 2017): the tests check that.

Before a track is used, a sighting whose own NIS at the triangulated point is a gross error
(beyond the pixel model's ``1 - SIGHTING_ALPHA`` quantile; a wrong association) is dropped
and the point triangulated again without it; the χ² gate then tests the whole track. A
track that fails is tested again in halves, each with a point of its own (then the halves
that fail, ``SPLIT_ROUNDS`` times): a feature tracker that slips onto another point midway
leaves two consistent tracks, and on the real 03 the gate's rejections had grown with a
track's length. When the drive ends, every open track is used. Every observation row gets a
status (``landmark_health.STATUS``: used, gated, or unused: a track of one sighting, or a
point that does not triangulate). A step's update takes whichever form costs fewer flops: the
information form (one k x k solve, k the columns of Σ its tracks touch) or the Kalman form
over its m rows.
"""

from __future__ import annotations

import time
import warnings
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import as_strided
from scipy import stats
from scipy.linalg import LinAlgError, LinAlgWarning, cholesky, lu_factor, lu_solve, solve_triangular
from scipy.linalg.lapack import dpotrf, dpotrs
from threadpoolctl import threadpool_limits

from ..camera import TriangulationLimits, pi, pixels_jacobian, triangulate
from ..errors import FilterHealthError, InputError
from ..lie import adjoint, exp_se3, hat, inv_se3
from ..predict import check_motion
from ..sym3 import inv_sym3, solve_sym3
from .config import SlamConfig, SlamResult, step_noises
from .landmark_health import GATED, UPDATE
from .robust import config_nis_distribution, weight_function
from .update import compress_stereo, stereo_noise, stereo_rows

__all__ = ["track_jacobians", "pose_jacobian", "point_pixels", "triangulate_tracks",
           "project_out_feature", "run_msckf", "sighting_d2", "gated_nis_per_dof",
           "DEFAULT_WINDOW", "SIGHTING_ALPHA", "SPLIT_ROUNDS"]

DEFAULT_WINDOW = 25  # clones; a track longer than this is used in pieces
#: a sighting whose residual at its track's triangulated point is beyond the pixel model's
#: 1 - SIGHTING_ALPHA quantile (3 rows) is a gross error (a wrong association): dropped from
#: its track before the track is used
SIGHTING_ALPHA = 1e-3
GROSS_ROUNDS = 3  # at most this many gross errors are taken out of one track
#: a track that fails its gate is tested again in halves, then their failed halves, ...
#: this many times (a feature tracker that slips onto another point mid-track leaves two
#: consistent pieces)
SPLIT_ROUNDS = 2
SPLIT_MIN = 4  # the fewest sightings of a track split in halves
#: a start for the multi-view fit from any positive disparity: a far point is fitted too
_START_LIMITS = TriangulationLimits(min_disparity=1e-3, min_depth=0.0, max_depth=np.inf)


def track_jacobians(K_s, cam_T_imu, poses, f, C=None):
    """Stereo pixels of world points f (..., 3), each seen from its poses (..., n, 4, 4)
    world_T_imu, with Jacobians: ``(z (..., n, 4), H_pose (..., n, 4, 6), H_f (..., n, 4, 3),
    q (..., n, 4))``. H_pose is w.r.t. the invariant error ``T = exp(ξ^) T̂`` of each pose,
    ``[-H_f, H_f f^]``. ``C`` (..., n, 4, 4): the poses' optical_T_world
    ``cam_T_imu poses⁻¹``, when already known (poses is then not read)."""
    f = np.asarray(f, dtype=float)
    if C is None:
        C = np.asarray(cam_T_imu) @ inv_se3(np.asarray(poses, dtype=float))
    z, H_f, q = point_pixels(K_s, C, f)
    return z, pose_jacobian(H_f, f), H_f, q


def pose_jacobian(H_f, f):
    """(..., n, r, 6): the Jacobian of r pixel rows in the invariant errors ξ of their n poses,
    from their Jacobian H_f (..., n, r, 3) in the world point f (..., 3): ``[-H_f, H_f f^]``
    (``exp(ξ^) T̂`` moves the point by ``-(ρ + φ × f)`` relative to the pose)."""
    return np.concatenate([-H_f, H_f @ hat(f)[..., None, :, :]], axis=-1)


def triangulate_tracks(K_s, cam_T_imu, K, b, poses, z, mask=None, iterations: int = 4,
                       min_depth: float = 1.0, weigh=None, sigma_px: float = 1.0):
    """Gauss–Newton estimates of g points, each from its stereo sightings z (g, n, 4) at
    poses (g, n, 4, 4) (``mask`` (g, n): which sightings exist; None: all), started from the
    stereo triangulation of each point's sighting with the largest disparity. Returns
    ``(f (g, 3), ok (g,))``; not ok where no start triangulates or the point ends within
    ``min_depth`` of (or behind) a camera. ``weigh`` (a sighting's squared residual in units
    of ``sigma_px`` -> weight, :func:`~.robust.weight_function`) makes it iteratively
    reweighted least squares (a robust estimate)."""
    return _triangulate(K_s, cam_T_imu, K, b, poses, z, mask, iterations, min_depth, weigh,
                        sigma_px)[:2]


def _triangulate(K_s, cam_T_imu, K, b, poses, z, mask=None, iterations: int = 4,
                 min_depth: float = 1.0, weigh=None, sigma_px: float = 1.0, C=None,
                 imu_T_cam=None, P=None):
    """:func:`triangulate_tracks`, also returning the predicted pixels (g, n, 4) at f;
    ``C`` (g, n, 4, 4): the optical_T_world of each sighting, its ``P = K_s C`` and
    ``imu_T_cam``, when known."""
    z = np.asarray(z, dtype=float)
    g = len(z)
    mask = np.ones(z.shape[:2], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    best = np.argmax(np.where(mask, z[..., 0] - z[..., 2], -np.inf), axis=1)
    zb, Tb = z[np.arange(g), best], poses[np.arange(g), best]
    p_c, _, ok = triangulate(zb, K, b, _START_LIMITS)
    p_c[~ok] = (0.0, 0.0, 10.0)  # a finite stand-in, never reported (ok stays False)
    if imu_T_cam is None:
        imu_T_cam = inv_se3(cam_T_imu)
    s = p_c @ imu_T_cam[:3, :3].T + imu_T_cam[:3, 3]  # IMU frame
    f = np.einsum("gij,gj->gi", Tb[:, :3, :3], s) + Tb[:, :3, 3]
    if C is None:  # optical_T_world of each sighting
        C = np.asarray(cam_T_imu) @ inv_se3(poses)
    P = np.asarray(K_s) @ C if P is None else P
    D = C[..., 2, :]
    w = mask.astype(float)  # absent sightings weigh nothing
    for _ in range(iterations):
        zp, H_f, _ = _project(P, D, f)
        wi = w if weigh is None else w * weigh(np.sum((z - zp) ** 2, axis=-1) / sigma_px**2)
        J = (H_f * wi[..., None, None]).reshape(g, -1, 3)
        JtJ = np.swapaxes(J, 1, 2) @ H_f.reshape(g, -1, 3) + 1e-12 * np.eye(3)
        Jtr = np.einsum("gmi,gm->gi", J, (z - zp).reshape(g, -1))
        step = solve_sym3(JtJ, Jtr)
        f = f + step
        if np.abs(step).max() < 1e-9 * max(1.0, np.abs(f).max()):
            break
    zp, _, q3 = _project(P, D, f)
    ok &= ((q3 > min_depth) | ~mask).all(axis=1) & np.isfinite(f).all(axis=1)
    return f, ok, zp


def point_pixels(K_s, C, f):
    """Stereo pixels of points f (..., 3) seen through the optical_T_world transforms
    C (..., n, 4, 4), with their Jacobian in f: ``(z (..., n, 4), H_f (..., n, 4, 3),
    q (..., n, 4))``; the point-only part of :func:`track_jacobians`.

    ``H_f = K_s π'(q) C₃`` (C₃ = ``C[:, :3]``) written out by
    :func:`~vislam_lib.core.camera.pixels_jacobian`: ``(K_s C₃ - z (e₃ᵀ C₃)) / q₃``, one
    product with ``K_s C`` instead of a 4 x 4 Jacobian per sighting (the tests check the two
    agree)."""
    C, K_s = np.asarray(C, dtype=float), np.asarray(K_s)
    q = np.einsum("...nij,...j->...ni", C[..., :, :3], f) + C[..., :, 3]
    z = pi(q) @ K_s.T
    return z, pixels_jacobian(K_s @ C[..., :, :3], z, C[..., 2, :3], q[..., 2]), q


def _project(P, D, f):
    """:func:`point_pixels` from ``P = K C`` (..., n, r, 4) (K any r x 4: K_s, or its
    compressed rows) and the depth rows ``D = e₃ᵀ C`` (..., n, 4), which do not change while
    a point is fitted: ``(z (..., n, r), H_f (..., n, r, 3), q₃ (..., n))``."""
    u = np.einsum("...nij,...j->...ni", P[..., :, :3], f) + P[..., :, 3]  # K q
    q3 = np.einsum("...nj,...j->...n", D[..., :3], f) + D[..., 3]
    z = u / q3[..., None]  # K π(q)
    return z, pixels_jacobian(P[..., :, :3], z, D[..., :3], q3), q3


def sighting_d2(K_s, cam_T_imu, poses, z, f, V, pose_covs=None, C=None):
    """(g, n) NIS of each stereo sighting z (g, n, 4) at its point f (g, 3), seen from poses
    (g, n, 4, 4) with covariances ``pose_covs`` (g, n, 6, 6) of their invariant error (None:
    known poses): ``rᵀ (H_ξ Σ_ξ H_ξᵀ + V)⁻¹ r`` over the 3 rows of a compressed sighting
    (uL, uR and v̄ = (vL + vR)/2), the point held at f (``C``: as in
    :func:`track_jacobians`)."""
    zp, Hp, Hf, _ = track_jacobians(K_s, cam_T_imu, poses, f, C)
    shape = zp.shape[:-1]
    Hp, _, r, Vd = compress_stereo(Hp.reshape(-1, 4, 6), Hf.reshape(-1, 4, 3),
                                   (z - zp).reshape(-1, 4), V)
    S = np.zeros((len(r), 3, 3)) + np.diag(Vd)  # V is σ²I in the MSCKF: one diagonal
    if pose_covs is not None:
        S = S + Hp @ np.asarray(pose_covs).reshape(-1, 6, 6) @ np.swapaxes(Hp, 1, 2)
    return np.einsum("ki,ki->k", r, solve_sym3(S, r)).reshape(shape)


def project_out_feature(H_x, H_f, r):
    """Left null-space projection of stacked tracks: with ``H_f = [Q₁ Q₂] [R; 0]``
    (..., m, 3), return ``(Q₂ᵀ H_x, Q₂ᵀ r)`` (m - 3 rows each). Rows must be whitened
    (unit noise): Q₂ is orthonormal, so the projected noise stays the identity. The textbook
    form: the filter uses the same rows' information without forming Q₂ (the Schur
    complement of the point, in the module's docstring), and the tests check the two agree."""
    Q = np.linalg.qr(H_f, mode="complete")[0]
    Q2t = np.swapaxes(Q[..., :, 3:], -1, -2)
    return Q2t @ H_x, np.einsum("...ij,...j->...i", Q2t, r)


@lru_cache(maxsize=None)
def _chi2_ppf(p: float, dof: int) -> float:
    """χ²_dof quantile at p, remembered (the gate of a track of 3n - 3 rows)."""
    return float(stats.chi2.ppf(p, dof))


@lru_cache(maxsize=None)
def gated_nis_per_dof(p: float | None, dof: int) -> float:
    """``E[X / k | X ≤ q]`` for ``X ~ χ²_k`` and its gate ``q = F⁻¹(p)`` (k = dof): what a
    track's NIS per degree of freedom averages behind the gate, ``F_{k+2}(q) / p``
    (1 without a gate). Short tracks lose the most: 0.88 at k = 3, 0.97 at k = 30 (p 0.95)."""
    if p is None:
        return 1.0
    return float(stats.chi2.cdf(_chi2_ppf(p, dof), dof + 2) / p)


class _Window:
    """The current pose ``mu``, the clones (c, 4, 4) and their steps, and one Σ over
    ``[ξ_current, ξ_clone 1, ..., ξ_clone c]`` (6 + 6c rows)."""

    def __init__(self, T0, prior_std: float):
        self.mu = np.array(T0, dtype=float)
        self.clones = np.zeros((0, 4, 4))
        self.steps = np.zeros(0, dtype=int)
        # the prior on T0 is stated as a right perturbation; in the world frame Ad(T0) δ
        A = adjoint(self.mu)
        self.Sigma = prior_std**2 * A @ A.T

    def propagate(self, u, tau, W) -> None:
        """``μ ← μ exp(τ u^)``; ``Σ_cc ← Σ_cc + Ad(μ⁺) W Ad(μ⁺)ᵀ`` (invariant: F = I)."""
        self.mu = self.mu @ exp_se3(tau * u)
        G = adjoint(self.mu)
        self.Sigma[:6, :6] += G @ W @ G.T

    def clone(self, t: int) -> None:
        """Append a clone of the current pose (its rows and columns copy the current
        pose's: ``Σ ← J Σ Jᵀ`` with ``J = [I; I₆ 0]``)."""
        n = self.Sigma.shape[0]
        S = np.empty((n + 6, n + 6))
        S[:n, :n] = self.Sigma
        S[n:, :n] = self.Sigma[:6]
        S[:n, n:] = self.Sigma[:, :6]
        S[n:, n:] = self.Sigma[:6, :6]
        self.Sigma = S
        self.clones = np.concatenate([self.clones, self.mu[None]])
        self.steps = np.append(self.steps, t)

    def drop_oldest(self) -> None:
        S = self.Sigma  # without the rows and columns 6:12 of the oldest clone
        self.Sigma = np.block([[S[:6, :6], S[:6, 12:]], [S[12:, :6], S[12:, 12:]]])
        self.clones, self.steps = self.clones[1:], self.steps[1:]

    def retract(self, delta) -> None:
        """``T ← exp(δ^) T`` for the current pose and every clone."""
        E = exp_se3(delta.reshape(-1, 6))  # (1 + c, 4, 4): the current pose's, then each clone's
        self.mu = E[0] @ self.mu
        self.clones = E[1:] @ self.clones

    def pose_covariance(self) -> np.ndarray:
        """(6, 6) in the series' convention (right perturbation): ``Ad(μ⁻¹) Σ Ad(μ⁻¹)ᵀ``."""
        A = adjoint(inv_se3(self.mu))
        return A @ self.Sigma[:6, :6] @ A.T


class _Model:
    """What every step's tracks are tested with: the camera (``K_s``, ``cam_T_imu``,
    ``imu_T_cam``, ``K``, ``b``, read from the Dataset once) and the pixel model of a
    ``SlamConfig``: ``V = σ_px² I₄`` and ``Vd`` (3,) its compressed stereo rows' noise, the
    gate's χ²₄ probability ``gate_p`` (None: no gate), the robust weights ``weigh`` (None:
    Gaussian) and the gross-error threshold ``gross`` of one compressed sighting's NIS."""

    def __init__(self, ds, config: SlamConfig):
        self.K_s, self.K, self.b = np.asarray(ds.K_s), np.asarray(ds.K), float(ds.b)
        self.cam_T_imu = np.asarray(ds.cam_T_imu, dtype=float)
        self.imu_T_cam = inv_se3(self.cam_T_imu)
        self.config = config
        self.V = config.sigma_px**2 * np.eye(4)
        self.Vd = stereo_noise(self.V)
        self.gate_p = None if config.gate is None else float(stats.chi2.cdf(config.gate, 4))
        self.weigh = weight_function(config, d=3)  # a compressed stereo sighting has 3 rows
        self.gross = float(config_nis_distribution(config, d=3).ppf(1.0 - SIGHTING_ALPHA))


class _Step:
    """One step's tracks are tested at its window ``win``, whose clones stay fixed until the
    step's update: each clone's optical_T_world ``C`` (c, 4, 4) is computed once, with
    ``P = K_s C`` (c, 4, 4), its compressed stereo rows ``P3`` (c, 3, 4) and the depth rows
    ``D = e₃ᵀ C`` (c, 4)."""

    def __init__(self, win: _Window, model: _Model, t: int):
        self.win, self.model, self.t = win, model, t
        self.C = model.cam_T_imu @ inv_se3(win.clones)
        self.P = model.K_s @ self.C
        self.P3 = stereo_rows(self.P)
        self.D = self.C[:, 2]


def _tracks_information(step: _Step, steps, z, mask, f, ok):
    """The information of g tracks' projected, whitened rows at a ``step`` (its window,
    camera and pixel model, :class:`_Step`), padded to n sightings (steps
    (g, n), pixels z (g, n, 4), ``mask`` (g, n) the sightings that exist; a padded one names
    a clone of its track), at their points f (g, 3) where ok (g,) (from
    :func:`triangulate_tracks`): ``(rows, ok (g,), nis (g,), info (g, 3, 3))``, rows the
    whitened ``(H_pose (p, n, 3, 6), H_f (p, n, 3, 3), r (p, n, 3), A (p, 3, 3), mask (p, n),
    cols (p, 6n))`` of the p tracks that pass, in order (None when none triangulates), over
    the columns ``cols`` of Σ (its sightings' clones), for :func:`_information` or
    :func:`_schur_rows`. ok: the point triangulated and its NIS passes the χ² gate of ``3 nᵢ - 3``
    degrees of freedom (nᵢ its sightings); info ``A = H_fᵀ H_f`` (whitened) the pixels'
    information on the point.

    The rows are ``Q₂ᵀ H_x``, ``Q₂ᵀ r`` (:func:`project_out_feature`), but Q₂ is never
    formed: ``Q₂ Q₂ᵀ = I - H_f A⁻¹ H_fᵀ``, so with ``B = H_fᵀ H_x`` and ``c = H_fᵀ r``

        Λ = H_xᵀ H_x - Bᵀ A⁻¹ B,   η = H_xᵀ r - Bᵀ A⁻¹ c,

    the Schur complement that marginalizes the point (``H_xᵀ H_x`` is block diagonal, one
    6 x 6 block per sighting). The NIS ``r₂ᵀ (I + Q₂ᵀ M Q₂)⁻¹ r₂`` with
    ``M = H_x Σ_c H_xᵀ`` is the generalized least-squares residual of r against H_f with the
    weight ``(I + M)⁻¹``: ``|ỹ|² - (F̃ᵀ ỹ)ᵀ (F̃ᵀ F̃)⁻¹ F̃ᵀ ỹ``, ``ỹ = L⁻¹ r``, ``F̃ = L⁻¹ H_f``,
    ``L Lᵀ = I + M``, all from ``X = (I + M)⁻¹ [r, H_f]`` (``|ỹ|² = rᵀ X_r``,
    ``F̃ᵀ ỹ = H_fᵀ X_r``, ``F̃ᵀ F̃ = H_fᵀ X_f``). A padded sighting enters as zero rows of H_f,
    H_x and r, which add nothing to any of these."""
    win, model = step.win, step.model
    gate_p, weigh = model.gate_p, model.weigh
    g0, n = steps.shape
    out_nis, out_info = np.full(g0, np.inf), np.zeros((g0, 3, 3))
    if not ok.any():
        return None, ok, out_nis, out_info
    tri = np.flatnonzero(ok)  # the rest is computed for the points that triangulate
    slot = np.searchsorted(win.steps, steps[tri])
    z, f, mask = z[tri], f[tri], mask[tri]
    g = len(tri)
    zp, Hf, _ = _project(step.P3[slot], step.D[slot], f)  # compressed to 3 rows (V = σ²I)
    Hf, r = Hf.reshape(g * n, 3, 3), stereo_rows(z.reshape(g * n, 4)) - zp.reshape(g * n, 3)
    w = (1.0 / np.sqrt(model.Vd)) * mask.reshape(-1, 1)  # whiten; padding: 0
    if weigh is not None:  # a robust model: sighting i has the noise V / wᵢ
        w = w * np.sqrt(weigh(np.sum((r * w) ** 2, axis=1)))[:, None]
    Hf = (Hf * w[..., None]).reshape(g, n, 3, 3)
    Hp = pose_jacobian(Hf, f)  # (g, n, 3, 6), whitened as H_f is
    r = (r * w).reshape(g, n, 3)
    cols = (6 + 6 * slot[:, :, None] + np.arange(6)).reshape(g, 6 * n)
    Sc = _track_covariances(win.Sigma, slot, mask, cols)  # Σ_c of each track: (g, 6n, 6n)
    HS = (Hp @ Sc.reshape(g, n, 6, 6 * n)).reshape(g, 3 * n, n, 6)  # H_x Σ_c
    M = np.swapaxes(np.swapaxes(HS, 1, 2) @ np.swapaxes(Hp, -1, -2), 1, 2)  # H_x Σ_c H_xᵀ
    M = np.ascontiguousarray(M).reshape(g, 3 * n, 3 * n)
    M[:, np.arange(3 * n), np.arange(3 * n)] += 1.0
    Hr = np.concatenate([r.reshape(g, 3 * n, 1), Hf.reshape(g, 3 * n, 3)], axis=-1)
    X = _spd_solve(M, Hr, f"step {step.t}: the innovation covariance of a track")
    Fy = np.einsum("gma,gm->ga", Hr[..., 1:], X[..., 0])  # F̃ᵀ ỹ = H_fᵀ (I + M)⁻¹ r
    FF = np.swapaxes(Hr[..., 1:], 1, 2) @ X[..., 1:]  # F̃ᵀ F̃ = H_fᵀ (I + M)⁻¹ H_f
    nis = np.einsum("gm,gm->g", Hr[..., 0], X[..., 0]) - np.einsum(
        "ga,ga->g", Fy, solve_sym3(0.5 * (FF + np.swapaxes(FF, 1, 2)), Fy))
    dof = 3 * mask.sum(axis=1) - 3
    if gate_p is not None:
        ok[tri] = nis <= np.array([_chi2_ppf(gate_p, int(d)) for d in dof])
    out_nis[tri] = nis / dof  # NIS per degree of freedom
    A = np.einsum("gnia,gnib->gab", Hf, Hf)
    out_info[tri] = A  # the pixels' information on f, clones fixed
    keep = ok[tri]  # the whitened rows of the tracks that pass
    return (Hp[keep], Hf[keep], r[keep], A[keep], mask[keep], cols[keep]), ok, out_nis, out_info


def _track_covariances(Sigma, slot, mask, cols) -> np.ndarray:
    """(g, 6n, 6n): the window's covariance Σ (N, N) over the columns ``cols`` (g, 6n) of g
    tracks' sightings (clones ``slot`` (g, n); ``mask`` (g, n) the sightings that exist).

    A track's sightings are its clones ``a, a+1, ...`` (one clone per step, and a track is
    used when it ends), so its block is one contiguous square of Σ: read as a strided view
    (one copy of each block, where gathering each entry by its index costs several times as
    much). A padded sighting then reads the next clone's entries, or zeros past the window's
    end, instead of its track's last clone: any finite value does, as its rows of H_x are
    zero. Tracks with a gap (or a slot out of order) are gathered entry by entry."""
    g, n = slot.shape
    a = slot[:, 0]
    if not ((slot == a[:, None] + np.arange(n)) | ~mask).all():
        return Sigma[cols[:, :, None], cols[:, None, :]]
    N, m = len(Sigma), 6 * n
    start = 6 * (N + 1)  # Σ's entry (6, 6), the first clone's
    step = 6 * (N + 1)  # one clone further along the diagonal
    end = start + step * int(a.max()) + (m - 1) * (N + 1) + 1  # past the last entry read
    flat = np.ascontiguousarray(Sigma).ravel()
    if end > flat.size:
        flat = np.concatenate([flat, np.zeros(end - flat.size)])
    s8 = flat.itemsize
    V = as_strided(flat[start:], shape=(int(a.max()) + 1, m, m),
                   strides=(step * s8, N * s8, s8), writeable=False)
    return V[a]


def _spd_solve(S, B, what: str) -> np.ndarray:
    """``S⁻¹ B`` (g, m, k) for symmetric positive-definite S (g, m, m) (overwritten): one
    Cholesky factorization and its two triangular solves each (LAPACK potrf, potrs), where
    ``np.linalg.solve`` would factor each S by LU; a FilterHealthError names ``what`` when an
    S is not positive definite."""
    X = np.empty_like(B)
    for i in range(len(S)):
        L, info = dpotrf(S[i].T, lower=1, clean=0, overwrite_a=1)  # S[i].T: Fortran order
        if info != 0:
            raise FilterHealthError(f"{what} ({len(L)}x{len(L)}) is not positive definite")
        X[i], info = dpotrs(L, B[i], lower=1)
    return X


def _schur_parts(Hp, Hf, r, A):
    """``(B = H_fᵀ H_x (g, 3, 6n), A⁻¹ B, A⁻¹ c)`` of whitened tracks
    (:func:`_tracks_information`)."""
    g, n = Hp.shape[:2]
    B = np.swapaxes(np.swapaxes(Hf, -1, -2) @ Hp, 1, 2).reshape(g, 3, 6 * n)
    Ainv = inv_sym3(A)
    return B, Ainv @ B, np.einsum("gab,gb->ga", Ainv, np.einsum("gnia,gni->ga", Hf, r))


def _schur_rows(Hp, Hf, r, A, mask, cols):
    """``(G (k, 3, 6n), r̃ (k, 3), cols (k, 6n))``, the rows of the k sightings that exist:
    ``G = (I - H_f A⁻¹ H_fᵀ) H_x = H_x - H_f A⁻¹ B`` and ``r̃ = r - H_f A⁻¹ c``, whose
    ``Gᵀ G = Λ`` and ``Gᵀ r̃ = η`` (the projector is symmetric and idempotent): 3 rows per
    sighting, 3 of each track's redundant."""
    g, n = Hp.shape[:2]
    _, AiB, Aic = _schur_parts(Hp, Hf, r, A)
    G = -Hf.reshape(g, 3 * n, 3) @ AiB
    G5 = G.reshape(g, n, 3, n, 6)
    k = np.arange(n)
    G5[:, k, :, k, :] += np.swapaxes(Hp, 0, 1)
    rt = r - np.einsum("gnia,ga->gni", Hf, Aic)
    which = np.nonzero(mask)[0]
    return G.reshape(g, n, 3, 6 * n)[mask], rt[mask], cols[which]


def _support(parts) -> np.ndarray:
    """(k,) the columns of Σ the kept tracks ``parts`` touch, sorted: their clones' (the
    current pose's 6 and an unseen clone's never carry information)."""
    return np.unique(np.concatenate([p[5].ravel() for p in parts]))


def _index(s):
    """The columns s (k,) (:func:`_support`) as a slice when they are one run, as tracks that
    are contiguous in time make them (Σ's blocks are then views, not gathered copies)."""
    return slice(int(s[0]), int(s[-1]) + 1) if s[-1] - s[0] + 1 == len(s) else s


def _information(parts, s):
    """``(Λ (k, k), η (k,))``: the information of the kept tracks ``parts`` (whitened rows,
    :func:`_tracks_information`) summed over the columns s (k,) of Σ (:func:`_support`):
    ``Λ = Σ H_xᵀ H_x - Σ Bᵀ A⁻¹ B``, ``η = Σ H_xᵀ r - Σ Bᵀ A⁻¹ c``, each track's point
    marginalized by its Schur complement (``B = H_fᵀ H_x``, ``c = H_fᵀ r``). ``H_xᵀ H_x`` is
    one 6 x 6 block per sighting, on its clone's diagonal block; each track's B (3, 6n) is
    laid over the k columns as ``B̄`` (k, 3) (a track sees a clone at most once, so its
    sightings' columns are distinct; a padded sighting is left out), and the sum over tracks
    of ``B̄ A⁻¹ B̄ᵀ`` is one product of their side-by-side columns."""
    k = len(s)
    Bs, Ws, idx, lam, at, eta = [], [], [], [], [], []
    for Hp, Hf, r, A, mask, cols in parts:
        g, n = mask.shape
        B, AiB, Aic = _schur_parts(Hp, Hf, r, A)
        gi, ni = np.nonzero(mask)  # the sightings that exist
        p = np.searchsorted(s, cols).reshape(g, n, 6)[gi, ni]  # (S, 6): their columns in s
        for X, out in ((B, Bs), (AiB, Ws)):
            Xd = np.zeros((g, k, 3))
            Xd[gi[:, None], p] = np.swapaxes(X, 1, 2).reshape(g, n, 6, 3)[gi, ni]
            out.append(Xd)
        Ht = np.swapaxes(Hp, -1, -2)[gi, ni]  # (S, 6, 3)
        idx.append((p[:, :, None] * k + p[:, None, :]).ravel())
        lam.append((Ht @ Hp[gi, ni]).ravel())  # H_xᵀ H_x, one block per sighting
        at.append(p.ravel())
        eta.append(((Ht @ r[gi, ni, :, None])[..., 0]
                    - np.einsum("gai,ga->gi", B, Aic).reshape(g, n, 6)[gi, ni]).ravel())
    Bd = np.concatenate(Bs)  # (G, k, 3): every track
    Wd = np.concatenate(Ws)
    Lam = np.bincount(np.concatenate(idx), weights=np.concatenate(lam), minlength=k * k)
    Lam = Lam.reshape(k, k) - np.swapaxes(Bd, 0, 1).reshape(k, -1) @ \
        np.swapaxes(Wd, 0, 1).reshape(k, -1).T
    return Lam, np.bincount(np.concatenate(at), weights=np.concatenate(eta), minlength=k)


def _stacked_rows(parts, s):
    """``(G (m, k), r̃ (m,))``: the rows of :func:`_schur_rows` of every part, over the
    columns s (k,) of Σ (:func:`_support`; a padded sighting's columns are zero, so summing
    duplicates is exact)."""
    rows = [_schur_rows(*p) for p in parts]
    k = sum(len(rt) for _, rt, _ in rows)
    r = np.concatenate([rt.ravel() for _, rt, _ in rows])
    rid = np.arange(3 * k).reshape(k, 3)
    idx, w, at = [], [], 0
    for G, rt, cols in rows:
        idx.append((rid[at:at + len(rt), :, None] * len(s)
                    + np.searchsorted(s, cols)[:, None, :]).ravel())
        w.append(G.ravel())
        at += len(rt)
    G = np.bincount(np.concatenate(idx), weights=np.concatenate(w), minlength=3 * k * len(s))
    return G.reshape(3 * k, len(s)), r


def _update_rows(win: _Window, G, r, s, t: int) -> None:
    """The same EKF update in the Kalman form, for m whitened rows G (m, k) over the columns
    s (k,) of Σ, r (m,): ``S = G Σ_ss Gᵀ + I = L Lᵀ``, ``W = L⁻¹ G Σ_s:``, ``Σ⁺ = Σ - Wᵀ W``,
    ``δ = Wᵀ L⁻¹ r``, N the window's size (flops: :func:`_rows_form_is_cheaper`)."""
    S = win.Sigma
    cs = _index(s)
    U = G @ S[cs]  # G Σ_s: (m, N)
    try:
        L = cholesky(U[:, cs] @ G.T + np.eye(len(r)), lower=True, check_finite=False)
    except LinAlgError as err:
        raise FilterHealthError(f"step {t}: the innovation covariance of the window update "
                                f"({len(r)}x{len(r)}) is not positive definite") from err
    X = solve_triangular(L, np.column_stack([U, r]), lower=True, check_finite=False)
    W = X[:, :-1]
    S = S - W.T @ W
    delta = W.T @ X[:, -1]
    if not (np.isfinite(delta).all() and np.isfinite(S).all()):
        raise FilterHealthError(f"step {t}: the state correction is not finite")
    win.Sigma = 0.5 * (S + S.T)
    win.retract(delta)


def _rows_form_is_cheaper(m: int, k: int, N: int) -> bool:
    """Whether :func:`_update_rows` with m rows over k of the window's N columns costs fewer
    flops than :func:`_update`."""
    rows = 2 * m * k * N + 2 * m * m * k + m**3 / 3 + m * m * N + m * N * N
    return rows < 8 / 3 * k**3 + 2 * k * k * N + 2 * (N - k) * k * (k + N)


def _update(win: _Window, Lam, eta, s, t: int) -> None:
    """The EKF update with whitened rows H, r given by ``Λ = Hᵀ H``, ``η = Hᵀ r``, nonzero
    only in the columns s (k,) of Σ (``Λ_ss`` (k, k), ``η_s`` (k,)):
    ``Σ⁺ = Σ - Σ Hᵀ (H Σ Hᵀ + I)⁻¹ H Σ = (I + Σ Λ)⁻¹ Σ`` (push-through:
    ``Hᵀ (H Σ Hᵀ + I)⁻¹ = (I + Λ Σ)⁻¹ Hᵀ``) and ``δ = Σ⁺ η``. ``I + Σ Λ`` has nonzero
    columns beyond the identity only in s, so it is block triangular: the rows s of Σ⁺ solve
    ``(I + Σ_ss Λ_ss) Σ⁺_s: = Σ_s:`` (one k x k factorization however many rows the step
    has, no difference of near-equal matrices), and the other rows r are
    ``Σ⁺_r: = Σ_r: - Σ_rs Λ_ss Σ⁺_s:`` (about ``8/3 k³ + 2 k² N + 2 (N - k) k (k + N)``
    flops: ``14/3 N³`` when every column is seen). ``I + Σ_ss Λ_ss`` has eigenvalues >= 1."""
    S = win.Sigma
    N, k = len(S), len(s)
    cs = _index(s)
    if isinstance(cs, slice):
        rest = [slice(0, cs.start), slice(cs.stop, N)]
    else:
        rest = [np.setdiff1d(np.arange(N), s, assume_unique=True)]
    with warnings.catch_warnings():  # an exact zero pivot is reported below, not warned of
        warnings.simplefilter("ignore", LinAlgWarning)
        lu, piv = lu_factor(np.eye(k) + S[cs][:, cs] @ Lam, check_finite=False)
    if not (np.abs(np.diagonal(lu)) > 0).all():  # NaN, or an exact zero pivot
        raise FilterHealthError(f"step {t}: the window update's I + Σ Λ ({k}x{k} of {N}x{N}) "
                                "is singular")
    top = lu_solve((lu, piv), S[cs], check_finite=False)  # Σ⁺_s: (k, N)
    P = np.empty_like(S)
    P[cs] = top
    for r in rest:
        P[r] = S[r] - (S[r][:, cs] @ Lam) @ top
    P = 0.5 * (P + P.T)
    delta = P[:, cs] @ eta
    if not (np.isfinite(delta).all() and np.isfinite(P).all()):
        raise FilterHealthError(f"step {t}: the state correction is not finite")
    win.Sigma = P
    win.retract(delta)


def run_msckf(ds, config: SlamConfig | None = None, window: int = DEFAULT_WINDOW,
              progress=None, T0=None) -> SlamResult:
    """Run the invariant MSCKF over a whole Dataset (noise levels, prior and gate from
    ``config``: the gate's χ²₄ probability is applied to each track's 3n - 3 projected
    rows). The map holds each track's last multi-view triangulation, its covariance the
    inverse of the pixels' information (clones held fixed)."""
    config = config or SlamConfig()
    if not (isinstance(window, int | np.integer) and window >= 2):
        raise InputError(f"run_msckf: window must be a whole number of clones >= 2, got "
                         f"{window!r}")
    with threadpool_limits(limits=config.blas_threads or None, user_api="blas"):
        return _run(ds, config, int(window), progress, T0)


def _triangulate_robustly(step: _Step, steps, z, mask):
    """Triangulate g tracks (steps (g, n), pixels z (g, n, 4), ``mask`` (g, n)) at the
    window's clones; while the sighting farthest from a track's point is a gross error there
    (its :func:`sighting_d2` beyond the model's ``gross``), drop it and triangulate the track
    again (at most ``GROSS_ROUNDS`` times):
    ``(f (g, 3), ok (g,), mask (g, n))``, ok False where fewer than 2 sightings remain."""
    win, m = step.win, step.model
    slot = np.searchsorted(win.steps, steps)
    poses, C, P = win.clones[slot], step.C[slot], step.P[slot]
    kw = dict(min_depth=m.config.limits.min_depth, weigh=m.weigh, sigma_px=m.config.sigma_px,
              imu_T_cam=m.imu_T_cam)
    f, ok, zp = _triangulate(m.K_s, m.cam_T_imu, m.K, m.b, poses, z, mask, C=C, P=P, **kw)
    todo = np.flatnonzero(ok)
    for _ in range(GROSS_ROUNDS):  # the sighting farthest from its point, if a gross error
        e = stereo_rows((z[todo] - zp[todo]).reshape(-1, 4)) ** 2 / m.Vd  # its NIS is at most
        plain = np.where(mask[todo], e.sum(axis=1).reshape(mask[todo].shape), -np.inf)  # this
        worst = np.argmax(plain, axis=1)
        cand = plain[np.arange(len(todo)), worst] > m.gross
        todo, worst = todo[cand], worst[cand]
        if not len(todo):
            break
        k = 6 + 6 * slot[todo, worst][:, None, None] + np.arange(6)
        cov = win.Sigma[np.swapaxes(k, -1, -2), k]  # (., 6, 6): the sighting's clone
        d2 = sighting_d2(m.K_s, m.cam_T_imu, None, z[todo, worst][:, None], f[todo], m.V,
                         cov[:, None], C=C[todo, worst][:, None])[:, 0]
        todo, worst = todo[d2 > m.gross], worst[d2 > m.gross]
        if not len(todo):
            break
        mask = mask.copy()
        mask[todo, worst] = False
        f[todo], ok[todo], zp[todo] = _triangulate(m.K_s, m.cam_T_imu, m.K, m.b, poses[todo],
                                                   z[todo], mask[todo], C=C[todo], P=P[todo],
                                                   **kw)
        ok &= mask.sum(axis=1) >= 2
        todo = todo[ok[todo]]
    return f, ok, mask


class _TrackGroup:
    """The tracks a step uses, padded to the longest: ids (g,), steps (g, n) (a padded
    sighting names its track's last clone), z (g, n, 4), mask (g, n) the sightings that
    exist, rows (g, n) their observation rows (-1 padded), lengths (g,)."""

    def __init__(self, group):
        self.lengths = np.array([len(obs) for _, obs in group])
        n = int(self.lengths.max())
        self.ids = np.array([i for i, _ in group])
        self.mask = np.arange(n) < self.lengths[:, None]
        self.steps = np.array([[o[0] for o in obs] + [obs[-1][0]] * (n - len(obs))
                               for _, obs in group])
        self.rows = np.array([[o[2] for o in obs] + [-1] * (n - len(obs)) for _, obs in group])
        self.z = np.zeros((len(group), n, 4))
        for k, (_, obs) in enumerate(group):
            self.z[k, :len(obs)] = [o[1] for o in obs]

    def buckets(self):
        """The tracks of 2-4, 5-16 and 17-64 sightings, as index arrays."""
        bucket = np.array([(int(k).bit_length() + 1) // 2 for k in self.lengths - 1])
        return [np.flatnonzero(bucket == b) for b in np.unique(bucket)]


class _Book:
    """What the tracks gave: the counts, every observation's status, the map, the NIS per
    dof of the tracks used and its expectation behind the gate, and the step's whitened
    rows (``parts``, m rows in all)."""

    def __init__(self, ds):
        self.counts = dict(observations=0, accepted=0, rejected_gate=0, rejected_geometry=0,
                           initialized=0, marginalized=0, reinitialized=0, tracks_used=0)
        self.status = np.zeros(len(ds.obs_step), dtype=np.int8)  # landmark_health.STATUS
        self.landmarks = np.full((ds.n_landmarks, 3), np.nan)
        self.lm_covs = np.zeros((ds.n_landmarks, 3, 3))
        self.nis, self.expected = [], []
        self.parts, self.m = [], 0

    def use(self, step: _Step, tg: _TrackGroup, sel, mask, f, tri, retry: bool):
        """Test the tracks ``sel`` of ``tg`` at a step (their sightings ``mask`` (s, n),
        points f (s, 3), ``tri`` (s,) triangulated); keep the rows of those that pass, book
        every sighting (a ``retry`` piece's were booked gated with its whole track). Returns
        the failed ones as ``[(index into tg, mask (n,)), ...]``."""
        c = self.counts
        nb = int(np.flatnonzero(mask.any(axis=0)).max()) + 1
        rows, ok, nis, info = _tracks_information(step, tg.steps[sel, :nb], tg.z[sel, :nb],
                                                  mask[:, :nb], f, tri.copy())
        gate_p = step.model.gate_p
        ln = mask.sum(axis=1)
        if retry:
            c["rejected_gate"] -= int(ln[ok].sum())
        else:
            c["rejected_geometry"] += int(ln[~tri].sum())
            c["rejected_gate"] += int(ln[~ok & tri].sum())
            self.status[tg.rows[sel][mask & (tri & ~ok)[:, None]]] = GATED
        c["accepted"] += int(ln[ok].sum())
        c["tracks_used"] += int(ok.sum())
        self.status[tg.rows[sel][mask & ok[:, None]]] = UPDATE
        if ok.any():
            self.parts.append(rows)
            self.m += 3 * int(ln[ok].sum())
            self.nis.extend(nis[ok].tolist())  # per degree of freedom
            self.expected.extend(gated_nis_per_dof(gate_p, 3 * int(k) - 3) for k in ln[ok])
            used = tg.ids[sel][ok]  # both halves of a track: the map keeps the second's point
            c["reinitialized"] += int(np.isfinite(self.landmarks[np.unique(used), 0]).sum())
            self.landmarks[used] = f[ok]
            self.lm_covs[used] = inv_sym3(info[ok])
        bad = tri & ~ok
        return list(zip(sel[bad], mask[bad], strict=True))


def _halves(failed):
    """``(sel (h,), mask (h, n))``: the first and the second half of the sightings of each
    failed track ``(index, mask (n,))`` that has at least ``SPLIT_MIN`` (4: each half at
    least 2)."""
    sel, masks = [], []
    for k, mk in failed:
        idx = np.flatnonzero(mk)
        if len(idx) < SPLIT_MIN:
            continue
        for half in (idx[:len(idx) // 2], idx[len(idx) // 2:]):
            m_h = np.zeros_like(mk)
            m_h[half] = True
            sel.append(k)
            masks.append(m_h)
    if not sel:
        return np.zeros(0, dtype=int), np.zeros((0, 0), dtype=bool)
    return np.array(sel), np.array(masks)


def _run(ds, config, window, progress, T0) -> SlamResult:
    twists, tau = check_motion(ds.twists, ds.tau)
    Ws = step_noises(ds, config, tau)
    model = _Model(ds, config)
    if T0 is None:
        T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
    win = _Window(T0, config.prior_std)
    T = ds.n_steps
    poses, covs = np.empty((T, 4, 4)), np.empty((T, 6, 6))
    tracks: dict[int, list] = {}
    book = _Book(ds)
    counts = book.counts
    sizes, update_time = np.empty(T, dtype=np.intp), np.zeros(T)
    steps = range(T) if progress is None else progress(range(T))
    start = time.perf_counter()
    prev = np.zeros(0, dtype=int)
    for t in steps:
        if t > 0:
            win.propagate(twists[t - 1], tau[t - 1], Ws[t - 1])
        win.clone(t)
        ids, z = ds.observations_at(t)
        counts["observations"] += len(ids)
        for j, (i, zz) in enumerate(zip(ids.tolist(), z, strict=True)):
            tracks.setdefault(i, []).append((t, zz, ds.step_starts[t] + j))
        oldest = win.steps[0] if len(win.steps) > window else None
        t0 = time.perf_counter()
        book.parts, book.m = [], 0  # the whitened rows of the step's tracks, and their number
        group = _tracks_to_use(tracks, prev, ids, oldest, last=t == T - 1, counts=counts)
        if group:
            tg, step = _TrackGroup(group), _Step(win, model, t)
            f_g, ok_g, mask = _triangulate_robustly(step, tg.steps, tg.z, tg.mask)
            bad = tg.mask & ~mask  # gross errors, dropped
            counts["rejected_gate"] += int(bad.sum())
            book.status[tg.rows[bad]] = GATED
            failed = []
            for sel in tg.buckets():  # 2-4, 5-16, 17-64 sightings, each padded to its longest
                failed += book.use(step, tg, sel, mask[sel], f_g[sel], ok_g[sel], retry=False)
            for _ in range(SPLIT_ROUNDS):  # a track that fails, tested again in halves
                sel, m_h = _halves(failed)
                if not len(sel):
                    break
                f_h, ok_h, m_h = _triangulate_robustly(step, tg.steps[sel], tg.z[sel], m_h)
                failed = book.use(step, tg, sel, m_h, f_h, ok_h, retry=True)
        if book.parts:
            s = _support(book.parts)
            if _rows_form_is_cheaper(book.m, len(s), win.Sigma.shape[0]):
                _update_rows(win, *_stacked_rows(book.parts, s), s, t)
            else:
                _update(win, *_information(book.parts, s), s, t)
            update_time[t] = time.perf_counter() - t0
        if oldest is not None:
            win.drop_oldest()
            counts["marginalized"] += 1
        d = np.diagonal(win.Sigma)
        if not (np.isfinite(win.mu).all() and np.isfinite(d).all()) or (d < 0).any():
            raise FilterHealthError(f"step {t}: the window's state or covariance is not "
                                    "finite and non-negative")
        poses[t], covs[t] = win.mu, win.pose_covariance()
        sizes[t] = win.Sigma.shape[0]
        prev = ids
    landmarks = book.landmarks
    counts["initialized"] = int(np.isfinite(landmarks[:, 0]).sum())
    runtime = time.perf_counter() - start
    counts.update(runtime_s=runtime, update_s=float(update_time.sum()), steps=T,
                  max_state=int(sizes.max()),
                  nis_per_dof=float(np.mean(book.nis)) if book.nis else float("nan"),
                  nis_per_dof_expected=float(np.mean(book.expected)) if book.expected
                  else float("nan"))
    return SlamResult(poses=poses, pose_covs=covs, landmarks=landmarks,
                      landmark_covs=book.lm_covs, initialized=np.isfinite(landmarks[:, 0]),
                      nis=np.zeros(0), reprojection=np.zeros(0), state_size=sizes,
                      stats=counts, update_time=update_time, obs_status=book.status)


def _tracks_to_use(tracks: dict, prev, ids, oldest, last: bool, counts) -> list:
    """Pop from ``tracks`` ({landmark: [(step, z (4,), row), ...]}) the tracks a step uses:
    those that ended (seen at the step before, ``prev``, not now, ``ids``), those that began
    on the clone about to leave the window (``oldest``), or all when the drive ends
    (``last``). Returns ``[(landmark, sightings), ...]`` of those with 2 or more sightings;
    a single sighting is booked as rejected for its geometry."""
    ended = set(prev.tolist()).difference(ids.tolist())
    use = sorted(ended)
    if last:
        use = list(tracks)
    elif oldest is not None:
        use += [i for i, obs in tracks.items() if obs[0][0] == oldest and i not in ended]
    group = []
    for i in use:
        obs = tracks.pop(i, [])
        if len(obs) < 2:
            counts["rejected_geometry"] += len(obs)
        else:
            group.append((i, obs))
    return group
