"""Landmarks that fail their later observations are dropped and re-seeded.

A landmark enters the state from its first sighting, which no gate can test. If that
sighting is a wrong association, the landmark sits where no later (correct) observation
agrees with it, and the gate rejects them all. A correct landmark's later observations are
gated only by the gate's false alarms, independently at rate ``α = P(NIS > gate)`` (5 % for
the χ²₄ 95 % gate). So after n tests with g rejections, the evidence against the landmark
is the binomial tail

    p = P(X ≥ g | n, α) = Σ_{j ≥ g} C(n, j) αʲ (1 - α)ⁿ⁻ʲ,

and the landmark is dropped when ``p < drop_p`` and g ≥ 2 (at a rejection only). A single
rejection never suffices, however small α: a wrong seed and one wrong association later
are equally rare single events, while two rejections of a good landmark need two. With
α = 0.05 and ``drop_p`` = 0.01: two rejections in its first two tests (p = 0.0025), three
in its first five (p = 0.0012). A dropped landmark leaves the state exactly (its rows and
columns are deleted, as in marginalization; its wrong mean is not kept for the map) and is
seeded again at its next sighting (not from the rejected observation at hand, which may be
the wrong one).

Every observation row gets a status (``STATUS``), so that a simulated drive's
``gt_outlier`` says how many wrong associations were rejected (:func:`outlier_figures`).

>>> h = LandmarkHealth(n_landmarks=3, alpha=0.05, drop_p=0.01)
>>> h.seeded(np.array([0, 1]), np.array([10, 11]))
>>> h.failing(np.array([0, 1]), np.array([True, True]), np.array([True, False])).tolist()
[]
>>> h.failing(np.array([0, 1]), np.array([True, True]), np.array([True, False])).tolist()
[0]
"""

from __future__ import annotations

import numpy as np
from scipy import stats

__all__ = ["STATUS", "UNUSED", "UPDATE", "GATED", "SEED", "SEED_DROPPED", "LandmarkHealth",
           "outlier_figures"]

STATUS = ("unused", "update", "gated", "seed", "seed dropped")
"""What a run did with an observation: unused (behind the camera, or no landmark from it),
used in an update, rejected by the gate, seeded a landmark, seeded one later dropped."""
UNUSED, UPDATE, GATED, SEED, SEED_DROPPED = range(len(STATUS))


class LandmarkHealth:
    """Gate tests and rejections of each landmark id since its last seeding (arrays (M,),
    so that they survive the slot compaction of marginalization)."""

    def __init__(self, n_landmarks: int, alpha: float, drop_p: float):
        self.alpha, self.drop_p = float(alpha), float(drop_p)
        self.tests = np.zeros(n_landmarks, dtype=np.intp)
        self.rejections = np.zeros(n_landmarks, dtype=np.intp)
        self.seed_row = np.full(n_landmarks, -1, dtype=np.intp)

    @classmethod
    def of(cls, config, n_landmarks: int, gate: float | None):
        """The health check of a ``SlamConfig`` (None without ``drop_p`` or a gate). α is the
        gate's false-alarm rate under the model the filter assumes, χ²₄ beyond
        ``config.gate`` (a robust gate is placed to keep that rate)."""
        if config.drop_p is None or gate is None:
            return None
        return cls(n_landmarks, stats.chi2.sf(config.gate, 4), config.drop_p)

    def seeded(self, ids, rows) -> None:
        """Landmarks ``ids`` (k,) (re-)entered the state from the observation rows ``rows``."""
        self.tests[ids] = 0
        self.rejections[ids] = 0
        self.seed_row[ids] = rows

    def failing(self, ids, tested, rejected) -> np.ndarray:
        """Count the gate tests of landmarks ``ids`` (k,) (bool ``tested``, ``rejected``
        (k,)); return the ids rejected now, at least twice, whose tail ``P(X ≥ g | n, α)``
        is below drop_p."""
        ids = np.asarray(ids)
        self.tests[ids[tested]] += 1
        self.rejections[ids[rejected]] += 1
        now = ids[rejected]
        p = stats.binom.sf(self.rejections[now] - 1, self.tests[now], self.alpha)
        return now[(p < self.drop_p) & (self.rejections[now] >= 2)]


def outlier_figures(status, gt_outlier) -> dict:
    """How a run treated the simulator's wrong associations (``gt_outlier`` (n,) bool) and
    the correct observations, from ``SlamResult.obs_status`` (n,):

    - ``outliers_rejected``: share of the wrong associations neither used in an update nor
      the seed of a landmark kept (gated, unused, or a seed later dropped);
    - ``inliers_kept``: share of the correct observations used in an update or as the
      seed of a landmark kept;
    - ``gate_precision``: share of wrong associations among the gated observations;
    - counts: ``outliers``, ``inliers``, ``outlier_seeds`` (wrong associations that seeded
      a landmark), ``outlier_seeds_dropped``."""
    status, bad = np.asarray(status), np.asarray(gt_outlier, dtype=bool)
    if status.shape != bad.shape:
        raise ValueError(f"outlier_figures: status {status.shape} and gt_outlier {bad.shape} "
                         "must be aligned with the observation rows")
    used = (status == UPDATE) | (status == SEED)
    gated = status == GATED
    seeds = (status == SEED) | (status == SEED_DROPPED)
    return {
        "outliers": int(bad.sum()), "inliers": int((~bad).sum()),
        "outliers_rejected": float((~used[bad]).mean()) if bad.any() else float("nan"),
        "inliers_kept": float(used[~bad].mean()) if (~bad).any() else float("nan"),
        "gate_precision": float(bad[gated].mean()) if gated.any() else float("nan"),
        "outlier_seeds": int((seeds & bad).sum()),
        "outlier_seeds_dropped": int(((status == SEED_DROPPED) & bad).sum()),
    }
