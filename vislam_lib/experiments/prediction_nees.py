"""Is the EKF prediction honest? Dead reckoning against ground truth (lesson 02).

- :func:`prediction_nees_run`: one Monte Carlo run for ``montecarlo.run_monte_carlo``: simulate
  a drive with a seed, dead-reckon its measured velocities with ``k · W`` for each scale ``k``,
  and return the NEES of every step against the ground truth;
- :func:`coarse_dead_reckoning`: dead reckoning of a dataset that keeps only every ``every``-th
  velocity sample (a longer time step), with the W that the sensor noise gives for that step;
- :func:`position_error`: the world-frame position error of a trajectory and its standard
  deviation from the right-perturbation covariance.

All functions are module-level, so that worker processes can import them.

>>> nees = prediction_nees_run(0, w_scales=(1.0, 0.1), n_steps=20)
>>> nees.shape
(2, 19)
>>> bool(np.allclose(nees[1], 10 * nees[0]))  # Σ0 = 0: Σ is linear in W
True
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..core.errors import InputError
from ..core.metrics import nees
from ..core.predict import dead_reckoning, motion_noise
from ..data.sim import DEFAULT_SIGMA_V, DEFAULT_SIGMA_W, simulate

__all__ = ["prediction_nees_run", "DeadReckoning", "coarse_dead_reckoning", "position_error",
           "as_w_scales"]


def as_w_scales(w_scales) -> np.ndarray:
    """(S,) the scales of W to try, each finite and > 0, or an InputError."""
    s = np.atleast_1d(np.asarray(w_scales, dtype=float))
    if s.ndim != 1 or s.size == 0 or not np.all(np.isfinite(s) & (s > 0)):
        raise InputError(f"expected one or more finite W scales > 0, got {w_scales!r}")
    return s


def prediction_nees_run(seed: int, w_scales=(1.0,), n_steps: int = 250,
                        scenario: str = "urban", sigma_v: float = DEFAULT_SIGMA_V,
                        sigma_w: float = DEFAULT_SIGMA_W, W=None) -> np.ndarray:
    """NEES of dead reckoning one simulated drive: (S, n_steps - 1) for S scales.

    The simulator (``sim.simulate(scenario, n_steps, seed, sigma_v=, sigma_w=)``) adds white
    noise of std ``σ_v``, ``σ_ω`` to every velocity sample. The prediction starts at the true
    first pose with ``Σ0 = 0`` and uses ``k · W`` for each scale ``k`` of ``w_scales``, where
    ``W = motion_noise(σ_v, σ_ω, τ_t)`` per step (the matched noise) unless a (6, 6) ``W`` is
    given (a constant W, as the report uses). Row s, column t-1 is
    ``e_tᵀ Σ_t⁻¹ e_t`` with ``e_t = log(μ_t⁻¹ T_t)``, for the steps t = 1 .. n_steps-1
    (step 0 is exact and has no NEES)."""
    scales = as_w_scales(w_scales)
    if int(n_steps) < 2:
        raise InputError(f"prediction_nees_run: expected n_steps >= 2, got {n_steps}")
    ds = simulate(scenario, n_steps=int(n_steps), seed=int(seed), sigma_v=sigma_v,
                  sigma_w=sigma_w)
    if W is None:
        base = motion_noise(sigma_v, sigma_w, ds.tau)
    else:
        base = np.asarray(W, dtype=float)
        if base.shape != (6, 6):
            raise InputError(f"prediction_nees_run: expected W of shape (6, 6), got {base.shape}")
    gt = ds.gt_poses
    out = np.empty((scales.size, ds.n_steps - 1))
    for i, k in enumerate(scales):
        poses, covs = dead_reckoning(ds.twists, ds.tau, W=k * base, T0=gt[0])
        out[i] = nees(poses[1:], covs[1:], gt[1:])
    return out


class DeadReckoning(NamedTuple):
    """Dead reckoning at a coarser time step: the kept ``steps`` (n,) of the dataset, their
    times ``t`` (n,) in s from the first, ``poses`` (n, 4, 4), ``covs`` (n, 6, 6) (right
    perturbation), the per-step noise ``W`` (n-1, 6, 6) and the ground truth ``gt``
    (n, 4, 4) at the kept steps (None when the dataset has none)."""

    steps: np.ndarray
    t: np.ndarray
    poses: np.ndarray
    covs: np.ndarray
    W: np.ndarray
    gt: np.ndarray | None


def coarse_dead_reckoning(ds, every: int = 1, w_scale: float = 1.0, sigma_v=None,
                          sigma_w=None) -> DeadReckoning:
    """Dead-reckon ``ds`` with every ``every``-th velocity sample only, each held for the
    longer step ``τ' = t_{k+every} - t_k`` (zero-order hold), from the true first pose
    (identity without ground truth), with ``W = w_scale · τ'² diag(σ_v² I, σ_ω² I)``.

    ``sigma_v``/``sigma_w`` default to the dataset's ``meta`` (the simulator's noise). One
    sample's noise is held for all of τ', so the matched W grows like τ'²."""
    every = int(every)
    if every < 1 or every >= ds.n_steps:
        raise InputError(f"coarse_dead_reckoning: expected 1 <= every < {ds.n_steps}, "
                         f"got {every}")
    if not (np.isfinite(w_scale) and w_scale >= 0):
        raise InputError(f"coarse_dead_reckoning: expected a W scale >= 0, got {w_scale}")
    sv = ds.meta.get("sigma_v") if sigma_v is None else sigma_v
    sw = ds.meta.get("sigma_w") if sigma_w is None else sigma_w
    if sv is None or sw is None:
        raise InputError("coarse_dead_reckoning: the dataset's meta has no sigma_v/sigma_w; "
                         "pass sigma_v= and sigma_w=")
    steps = np.arange(0, ds.n_steps, every)
    stamps = ds.time_stamps[steps]
    tau = np.diff(stamps)
    W = w_scale * motion_noise(float(sv), float(sw), tau)
    gt = None if ds.gt_poses is None else ds.gt_poses[steps]
    T0 = np.eye(4) if gt is None else gt[0]
    poses, covs = dead_reckoning(ds.twists[steps], tau, W=W, T0=T0)
    return DeadReckoning(steps, stamps - stamps[0], poses, covs, W, gt)


def position_error(est, gt, covs) -> tuple[np.ndarray, np.ndarray]:
    """World-frame position error ``p_gt - p_est`` (T, 3) and its standard deviation (T, 3).

    With ``T_true = μ exp(δ^)`` the true position is ``p + R J(φ) ρ ≈ p + R ρ``, so to first
    order the error has covariance ``R Σ_vv Rᵀ`` (Σ_vv the translation block of (T, 6, 6)
    ``covs``, R the estimate's rotation); the std is the root of its diagonal."""
    est, gt, covs = (np.asarray(a, dtype=float) for a in (est, gt, covs))
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4) \
            or covs.shape != (len(est), 6, 6):
        raise InputError(f"position_error: expected est, gt (T, 4, 4) and covs (T, 6, 6), got "
                         f"{est.shape}, {gt.shape}, {covs.shape}")
    R = est[:, :3, :3]
    cov_w = R @ covs[:, :3, :3] @ np.swapaxes(R, 1, 2)
    sigma = np.sqrt(np.clip(np.diagonal(cov_w, axis1=1, axis2=2), 0.0, None))
    return gt[:, :3, 3] - est[:, :3, 3], sigma
