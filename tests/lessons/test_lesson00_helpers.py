"""Lesson 00's helpers: the figures of vislam_lib.lessons.figures.planar and the two widgets of
vislam_lib.lessons.widgets.lesson00 (the gain against R/Q, the planar map over the steps),
drawn without a kernel."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.stats import chi2

from vislam_lib.core import kalman
from vislam_lib.data.planar_sim import simulate_planar_drive
from vislam_lib.lessons import figures
from vislam_lib.lessons.widgets import (
    draw_gain,
    draw_planar_map,
    gain_explorer,
    planar_map_explorer,
)


@pytest.fixture(scope="module")
def walk():
    rng = np.random.default_rng(0)
    truth = np.cumsum(rng.normal(0.0, 1.0, 80))
    return truth + rng.normal(0.0, 3.0, 80), truth


@pytest.fixture(scope="module")
def planar():
    drive = simulate_planar_drive(n_steps=200, n_landmarks=8, sigma_r=0.3, sigma_b=0.05,
                                  max_range=4.0, lap_steps=150, seed=1)
    slam = kalman.run_planar_slam(drive.controls, drive.dt, drive.M, drive.R, drive.gt_poses[0],
                                  obs_step=drive.obs_step, obs_id=drive.obs_id,
                                  obs_z=drive.obs_z, n_landmarks=len(drive.landmarks),
                                  gate=chi2.ppf(0.99, 2))
    dead = kalman.run_planar_slam(drive.controls, drive.dt, drive.M, drive.R, drive.gt_poses[0])
    return drive, slam, dead


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ the gain widget
@pytest.mark.parametrize("ratio", [0.01, 1.0, 9.0, 1000.0])
def test_draw_gain_draws_the_filter_and_the_steady_state(walk, ratio):
    z, truth = walk
    fig = draw_gain(z, truth, ratio=ratio)
    fig.canvas.draw()
    ax_k, ax_t = fig.axes[:2]
    est, var, gains = kalman.kf_1d(z, 1.0, ratio)
    assert np.allclose(_line(ax_t, "estimate").get_ydata(), est)
    curve = _line(ax_k, "steady-state gain")
    r, k = curve.get_xdata(), curve.get_ydata()
    assert np.all(np.diff(k) < 0)  # the gain falls as R/Q grows
    assert np.allclose(k**2 / (1 - k), 1 / r, rtol=1e-6)  # K²/(1-K) = Q/R: it has settled
    marker = next(ln for ln in ax_k.lines if ln.get_label().startswith("R/Q ="))
    assert np.isclose(marker.get_ydata()[0], gains[-1])
    (inset,) = ax_k.child_axes
    assert np.allclose(_line(inset, "gain per step").get_ydata(), gains) and gains[0] == 1.0
    plt.close(fig)


def test_gain_explorer_slider_calls_the_drawing(walk):
    z, truth = walk
    calls = []
    box = gain_explorer(z, truth, ratio=9.0, draw=lambda *a: calls.append(a))
    sliders, _out = box.children
    (slider,) = sliders.children
    assert slider.description == "R / Q" and slider.continuous_update is False
    assert (slider.base, slider.min, slider.max) == (10, -2, 3)
    assert len(calls) == 1 and calls[0][2] == 9.0 and calls[0][0] is z
    slider.value = 100.0
    assert calls[-1][2] == 100.0


def test_gain_explorer_default_drawing_runs(walk):
    box = gain_explorer(*walk)
    box.children[0].children[0].value = 0.1
    assert plt.get_fignums() == []  # the callback closes its figure


# ------------------------------------------------------------------ the planar widget
@pytest.mark.parametrize("step", [1, 60, 200])
def test_draw_planar_map_draws_the_state_at_the_step(planar, step):
    drive, slam, dead = planar
    fig = draw_planar_map(drive, slam, step, dead_reckoning=dead)
    fig.canvas.draw()
    ax_map, ax_std = fig.axes
    xy = np.stack(_line(ax_map, "SLAM").get_data(), axis=1)
    assert np.allclose(xy, slam.poses[:step + 1, :2])
    assert np.allclose(np.stack(_line(ax_map, "dead reckoning").get_data(), axis=1),
                       dead.poses[:step + 1, :2])
    seen = np.isfinite(slam.landmarks[step, :, 0])
    # one ellipse for the pose, one per landmark seen so far, sized by its covariance
    ells = [p for p in ax_map.patches if type(p).__name__ == "Ellipse"]
    assert len(ells) == 1 + seen.sum()
    for e, C in zip(ells[1:], slam.landmark_covs[step, seen], strict=True):
        assert np.isclose(e.width, 2 * 2.0 * np.sqrt(np.linalg.eigvalsh(C)[1]))
    pose = _line(ax_std, "pose")
    assert np.allclose(pose.get_ydata(), np.sqrt(np.trace(slam.pose_covs[:, :2, :2],
                                                          axis1=1, axis2=2)))
    plt.close(fig)


def test_the_landmark_ellipses_shrink_as_it_drives(planar):
    _, slam, _ = planar
    std = np.sqrt(np.trace(slam.landmark_covs, axis1=2, axis2=3))
    first = np.argmax(np.isfinite(std), axis=0)
    assert np.all(std[-1] < 0.8 * std[first, np.arange(len(first))])


def test_planar_map_explorer_slider_calls_the_drawing(planar):
    drive, slam, dead = planar
    calls = []
    box = planar_map_explorer(drive, slam, dead, step=50, draw=lambda *a: calls.append(a))
    (slider,) = box.children[0].children
    assert slider.description == "step" and slider.continuous_update is False
    assert (slider.min, slider.max) == (1, len(slam.poses) - 1)
    assert calls == [(drive, slam, 50, dead)]
    slider.value = 101
    assert calls[-1] == (drive, slam, 101, dead)


def test_planar_map_explorer_default_drawing_runs(planar):
    box = planar_map_explorer(*planar)
    box.children[0].children[0].value = 21
    assert plt.get_fignums() == []


# ------------------------------------------------------------------ static figures
def test_plot_track_and_gaussians():
    t = np.arange(5)
    ax = figures.plot_track_1d(t, t + 0.1, t, {"a": t * 1.0}, {"a": np.ones(5)})
    assert np.allclose(_line(ax, "a").get_ydata(), t)
    assert len(ax.collections) == 1  # the ±2σ band
    plt.close(ax.figure)
    fig, ax = plt.subplots()
    lines = figures.draw_gaussians(ax, {"prior": (0.0, 1.0), "posterior": (1.0, 0.25)})
    x, y = lines[1].get_data()
    assert np.isclose(x[np.argmax(y)], 1.0, atol=0.02)
    assert np.isclose(np.sum(y) * (x[1] - x[0]), 1.0, atol=1e-3)  # a density
    plt.close(fig)
