"""Diagnose the motion model of a drive from its stereo observations.

The report's model drives the IMU pose with the measured twist, ``T_{k+1} = T_k exp(τ_k u_k^)``
(``u = [v; ω]``, right perturbation). On the course's real data this model is inconsistent
with the camera (CONTRIBUTING.md §7). This package measures how:

1. :func:`frame_pairs` — every landmark seen at two consecutive steps (and the steps whose
   observations are exact copies of the step before: :meth:`FramePairs.repeated`);
2. :func:`visual_odometry` — for every step the relative IMU pose ``ΔT_k = T_k⁻¹ T_{k+1}``
   from stereo alone (a two-view bundle adjustment of all steps at once, optionally with a
   global disparity offset of the stereo pair);
3. :func:`fit_motion_model` — a robust least-squares fit over the whole drive of the
   parameters of a :class:`MotionModel` (gyro bias, a rotation between the frames of ω and v,
   a velocity scale, a time offset, a residual extrinsic rotation) to the visual twists, with
   1σ from the Jacobian and from a block bootstrap over steps; :func:`fit_reprojection` fits
   the same parameters to the frame-to-frame reprojection error directly;
4. :func:`fit_level_drift` — a check that needs no camera: a car's roll and pitch stay
   within a few degrees, so the integrated ω_x, ω_y must not drift.

:func:`reprojection_errors` and :func:`dead_reckon` judge any model by the median
frame-to-frame reprojection error and the dead-reckoned altitude range (with
:func:`vislam_lib.core.metrics.altitude_ranges`); the Jacobian a filter with a gyro-bias state
needs is :func:`vislam_lib.core.predict.gyro_bias_jacobian`.

:func:`diagnose` (module ``report``) runs all of it on one file and gives a
:class:`Diagnosis`: each quantity with its 1σ and a verdict, significant or not;
:func:`vislam_lib.experiments.corrections.measured_model` turns it into corrections and a filter.

The modules: ``motion`` (the model and the twists it gives), ``pairs`` (frame pairs and
reprojection), ``odometry`` (visual odometry), ``fits`` (the model fits and their robust
solver), ``level`` (the level-drift check), ``report`` (the diagnosis of a file).

The measurement model the parameters describe (every frame is the IMU frame the extrinsic
defines; "true" is what moves the camera)::

    ω_meas(t) = R_e R ω(t - δt) + b,   v_meas(t) = s R_e v(t - δt),

with ``R = exp(omega_rotation^)`` (the gyro frame is rotated from the velocity frame),
``R_e = exp(extrinsic_rotation^)`` (both velocity frames are rotated from the frame the
extrinsic gives, i.e. a residual extrinsic rotation), ``b = gyro_bias`` in the gyro's own
frame, ``s = velocity_scale`` and ``δt = time_offset``. The corrected twist that drives
``t_k -> t_{k+1}`` inverts it::

    ω = Rᵀ R_eᵀ (ω_meas(t_k + δt) - b),   v = R_eᵀ v_meas(t_k + δt) / s,

with ``u_meas(t_k + δt) ≈ u_{k+j} + δt u̇_{k+j}`` (``j = sample_shift``, an integer shift of
the samples; ``u̇`` a smoothed derivative). With noisy velocities the fitted δt is shrunk
towards 0 a little (noise in u̇): the simulated tests recover an injected offset within 2σ
when σ_v ≈ 0.05 m/s; the real 03 changes fast enough for this not to matter.
:func:`vislam_lib.data.sim.simulate` with ``Faults(time_offset=a)`` samples the velocities at
``t + a``, which this model recovers as ``δt = -a``. The default :class:`MotionModel` is
the report's model.
"""

from .fits import ModelFit, fit_motion_model, fit_reprojection
from .level import fit_level_drift
from .motion import (
    PARAMETERS,
    MotionModel,
    compose_steps,
    corrected_twists,
    dead_reckon,
    relative_poses,
)
from .odometry import VisualOdometry, span_errors, visual_odometry, with_disparity_offset
from .pairs import ALL_POINTS, FramePairs, frame_pairs, reprojection_errors
from .report import Diagnosis, Quantity, diagnose

__all__ = [
    "MotionModel",
    "PARAMETERS",
    "ALL_POINTS",
    "FramePairs",
    "frame_pairs",
    "VisualOdometry",
    "visual_odometry",
    "with_disparity_offset",
    "corrected_twists",
    "relative_poses",
    "reprojection_errors",
    "dead_reckon",
    "compose_steps",
    "span_errors",
    "ModelFit",
    "fit_motion_model",
    "fit_reprojection",
    "fit_level_drift",
    "Diagnosis",
    "Quantity",
    "diagnose",
]
