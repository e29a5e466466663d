"""Lesson 07: the experiments it shows (experiments.filter_vs_batch: the first-sighting
Jacobian error, stereo depth samples and their second-order bias, the lag sweep), its
figures (lessons.figures.optimum) and its widget (lessons.widgets.lesson07), drawn without a
kernel."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core.camera import stereo_depth_std
from vislam_lib.data.sim import BASELINE, K_KITTI360, imu_T_cam_kitti360, simulate
from vislam_lib.experiments import filter_vs_batch as F
from vislam_lib.lessons import figures
from vislam_lib.lessons.widgets import draw_lag, lag_explorer

FB = K_KITTI360[0, 0] * BASELINE


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=40, seed=7)


@pytest.fixture(scope="module")
def sweep(drive):
    return F.lag_sweep(drive, lags=(1.0, 2.0))


# ------------------------------------------------------------------ the experiments
def test_depth_samples_match_the_gaussian_near_and_the_second_order_bias():
    near = F.depth_samples(8.0, K_KITTI360[0, 0], BASELINE, 1.0, n=200000, rng=1)
    assert abs(near.std() / stereo_depth_std(8.0, K_KITTI360[0, 0], BASELINE) - 1) < 0.02
    for z in (15.0, 25.0):
        s = F.depth_samples(z, K_KITTI360[0, 0], BASELINE, 1.0, n=400000, rng=2)
        assert abs((s.mean() - z) / F.depth_bias(z, K_KITTI360[0, 0], BASELINE) - 1) < 0.15
    far = F.depth_samples(40.0, K_KITTI360[0, 0], BASELINE, 1.0, n=100000, rng=3)
    skew = np.mean((far - far.mean()) ** 3) / far.std() ** 3
    assert skew > 1.0 and far.mean() > 41.0  # not Gaussian: skewed and biased far
    assert np.isclose(F.depth_bias(10.0, 1.0, FB, 1.0), 1000 * 2 / FB**2)


def test_depth_samples_reject_negative_disparities():
    s = F.depth_samples(300.0, K_KITTI360[0, 0], BASELINE, 1.0, n=10000, rng=4)
    assert len(s) < 10000 and (s > 0).all()


def test_the_first_sighting_jacobian_error_grows_with_depth():
    err = F.jacobian_error([5.0, 20.0, 40.0], K_KITTI360, BASELINE, imu_T_cam_kitti360(),
                           n=3000, rng=5)
    assert err[0] < err[1] < err[2]
    assert 0.005 < err[0] < 0.03 and 0.07 < err[2] < 0.17  # measured 1.4 % and 11.7 %
    assert F.jacobian_error([20.0], K_KITTI360, BASELINE, imu_T_cam_kitti360(), sigma_px=0.0,
                            n=10, rng=5)[0] < 1e-12


def test_lag_sweep(drive, sweep):
    T = drive.n_steps
    assert sweep.lags == (1.0, 2.0) and sweep.t.shape == (T,)
    for lag in sweep.lags:
        filt, smooth = sweep.errors[lag]
        assert filt.shape == smooth.shape == (T,)
        assert np.isclose(filt[-1], smooth[-1])  # the newest pose is the window's last
    assert sweep.ate_batch < sweep.ate_ekf
    assert max(sweep.ate[1.0]) < sweep.ate_ekf


# ------------------------------------------------------------------ figures and widget
def test_draw_estimators(drive):
    rows = F.compare(drive, ["dead reckoning", "batch optimum"])
    fig, axes = plt.subplots(1, 2)
    lines = figures.draw_estimators(axes, drive.time_stamps - drive.time_stamps[0],
                                    drive.gt_poses, rows)
    assert [ln.get_label().split(":")[0] for ln in lines] == ["dead reckoning", "batch optimum"]
    assert lines[1].get_color() == figures.ESTIMATOR_COLORS["batch optimum"]
    assert len(lines[0].get_xdata()) == drive.n_steps - 1


def test_draw_depth_histogram_and_jacobian_error():
    s = F.depth_samples(40.0, K_KITTI360[0, 0], BASELINE, n=5000, rng=6)
    fig, (a, b) = plt.subplots(1, 2)
    _, gauss = figures.draw_depth_histogram(a, s, 40.0, 6.8, 1.2)
    assert "40 ± 6.80 m" in gauss.get_label()
    labels = [ln.get_label() for ln in a.lines]
    assert any(lb.startswith("second order 41.20") for lb in labels)
    line = figures.draw_jacobian_error(b, [5, 10], [0.01, 0.02])
    assert np.allclose(line.get_ydata(), [1.0, 2.0])


def test_draw_lag_is_labelled(sweep):
    fig = draw_lag(sweep, 2.0)
    ax, ax_l = fig.axes
    assert {ln.get_label() for ln in ax.lines} == {"EKF", "smoother, filtering",
                                                  "smoother, smoothed", "batch optimum"}
    assert "lag 2 s" in fig._suptitle.get_text()
    with pytest.raises(ValueError, match="lag must be one of"):
        draw_lag(sweep, 3.0)


def test_lag_explorer_redraws_on_release(sweep):
    seen = []
    box = lag_explorer(sweep, lag=1.0, draw=lambda s, lag: seen.append(lag))
    slider = box.children[0].children[0]
    assert slider.continuous_update is False and slider.value == 1.0
    slider.value = 2.0
    assert seen[-1] == 2.0
