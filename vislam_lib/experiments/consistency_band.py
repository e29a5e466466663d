"""Simulated averages of χ² draws, for the lesson 05 widget on the ANEES band.

:func:`band_against_runs` gives the band ``metrics.nees_band(dof, R)`` for many R with its
normal approximation ``dof ± z·sqrt(2·dof/R)`` (the 1/√R law); :func:`sample_anees` draws the
ANEES of ``R`` runs whose NEES are exactly χ²_dof (a consistent filter), optionally with one
overconfident run among them; :func:`share_outside` counts how often such an average leaves
the band. No filter is run: this is what the band promises, checked by drawing from the
distribution it is computed from.

>>> a = sample_anees(6, 25, n_draws=4000, rng=0)
>>> round(float(a.mean()), 1), round(share_outside(a, 6, 25), 2)
(6.0, 0.05)
"""

from __future__ import annotations

import numpy as np

from ..core.metrics import nees_band

__all__ = ["band_against_runs", "sample_anees", "share_outside"]


def band_against_runs(dof: int, runs, p: float = 0.95):
    """``(lo, hi, approx)`` for each R of ``runs`` (n,): the band edges of the ANEES of R runs
    (``metrics.nees_band(dof, R, p)``, each (n,)) and the half-width of its normal
    approximation, ``z·sqrt(2·dof/R)`` (n,) with ``z`` the two-sided ``p`` quantile of N(0, 1):
    the variance of a χ²_dof is ``2·dof``, so the average of R runs has the std
    ``sqrt(2·dof/R)``."""
    from scipy.stats import norm

    runs = np.asarray(runs, dtype=int)
    edges = np.array([nees_band(dof, int(r), p) for r in runs]).reshape(len(runs), 2)
    z = norm.ppf(0.5 + p / 2)
    return edges[:, 0], edges[:, 1], z * np.sqrt(2.0 * dof / runs)


def sample_anees(dof: int, runs: int, n_draws: int = 2000, bad_mean: float | None = None,
                 rng=0) -> np.ndarray:
    """(n_draws,) ANEES of ``runs`` runs, each run's NEES a χ²_dof draw (mean ``dof``).

    With ``bad_mean``, one of the runs is overconfident: its covariance is too small by the
    factor ``bad_mean / dof``, so its NEES is ``(bad_mean / dof)·χ²_dof`` (mean ``bad_mean``)
    and it moves the mean of the average by ``(bad_mean - dof) / runs``. The same ``rng``
    (a seed or a Generator) gives the same consistent draws with and without the bad run."""
    if runs < 1 or dof < 1 or n_draws < 1:
        raise ValueError(f"sample_anees: expected dof >= 1, runs >= 1, n_draws >= 1, got "
                         f"{dof}, {runs}, {n_draws}")
    if bad_mean is not None and not (np.isfinite(bad_mean) and bad_mean > 0):
        raise ValueError(f"sample_anees: bad_mean must be a finite number > 0, got {bad_mean}")
    rng = np.random.default_rng(rng)
    nees = rng.chisquare(dof, size=(n_draws, runs))
    if bad_mean is not None:
        nees[:, 0] *= bad_mean / dof
    return nees.mean(axis=1)


def share_outside(anees, dof: int, runs: int, p: float = 0.95) -> float:
    """The share of the averages ``anees`` outside the two-sided ``p`` band of ``runs`` runs
    (``metrics.nees_band``): ``1 - p`` for a consistent filter."""
    lo, hi = nees_band(dof, runs, p)
    a = np.asarray(anees, dtype=float)
    return float(np.mean((a < lo) | (a > hi)))
