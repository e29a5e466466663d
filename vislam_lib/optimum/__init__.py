"""The optimum a filter approximates, with GTSAM (the only room that imports it).

:mod:`.graph` states the filter's model as a factor graph (prior, IMU-twist between
factors, stereo factors, all noise from one ``SlamConfig``); :func:`batch_optimum` solves the
whole drive at once (Levenberg–Marquardt); :func:`fixed_lag_smoother` keeps a window of
recent poses and landmarks (GTSAM's incremental fixed-lag smoother, iSAM2 inside) and
reports, at each step, the estimate of the newest pose: causal, like the filter. Both
return a ``SlamResult``, so metrics and the command line treat them as they treat the filter.
"""

from .batch import INITS, batch_optimum, build_batch_graph, pose_marginals, read_estimate
from .graph import (
           PERM,
           DriveGraph,
           reprojection_errors,
           stereo_noise_sigmas,
           to_gtsam_cov,
           to_our_cov,
)
from .smoother import SmootherResult, check_lag, fixed_lag_smoother

__all__ = ["INITS", "batch_optimum", "build_batch_graph", "pose_marginals", "read_estimate",
           "DriveGraph", "PERM", "reprojection_errors", "stereo_noise_sigmas", "to_gtsam_cov",
           "to_our_cov", "SmootherResult", "check_lag", "fixed_lag_smoother"]
