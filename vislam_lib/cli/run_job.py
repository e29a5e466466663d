"""The main job: run dead reckoning, mapping or SLAM on a dataset and write its results.

``run(ds, mode, out)`` writes into ``out``:
``trajectory.tum``, ``trajectory.kitti`` (evo reads both), ``summary.json``, a PNG figure
(``trajectory.png``, ``map.png`` or ``slam.png``) and, when a map is made, ``map.npz``; and,
last, the manifest ``vislam-run.json`` that names them (:mod:`.outputs`). The folder is
checked before the computation; the files are written whole or not at all, and an
interrupt leaves the previous run's set as it was. A file where nothing can be triangulated
is refused (:class:`DataError`) before anything runs; a filter that breaks down raises
:class:`FilterHealthError` naming the step, with a hint.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..core.camera import triangulate
from ..core.errors import FilterHealthError
from ..core.mapping import map_landmarks
from ..core.metrics import ate, map_rmse, nees, real_data_figures, rpe
from ..core.predict import dead_reckoning, motion_noise
from ..core.slam import SlamConfig, default_noise, run_slam
from ..data.errors import DataError
from ..data.trajio import write_kitti, write_tum
from .outputs import RunOutputs, nulls_for_undefined, strict_json

__all__ = ["MODES", "FIGURES", "REASONS", "run", "check_observations"]

MODES = ("slam", "mapping", "dead-reckoning")
FIGURES = {"dead-reckoning": "trajectory.png", "mapping": "map.png", "slam": "slam.png"}

REASONS = {  # why a figure of summary.json can be undefined (null)
    "mean_nis": "no observation was accepted",
    "median_reprojection_px": "no observation was accepted",
    "gate_accept_share": "no observation was tested by the gate",
    "map_rmse_m": "no landmark was initialized",
    "realtime_factor": "the run took no measurable time",
    "mean_nees": "the estimate's covariance is singular or not finite",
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
        command=None, source=None, on_ready=None) -> dict:
    """Run ``mode`` on the Dataset ``ds`` and write the results into ``out``. Returns the
    summary (also written as ``summary.json``; an undefined figure is None there, with a
    ``<name>_reason``). ``command`` (the argv) goes into the manifest, ``source`` (the data
    file) into error messages; ``on_ready()`` is called once the input and ``out`` have
    passed their checks, before the computation."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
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
        ["map.npz"] if mode != "dead-reckoning" else []) + (
        [FIGURES[mode]] if figure else []) + ["summary.json"]
    outputs.prepare(names)
    try:
        if on_ready is not None:
            on_ready()
        summary = _compute_and_stage(ds, mode, config, poses, progress, figure, outputs)
        outputs.commit()
    except BaseException:
        outputs.abort()
        raise
    return summary


def _compute_and_stage(ds, mode, config, poses, progress, figure, outputs: RunOutputs) -> dict:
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
                           mean_nis=float(res.nis.mean()) if len(res.nis) else float("nan"))
        else:
            res = run_slam(ds, config, progress=progress, T0=T0)
            est, est_covs = res.poses, res.pose_covs
            landmarks, covs = res.landmarks, res.landmark_covs
            summary.update(landmarks=int(res.initialized.sum()), max_state_size=int(res.stats[
                "max_state"]), observations=res.stats["observations"],
                observations_accepted=res.stats["accepted"],
                observations_rejected_gate=res.stats["rejected_gate"],
                observations_rejected_geometry=res.stats["rejected_geometry"],
                invariant=config.invariant, **real_data_figures(res))
    except FilterHealthError as err:
        raise FilterHealthError(f"{err}; {_health_hint(ds, config, sv, sw)}") from err
    runtime = time.perf_counter() - start
    summary["runtime_s"] = runtime
    summary["realtime_factor"] = ds.duration / runtime if runtime > 0 else float("inf")
    if gt is not None:
        summary["ate_m"] = ate(est, gt).rmse
        summary["rpe_m"] = rpe(est, gt, delta=10).trans.rmse
        summary["ate_dead_reckoning_m"] = ate(dr, gt).rmse
        if est_covs is not None:
            summary["mean_nees"] = float(np.mean(nees(est[1:], est_covs[1:], gt[1:])))
        if landmarks is not None and ds.gt_landmarks is not None:
            summary["map_rmse_m"] = map_rmse(landmarks, ds.gt_landmarks)
    outputs.stage("trajectory.tum", lambda p: write_tum(p, ds.time_stamps, est))
    outputs.stage("trajectory.kitti", lambda p: write_kitti(p, est))
    if landmarks is not None:
        outputs.stage("map.npz", lambda p: np.savez(p, landmarks=landmarks, covariances=covs,
                                                    initialized=np.isfinite(landmarks[:, 0])))
    if figure:
        from ..lessons.figures import save_run_figure

        label = {"dead-reckoning": "dead reckoning", "slam": "SLAM",
                 "mapping": f"poses ({poses})"}[mode]
        outputs.stage(FIGURES[mode], lambda p: save_run_figure(
            p, ds, est, dead_reckoning=dr, landmarks=landmarks, covs=est_covs,
            title=f"{ds.name}: {mode}", label=label))
    summary = nulls_for_undefined(_round(summary), REASONS)
    text = strict_json(summary, indent=2) + "\n"
    outputs.stage("summary.json", lambda p: Path(p).write_text(text))
    return summary
