"""The pixel noise told to the filter against the gate and the NIS, on heavy-tailed pixels
(lesson 06, the widget ``pixel_noise_explorer``).

:func:`heavy_tailed_pixels` makes a copy of a simulated drive whose pixel errors are a
mixture, most observations as simulated and a share with a much larger extra error, as the
real 03's residuals are (good tracks, and a minority off by pixels); :func:`sigma_px_sweep`
runs the filter once per σ_px on it and keeps what the widget draws (:class:`NoiseRun`), so
that moving the slider only picks a precomputed run.

Functions import the filter when called, so that a test can replace ``core.slam.run_slam``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..core.metrics import ate

__all__ = ["heavy_tailed_pixels", "NoiseRun", "sigma_px_sweep"]


def heavy_tailed_pixels(ds, share: float = 0.1, sigma_tail: float = 3.0, seed: int = 0):
    """A copy of ``ds`` where a random ``share`` of the observations gets an extra Gaussian
    error of std ``sigma_tail`` px on each of its four pixels (on top of the noise it has).
    ``meta["heavy_tail"]`` records ``share``, ``sigma_tail``, ``seed`` and ``changed`` (the
    number of observations changed; they are those whose pixels differ from ``ds``'s)."""
    if not 0 <= share < 1:
        raise ValueError(f"heavy_tailed_pixels: share must be in [0, 1), got {share}")
    if not (np.isfinite(sigma_tail) and sigma_tail >= 0):
        raise ValueError(f"heavy_tailed_pixels: sigma_tail must be a finite number >= 0, "
                         f"got {sigma_tail}")
    rng = np.random.default_rng(seed)
    mask = rng.random(len(ds.obs_z)) < share
    z = np.array(ds.obs_z, dtype=float, copy=True)
    z[mask] += sigma_tail * rng.standard_normal((int(mask.sum()), z.shape[1]))
    tail = {"share": float(share), "sigma_tail": float(sigma_tail), "seed": int(seed),
            "changed": int(mask.sum())}
    return replace(ds, obs_z=z, meta={**ds.meta, "heavy_tail": tail})


@dataclass
class NoiseRun:
    """One filter run told the pixel noise ``sigma_px``: ``gate_accept_share`` (the share of
    the tested observations the gate accepted), ``mean_nis`` (of the accepted residuals; 4
    if consistent, NaN without any), ``nis`` (every accepted NIS), ``ate`` (m, against
    ground truth; None without it), ``seconds`` (wall time of the filter)."""

    sigma_px: float
    gate_accept_share: float
    mean_nis: float
    nis: np.ndarray
    ate: float | None
    seconds: float


def sigma_px_sweep(ds, sigmas=(0.35, 0.5, 0.7, 1.0, 1.5, 2.0, 3.0), **config) -> dict:
    """{σ_px: :class:`NoiseRun`}: the joint EKF on ``ds`` once per pixel noise of ``sigmas``,
    every other field of ``SlamConfig(**config)`` unchanged. Raises ``FilterHealthError``
    when a run breaks down."""
    from ..core.slam import SlamConfig, run_slam

    runs = {}
    for s in sigmas:
        if not (np.isfinite(s) and s > 0):
            raise ValueError(f"sigma_px_sweep: every σ_px must be a finite number > 0, got {s}")
        t0 = time.perf_counter()
        r = run_slam(ds, SlamConfig(**{**config, "sigma_px": float(s)}))
        seconds = time.perf_counter() - t0
        tested = r.stats["accepted"] + r.stats["rejected_gate"]
        nis = np.asarray(r.nis, dtype=float)
        err = ate(r.poses, ds.gt_poses).rmse if ds.gt_poses is not None else None
        runs[float(s)] = NoiseRun(float(s), r.stats["accepted"] / max(tested, 1),
                                  float(nis.mean()) if len(nis) else float("nan"), nis, err,
                                  seconds)
    return runs
