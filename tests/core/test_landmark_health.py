"""Landmarks seeded by a wrong association are dropped and seeded again
(core.slam.landmark_health): the binomial rule, the status of every observation, and on a
short simulated drive with 2 % wrong associations the outliers rejected and the correct
observations kept, against the filter without the rule."""

import numpy as np
import pytest
from scipy import stats

from vislam_lib.core.errors import InputError
from vislam_lib.core.metrics import ate, nis_gate
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.core.slam.landmark_health import (
    SEED,
    SEED_DROPPED,
    STATUS,
    LandmarkHealth,
    outlier_figures,
)
from vislam_lib.data.sim import simulate


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=300, seed=1, outlier_rate=0.02)


@pytest.fixture(scope="module")
def runs(drive):
    cfgs = {"plain": SlamConfig(), "drop": SlamConfig(drop_p=0.01, gate=nis_gate(4, 0.999)),
            "student-t + drop": SlamConfig(drop_p=0.01, robust="student-t")}
    return {k: run_slam(drive, c) for k, c in cfgs.items()}


def test_the_rule_is_a_binomial_tail_with_two_rejections_at_least():
    h = LandmarkHealth(n_landmarks=4, alpha=0.05, drop_p=0.01)
    h.seeded(np.arange(4), np.arange(4))
    yes, no = np.ones(4, bool), np.zeros(4, bool)
    # landmark 0 rejected twice in two tests, 1 once then accepted, 2 accepted 3 times
    assert h.failing(np.arange(4), yes, np.array([1, 1, 0, 0], bool)).tolist() == []
    assert h.failing(np.arange(4), yes, np.array([1, 0, 0, 0], bool)).tolist() == [0]
    assert stats.binom.sf(1, 2, 0.05) < 0.01 < stats.binom.sf(0, 1, 0.05)
    # a tiny α never drops at one rejection (a later wrong association looks the same)
    h = LandmarkHealth(n_landmarks=1, alpha=1e-6, drop_p=0.01)
    h.seeded(np.array([0]), np.array([0]))
    assert h.failing(np.array([0]), yes[:1], yes[:1]).tolist() == []
    # re-seeding resets the counts
    h.seeded(np.array([0]), np.array([7]))
    assert h.tests[0] == h.rejections[0] == 0 and h.seed_row[0] == 7
    assert h.failing(np.array([0]), no[:1], no[:1]).tolist() == []
    with pytest.raises(InputError, match="drop_p"):
        SlamConfig(drop_p=1.5)


def test_every_observation_gets_a_status(drive, runs):
    for r in runs.values():
        s, c = r.obs_status, r.stats
        assert s.shape == (len(drive.obs_step),) and set(np.unique(s)) <= set(range(len(STATUS)))
        assert (s == 1).sum() == c["accepted"] and (s == 2).sum() == c["rejected_gate"]
        assert ((s == SEED) | (s == SEED_DROPPED)).sum() == c["initialized"]
        assert (c["accepted"] + c["rejected_gate"] + c["rejected_geometry"] + c["initialized"]
                == c["observations"])
    assert runs["plain"].stats["dropped"] == 0
    assert (runs["drop"].obs_status == SEED_DROPPED).sum() == runs["drop"].stats["dropped"]


def test_outlier_seeded_landmarks_are_dropped(drive, runs):
    f = {k: outlier_figures(r.obs_status, drive.gt_outlier) for k, r in runs.items()}
    plain, drop, rob = f["plain"], f["drop"], f["student-t + drop"]
    assert plain["outlier_seeds"] > 20 and plain["outlier_seeds_dropped"] == 0
    assert plain["outliers_rejected"] < 0.95 and plain["inliers_kept"] < 0.95  # the fault
    for g in (drop, rob):
        assert g["outlier_seeds_dropped"] >= 0.95 * g["outlier_seeds"]
        assert g["outliers_rejected"] >= 0.985, g
        assert g["inliers_kept"] >= 0.97, g
    # few correctly seeded landmarks are dropped: a drop is mostly a wrong seed
    seeds_bad = drive.gt_outlier & (runs["drop"].obs_status == SEED_DROPPED)
    assert seeds_bad.sum() >= 0.4 * runs["drop"].stats["dropped"]
    for k in ("drop", "student-t + drop"):
        assert (ate(runs[k].poses, drive.gt_poses).rmse
                < ate(runs["plain"].poses, drive.gt_poses).rmse)
