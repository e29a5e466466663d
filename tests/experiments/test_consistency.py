"""Consistency over Monte Carlo runs (lesson 05): the invariant EKF is the more
consistent of the two joint filters over the SAME runs, prediction alone is consistent, the
stereo NIS follows a truncated χ²₄; and the run functions and plot helpers of lesson 05.

Every run uses the default prior ``SlamConfig().prior_std`` (1e-3 m and rad), the simulator's
default noise (σ_px = 1 px, σ_v = 0.3 m/s, σ_ω = 0.05 rad/s) and 150 steps of the "urban" drive.
"""

import functools

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.stats import chi2

from vislam_lib.core.lie import exp_se3, exp_so3, make_pose
from vislam_lib.core.metrics import nees, nees_band, nis_gate
from vislam_lib.core.slam import SlamConfig
from vislam_lib.experiments import slam_nees
from vislam_lib.experiments.montecarlo import run_monte_carlo
from vislam_lib.lessons import figures

SEEDS = range(10)
STEPS = 150


@pytest.fixture(scope="module")
def mc():
    """Dead reckoning, the standard and the invariant EKF on the same 10 drives."""
    fn = functools.partial(slam_nees.compare_nees_run, n_steps=STEPS)
    return run_monte_carlo(fn, SEEDS, processes=2)


def test_runs_use_the_default_prior():
    assert slam_nees.DEFAULT_PRIOR_STD == SlamConfig().prior_std == 1e-3


def test_invariant_ekf_is_the_more_consistent(mc):
    R = len(SEEDS)
    ekf, iekf = mc["ekf"]["nees"], mc["iekf"]["nees"]
    assert ekf.shape == iekf.shape == (R, STEPS - 1)
    a_ekf, a_iekf = float(ekf.mean()), float(iekf.mean())
    # closer to the expected 6 on a log scale (over-confidence by 10x is as bad as under by 10x)
    assert abs(np.log(a_iekf / 6)) < abs(np.log(a_ekf / 6)) - 1.0, (a_ekf, a_iekf)
    lo, hi = nees_band(6, R)
    assert a_ekf > 10 * hi  # the standard EKF is far outside the band (measured ≈ 320)
    assert a_iekf < a_ekf / 4  # (measured ≈ 39)
    # the invariant EKF's rotation is consistent; what remains is in the position
    assert float(mc["iekf"]["nees_rot"].mean()) < 2 * 3
    assert float(mc["ekf"]["nees_rot"].mean()) > 10 * 3
    # the same drives: dead reckoning is the same in both and SLAM beats it
    ate_ekf, ate_iekf = float(mc["ekf"]["ate"].mean()), float(mc["iekf"]["ate"].mean())
    assert ate_iekf <= 1.15 * ate_ekf + 0.02, (ate_ekf, ate_iekf)
    assert max(ate_ekf, ate_iekf) < 0.75 * float(mc["dr"]["ate"].mean())


def test_prediction_only_nees_is_consistent(mc):
    """Dead reckoning's covariance describes its errors: the ANEES over runs stays in the
    95 % band at most steps, and the time average is near 6. The test has power: the
    same errors judged with a covariance half (twice) as large leave the band."""
    dr = mc["dr"]["nees"]
    R = len(dr)
    lo, hi = nees_band(6, R)
    per_step = dr.mean(axis=0)
    assert np.mean((per_step >= lo) & (per_step <= hi)) > 0.8
    assert lo < per_step.mean() < hi
    assert 5.0 < per_step.mean() < 7.2  # measured 6.10
    assert not lo < (2 * per_step).mean() < hi  # covariance halved
    assert not lo < (0.5 * per_step).mean() < hi  # covariance doubled
    assert float(mc["dr"]["nees_pos"].mean()) == pytest.approx(3, rel=0.25)
    assert float(mc["dr"]["nees_rot"].mean()) == pytest.approx(3, rel=0.25)


def test_nis_follows_a_truncated_chi2(mc):
    """The accepted stereo residuals: mean NIS of χ²₄ given NIS <= gate is 4 F₆(g)/F₄(g)
    ≈ 3.59, and the gate accepts ≈ 95 %; the histogram matches the truncated density."""
    g = nis_gate(4)
    expected = 4 * chi2.cdf(g, 6) / chi2.cdf(g, 4)
    assert expected == pytest.approx(3.588, abs=1e-3)
    for name in ("ekf", "iekf"):
        r = mc[name]
        mean = float(np.sum(r["nis_mean"] * r["n_nis"]) / np.sum(r["n_nis"]))
        assert mean == pytest.approx(expected, abs=0.15), (name, mean)
        assert float(np.mean(r["accept_share"])) == pytest.approx(0.95, abs=0.02)
        counts = r["nis_hist"].sum(axis=0)
        assert counts.sum() == r["n_nis"].sum()
        p = np.diff(chi2.cdf(slam_nees.NIS_BINS, 4)) / chi2.cdf(g, 4)
        assert np.abs(counts / counts.sum() - p).max() < 0.01


