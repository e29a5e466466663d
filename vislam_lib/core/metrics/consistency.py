"""Filter consistency (CONTRIBUTING.md §4): right perturbation ``T = μ exp(δ^)``, twists ``[v; ω]``.

- :func:`pose_error` ``e = log(μ⁻¹ T_true)``; :func:`nees` ``eᵀ Σ⁻¹ e``; :func:`nis` ``rᵀ S⁻¹ r``
  (Cholesky solves, vectorized over any leading axes, e.g. (runs, time));
- :func:`anees`, and the χ² bands :func:`nees_band` and :func:`nis_gate` (``GATE_CHI2_4``, the
  95% gate of one stereo residual);
- :func:`truncated_chi2_pdf`: the density the NIS of the accepted residuals follows behind a gate.

All errors of the user's input raise :class:`MetricsError` (a ValueError).
"""

from __future__ import annotations

import numpy as np

from ..lie import inv_se3, log_se3
from .checks import MetricsError

__all__ = [
    "GATE_CHI2_4",
    "mahalanobis_sq",
    "pose_error",
    "nees",
    "nis",
    "anees",
    "nees_band",
    "nis_gate",
    "truncated_chi2_pdf",
]

GATE_CHI2_4 = 9.487729036781154  # nis_gate(4, 0.95): the 95% gate of one stereo residual


def mahalanobis_sq(r, S) -> np.ndarray:
    """``rᵀ S⁻¹ r`` for (..., n) residuals and (..., n, n) SPD covariances (broadcast).

    Solved with a Cholesky factor ``S = L Lᵀ``: ``|L⁻¹ r|²``; raises MetricsError naming the
    first index at which S is not symmetric positive definite."""
    r = np.asarray(r, dtype=float)
    S = np.asarray(S, dtype=float)
    if r.ndim < 1 or S.ndim < 2 or S.shape[-2:] != (r.shape[-1], r.shape[-1]):
        raise MetricsError(f"expected residuals (..., n) and covariances (..., n, n), "
                           f"got {r.shape} and {S.shape}")
    scale = np.max(np.abs(S), axis=(-2, -1), keepdims=True)
    asym = np.abs(S - np.swapaxes(S, -1, -2)) > 1e-9 * scale
    if np.any(asym):
        where = np.argwhere(asym.any(axis=(-2, -1)))
        at = f" at index {tuple(int(i) for i in where[0])}" if where.size else ""
        raise MetricsError(f"covariance is not symmetric{at}")
    try:
        Lc = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        lam = np.linalg.eigvalsh(S)[..., 0]
        where = np.argwhere(np.atleast_1d(lam <= 0))
        at = f" at index {tuple(int(i) for i in where[0])}" if S.ndim > 2 and where.size else ""
        raise MetricsError(f"covariance is not positive definite{at} "
                           f"(smallest eigenvalue {np.min(lam):.3g})") from None
    shape = np.broadcast_shapes(r.shape[:-1], S.shape[:-2])
    Lc = np.broadcast_to(Lc, shape + S.shape[-2:])
    rb = np.broadcast_to(r, shape + r.shape[-1:])
    y = np.linalg.solve(Lc, rb[..., None])[..., 0]
    return np.einsum("...i,...i->...", y, y)


def pose_error(mu, T_true) -> np.ndarray:
    """Right-perturbation pose error ``e = log_se3(μ⁻¹ T_true)``: (..., 4, 4) -> (..., 6)
    twist ``[v; ω]``, so that ``T_true = μ exp(e^)``."""
    return log_se3(inv_se3(mu) @ np.asarray(T_true, dtype=float))


def nees(mu, Sigma, T_true) -> np.ndarray:
    """NEES of a 6-dof pose: ``eᵀ Σ⁻¹ e`` with ``e = log(μ⁻¹ T_true)``.

    mu, T_true: (..., 4, 4); Sigma: (..., 6, 6) in the ``[v; ω]`` order. Leading axes
    broadcast, e.g. (runs, time). Expected value 6 for a consistent filter."""
    return mahalanobis_sq(pose_error(mu, T_true), Sigma)


def nis(r, S) -> np.ndarray:
    """NIS of an innovation: ``rᵀ S⁻¹ r``; r (..., m), S (..., m, m). Expected value m."""
    return mahalanobis_sq(r, S)


def anees(nees_values, window=None, axis: int = 0):
    """Average NEES. (R, T) values -> the mean over runs (axis 0), a (T,) array; with
    ``window`` (a slice or (start, stop) of time steps) the scalar mean over the runs and the
    window. Compare with ``nees_band(dof, runs=R)`` (per step)."""
    v = np.asarray(nees_values, dtype=float)
    per_step = np.mean(v, axis=axis)
    if window is None:
        return per_step
    sl = window if isinstance(window, slice) else slice(*window)
    sel = per_step[sl]
    if sel.size == 0:
        raise MetricsError(f"anees: the window {window} selects no time step of {per_step.size}")
    return float(np.mean(sel))


def nees_band(dof: int = 6, runs: int = 1, p: float = 0.95) -> np.ndarray:
    """Two-sided ``p`` band of the ANEES of ``runs`` runs: ``chi2.ppf([α/2, 1-α/2], dof·R)/R``
    with ``α = 1 - p``. ``nees_band(6, 25)`` -> [4.72, 7.43]."""
    from scipy.stats import chi2

    if runs < 1 or dof < 1 or not 0 < p < 1:
        raise MetricsError(f"nees_band: expected dof >= 1, runs >= 1, 0 < p < 1, "
                           f"got {dof}, {runs}, {p}")
    a = 1.0 - p
    return chi2.ppf([a / 2, 1 - a / 2], dof * runs) / runs


def nis_gate(dof: int = 4, p: float = 0.95) -> float:
    """One-sided χ² gate ``chi2.ppf(p, dof)``: ``nis_gate(4)`` = 9.488."""
    from scipy.stats import chi2

    if dof < 1 or not 0 < p < 1:
        raise MetricsError(f"nis_gate: expected dof >= 1 and 0 < p < 1, got {dof}, {p}")
    return float(chi2.ppf(p, dof))


def truncated_chi2_pdf(x, dof: int = 4, gate: float | None = None) -> np.ndarray:
    """Density of a χ²_dof variable conditioned on being at most ``gate`` (None: the χ²
    density itself): ``pdf(x) / cdf(gate)`` on ``[0, gate]``, 0 above. The NIS of the
    residuals a χ² gate accepts follows it when the filter is consistent.

    >>> round(float(truncated_chi2_pdf(2.0, 4, GATE_CHI2_4)), 4)
    0.1936
    """
    from scipy.stats import chi2

    x = np.asarray(x, dtype=float)
    if gate is None:
        return chi2.pdf(x, dof)
    return np.where(x <= gate, chi2.pdf(x, dof) / chi2.cdf(gate, dof), 0.0)
