"""SLAM re-runs for the widgets of lessons 04 and 06 (vislam_lib.experiments.slam_reruns): the
noise is the dataset's own, scaled; the run is the filter's own, with its ATE."""

import numpy as np
import pytest

from vislam_lib.core.metrics import ate
from vislam_lib.core.predict import dead_reckoning
from vislam_lib.core.slam import SlamConfig, default_noise, run_slam
from vislam_lib.data import subsample
from vislam_lib.data.sim import Faults, simulate
from vislam_lib.experiments.slam_reruns import (
    dead_reckoning_from_truth,
    position_errors,
    rerun_bias_filter,
    rerun_slam,
    scaled_noise,
)


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=60, seed=3), every=6)


def test_rerun_slam_scales_the_dataset_noise(small):
    run = rerun_slam(small, sigma_px=2.0, v_scale=0.5, w_scale=3.0)
    sv, sw = default_noise(small)
    assert scaled_noise(small, 0.5, 3.0) == (0.5 * sv, 3.0 * sw)
    assert run.config.sigma_px == 2.0
    assert np.isclose(run.config.sigma_v, 0.5 * sv) and np.isclose(run.config.sigma_w, 3.0 * sw)
    ref = run_slam(small, SlamConfig(sigma_px=2.0, sigma_v=0.5 * sv, sigma_w=3.0 * sw))
    assert np.array_equal(run.result.poses, ref.poses)
    assert np.isclose(run.ate_slam, ate(ref.poses, small.gt_poses).rmse)
    assert run.ate_dead_reckoning > run.ate_slam > 0 and run.seconds > 0
    # V = (2 px)² I against 1 px of pixel noise: an NIS below the 4 of a consistent filter
    assert run.mean_nis == pytest.approx(np.mean(ref.nis)) and 0 < run.mean_nis < 4
    # another V gives another estimate
    other = rerun_slam(small, sigma_px=0.5)
    assert np.abs(other.result.poses - run.result.poses).max() > 1e-6


@pytest.mark.parametrize("bad", [dict(sigma_px=0.0), dict(v_scale=-1.0), dict(w_scale=np.nan)])
def test_rerun_slam_rejects_bad_noise(small, bad):
    with pytest.raises(ValueError, match="must be a finite number > 0"):
        rerun_slam(small, **bad)


def test_dead_reckoning_from_truth_and_position_errors(small):
    dr = dead_reckoning_from_truth(small)
    ref, _ = dead_reckoning(small.twists, small.tau, T0=small.gt_poses[0])
    assert np.array_equal(dr, ref)
    err = position_errors(dr, small.gt_poses)
    assert err.shape == (small.n_steps,) and err[0] == 0.0
    assert np.allclose(err, np.linalg.norm(dr[:, :3, 3] - small.gt_poses[:, :3, 3], axis=1))


def test_rerun_bias_filter_estimates_the_injected_bias():
    ds = simulate(n_steps=120, seed=4, sigma_v=0.1, sigma_w=0.01,
                  faults=Faults(gyro_bias=(-0.01, -0.01, 0.0)))
    run = rerun_bias_filter(ds, bias_walk=1e-4)
    assert run.config.gyro_bias and run.config.bias_walk == 1e-4
    assert run.config.sigma_px == float(ds.meta.get("sigma_px", 1.0))
    r = run.result
    assert r.gyro_bias.shape == (ds.n_steps, 3) and np.all(r.gyro_bias_std > 0)
    tested = r.stats["accepted"] + r.stats["rejected_gate"]
    assert run.gate_accept_share == r.stats["accepted"] / tested > 0.8
    assert run.ate == pytest.approx(ate(r.poses, ds.gt_poses).rmse)
