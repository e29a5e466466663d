"""Lesson 06's ablation: which change buys what, one change per row.

On a drive (simulated with faults, or a real course file), :func:`ablation` runs the joint
EKF once per row of :func:`ablation_steps`:

1. the raw file with the report's filter (``REPORT``: σ_px = 2 px, the default motion noise);
2. each data fix the diagnosis found significant, **alone**, same filter;
3. all of them together, same filter;
4. then the filter's noise levels as measured on the file (σ_px, σ_v, σ_ω);
5. then a gyro-bias state (prior from the measurement);
6. then the robust (Student-t) update, its scale and ν measured on the file
   (:func:`fit_pixel_model`: fitted to the accepted NIS of its own runs, a few rounds);
7. then the landmark health check (landmarks seeded by a wrong association dropped).

Each row keeps the figures that judge a run without ground truth (CONTRIBUTING.md §7) and,
for a simulated drive, the ATE and the error of the final gyro bias against its truth
(:func:`bias_truth`, computed from the simulator's poses; for a real file the truth is the
stereo fit of the diagnosis, a measurement).

The drives are :func:`vislam_lib.data.sim.simulate`'s (its ``Faults``, camera and noise),
with Student-t pixels (``pixel_dof``), plus :func:`stand_still_repeats` (frames delivered
twice while the car stands still, the kind the real 03 has) and :func:`save_older_year` (a
file with an older course year's key names, ``cam_T_imu`` and ``rotational_velocity``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..core.lie import inv_se3
from ..core.metrics import altitude_ranges, ate
from ..core.slam import SlamConfig, run_slam
from ..core.slam.robust import fit_student_t, gate_threshold, nis_distribution, truncated_mean
from ..data.sim import twists_from_poses
from .corrections import Corrections, measured_model
from .diagnose import MotionModel

__all__ = ["REPORT", "stand_still_repeats", "save_older_year",
           "bias_truth", "AblationStep", "AblationRow", "ablation_steps", "run_row",
           "fit_pixel_model", "FIT_ROUNDS",
           "single_fixes",
           "ablation", "table"]

REPORT = SlamConfig(sigma_px=2.0, sigma_v=0.1, sigma_w=0.01)
"""The report's filter as lesson 04 runs it on a file without noise metadata."""


# ----------------------------------------------------------------- drives
def stand_still_repeats(ds, share: float, seed: int = 0):
    """A copy of ``ds`` in which, after a random ``share`` of the steps s, the camera frame is
    delivered twice: a new step that copies every observation of s, across which the car
    did not move, while the velocity stream goes on (its sample there reports motion the car
    did not make; the fix is to hold the pose still there). The simulator's own
    ``Faults(repeated_frames=...)`` is the other kind, a stale image of a moving car.
    ``meta["stand_still_repeats"]`` lists the repeated steps (in the new numbering)."""
    rng = np.random.default_rng(seed)
    after = np.flatnonzero(rng.random(ds.n_steps - 1) < share)
    src = np.insert(np.arange(ds.n_steps), after + 1, after)  # new step k shows step src[k]
    rows = np.concatenate([np.arange(ds.step_starts[s], ds.step_starts[s + 1]) for s in src])
    tau = np.diff(ds.time_stamps)
    stamps = ds.time_stamps[0] + np.concatenate(
        [[0.0], np.cumsum(tau[np.minimum(src[:-1], len(tau) - 1)])])
    return replace(
        ds, time_stamps=stamps, obs_step=np.repeat(np.arange(len(src)), np.diff(
            ds.step_starts)[src]),
        obs_landmark=ds.obs_landmark[rows], obs_z=ds.obs_z[rows],
        linear_velocity=ds.linear_velocity[src], angular_velocity=ds.angular_velocity[src],
        gt_poses=None if ds.gt_poses is None else ds.gt_poses[src],
        gt_outlier=None if ds.gt_outlier is None else ds.gt_outlier[rows],
        meta={**ds.meta, "stand_still_repeats": (after + 1 + np.arange(len(after))).tolist()})


