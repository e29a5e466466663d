"""Monte Carlo runs that measure accuracy and consistency of the filters (lesson 05,
CONTRIBUTING.md §4).

Each ``*_run`` function takes a simulator seed first and returns a dict of fixed-shape
arrays, so that ``montecarlo.run_monte_carlo(functools.partial(fn, ...), seeds)`` stacks R
runs along a new first axis (they are module-level, hence picklable for the worker processes).
One run:

1. simulates a drive (``sim.simulate``, "urban", ``n_steps`` steps, optionally every
   ``every``-th landmark only) — the same drive for the same seed, whatever the filter;
2. draws the initial pose from the filter's own prior, ``T0 = T_true(0) exp(δ^)``,
   ``δ ~ N(0, prior_std² I)``, so that the gauge (where the world frame sits) is a random
   variable the filter's covariance describes;
3. runs dead reckoning and/or the joint SLAM EKF (standard or invariant) from ``T0``;
4. returns, for steps 1..T-1 (step 0 is the prior itself, singular when ``prior_std = 0``):
   ``err``/``std`` (the pose error in the IMU frame and the filter's standard deviations),
   ``nees`` (6-dof pose NEES), ``nees_pos``/``nees_rot`` (3-dof NEES of the position and of
   the rotation blocks), ``yaw_err``/``yaw_std`` (world-frame yaw error and the filter's yaw
   standard deviation, rad), and the scalars ``ate`` (m, SE(3)-aligned RMSE), ``rpe``
   (m, translation RMSE over 10-frame pairs) and ``path_length`` (m); SLAM runs add
   ``nis_hist`` (counts of the accepted observations' NIS in :data:`NIS_BINS`),
   ``nis_mean``, ``n_nis`` and ``accept_share`` (share of gated observations the gate
   accepted).

Frames: poses are ``world_T_imu``; pose errors use the right perturbation
``T_true = μ exp(e^)``, ``e = [δp; δφ]`` in the IMU frame (``metrics.pose_error``).

>>> r = dr_nees_run(3, n_steps=20)
>>> r["nees"].shape, bool(r["ate"] >= 0)
((19,), True)
"""

from __future__ import annotations

import numpy as np

from ..core.lie import exp_se3
from ..core.metrics import GATE_CHI2_4, ate, mahalanobis_sq, pose_error, rpe
from ..core.predict import dead_reckoning, motion_noise
from ..core.slam import SlamConfig, default_noise, run_msckf, run_slam
from ..data import Dataset, subsample
from ..data.sim import simulate

__all__ = [
    "NIS_BINS",
    "DEFAULT_PRIOR_STD",
    "simulate_drive",
    "sample_initial_pose",
    "pose_consistency",
    "dr_nees_run",
    "slam_nees_run",
    "compare_nees_run",
    "lesson_slam_run",
    "slam_run",
    "dead_reckoning_run",
    "RPE_DELTA",
]

#: bin edges (25 bins) of the NIS histograms: 0 .. the χ²₄ 95 % gate (accepted residuals only)
NIS_BINS = np.linspace(0.0, GATE_CHI2_4, 26)

#: the prior std (m, rad) of the initial pose in every run: SlamConfig's default
DEFAULT_PRIOR_STD = SlamConfig().prior_std

#: the gap (frames) of the runs' RPE
RPE_DELTA = 10


def simulate_drive(seed: int, n_steps: int = 150, sigma_px: float = 1.0,
                   every: int | None = None) -> Dataset:
    """The drive of one Monte Carlo run: ``sim.simulate("urban", n_steps, seed, sigma_px)``
    with the simulator's other defaults, then every ``every``-th landmark (None: all).
    Changing ``sigma_px`` changes only the pixel noise (independent random streams)."""
    ds = simulate(scenario="urban", n_steps=int(n_steps), seed=int(seed), sigma_px=sigma_px)
    return ds if every in (None, 1) else subsample(ds, every=int(every))


