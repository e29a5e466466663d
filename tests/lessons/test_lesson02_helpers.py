"""Lesson 02's helpers: the Monte Carlo NEES of the prediction
(vislam_lib.experiments.prediction_nees), the error plots (vislam_lib.lessons.figures.trajectories),
the W-scale / time-step widget (vislam_lib.lessons.widgets.lesson02), and the growth of the
position std with time (vislam_lib.experiments.covariance_growth, ``draw_growth``)."""

from functools import partial

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core import lie, metrics
from vislam_lib.core.errors import InputError
from vislam_lib.core.predict import dead_reckoning, motion_noise
from vislam_lib.data.sim import simulate
from vislam_lib.experiments import covariance_growth
from vislam_lib.experiments.montecarlo import run_monte_carlo
from vislam_lib.experiments.prediction_nees import (
    coarse_dead_reckoning,
    position_error,
    prediction_nees_run,
)
from vislam_lib.lessons import figures
from vislam_lib.lessons.widgets import (
    draw_growth,
    draw_prediction,
    growth_explorer,
    prediction_explorer,
)


@pytest.fixture(scope="module")
def drive():
    """A short simulated drive with ground truth (default noise σ_v = 0.3, σ_ω = 0.05)."""
    return simulate(n_steps=120, seed=7)


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ Monte Carlo NEES
def test_monte_carlo_nees_matched_w_inside_band_mistuned_outside():
    """The Monte Carlo NEES of the matched W lies inside the 95% χ² band; W/10
    (overconfident) lies above it and 10 W (underconfident) below it."""
    R, n = 25, 150
    fn = partial(prediction_nees_run, w_scales=(1.0, 0.1, 10.0), n_steps=n)
    runs = run_monte_carlo(fn, range(R), processes=2)
    assert runs.shape == (R, 3, n - 1)
    anees = metrics.anees(runs)  # (3, n-1): per W scale, per step, averaged over runs
    lo, hi = metrics.nees_band(6, R)
    assert np.allclose([lo, hi], [4.72, 7.43], atol=0.01)
    matched, small, large = anees
    inside = np.mean((matched > lo) & (matched < hi))
    assert inside >= 0.9, f"matched W: only {inside:.0%} of steps inside [{lo:.2f}, {hi:.2f}]"
    assert lo < matched.mean() < hi and 5.0 < matched.mean() < 7.0
    assert np.all(small > hi) and small.mean() > 40  # W/10: NEES ≈ 10 x 6
    assert np.all(large < lo) and large.mean() < 0.8  # 10 W: NEES ≈ 6 / 10


def test_nees_run_is_deterministic_and_linear_in_the_scale():
    a = prediction_nees_run(3, w_scales=(1.0, 0.5, 4.0), n_steps=40)
    b = prediction_nees_run(3, w_scales=(1.0,), n_steps=40)
    assert a.shape == (3, 39) and np.array_equal(a[0], b[0])
    # Σ0 = 0, so Σ_t is linear in W and the NEES scales like 1/k
    assert np.allclose(a[1], 2 * a[0]) and np.allclose(a[2], a[0] / 4)
    assert not np.allclose(prediction_nees_run(4, n_steps=40)[0], a[0])


def test_nees_run_equals_the_definition():
    """Row 0 is eᵀ Σ⁻¹ e with e = log(μ⁻¹ T_true) of dead reckoning with motion_noise."""
    ds = simulate(n_steps=30, seed=11)
    poses, covs = dead_reckoning(ds.twists, ds.tau, W=motion_noise(0.3, 0.05, ds.tau),
                                 T0=ds.gt_poses[0])
    e = lie.log_se3(lie.inv_se3(poses) @ ds.gt_poses)[1:]
    ref = np.einsum("ti,ti->t", e, np.linalg.solve(covs[1:], e[..., None])[..., 0])
    assert np.allclose(prediction_nees_run(11, n_steps=30)[0], ref, rtol=1e-9)


def test_nees_run_with_a_constant_w():
    """The report's constant W = 1e-4 I: on this drive rotation is over-, position
    underestimated; the NEES is that of the matched run with Σ computed from 1e-4 I."""
    out = prediction_nees_run(2, n_steps=30, W=1e-4 * np.eye(6))
    ds = simulate(n_steps=30, seed=2)
    poses, covs = dead_reckoning(ds.twists, ds.tau, W=1e-4 * np.eye(6), T0=ds.gt_poses[0])
    assert np.allclose(out[0], metrics.nees(poses[1:], covs[1:], ds.gt_poses[1:]))


