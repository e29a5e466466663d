"""The main job: run dead reckoning, mapping or SLAM on a dataset and write its results.

``run(ds, mode, out)`` writes into ``out``:
``trajectory.tum``, ``trajectory.kitti`` (evo reads both), ``summary.json``, a PNG figure
(``trajectory.png``, ``map.png`` or ``slam.png``) and, when a map is made, ``map.npz``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..core.mapping import map_landmarks
from ..core.metrics import ate, map_rmse, nees, real_data_figures, rpe
from ..core.predict import dead_reckoning, motion_noise
from ..core.slam import SlamConfig, default_noise, run_slam
from ..data.trajio import write_kitti, write_tum

__all__ = ["MODES", "run"]

MODES = ("slam", "mapping", "dead-reckoning")


def _round(d):
    if isinstance(d, dict):
        return {k: _round(v) for k, v in d.items()}
    if isinstance(d, float | np.floating):
        return round(float(d), 6)
    if isinstance(d, np.integer):
        return int(d)
    return d


def run(ds, mode: str = "slam", out="out", config: SlamConfig | None = None,
        poses: str = "dead-reckoning", progress=None, figure: bool = True) -> dict:
    """Run ``mode`` on the Dataset ``ds`` and write the results into ``out``. Returns the
    summary (also written as ``summary.json``)."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
    if poses not in ("dead-reckoning", "ground-truth"):
        raise ValueError(f"poses must be 'dead-reckoning' or 'ground-truth', got {poses!r}")
    if poses == "ground-truth" and not ds.has_ground_truth:
        raise ValueError(f"{ds.name}: --poses ground-truth needs a file with ground truth "
                         "(key gt_poses); this one has none")
    config = config or SlamConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    gt = ds.gt_poses
    T0 = gt[0] if gt is not None else np.eye(4)
    sv, sw = default_noise(ds)
    sv = sv if config.sigma_v is None else config.sigma_v
    sw = sw if config.sigma_w is None else config.sigma_w
    start = time.perf_counter()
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
    write_tum(out / "trajectory.tum", ds.time_stamps, est)
    write_kitti(out / "trajectory.kitti", est)
    if landmarks is not None:
        np.savez(out / "map.npz", landmarks=landmarks, covariances=covs,
                 initialized=np.isfinite(landmarks[:, 0]))
    if figure:
        from ..lessons.figures import save_run_figure

        name = {"dead-reckoning": "trajectory.png", "mapping": "map.png", "slam": "slam.png"}[mode]
        label = {"dead-reckoning": "dead reckoning", "slam": "SLAM",
                 "mapping": f"poses ({poses})"}[mode]
        save_run_figure(out / name, ds, est, dead_reckoning=dr, landmarks=landmarks,
                        covs=est_covs, title=f"{ds.name}: {mode}", label=label)
    summary = _round(summary)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary
