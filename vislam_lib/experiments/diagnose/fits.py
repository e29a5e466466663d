"""Fits of a :class:`MotionModel` over a whole drive: to the visual twists
(:func:`fit_motion_model`) or to the frame-to-frame reprojection error itself
(:func:`fit_reprojection`), both by robust Gauss-Newton (:func:`_irls`) with 1σ from the
Jacobian, and for the twist fit also from a block bootstrap over steps.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ...core.lie import exp_se3, left_jacobian_se3
from ...data import Dataset
from .motion import (
    _X_SCALE,
    MotionModel,
    _check_free,
    _labels,
    _model_from_vector,
    _u_dot,
    _vector_from_model,
    corrected_twists,
    corrected_twists_jacobian,
    relative_poses,
)
from .odometry import VisualOdometry
from .pairs import FramePairs, _predict, _whitening

__all__ = ["ModelFit", "fit_motion_model", "fit_reprojection"]


@dataclass
class ModelFit:
    """A fitted :class:`MotionModel`.

    free: the names fitted; labels: (p,) names of the components (``"gyro_bias[0]"``...);
    theta: (p,) values; sigma: (p,) 1σ from the Jacobian (``(JᵀWJ)⁻¹`` times the robust
    residual variance); cov: (p, p); sigma_boot: (p,) 1σ from a block bootstrap over steps
    (NaN unless asked); noise: (6,) robust std of the twist residuals ``[v; ω]``;
    cost: final robust cost; used: (T-1,) steps used."""

    model: MotionModel
    free: tuple
    labels: list
    theta: np.ndarray
    sigma: np.ndarray
    cov: np.ndarray
    noise: np.ndarray
    sigma_boot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    cost: float = np.nan
    used: np.ndarray | None = None

    def value(self, label: str) -> tuple[float, float]:
        """(value, σ) of one component, e.g. ``fit.value("gyro_bias[0]")``; σ is the
        bootstrap one when it was run, else the Jacobian one."""
        i = self.labels.index(label)
        s = self.sigma_boot[i] if self.sigma_boot.size and np.isfinite(self.sigma_boot[i]) \
            else self.sigma[i]
        return float(self.theta[i]), float(s)


# ---------------------------------------------------------------- the solver
def _mad(x, axis=0):
    """Robust standard deviation: 1.4826 · median |x - median x|."""
    return 1.4826 * np.median(np.abs(x - np.median(x, axis=axis)), axis=axis)


def _irls(fun, jac, theta0, x_scale, huber: float, group: int = 1, iterations: int = 30):
    """Robust Gauss-Newton (iteratively reweighted): minimize ``Σ ρ(|r_g|)`` over groups of
    ``group`` residuals, ρ the Huber loss at ``huber``. ``fun(θ)`` -> (m,) residuals,
    ``jac(θ)`` -> (m, p). Returns θ, the residuals, J, the weights and the cost."""
    theta = np.array(theta0, float)
    for _ in range(iterations):
        r, J = fun(theta), jac(theta)
        n = np.linalg.norm(r.reshape(-1, group), axis=1)
        w = np.repeat(np.where(n <= huber, 1.0, huber / np.maximum(n, 1e-12)), group)
        A = J.T @ (w[:, None] * J)
        step = -np.linalg.lstsq(A, J.T @ (w * r), rcond=None)[0]
        theta = theta + step
        if np.all(np.abs(step) < 1e-7 * x_scale):
            break
    r, J = fun(theta), jac(theta)
    n = np.linalg.norm(r.reshape(-1, group), axis=1)
    w_g = np.where(n <= huber, 1.0, huber / np.maximum(n, 1e-12))
    cost = float(np.sum(np.where(n <= huber, 0.5 * n**2, huber * n - 0.5 * huber**2)))
    return theta, r, J, np.repeat(w_g, group), cost


def _x_scale(labels) -> np.ndarray:
    return np.array([_X_SCALE[lab.split("[")[0]] for lab in labels])


# ---------------------------------------------------------------- fit to the visual twists
def fit_motion_model(ds: Dataset, vo: VisualOdometry, free=("gyro_bias",),
                     base: MotionModel | None = None, bootstrap: int = 0, block: int = 25,
                     rng=None, huber: float = 2.0, gate: float = 8.0, trim_ends: int = 3
                     ) -> ModelFit:
    """Fit the ``free`` parameters of a :class:`MotionModel` to the visual twists.

    Residual of step k, per component c of ``[v; ω]``: ``(log(ΔT_vis,k)/τ_k - u_k(θ)) / σ_c``,
    σ_c the robust (MAD) spread of the residuals; Huber loss at ``huber`` σ on each. Steps
    used: valid visual odometry, no repeated frame, not within ``trim_ends`` of the ends, and
    not a gross failure (a residual beyond ``gate`` σ in a first fit). The fixed parameters
    come from ``base`` (e.g. a ``sample_shift``). ``bootstrap`` > 0 refits on resampled blocks
    of ``block`` steps (the residuals are correlated in time) for ``sigma_boot``."""
    free = _check_free(free)
    base = base or MotionModel()
    used = _usable_steps(vo, trim_ends)
    labels = _labels(free)
    fit = _TwistFit(ds, vo.twist, free, base, _x_scale(labels), huber)
    theta0 = _vector_from_model(base, free)
    idx = np.flatnonzero(used)
    scale = _mad(fit.residuals(theta0)[idx])
    theta = fit.solve(idx, scale, theta0)[0]
    r1 = fit.residuals(theta)
    scale = _mad(r1[idx])
    gross = np.any(np.abs(r1 - np.median(r1[idx], axis=0)) > gate * scale, axis=1)
    used &= ~gross
    idx = np.flatnonzero(used)
    theta, f, J, w, cost = fit.solve(idx, scale, theta)
    p = len(theta)
    s2 = float(_mad(f) ** 2)  # ≈ 1 when the MAD scales describe the residuals
    cov = np.linalg.pinv(J.T @ (w[:, None] * J)) * s2 if p else np.zeros((0, 0))
    sigma_boot = np.full(p, np.nan)
    if bootstrap and p:
        sigma_boot = _bootstrap_sigma(fit, idx, scale, theta, bootstrap, block, rng)
    return ModelFit(model=_model_from_vector(theta, free, base), free=free, labels=labels,
                    theta=theta, sigma=np.sqrt(np.diag(cov)), cov=cov, noise=scale,
                    sigma_boot=sigma_boot, cost=cost, used=used)


def _usable_steps(vo: VisualOdometry, trim_ends: int) -> np.ndarray:
    """(T-1,) bool: valid visual odometry, no repeated frame, not within ``trim_ends`` of the
    ends (the derivative of a time offset is one-sided there)."""
    used = vo.valid & ~vo.repeated
    if trim_ends:
        used[:trim_ends] = False
        used[-trim_ends:] = False
    return used


class _TwistFit:
    """The residuals of :func:`fit_motion_model`, ``ξ_vis - u(θ)`` (T-1, 6), their Jacobian
    ``-du/dθ`` (T-1, 6, p), and their robust fit over chosen steps."""

    def __init__(self, ds: Dataset, xi, free, base: MotionModel, x_scale, huber):
        self.ds, self.xi, self.free, self.base = ds, xi, free, base
        self.x_scale, self.huber = x_scale, huber
        self.u_dot = _u_dot(ds) if "time_offset" in free or base.time_offset else None

    def residuals(self, theta) -> np.ndarray:
        model = _model_from_vector(theta, self.free, self.base)
        return self.xi - corrected_twists(self.ds, model, self.u_dot)

    def jacobian(self, theta) -> np.ndarray:
        model = _model_from_vector(theta, self.free, self.base)
        return -corrected_twists_jacobian(self.ds, model, self.free, self.u_dot)

    def solve(self, rows, scale, theta_start, iterations=30):
        """:func:`_irls` over the steps ``rows``, residuals divided by ``scale`` (6,)."""
        def fun(theta):
            return (self.residuals(theta)[rows] / scale).ravel()

        def jac(theta):
            return (self.jacobian(theta)[rows] / scale[:, None]).reshape(-1, len(theta))

        if not len(theta_start):
            r = fun(theta_start)
            return theta_start, r, np.zeros((r.size, 0)), np.ones(r.size), 0.5 * float(r @ r)
        return _irls(fun, jac, theta_start, self.x_scale, self.huber, iterations=iterations)


def _bootstrap_sigma(fit: _TwistFit, idx, scale, theta, bootstrap, block, rng) -> np.ndarray:
    """(p,) 1σ of θ over ``bootstrap`` refits on resampled blocks of ``block`` used steps."""
    rng = np.random.default_rng(rng)
    nb = max(1, len(idx) // block)
    draws = []
    for _ in range(bootstrap):
        starts = rng.integers(0, max(1, len(idx) - block + 1), nb)
        rows = idx[(starts[:, None] + np.arange(block)).ravel() % len(idx)]
        draws.append(fit.solve(rows, scale, theta, iterations=8)[0])
    return np.std(np.array(draws), axis=0, ddof=1)


# ---------------------------------------------------------------- fit to the reprojection
def fit_reprojection(ds: Dataset, pairs: FramePairs, free=("gyro_bias",),
                     base: MotionModel | None = None, sigma_px: float = 1.0,
                     huber: float = 3.0, exclude=None) -> ModelFit:
    """Fit the ``free`` parameters to the frame-to-frame stereo reprojection error itself:
    minimize ``Σ ρ(|L⁻¹ (z_{k+1} - K_s π(oTi exp(τ u_k(θ)^)⁻¹ iTc p_k))|)`` over the drive,
    ``L Lᵀ = σ²(I + B Bᵀ)`` the covariance of the residual (noise of z_{k+1} and of the
    triangulation of p_k, fixed at ``base``), ρ the Huber loss at ``huber`` per point.
    ``exclude`` (T-1,) bool drops steps (e.g. ``vo.repeated``). The Jacobian is chained:
    ``dz/dδ`` times ``dδ/dθ = τ J_r(τu) du/dθ`` (:func:`corrected_twists_jacobian`)."""
    free = _check_free(free)
    base = base or MotionModel()
    labels = _labels(free)
    x_scale = _x_scale(labels)
    tau = ds.tau
    keep = np.ones(len(pairs.step), bool) if exclude is None else \
        ~np.asarray(exclude, bool)[pairs.step]
    _, _, B = _predict(pairs, ds, relative_poses(ds, base), with_jacobians=True)
    Li = _whitening(B, sigma_px)[keep]
    z1 = pairs.z1[keep]
    sub = replace(pairs, step=pairs.step[keep], p0=pairs.p0[keep], z1=z1, z0=pairs.z0[keep],
                  J0=pairs.J0[keep], landmark=pairs.landmark[keep])

    u_dot = _u_dot(ds) if "time_offset" in free or base.time_offset else None

    def fun(theta):
        u = corrected_twists(ds, _model_from_vector(theta, free, base), u_dot)
        z = _predict(sub, ds, exp_se3(tau[:, None] * u))
        return np.einsum("nij,nj->ni", Li, z1 - z).ravel()

    def jac(theta):
        model = _model_from_vector(theta, free, base)
        u = corrected_twists(ds, model, u_dot)
        _, H, _ = _predict(sub, ds, exp_se3(tau[:, None] * u), with_jacobians=True)
        dU = corrected_twists_jacobian(ds, model, free, u_dot)
        dDelta = tau[:, None, None] * (left_jacobian_se3(-tau[:, None] * u) @ dU)  # J_r
        return (-(Li @ H) @ dDelta[sub.step]).reshape(-1, len(theta))

    theta, r, J, w, cost = _irls(fun, jac, _vector_from_model(base, free), x_scale, huber,
                                 group=4, iterations=15)
    s2 = float(np.mean(np.minimum(np.linalg.norm(r.reshape(-1, 4), axis=1), huber) ** 2) / 4)
    cov = np.linalg.pinv(J.T @ (w[:, None] * J)) * s2
    return ModelFit(model=_model_from_vector(theta, free, base), free=free, labels=labels,
                    theta=theta, sigma=np.sqrt(np.diag(cov)), cov=cov,
                    noise=np.full(6, np.nan), cost=cost)