@pytest.mark.parametrize("kwargs, match", [
    ({"w_scales": (1.0, 0.0)}, "scales > 0"),
    ({"w_scales": ()}, "scales"),
    ({"w_scales": (np.nan,)}, "scales"),
    ({"n_steps": 1}, "n_steps >= 2"),
    ({"W": np.eye(3)}, r"\(6, 6\)"),
])
def test_nees_run_bad_input(kwargs, match):
    with pytest.raises(InputError, match=match):
        prediction_nees_run(0, **{"n_steps": 10, **kwargs})


# ------------------------------------------------------------------ coarse dead reckoning
def test_coarse_dead_reckoning_every_1_is_dead_reckoning(drive):
    run = coarse_dead_reckoning(drive, every=1, w_scale=2.0)
    W = 2.0 * motion_noise(0.3, 0.05, drive.tau)
    poses, covs = dead_reckoning(drive.twists, drive.tau, W=W, T0=drive.gt_poses[0])
    assert np.allclose(run.poses, poses) and np.allclose(run.covs, covs)
    assert np.array_equal(run.steps, np.arange(drive.n_steps))
    assert np.allclose(run.gt, drive.gt_poses)
    assert np.isclose(run.t[0], 0.0) and np.allclose(np.diff(run.t), drive.tau)


def test_coarse_dead_reckoning_holds_each_sample(drive):
    """every = 5: the twist of step 5k is held for τ' = t_{5k+5} - t_{5k}, and W grows like τ'²."""
    run = coarse_dead_reckoning(drive, every=5)
    steps = np.arange(0, drive.n_steps, 5)
    assert np.array_equal(run.steps, steps)
    tau = np.diff(drive.time_stamps[steps])
    step1 = lie.exp_se3(tau[0] * drive.twists[0])
    assert np.allclose(run.poses[1], drive.gt_poses[0] @ step1)
    assert np.allclose(run.W, motion_noise(0.3, 0.05, tau))
    fine = coarse_dead_reckoning(drive, every=1)
    assert np.allclose(np.diag(run.W[0]) / np.diag(fine.W[0]), (tau[0] / drive.tau[0]) ** 2)
    # one noisy sample held 5 times as long: the final position variance is about 5x larger
    ratio = np.trace(run.covs[-1][:3, :3]) / np.trace(fine.covs[run.steps[-1]][:3, :3])
    assert 3.0 < ratio < 7.0


def test_coarse_dead_reckoning_bad_input(drive):
    with pytest.raises(InputError, match="every"):
        coarse_dead_reckoning(drive, every=0)
    with pytest.raises(InputError, match="scale"):
        coarse_dead_reckoning(drive, w_scale=-1.0)
    ds = simulate(n_steps=10, seed=1)
    ds.meta.pop("sigma_v")
    with pytest.raises(InputError, match="sigma_v"):
        coarse_dead_reckoning(ds)
    assert coarse_dead_reckoning(ds, sigma_v=0.3).covs.shape == (10, 6, 6)


def test_position_error_is_r_rho_to_first_order(rng):
    mu = lie.exp_se3(rng.normal(size=(50, 6)))
    delta = 1e-4 * rng.normal(size=(50, 6))
    gt = mu @ lie.exp_se3(delta)
    A = rng.normal(size=(50, 6, 6))
    covs = A @ np.swapaxes(A, 1, 2)
    err, sigma = position_error(mu, gt, covs)
    R = mu[:, :3, :3]
    assert np.allclose(err, np.einsum("tij,tj->ti", R, delta[:, :3]), atol=1e-7)
    cov_w = R @ covs[:, :3, :3] @ np.swapaxes(R, 1, 2)
    assert np.allclose(sigma**2, np.diagonal(cov_w, axis1=1, axis2=2))
    with pytest.raises(InputError, match=r"\(T, 6, 6\)"):
        position_error(mu, gt, covs[:-1])