def test_parallel_runs_equal_a_direct_call(mc):
    direct = slam_nees.compare_nees_run(3, n_steps=STEPS)
    for name in ("dr", "ekf", "iekf"):
        np.testing.assert_allclose(mc[name]["nees"][3], direct[name]["nees"], rtol=1e-9)
        assert mc[name]["ate"][3] == pytest.approx(direct[name]["ate"], rel=1e-9)


def test_slam_and_dr_runs_match_the_comparison():
    a = slam_nees.compare_nees_run(4, n_steps=30, every=3)
    np.testing.assert_allclose(slam_nees.dr_nees_run(4, n_steps=30, every=3)["nees"],
                               a["dr"]["nees"], rtol=1e-12)
    b = slam_nees.slam_nees_run(4, n_steps=30, invariant=True, every=3)
    np.testing.assert_allclose(b["nees"], a["iekf"]["nees"], rtol=1e-12)
    assert set(b) >= {"err", "std", "nees", "nees_pos", "nees_rot", "yaw_err", "yaw_std",
                      "ate", "rpe", "nis_hist", "nis_mean", "n_nis", "accept_share"}


def test_pose_consistency_of_known_errors(rng):
    T = 6
    gt = exp_se3(rng.normal(size=(T, 6)))
    covs = np.broadcast_to(np.diag([0.04, 0.09, 0.01, 1e-4, 4e-4, 9e-4]), (T, 6, 6)).copy()
    e = np.array([0.2, -0.3, 0.1, 0.01, 0.02, -0.03])
    est = gt @ exp_se3(-e)  # gt = est exp(e^)
    out = slam_nees.pose_consistency(est, covs, gt)
    assert out["nees"].shape == (T - 1,)
    np.testing.assert_allclose(out["err"], np.broadcast_to(e, (T - 1, 6)), atol=1e-12)
    np.testing.assert_allclose(out["nees"], nees(est[1:], covs[1:], gt[1:]), rtol=1e-12)
    np.testing.assert_allclose(out["nees"], 6 * 1.0, rtol=1e-9)  # each component at 1σ
    np.testing.assert_allclose(out["nees_pos"] + out["nees_rot"], out["nees"], rtol=1e-9)
    np.testing.assert_allclose(out["std"][0], np.sqrt(np.diag(covs[0])))
    # a world yaw error: the truth turned by +0.01 rad about the world z axis
    est = make_pose(exp_so3(rng.normal(size=(T, 3)) * 0.3), rng.normal(size=(T, 3)))
    gt = est.copy()
    gt[:, :3, :3] = exp_so3(np.array([0, 0, 0.01])) @ est[:, :3, :3]
    out = slam_nees.pose_consistency(est, covs, gt)
    np.testing.assert_allclose(out["yaw_err"], 0.01, atol=1e-9)
    R = est[1:, :3, :3]
    expected = np.sqrt((R @ covs[1:, 3:, 3:] @ np.swapaxes(R, 1, 2))[:, 2, 2])
    np.testing.assert_allclose(out["yaw_std"], expected)


def test_sample_initial_pose_follows_the_prior():
    T = exp_se3(np.array([1.0, 2.0, 3.0, 0.1, 0.2, 0.3]))
    assert np.array_equal(slam_nees.sample_initial_pose(T, 0.0, 7), T)
    from vislam_lib.core.metrics import pose_error

    d = np.array([pose_error(T, slam_nees.sample_initial_pose(T, 0.01, s)) for s in range(400)])
    assert np.abs(d.std(axis=0) / 0.01 - 1).max() < 0.15
    np.testing.assert_array_equal(slam_nees.sample_initial_pose(T, 0.01, 3),
                                  slam_nees.sample_initial_pose(T, 0.01, 3))
    with pytest.raises(ValueError, match="prior_std must be >= 0"):
        slam_nees.sample_initial_pose(T, -1.0, 0)


