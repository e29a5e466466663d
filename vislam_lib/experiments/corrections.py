"""A file's own measured model: the corrections its diagnosis found significant, and the filter.

:func:`vislam_lib.experiments.diagnose.diagnose` measures on one file what the report's model
misses (``benchmarks/real_data_diagnosis.py`` prints the evidence for the real 03,
CONTRIBUTING.md §7 sums it up). :func:`measured_model` turns a :class:`Diagnosis` into

- :class:`Corrections`, the data fixes found significant (repeated frames dropped or held, the
  velocity sample shift and time offset, the gyro bias's mean, an ω rotation, a velocity
  scale, a residual extrinsic rotation, the disparity offset), applied by
  :meth:`Corrections.apply` (:func:`correct_course_data`);
- the :class:`SlamConfig` of the measured noise levels, with a gyro-bias state when the bias
  is significant: its prior mean is the fit's (taken off ω in the data, which is the same
  thing) and its prior std the fit's 1σ.

Every value comes from the file; nothing measured on one file is a default here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..core.slam import SlamConfig
from ..data import Dataset
from .diagnose import (
    PARAMETERS,
    Diagnosis,
    MotionModel,
    corrected_twists,
    frame_pairs,
    with_disparity_offset,
)

__all__ = ["REPEATED", "repeated_steps", "correct_course_data", "Corrections", "measured_model",
           "heavy_tailed"]


def repeated_steps(ds: Dataset) -> np.ndarray:
    """(T,) bool: True at step t when every landmark seen at t-1 and t has exactly the pixels
    of t-1 (a repeated camera frame)."""
    rep = np.zeros(ds.n_steps, dtype=bool)
    rep[1:] = frame_pairs(ds, limits=None).repeated()
    return rep


REPEATED = ("keep", "drop", "hold")


def correct_course_data(ds: Dataset, *, model: MotionModel, disparity_offset: float,
                        repeated: str, zero_lateral: bool = False) -> Dataset:
    """A copy of a course Dataset with the given corrections (every value explicit):

    - ``model``: the twist that drives step k -> k+1 is ``corrected_twists(ds, model)`` (its
      sample shift, time offset, gyro bias, rotations and velocity scale);
    - ``repeated``: at a repeated frame (step t repeats t-1) "drop" drops the stale copy of
      the observations at t, "hold" also holds the IMU still (twist t-1 -> t set to 0: the
      camera stood still), "keep" changes nothing;
    - ``disparity_offset`` (px): ``uR ← uR - c``, so that every disparity grows by c;
    - ``zero_lateral``: v_y = v_z = 0 (IMU frame: y left, z up; a car does not slide).

    The time stamps and landmark numbering are unchanged, so results line up with the raw
    file step for step."""
    if repeated not in REPEATED:
        raise ValueError(f"correct_course_data: repeated must be one of {REPEATED}, got "
                         f"{repeated!r}")
    out = with_disparity_offset(ds, disparity_offset) if disparity_offset else ds
    u = corrected_twists(out, model)  # (T-1, 6)
    rep = repeated_steps(ds) if repeated != "keep" else np.zeros(ds.n_steps, dtype=bool)
    if repeated == "hold":
        u[rep[1:]] = 0.0
    if zero_lateral:
        u[:, 1:3] = 0.0
    twists = np.concatenate([u, ds.twists[-1:]], axis=0)
    keep = ~rep[out.obs_step]
    meta = {**out.meta, "corrections": {"model": _model_dict(model),
                                        "repeated": repeated,
                                        "repeated_steps": int(rep.sum()),
                                        "zero_lateral": bool(zero_lateral),
                                        "disparity_offset": float(disparity_offset)}}
    return replace(out, linear_velocity=twists[:, :3].copy(),
                   angular_velocity=twists[:, 3:].copy(), obs_step=out.obs_step[keep],
                   obs_landmark=out.obs_landmark[keep], obs_z=out.obs_z[keep],
                   gt_outlier=None if out.gt_outlier is None else out.gt_outlier[keep],
                   meta=meta, name=f"{ds.name}-corrected")


def _model_dict(model: MotionModel) -> dict:
    return {k: (v.tolist() if v.size > 1 else float(v[0])) for k, v in model.as_dict().items()}


@dataclass
class Corrections:
    """The data fixes of one file: a :class:`MotionModel` of the twists, the disparity offset
    (px), what to do at repeated frames (``drop_repeated``: drop their stale observations;
    ``hold_repeated``: also hold the pose still there, which implies the drop), and one line
    per applied fix (``applied``; empty: the file is used as it is)."""

    model: MotionModel = field(default_factory=MotionModel)
    disparity_offset: float = 0.0
    hold_repeated: bool = False
    drop_repeated: bool = False
    applied: list = field(default_factory=list)

    @property
    def any(self) -> bool:
        return bool(self.applied)

    @property
    def repeated(self) -> str:
        """The ``repeated`` argument of :func:`correct_course_data`: "hold", "drop" or "keep"."""
        return "hold" if self.hold_repeated else "drop" if self.drop_repeated else "keep"

    def apply(self, ds: Dataset) -> Dataset:
        """``ds`` with these fixes (itself when there are none)."""
        if not self.any:
            return ds
        return correct_course_data(ds, model=self.model, disparity_offset=self.disparity_offset,
                                   repeated=self.repeated)

    def as_dict(self) -> dict:
        return {"model": _model_dict(self.model), "disparity_offset": self.disparity_offset,
                "repeated": self.repeated, "applied": list(self.applied)}


def measured_model(d: Diagnosis, **overrides) -> tuple[Corrections, SlamConfig]:
    """The corrections a diagnosis found significant and the filter of its measured noise.

    Applied, each only when significant: the repeated frames (dropped, and the pose held still
    there when the camera stood still, :attr:`Diagnosis.repeated_still`), the sample shift
    and the time offset, the gyro bias (its mean taken off ω; a bias state with the fit's 1σ
    as prior std, on when the bias or its drift is significant), the ω rotation, the velocity
    scale, the residual extrinsic rotation and the disparity offset. The filter: σ_px the
    scale whose 95 % gate holds 95 % of the residuals (``sigma_px_gate``; the robust core
    scale ``sigma_px`` when ``robust`` is among the overrides: a robust update weighs the
    tail itself; a Student-t update is chosen when the pixels are heavy-tailed,
    :func:`heavy_tailed`), and σ_v, σ_ω as the rms of the three measured components. The
    bias random walk:
    from the change between the quarters of the drive when it drifts
    (``q² = mean((Δb² - σ₁² - σ₂²)/Δt)``), else ``σ_b / √D`` (the bias may move by its 1σ over
    the drive). ``overrides`` go to the SlamConfig (e.g. ``max_age``)."""
    kw, lines = {}, []
    q = d.quantities()
    if d.sample_shift.significant:
        kw["sample_shift"] = int(d.sample_shift.value[0])
        lines.append(f"velocity sample k{kw['sample_shift']:+d} drives step k -> k+1")
    for name, what, unit in (("time_offset", "time offset", "s"),
                             ("gyro_bias", "gyro bias taken off ω", "rad/s"),
                             ("omega_rotation", "ω rotated into v's frame by", "rad"),
                             ("velocity_scale", "velocity scale", ""),
                             ("extrinsic_rotation", "residual extrinsic rotation", "rad")):
        if q[name].significant:
            kw[name] = _parameter(name, q[name].value)
            lines.append(f"{what} {_vec(q[name].value)} ± {_vec(q[name].sigma, '')} {unit}"
                         .rstrip())
    repeated = "keep"
    if d.repeated_frames.significant:
        repeated = "hold" if d.repeated_still else "drop"
        lines.append(f"{len(d.repeated_steps)} repeated frames: " + (
            "the pose held still there and the stale observations dropped (the camera stood "
            f"still: motion ratio {d.repeated_motion.value[0]:.2f})" if repeated == "hold" else
            "the stale observations dropped (the camera moved: motion ratio "
            f"{d.repeated_motion.value[0]:.2f})"))
    c = d.disparity_offset
    if c.significant:
        lines.append(f"disparity offset {c.value[0]:+.3f} ± {c.sigma[0]:.3f} px")
    corr = Corrections(model=MotionModel(**kw), disparity_offset=float(c.value[0])
                       if c.significant else 0.0,
                       hold_repeated=repeated == "hold", drop_repeated=repeated == "drop",
                       applied=lines)
    if "robust" not in overrides and heavy_tailed(d):
        overrides = {**overrides, "robust": "student-t"}
        lines.append(f"heavy-tailed pixels (the gate needs σ_px {d.sigma_px_gate.value[0]:.3g}, "
                     f"their core scale is {d.sigma_px.value[0]:.3g} px): a Student-t update")
    # a Gaussian filter gets the σ_px its gate needs, a robust one the core scale
    s_px = d.sigma_px if overrides.get("robust") else d.sigma_px_gate
    cfg = dict(sigma_px=float(s_px.value[0]), sigma_v=_rms(d.sigma_v.value),
               sigma_w=_rms(d.sigma_w.value))
    if d.gyro_bias.significant or d.gyro_bias_drift.significant:
        cfg.update(gyro_bias=True, bias_prior_std=_rms(d.gyro_bias.sigma),
                   bias_walk=_bias_walk(d))
    return corr, SlamConfig(**{**cfg, **overrides})


def heavy_tailed(d: Diagnosis) -> bool:
    """Are the pixel residuals heavier-tailed than a Gaussian? For a Gaussian the scale whose
    95 % gate holds 95 % of them (``sigma_px_gate``) equals their median scale
    (``sigma_px``); heavy tails make it larger. The verdict of the diagnosis's other
    quantities: beyond 3σ of the difference, and by more than a tenth of the scale."""
    g, m = d.sigma_px_gate, d.sigma_px
    diff = g.value[0] - m.value[0]
    return bool(diff > 3 * np.hypot(g.sigma[0], m.sigma[0]) and diff > 0.1 * m.value[0])


def _parameter(name, value):
    comps = PARAMETERS[name]
    if comps is None:
        return float(value[0])
    vec = np.zeros(3)
    vec[list(comps)] = value
    return tuple(float(x) for x in vec)


def _bias_walk(d: Diagnosis) -> float:
    if not d.gyro_bias_drift.significant:
        return float(_rms(d.gyro_bias.sigma) / np.sqrt(d.duration))
    b, s = np.asarray(d.bias_quarters), np.asarray(d.bias_quarters_sigma)
    dt = d.duration / len(b)
    q2 = (np.diff(b, axis=0) ** 2 - s[1:] ** 2 - s[:-1] ** 2) / dt
    return float(np.sqrt(max(np.mean(q2), 0.0))) or _rms(d.gyro_bias.sigma) / np.sqrt(d.duration)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def _vec(x, sign="+") -> str:
    x = [f"{v:{sign}.4g}" for v in x]
    return x[0] if len(x) == 1 else "(" + ", ".join(x) + ")"

