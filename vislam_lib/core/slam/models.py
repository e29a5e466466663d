"""The filter's error models: how an error of the state is defined, and so how the
prediction, the observation Jacobians, a new landmark, the retraction and the marginals
read. Each variant is one small class with the same methods:

- ``propagate(st, u, τ, W, Q_b)``: the prediction of mean and covariance;
- ``jacobians(st, obs)``: the observation Jacobians ``(H_pose, H_map)`` in its coordinates;
- ``new_landmark_jacobian(Jx)``: how a new landmark depends on the pose error;
- ``retract(st, δ)``: apply a correction δ (one entry per row of Σ);
- ``landmark_covariance(st, slots)``: the (d, 3, 3) marginals of landmarks in world coordinates;
- ``pose_covariance(st)``: the pose block in the series' convention (right perturbation).

``StandardEKF``: ``μ exp(δ^)`` and ``m + δm`` (the report's filter, corrected).
``GyroBiasEKF``: the same with a gyro bias b in the state, ``ω = ω_meas - b``.
``InvariantEKF``: the right-invariant EKF, ``X = exp(ξ^) X̂`` on SE_{1+K}(3).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..lie import adjoint, exp_se3, exp_so3, hat, inv_se3, left_jacobian_so3
from ..predict import error_transition, gyro_bias_jacobian
from .state import JointState

__all__ = ["StandardEKF", "GyroBiasEKF", "InvariantEKF", "error_model"]


class StandardEKF:
    """The standard EKF on SE(3): pose error on the right, ``μ exp(δ^)``; landmarks
    additive. Prediction touches only the pose rows and columns:
    ``Σ_pp ← F Σ_pp Fᵀ + W``, ``Σ_p· ← F Σ_p·`` with ``F = Ad(exp(-τ u^))``."""

    name = "standard"
    bias_std: float | None = None

    def corrected_twist(self, st: JointState, u) -> np.ndarray:
        """The twist the prediction uses: the measured one."""
        return u

    def transition_rows(self, st: JointState, u, tau) -> np.ndarray:
        """(6, k): rows of the error-state transition that change (k = 6 here)."""
        return error_transition(u, tau)

    def propagate(self, st: JointState, u, tau, W, Qb=None) -> None:
        """``μ ← μ exp(τ u^)``; ``Σ[:6] ← A Σ[:k]``, ``Σ[:, :6] ← Σ[:, :k] Aᵀ``, ``+ W``."""
        u = self.corrected_twist(st, u)
        A = self.transition_rows(st, u, tau)
        k = A.shape[1]
        S = st.Sigma
        S[:6, :] = A @ S[:k, :]
        S[:, :6] = S[:, :k] @ A.T
        S[:6, :6] += W
        self.add_block_noise(st, Qb)
        st.mu = st.mu @ exp_se3(tau * u)

    def add_block_noise(self, st: JointState, Qb) -> None:
        """Process noise of blocks other than the pose (none here)."""

    def jacobians(self, st: JointState, obs):
        """(H_pose (k, 4, 6), H_map (k, 4, 3)): the camera model's, unchanged."""
        return obs.H_pose, obs.H_map

    def new_landmark_jacobian(self, Jx) -> np.ndarray:
        """(c, 3, 6): a triangulated landmark's Jacobian w.r.t. the pose error, unchanged."""
        return Jx

    def retract(self, st: JointState, delta) -> None:
        """``μ ← μ exp(δ_p^)``, ``m ← m + δ_m`` (the report's erratum 4)."""
        st.mu = st.mu @ exp_se3(delta[:6])
        st.lm = st.lm + delta[st.landmark_start:].reshape(-1, 3)

    def landmark_covariance(self, st: JointState, slots) -> np.ndarray:
        """(d, 3, 3) marginal covariances of the landmarks in ``slots``."""
        rows = st.landmark_rows(slots)
        return st.Sigma[rows[:, :, None], rows[:, None, :]]

    def pose_covariance(self, st: JointState) -> np.ndarray:
        """(6, 6) covariance of δ in ``μ exp(δ^)``."""
        return st.Sigma[:6, :6].copy()


