"""The filter-against-optimum table: each estimator on the same drive with the same noise."""

import dataclasses

import numpy as np
import pytest

from vislam_lib.core.errors import InputError
from vislam_lib.core.metrics import ate
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.filter_vs_batch import ESTIMATORS, compare, mean_nees, table


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=50, seed=5)


def test_the_registry_holds_the_lessons_estimators():
    assert list(ESTIMATORS) == ["dead reckoning", "EKF", "invariant EKF", "invariant MSCKF",
                                "smoother (1 s)", "batch optimum"]


def test_compare_measures_each_estimator(drive):
    rows = compare(drive)
    by = {r.name: r for r in rows}
    assert list(by) == list(ESTIMATORS)
    for r in rows:
        assert r.poses.shape == (drive.n_steps, 4, 4) and r.time_s >= 0
        assert r.ate_m == pytest.approx(ate(r.poses, drive.gt_poses).rmse)
        assert r.mean_nees is not None and r.mean_nees > 0
    assert by["batch optimum"].ate_m < by["EKF"].ate_m < by["dead reckoning"].ate_m
    lines = table(rows)
    assert lines[0].split() == ["estimator", "ATE", "(m)", "NEES", "time", "(s)"]
    assert len(lines) == 1 + len(rows) and lines[-1].startswith("batch optimum")


def test_one_line_adds_an_estimator(drive):
    def ground_truth(ds, config):
        return ds.gt_poses, None

    rows = compare(drive, ["truth"], estimators={"truth": ground_truth})
    assert rows[0].ate_m < 1e-9 and rows[0].mean_nees is None
    assert "n/a" in table(rows)[1]


def test_bad_input_is_refused(drive):
    with pytest.raises(InputError, match=r"unknown estimator\(s\) \['UKF'\]"):
        compare(drive, ["UKF"])
    with pytest.raises(InputError, match="needs a drive with ground truth"):
        compare(dataclasses.replace(drive, gt_poses=None), ["EKF"])


def test_mean_nees_is_none_when_undefined(drive):
    covs = np.zeros((drive.n_steps, 6, 6))
    assert mean_nees(drive.gt_poses, covs, drive.gt_poses) is None
    assert mean_nees(drive.gt_poses, None, drive.gt_poses) is None
