"""How long the joint filter keeps a landmark: a sweep over ``SlamConfig.max_age`` (the
"predict, then move" widget of lesson 04).

- :func:`miss_observations`: the same drive with a share of its observations missing, as
  when a feature tracker loses a feature for a frame and finds it again;
- :func:`max_age_sweep`: one SLAM run per ``max_age`` (a :class:`WindowRun` each), with the
  ATE, the map error, the re-initialized landmarks, the state size and the update time.

Each run takes up to a few seconds (``max_age=None`` keeps every landmark), so a lesson runs
the sweep once and its widget picks among the results.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from ..core.metrics import ate, map_rmse

__all__ = ["WindowRun", "miss_observations", "max_age_sweep", "DEFAULT_AGES"]

DEFAULT_AGES = (1, 2, 3, 5, 8, 15, None)


@dataclass
class WindowRun:
    """One SLAM run with ``max_age`` (None: every landmark kept): ``ate`` and ``map_rmse``
    (m, against ground truth), ``reinitialized`` (landmarks dropped and then started again
    as new ones), ``accepted`` (observations used in an update), ``state_size`` and
    ``update_time`` (T,) per step (the state dimension N; s), ``seconds`` (the whole run)."""

    max_age: int | None
    ate: float
    map_rmse: float
    reinitialized: int
    accepted: int
    state_size: np.ndarray
    update_time: np.ndarray
    seconds: float

    @property
    def label(self) -> str:
        return "keep all" if self.max_age is None else str(self.max_age)

    @property
    def max_state(self) -> int:
        return int(self.state_size.max())

    @property
    def ms_per_step(self) -> float:
        """Mean update time per step with an update (ms)."""
        t = self.update_time[self.update_time > 0]
        return float(t.mean() * 1e3) if len(t) else 0.0


def miss_observations(ds, share: float, seed: int = 0):
    """A copy of the Dataset ``ds`` without a random ``share`` (0 .. 1) of its observations
    (each missing independently): tracks get gaps, and a landmark comes back after them."""
    if not 0.0 <= share < 1.0:
        raise ValueError(f"miss_observations: share must be in [0, 1), got {share}")
    keep = np.random.default_rng(seed).uniform(size=ds.n_observations) >= share
    return replace(ds, obs_step=ds.obs_step[keep], obs_landmark=ds.obs_landmark[keep],
                   obs_z=ds.obs_z[keep],
                   gt_outlier=None if ds.gt_outlier is None else ds.gt_outlier[keep],
                   meta=dict(ds.meta, missed_share=float(share)))


def max_age_sweep(ds, ages=DEFAULT_AGES, config=None) -> list[WindowRun]:
    """One run of the joint filter on ``ds`` (with ground truth) per ``max_age`` in ``ages``
    (None: keep every landmark), the other settings from ``config`` (default
    ``SlamConfig()``). Returns the :class:`WindowRun` of each, in the order of ``ages``."""
    from ..core.slam import SlamConfig, run_slam

    if ds.gt_poses is None or ds.gt_landmarks is None:
        raise ValueError("max_age_sweep: the dataset has no ground truth to compare with")
    config = config or SlamConfig()
    runs = []
    for age in ages:
        t0 = time.perf_counter()
        r = run_slam(ds, replace(config, max_age=age))
        seconds = time.perf_counter() - t0
        runs.append(WindowRun(age, ate(r.poses, ds.gt_poses).rmse,
                              map_rmse(r.landmarks, ds.gt_landmarks),
                              int(r.stats["reinitialized"]), int(r.stats["accepted"]),
                              np.asarray(r.state_size), np.asarray(r.update_time), seconds))
    return runs