def sample_initial_pose(T_true, prior_std: float, seed: int) -> np.ndarray:
    """``T_true exp(δ^)`` with ``δ ~ N(0, prior_std² I₆)`` from a generator seeded by
    ``(seed, 5)`` (independent of the simulator's streams). T_true: (4, 4)."""
    if prior_std < 0:
        raise ValueError(f"sample_initial_pose: prior_std must be >= 0, got {prior_std}")
    delta = prior_std * np.random.default_rng([int(seed), 5]).standard_normal(6)
    return np.asarray(T_true, dtype=float) @ exp_se3(delta)


def pose_consistency(poses, covs, gt) -> dict:
    """Per-step consistency and accuracy of an estimate against ground truth.

    poses, gt: (T, 4, 4) world_T_imu; covs: (T, 6, 6), right perturbation ``[v; ω]``.
    Returns for steps 1..T-1: ``err`` (T-1, 6) the error ``e = log(μ⁻¹ T_true)`` (IMU
    frame), ``std`` (T-1, 6) the filter's standard deviations ``sqrt(diag Σ)``,
    ``nees`` (6 dof), ``nees_pos`` (3), ``nees_rot`` (3), ``yaw_err`` (world z component
    of the rotation error, rad) and ``yaw_std`` (its std according to the filter,
    ``sqrt((R Σ_φφ Rᵀ)_zz)``); and the scalars ``ate`` (m, SE(3) alignment), ``rpe`` (m,
    translation RMSE over 10-frame pairs) and ``path_length`` (m, of the ground truth)."""
    poses, covs, gt = (np.asarray(a, dtype=float) for a in (poses, covs, gt))
    mu, S, T = poses[1:], covs[1:], gt[1:]
    e = pose_error(mu, T)  # (T-1, 6), IMU frame
    R = mu[:, :3, :3]
    phi_world = np.einsum("tij,tj->ti", R, e[:, 3:])  # R exp(φ^) = exp((Rφ)^) R
    S_rot_world = R @ S[:, 3:, 3:] @ np.swapaxes(R, 1, 2)
    return {
        "err": e,
        "std": np.sqrt(np.diagonal(S, axis1=1, axis2=2)),
        "nees": mahalanobis_sq(e, S),
        "nees_pos": mahalanobis_sq(e[:, :3], S[:, :3, :3]),
        "nees_rot": mahalanobis_sq(e[:, 3:], S[:, 3:, 3:]),
        "yaw_err": phi_world[:, 2],
        "yaw_std": np.sqrt(S_rot_world[:, 2, 2]),
        "ate": ate(poses, gt).rmse,
        "rpe": rpe(poses, gt, delta=min(RPE_DELTA, len(gt) - 1)).trans.rmse,
        "path_length": float(np.sum(np.linalg.norm(np.diff(gt[:, :3, 3], axis=0), axis=1))),
    }


def dead_reckoning_run(ds: Dataset, T0, prior_std: float):
    """Dead reckoning of ``ds`` from T0 with the prior std ``prior_std``: (poses, covs)."""
    sv, sw = default_noise(ds)
    return dead_reckoning(ds.twists, ds.tau, W=motion_noise(sv, sw, ds.tau), T0=T0,
                          Sigma0=prior_std**2 * np.eye(6))


def slam_run(ds: Dataset, T0, invariant: bool, prior_std: float, sigma_px: float,
             second_order: bool = False, msckf: bool = False) -> dict:
    """One filter run on ``ds`` from T0 (the joint EKF, ``invariant`` or not, or the MSCKF):
    its :func:`pose_consistency` figures, NIS histogram and mean and the gate's acceptance."""
    cfg = SlamConfig(sigma_px=sigma_px, prior_std=prior_std, invariant=invariant,
                     second_order=second_order)
    res = run_msckf(ds, cfg, T0=T0) if msckf else run_slam(ds, cfg, T0=T0)
    out = pose_consistency(res.poses, res.pose_covs, ds.gt_poses)
    s = res.stats
    tested = s["accepted"] + s["rejected_gate"]
    out.update(
        nis_hist=np.histogram(np.clip(res.nis, 0.0, NIS_BINS[-1]), bins=NIS_BINS)[0],
        nis_mean=float(np.mean(res.nis)) if len(res.nis) else float("nan"),
        n_nis=len(res.nis),
        accept_share=s["accepted"] / tested if tested else float("nan"),
    )
    return out


