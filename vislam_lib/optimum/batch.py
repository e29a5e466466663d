"""The batch optimum: every pose and landmark of a drive at once, by Levenberg–Marquardt.

A full stereo bundle adjustment with IMU-twist between factors (:mod:`.graph`), solved by
GTSAM's ``LevenbergMarquardtOptimizer``. It uses the future as well as the past, so it is
the reference a filter is measured against (CONTRIBUTING.md §8).

Where LM starts matters. From dead reckoning and first-sighting triangulation
(``init="dead-reckoning"``) it stalls: on a 1000-step simulated drive (seed 0) at an ATE of
32.9 m, worse than dead reckoning. Measured on a 250-step drive (seed 7): early steps push
some landmarks behind a camera, where GTSAM's stereo factor has a constant error and a zero
Jacobian, so they never come back (20 such factors held 99.9 % of the final cost). So by
default (``init="msckf"``) it starts from the invariant MSCKF's poses and its multi-view
triangulations (:func:`~vislam_lib.core.slam.run_msckf`): a start within a few tenths of a
metre of the optimum, after which LM converges in a few iterations. The alternative
(``init="smoother"``) starts from a fixed-lag smoother's pass over the drive
(:func:`~.smoother.fixed_lag_smoother`, lag ``init_lags[0]`` s), the standard incremental
initialization; where the smoother breaks down (GTSAM met an indeterminate system at 1 s on
a 1000-step drive, seed 4, step 502, and went through at 2 s), the next lag of ``init_lags``
is tried; where all fail (the real 03, step 124), LM starts from dead reckoning. On
1000-step default drives both starts reach the same optimum (seeds 3 and 4: ATE 0.483 and
0.617 m, the same final cost to 0.1), the MSCKF start without the smoother's fallbacks.
``stats["init"]`` says which start, and why.
"""

from __future__ import annotations

import time

import gtsam
import numpy as np

from ..core.errors import FilterHealthError, InputError
from ..core.predict import dead_reckoning
from ..core.slam import SlamConfig, SlamResult, run_msckf
from .graph import DriveGraph, L, X, camera_points, reprojection_errors, to_our_cov
from .smoother import fixed_lag_smoother, gtsam_message

__all__ = ["INITS", "batch_optimum", "build_batch_graph", "read_estimate", "pose_marginals"]

INITS = ("msckf", "smoother", "dead-reckoning")


def build_batch_graph(ds, config: SlamConfig | None = None, guess=None, T0=None):
    """The whole drive's graph, its initial values and its :class:`DriveGraph` (which
    landmarks entered). Poses start at ``guess`` (T, 4, 4) (default: dead reckoning from
    T0); each landmark is triangulated from the guess at its first accepted sighting."""
    builder = DriveGraph(ds, config)
    if guess is None:
        if T0 is None:
            T0 = ds.gt_poses[0] if ds.gt_poses is not None else np.eye(4)
        guess, _ = dead_reckoning(builder.twists, builder.tau, T0=T0)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    for t in range(ds.n_steps):
        sf = builder.step(t, guess[t])
        graph.push_back(sf.graph)
        values.insert(sf.values)
    return graph, values, builder


def read_estimate(values: gtsam.Values, n_steps: int, known) -> tuple[np.ndarray, np.ndarray]:
    """Poses (T, 4, 4) and landmarks (M, 3) (NaN where ``known`` is False) from ``values``."""
    poses = np.stack([values.atPose3(X(t)).matrix() for t in range(n_steps)])
    lm = np.full((len(known), 3), np.nan)
    for j in np.flatnonzero(known):
        lm[j] = values.atPoint3(L(int(j)))
    return poses, lm


def pose_marginals(graph, values, n_steps: int) -> np.ndarray:
    """(T, 6, 6) marginal covariance of each pose at ``values``, our (v, ω) order, right
    perturbation (GTSAM's ``Marginals``)."""
    marginals = gtsam.Marginals(graph, values)
    return np.stack([to_our_cov(marginals.marginalCovariance(X(t))) for t in range(n_steps)])


