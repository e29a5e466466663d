"""The second-order term of the stereo observation: the noise a linearized update leaves out.

An EKF linearizes ``z = h(m) + n`` at the landmark's estimate. When the landmark is uncertain
along a direction in which h curves (the depth of a far point: ``uL - uR = f b / q₃``), the
predicted pixels scatter more than ``H Σ Hᵀ`` says. For a Gaussian m ~ N(m̂, Σ_m) the
second-order expansion ``h(m̂ + e) ≈ h(m̂) + H e + ½ eᵀ ∇²hₐ e`` adds the covariance

    ΔVₐᵦ = ½ tr(∇²hₐ Σ_m ∇²hᵦ Σ_m)        (a, b pixel components),

and shifts the mean by ``½ tr(∇²hₐ Σ_m)`` (the second-order EKF, Gelb 1974, §6.1;
Bar-Shalom et al. 2001, §10.3). Both come from the state's own covariance: no constant is
tuned. The filter adds ΔV to V in the gate and in the update of each observation
(``SlamConfig(second_order=True)``); the mean shift is left out, as in the usual
second-order filter with a Gaussian assumption on the innovation covariance only.

The Hessians of ``z = K_s π(q)``, ``q = oTi μ⁻¹ m̲`` w.r.t. the world point m are
``Aᵀ (Σᵢ K_s[a, i] ∇²πᵢ(q)) A`` with ``A = oTi[:3, :3] Rᵀ`` (q is affine in m) and, for
``π = (x/z, y/z, 1, 1/z)``:
``∇²(x/z)``: xz and zx entries ``-1/z²``, zz ``2x/z³``; ``∇²(y/z)`` likewise in y;
``∇²(1/z)``: zz ``2/z³``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["projection_hessians", "second_order_noise", "observation_noise"]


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


def observation_noise(st, model, slots, q, front, K_s, cam_T_imu, V) -> np.ndarray:
    """(k, 4, 4) noise of each observation of the landmarks in ``slots`` (k,): V plus, for
    those in front of the camera (``front`` (k,) bool, optical points q (k, 4)), the
    second-order term of their world covariance (``model.landmark_covariance``)."""
    Vi = np.repeat(np.asarray(V, dtype=float)[None], len(slots), axis=0)
    if np.any(front):
        Hz = projection_hessians(K_s, cam_T_imu, st.mu, q[front])
        Vi[front] += second_order_noise(Hz, model.landmark_covariance(st, slots[front]))
    return Vi
