"""The map over time (vislam_lib.experiments.map_history): the recorded history is the mapping
filter's own state (map_landmarks with its record callback), step by step."""

from dataclasses import replace

import numpy as np
import pytest

from vislam_lib.core.errors import InputError
from vislam_lib.core.mapping import OUTCOMES, map_landmarks
from vislam_lib.core.metrics import GATE_CHI2_4
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.map_history import record_mapping


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=120, seed=21)


@pytest.fixture(scope="module")
def history(drive):
    return record_mapping(drive, drive.gt_poses)


def test_record_mapping_ends_in_the_map_of_map_landmarks(drive, history):
    res = map_landmarks(drive, drive.gt_poses)
    ids, means, covs, n_upd = history.state_at(drive.n_steps - 1)
    assert np.array_equal(ids, np.flatnonzero(res.initialized))
    assert np.array_equal(means, res.means[ids]) and np.array_equal(covs, res.covs[ids])
    c = history.counts()
    assert c == {"initialized": res.n_initialized, "updated": res.used,
                 "gated": res.rejected_gate, "geometry": res.rejected_geometry}
    assert sum(c.values()) == drive.n_observations
    assert n_upd.sum() == res.used
    # the NIS of the accepted rows are the ones map_landmarks reports, in the same order
    accepted = history.outcome == OUTCOMES.index("updated")
    assert np.allclose(history.nis[accepted], res.nis)
    assert (history.nis[history.outcome == OUTCOMES.index("gated")] > GATE_CHI2_4).all()
    assert np.isnan(history.nis[history.outcome == OUTCOMES.index("initialized")]).all()


def test_state_at_a_step_is_the_map_of_the_data_up_to_that_step(drive, history):
    step = 47
    part = subsample(drive, first=step + 1)
    res = map_landmarks(part, part.gt_poses)
    ids, means, covs, _ = history.state_at(step)
    assert np.array_equal(ids, np.flatnonzero(res.initialized))
    assert np.allclose(means, res.means[ids], atol=1e-12)
    assert np.allclose(covs, res.covs[ids], atol=1e-12)
    with pytest.raises(ValueError, match="step must be in"):
        history.state_at(drive.n_steps)


def test_used_at_and_landmark_errors(drive, history):
    step = 60
    a, b = drive.step_starts[step], drive.step_starts[step + 1]
    used = history.used_at(step)
    rows = np.isin(history.outcome[a:b], [OUTCOMES.index("updated"),
                                          OUTCOMES.index("initialized")])
    assert np.array_equal(used, drive.obs_landmark[a:b][rows]) and 10 < len(used) <= b - a
    ids, means, _, _ = history.state_at(step)
    err = history.landmark_errors(ids, means)
    assert np.allclose(err, np.linalg.norm(means - drive.gt_landmarks[ids], axis=1))
    assert np.median(err) < 1.0
    assert replace(history, gt_landmarks=None).landmark_errors(ids, means) is None


def test_landmark_ellipses_only_shrink(history):
    """An EKF update with known poses subtracts K S Kᵀ ⪰ 0: no covariance ever grows, so
    every ellipse the widget draws shrinks (or stays) from one sighting to the next."""
    ok = np.isfinite(history.means[:, 0])
    order = np.lexsort((np.arange(len(ok)), history.landmark))
    order = order[ok[order]]  # rows after which the landmark exists
    lm, tr = history.landmark[order], np.trace(history.covs[order], axis1=1, axis2=2)
    same = lm[1:] == lm[:-1]
    assert same.sum() > 1000
    assert (tr[1:][same] <= tr[:-1][same] * (1 + 1e-12)).all()
    # and shrink a lot: a landmark seen 10 times ends with a far smaller ellipse
    upd = history.outcome[order] == OUTCOMES.index("updated")
    starts = np.r_[True, lm[1:] != lm[:-1]]
    ratio = []
    for j in np.unique(lm):
        rows = np.flatnonzero(lm == j)
        if upd[rows].sum() >= 9 and starts[rows[0]]:
            ratio.append(tr[rows[-1]] / tr[rows[0]])
    assert len(ratio) > 50 and np.median(ratio) < 0.2


def test_record_mapping_marks_outliers_as_gated():
    ds = simulate(n_steps=100, seed=11, outlier_rate=0.05)
    h = record_mapping(ds, ds.gt_poses)
    tried = np.isin(h.outcome, [OUTCOMES.index(k) for k in ("updated", "gated")])
    out = ds.gt_outlier & tried
    assert out.sum() > 100
    caught = h.counts(out)["gated"] / out.sum()
    kept = h.counts(~ds.gt_outlier & tried)["updated"] / (~ds.gt_outlier & tried).sum()
    # a 95% gate keeps at most ~95% of the inliers, fewer when an outlier started a track
    assert caught > 0.97 and 0.85 < kept < 0.96


def test_record_mapping_refuses_bad_poses(drive):
    with pytest.raises(InputError, match="poses of shape"):
        record_mapping(drive, drive.gt_poses[:-1])