def dr_nees_run(seed: int, n_steps: int = 150, prior_std: float = DEFAULT_PRIOR_STD,
                every: int | None = None) -> dict:
    """Prediction only (dead reckoning with ``W = τ² diag(σ_v², σ_ω²)`` from the simulator)
    on the drive of ``seed``: the :func:`pose_consistency` dict (steps 1..T-1)."""
    ds = simulate_drive(seed, n_steps, 1.0, every)  # the pixels do not matter here
    T0 = sample_initial_pose(ds.gt_poses[0], prior_std, seed)
    poses, covs = dead_reckoning_run(ds, T0, prior_std)
    return pose_consistency(poses, covs, ds.gt_poses)


def slam_nees_run(seed: int, n_steps: int = 150, invariant: bool = False,
                  prior_std: float = DEFAULT_PRIOR_STD, sigma_px: float = 1.0,
                  every: int | None = None, second_order: bool = False,
                  msckf: bool = False) -> dict:
    """The joint SLAM EKF (``SlamConfig(sigma_px, prior_std, invariant, second_order)``,
    other fields at their defaults), or with ``msckf`` the invariant MSCKF
    (:func:`~vislam_lib.core.slam.msckf.run_msckf`), on the drive of ``seed``, from the
    sampled initial pose: the :func:`pose_consistency` dict plus the NIS figures (see the
    module notes; the MSCKF has no per-observation NIS: ``nis_mean`` is NaN)."""
    ds = simulate_drive(seed, n_steps, sigma_px, every)
    T0 = sample_initial_pose(ds.gt_poses[0], prior_std, seed)
    return slam_run(ds, T0, invariant, prior_std, sigma_px, second_order, msckf)


def compare_nees_run(seed: int, n_steps: int = 150, prior_std: float = DEFAULT_PRIOR_STD,
                     sigma_px: float = 1.0, every: int | None = None) -> dict:
    """Dead reckoning, the standard EKF and the invariant EKF on the SAME drive and initial
    pose of ``seed``: ``{"dr": ..., "ekf": ..., "iekf": ...}`` (dicts as
    :func:`dr_nees_run` and :func:`slam_nees_run`). One simulation for the three."""
    ds = simulate_drive(seed, n_steps, sigma_px, every)
    T0 = sample_initial_pose(ds.gt_poses[0], prior_std, seed)
    poses, covs = dead_reckoning_run(ds, T0, prior_std)
    return {"dr": pose_consistency(poses, covs, ds.gt_poses),
            "ekf": slam_run(ds, T0, False, prior_std, sigma_px),
            "iekf": slam_run(ds, T0, True, prior_std, sigma_px)}


def lesson_slam_run(job) -> dict:
    """One SLAM run on a lesson dataset, for running several on both cores.

    job: ``(name, invariant)`` with name "short" or "long" (``datasets.load_lesson``); the
    filter is ``SlamConfig(invariant=invariant)`` (every other field at its default) from
    the ground-truth first pose. Returns ``poses`` (T, 4, 4), ``pose_covs`` (T, 6, 6),
    ``landmarks`` (M, 3) (NaN where never initialized), ``nis_mean`` and
    ``accept_share``."""
    from ..data.lesson_sets import load_lesson

    name, invariant = job
    ds = load_lesson(name, quiet=True)
    res = run_slam(ds, SlamConfig(invariant=bool(invariant)))
    s = res.stats
    return {"poses": res.poses, "pose_covs": res.pose_covs, "landmarks": res.landmarks,
            "nis_mean": float(np.mean(res.nis)),
            "accept_share": s["accepted"] / max(s["accepted"] + s["rejected_gate"], 1)}
