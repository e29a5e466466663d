"""The joint state: the pose, an optional gyro bias, and the active landmark slots,
with one compact covariance over all of them.

Rows of ``Σ`` (named blocks, in this order)::

    pose        0:6                 δ of μ = world_T_imu (the error model says how)
    gyro bias   6:9                 only with a bias block (rad/s)
    landmarks   start + 3s : +3     slot s, one per active landmark (world, m)

>>> st = JointState.initial(np.eye(4), prior_std=0.1, n_landmarks=10)
>>> st.n, st.pose_rows, st.bias_rows, st.landmark_start
(6, slice(0, 6, None), slice(6, 6, None), 6)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import FilterHealthError

__all__ = ["JointState", "check_health"]


@dataclass
class JointState:
    """Means and covariance of the joint filter.

    mu: (4, 4) pose mean; bias: (b,) gyro-bias mean (b = 0 or 3); Sigma: (N, N);
    lm: (k, 3) means of the k active landmarks, slot order; ids: (k,) landmark id of each
    slot; last_seen: (k,) step of each slot's last observation; slot_of: (M,) slot of
    each landmark id, -1 when not active."""

    mu: np.ndarray
    bias: np.ndarray
    Sigma: np.ndarray
    lm: np.ndarray
    ids: np.ndarray
    last_seen: np.ndarray
    slot_of: np.ndarray

    pose_rows = slice(0, 6)

    @classmethod
    def initial(cls, pose0, prior_std: float, n_landmarks: int,
                bias_std: float | None = None) -> JointState:
        """A state with no landmark yet: ``Σ = diag(prior_std² I₆ [, bias_std² I₃])``."""
        nb = 0 if bias_std is None else 3
        Sigma = np.diag(np.r_[np.full(6, prior_std**2), np.full(nb, (bias_std or 0.0) ** 2)])
        return cls(mu=np.array(pose0, dtype=float), bias=np.zeros(nb), Sigma=Sigma,
                   lm=np.zeros((0, 3)), ids=np.zeros(0, dtype=np.intp),
                   last_seen=np.zeros(0, dtype=np.intp),
                   slot_of=np.full(n_landmarks, -1, dtype=np.intp))

    @property
    def n(self) -> int:
        """Dimension N of the joint state."""
        return self.Sigma.shape[0]

    @property
    def bias_rows(self) -> slice:
        """Rows of the gyro-bias block (empty without one)."""
        return slice(6, 6 + len(self.bias))

    @property
    def landmark_start(self) -> int:
        """Row of the first landmark slot."""
        return 6 + len(self.bias)

    def landmark_rows(self, slots) -> np.ndarray:
        """(k, 3) rows of Σ of landmark slots (k,)."""
        return self.landmark_start + 3 * np.asarray(slots)[:, None] + np.arange(3)


def check_health(st: JointState, t: int, full: bool = False) -> None:
    """Every step: finite pose and a finite, non-negative diagonal of Σ. With ``full``:
    Σ symmetric and positive semi-definite. Raises :class:`FilterHealthError`."""
    d = np.diagonal(st.Sigma)
    if not (np.isfinite(st.mu).all() and np.isfinite(d).all() and np.isfinite(st.lm).all()):
        raise FilterHealthError(f"step {t}: the state holds non-finite values")
    if (d < 0).any():
        i = int(np.argmin(d))
        raise FilterHealthError(f"step {t}: Σ has a negative variance {d[i]:.3g} at index {i}")
    if full:
        asym = np.abs(st.Sigma - st.Sigma.T).max()
        if asym > 1e-9 * max(d.max(), 1e-300):
            raise FilterHealthError(f"step {t}: Σ is not symmetric (max |Σ - Σᵀ| = {asym:.3g})")
        w = np.linalg.eigvalsh(st.Sigma)
        if w[0] < -1e-9 * w[-1]:
            raise FilterHealthError(f"step {t}: Σ is not positive semi-definite "
                                    f"(smallest eigenvalue {w[0]:.3g}, largest {w[-1]:.3g})")
