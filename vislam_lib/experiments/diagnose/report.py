"""The diagnosis of one file: what the report's model misses, measured on that file.

API (stable; lessons, the CLI and the benchmarks use it)::

    d = diagnose(ds)              # ds: a Dataset as loaded (extrinsic already chosen)
    d.quantities()                # {name: Quantity}: value, 1σ, threshold, verdict
    d.significant()               # the names found significant
    text = d.to_json(); Diagnosis.from_json(text)   # a lossless round trip
    d.table()                     # the lines `vislam diagnose` prints

and :func:`vislam_lib.experiments.corrections.measured_model` turns a :class:`Diagnosis`
into the corrections to apply and the filter to run (``(Corrections, SlamConfig)``).

What :func:`diagnose` measures (each a :class:`Quantity` with its 1σ):

- ``repeated_frames``: steps whose every observation is an exact copy of the step before
  (count; ``steps``); exact copies are no noise, so any is significant. ``repeated_motion``:
  did the camera move across a repeated frame? The stereo motion over the two steps around it
  (t-1 -> t+1) over the twists' (median ratio): about 1 when only the image is stale (drop
  it), about 1/2 when the camera stood still for a step (hold the pose there too);
- ``sample_shift`` and ``time_offset``: which velocity sample drives step k -> k+1 (the
  integer shift j in -2..2 whose twist fit costs least, the time offset held at 0), then the
  time offset δt fitted at that shift; the offset of the velocities is ``j·τ + δt``;
- ``gyro_bias`` (3,) and ``gyro_bias_drift``: the bias from the twist fit, and the bias fitted
  in four quarters of the drive, tested for change (χ² of the quarters about their mean);
- ``omega_rotation`` (2,), ``velocity_scale``, ``extrinsic_rotation`` (2,): the other
  parameters of :class:`MotionModel`, fitted with the bias and δt in one robust fit;
- ``disparity_offset`` (px): the global offset of the right image's u
  (:func:`visual_odometry` with ``estimate_disparity_offset``);
- ``sigma_px``, ``sigma_v`` (3,), ``sigma_w`` (3,): the noise levels, from the data: σ_px from
  the robust scale of the two-view residuals of the visual odometry (each point has 8 pixels
  and 3 unknowns), σ_v, σ_ω from the robust spread of the measured twists about the visual
  twists minus the visual twists' own variance (from the odometry's information);
- ``extrinsic``: the reading of the stored extrinsic the loader chose (raw/flip/...,
  :func:`vislam_lib.data.check_extrinsic`) and the residual rotation ``extrinsic_rotation``.

The verdict (:attr:`Quantity.significant`): ``|x| > 3σ`` (σ the larger of the fit's Jacobian
and block-bootstrap 1σ: the residuals are correlated in time; for k components, ``Σ (x/σ)²``
beyond the same p = 0.0027 of χ²_k) **and** ``|x| >`` a practical
threshold derived from the file's own noise: the size at which the fault adds more than 1 %
to the error variance of what it corrupts, ``σ² + δ² > 1.01 σ²``, i.e. ``δ > 0.1 σ``, with δ
the fault's effect (rms over the drive) and σ the measured noise: of ω for a gyro bias or an ω
rotation (``|r|·rms|ω|``), of v for a velocity scale or an extrinsic rotation
(``|s-1|·rms|v|``), of either for a time offset (``|δt|·rms|u̇|``), of a disparity
(``√2 σ_px``) for the disparity offset. No constant measured on one file enters a verdict.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np
from scipy.stats import chi2
from threadpoolctl import threadpool_limits

from ...core.errors import InputError
from ...core.lie import log_se3
from ...data import Dataset
from .fits import ModelFit, fit_motion_model
from .motion import MotionModel, _u_dot, corrected_twists
from .odometry import VisualOdometry, visual_odometry
from .pairs import frame_pairs

__all__ = ["Quantity", "Diagnosis", "diagnose", "SHIFTS", "FIT_PARAMETERS"]

#: the integer sample shifts tried
SHIFTS = (-2, -1, 0, 1, 2)
#: the parameters of the one robust twist fit
FIT_PARAMETERS = ("gyro_bias", "omega_rotation", "velocity_scale", "time_offset",
                  "extrinsic_rotation")
_P3 = 0.0027  # the statistical test: p < 0.0027, |x| > 3σ for one component
GATE_P = 0.95  # the share of residuals the filter's gate keeps (metrics.nis_gate)
GROSS = 12.0  # whitened two-view residual norm beyond which the odometry counts a point for nothing
#: the practical test: a fault matters when its effect exceeds this fraction of the noise
#: of what it corrupts (it then adds more than 1 % to that error's variance)
PRACTICAL = 0.1
_QUARTERS = 4


@dataclass
class Quantity:
    """One measured quantity: value and sigma (lists, one entry per component), the practical
    threshold of each component, the verdict and the test that gave it, the unit."""

    value: list
    sigma: list
    threshold: list
    significant: bool
    unit: str
    test: str

    @classmethod
    def measured(cls, value, sigma, threshold, unit, test=None, zero=0.0) -> Quantity:
        """Significant when ``χ² = Σ ((x - zero)/σ)²`` over the k components exceeds the 3σ
        level of χ²_k (p < 0.0027: ``|x| > 3σ`` for one component) and some component is
        larger than its threshold."""
        x = np.atleast_1d(np.asarray(value, float)) - zero
        s = np.atleast_1d(np.asarray(sigma, float))
        thr = np.broadcast_to(np.atleast_1d(np.asarray(threshold, float)), x.shape)
        x2 = float(np.sum((x / s) ** 2)) if np.all(s > 0) else float("inf")
        sig = bool(x2 > chi2.isf(_P3, len(x)) and np.any(np.abs(x) > thr))
        rel = "" if zero == 0 else f" - {zero:g}"
        return cls(value=_floats(np.asarray(value, float)), sigma=_floats(s),
                   threshold=_floats(thr), significant=sig, unit=unit,
                   test=test or (f"|x{rel}| > 3σ and > threshold" if len(x) == 1 else
                                 f"χ² of (x{rel})/σ = {x2:.1f} > {chi2.isf(_P3, len(x)):.1f} "
                                 f"(3σ of χ²_{len(x)}) and some |x| > threshold"))


def _floats(a) -> list:
    return [float(x) for x in np.atleast_1d(a)]


@dataclass
class Diagnosis:
    """What :func:`diagnose` measured on one file (the module docstring lists the fields).

    name, n_steps, duration (s), tau (s, median step); extrinsic: the loader's check
    (``choice``, ``medians`` px); repeated_steps: the steps t that repeat t-1;
    shift_costs: {shift: robust cost of the bias-only twist fit}; bias_quarters: (4, 3)
    rad/s and their σ; fit_labels, fit_cov: the twist fit's components and bootstrap
    covariance; the :class:`Quantity` fields: the measurements with their verdicts."""

    name: str
    n_steps: int
    duration: float
    tau: float
    extrinsic: dict
    repeated_steps: list
    shift_costs: dict
    bias_quarters: list
    bias_quarters_sigma: list
    repeated_frames: Quantity
    sample_shift: Quantity
    time_offset: Quantity
    gyro_bias: Quantity
    gyro_bias_drift: Quantity
    omega_rotation: Quantity
    velocity_scale: Quantity
    extrinsic_rotation: Quantity
    disparity_offset: Quantity
    repeated_motion: Quantity
    sigma_px: Quantity
    sigma_px_gate: Quantity
    sigma_v: Quantity
    sigma_w: Quantity
    notes: list = field(default_factory=list)

    #: the fault quantities (a verdict matters), then the noise levels (always used)
    FAULTS = ("repeated_frames", "sample_shift", "time_offset", "gyro_bias", "gyro_bias_drift",
              "omega_rotation", "velocity_scale", "extrinsic_rotation", "disparity_offset")
    NOISE = ("repeated_motion", "sigma_px", "sigma_px_gate", "sigma_v", "sigma_w")

    def quantities(self) -> dict:
        """{name: Quantity} in the order of the table."""
        return {k: getattr(self, k) for k in (*self.FAULTS, *self.NOISE)}

    @property
    def repeated_still(self) -> bool:
        """True when the camera stood still across the repeated frames (hold the pose), False
        when only the image was stale (drop it): the motion ratio is nearer 1/2 than 1."""
        return bool(self.repeated_steps) and self.repeated_motion.value[0] < 0.75

    def significant(self) -> list:
        """The names of the faults found significant."""
        return [k for k in self.FAULTS if getattr(self, k).significant]

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """JSON-ready: an undefined number (NaN, e.g. ``repeated_motion`` without repeated
        frames) is None."""
        return _finite(asdict(self))

    def to_json(self, **kw) -> str:
        """Strict JSON (no NaN) of :meth:`to_dict`."""
        return json.dumps(self.to_dict(), allow_nan=False, **kw)

    @classmethod
    def from_json(cls, text: str) -> Diagnosis:
        """The Diagnosis :meth:`to_json` wrote; a ValueError (one line) names what is missing."""
        d = json.loads(text)
        if not isinstance(d, dict):
            raise ValueError(f"a diagnosis is a JSON object, found {type(d).__name__}")
        names = {f.name for f in fields(cls)}
        missing = sorted(names - set(d) - {"notes"})
        if missing:
            raise ValueError(f"a diagnosis needs the keys {missing} (written by vislam "
                             "diagnose FILE --json)")
        kw = {k: d[k] for k in names if k in d}
        q_names = {f.name for f in fields(Quantity)}
        for k in (*cls.FAULTS, *cls.NOISE):
            if not isinstance(kw[k], dict) or set(kw[k]) != q_names:
                raise ValueError(f"a diagnosis's '{k}' needs the keys {sorted(q_names)}")
            kw[k] = Quantity(**{a: [np.nan if x is None else x for x in b]
                                if isinstance(b, list) else b for a, b in kw[k].items()})
        kw["shift_costs"] = {int(s): float(c) for s, c in kw["shift_costs"].items()}
        return cls(**kw)

    # ------------------------------------------------------------ the table
    def table(self) -> list[str]:
        """One line per quantity: value ± σ, unit, threshold, verdict."""
        ext = self.extrinsic
        med = ", ".join(f"{k} {v:.2f} px" for k, v in ext.get("medians", {}).items()
                        if v is not None)
        lines = [f"{self.name}: {self.n_steps} steps over {self.duration:.1f} s "
                 f"(median step {self.tau:.4f} s)",
                 f"extrinsic: '{ext.get('choice', 'raw')}'" + (f" ({med})" if med else ""),
                 f"{'quantity':<20s} {'value ± 1σ':<44s} {'unit':<8s} {'threshold':<22s} "
                 "verdict"]
        for name, q in self.quantities().items():
            vals = ", ".join(_pm(v, s) for v, s in zip(q.value, q.sigma, strict=True))
            thr = ", ".join(f"{t:.2g}" for t in q.threshold)
            verdict = ("significant" if q.significant else "not significant") \
                if name in self.FAULTS else "measured"
            if name == "repeated_motion":
                verdict = ("stood still: hold" if self.repeated_still else "moved: drop") \
                    if self.repeated_steps else "no repeated frame"
            lines.append(f"{name:<20s} {vals:<44s} {q.unit:<8s} {thr:<22s} {verdict}")
        lines.append("verdict: significant when |x| > 3σ (a vector: its χ² beyond the same "
                     "p = 0.0027) and |x| > the threshold (the size whose effect is a tenth of "
                     "the measured noise's)")
        lines += [f"note: {n}" for n in self.notes]
        return lines


def _finite(x):
    """x (nested dicts and lists) with every non-finite float replaced by None."""
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _pm(v, s) -> str:
    digits = max(2, min(6, int(np.ceil(-np.log10(s))) + 1)) if s > 0 and np.isfinite(s) else 4
    if not np.isfinite(v):
        return "n/a"
    return f"{v:+.{digits}f} ± {s:.{digits}f}" if np.isfinite(s) else f"{v:+.4g}"


# ====================================================================== the measurement
def diagnose(ds: Dataset, *, bootstrap: int = 20, rng=0) -> Diagnosis:
    """Measure on ``ds`` what the report's model misses (the module docstring says what and
    how). ``bootstrap`` resamples of blocks of 25 steps give the σ of the twist fit;
    ``rng`` seeds them. Runs with one BLAS thread: its products are tall and thin (one row
    per correspondence or step), where a second thread costs more in synchronisation than it
    gives. Takes 2-3 s on a 1000-step file (the real 03, 2 cores)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _diagnose(ds, bootstrap, rng)