def test_position_error_covers_the_simulated_error():
    """Matched W: over 20 drives the x/y errors fall outside ±2σ at about 5% of the steps."""
    out = []
    for seed in range(20):
        run = coarse_dead_reckoning(simulate(n_steps=100, seed=seed), every=1)
        err, sigma = position_error(run.poses, run.gt, run.covs)
        out.append(np.abs(err[1:, :2]) > 2 * sigma[1:, :2])
    outside = np.mean(out)
    assert 0.02 < outside < 0.09, outside


# ------------------------------------------------------------------ plots (figures.trajectories)
def test_draw_error_band_draws_the_envelope():
    fig, ax = plt.subplots()
    t = np.linspace(0, 10, 11)
    sigma = np.sqrt(t + 1)
    line, band = figures.draw_error_band(ax, t, 0.1 * t, sigma, nsigma=3, label="error x")
    assert np.allclose(line.get_ydata(), 0.1 * t) and line.get_label() == "error x"
    verts = band.get_paths()[0].vertices
    assert np.isclose(verts[:, 1].max(), 3 * sigma.max()) and np.isclose(verts[:, 1].min(),
                                                                         -3 * sigma.max())
    assert band.get_label() == "error x ±3σ"
    with pytest.raises(ValueError, match=r"\(T,\)"):
        figures.draw_error_band(ax, t, t[:-1], sigma)


def test_plot_position_error_one_row_per_axis(drive):
    run = coarse_dead_reckoning(drive)
    err, sigma = position_error(run.poses, run.gt, run.covs)
    fig, axes = figures.plot_position_error(run.t, err, sigma, nsigma=2, title="DR")
    assert len(axes) == 3
    for k, name in enumerate("xyz"):
        assert np.allclose(_line(axes[k], f"error {name}").get_ydata(), err[:, k])
    assert axes[0].get_title() == "DR" and axes[2].get_xlabel() == "time (s)"
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        figures.plot_position_error(run.t, err[:, :2], sigma[:, :2])


def test_plot_nees_side_by_side():
    t = np.arange(20) * 0.1
    band = metrics.nees_band(6, 25)
    fig, axes = figures.plot_nees(t, {"W/10": np.full(20, 60.0), "W": np.full(20, 6.0)}, band)
    assert len(axes) == 2 and axes[0].get_yscale() == "log"
    assert np.allclose(_line(axes[1], "W").get_ydata(), 6.0)
    lo, hi = band
    patch = next(p for p in axes[0].patches if p.get_label().startswith("95% band"))
    assert patch.get_label() == f"95% band [{lo:.2f}, {hi:.2f}]"
    ys = patch.get_transform().transform(patch.get_path().vertices)  # display coordinates
    lo_hi = axes[0].transData.inverted().transform(ys)[:, 1]
    assert np.isclose(lo_hi.min(), lo) and np.isclose(lo_hi.max(), hi)
    assert [x.get_text() for x in fig.legends[0].get_texts()] == [patch.get_label(), "expected 6"]
    with pytest.raises(ValueError, match="at least one"):
        figures.plot_nees(t, {}, band)


# ------------------------------------------------------------------ widget (widgets.lesson02)
def test_draw_prediction_draws_the_coarse_dead_reckoning(drive):
    fig = draw_prediction(drive, w_scale=3.0, every=4, nsigma=2.0)
    ax_map, ax_err = fig.axes[:2]
    run = coarse_dead_reckoning(drive, every=4, w_scale=3.0)
    xy = np.stack(_line(ax_map, "dead reckoning").get_data(), axis=1)
    assert np.allclose(xy, run.poses[:, :2, 3])
    assert np.allclose(np.stack(_line(ax_map, "ground truth").get_data(), axis=1),
                       drive.gt_poses[run.steps, :2, 3])
    err, sigma = position_error(run.poses, run.gt, run.covs)
    assert np.allclose(_line(ax_err, "error y").get_ydata(), err[:, 1])
    band = next(c for c in ax_err.collections if c.get_label() == "error x ±2σ")
    assert np.isclose(band.get_paths()[0].vertices[:, 1].max(), 2 * sigma[:, 0].max())
    assert "W = 3 ·" in fig._suptitle.get_text() and "4 samples" in fig._suptitle.get_text()
    tau = np.median(np.diff(run.t))
    assert f"τ' = {tau:.2f} s" in fig._suptitle.get_text()
    # the ellipses grow with the W scale: sqrt(3) times the matched ones
    e3 = [p for p in ax_map.patches if p.get_width() > 0]
    fig1 = draw_prediction(drive, w_scale=1.0, every=4, nsigma=2.0)
    e1 = [p for p in fig1.axes[0].patches if p.get_width() > 0]
    assert len(e3) == len(e1) == 8
    assert np.allclose([a.get_width() / b.get_width() for a, b in zip(e3, e1, strict=True)],
                       np.sqrt(3.0))


