"""A robust EKF update for heavy-tailed pixels: each stereo residual is weighted by its own
NIS, the χ² gate kept for gross errors.

The pixel noise of observation i is a scale mixture ``eᵢ ~ N(0, V / λᵢ)``. With a Gamma
mixing law ``λ ~ Γ(ν/2, ν/2)`` the noise is a Student-t with ν degrees of freedom and
scale V; given the residual, ``E[λᵢ | rᵢ] = (ν + d) / (ν + NISᵢ)`` (d = 4, exact when
``Hᵢ Σ Hᵢᵀ`` is small against V). Huber's loss at ``k`` (Mahalanobis σ) gives the weight
``min(1, k / √NISᵢ)``. Either way the update is the Gaussian one with ``Vᵢ / wᵢ``, which is
the same as the update with V and the rows of ``Hᵢ``, ``rᵢ`` times ``√wᵢ`` (whitening):

    NISᵢ = rᵢᵀ Sᵢ⁻¹ rᵢ,  Sᵢ = Hᵢ Σ Hᵢᵀ + V;   wᵢ = w(NISᵢ);   (Hᵢ, rᵢ) ← √wᵢ (Hᵢ, rᵢ).

The NIS of a residual then follows the model's own law (:func:`nis_distribution`: χ²₄,
``4 F(4, ν)`` for Student-t, the radial law of Huber's density), and the gate keeps its
false-alarm rate under that law (:func:`gate_threshold`): ``gate = F⁻¹(χ²₄(gate₀))``.

>>> w = weights(np.array([0.0, 4.0, 40.0]), "student-t", 4.0)
>>> w.round(3).tolist()
[2.0, 1.0, 0.182]
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy import stats

from ..camera import observe
from .second_order import observation_terms
from .update import joint_update, observation_nis

__all__ = ["ROBUST_MODELS", "weights", "weight_function", "nis_distribution", "fit_student_t",
           "gate_threshold", "config_nis_distribution", "truncated_mean", "nis_quantiles",
           "UpdateOutcome", "robust_update", "STEREO_DIM"]

ROBUST_MODELS = ("student-t", "huber")
#: the dimension of one stereo residual ``[uL, vL, uR, vR]``
STEREO_DIM = 4
NU_MAX = 1000.0  # the largest ν fit_student_t returns: 4 F(4, 1000) is χ²₄ within 0.4 %


def weights(nis, kind: str, param: float, d: int = STEREO_DIM) -> np.ndarray:
    """(k,) weights of residuals with NIS ``nis`` (k,): Student-t ``(ν + d) / (ν + NIS)``
    (``param`` = ν), Huber ``min(1, k / √NIS)`` (``param`` = k, in Mahalanobis σ)."""
    nis = np.asarray(nis, dtype=float)
    if kind == "student-t":
        return (param + d) / (param + nis)
    if kind == "huber":
        return np.minimum(1.0, param / np.sqrt(np.maximum(nis, 1e-300)))
    raise ValueError(f"robust weights: unknown model {kind!r}; expected one of {ROBUST_MODELS}")


def _param(config) -> float:
    return config.robust_dof if config.robust == "student-t" else config.huber_k


def weight_function(config, d: int = STEREO_DIM):
    """``nis -> w`` of a ``SlamConfig`` for residuals of d rows (None when
    ``config.robust`` is None)."""
    if config.robust is None:
        return None
    kind, p = config.robust, _param(config)
    return lambda nis: weights(nis, kind, p, d)


def nis_distribution(kind: str | None = None, param: float | None = None, d: int = STEREO_DIM):
    """The law of one residual's NIS ``rᵀ S⁻¹ r`` under the pixel model (a frozen scipy
    distribution): χ²_d (Gaussian, ``kind`` None), ``d F(d, ν)`` (Student-t) or, for Huber,
    the radial law of the density ``∝ exp(-ρ_k(√NIS))`` (s = √NIS has the density
    ``∝ s^(d-1) exp(-ρ_k(s))``, tabulated on a fine grid)."""
    if kind is None:
        return stats.chi2(d)
    if kind == "student-t":
        return stats.f(d, param, scale=d)
    if kind == "huber":
        s = np.linspace(0.0, param + 60.0, 60001)
        rho = np.where(s <= param, 0.5 * s**2, param * s - 0.5 * param**2)
        f_s = s ** (d - 1) * np.exp(-rho)
        x = s**2  # NIS on the grid edges; mass of each cell by the trapezoid on s
        mass = 0.5 * (f_s[1:] + f_s[:-1]) * np.diff(s)
        return stats.rv_histogram((mass / mass.sum(), x), density=False)
    raise ValueError(f"nis_distribution: unknown model {kind!r}; expected None or one of "
                     f"{ROBUST_MODELS}")


def config_nis_distribution(config, d: int = STEREO_DIM):
    """:func:`nis_distribution` of a ``SlamConfig``'s pixel model, for residuals of d rows."""
    if config.robust is None:
        return nis_distribution(None, None, d)
    return nis_distribution(config.robust, _param(config), d)


def gate_threshold(config) -> float | None:
    """The NIS gate of a ``SlamConfig``: ``config.gate`` for Gaussian pixels; for a robust
    model the quantile of its NIS law at the χ²₄ probability of ``config.gate`` (the same
    false-alarm rate under the model the filter assumes)."""
    if config.gate is None or config.robust is None:
        return config.gate
    return float(config_nis_distribution(config).ppf(stats.chi2.cdf(config.gate, STEREO_DIM)))


