"""The main job: run dead reckoning, mapping, SLAM, the fixed-lag smoother or the batch
optimum on a dataset and write its results.

``run(ds, mode, out)`` writes into ``out``: ``trajectory.tum``, ``trajectory.kitti`` (evo reads
both), with ground truth also ``ground_truth.tum`` and ``ground_truth.kitti`` (so that ``vislam
evaluate`` can compare the two), ``summary.json``, a PNG figure (``trajectory.png``,
``map.png``, ``slam.png``, ``smoother.png`` or ``batch.png``) and, when a map is made,
``map.npz``; and, last, the manifest ``vislam-run.json`` that names them (:mod:`.outputs`);
:func:`report` turns the summary into the table ``vislam run`` prints. The folder is checked
before the computation; the files are written whole or not at all, and an interrupt leaves the
previous run's set as it was. A file where nothing can be triangulated is refused
(:class:`DataError`) before anything runs; a filter that breaks down raises
:class:`FilterHealthError` naming the step, with a hint.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..core.camera import triangulate
from ..core.errors import FilterHealthError
from ..core.mapping import map_landmarks
from ..core.metrics import altitude_ranges, ate, map_rmse, nees, real_data_figures, rpe
from ..core.predict import dead_reckoning, motion_noise
from ..core.slam import SlamConfig, default_noise, run_msckf, run_slam
from ..core.slam.msckf import DEFAULT_WINDOW
from ..data.errors import DataError
from ..data.trajio import write_kitti, write_tum
from .outputs import RunOutputs, nulls_for_undefined, strict_json

__all__ = ["MODES", "FIGURES", "GROUND_TRUTH_FILES", "REASONS", "RPE_GAP", "run",
           "check_observations", "report"]

FILTERS = ("msckf", "ekf")
MODES = ("slam", "mapping", "dead-reckoning", "batch", "smoother")
FIGURES = {"dead-reckoning": "trajectory.png", "mapping": "map.png", "slam": "slam.png",
           "batch": "batch.png", "smoother": "smoother.png"}
DEFAULT_LAG = 1.0
"""The smoother's window (s) when ``--lag`` is not given."""
GROUND_TRUTH_FILES = ("ground_truth.tum", "ground_truth.kitti")
RPE_GAP = 10
"""The gap (frames) of ``summary.json``'s RPE, named in its key ``rpe_10frames_m``."""

REASONS = {  # why a figure of summary.json can be undefined (null)
    "mean_nis": "no observation was accepted",
    "median_reprojection_px": "no observation was accepted",
    "gate_accept_share": "no observation was tested by the gate",
    "map_rmse_m": "no landmark was initialized",
    "realtime_factor": "the run took no measurable time",
    "mean_nees": "the estimate's covariance is singular or not finite",
    "mean_nees_dead_reckoning": "the dead-reckoning covariance is singular or not finite",
}


def _round(d):
    if isinstance(d, dict):
        return {k: _round(v) for k, v in d.items()}
    if isinstance(d, float | np.floating):
        return round(float(d), 6)
    if isinstance(d, np.integer):
        return int(d)
    return d


def check_observations(ds, config: SlamConfig, source=None) -> int:
    """The number of observations of ``ds`` that can be triangulated under
    ``config.limits``; raises :class:`DataError` saying why when there is none (every
    feature -1, or every disparity or depth outside the limits: pixels out of range, an
    absurd K or baseline)."""
    where = source if source is not None else ds.name
    n = ds.n_observations
    if n == 0:
        raise DataError(f"{where}: key 'features': expected observations to map, found none "
                        f"(every entry is -1 in all {ds.n_steps} steps); --mode dead-reckoning "
                        "needs no features")
    _, _, valid = triangulate(ds.obs_z, ds.K, ds.b, config.limits)
    if valid.any():
        return int(valid.sum())
    lim = config.limits
    d = ds.obs_z[:, 0] - ds.obs_z[:, 2]
    ok_d = (d > 0) & (d >= lim.min_disparity)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = np.where(ok_d, ds.K[0, 0] * ds.b / np.where(ok_d, d, 1.0), np.nan)
    near, far = int((ok_d & (depth < lim.min_depth)).sum()), int((ok_d & (depth > lim.max_depth))
                                                                  .sum())
    raise DataError(
        f"{where}: expected observations that can be triangulated, found none of {n}: "
        f"{int((~ok_d).sum())} with a disparity uL - uR below {lim.min_disparity:g} px, {near} "
        f"nearer than {lim.min_depth:g} m, {far} farther than {lim.max_depth:g} m (depth = "
        f"fsu·b/d with fsu = {float(ds.K[0, 0]):.6g} px, b = {float(ds.b):.6g} m); check the "
        "features, K and b")


