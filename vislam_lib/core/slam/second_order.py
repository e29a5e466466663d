"""The second-order term of the stereo observation: the noise a linearized update leaves out.

An EKF linearizes ``z = h(m) + n`` at the landmark's estimate. When the landmark is uncertain
along a direction in which h curves (the depth of a far point: ``uL - uR = f b / q₃``), the
predicted pixels scatter more than ``H Σ Hᵀ`` says. For a Gaussian m ~ N(m̂, Σ_m) the
second-order expansion ``h(m̂ + e) ≈ h(m̂) + H e + ½ eᵀ ∇²hₐ e`` adds the covariance

    ΔVₐᵦ = ½ tr(∇²hₐ Σ_m ∇²hᵦ Σ_m)        (a, b pixel components),

and shifts the mean by ``½ tr(∇²hₐ Σ_m)`` (the truncated second-order filter, Gelb 1974,
§6.1; Bar-Shalom et al. 2001, §10.3). Both come from the state's own covariance: no constant
is tuned. With ``SlamConfig(second_order=True)`` the filter adds ΔV to V and the shift to
the predicted pixels, in the gate and in the update of each observation (the pose's own
uncertainty is left out: it is small against a new landmark's depth).

The Hessians of ``z = K_s π(q)``, ``q = oTi μ⁻¹ m̲`` w.r.t. the world point m are
``Aᵀ (Σᵢ K_s[a, i] ∇²πᵢ(q)) A`` with ``A = oTi[:3, :3] Rᵀ`` (q is affine in m) and, for
``π = (x/z, y/z, 1, 1/z)``:
``∇²(x/z)``: xz and zx entries ``-1/z²``, zz ``2x/z³``; ``∇²(y/z)`` likewise in y;
``∇²(1/z)``: zz ``2/z³``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["projection_hessians", "second_order_noise", "second_order_shift", "observation_terms"]


def projection_hessians(K_s, cam_T_imu, world_T_imu, q) -> np.ndarray:
    """(k, 4, 3, 3) Hessians ``∇²zₐ`` of the stereo pixels w.r.t. the world landmark, at the
    optical-frame points q (k, 4) (as :func:`~vislam_lib.core.camera.observe` returns)."""
    q = np.asarray(q, dtype=float)
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    Hq = np.zeros((len(q), 4, 3, 3))  # ∇²πᵢ w.r.t. (x, y, z)
    Hq[:, 0, 0, 2] = Hq[:, 0, 2, 0] = -1.0 / z**2
    Hq[:, 0, 2, 2] = 2.0 * x / z**3
    Hq[:, 1, 1, 2] = Hq[:, 1, 2, 1] = -1.0 / z**2
    Hq[:, 1, 2, 2] = 2.0 * y / z**3
    Hq[:, 3, 2, 2] = 2.0 / z**3
    Hz = np.einsum("ai,kijl->kajl", np.asarray(K_s, dtype=float), Hq)
    A = np.asarray(cam_T_imu, dtype=float)[:3, :3] @ np.asarray(world_T_imu)[:3, :3].T
    return A.T @ Hz @ A


def second_order_noise(hessians, Sigma_m) -> np.ndarray:
    """(k, 4, 4) ``ΔVₐᵦ = ½ tr(∇²zₐ Σ_m ∇²zᵦ Σ_m)`` from the Hessians (k, 4, 3, 3) and the
    landmarks' world covariances Σ_m (k, 3, 3). Symmetric positive semi-definite."""
    M = np.asarray(hessians) @ np.asarray(Sigma_m)[:, None]  # ∇²zₐ Σ_m, (k, 4, 3, 3)
    return 0.5 * np.einsum("kaij,kbji->kab", M, M)



def second_order_shift(hessians, Sigma_m) -> np.ndarray:
    """(k, 4) ``½ tr(∇²zₐ Σ_m)``: how far the mean of the pixels lies from ``h(m̂)``."""
    return 0.5 * np.einsum("kaij,kji->ka", np.asarray(hessians), np.asarray(Sigma_m))


def observation_terms(st, model, slots, q, front, K_s, cam_T_imu, V):
    """The second-order filter's terms for the observations of the landmarks in ``slots``
    (k,): ``(Vᵢ (k, 4, 4), shift (k, 4))``, V plus ΔV and the mean shift of the pixels, for
    those in front of the camera (``front`` (k,) bool, optical points q (k, 4)); from their
    world covariances (``model.landmark_covariance``). The residual is then
    ``z - h(m̂) - shift``."""
    Vi = np.repeat(np.asarray(V, dtype=float)[None], len(slots), axis=0)
    shift = np.zeros((len(slots), 4))
    if np.any(front):
        Hz = projection_hessians(K_s, cam_T_imu, st.mu, q[front])
        Sm = model.landmark_covariance(st, slots[front])
        Vi[front] += second_order_noise(Hz, Sm)
        shift[front] = second_order_shift(Hz, Sm)
    return Vi, shift