def truncated_mean(dist, gate: float | None) -> float:
    """``E[NIS | NIS ≤ gate]`` under ``dist`` (the mean without a gate)."""
    if gate is None:
        return float(dist.mean())
    p = (np.arange(20000) + 0.5) / 20000 * dist.cdf(gate)  # E[X | X ≤ g] = mean of F⁻¹(p)
    return float(dist.ppf(p).mean())


def fit_student_t(nis, gate: float | None, d: int = STEREO_DIM) -> tuple[float, float]:
    """The Student-t pixel model that best explains NIS values computed with a nominal V
    and accepted below ``gate``: ``(s, ν)`` with the model's V = s² V_nominal, by maximum
    likelihood of the truncated law (``NIS / s²`` follows ``d F(d, ν)`` below
    ``gate / s²``; log-likelihood ``Σ log f_ν(NISᵢ/s²) - n log s² - n log F_ν(gate/s²)``).
    Neglects ``H Σ Hᵀ`` against V, as :func:`nis_distribution` does. ν is kept in
    [0.5, ``NU_MAX``]: Gaussian residuals drive it to the upper end."""
    from scipy.optimize import minimize

    x = np.asarray(nis, dtype=float)
    if len(x) < 10 or not np.isfinite(x).all():
        raise ValueError(f"fit_student_t: expected at least 10 finite NIS values, got {len(x)}")
    top = np.inf if gate is None else gate

    def nll(p):
        c, nu = np.exp(p)  # c = 1/s²
        law = stats.f(d, nu, scale=d)
        return -(law.logpdf(c * x).sum() + len(x) * np.log(c) - len(x) * law.logcdf(c * top))

    start = [np.log(stats.chi2.median(d) / np.median(x)), np.log(4.0)]
    c, nu = np.exp(minimize(nll, start, method="Nelder-Mead",
                            bounds=[(-10.0, 10.0), (np.log(0.5), np.log(NU_MAX))],
                            options={"xatol": 1e-4, "fatol": 1e-6}).x)
    return float(1.0 / np.sqrt(c)), float(nu)


def nis_quantiles(nis, dist, gate: float | None):
    """The QQ pairs of accepted NIS values (n,): (quantiles of ``dist`` truncated at
    ``gate`` at probabilities ``(i - ½)/n``, the sorted values)."""
    x = np.sort(np.asarray(nis, dtype=float))
    top = 1.0 if gate is None else dist.cdf(gate)
    p = (np.arange(len(x)) + 0.5) / max(len(x), 1) * top
    return dist.ppf(p), x


class UpdateOutcome(NamedTuple):
    """What one gated, weighted update did with k observations: ``nis`` (k,) NIS with the
    nominal V (NaN where untested), ``tested`` (k,) in front of the camera with a finite
    NIS, ``accepted`` (k,) passed the gate and entered the update, ``weight`` (k,) (1
    without a robust model, 0 where not accepted), ``reprojection`` post-update pixel
    error of the accepted, ``rows`` of H."""

    nis: np.ndarray
    tested: np.ndarray
    accepted: np.ndarray
    weight: np.ndarray
    reprojection: np.ndarray
    rows: int


def robust_update(st, model, slots, z, K_s, cam_T_imu, V, gate, weigh=None, t: int = 0,
                  min_depth: float = 1.0, second_order: bool = False) -> UpdateOutcome:
    """:func:`~.update.update` with weights: gate the observations z (k, 4) of the
    landmarks in ``slots`` (k,) on their NIS, weigh the accepted ones (``weigh``: NIS ->
    w, None for w = 1), and one :func:`~.update.joint_update` with ``√w``-scaled rows
    (the update with ``V / w``). Reports which observations it used."""
    obs = observe(K_s, cam_T_imu, st.mu, st.lm[slots])
    front = obs.q[:, 2] > min_depth
    r = z - obs.z
    Hp, Hm = model.jacobians(st, obs)
    rows = st.landmark_rows(slots)
    nis = np.full(len(slots), np.nan)
    if front.any():
        if second_order:  # V + ΔV per observation, from the landmark's own covariance
            V, shift = observation_terms(st, model, slots, obs.q, front, K_s, cam_T_imu, V)
            r = r - shift
        nis[front] = observation_nis(st, rows[front], Hp[front], Hm[front], r[front],
                                     V if V.ndim == 2 else V[front], t)
    tested = front & np.isfinite(nis)
    ok = tested & (nis <= gate) if gate is not None else tested.copy()
    w = np.zeros(len(slots))
    if not ok.any():
        return UpdateOutcome(nis, tested, ok, w, np.zeros(0), 0)
    a = np.flatnonzero(ok)
    w[a] = 1.0 if weigh is None else weigh(nis[a])
    sw = np.sqrt(w[a])
    m = joint_update(st, model, rows[a], Hp[a] * sw[:, None, None], Hm[a] * sw[:, None, None],
                     r[a] * sw[:, None], V if V.ndim == 2 else V[a], t)
    post = observe(K_s, cam_T_imu, st.mu, st.lm[slots[a]]).z
    return UpdateOutcome(nis, tested, ok, w, np.linalg.norm(z[a] - post, axis=1), m)