def _health_hint(ds, config: SlamConfig, sv: float, sw: float) -> str:
    tau = np.diff(ds.time_stamps)
    return (f"hint: check the noise levels (now σ_px {config.sigma_px:.3g} px, σ_v {sv:.3g} "
            f"m/s, σ_ω {sw:.3g} rad/s: --sigma-px, --sigma-v, --sigma-w and the file's "
            "meta_json must be positive) and the time steps (the largest is "
            f"{float(tau.max()):.3g} s)")


def run(ds, mode: str = "slam", out="out", config: SlamConfig | None = None,
        poses: str = "dead-reckoning", progress=None, figure: bool = True, *,
        command=None, source=None, on_ready=None, lag: float | None = None,
        model: dict | None = None, filter: str = "msckf",
        window: int = DEFAULT_WINDOW) -> dict:
    """Run ``mode`` on the Dataset ``ds`` and write the results into ``out``. Returns the
    summary (also written as ``summary.json``; an undefined figure is None there, with a
    ``<name>_reason``). ``command`` (the argv) goes into the manifest, ``source`` (the data
    file) into error messages; ``on_ready()`` is called once the input and ``out`` have
    passed their checks, before the computation. ``lag``: the smoother's window in seconds
    (``--mode smoother`` only; default :data:`DEFAULT_LAG`). ``model``: what the data and
    filter model are (the diagnosis and the corrections applied), recorded as summary.json's
    ``model``. ``filter`` (``--mode slam``): "msckf" (the invariant MSCKF over ``window``
    clones, the default), or "ekf" (the joint EKF as ``config`` says: standard or
    invariant, first or second order)."""
    if filter not in FILTERS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, got {filter!r}")
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if lag is not None and mode != "smoother":
        raise ValueError(f"--lag applies to --mode smoother only, not --mode {mode}")
    if mode == "smoother":
        from ..optimum import check_lag

        lag = check_lag(DEFAULT_LAG if lag is None else lag)
    if poses not in ("dead-reckoning", "ground-truth"):
        raise ValueError(f"poses must be 'dead-reckoning' or 'ground-truth', got {poses!r}")
    if poses == "ground-truth" and not ds.has_ground_truth:
        raise ValueError(f"{ds.name}: --poses ground-truth needs a file with ground truth "
                         "(key gt_poses); this one has none")
    config = config or SlamConfig()
    if mode != "dead-reckoning":
        check_observations(ds, config, source)
    outputs = RunOutputs(out, command)
    names = ["trajectory.tum", "trajectory.kitti"] + (
        list(GROUND_TRUTH_FILES) if ds.has_ground_truth else []) + (
        ["map.npz"] if mode != "dead-reckoning" else []) + (
        [FIGURES[mode]] if figure else []) + ["summary.json"]
    outputs.prepare(names)
    try:
        if on_ready is not None:
            on_ready()
        summary = _compute_and_stage(ds, mode, config, poses, progress, figure, outputs, lag,
                                     model, (filter, window))
        outputs.commit()
    except BaseException:
        outputs.abort()
        raise
    return summary


