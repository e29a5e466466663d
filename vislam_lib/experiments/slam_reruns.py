"""SLAM re-run with other parameters, for the widgets of lessons 04 and 06.

- :func:`rerun_slam` (a :class:`SlamRerun`): the joint EKF under another pixel noise V and
  motion noise W, scaled from the dataset's own (:func:`scaled_noise`), with its ATE and
  that of dead reckoning (:func:`dead_reckoning_from_truth`); :func:`position_errors` is the
  error per step the lesson 04 widget draws;
- :func:`rerun_bias_filter` (a :class:`BiasRerun`): the filter with a gyro-bias state of a
  given random walk and prior (lesson 06).

Functions import the filter when called, so that a test can replace ``core.slam.run_slam``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..core.metrics import ate

__all__ = ["SlamRerun", "scaled_noise", "dead_reckoning_from_truth", "position_errors",
           "rerun_slam", "BiasRerun", "rerun_bias_filter"]


@dataclass
class SlamRerun:
    """One SLAM re-run for the widget: ``result`` (SlamResult), ``dead_reckoning`` (T, 4, 4),
    ``config`` (the SlamConfig used), ``ate_slam`` and ``ate_dead_reckoning`` (m, SE(3)-aligned
    RMSE against ground truth), ``seconds`` (wall time of the filter)."""

    result: object
    dead_reckoning: np.ndarray
    config: object
    ate_slam: float
    ate_dead_reckoning: float
    seconds: float

    @property
    def mean_nis(self) -> float:
        """The mean NIS of the accepted residuals (4 if consistent; NaN without any)."""
        nis = self.result.nis
        return float(np.mean(nis)) if len(nis) else float("nan")


def scaled_noise(ds, v_scale: float = 1.0, w_scale: float = 1.0) -> tuple[float, float]:
    """``(σ_v, σ_ω)``: the dataset's own velocity noise (``slam.default_noise``) times
    ``v_scale`` and ``w_scale``."""
    from ..core.slam import default_noise

    sv, sw = default_noise(ds)
    return v_scale * sv, w_scale * sw


def dead_reckoning_from_truth(ds) -> np.ndarray:
    """Dead reckoning (T, 4, 4) of the dataset's velocities from its true first pose."""
    from ..core.predict import dead_reckoning

    dr, _ = dead_reckoning(ds.twists, ds.tau, T0=ds.gt_poses[0])
    return dr


def position_errors(poses, gt) -> np.ndarray:
    """(T,) distance (m) between the positions of ``poses`` and ``gt`` (T, 4, 4), no
    alignment (both start at the true pose)."""
    return np.linalg.norm(np.asarray(poses)[:, :3, 3] - np.asarray(gt)[:, :3, 3], axis=1)


def rerun_slam(ds, sigma_px: float = 1.0, v_scale: float = 1.0, w_scale: float = 1.0
               ) -> SlamRerun:
    """Run the joint EKF on ``ds`` (with ground truth) with the pixel noise ``V = σ_px² I``
    and the motion noise ``W = τ² diag(σ_v², σ_ω²)``, where ``σ_v = v_scale · σ_v⁰`` and
    ``σ_ω = w_scale · σ_ω⁰`` scale the dataset's own values (``slam.default_noise``).
    Raises ``FilterHealthError`` when the filter breaks down."""
    from ..core.slam import SlamConfig, run_slam

    if ds.gt_poses is None:
        raise ValueError("rerun_slam: the dataset has no ground truth to compare with")
    for name, x in (("sigma_px", sigma_px), ("v_scale", v_scale), ("w_scale", w_scale)):
        if not (np.isfinite(x) and x > 0):
            raise ValueError(f"rerun_slam: {name} must be a finite number > 0, got {x}")
    sv, sw = scaled_noise(ds, v_scale, w_scale)
    config = SlamConfig(sigma_px=float(sigma_px), sigma_v=sv, sigma_w=sw)
    t0 = time.perf_counter()
    res = run_slam(ds, config)
    seconds = time.perf_counter() - t0
    dr = dead_reckoning_from_truth(ds)
    return SlamRerun(res, dr, config, ate(res.poses, ds.gt_poses).rmse,
                     ate(dr, ds.gt_poses).rmse, seconds)


@dataclass
class BiasRerun:
    """One run of the filter with a gyro-bias state: ``result`` (SlamResult, with
    ``gyro_bias`` and ``gyro_bias_std``), ``config``, ``gate_accept_share`` (the share of the
    tested observations the gate accepted) and ``ate`` (m, against ground truth; None
    without it)."""

    result: object
    config: object
    gate_accept_share: float
    ate: float | None


def rerun_bias_filter(ds, bias_walk: float = 1e-4, bias_prior_std: float = 0.015,
                      sigma_px: float | None = None) -> BiasRerun:
    """Run SLAM with a gyro-bias state (random walk ``bias_walk`` rad/s/√s, prior std
    ``bias_prior_std`` rad/s, no pose prior) on ``ds``, with ``sigma_px`` (default: the
    simulator's value in ``ds.meta``, else 1 px). Raises ``FilterHealthError`` (an
    ArithmeticError) when the filter breaks down."""
    from ..core.slam import SlamConfig, run_slam

    sigma_px = float(ds.meta.get("sigma_px", 1.0)) if sigma_px is None else sigma_px
    cfg = SlamConfig(sigma_px=sigma_px, prior_std=0.0, gyro_bias=True,
                     bias_prior_std=float(bias_prior_std), bias_walk=float(bias_walk))
    r = run_slam(ds, cfg)
    tested = r.stats["accepted"] + r.stats["rejected_gate"]
    share = r.stats["accepted"] / max(tested, 1)
    err = ate(r.poses, ds.gt_poses).rmse if ds.gt_poses is not None else None
    return BiasRerun(r, cfg, share, err)