def batch_optimum(ds, config: SlamConfig | None = None, *, T0=None, init: str = "msckf",
                  init_lags=(1.0, 2.0, 4.0), covariances: bool = True, max_iterations: int = 100,
                  relative_tol: float = 1e-6, absolute_tol: float = 1e-6) -> SlamResult:
    """Optimize the whole drive of ``ds`` with the noise of ``config`` (the filter's).

    Returns a :class:`SlamResult`: poses (T, 4, 4), pose_covs (T, 6, 6) from the marginals
    (NaN with ``covariances=False``), landmarks (M, 3) (NaN if never triangulated),
    landmark_covs NaN (not computed), reprojection (post-optimization pixel error of each
    used observation), and in ``stats``: iterations, initial and final error (``½ Σ |r|²``
    of the whitened residuals), ``cost_ratio`` (``2·error / (residuals - unknowns)``, near
    1 when the residuals are as large as the noise says), runtime_s (initialization
    included), init_s, covariance_s, covariance_note (why there are none, if the marginals
    failed) and behind_camera (used observations whose landmark ends behind the camera:
    GTSAM's stereo factor gives those a constant error and no gradient)."""
    if init not in INITS:
        raise InputError(f"batch_optimum: init must be one of {', '.join(INITS)}, got {init!r}")
    config = config or SlamConfig()
    start = time.perf_counter()
    guess = lm0 = None
    if init == "msckf":  # the filter's poses and its multi-view triangulations
        first = run_msckf(ds, config, T0=T0)
        guess, lm0 = first.poses, first.landmarks
    elif init == "smoother":
        failed = []
        for lag in init_lags:
            try:
                first = fixed_lag_smoother(ds, config, lag=lag, T0=T0, covariances=False)
            except FilterHealthError as err:
                failed.append(f"lag {lag:g} s: {err}")
                continue
            guess, lm0 = first.smoothed_poses, first.landmarks
            init = f"smoother ({lag:g} s)" + (f"; failed: {'; '.join(failed)}" if failed else "")
            break
        else:
            init = f"dead-reckoning (the smoother failed: {'; '.join(failed)})"
    init_s = time.perf_counter() - start
    graph, values, builder = build_batch_graph(ds, config, guess, T0)
    T, known = ds.n_steps, builder.known
    if lm0 is not None:  # the same landmarks enter: the limits look at the pixels only
        for j in np.flatnonzero(known & np.isfinite(lm0[:, 0])):
            values.update(L(int(j)), gtsam.Point3(lm0[j]))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(int(max_iterations))
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(absolute_tol)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    initial_error = graph.error(values)
    try:
        result = optimizer.optimize()
    except RuntimeError as err:  # GTSAM's IndeterminantLinearSystemException
        raise FilterHealthError(f"batch optimum: {gtsam_message(err)}") from err
    final_error = graph.error(result)
    runtime = time.perf_counter() - start
    poses, landmarks = read_estimate(result, T, known)
    t0 = time.perf_counter()
    pose_covs, cov_note = np.full((T, 6, 6), np.nan), None
    if covariances:
        try:
            pose_covs = pose_marginals(graph, result, T)
        except RuntimeError as err:  # e.g. a landmark left behind a camera: no information
            cov_note = f"no pose covariances: {gtsam_message(err)}"
    cov_s = time.perf_counter() - t0
    _, p_cam = camera_points(ds, poses, landmarks, known)
    n_stereo, n_lm = graph.size() - T, int(known.sum())
    dof = 3 * n_stereo - 3 * n_lm  # 6T pose unknowns against 6T prior and between rows
    stats = dict(observations=ds.n_observations, accepted=n_stereo, rejected_gate=0,
                 rejected_geometry=ds.n_observations - n_stereo, initialized=n_lm,
                 marginalized=0, reinitialized=0, iterations=int(optimizer.iterations()),
                 initial_error=float(initial_error), final_error=float(final_error),
                 cost_ratio=float(2 * final_error / dof) if dof > 0 else float("nan"),
                 runtime_s=runtime, init=init, init_s=init_s, covariance_s=cov_s,
                 covariance_note=cov_note, behind_camera=int((p_cam[:, 2] <= 0).sum()), steps=T,
                 max_state=6 * T + 3 * n_lm)
    entered = np.bincount(builder.first_seen[known], minlength=T)
    return SlamResult(
        poses=poses, pose_covs=pose_covs, landmarks=landmarks,
        landmark_covs=np.full((ds.n_landmarks, 3, 3), np.nan), initialized=known.copy(),
        nis=np.zeros(0), reprojection=reprojection_errors(ds, poses, landmarks, known),
        state_size=6 * np.arange(1, T + 1) + 3 * np.cumsum(entered), stats=stats)