def test_draw_prediction_needs_ground_truth(drive):
    import dataclasses

    with pytest.raises(ValueError, match="ground truth"):
        draw_prediction(dataclasses.replace(drive, gt_poses=None))


def test_prediction_explorer_sliders_call_the_drawing(drive):
    calls = []
    box = prediction_explorer(drive, w_scale=1.0, every=2,
                              draw=lambda ds, k, every: calls.append((ds, k, every)))
    sliders, _out = box.children
    w_slider, every_slider = sliders.children
    assert [s.description for s in (w_slider, every_slider)] == ["W scale", "τ' / τ"]
    assert all(s.continuous_update is False for s in (w_slider, every_slider))
    assert calls == [(drive, 1.0, 2)]  # drawn once when built
    w_slider.value = 10.0
    every_slider.value = 5
    assert calls[-1] == (drive, 10.0, 5)
    assert (w_slider.base, w_slider.min, w_slider.max) == (10, -2, 2)  # 0.01 .. 100


def test_prediction_explorer_default_drawing_runs(drive):
    box = prediction_explorer(drive)
    box.children[0].children[1].value = 3
    assert plt.get_fignums() == []  # the callback closes its figure


# ------------------------------------------------------------------ covariance growth (lesson 02)
def test_straight_drive_std_is_dead_reckoning_of_a_straight_drive():
    g = covariance_growth.straight_drive_std(10.0, 0.3, 0.05, horizon=20.0, tau=0.1)
    assert g.t.shape == (200,) and np.allclose(g.t[[0, -1]], [0.1, 20.0])
    twists = np.tile([10.0, 0, 0, 0, 0, 0], (201, 1))
    tau = np.full(200, 0.1)
    _, covs = dead_reckoning(twists, tau, W=motion_noise(0.3, 0.05, tau))
    assert np.allclose(g.along**2, covs[1:, 0, 0]) and np.allclose(g.lateral**2, covs[1:, 1, 1])
    assert np.allclose(g.vertical, g.lateral)  # pitch noise = heading noise
    # along-track: only the speed noise, σ_v² τ t exactly
    assert np.allclose(g.along**2, 0.3**2 * 0.1 * g.t)
    assert (g.speed, g.sigma_v, g.sigma_w, g.tau) == (10.0, 0.3, 0.05, 0.1)


@pytest.mark.parametrize("speed, sigma_w", [(10.0, 0.005), (5.0, 0.001), (30.0, 0.0005)])
def test_knee_time_is_where_the_two_variances_meet(speed, sigma_w):
    """Well after the first step, at t* the lateral variance is twice the along-track one
    (the speed-noise part equals the heading part); slope ½ well before, 3/2 well after."""
    knee = covariance_growth.knee_time(speed, 0.3, sigma_w)
    assert np.isclose(knee, np.sqrt(3) * 0.3 / (speed * sigma_w))
    g = covariance_growth.straight_drive_std(speed, 0.3, sigma_w, horizon=200 * knee)
    k = np.argmin(np.abs(g.t - knee))
    assert g.t[k] > 50 * g.tau
    assert np.isclose(g.lateral[k] / g.along[k], np.sqrt(2), rtol=0.03)
    slope = partial(covariance_growth.loglog_slope, g.t)
    assert abs(slope(g.lateral, g.t[0], knee / 20) - 0.5) < 0.02
    assert abs(slope(g.lateral, 20 * knee, g.t[-1]) - 1.5) < 0.03
    assert abs(slope(g.along, g.t[0], g.t[-1]) - 0.5) < 1e-9


