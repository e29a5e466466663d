"""EKF prediction of the IMU pose on SE(3) (the report's part II-A, corrected).

Nominal and perturbation kinematics over one step of length τ with body twist
``u = [v; ω]`` (CONTRIBUTING.md §1):

    μ⁺ = μ exp(τ u^),   Σ⁺ = F Σ Fᵀ + W,   F = exp(-τ u⋏)  (:func:`error_transition`).

In a joint pose-and-landmark state only the pose rows and columns change:
``Σ_pp ← F Σ_pp Fᵀ + W`` and ``Σ_pm ← F Σ_pm`` — O(N) work, never an N x N F.
"""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .lie import adjoint, exp_se3, exp_so3, right_jacobian_se3

__all__ = ["motion_noise", "error_transition", "predict_pose", "predict_joint", "dead_reckoning",
           "check_motion", "gyro_bias_jacobian", "gyro_bias_transition"]


def motion_noise(sigma_v: float, sigma_w: float, tau=1.0) -> np.ndarray:
    """Pose noise W over a step of length τ when each measured velocity component carries
    white noise of std ``sigma_v`` (m/s) and ``sigma_w`` (rad/s):
    ``μ exp(τ(u + n)^) ≈ μ exp(τ u^) exp((τ n)^)``, so ``W = τ² diag(σ_v² I, σ_ω² I)``.
    A scalar τ gives (6, 6); an array of τ (...,) gives (..., 6, 6)."""
    tau = np.asarray(tau, dtype=float)
    if sigma_v < 0 or sigma_w < 0 or not np.all(tau > 0):
        raise InputError(f"motion_noise: expected sigma_v, sigma_w >= 0 and tau > 0, "
                         f"got {sigma_v}, {sigma_w}, {tau}")
    base = np.diag(np.r_[np.full(3, sigma_v**2), np.full(3, sigma_w**2)])
    return base * (tau**2)[..., None, None]


def check_motion(twists, tau) -> tuple[np.ndarray, np.ndarray]:
    """Validate (T, 6) twists and (T-1,) or scalar step lengths; returns float arrays."""
    twists = np.asarray(twists, dtype=float)
    tau = np.asarray(tau, dtype=float)
    if twists.ndim != 2 or twists.shape[1] != 6:
        raise InputError(f"expected twists of shape (T, 6) as [v; ω], got {twists.shape}")
    bad = ~np.isfinite(twists).all(axis=1)
    if bad.any():
        raise InputError(f"velocities must be finite: step {int(np.argmax(bad))} holds "
                         f"{twists[np.argmax(bad)]}")
    if tau.ndim == 0:
        tau = np.full(len(twists) - 1, float(tau))
    if tau.shape != (len(twists) - 1,):
        raise InputError(f"expected {len(twists) - 1} step lengths, got shape {tau.shape}")
    nonpos = ~(tau > 0)
    if nonpos.any():
        k = int(np.argmax(nonpos))
        raise InputError(f"time steps must be positive: step {k} -> {k + 1} has τ = {tau[k]} s "
                         "(time stamps must increase strictly)")
    return twists, tau


def error_transition(u, tau) -> np.ndarray:
    """The error transition ``F = exp(-τ u⋏)`` (6, 6) of one step: ``δ⁺ = F δ`` when
    ``T = μ exp(δ^)`` moves by ``exp(τ u^)``. Vectorized: twists u (..., 6) and step
    lengths τ (scalar or (...,)) give (..., 6, 6). Every prediction of the library
    (pose, joint state, dead reckoning, bias model) takes its F from here."""
    u = np.asarray(u, dtype=float)
    tau = np.asarray(tau, dtype=float)
    ### BEGIN SOLUTION exercise="02.1"
    ### hint="F = exp(-τ u⋏) without a 6x6 matrix exponential (lesson 01 relates exp of
    ### the curly hat to a group operation), vectorized over leading axes"
    return adjoint(exp_se3(-tau[..., None] * u))
    ### END SOLUTION


def predict_pose(mu, Sigma, u, tau: float, W):
    """One prediction of a pose-only state: μ (4, 4), Σ (6, 6), u (6,), τ > 0, W (6, 6).
    Returns ``(μ exp(τ u^), F Σ Fᵀ + W)``, F from :func:`error_transition`."""
    if not tau > 0:
        raise InputError(f"predict_pose: expected τ > 0, got {tau}")
    u = np.asarray(u, dtype=float)
    if not np.isfinite(u).all():
        raise InputError(f"predict_pose: velocities must be finite, got {u}")
    F = error_transition(u, tau)
    return mu @ exp_se3(tau * u), F @ Sigma @ F.T + W


