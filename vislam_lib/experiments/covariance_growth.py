"""How fast dead reckoning grows uncertain (lesson 02): the position standard deviation of a
straight drive against time, when every velocity sample carries white noise.

- :func:`straight_drive_std`: the covariance that ``predict.dead_reckoning`` gives a straight
  drive at constant speed with ``W = motion_noise(σ_v, σ_ω, τ)``, as the standard deviation of
  the along-track, lateral and vertical position over time;
- :func:`knee_time`: where the lateral standard deviation turns from the ``√t`` of the speed
  noise to the ``t^{3/2}`` of the heading noise, ``t* = √3 σ_v / (|v| σ_ω)``;
- :func:`loglog_slope`: the slope of ``log σ`` against ``log t`` over a window of time.

The drive starts at the identity with ``Σ0 = 0`` and moves along x, so the body frame is the
world frame: x is along-track, y lateral, z vertical.

>>> g = straight_drive_std(10.0, 0.3, 0.05, horizon=100.0)
>>> round(loglog_slope(g.t, g.along, 10, 100), 2), round(loglog_slope(g.t, g.lateral, 10, 100), 2)
(0.5, 1.5)
>>> round(knee_time(10.0, 0.3, 0.05), 2)
1.04
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..core.errors import InputError
from ..core.predict import dead_reckoning, motion_noise

__all__ = ["GrowthCurves", "straight_drive_std", "knee_time", "loglog_slope", "positive"]


class GrowthCurves(NamedTuple):
    """Position standard deviations (T,) of a straight drive at the times ``t`` (T,) in s:
    ``along`` (x), ``lateral`` (y) and ``vertical`` (z), in metres; and what produced them."""

    t: np.ndarray
    along: np.ndarray
    lateral: np.ndarray
    vertical: np.ndarray
    speed: float
    sigma_v: float
    sigma_w: float
    tau: float


def positive(name: str, value, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``), or an InputError naming
    ``name``."""
    x = float(value)
    if not np.isfinite(x) or x < 0 or (x == 0 and not allow_zero):
        raise InputError(f"expected {name} {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return x


def straight_drive_std(speed: float, sigma_v: float, sigma_w: float, horizon: float = 100.0,
                       tau: float = 0.1) -> GrowthCurves:
    """Dead reckoning of a straight drive at ``speed`` m/s for ``horizon`` s in steps of
    ``tau`` s, with white noise of std ``sigma_v`` (m/s) and ``sigma_w`` (rad/s) on each
    velocity sample (``W = motion_noise(σ_v, σ_ω, τ)``, ``Σ0 = 0``).

    Returns the :class:`GrowthCurves` of the steps after the first (``t = τ, 2τ, ...``)."""
    speed = positive("a speed", speed, allow_zero=True)
    sigma_v, sigma_w = positive("sigma_v", sigma_v), positive("sigma_w", sigma_w)
    tau = positive("a time step tau", tau)
    horizon = positive("a horizon", horizon)
    n = int(round(horizon / tau))
    if n < 10:
        raise InputError(f"expected a horizon of at least 10 steps of tau = {tau:g} s, "
                         f"got {horizon!r} s")
    twists = np.tile([speed, 0.0, 0.0, 0.0, 0.0, 0.0], (n + 1, 1))
    taus = np.full(n, tau)
    _, covs = dead_reckoning(twists, taus, W=motion_noise(sigma_v, sigma_w, taus))
    std = np.sqrt(np.diagonal(covs[1:, :3, :3], axis1=1, axis2=2))
    return GrowthCurves(tau * np.arange(1, n + 1), std[:, 0], std[:, 1], std[:, 2], speed,
                        sigma_v, sigma_w, tau)


def knee_time(speed: float, sigma_v: float, sigma_w: float) -> float:
    """The time (s) at which the two parts of the lateral variance are equal: the speed noise
    adds ``σ_v² τ t``, the heading noise integrated by the speed ``v² σ_ω² τ t³ / 3``, so
    ``t* = √3 σ_v / (|v| σ_ω)`` (``inf`` at rest). Before it the lateral std grows like
    ``√t``, after it like ``t^{3/2}``.

    >>> round(knee_time(10.0, 0.3, 0.005), 1)
    10.4
    """
    speed = abs(float(speed))
    sigma_v, sigma_w = positive("sigma_v", sigma_v), positive("sigma_w", sigma_w)
    return np.inf if speed == 0 else float(np.sqrt(3.0) * sigma_v / (speed * sigma_w))


def loglog_slope(t, std, t0: float, t1: float) -> float:
    """The least-squares slope of ``log std`` against ``log t`` over ``t0 <= t <= t1``:
    the exponent ``k`` of ``std ∝ t^k`` there.

    >>> t = np.linspace(1.0, 10.0, 50)
    >>> round(loglog_slope(t, 3 * t**1.5, 1, 10), 6)
    1.5
    """
    t, std = np.asarray(t, dtype=float), np.asarray(std, dtype=float)
    keep = (t >= t0) & (t <= t1) & (std > 0)
    if np.count_nonzero(keep) < 2:
        raise InputError(f"loglog_slope: expected at least 2 samples with std > 0 in "
                         f"[{t0:g}, {t1:g}] s, got {np.count_nonzero(keep)}")
    return float(np.polyfit(np.log(t[keep]), np.log(std[keep]), 1)[0])