def test_covariance_growth_bad_input():
    assert covariance_growth.knee_time(0.0, 0.3, 0.05) == np.inf
    with pytest.raises(InputError, match="sigma_w > 0"):
        covariance_growth.straight_drive_std(10.0, 0.3, 0.0)
    with pytest.raises(InputError, match="speed >= 0"):
        covariance_growth.straight_drive_std(-1.0, 0.3, 0.05)
    with pytest.raises(InputError, match="at least 10 steps"):
        covariance_growth.straight_drive_std(10.0, 0.3, 0.05, horizon=0.5)
    with pytest.raises(InputError, match="at least 2 samples"):
        covariance_growth.loglog_slope([1.0, 2.0], [1.0, 2.0], 5, 10)


def test_draw_reference_slopes():
    fig, ax = plt.subplots()
    t = np.logspace(-1, 3, 50)
    lines = figures.draw_reference_slopes(ax, t, 0.1, 0.03)
    assert [ln.get_label() for ln in lines] == ["∝ t^0.5", "∝ t^1", "∝ t^1.5"]
    for ln, k in zip(lines, (0.5, 1.0, 1.5), strict=True):
        assert np.allclose(ln.get_ydata(), 0.03 * (t / 0.1) ** k)
    with pytest.raises(ValueError, match="t0, y0 > 0"):
        figures.draw_reference_slopes(ax, t, 0.0, 1.0)
    plt.close(fig)


@pytest.mark.parametrize("sigma_w, speed, horizon", [(0.05, 10.0, 1000.0), (1e-4, 30.0, 1000.0),
                                                     (0.1, 0.0, 10.0), (0.005, 10.0, 100.0)])
def test_draw_growth_draws_the_std_and_the_knee(sigma_w, speed, horizon):
    fig = draw_growth(sigma_w, speed, horizon)
    fig.canvas.draw()
    (ax,) = fig.axes
    g = covariance_growth.straight_drive_std(speed, 0.3, sigma_w, horizon)
    assert np.allclose(_line(ax, "along-track σ").get_ydata(), g.along)
    assert np.allclose(_line(ax, "lateral σ").get_xydata(), np.stack([g.t, g.lateral], axis=1))
    assert np.allclose(_line(ax, "∝ t^1.5").get_ydata(), g.lateral[0] * (g.t / g.t[0]) ** 1.5)
    assert ax.get_xscale() == ax.get_yscale() == "log"
    knee = covariance_growth.knee_time(speed, 0.3, sigma_w)
    knees = [ln for ln in ax.lines if ln.get_label().startswith("knee")]
    if g.t[0] <= knee <= g.t[-1]:
        (line,) = knees
        assert line.get_label() == f"knee t* = {knee:.3g} s"
        assert np.allclose(line.get_xdata(), knee)
    else:
        assert knees == []
    late = covariance_growth.loglog_slope(g.t, g.lateral, g.t[-1] / 10, g.t[-1])
    title = ax.get_title()
    assert f"σ_ω = {sigma_w:.3g} rad/s" in title and f"v = {speed:g} m/s" in title
    assert f"{late:.2f} over {g.t[-1] / 10:g}-{g.t[-1]:g} s" in title
    plt.close(fig)


def test_growth_explorer_sliders_call_the_drawing():
    calls = []
    box = growth_explorer(sigma_w=0.05, speed=10.0, horizon=1000.0,
                          draw=lambda *a: calls.append(a))
    sliders, _out = box.children
    sw, speed, horizon = sliders.children
    assert [s.description for s in (sw, speed, horizon)] == ["σ_ω (rad/s)", "v (m/s)",
                                                             "horizon (s)"]
    assert all(s.continuous_update is False for s in (sw, speed, horizon))
    assert (sw.base, sw.min, sw.max) == (10, -4, -1) and (horizon.min, horizon.max) == (1, 3)
    assert calls == [(0.05, 10.0, 1000.0, 0.3)]  # drawn once when built
    sw.value = 0.005
    speed.value = 20.0
    horizon.value = 100.0
    assert calls[-1] == (0.005, 20.0, 100.0, 0.3)


def test_growth_explorer_default_drawing_runs():
    box = growth_explorer(horizon=100.0)
    box.children[0].children[0].value = 0.01
    assert plt.get_fignums() == []  # the callback closes its figure