def _diagnose(ds: Dataset, bootstrap: int, rng) -> Diagnosis:
    """:func:`diagnose`, at whatever BLAS threads are set."""
    pairs = frame_pairs(ds)
    vo = _odometry(ds, pairs, 1.0)
    s_px, s_px_sigma = pixel_noise(vo)
    if not 1 / 3 <= s_px <= 3.0:  # the Huber threshold is in units of σ_px: solve again
        vo = _odometry(ds, pairs, s_px, D0=vo.D, iterations=3)
        s_px, s_px_sigma = pixel_noise(vo)
    s_gate, s_gate_sigma = pixel_noise(vo, GATE_P)
    tau = float(np.median(ds.tau))
    duration = ds.duration
    costs = shift_costs(ds, vo)
    shift = min(costs, key=costs.get)
    fit, val = _twist_fit(ds, vo, shift, bootstrap, rng)
    u_dot = _u_dot(ds)
    thr_dt = _time_offset_threshold(fit.noise, u_dot)
    offset = shift * tau + val["time_offset"][0]
    shift_q = Quantity.measured(offset, val["time_offset"][1], thr_dt, "s")
    if shift and not shift_q.significant:  # noise chose the shift: fit at shift 0 instead
        shift = 0
        fit, val = _twist_fit(ds, vo, shift, bootstrap, rng)
    shift_q = replace(shift_q, value=[float(shift)], sigma=[shift_q.sigma[0] / tau],
                      threshold=[thr_dt / tau], unit="samples",
                      significant=shift_q.significant and shift != 0,
                      test=f"the shift j of least cost ({min(costs, key=costs.get):+d}), kept "
                           f"when the offset |j·τ + δt| = {abs(offset) / tau:.3g} samples > 3σ "
                           "and > threshold")
    s_v, s_v_sig, s_w, s_w_sig = twist_noise(ds, vo, fit, s_px)
    u = corrected_twists(ds, fit.model)
    rms_v = float(np.sqrt(np.mean(np.sum(u[:, :3] ** 2, 1))))
    rms_w = float(np.sqrt(np.mean(np.sum(u[:, 3:] ** 2, 1))))
    sv, sw = float(np.sqrt(np.mean(np.square(s_v)))), float(np.sqrt(np.mean(np.square(s_w))))
    thr_dt = _time_offset_threshold(np.r_[s_v, s_w], u_dot)

    def comps(name):
        labs = [lab for lab in fit.labels if lab.split("[")[0] == name]
        return [val[lab][0] for lab in labs], [val[lab][1] for lab in labs]

    b, b_sig = comps("gyro_bias")
    quarters, q_sig, drift_q = _bias_drift(ds, vo, fit, PRACTICAL * np.array(s_w))
    rep_steps = (np.flatnonzero(vo.repeated) + 1).tolist()
    return Diagnosis(
        name=ds.name, n_steps=ds.n_steps, duration=duration, tau=tau,
        extrinsic=_extrinsic(ds), repeated_steps=rep_steps,
        shift_costs={int(k): float(v) for k, v in costs.items()},
        bias_quarters=np.asarray(quarters).tolist(), bias_quarters_sigma=np.asarray(q_sig).tolist(),
        repeated_frames=Quantity(value=[float(len(rep_steps))], sigma=[0.0], threshold=[0.0],
                                 significant=bool(rep_steps), unit="steps",
                                 test="any step whose observations all copy the step before"),
        sample_shift=shift_q,
        time_offset=Quantity.measured(*comps("time_offset"), thr_dt, "s"),
        gyro_bias=Quantity.measured(b, b_sig, PRACTICAL * np.array(s_w), "rad/s"),
        gyro_bias_drift=drift_q,
        omega_rotation=Quantity.measured(*comps("omega_rotation"), PRACTICAL * sw / rms_w,
                                         "rad"),
        velocity_scale=Quantity.measured(*comps("velocity_scale"), PRACTICAL * sv / rms_v, "",
                                         zero=1.0),
        extrinsic_rotation=Quantity.measured(*comps("extrinsic_rotation"),
                                             PRACTICAL * sv / rms_v, "rad"),
        disparity_offset=Quantity.measured(vo.disparity_offset, vo.disparity_offset_sigma,
                                           PRACTICAL * np.sqrt(2.0) * s_px, "px"),
        repeated_motion=_noise(*repeated_motion(ds, pairs, rep_steps), "",
                               "stereo / twist motion over the 2 steps around a repeated frame"),
        sigma_px=_noise(s_px, s_px_sigma, "px", "robust scale of the two-view residuals"),
        sigma_px_gate=_noise(s_gate, s_gate_sigma, "px", f"the σ whose {GATE_P:.0%} gate "
                             f"holds {GATE_P:.0%} of the two-view residuals"),
        sigma_v=_noise(s_v, s_v_sig, "m/s", "spread of v about the visual v, minus its own"),
        sigma_w=_noise(s_w, s_w_sig, "rad/s", "spread of ω about the visual ω, minus its own"),
    )