class GyroBiasEKF(StandardEKF):
    """The standard EKF with a gyro-bias block b (rows 6:9): ``ω = ω_meas - b``, so the
    pose error also picks up ``G δb`` with ``G = -τ J_r(τ u)[:, ω]``
    (:func:`~vislam_lib.core.predict.gyro_bias_jacobian`); b follows a random walk
    (``Q_b`` per step)."""

    name = "gyro-bias"

    def __init__(self, bias_std: float):
        self.bias_std = bias_std

    def corrected_twist(self, st: JointState, u) -> np.ndarray:
        return u - np.r_[0.0, 0.0, 0.0, st.bias]

    def transition_rows(self, st: JointState, u, tau) -> np.ndarray:
        """(6, 9): ``[F, G]``, rows 0:6 of the transition of ``[ξ; δb]``."""
        return np.hstack([error_transition(u, tau), gyro_bias_jacobian(u, tau)])

    def add_block_noise(self, st: JointState, Qb) -> None:
        st.Sigma[6:9, 6:9] += Qb * np.eye(3)

    def retract(self, st: JointState, delta) -> None:
        st.bias = st.bias + delta[6:9]
        super().retract(st, delta)


class InvariantEKF:
    """The right-invariant EKF (Barrau & Bonnabel): the error ``X = exp(ξ^) X̂`` of pose
    and landmarks together on SE_{1+K}(3). Its propagation Jacobian is the identity and
    the body-frame noise enters through ``G = [Ad(μ⁺); m̂_j^ R⁺ [0 I]]``:
    ``Σ ← Σ + G W Gᵀ``. Its observation Jacobian does not depend on the estimated rotation."""

    name = "invariant"
    bias_std: float | None = None

    def propagate(self, st: JointState, u, tau, W, Qb=None) -> None:
        st.mu = st.mu @ exp_se3(tau * u)
        G = np.zeros((st.n, 6))
        G[:6] = adjoint(st.mu)
        G[st.landmark_start:, 3:] = (hat(st.lm) @ st.mu[:3, :3]).reshape(-1, 3)
        st.Sigma += (G @ W) @ G.T

    def jacobians(self, st: JointState, obs):
        """``y = Rᵀ(m - p) ≈ ŷ + R̂ᵀ(ζ - ρ)``: ``H_pose = [-H_map, 0]``, ``H_map`` unchanged."""
        Hp = np.zeros_like(obs.H_pose)
        Hp[:, :, :3] = -obs.H_map
        return Hp, obs.H_map

    def new_landmark_jacobian(self, Jx) -> np.ndarray:
        """``ζ = m - m̂ - φ^ m̂ = ρ + R̂ δy``: ``J_x = [I 0]``."""
        J = np.zeros_like(Jx)
        J[:, :, :3] = np.eye(3)
        return J

    def retract(self, st: JointState, delta) -> None:
        """``X ← exp(δ^) X`` on SE_{1+k}(3): ``μ ← exp(δ_p^) μ``,
        ``m ← R(φ) m + J_l(φ) δ_m``."""
        phi = delta[3:6]
        dm = delta[st.landmark_start:].reshape(-1, 3)
        st.mu = exp_se3(delta[:6]) @ st.mu
        st.lm = st.lm @ exp_so3(phi).T + dm @ left_jacobian_so3(phi).T

    def landmark_covariance(self, st: JointState, slots) -> np.ndarray:
        """``δm = ζ - M φ`` with ``M = m̂^``: ``Σ_ζζ - M Σ_φζ - (M Σ_φζ)ᵀ + M Σ_φφ Mᵀ``
        (``Mᵀ = -M``)."""
        rows = st.landmark_rows(slots)
        Szz = st.Sigma[rows[:, :, None], rows[:, None, :]]
        Mh = hat(st.lm[slots])
        Sfz = np.moveaxis(st.Sigma[3:6][:, rows], 0, 1)  # (d, 3, 3): Σ_φζ
        return Szz - Mh @ Sfz - np.swapaxes(Mh @ Sfz, 1, 2) - Mh @ st.Sigma[3:6, 3:6] @ Mh

    def pose_covariance(self, st: JointState) -> np.ndarray:
        """``δ = Ad(μ⁻¹) ξ``: ``Ad(μ⁻¹) Σ_pp Ad(μ⁻¹)ᵀ``."""
        A = adjoint(inv_se3(st.mu))
        return A @ st.Sigma[:6, :6] @ A.T


def error_model(invariant: bool = False, gyro_bias: bool = False, bias_prior_std: float = 0.02):
    """The error model of a configuration (see ``SlamConfig``)."""
    if invariant and gyro_bias:
        raise InputError("SlamConfig: gyro_bias is implemented for the standard EKF only")
    if invariant:
        return InvariantEKF()
    return GyroBiasEKF(bias_prior_std) if gyro_bias else StandardEKF()
