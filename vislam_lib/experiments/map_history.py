"""The map over time (lesson 03): the mapping filter's state after every observation.

:func:`record_mapping` runs ``core.mapping.map_landmarks`` (the one mapping loop) with a
``record`` callback and keeps, for every observation, the state of its landmark after it and
what became of it (:data:`~vislam_lib.core.mapping.OUTCOMES`), as a :class:`MapHistory`,
which the map widget scrubs through.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.mapping import OUTCOMES, map_landmarks
from ..core.metrics import GATE_CHI2_4

__all__ = ["MapHistory", "record_mapping"]


@dataclass
class MapHistory:
    """The mapping filter's state after every observation, rows aligned with the dataset's
    ``obs_step`` / ``obs_landmark`` (sorted by step).

    means: (n, 3) the observed landmark's mean after the row was processed (NaN until it is
    initialized); covs: (n, 3, 3); outcome: (n,) int8 index into ``mapping.OUTCOMES``;
    nis: (n,) the NIS of the residual (NaN where no update was tried); poses: (T, 4, 4)
    world_T_imu the map was built from; gt_poses, gt_landmarks: ground truth or None."""

    step: np.ndarray
    landmark: np.ndarray
    means: np.ndarray
    covs: np.ndarray
    outcome: np.ndarray
    nis: np.ndarray
    poses: np.ndarray
    n_landmarks: int
    gt_poses: np.ndarray | None = None
    gt_landmarks: np.ndarray | None = None

    @property
    def n_steps(self) -> int:
        return len(self.poses)

    def counts(self, rows=None) -> dict:
        """{outcome: number of observations} over all rows, or over ``rows`` (bool or index)."""
        out = self.outcome if rows is None else self.outcome[rows]
        return {name: int(np.sum(out == k)) for k, name in enumerate(OUTCOMES)}

    def state_at(self, step: int):
        """The map at the end of ``step``: ``(ids (k,), means (k, 3), covs (k, 3, 3),
        n_updates (k,))`` of the landmarks initialized by then, in index order;
        ``n_updates`` counts the observations that updated each one."""
        if not 0 <= step < self.n_steps:
            raise ValueError(f"state_at: step must be in [0, {self.n_steps - 1}], got {step}")
        end = int(np.searchsorted(self.step, step, side="right"))
        lm = self.landmark[:end]
        ids, first_rev = np.unique(lm[::-1], return_index=True)
        last = end - 1 - first_rev  # the last row of each landmark up to the step
        keep = np.isfinite(self.means[last, 0])
        ids, last = ids[keep], last[keep]
        upd = np.bincount(lm[self.outcome[:end] == OUTCOMES.index("updated")],
                          minlength=self.n_landmarks)
        return ids, self.means[last], self.covs[last], upd[ids]

    def used_at(self, step: int) -> np.ndarray:
        """The landmarks that the observations of ``step`` updated or started (ids, in the
        order of the data)."""
        a, b = np.searchsorted(self.step, [step, step + 1])
        used = np.isin(self.outcome[a:b], [OUTCOMES.index("updated"),
                                           OUTCOMES.index("initialized")])
        return self.landmark[a:b][used]

    def landmark_errors(self, ids, means):
        """Distances (k,) (m) of the landmark means (k, 3) of ``ids`` (k,) to the true
        landmarks, or None without ground truth."""
        if self.gt_landmarks is None:
            return None
        return np.linalg.norm(means - self.gt_landmarks[ids], axis=1)


def record_mapping(ds, poses, sigma_px: float = 1.0, gate: float | None = GATE_CHI2_4,
                   limits=None) -> MapHistory:
    """``mapping.map_landmarks`` step by step, keeping the state of every observed landmark
    after each of its observations (what the map widget scrubs through) and what became of
    each observation. Same arguments (``gate`` None: no gate), same final map: it is
    ``map_landmarks`` itself, with a ``record`` callback."""
    steps = []
    map_landmarks(ds, poses, sigma_px=sigma_px, gate=gate, limits=limits, record=steps.append)

    def rows(name, shape, dtype=float):  # the steps' rows, in the order of the data
        parts = [getattr(s, name) for s in steps]
        return np.concatenate(parts) if parts else np.zeros((0,) + shape, dtype=dtype)

    means, covs = rows("means", (3,)), rows("covs", (3, 3))
    outcome, nis = rows("outcome", (), np.int8), rows("nis", ())
    return MapHistory(step=ds.obs_step.copy(), landmark=ds.obs_landmark.copy(), means=means,
                      covs=covs, outcome=outcome, nis=nis, poses=np.asarray(poses, dtype=float),
                      n_landmarks=ds.n_landmarks, gt_poses=ds.gt_poses,
                      gt_landmarks=ds.gt_landmarks)