def repeated_motion(ds: Dataset, pairs, rep_steps) -> tuple[float, float]:
    """(median, its 1σ) over the repeated frames t (with t+1 not repeated) of the ratio of the
    stereo translation from t-1 to t+1 to the twists' ``|τ_{t-1} v_{t-1} + τ_t v_t|``; NaN
    without repeated frames. 1σ: ``1.25 · 1.4826 MAD / √n``."""
    rep = np.asarray(rep_steps, int)
    t = rep[(rep + 1 < ds.n_steps) & ~np.isin(rep + 1, rep)]
    if not len(t):
        return float("nan"), float("nan")
    p2 = frame_pairs(ds, gap=2)
    sel = np.isin(p2.step, t - 1)
    step = p2.step[sel]
    sub = replace(p2, step=step, landmark=p2.landmark[sel], z0=p2.z0[sel], z1=p2.z1[sel],
                  p0=p2.p0[sel], J0=p2.J0[sel],
                  starts=np.searchsorted(step, np.arange(ds.n_steps)))
    vo = visual_odometry(ds, sub)
    ok = vo.valid[t - 1]
    vis = np.linalg.norm(log_se3(vo.D[t - 1])[:, :3], axis=1)
    v, tau = ds.linear_velocity, ds.tau
    twist = np.linalg.norm(tau[t - 1, None] * v[t - 1] + tau[t, None] * v[t], axis=1)
    ratio = (vis / np.maximum(twist, 1e-9))[ok & (twist > 0)]
    if not len(ratio):
        return float("nan"), float("nan")
    med = float(np.median(ratio))
    return med, float(1.25 * 1.4826 * np.median(np.abs(ratio - med)) / np.sqrt(len(ratio)))


