"""What a run of the joint filter is told (``SlamConfig``) and what it returns (``SlamResult``)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import TriangulationLimits
from ..errors import InputError
from ..metrics import GATE_CHI2_4
from ..predict import motion_noise

__all__ = ["SlamConfig", "SlamResult", "default_noise", "step_noises"]


@dataclass(frozen=True)
class SlamConfig:
    """Parameters of the joint filter, stated once (the report's erratum 7).

    sigma_px: pixel noise std, ``V = sigma_px² I₄``.
    sigma_v, sigma_w: velocity noise std per step (m/s, rad/s); ``W = τ² diag(σ_v², σ_ω²)``.
        None takes the dataset's simulator values (``ds.meta``) or the defaults of
        ``default_noise``.
    W: a constant (6, 6) pose noise per step instead (the report's form); overrides sigmas.
    prior_std: std of the initial pose (position m, rotation rad), ``Σ0 = prior_std² I``.
    gate: χ² gate of one stereo residual (None: accept all).
    max_age: steps without an observation after which a landmark is marginalized;
        None keeps every landmark (the teaching form, cost grows with the map).
    limits: which stereo observations may initialize a landmark.
    health_every: every this many steps, also check the whole Σ: symmetric and positive
        semi-definite (smallest eigenvalue >= -1e-9 of the largest); costs O(N³), so off
        by default. The cheap checks (finite state, non-negative variances) run every step.
    gyro_bias: estimate a constant-plus-random-walk gyro bias b (rad/s) in the state
        (its own block after the pose), ``ω = ω_meas - b`` (lesson 06: what the real 03
        needs). Its prior std is ``bias_prior_std`` (rad/s) and its random walk
        ``bias_walk`` (rad/s/√s).
    invariant: use the right-invariant EKF (Barrau & Bonnabel) instead of the standard
        one: the error ``X = exp(ξ^) X̂`` lives on SE_{1+K}(3) (pose and landmarks in
        one group), its propagation Jacobian is the identity and its observation
        Jacobian does not depend on the estimated rotation, so the unobservable
        directions stay unobservable in the linearized filter.
    robust: None (Gaussian pixels), "student-t" or "huber": weigh each accepted stereo
        residual by its own NIS, an update with ``V / w`` (:mod:`.robust`); the gate then
        keeps its χ²₄ false-alarm rate under that model's NIS law. ``robust_dof``: ν of
        the Student-t; ``huber_k``: Huber's threshold in Mahalanobis σ.
    drop_p: drop a landmark whose gate rejections are less likely than this under the
        gate's false-alarm rate (a binomial tail, at least two rejections), and seed it
        again at its next sighting (:mod:`.landmark_health`; a first sighting is never
        gated, so one wrong association would otherwise reject all later correct ones).
        None: never.
    second_order: the truncated second-order filter (:mod:`.second_order`): add to each
        observation's V the term ``ΔVₐᵦ = ½ tr(∇²zₐ Σ_q ∇²zᵦ Σ_q)`` of its optical point's
        covariance (pose and landmark jointly) and shift its predicted pixels by
        ``½ tr(∇²zₐ Σ_q)``: the scatter and bias a linearized update leaves out where the
        projection curves (far depths).
    blas_threads: BLAS threads during the run. The matrices of one step are small
        (N ≈ 400), where a second thread costs more in synchronisation than it gives:
        one thread runs the real 03 about 5x faster on a 2-core machine. None: leave as is."""

    sigma_px: float = 1.0
    sigma_v: float | None = None
    sigma_w: float | None = None
    W: np.ndarray | None = None
    prior_std: float = 1e-3
    gate: float | None = GATE_CHI2_4
    max_age: int | None = 5
    limits: TriangulationLimits = field(default_factory=TriangulationLimits)
    blas_threads: int | None = 1
    invariant: bool = False
    health_every: int | None = None
    gyro_bias: bool = False
    bias_prior_std: float = 0.02
    bias_walk: float = 1e-4
    robust: str | None = None
    robust_dof: float = 4.0
    huber_k: float = 3.0
    drop_p: float | None = None
    second_order: bool = False

    def __post_init__(self):
        """Refuse values no run can use, each with a one-line :class:`InputError` naming the
        field (noise levels: finite and >= 0; a zero pixel or motion noise is a legal,
        degenerate filter that ``run_slam`` reports as a ``FilterHealthError``)."""
        _number(self.sigma_px, "sigma_px")
        for name in ("sigma_v", "sigma_w"):
            if getattr(self, name) is not None:
                _number(getattr(self, name), name)
        _number(self.prior_std, "prior_std")
        _number(self.bias_prior_std, "bias_prior_std")
        _number(self.bias_walk, "bias_walk")
        if self.robust not in (None, "student-t", "huber"):
            raise InputError(f"SlamConfig.robust must be None, 'student-t' or 'huber', got "
                             f"{_plain(self.robust)!r}")
        _number(self.robust_dof, "robust_dof", positive=True)
        _number(self.huber_k, "huber_k", positive=True)
        if self.drop_p is not None and not (_is_number(self.drop_p) and 0 < self.drop_p < 1):
            raise InputError(f"SlamConfig.drop_p must be a probability in (0, 1), or None, "
                             f"got {_plain(self.drop_p)!r}")
        if self.gate is not None:
            _number(self.gate, "gate", positive=True, what="a χ² threshold > 0, or None")
        _whole(self.max_age, "max_age", 0,
               "a whole number of steps >= 0, or None (keep every landmark)")
        _whole(self.health_every, "health_every", 0, "a whole number of steps >= 0, or None")
        _whole(self.blas_threads, "blas_threads", 1, "a whole number >= 1, or None")
        if self.W is not None:
            W = np.asarray(self.W)
            if W.dtype.kind not in "fiu" or W.shape != (6, 6) or not np.isfinite(W).all():
                raise InputError(f"SlamConfig.W must be a finite 6x6 array (or None), got "
                                 f"dtype {W.dtype}, shape {W.shape}")
        if not isinstance(self.limits, TriangulationLimits):
            raise InputError(f"SlamConfig.limits must be a TriangulationLimits, got "
                             f"{type(self.limits).__name__}")


def _is_number(x) -> bool:
    return isinstance(x, int | float | np.integer | np.floating) and not isinstance(
        x, bool | np.bool_)


def _number(x, name: str, positive: bool = False, what: str | None = None) -> None:
    ok = _is_number(x) and np.isfinite(x) and (x > 0 if positive else x >= 0)
    if not ok:
        what = what or ("a finite number > 0" if positive else "a finite number >= 0")
        raise InputError(f"SlamConfig.{name} must be {what}, got {_plain(x)!r}")


def _plain(x):
    """A numpy scalar as the Python number it holds (its repr has no ``np.float64(...)``)."""
    return x.item() if isinstance(x, np.generic) else x


def _whole(x, name: str, low: int, what: str) -> None:
    if x is not None and not (isinstance(x, int | np.integer) and not isinstance(x, bool)
                              and x >= low):
        raise InputError(f"SlamConfig.{name} must be {what}, got {_plain(x)!r}")


@dataclass
class SlamResult:
    """Output of a run.

    poses: (T, 4, 4) updated world_T_imu; pose_covs: (T, 6, 6);
    landmarks: (M, 3) final means (NaN if never initialized), landmark_covs: (M, 3, 3)
    marginals; initialized: (M,) bool; nis: NIS of every accepted residual;
    reprojection: post-update pixel error norm of every accepted observation;
    state_size: (T,) dimension N of the joint state after each step;
    update_time: (T,) seconds spent in the joint update of each step (0 without one);
    update_rows: (T,) rows m of that update's H: 3k for k accepted stereo observations
        (4k when V does not allow the exact 4 -> 3 compression);
    gyro_bias, gyro_bias_std: (T, 3) the estimated gyro bias and its std (with gyro_bias);
    obs_status: (n,) int8, what the run did with each observation row of the dataset
        (codes ``landmark_health.STATUS``: unused, update, gated, seed, seed dropped);
    stats: counts and timing."""

    poses: np.ndarray
    pose_covs: np.ndarray
    landmarks: np.ndarray
    landmark_covs: np.ndarray
    initialized: np.ndarray
    nis: np.ndarray
    reprojection: np.ndarray
    state_size: np.ndarray
    stats: dict
    update_time: np.ndarray | None = None
    update_rows: np.ndarray | None = None
    gyro_bias: np.ndarray | None = None
    gyro_bias_std: np.ndarray | None = None
    obs_status: np.ndarray | None = None


def default_noise(ds) -> tuple[float, float]:
    """(σ_v, σ_ω) for a dataset: the simulator's values when known, else 0.1 m/s, 0.01 rad/s."""
    meta = getattr(ds, "meta", None) or {}
    return float(meta.get("sigma_v", 0.1)), float(meta.get("sigma_w", 0.01))


def step_noises(ds, config: SlamConfig, tau) -> np.ndarray:
    """(T-1, 6, 6) pose noise W of each prediction: the config's constant W, or
    ``τ² diag(σ_v², σ_ω²)`` from its sigmas (or the dataset's, see ``default_noise``)."""
    if config.W is not None:
        W = np.asarray(config.W, dtype=float)
        if W.shape != (6, 6):
            raise InputError(f"SlamConfig.W must be 6x6, got {W.shape}")
        return np.broadcast_to(W, (len(tau), 6, 6))
    sv, sw = default_noise(ds)
    sv = sv if config.sigma_v is None else config.sigma_v
    sw = sw if config.sigma_w is None else config.sigma_w
    return motion_noise(sv, sw, tau)
