"""The second-order term of the stereo observation: the noise a linearized update leaves out.

An EKF linearizes ``z = K_s π(q)`` at its estimate, where ``q = oTi μ⁻¹ m̲`` is the point in
the optical frame. When q is uncertain along a direction in which π curves (the depth of a
far point: ``uL - uR = f b / q₃``), the predicted pixels scatter more than ``H Σ Hᵀ`` says.
For a Gaussian q ~ N(q̂, Σ_q) the second-order expansion
``zₐ(q̂ + e) ≈ zₐ(q̂) + Jₐ e + ½ eᵀ ∇²zₐ e`` adds the covariance

    ΔVₐᵦ = ½ tr(∇²zₐ Σ_q ∇²zᵦ Σ_q)        (a, b pixel components),

and shifts the mean by ``½ tr(∇²zₐ Σ_q)`` (the truncated second-order filter, Gelb 1974,
§6.1; Bar-Shalom et al. 2001, §10.3). Σ_q is the joint uncertainty of the pose and the
landmark seen through the point's Jacobians, ``Σ_q = Q Σ_(pose, m) Qᵀ``: a landmark that is
uncertain only together with the pose (correlated, as after its first sighting) is not
uncertain relative to the camera, and adds nothing. Both terms come from the state's own
covariance: no constant is tuned. With ``SlamConfig(second_order=True)`` the filter adds ΔV
to V and the shift to the predicted pixels, in the gate and in the update of each observation.

For ``π = (x/z, y/z, 1, 1/z)``, the Hessians w.r.t. (x, y, z):
``∇²(x/z)``: xz and zx entries ``-1/z²``, zz ``2x/z³``; ``∇²(y/z)`` likewise in y;
``∇²(1/z)``: zz ``2/z³``; and ``∇²zₐ = Σᵢ K_s[a, i] ∇²πᵢ``. W.r.t. the world point m they
are ``Aᵀ ∇²zₐ A`` with ``A = oTi[:3, :3] Rᵀ`` (q is affine in m).
"""

from __future__ import annotations

import numpy as np

from ..camera import Observation
from ..lie import odot

__all__ = ["pi_hessians", "projection_hessians", "point_jacobians", "second_order_noise",
           "second_order_shift", "observation_terms"]


def pi_hessians(K_s, q) -> np.ndarray:
    """(k, 4, 3, 3) Hessians ``∇²zₐ`` of the stereo pixels ``z = K_s π(q)`` w.r.t. the
    optical-frame point (x, y, z), at q (k, 4)."""
    q = np.asarray(q, dtype=float)
    x, y, z = q[:, 0], q[:, 1], q[:, 2]
    Hq = np.zeros((len(q), 4, 3, 3))  # ∇²πᵢ w.r.t. (x, y, z)
    Hq[:, 0, 0, 2] = Hq[:, 0, 2, 0] = -1.0 / z**2
    Hq[:, 0, 2, 2] = 2.0 * x / z**3
    Hq[:, 1, 1, 2] = Hq[:, 1, 2, 1] = -1.0 / z**2
    Hq[:, 1, 2, 2] = 2.0 * y / z**3
    Hq[:, 3, 2, 2] = 2.0 / z**3
    return np.einsum("ai,kijl->kajl", np.asarray(K_s, dtype=float), Hq)


def projection_hessians(K_s, cam_T_imu, world_T_imu, q) -> np.ndarray:
    """(k, 4, 3, 3) Hessians ``∇²zₐ`` of the stereo pixels w.r.t. the world landmark, at the
    optical-frame points q (k, 4) (as :func:`~vislam_lib.core.camera.observe` returns)."""
    A = np.asarray(cam_T_imu, dtype=float)[:3, :3] @ np.asarray(world_T_imu)[:3, :3].T
    return A.T @ pi_hessians(K_s, q) @ A


def point_jacobians(cam_T_imu, world_T_imu, q):
    """``(Q_pose (k, 3, 6), Q_map (k, 3, 3))``: the optical point q (k, 4) w.r.t. a right
    perturbation of ``world_T_imu`` and w.r.t. the world landmark (the rows of
    :func:`~vislam_lib.core.camera.observe`'s Jacobians before ``K_s dπ/dq``)."""
    oTi = np.asarray(cam_T_imu, dtype=float)
    s_h = np.linalg.solve(oTi, np.asarray(q, dtype=float).T).T  # μ⁻¹ m̲, IMU frame
    Q_pose = -(oTi @ odot(s_h))[:, :3]
    Q_map = np.broadcast_to(oTi[:3, :3] @ np.asarray(world_T_imu)[:3, :3].T, (len(q), 3, 3))
    return Q_pose, np.array(Q_map)


def second_order_noise(hessians, Sigma) -> np.ndarray:
    """(k, 4, 4) ``ΔVₐᵦ = ½ tr(∇²zₐ Σ ∇²zᵦ Σ)`` from the Hessians (k, 4, 3, 3) and the
    covariances Σ (k, 3, 3) of the variable they are taken in. Symmetric positive
    semi-definite."""
    M = np.asarray(hessians) @ np.asarray(Sigma)[:, None]  # ∇²zₐ Σ, (k, 4, 3, 3)
    return 0.5 * np.einsum("kaij,kbji->kab", M, M)


def second_order_shift(hessians, Sigma) -> np.ndarray:
    """(k, 4) ``½ tr(∇²zₐ Σ)``: how far the mean of the pixels lies from ``z(q̂)``."""
    return 0.5 * np.einsum("kaij,kji->ka", np.asarray(hessians), np.asarray(Sigma))


def observation_terms(st, model, slots, q, front, K_s, cam_T_imu, V):
    """The second-order filter's terms for the observations of the landmarks in ``slots``
    (k,): ``(Vᵢ (k, 4, 4), shift (k, 4))``, V plus ΔV and the mean shift of the pixels, for
    those in front of the camera (``front`` (k,) bool, optical points q (k, 4)), from the
    joint covariance of the pose and each landmark in the model's own coordinates
    (``model.jacobians`` maps the point's Jacobians to them). The residual is then
    ``z - h(m̂) - shift``."""
    Vi = np.repeat(np.asarray(V, dtype=float)[None], len(slots), axis=0)
    shift = np.zeros((len(slots), 4))
    if not np.any(front):
        return Vi, shift
    qf, sl = q[front], slots[front]
    Qp, Qm = point_jacobians(cam_T_imu, st.mu, qf)
    pad = np.zeros((len(qf), 1, 1))  # one empty 4th row, so the model sees (k, 4, ·)
    obs = Observation(z=None, q=qf, H_pose=np.concatenate([Qp, pad.repeat(6, 2)], axis=1),
                      H_map=np.concatenate([Qm, pad.repeat(3, 2)], axis=1))
    Hp, Hm = (J[:, :3] for J in model.jacobians(st, obs))
    rows = st.landmark_rows(sl)
    S = st.Sigma
    Spm = np.moveaxis(S[:6][:, rows], 0, 1)  # (k, 6, 3)
    X = Hp @ Spm @ np.swapaxes(Hm, 1, 2)
    Sq = (Hp @ S[:6, :6] @ np.swapaxes(Hp, 1, 2) + X + np.swapaxes(X, 1, 2)
          + Hm @ S[rows[:, :, None], rows[:, None, :]] @ np.swapaxes(Hm, 1, 2))
    Hz = pi_hessians(K_s, qf)
    Vi[front] += second_order_noise(Hz, Sq)
    shift[front] = second_order_shift(Hz, Sq)
    return Vi, shift