#: the fewest step pairs with a stereo relative pose that a diagnosis needs (and a fifth)
MIN_PAIRS = 30


def _odometry(ds: Dataset, pairs, sigma_px, D0=None, iterations=5) -> VisualOdometry:
    """The visual odometry with the disparity offset (from ``D0``, default the report's
    model), its failed pairs marked invalid; an :class:`InputError` when too few pairs
    remain to measure anything."""
    with np.errstate(all="ignore"):
        vo = visual_odometry(ds, pairs, D0=D0, sigma_px=sigma_px, iterations=iterations,
                             estimate_disparity_offset=True)
    vo.valid &= np.all(np.isfinite(vo.twist), axis=1)
    need = max(MIN_PAIRS, (ds.n_steps - 1) // 5)
    if vo.valid.sum() < need or not np.isfinite(vo.disparity_offset):
        raise InputError(f"{ds.name}: cannot diagnose the file: {int(vo.valid.sum())} of "
                         f"{ds.n_steps - 1} step pairs have a stereo relative pose (at least "
                         f"{need} needed: landmarks seen at consecutive steps, time steps "
                         f"of the order of the frame rate; the largest is "
                         f"{float(ds.tau.max()):.3g} s)")
    return vo


def _twist_fit(ds: Dataset, vo: VisualOdometry, shift: int, bootstrap: int, rng):
    """The robust twist fit of :data:`FIT_PARAMETERS` at a sample shift, and {label: (value,
    σ)} with σ the larger of the Jacobian and the bootstrap one."""
    fit = fit_motion_model(ds, vo, FIT_PARAMETERS, base=MotionModel(sample_shift=shift),
                           bootstrap=bootstrap, rng=rng)
    sigma = np.fmax(fit.sigma, np.nan_to_num(fit.sigma_boot, nan=0.0))
    return fit, {lab: (float(x), float(s)) for lab, x, s in zip(fit.labels, fit.theta, sigma,
                                                                strict=True)}


def _time_offset_threshold(noise, u_dot) -> float:
    """The practical threshold of a time offset: the δt whose effect ``δt·rms|u̇|`` is a
    tenth of the noise of v or of ω (the smaller δt of the two)."""
    rms = [float(np.sqrt(np.mean(np.sum(u_dot[:, a:a + 3] ** 2, 1)))) for a in (0, 3)]
    sig = [float(np.sqrt(np.mean(np.square(noise[a:a + 3])))) for a in (0, 3)]
    return PRACTICAL * min(s / max(r, 1e-12) for s, r in zip(sig, rms, strict=True))


def _noise(value, sigma, unit, test) -> Quantity:
    value = np.atleast_1d(value)
    return Quantity(value=_floats(value), sigma=_floats(sigma), threshold=[0.0] * len(value),
                    significant=False, unit=unit, test=test)


def _extrinsic(ds: Dataset) -> dict:
    chk = ds.meta.get("extrinsic_check", {}) or {}
    med = {k: (float(v) if v is not None and np.isfinite(v) else None)
           for k, v in (chk.get("medians") or {}).items()}
    return {"choice": chk.get("choice", "raw"), "medians": med,
            "forced": bool(chk.get("forced", False))}


# ---------------------------------------------------------------- the pieces
def pixel_noise(vo: VisualOdometry, p: float = 0.5) -> tuple[float, float]:
    """(σ_px, its 1σ) from the two-view residuals of ``vo``: each point of a pair has 8
    pixel residuals and 3 unknowns (and each pair 6 more), so its whitened squared norm is
    ``σ²/σ_vo² · χ²_ν`` with ``ν = 5 - 6/n``; σ² is the p-quantile of
    ``d² σ_vo² / χ²_ν.ppf(p)``. p = 1/2 (the median) is robust to the heavy tails of real
    pixels; p = 0.95 gives the σ whose 95 % gate holds 95 % of the residuals, the one a
    Gaussian filter with that gate needs. Both agree on Gaussian pixels. Residuals beyond
    :data:`GROSS` (the odometry's own cut: wrong associations) are left out. Its 1σ: the
    quantile's, ``√(p(1-p)/n) / f(q)`` (f the density of the scaled χ²_5 at its p-quantile)."""
    d2, nu = vo.residual_d2, vo.residual_dof
    use = np.isfinite(d2) & (nu > 0) & (d2 <= GROSS**2)
    if not use.any():
        return float("nan"), float("nan")
    nu_k, k = np.unique(nu[use], return_inverse=True)  # few distinct ν: one per pair size
    s2 = vo.sigma_px**2 * d2[use] / chi2.ppf(p, nu_k)[k]
    s = float(np.sqrt(np.quantile(s2, p)))
    x = chi2.ppf(p, 5.0)
    density = chi2.pdf(x, 5.0) * x / s**2  # of u = s² X / x at u = s²
    return s, float(np.sqrt(p * (1 - p) / use.sum()) / density / (2 * s))


def shift_costs(ds: Dataset, vo: VisualOdometry, shifts=SHIFTS) -> dict:
    """{j: cost} of the bias-only twist fit at each sample shift j, on the same steps and in
    the same units (the residual scales of shift 0), Huber at 2: the shift of least cost is
    the one whose samples move with the camera."""
    fits = {j: fit_motion_model(ds, vo, ("gyro_bias",), base=MotionModel(sample_shift=j))
            for j in shifts}
    used = np.logical_and.reduce([f.used for f in fits.values()])
    scale = fits[0].noise
    out = {}
    for j, f in fits.items():
        r = (vo.twist - corrected_twists(ds, f.model))[used] / scale
        a = np.abs(r)
        out[j] = float(np.sum(np.where(a <= 2.0, 0.5 * a**2, 2.0 * a - 2.0)))
    return out


def twist_noise(ds: Dataset, vo: VisualOdometry, fit: ModelFit, sigma_px: float):
    """σ_v (3,), its 1σ, σ_ω (3,), its 1σ: the robust spread of ``ξ_vis - u(θ)`` over the
    fit's steps, minus the variance of the visual twist itself (``σ_px² S⁻¹ / τ²``, S the
    odometry's Schur-reduced information at σ_px = 1), per component. The 1σ of a MAD scale
    over n steps is about ``1.17 σ / √n`` (0.37 efficiency)."""
    used = fit.used
    S = vo.info[used] * vo.sigma_px**2  # information at σ_px = 1
    cov = np.linalg.inv(S) * sigma_px**2 / ds.tau[used, None, None] ** 2
    var_vis = np.median(np.diagonal(cov, axis1=1, axis2=2), axis=0)
    total = fit.noise**2
    meas = np.sqrt(np.maximum(total - var_vis, 0.0))
    n = int(used.sum())
    sig = 1.17 * np.sqrt(total) / np.sqrt(n) * np.sqrt(total) / np.maximum(meas, 1e-12)
    return meas[:3], sig[:3], meas[3:], sig[3:]


def _bias_drift(ds: Dataset, vo: VisualOdometry, fit: ModelFit, thr_b):
    """The bias fitted in each quarter of the drive (every other parameter at ``fit``'s value)
    and the Quantity of its change: the largest change between quarters, significant when the
    χ² of the quarters about their weighted mean has p < 0.0027 (3σ) and the change exceeds the
    bias's threshold. The quarters' σ are the Jacobian ones scaled by the ratio bootstrap /
    Jacobian σ of the whole fit (the correlation of the residuals in time)."""
    labs = [f"gyro_bias[{i}]" for i in range(3)]
    idx = [fit.labels.index(lab) for lab in labs]
    ratio = fit.sigma_boot[idx] / fit.sigma[idx] if fit.sigma_boot.size else np.full(3, np.nan)
    kappa = float(np.median(ratio)) if np.all(np.isfinite(ratio)) else 1.0
    kappa = max(kappa, 1.0)
    n = ds.n_steps - 1
    edges = np.linspace(0, n, _QUARTERS + 1).astype(int)
    est, sig = [], []
    for a, z in zip(edges[:-1], edges[1:], strict=True):
        part = replace(vo, valid=vo.valid & (np.arange(n) >= a) & (np.arange(n) < z))
        f = fit_motion_model(ds, part, ("gyro_bias",), base=fit.model)
        est.append(f.theta)
        sig.append(f.sigma * kappa)
    est, sig = np.array(est), np.array(sig)
    w = 1.0 / sig**2
    mean = np.sum(w * est, 0) / np.sum(w, 0)
    x2 = float(np.sum((est - mean) ** 2 * w))
    dof = 3 * (_QUARTERS - 1)
    p = float(chi2.sf(x2, dof))
    change = est.max(0) - est.min(0)
    i_max, i_min = est.argmax(0), est.argmin(0)
    change_sig = np.sqrt(sig[i_max, range(3)] ** 2 + sig[i_min, range(3)] ** 2)
    q = Quantity(value=_floats(change), sigma=_floats(change_sig), threshold=_floats(thr_b),
                 significant=bool(p < 0.0027 and np.any(change > thr_b)), unit="rad/s",
                 test=f"χ² of the 4 quarters' bias about their mean = {x2:.1f} on {dof} dof "
                      f"(p = {p:.2g}); p < 0.0027 and a change > threshold")
    return est, sig, q