def save_older_year(path, ds) -> Path:
    """Write ``ds`` as a course file of an older year: ``cam_T_imu`` (the inverse of
    ``imu_T_cam``) and ``rotational_velocity`` instead of this year's names, no noise
    metadata (ground truth kept, for scoring only). Pixels below 0 (noise at the image
    border) are clipped to 0, as a tracker's are."""
    from ..data import save

    path = Path(path)
    save(path, replace(ds, obs_z=np.maximum(ds.obs_z, 0.0),
                       meta={k: v for k, v in ds.meta.items()
                             if not k.startswith("sigma") and k != "W_diag"}))
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    arrays["cam_T_imu"] = inv_se3(arrays.pop("imu_T_cam"))
    arrays["rotational_velocity"] = arrays.pop("angular_velocity")
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def bias_truth(ds) -> np.ndarray:
    """(3,) the gyro bias of a simulated drive, computed from its truth: the mean of
    ``ω_meas - ω_true`` with ``ω_true`` from the ground-truth poses."""
    w_true = twists_from_poses(ds.gt_poses, ds.time_stamps)[:-1, 3:]
    return (np.asarray(ds.angular_velocity)[:-1] - w_true).mean(axis=0)


# ----------------------------------------------------------------- rows
@dataclass(frozen=True)
class AblationStep:
    """One row to run: its label, the data fixes and the filter."""

    label: str
    corrections: Corrections
    config: SlamConfig


def single_fixes(corr: Corrections) -> list[tuple[str, Corrections]]:
    """Each significant fix of ``corr`` alone, as its own Corrections."""
    out, m, base = [], corr.model, MotionModel()
    timing = {k: getattr(m, k) for k in ("sample_shift", "time_offset")
              if getattr(m, k) != getattr(base, k)}
    if timing:
        out.append(("velocity timing", Corrections(MotionModel(**timing), applied=["timing"])))
    for name, what in (("gyro_bias", "gyro bias off ω"), ("omega_rotation", "ω rotation"),
                       ("velocity_scale", "velocity scale"),
                       ("extrinsic_rotation", "extrinsic rotation")):
        if not np.allclose(getattr(m, name), getattr(base, name)):
            out.append((what, Corrections(MotionModel(**{name: getattr(m, name)}),
                                          applied=[what])))
    if corr.hold_repeated or corr.drop_repeated:
        what = "repeated frames " + ("held" if corr.hold_repeated else "dropped")
        out.append((what, Corrections(hold_repeated=corr.hold_repeated,
                                      drop_repeated=corr.drop_repeated, applied=[what])))
    if corr.disparity_offset:
        out.append(("disparity offset", Corrections(disparity_offset=corr.disparity_offset,
                                                    applied=["disparity"])))
    return out


def ablation_steps(diagnosis, base: SlamConfig = REPORT, student_t=None,
                   **overrides) -> list[AblationStep]:
    """The rows (module docstring), one change each: raw; each fix alone; all fixes; the
    measured noise; + bias state; + Student-t update; + landmark health. ``student_t``:
    ``(σ_px, ν)`` of the Student-t rows (default: the measured core scale of the pixels and
    ν = 4; ``ablation`` fits them). ``overrides`` go to every filter (e.g. ``max_age``)."""
    corr, measured = measured_model(diagnosis, **{**overrides, "robust": None})  # Gaussian
    base = replace(base, **overrides)
    none = Corrections()
    rows = [AblationStep("raw data, report's filter", none, base)]
    rows += [AblationStep(f"only: {what}", c, base) for what, c in single_fixes(corr)]
    rows.append(AblationStep("all data fixes", corr, base))
    noise = replace(base, sigma_px=measured.sigma_px, sigma_v=measured.sigma_v,
                    sigma_w=measured.sigma_w)
    rows.append(AblationStep("+ measured noise", corr, noise))
    bias = replace(noise, gyro_bias=True, bias_prior_std=measured.bias_prior_std,
                   bias_walk=measured.bias_walk)
    rows.append(AblationStep("+ bias state", corr, bias))
    if student_t is None:
        core = measured_model(diagnosis, **{**overrides, "robust": "student-t"})[1]
        student_t = (core.sigma_px, 4.0)
    s_t, nu = student_t
    rob = replace(bias, robust="student-t", sigma_px=float(s_t), robust_dof=float(nu))
    rows.append(AblationStep("+ Student-t update", corr, rob))
    rows.append(AblationStep("+ landmark health", corr, replace(rob, drop_p=0.01)))
    return rows


@dataclass
class AblationRow:
    """The figures of one run: altitude range and with the plane removed (m), the share of
    the tested observations the gate accepted, the mean NIS of the accepted and the mean the
    filter's pixel model expects below its gate, the ATE (m; None without ground truth),
    the final gyro bias (total: the part taken off ω plus the state's) and its error
    against ``bias_truth`` (rad/s; None without), the accepted NIS, the run time (s), the
    filter that ran."""

    label: str
    altitude: float
    flat: float
    accepted: float
    mean_nis: float
    expected_nis: float
    ate: float | None
    bias: np.ndarray
    bias_error: np.ndarray | None
    nis: np.ndarray
    seconds: float
    config: SlamConfig