def _compute_and_stage(ds, mode, config, poses, progress, figure, outputs: RunOutputs,
                       lag=None, model=None, estimator=("msckf", DEFAULT_WINDOW)) -> dict:
    gt = ds.gt_poses
    T0 = gt[0] if gt is not None else np.eye(4)
    sv, sw = default_noise(ds)
    sv = sv if config.sigma_v is None else config.sigma_v
    sw = sw if config.sigma_w is None else config.sigma_w
    start = time.perf_counter()
    try:
        dr, dr_covs = dead_reckoning(ds.twists, ds.tau, W=motion_noise(sv, sw, ds.tau), T0=T0)
        summary = {"mode": mode, "data": ds.name, "steps": ds.n_steps,
                   "duration_s": ds.duration}
        check = (ds.meta or {}).get("extrinsic_check")
        if check:  # the reading of the stored extrinsic used, and whether it was forced
            summary["extrinsic"] = {"reading": check["choice"],
                                    "forced": bool(check.get("forced", False))}
        landmarks = covs = None
        if mode == "dead-reckoning":
            est, est_covs = dr, dr_covs
        elif mode == "mapping":
            est, est_covs = (gt, None) if poses == "ground-truth" else (dr, dr_covs)
            res = map_landmarks(ds, est, sigma_px=config.sigma_px, gate=config.gate,
                                limits=config.limits)
            landmarks, covs = res.means, res.covs
            summary.update(poses=poses, landmarks=res.n_initialized, observations_used=res.used,
                           observations_rejected=res.rejected_gate + res.rejected_geometry,
                           observations_rejected_gate=res.rejected_gate,
                           gate_accept_share=res.used / (res.used + res.rejected_gate)
                           if res.used + res.rejected_gate else float("nan"),
                           mean_nis=float(res.nis.mean()) if len(res.nis) else float("nan"))
        elif mode in ("batch", "smoother"):
            res = _optimum(ds, mode, config, T0, lag, progress)
            est, est_covs = res.poses, res.pose_covs
            landmarks, covs = res.landmarks, res.landmark_covs
            summary.update(_optimum_figures(res, mode))
        else:
            name, window = estimator
            if name == "msckf":
                res = run_msckf(ds, config, window=window, progress=progress, T0=T0)
                summary.update(filter="msckf", window=window,
                               nis_per_dof=res.stats["nis_per_dof"],
                               nis_per_dof_expected=res.stats["nis_per_dof_expected"])
            else:
                res = run_slam(ds, config, progress=progress, T0=T0)
                summary.update(filter="ekf", invariant=config.invariant,
                               second_order=config.second_order)
            est, est_covs = res.poses, res.pose_covs
            landmarks, covs = res.landmarks, res.landmark_covs
            figures = real_data_figures(res)
            if name == "msckf":  # no residual per observation: a track's NIS per dof instead
                del figures["mean_nis"], figures["median_reprojection_px"]
            summary.update(landmarks=int(res.initialized.sum()), max_state_size=int(res.stats[
                "max_state"]), observations=res.stats["observations"],
                observations_accepted=res.stats["accepted"],
                observations_rejected_gate=res.stats["rejected_gate"],
                observations_rejected_geometry=res.stats["rejected_geometry"], **figures)
    except FilterHealthError as err:
        raise FilterHealthError(f"{err}; {_health_hint(ds, config, sv, sw)}") from err
    runtime = time.perf_counter() - start
    summary["runtime_s"] = runtime
    summary["realtime_factor"] = ds.duration / runtime if runtime > 0 else float("inf")
    if model is not None:
        summary["model"] = model
    summary.update(_trajectory_figures(ds, mode, est, est_covs, dr, dr_covs))
    if landmarks is not None and gt is not None and ds.gt_landmarks is not None:
        summary["map_rmse_m"] = map_rmse(landmarks, ds.gt_landmarks)
    outputs.stage("trajectory.tum", lambda p: write_tum(p, ds.time_stamps, est))
    outputs.stage("trajectory.kitti", lambda p: write_kitti(p, est))
    if gt is not None:
        outputs.stage("ground_truth.tum", lambda p: write_tum(p, ds.time_stamps, gt))
        outputs.stage("ground_truth.kitti", lambda p: write_kitti(p, gt))
    if landmarks is not None:
        outputs.stage("map.npz", lambda p: np.savez(p, landmarks=landmarks, covariances=covs,
                                                    initialized=np.isfinite(landmarks[:, 0])))
    summary = nulls_for_undefined(_round(summary), REASONS)
    if figure:
        from ..lessons.figures import save_run_figure

        label = {"dead-reckoning": "dead reckoning", "slam": "SLAM",
                 "mapping": f"mapping ({poses} poses)", "batch": "batch optimum",
                 "smoother": f"fixed-lag smoother ({lag:g} s)" if lag else ""}[mode]
        outputs.stage(FIGURES[mode], lambda p: save_run_figure(
            p, ds, est, dead_reckoning=dr, landmarks=landmarks, covs=est_covs,
            title=f"{ds.name}: {label}", label=label, figures=summary))
    text = strict_json(summary, indent=2) + "\n"
    outputs.stage("summary.json", lambda p: Path(p).write_text(text))
    return summary


