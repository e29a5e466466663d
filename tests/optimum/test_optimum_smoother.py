"""The fixed-lag smoother: with a lag longer than the drive it is the batch optimum; with a
short one it is causal (its estimate at step t ignores what comes later), keeps a bounded
window, and still beats the filter."""

import dataclasses
import math

import numpy as np
import pytest

from vislam_lib.core.errors import InputError
from vislam_lib.core.lie import log_so3
from vislam_lib.core.metrics import ate, nees
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data.sim import simulate
from vislam_lib.optimum import batch_optimum, check_lag, fixed_lag_smoother


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=60, seed=2)


def _rotation_gap(A, B) -> float:
    return float(np.abs(log_so3(np.swapaxes(A[:, :3, :3], 1, 2) @ B[:, :3, :3])).max())


def test_a_lag_longer_than_the_drive_is_the_batch_optimum(drive):
    batch = batch_optimum(drive, init="dead-reckoning", covariances=False,
                          relative_tol=1e-10, absolute_tol=1e-10)
    sm = fixed_lag_smoother(drive, lag=10 * drive.duration, covariances=False, iterations=3)
    gap = np.abs(sm.smoothed_poses[:, :3, 3] - batch.poses[:, :3, 3]).max()
    assert gap < 1e-4, gap  # measured 2e-5 m; one iteration per step leaves 2.6e-3 m
    assert _rotation_gap(sm.smoothed_poses, batch.poses) < 1e-5
    np.testing.assert_allclose(sm.poses[-1], sm.smoothed_poses[-1])  # newest = smoothed
    known = batch.initialized
    assert np.array_equal(sm.initialized, known)
    assert np.abs(sm.landmarks[known] - batch.landmarks[known]).max() < 1e-2


def _changed_after(ds, k: int):
    """``ds`` with every measurement after step k changed: the pixels of steps > k moved by
    3 px, the velocities that drive steps k+1 -> k+2 and later scaled."""
    z = ds.obs_z.copy()
    z[ds.obs_step > k] += 3.0
    v, w = ds.linear_velocity.copy(), ds.angular_velocity.copy()
    v[k + 1:] *= 1.1
    w[k + 1:] *= 0.9
    return dataclasses.replace(ds, obs_z=z, linear_velocity=v, angular_velocity=w)


def test_the_filtering_estimate_is_causal(drive):
    k = 30
    a = fixed_lag_smoother(drive, lag=1.0)
    b = fixed_lag_smoother(_changed_after(drive, k), lag=1.0)
    np.testing.assert_allclose(b.poses[:k + 1], a.poses[:k + 1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.pose_covs[:k + 1], a.pose_covs[:k + 1], rtol=0, atol=1e-15)
    assert np.abs(b.poses[k + 1:, :3, 3] - a.poses[k + 1:, :3, 3]).max() > 1e-3
    # the smoothed poses of the window are not causal: later data moved them
    assert np.abs(b.smoothed_poses[k - 2:k + 1, :3, 3] - a.smoothed_poses[k - 2:k + 1, :3, 3]
                  ).max() > 1e-6


def test_a_short_lag_keeps_a_small_window_and_beats_the_filter():
    ds = simulate(n_steps=120, seed=1)
    cfg = SlamConfig(sigma_px=ds.meta["sigma_px"])
    sm = fixed_lag_smoother(ds, cfg, lag=1.0)
    ekf = run_slam(ds, cfg)
    assert sm.stats["max_state"] < 0.25 * (6 * ds.n_steps + 3 * sm.stats["initialized"])
    a_sm, a_ekf = ate(sm.poses, ds.gt_poses).rmse, ate(ekf.poses, ds.gt_poses).rmse
    assert a_sm < 0.6 * a_ekf, (a_sm, a_ekf)  # measured 0.12 m against 0.39 m
    mean_nees = np.mean(nees(sm.poses[1:], sm.pose_covs[1:], ds.gt_poses[1:]))
    assert 2 < mean_nees < 20, mean_nees


@pytest.mark.parametrize("lag", [0, -1.0, math.nan, True, "1"])
def test_a_bad_lag_is_refused(lag):
    with pytest.raises(InputError, match="lag must be a number of seconds > 0"):
        check_lag(lag)


def test_no_lag_means_no_marginalization():
    assert check_lag(None) == math.inf and check_lag(2) == 2.0