def _expected_nis(cfg: SlamConfig) -> float:
    p = cfg.robust_dof if cfg.robust == "student-t" else cfg.huber_k
    return truncated_mean(nis_distribution(cfg.robust, p), gate_threshold(cfg))


def run_row(ds, step: AblationStep, truth_bias=None, gt_poses=None) -> AblationRow:
    """Run one row on ``ds`` (the raw drive): its fixes, then the filter from the identity
    (the file's own first frame, as on a file without ground truth)."""
    d = step.corrections.apply(ds)
    t0 = time.perf_counter()
    r = run_slam(d, step.config, T0=np.eye(4))
    seconds = time.perf_counter() - t0
    alt, flat = altitude_ranges(r.poses)
    tested = r.stats["accepted"] + r.stats["rejected_gate"]
    bias = np.asarray(step.corrections.model.gyro_bias, float)  # 0 when not estimated
    if r.gyro_bias is not None:
        bias = bias + r.gyro_bias[-1]
    err = None if truth_bias is None else bias - np.asarray(truth_bias)
    return AblationRow(step.label, alt, flat, r.stats["accepted"] / max(tested, 1),
                       float(np.mean(r.nis)) if len(r.nis) else float("nan"),
                       _expected_nis(step.config),
                       None if gt_poses is None else ate(r.poses, gt_poses).rmse,
                       bias, err, np.asarray(r.nis), seconds, step.config)


FIT_ROUNDS = 3
"""Rounds of :func:`fit_pixel_model`: measured on a simulated drive (Student-t pixels, ν = 3)
and the real 03, the mean NIS is within 2 % (sim) and 6 % (03) of its law's after three."""


def fit_pixel_model(ds, step: AblationStep, rounds: int = FIT_ROUNDS) -> SlamConfig:
    """The Student-t filter of ``step`` with its pixel scale and ν measured on ``ds``: run it,
    fit ``robust.fit_student_t`` to its accepted NIS (below its own gate), take the fitted
    σ_px and ν, and repeat ``rounds`` times (the NIS depend on the model they are computed
    with: the fit converges to the model whose own NIS it explains)."""
    d, cfg = step.corrections.apply(ds), step.config
    for _ in range(rounds):
        r = run_slam(d, cfg, T0=np.eye(4))
        s, nu = fit_student_t(r.nis, gate_threshold(cfg))
        cfg = replace(cfg, sigma_px=cfg.sigma_px * s, robust_dof=nu)
    return cfg


def ablation(ds, diagnosis, truth_bias=None, **overrides) -> list[AblationRow]:
    """Every row of :func:`ablation_steps` on ``ds``, the Student-t rows with the σ_px and ν
    of :func:`fit_pixel_model`; ``truth_bias`` (3,) scores the bias (default:
    :func:`bias_truth` for a drive with ground truth)."""
    gt = ds.gt_poses
    if truth_bias is None and gt is not None:
        truth_bias = bias_truth(ds)
    start = next(s for s in ablation_steps(diagnosis, **overrides) if s.config.robust)
    cfg = fit_pixel_model(ds, start)
    steps = ablation_steps(diagnosis, student_t=(cfg.sigma_px, cfg.robust_dof), **overrides)
    return [run_row(ds, s, truth_bias, gt) for s in steps]


def table(rows: list[AblationRow]) -> str:
    """The rows as a fixed-width table (rounded, for a lesson's output)."""
    gt = any(r.ate is not None for r in rows)
    head = (f"{'change (one per row)':<30s} {'alt m':>6s} {'flat m':>6s} {'accept':>6s} "
            f"{'NIS':>5s} {'model':>5s}" + (f" {'ATE m':>6s}" if gt else "")
            + f" {'|bias err| mrad/s':>17s}")
    lines = [head]
    for r in rows:
        b = "-" if r.bias_error is None else f"{1e3 * np.linalg.norm(r.bias_error):.2f}"
        lines.append(f"{r.label:<30s} {r.altitude:6.1f} {r.flat:6.1f} {r.accepted:6.3f} "
                     f"{r.mean_nis:5.2f} {r.expected_nis:5.2f}"
                     + (f" {r.ate:6.2f}" if gt else "") + f" {b:>17s}")
    return "\n".join(lines)