def _optimum(ds, mode, config, T0, lag, progress):
    """The batch optimum, or the smoother's filtering estimate (:mod:`vislam_lib.optimum`)."""
    from ..optimum import batch_optimum, fixed_lag_smoother

    if mode == "batch":
        return batch_optimum(ds, config, T0=T0)
    return fixed_lag_smoother(ds, config, lag=lag, T0=T0, progress=progress)


def _optimum_figures(res, mode) -> dict:
    """What ``summary.json`` says of a batch or smoother run (it has no gate, no NIS)."""
    s = res.stats
    out = dict(landmarks=int(res.initialized.sum()), max_state_size=int(s["max_state"]),
               observations=s["observations"], observations_used=s["accepted"],
               median_reprojection_px=float(np.median(res.reprojection))
               if len(res.reprojection) else float("nan"))
    if mode == "batch":
        out.update(iterations=s["iterations"], cost_ratio=s["cost_ratio"],
                   marginals_s=s["covariance_s"], init=s["init"],
                   behind_camera=s["behind_camera"])
    else:
        out.update(lag_s=s["lag_s"])
    return out


def _trajectory_figures(ds, mode, est, est_covs, dr, dr_covs) -> dict:
    """ATE, RPE, final drift, mean NEES (against ground truth, when there is one) and the
    altitude range of the estimate and of dead reckoning (and of the ground truth)."""
    gt = ds.gt_poses
    out = {}
    if gt is not None:
        out["ate_m"] = ate(est, gt).rmse
        out[f"rpe_{RPE_GAP}frames_m"] = rpe(est, gt, delta=RPE_GAP).trans.rmse
        out["ate_dead_reckoning_m"] = ate(dr, gt).rmse
        out["final_drift_m"] = _drift(est, gt)
        out["final_drift_dead_reckoning_m"] = _drift(dr, gt)
        if est_covs is not None:
            out["mean_nees"] = _mean_nees(est, est_covs, gt)
        out["mean_nees_dead_reckoning"] = _mean_nees(dr, dr_covs, gt)
    if ds.n_steps >= 3:
        out["altitude_range_m"] = altitude_ranges(est)[0]
        out["altitude_range_dead_reckoning_m"] = altitude_ranges(dr)[0]
        if gt is not None:
            out["altitude_range_ground_truth_m"] = altitude_ranges(gt)[0]
    return out


def _drift(est, gt) -> float:
    """The distance (m) between the last estimated and the last true position."""
    return float(np.linalg.norm(est[-1, :3, 3] - gt[-1, :3, 3]))


def _mean_nees(est, covs, gt) -> float:
    with np.errstate(all="ignore"):
        return float(np.mean(nees(est[1:], covs[1:], gt[1:])))


# ---------------------------------------------------------------- the table vislam run prints
_ROW_LABELS = {"slam": "SLAM", "mapping": "mapping", "dead-reckoning": "dead reckoning",
               "batch": "batch optimum", "smoother": "smoother"}
_COLUMNS = ("ATE (m)", "drift (m)", "altitude range (m)", "accepted", "NEES (6 expected)")


def _num(x) -> str:
    """A figure rounded to what it can tell: 3 significant digits, no exponent below 1e5."""
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "n/a"
    x = float(x)
    if x == 0 or abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.3g}" if abs(x) >= 1e-3 else f"{x:.1e}"


def _share(x) -> str:
    return "n/a" if x is None else f"{100 * x:.1f} %"


def _filter_name(summary: dict) -> str:
    """`` (invariant MSCKF, 25 clones)``, `` (invariant EKF, second order)`` and the like,
    for a filter run; else empty."""
    if summary.get("filter") == "msckf":
        return f" (invariant MSCKF, {summary['window']} clones)"
    if "invariant" not in summary:
        return ""
    kind = "invariant EKF" if summary["invariant"] else "standard EKF"
    return f" ({kind}, {'second' if summary.get('second_order') else 'first'} order)"


