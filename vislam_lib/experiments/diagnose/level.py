"""A check of the gyro that needs no camera: a car's roll and pitch stay within a few
degrees, so the integrated ω_x, ω_y must not drift (:func:`fit_level_drift`)."""

from __future__ import annotations

import numpy as np

from ...data import Dataset

__all__ = ["fit_level_drift"]


def fit_level_drift(ds: Dataset) -> dict:
    """A camera-free estimate of the gyro's x/y bias and tilt, from the fact that a car's
    roll and pitch stay within a few degrees.

    With ``ω_meas ≈ ω + r × ω + b`` and ω mostly yaw, the integrated rates are
    ``∫ω_x = φ + r_y ψ + b_x t`` and ``∫ω_y = θ - r_x ψ + b_y t`` (ψ = ∫ω_z); a least-squares
    fit with the roll φ and pitch θ as the residual gives b_x, b_y, r_x, r_y. Returns a dict
    with ``gyro_bias_xy`` (2,), ``omega_rotation_xy`` (2,) and ``residual_range`` (2,) rad, the
    attitude excursion left unexplained (a bound on φ, θ; a bias error of δb leaves a
    residual ramp of δb·T)."""
    t = ds.time_stamps - ds.time_stamps[0]
    w = ds.angular_velocity
    cum = np.concatenate([np.zeros((1, 3)), np.cumsum(w[:-1] * ds.tau[:, None], axis=0)])
    A = np.c_[cum[:, 2], t, np.ones(len(t))]
    cx, *_ = np.linalg.lstsq(A, cum[:, 0], rcond=None)
    cy, *_ = np.linalg.lstsq(A, cum[:, 1], rcond=None)
    res = np.stack([cum[:, 0] - A @ cx, cum[:, 1] - A @ cy])
    return {"gyro_bias_xy": np.array([cx[1], cy[1]]),
            "omega_rotation_xy": np.array([-cy[0], cx[0]]),
            "residual_range": np.ptp(res, axis=1)}
