"""What the real course file 03 needs beyond the report's model, as data fixes.

:mod:`vislam_lib.experiments.diagnose` measures four faults and one unphysical input of the
real 03 from its stereo observations (``benchmarks/real_data_diagnosis.py`` prints the
evidence, CONTRIBUTING.md §7 sums it up):

A. repeated frames: at 153 of 1009 steps every tracked landmark keeps exactly the pixels of
   the step before; the camera did not move there, while the velocities say 1.3 m;
B. the velocity sample of step k+1 drives k -> k+1 (a one-sample offset);
C. a gyro bias of about -0.01 rad/s on every axis (a filter state: ``SlamConfig(gyro_bias=True)``);
D. a disparity offset of +0.389 px (a stereo calibration fault);
E. the measured sideways and vertical velocities fit the camera worse than zero does (a car
   does not slide: the non-holonomic constraint), 2.10 -> 1.94 px frame to frame.

:func:`correct_course_data` applies A, B, D and E to a Dataset; C is estimated by the filter
(:func:`real_data_config` is the filter the series runs on the real 03).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..core.slam import SlamConfig
from ..data import Dataset
from .diagnose import MotionModel, corrected_twists, frame_pairs, with_disparity_offset

__all__ = ["REAL_03_DISPARITY_OFFSET", "repeated_steps", "correct_course_data",
           "real_data_config"]

REAL_03_DISPARITY_OFFSET = 0.389  # px, measured on the real 03 (± 0.006)


def repeated_steps(ds: Dataset) -> np.ndarray:
    """(T,) bool: True at step t when every landmark seen at t-1 and t has exactly the pixels
    of t-1 (a repeated camera frame)."""
    rep = np.zeros(ds.n_steps, dtype=bool)
    rep[1:] = frame_pairs(ds, limits=None).repeated()
    return rep


def correct_course_data(ds: Dataset, sample_shift: int = 1, hold_repeated: bool = True,
                        disparity_offset: float = REAL_03_DISPARITY_OFFSET,
                        zero_lateral: bool = True) -> Dataset:
    """A copy of a course Dataset with faults A, B and D fixed:

    - ``sample_shift``: the twist that drives step k -> k+1 is the sample k + shift;
    - ``hold_repeated``: across a repeated frame (step t repeats t-1) the IMU does not move
      (twist t-1 -> t set to 0) and the stale copy of the observations at t is dropped;
    - ``disparity_offset`` (px): ``uR ← uR - c``, so that every disparity grows by c;
    - ``zero_lateral``: v_y = v_z = 0 (IMU frame: y left, z up).

    The time stamps and landmark numbering are unchanged, so results line up with the raw
    file step for step."""
    out = ds
    if disparity_offset:
        out = with_disparity_offset(out, disparity_offset)
    u = corrected_twists(out, MotionModel(sample_shift=int(sample_shift)))  # (T-1, 6)
    rep = repeated_steps(ds) if hold_repeated else np.zeros(ds.n_steps, dtype=bool)
    u[rep[1:]] = 0.0
    if zero_lateral:
        u[:, 1:3] = 0.0
    twists = np.concatenate([u, ds.twists[-1:]], axis=0)
    keep = ~rep[out.obs_step]
    meta = {**out.meta, "corrections": {"sample_shift": int(sample_shift),
                                        "repeated_steps": int(rep.sum()),
                                        "zero_lateral": bool(zero_lateral),
                                        "disparity_offset": float(disparity_offset)}}
    return replace(out, linear_velocity=twists[:, :3].copy(),
                   angular_velocity=twists[:, 3:].copy(), obs_step=out.obs_step[keep],
                   obs_landmark=out.obs_landmark[keep], obs_z=out.obs_z[keep],
                   gt_outlier=None if out.gt_outlier is None else out.gt_outlier[keep],
                   meta=meta, name=f"{ds.name}-corrected")


def real_data_config(**overrides) -> SlamConfig:
    """The joint EKF the series runs on the corrected real 03: a gyro-bias state (prior
    0.015 rad/s, random walk 5e-4 rad/s/√s), σ_v = 0.5 m/s and σ_ω = 0.014 rad/s (the
    diagnosis: the gyro's noise seen against the camera), σ_px = 1 px."""
    base = dict(sigma_px=1.0, sigma_v=0.5, sigma_w=0.014, gyro_bias=True,
                bias_prior_std=0.015, bias_walk=5e-4)
    return SlamConfig(**{**base, **overrides})