def report(summary: dict) -> list[str]:
    """The lines ``vislam run`` prints for ``summary`` (as written to ``summary.json``): a
    table with one row per trajectory (dead reckoning; SLAM or mapping; the ground truth
    when known) and columns ATE, final drift, altitude range, share of the observations the
    gate accepted and mean NEES, then one line for each figure that needs a word: what it
    means and which lesson explains it."""
    from ..core.metrics import nees_band, nis_gate

    mode = summary["mode"]
    has_gt = "ate_m" in summary
    g = summary.get
    rows = [("dead reckoning", g("ate_dead_reckoning_m"), g("final_drift_dead_reckoning_m"),
             g("altitude_range_dead_reckoning_m"), None, g("mean_nees_dead_reckoning"))]
    if mode != "dead-reckoning":
        label = _ROW_LABELS[mode] + (" (true poses)" if g("poses") == "ground-truth" else "")
        rows.append((label, g("ate_m"), g("final_drift_m"), g("altitude_range_m"),
                     g("gate_accept_share"), g("mean_nees")))
    if has_gt:
        rows.append(("ground truth", 0.0, 0.0, g("altitude_range_ground_truth_m"), None, None))
    cells = [["", *_COLUMNS]] + [[r[0], _num(r[1]), _num(r[2]), _num(r[3]), _share(r[4]),
                                  _num(r[5])] for r in rows]
    widths = [max(len(row[k]) for row in cells) for k in range(len(_COLUMNS) + 1)]
    lines = ["  ".join(c.ljust(w) if k == 0 else c.rjust(w)
                       for k, (c, w) in enumerate(zip(row, widths, strict=True))).rstrip()
             for row in cells]
    lines.insert(1, "-" * len(lines[0]))
    steps = f"{summary['steps']} steps, {_num(summary.get('duration_s'))} s of data"
    lines.insert(0, f"{summary.get('data', '')}: {_ROW_LABELS[mode]}{_filter_name(summary)}, "
                    f"{steps}")
    if has_gt:
        lines.append("ATE: the RMS position error after the best rigid alignment; drift: the "
                     "distance from the last estimated to the last true position (lesson 05).")
    else:
        lines.append("no ground truth in this file: ATE, drift and NEES are n/a; the altitude "
                     "range, the gate and the NIS judge the run instead (lesson 06).")
        lines.append("altitude range: the spread of the world z; a car in a flat city stays "
                     "within a few tens of metres, more is drift (lesson 06).")
    if mode != "dead-reckoning" and g("gate_accept_share") is not None:
        lines.append(f"accepted: the share of the tested observations inside the chi-square "
                     f"gate ({nis_gate(4):.2f}, 95 %); the rest count as outliers (lesson 03).")
    lo, hi = nees_band(6, runs=1)
    nees_rows = [("dead reckoning", g("mean_nees_dead_reckoning"), "02")]
    if mode != "dead-reckoning":
        nees_rows.append((_ROW_LABELS[mode], g("mean_nees"), "05"))
    for name, value, lesson in nees_rows:
        if value is None:
            continue
        if value > hi:
            verdict = "overconfident, its errors exceed what its covariance allows"
        elif value < lo:
            verdict = "pessimistic, its errors are smaller than its covariance says"
        else:
            verdict = "consistent, its errors are as large as its covariance says"
        why = "measures why" if value > hi and lesson == "05" else "measures it"
        lines.append(f"{name}: mean NEES {_num(value)} against 6 expected (one-run 95 % band "
                     f"{lo:.2f}..{hi:.2f}): {verdict}; lesson {lesson} {why}.")
    nis = g("mean_nis")
    if nis is not None and not has_gt and mode != "dead-reckoning":
        from scipy.stats import chi2

        gate = nis_gate(4)
        expected = 4 * chi2.cdf(gate, 6) / chi2.cdf(gate, 4)  # E[χ²₄ | χ²₄ < gate]
        lines.append(f"mean NIS {_num(nis)} of the accepted observations against "
                     f"{expected:.2f} expected behind the gate (4 without it): the residuals "
                     f"are {_against_prediction(nis, expected)} (lesson 05).")
    per_dof = g("nis_per_dof")
    if per_dof is not None and not has_gt and mode != "dead-reckoning":
        exp = g("nis_per_dof_expected") or 1.0
        lines.append(f"mean NIS per degree of freedom {_num(per_dof)} of the accepted feature "
                     f"tracks against {exp:.3f} expected behind the gate (1 without it): the "
                     f"tracks' residuals are {_against_prediction(per_dof, exp)} (lesson 07).")
    return lines


def _against_prediction(nis: float, expected: float) -> str:
    """How a mean NIS compares with its expectation: within 10 % it is as predicted."""
    rel = nis / expected - 1.0
    if abs(rel) <= 0.10:
        return f"as large as the filter predicts ({100 * rel:+.0f} %, within 10 %)"
    return f"{'larger' if rel > 0 else 'smaller'} than the filter predicts ({100 * rel:+.0f} %)"