# ------------------------------------------------------------- plot helpers (figures.consistency)
def test_plot_nis_histogram_draws_a_density():
    bins = slam_nees.NIS_BINS
    counts = np.stack([np.histogram(np.random.default_rng(s).chisquare(4, 2000), bins)[0]
                       for s in range(3)])
    fig, ax = figures.plot_nis_histogram(counts, bins)
    (patch,) = ax.patches
    assert "6000" not in patch.get_label()  # only the accepted ones (inside the bins)
    assert int(counts.sum()) == int(patch.get_label().split("(")[1].rstrip(")"))
    density = counts.sum(axis=0) / (counts.sum() * np.diff(bins))
    assert np.sum(density * np.diff(bins)) == pytest.approx(1.0)
    assert len(ax.lines) == 1
    with pytest.raises(ValueError, match="expected counts"):
        figures.plot_nis_histogram(counts[0], bins[:-1])
    plt.close(fig)


def test_plot_anees_sweep_and_rms_lines():
    fig, ax = figures.plot_anees_sweep([0.1, 0.3, 1.0], {"EKF": [5, 40, 400], "IEKF": [4, 6, 9]},
                                    nees_band(6, 10), xlabel="σ_px", slope=2)
    labels = [line.get_label() for line in ax.lines]
    assert labels[-3:] == ["EKF", "IEKF", "∝ σ_px^2"]
    np.testing.assert_allclose(ax.lines[-1].get_ydata(), [5, 45, 500])
    assert ax.get_xscale() == ax.get_yscale() == "log"
    with pytest.raises(ValueError, match="has shape"):
        figures.plot_anees_sweep([1, 2], {"x": [1, 2, 3]}, (4, 8))
    plt.close(fig)
    fig, ax = plt.subplots()
    err = np.array([[1.0, -2.0], [-1.0, 2.0]])
    std = np.array([[1.0, 1.0], [1.0, 3.0]])
    e_line, s_line = figures.draw_rms_error_vs_sigma(ax, [0.0, 1.0], err, std, "EKF", scale=2)
    np.testing.assert_allclose(e_line.get_ydata(), [2.0, 4.0])
    np.testing.assert_allclose(s_line.get_ydata(), [2.0, 2 * np.sqrt(5.0)])
    with pytest.raises(ValueError, match="expected err and std"):
        figures.draw_rms_error_vs_sigma(ax, [0.0], err, std, "EKF")
    plt.close(fig)


# ------------------------------------------------------------------ widget (widgets.lesson05)
def _fake_mc(R=4, T=20):
    rng = np.random.default_rng(0)
    return {key: {b: rng.chisquare(d, (R, T)) * scale for b, d in
                  (("nees", 6), ("nees_pos", 3), ("nees_rot", 3))}
            for key, scale in (("dr", 1.0), ("ekf", 30.0))}


def test_draw_nees_runs_shows_one_run_and_the_average():
    from vislam_lib.lessons.widgets import draw_nees_runs

    mc = _fake_mc()
    fig = draw_nees_runs(mc, run=2, block="nees_rot", labels={"dr": "DR", "ekf": "EKF"})
    assert len(fig.axes) == 2
    for ax, key in zip(fig.axes, ("dr", "ekf"), strict=True):
        lines = {line.get_label(): line for line in ax.lines}
        np.testing.assert_allclose(lines["run 2"].get_ydata(), mc[key]["nees_rot"][2])
        np.testing.assert_allclose(lines["average"].get_ydata(), mc[key]["nees_rot"].mean(axis=0))
        assert "rotation NEES (3 dof)" in ax.get_title()
        lo, hi = chi2.ppf([0.025, 0.975], 3)
        assert f"[{lo:.2f}, {hi:.2f}]" in ax.get_legend_handles_labels()[1][0]
    plt.close(fig)
    with pytest.raises(ValueError, match="block must be one of"):
        draw_nees_runs(mc, block="yaw")
    with pytest.raises(ValueError, match="run must be in"):
        draw_nees_runs(mc, run=4)


def test_nees_explorer_wires_the_controls():
    from vislam_lib.lessons.widgets import nees_explorer

    calls = []
    box = nees_explorer(_fake_mc(), labels={"ekf": "EKF"},
                        draw=lambda mc, run, block, labels: calls.append((run, block, labels)))
    run, block = box.children[0].children
    assert run.max == 3 and not run.continuous_update
    assert [v for _, v in block.options] == ["nees", "nees_pos", "nees_rot"]
    run.value = 3
    block.value = "nees_pos"
    assert calls[-1] == (3, "nees_pos", {"ekf": "EKF"})
