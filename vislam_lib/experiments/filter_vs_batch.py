"""The filter against the optimum: named estimators on one drive, side by side.

:data:`ESTIMATORS` is a small registry, name -> ``f(ds, config) -> (poses (T, 4, 4), pose
covariances (T, 6, 6) or None)``; one line adds an estimator. :func:`compare` runs a list of
them on one drive, all with the same ``SlamConfig`` (the noise levels the file states), and
returns one :class:`Row` each: ATE against ground truth, mean pose NEES where a covariance
is given, and wall time.

Lesson 07's three reasons why a filter loses, each measured:

- it linearizes once, at its first estimate: :func:`jacobian_error` measures how wrong the
  landmark Jacobian is at a first-sighting triangulation, against depth;
- a far point's depth is not Gaussian: :func:`depth_samples` triangulates noisy stereo pixels,
  against :func:`depth_bias` (the second-order mean shift of ``z = f b / d``);
- marginalized information is never revisited: :func:`lag_sweep` runs the fixed-lag smoother
  with longer and longer windows.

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

from ..core.camera import (
    TriangulationLimits,
    landmark_from_stereo,
    observe,
    stereo_depth_std,
    stereo_matrix,
)
from ..core.errors import InputError, MetricsError
from ..core.lie import inv_se3
from ..core.metrics import ate, nees
from ..core.predict import dead_reckoning
from ..core.slam import SlamConfig, run_msckf, run_slam, step_noises
from ..optimum import batch_optimum, fixed_lag_smoother

__all__ = ["Row", "ESTIMATORS", "compare", "smoother_estimator", "table", "mean_nees",
           "jacobian_error", "depth_samples", "depth_bias", "LagSweep", "lag_sweep"]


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
    "invariant MSCKF": partial(_optimum, run_msckf),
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


def jacobian_error(depths, K, b: float, imu_T_cam, sigma_px: float = 1.0, n: int = 2000,
                   rng=None) -> np.ndarray:
    """How wrong a filter's first landmark Jacobian is: for a point straight ahead at each of
    ``depths`` (m), triangulate ``n`` noisy stereo observations of it (``sigma_px``) and
    compare the landmark block ``H_m`` of ``camera.observe`` at the triangulated point with
    the one at the true point. Returns (len(depths),) median relative errors
    ``‖H_m(m̂) - H_m(m)‖ / ‖H_m(m)‖`` (Frobenius). The pose is the identity."""
    rng = np.random.default_rng(rng)
    K_s, cam_T_imu = stereo_matrix(K, b), inv_se3(imu_T_cam)
    out = []
    for depth in np.atleast_1d(np.asarray(depths, dtype=float)):
        m = (imu_T_cam @ np.array([0.0, 0.0, depth, 1.0]))[:3]
        z = observe(K_s, cam_T_imu, np.eye(4), m[None]).z
        zs = z + sigma_px * rng.standard_normal((n, 4))
        m_hat, _, _, ok = landmark_from_stereo(zs, K, b, np.eye(4), imu_T_cam,
                                               TriangulationLimits(max_depth=np.inf))
        H = observe(K_s, cam_T_imu, np.eye(4), m[None]).H_map[0]
        H_hat = observe(K_s, cam_T_imu, np.eye(4), m_hat[ok]).H_map
        out.append(np.median(np.linalg.norm(H_hat - H, axis=(1, 2)) / np.linalg.norm(H)))
    return np.array(out)


def depth_samples(depth: float, f: float, b: float, sigma_px: float = 1.0, n: int = 20000,
                  rng=None) -> np.ndarray:
    """Stereo depths ``f b / (d + n_L - n_R)`` of a point at ``depth`` (m) with pixel noise
    ``sigma_px`` on both images, as triangulation sees them (samples with a disparity
    ``<= 0`` are rejected, as ``camera.triangulate`` does): (k,) metres, k <= n."""
    rng = np.random.default_rng(rng)
    d = f * b / depth + sigma_px * (rng.standard_normal(n) - rng.standard_normal(n))
    return f * b / d[d > 0]


def depth_bias(depth, f: float, b: float, sigma_px: float = 1.0):
    """Second-order mean shift of the stereo depth ``z = f b / d``, ``σ_d = √2 σ``:
    ``E[z] - z ≈ z σ_d² / d² = z³ σ_d² / (f b)²`` (a first-order, Gaussian, propagation
    predicts none; its std is ``camera.stereo_depth_std``)."""
    sigma_d = np.sqrt(2.0) * sigma_px
    return np.asarray(depth, dtype=float) ** 3 * sigma_d**2 / (f * b) ** 2


def gaussian_depth_std(depth, f: float, b: float, sigma_px: float = 1.0):
    """The std a first-order (Gaussian) propagation gives the depth (``stereo_depth_std``)."""
    return stereo_depth_std(depth, f, b, sigma_px)


@dataclass(frozen=True)
class LagSweep:
    """The fixed-lag smoother at each lag (s) on one drive, with the filter and the batch as
    references. errors: {lag: (filtering (T,), smoothed (T,))} position errors (m) after the
    ATE alignment is *not* applied (the drive starts at the true pose); ate: {lag:
    (filtering, smoothed)} m; ekf, batch: (T,) position errors, with their ATE in
    ``ate_ekf``, ``ate_batch``; t: (T,) s."""

    lags: tuple
    t: np.ndarray
    errors: dict
    ate: dict
    ekf: np.ndarray
    batch: np.ndarray
    ate_ekf: float
    ate_batch: float


def _position_error(poses, gt) -> np.ndarray:
    return np.linalg.norm(poses[:, :3, 3] - gt[:, :3, 3], axis=1)


def lag_sweep(ds, lags=(1.0, 2.0, 3.0, 5.0), config: SlamConfig | None = None,
              ekf=None, batch=None) -> LagSweep:
    """Run the smoother (no covariances) at every lag, and the EKF and the batch once (or
    take their poses ``ekf``, ``batch`` (T, 4, 4), e.g. from :func:`compare`)."""
    config = config or SlamConfig(sigma_px=float(ds.meta.get("sigma_px", 1.0)))
    gt = ds.gt_poses
    errors, ates = {}, {}
    for lag in lags:
        res = fixed_lag_smoother(ds, config, lag=float(lag), covariances=False)
        errors[float(lag)] = (_position_error(res.poses, gt),
                              _position_error(res.smoothed_poses, gt))
        ates[float(lag)] = (ate(res.poses, gt).rmse, ate(res.smoothed_poses, gt).rmse)
    ekf = run_slam(ds, config).poses if ekf is None else ekf
    batch = batch_optimum(ds, config, covariances=False).poses if batch is None else batch
    return LagSweep(tuple(float(x) for x in lags), ds.time_stamps - ds.time_stamps[0], errors,
                    ates, _position_error(ekf, gt), _position_error(batch, gt),
                    ate(ekf, gt).rmse, ate(batch, gt).rmse)