def predict_joint(mu, Sigma, u, tau: float, W, n: int | None = None):
    """Prediction of a joint state in place: μ (4, 4) is returned new; Σ (≥n, ≥n) has the
    pose in rows/columns 0:6 and landmarks after; only ``Σ[:n, :n]`` is live.
    ``Σ_pp ← F Σ_pp Fᵀ + W``, ``Σ_pm ← F Σ_pm``, ``Σ_mp ← Σ_pmᵀ``. Returns the new μ."""
    if not tau > 0:
        raise InputError(f"predict_joint: expected τ > 0, got {tau}")
    n = Sigma.shape[0] if n is None else n
    F = error_transition(u, tau)
    Spm = F @ Sigma[:6, 6:n]
    Sigma[:6, :6] = F @ Sigma[:6, :6] @ F.T + W
    Sigma[:6, 6:n] = Spm
    Sigma[6:n, :6] = Spm.T
    return mu @ exp_se3(tau * u)


def dead_reckoning(twists, tau, W=None, T0=None, Sigma0=None):
    """Integrate a whole drive: twists (T, 6), τ (T-1,) -> poses (T, 4, 4), covs (T, 6, 6).

    ``μ_{t+1} = μ_t exp(τ_t u_t^)``: the twist measured at step t drives t -> t+1.
    W is one (6, 6) noise for every step (the report's constant W), or a (T-1, 6, 6)
    array of per-step noises such as ``motion_noise(σ_v, σ_ω, τ)``; None gives Σ = Σ0."""
    twists, tau = check_motion(twists, tau)
    T = len(twists)
    steps = exp_se3(tau[:, None] * twists[:-1])  # (T-1, 4, 4), exact per-step motion
    poses = np.empty((T, 4, 4))
    poses[0] = np.eye(4) if T0 is None else T0
    for t in range(T - 1):
        poses[t + 1] = poses[t] @ steps[t]
    covs = np.zeros((T, 6, 6))
    if Sigma0 is not None:
        covs[0] = Sigma0
    Wt = np.broadcast_to(np.zeros((6, 6)) if W is None else np.asarray(W, float), (T - 1, 6, 6))
    F = error_transition(twists[:-1], tau)
    for t in range(T - 1):
        covs[t + 1] = F[t] @ covs[t] @ F[t].T + Wt[t]
    return poses, covs


def gyro_bias_jacobian(u, tau: float, omega_rotation=None) -> np.ndarray:
    """(6, 3) ``G``: how a gyro-bias error moves the pose error in one prediction.

    The corrected twist is ``u(b) = [v; Rᵀ(ω_meas - b)]`` (R = I unless ``omega_rotation``),
    the prediction ``T⁺ = T exp(τ u(b)^)``. With ``T = μ exp(ξ^)`` and ``b = b̂ + δb``,
    ``u(b) = û - [0; Rᵀ δb]`` and ``exp(τ(û + η)^) ≈ exp(τ û^) exp((τ J_r(τû) η)^)``, so

        ``ξ⁺ = F ξ + G δb``,  ``F = exp(-τ û⋏)`` (:func:`error_transition`),
        ``G = -τ J_r(τû) [0; Rᵀ]``  (first order in τ: ``G ≈ -τ [0; Rᵀ]``).

    u is the corrected twist û (6,), τ > 0.

    >>> np.round(gyro_bias_jacobian(np.zeros(6), 0.1), 3)[3:]
    array([[-0.1, -0. , -0. ],
           [-0. , -0.1, -0. ],
           [-0. , -0. , -0.1]])
    """
    u = np.asarray(u, float)
    if u.shape != (6,) or not tau > 0:
        raise InputError(f"gyro_bias_jacobian: expected u of shape (6,) and τ > 0, "
                         f"got shape {u.shape} and τ = {tau}")
    G = -tau * right_jacobian_se3(tau * u)[:, 3:]
    if omega_rotation is None:
        return G
    return G @ exp_so3(np.asarray(omega_rotation, float)).T


def gyro_bias_transition(u, tau: float, omega_rotation=None) -> np.ndarray:
    """(9, 9) transition of the error state ``[ξ; δb]`` for a constant (random-walk) bias:
    ``[[F, G], [0, I]]`` (see :func:`gyro_bias_jacobian`). A filter adds
    ``W`` to the pose block and ``Q_b τ`` to the bias block."""
    Phi = np.eye(9)
    Phi[:6, :6] = error_transition(u, tau)
    Phi[:6, 6:] = gyro_bias_jacobian(u, tau, omega_rotation)
    return Phi

