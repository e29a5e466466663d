"""The fixed-lag smoother: the filter's factors, a window of recent variables, relinearized.

GTSAM's ``IncrementalFixedLagSmoother`` (iSAM2 inside) receives each step's factors
(:class:`~.graph.DriveGraph`) as they arrive. A variable older than ``lag`` seconds (a pose
by its time stamp, a landmark by its last sighting) is marginalized: its information stays
as a linear prior on its neighbours, never relinearized again, as in a filter. Inside the
window every factor is relinearized when its variables move, which a filter cannot do.

At each step the smoother reports the estimate of the newest pose X_t and its marginal
covariance: the *filtering* estimate, causal like the EKF's. A pose's last estimate before
it leaves the window is its *smoothed* (fixed-lag) estimate.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import gtsam
import numpy as np

from ..core.errors import FilterHealthError, InputError
from ..core.slam import SlamConfig, SlamResult
from .graph import DriveGraph, L, X, reprojection_errors, to_our_cov

__all__ = ["SmootherResult", "fixed_lag_smoother", "check_lag"]


@dataclass
class SmootherResult(SlamResult):
    """A :class:`SlamResult` whose ``poses``/``pose_covs`` are the filtering estimates (X_t
    when it was the newest), plus ``smoothed_poses`` (T, 4, 4): each pose's last estimate in
    the window (the whole window's at the end). ``landmarks`` are each landmark's last
    estimate. ``stats["lag_s"]`` is the lag (s)."""

    smoothed_poses: np.ndarray | None = None


def check_lag(lag) -> float:
    """The lag in seconds, a finite number > 0 (None: keep everything, ``inf``)."""
    if lag is None:
        return math.inf
    ok = isinstance(lag, int | float | np.integer | np.floating) and not isinstance(lag, bool)
    if not ok or not lag > 0 or math.isnan(lag):
        raise InputError(f"the smoother's lag must be a number of seconds > 0 (or None for no "
                         f"marginalization), got {lag!r}")
    return float(lag)


def _smoother(lag: float, relinearize_threshold: float):
    """iSAM2 (Cholesky). Short lags are fragile, measured on simulated drives: at 0.3 s
    (1000 steps, seed 0) and 0.5 s (120 steps, seed 1) its marginalization met an
    "indeterminate linear system" (GTSAM's BatchFixedLagSmoother too, at 0.3 s); with QR
    instead of Cholesky the 0.5 s run did not stop but diverged (ATE 7.3 m). A failure is
    raised as a FilterHealthError, never returned."""
    params = gtsam.ISAM2Params()
    params.setRelinearizeThreshold(relinearize_threshold)
    params.relinearizeSkip = 1
    return gtsam.IncrementalFixedLagSmoother(min(lag, 1e12), params)


def gtsam_message(err: Exception) -> str:
    """GTSAM's multi-line exception text as one line: its first sentence."""
    text = " ".join(str(err).split())
    return text.split(". ")[0].rstrip(".")


def fixed_lag_smoother(ds, config: SlamConfig | None = None, *, lag: float | None = 1.0,
                       T0=None, covariances: bool = True, iterations: int = 1,
                       relinearize_threshold: float = 1e-3,
                       progress=None) -> SmootherResult:
    """Run the fixed-lag smoother over ``ds`` with the noise of ``config`` (the filter's).

    lag: window length in seconds of the drive's time stamps (None: never marginalize, a
    full iSAM2 smoother); iterations: iSAM2 updates per step (each relinearizes what moved
    more than ``relinearize_threshold`` and solves once); covariances: the marginal
    covariance of the newest pose at each step (else NaN). The initial value of X_t is the
    estimate of X_{t-1} moved by the twist; a new landmark is triangulated from it."""
    config = config or SlamConfig()
    lag = check_lag(lag)
    builder = DriveGraph(ds, config)
    T, M = ds.n_steps, ds.n_landmarks
    if T0 is None:
        T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
    smoother = _smoother(lag, relinearize_threshold)
    stamps = ds.time_stamps - ds.time_stamps[0]
    poses, covs = np.empty((T, 4, 4)), np.full((T, 6, 6), np.nan)
    smoothed, landmarks = np.empty((T, 4, 4)), np.full((M, 3), np.nan)
    sizes = np.empty(T, dtype=np.intp)
    n_stereo = 0
    steps = range(T) if progress is None else progress(range(T))
    start = time.perf_counter()
    guess = np.asarray(T0, dtype=float)
    for t in steps:
        sf = builder.step(t, guess)
        n_stereo += sf.n_stereo
        ts = gtsam.FixedLagSmootherKeyTimestampMap()
        for key in dict.fromkeys(sf.keys):
            ts.insert((key, float(stamps[t])))
        try:
            smoother.update(sf.graph, sf.values, ts)
            for _ in range(iterations - 1):
                smoother.update()
            est = smoother.calculateEstimate()
            if covariances:
                covs[t] = to_our_cov(smoother.marginalCovariance(X(t)))
        except RuntimeError as err:  # indeterminant system, a key marginalized too early
            raise FilterHealthError(f"smoother, step {t}: {gtsam_message(err)}") from err
        poses[t] = est.atPose3(X(t)).matrix()
        _read_window(est, smoothed, landmarks)
        sizes[t] = est.dim()
        if t + 1 < T:
            guess = poses[t] @ builder.motion[t]
    runtime = time.perf_counter() - start
    known = builder.known
    stats = dict(observations=ds.n_observations, accepted=n_stereo, rejected_gate=0,
                 rejected_geometry=ds.n_observations - n_stereo, initialized=int(known.sum()),
                 marginalized=0, reinitialized=0, runtime_s=runtime, steps=T,
                 max_state=int(sizes.max()), lag_s=lag, iterations=iterations)
    return SmootherResult(
        poses=poses, pose_covs=covs, landmarks=landmarks,
        landmark_covs=np.full((M, 3, 3), np.nan), initialized=known.copy(), nis=np.zeros(0),
        reprojection=reprojection_errors(ds, poses, landmarks, known), state_size=sizes,
        stats=stats, smoothed_poses=smoothed)


def _read_window(est: gtsam.Values, poses, landmarks) -> None:
    """Copy every pose and landmark in the smoother's window into ``poses``/``landmarks``."""
    for key in est.keys():
        sym = gtsam.Symbol(key)
        if sym.chr() == ord("x"):
            poses[sym.index()] = est.atPose3(key).matrix()
        else:
            landmarks[sym.index()] = est.atPoint3(L(sym.index()))
