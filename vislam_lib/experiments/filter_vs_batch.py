"""The filter against the optimum: named estimators on one drive, side by side.

:data:`ESTIMATORS` is a small registry, name -> ``f(ds, config) -> (poses (T, 4, 4), pose
covariances (T, 6, 6) or None)``; one line adds an estimator. :func:`compare` runs a list of
them on one drive, all with the same ``SlamConfig`` (the noise levels the file states), and
returns one :class:`Row` each: ATE against ground truth, mean pose NEES where a covariance
is given, and wall time.

>>> from vislam_lib.data.sim import simulate
>>> ds = simulate(n_steps=60, seed=2)
>>> rows = compare(ds, ["dead reckoning", "batch optimum"])
>>> [r.name for r in rows], rows[0].ate_m > 2 * rows[1].ate_m
(['dead reckoning', 'batch optimum'], True)
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from ..core.errors import InputError, MetricsError
from ..core.metrics import ate, nees
from ..core.predict import dead_reckoning
from ..core.slam import SlamConfig, run_slam, step_noises
from ..optimum import batch_optimum, fixed_lag_smoother

__all__ = ["Row", "ESTIMATORS", "compare", "smoother_estimator", "table", "mean_nees"]


@dataclass(frozen=True)
class Row:
    """One estimator on one drive: ATE (m), mean pose NEES (None without a covariance or
    when a covariance is singular), wall time (s); the poses, for figures."""

    name: str
    ate_m: float
    mean_nees: float | None
    time_s: float
    poses: np.ndarray


def _dead_reckoning(ds, config: SlamConfig):
    T0 = ds.gt_poses[0] if ds.gt_poses is not None else None
    return dead_reckoning(ds.twists, ds.tau, W=step_noises(ds, config, ds.tau), T0=T0)


def _slam(ds, config: SlamConfig, **change):
    res = run_slam(ds, replace(config, **change) if change else config)
    return res.poses, res.pose_covs


def _optimum(run, ds, config: SlamConfig):
    res = run(ds, config)
    return res.poses, res.pose_covs


def smoother_estimator(lag: float | None) -> Callable:
    """The fixed-lag smoother of window ``lag`` s as an estimator (its filtering estimate)."""
    return partial(_optimum, partial(fixed_lag_smoother, lag=lag))


ESTIMATORS: dict[str, Callable] = {
    "dead reckoning": _dead_reckoning,
    "EKF": _slam,
    "invariant EKF": partial(_slam, invariant=True),
    "smoother (1 s)": smoother_estimator(1.0),
    "batch optimum": partial(_optimum, batch_optimum),
}


def mean_nees(poses, covs, gt) -> float | None:
    """Mean pose NEES over the steps after the first (the prior), None if undefined."""
    if covs is None:
        return None
    try:
        with np.errstate(all="ignore"):
            value = float(np.mean(nees(poses[1:], covs[1:], gt[1:])))
    except MetricsError:  # a covariance that is not positive definite
        return None
    return value if np.isfinite(value) else None


def compare(ds, names=None, config: SlamConfig | None = None,
            estimators: dict | None = None) -> list[Row]:
    """Run the estimators ``names`` (default: all of ``estimators``, default
    :data:`ESTIMATORS`) on ``ds`` with ``config`` (default: ``SlamConfig`` with the drive's
    pixel noise); ``ds`` needs ground truth."""
    if ds.gt_poses is None:
        raise InputError(f"{ds.name}: compare needs a drive with ground truth (gt_poses)")
    estimators = ESTIMATORS if estimators is None else estimators
    names = list(estimators) if names is None else list(names)
    unknown = [n for n in names if n not in estimators]
    if unknown:
        raise InputError(f"unknown estimator(s) {unknown}; known: {list(estimators)}")
    config = config or SlamConfig(sigma_px=float(ds.meta.get("sigma_px", 1.0)))
    rows = []
    for name in names:
        start = time.perf_counter()
        poses, covs = estimators[name](ds, config)
        elapsed = time.perf_counter() - start
        rows.append(Row(name, ate(poses, ds.gt_poses).rmse,
                        mean_nees(poses, covs, ds.gt_poses), elapsed, poses))
    return rows


def table(rows: list[Row]) -> list[str]:
    """The rows as aligned text lines: estimator, ATE (m), mean NEES, time (s)."""
    width = max(len(r.name) for r in rows)
    lines = [f"{'estimator':<{width}}  {'ATE (m)':>8}  {'NEES':>8}  {'time (s)':>8}"]
    for r in rows:
        n = "n/a" if r.mean_nees is None else f"{r.mean_nees:.3g}"
        lines.append(f"{r.name:<{width}}  {r.ate_m:8.3f}  {n:>8}  {r.time_s:8.2f}")
    return lines
