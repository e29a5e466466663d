"""Lesson 06 on the course's real 03: the corrected data and the bias filter beat the report's
model (skipped without the file), plus the flatness of a drive (core.metrics.altitude_ranges),
the plot helpers of lessons.figures.real_data and the report script's refusal of a missing
file (always run)."""

import importlib.util
import time
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from vislam_lib.core import metrics
from vislam_lib.core.lie import exp_so3
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data import load
from vislam_lib.experiments import corrections
from vislam_lib.lessons import figures

ROOT = Path(__file__).resolve().parents[2]


def _benchmark():
    spec = importlib.util.spec_from_file_location("real_data_bench",
                                                  ROOT / "benchmarks" / "real_data.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ------------------------------------------------------------------ the real 03
@pytest.fixture(scope="module")
def real(real_03_path):
    return load(real_03_path, extrinsic="flip", quiet=True)


def test_corrections_find_the_repeated_frames(real):
    fixed = corrections.correct_course_data(real)
    n_rep = fixed.meta["corrections"]["repeated_steps"]
    assert 150 <= n_rep <= 155, n_rep
    assert fixed.n_steps == real.n_steps
    # the stale copies of the observations are gone, the rest kept
    assert len(real.obs_step) - len(fixed.obs_step) > 150 * 20
    # held still across a repeated frame, and no lateral or vertical velocity
    rep = corrections.repeated_steps(real)
    assert np.all(fixed.twists[:-1][rep[1:]] == 0.0)
    assert np.all(fixed.linear_velocity[:-1, 1:] == 0.0)  # the last sample drives no step


def test_corrected_bias_filter_beats_the_reports_model(real):
    t0 = time.perf_counter()
    base = run_slam(real, SlamConfig(sigma_px=2.0))
    best = run_slam(corrections.correct_course_data(real), corrections.real_data_config())
    elapsed = time.perf_counter() - t0
    fb, fx = metrics.real_data_figures(base), metrics.real_data_figures(best)
    for r in (base, best):
        assert np.all(np.isfinite(r.poses)) and np.all(np.isfinite(r.pose_covs))
    assert np.all(np.isfinite(best.gyro_bias)) and np.all(best.gyro_bias_std > 0)
    assert fx["altitude_range_m"] * 2 <= fb["altitude_range_m"], (fx, fb)
    assert metrics.altitude_ranges(best.poses)[1] * 2 <= metrics.altitude_ranges(base.poses)[1]
    assert fx["gate_accept_share"] >= 0.9 > fb["gate_accept_share"], (fx, fb)
    assert fx["median_reprojection_px"] < fb["median_reprojection_px"]
    # the bias is negative on every axis, as the stereo diagnosis finds (about -0.01 rad/s)
    assert np.all(best.gyro_bias[-1] < 0), best.gyro_bias[-1]
    assert elapsed < 60, f"two runs of the real 03 took {elapsed:.0f} s"


def test_report_script_on_the_real_file(real_03_path, tmp_path, capsys, monkeypatch):
    bench = _benchmark()
    # two of the four rows keep this test short; the table and the JSON are the same code
    rows = bench.configurations()
    monkeypatch.setattr(bench, "configurations", lambda sigma_px=None: [rows[0], rows[2]])
    out = tmp_path / "rows.json"
    assert bench.main([str(real_03_path), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "corrected data + bias state" in text and "the real-data goal" in text
    import json

    got = json.loads(out.read_text())["rows"]
    assert set(got) == {rows[0][0], rows[2][0]}
    assert got[rows[2][0]]["gyro_bias_state"] and len(got[rows[2][0]]["gyro_bias"]) == 3


# ------------------------------------------------------------------ always run
def test_report_script_refuses_a_missing_file(tmp_path, capsys):
    assert _benchmark().main([str(tmp_path / "absent.npz")]) == 2
    assert "absent" in capsys.readouterr().err


def test_goal_check_reads_the_thresholds():
    bench = _benchmark()
    ok = bench.goal_check({"altitude_range_m": 20.0, "mean_nis": 4.0, "gate_accept_share": 0.95,
                           "runtime_s": 3.0})
    assert all(met for _, met in ok.values())
    bad = bench.goal_check({"altitude_range_m": 31.0, "mean_nis": 2.9, "gate_accept_share": 0.89,
                            "runtime_s": 11.0})
    assert not any(met for _, met in bad.values())


def _tilted_path(tilt=0.05, n=200, bump=0.0):
    """A drive on a plane tilted by ``tilt`` rad about y, with a bump of ``bump`` m."""
    s = np.linspace(0, 1000, n)
    p = np.c_[s, 200 * np.sin(s / 300), np.zeros(n)]
    p[:, 2] = bump * np.exp(-((s - 500) / 50) ** 2)
    p = p @ exp_so3(np.array([0.0, tilt, 0.0])).T
    poses = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    poses[:, :3, 3] = p
    return poses


def test_altitude_ranges_remove_a_constant_tilt():
    raw, flat = metrics.altitude_ranges(_tilted_path(0.05))
    assert raw == pytest.approx(1000 * np.sin(0.05), rel=1e-6)
    assert flat < 1e-9
    raw, flat = metrics.altitude_ranges(_tilted_path(0.0, bump=3.0))
    assert raw == pytest.approx(3.0, rel=1e-2) and 2.5 < flat < 3.5
    with pytest.raises(ValueError, match="T >= 3, 4, 4"):
        metrics.altitude_ranges(np.zeros((5, 3, 3)))


def test_plot_altitude_draws_both_panels():
    matplotlib.use("Agg")
    poses = _tilted_path(0.02)
    t = np.arange(len(poses)) * 0.1
    fig, axes = figures.plot_altitude(t, {"SLAM": poses, "dead reckoning": _tilted_path(0.1)})
    assert len(axes) == 2 and [len(ax.lines) for ax in axes] == [2, 2]
    assert "range" in axes[0].lines[0].get_label()
    assert np.allclose(axes[0].lines[0].get_ydata(), poses[:, 2, 3] - poses[0, 2, 3])
    assert np.abs(axes[1].lines[0].get_ydata()).max() < 1e-9
    with pytest.raises(ValueError, match="poses for"):
        figures.plot_altitude(t[:-1], {"SLAM": poses})
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_plot_bias_estimate_scales_and_marks_the_truth():
    matplotlib.use("Agg")
    t = np.linspace(0, 60, 50)
    est = np.c_[-0.01 * (1 - np.exp(-t / 10)), -0.01 + 0 * t, 0.002 + 0 * t]
    std = np.full_like(est, 1e-3)
    fig, axes = figures.plot_bias_estimate(t, est, std, truth=(-0.01, -0.01, 0.002))
    assert len(axes) == 3
    line = axes[0].lines[0]
    assert np.allclose(line.get_ydata(), 1e3 * est[:, 0])
    truth = [ln for ln in axes[2].lines if ln.get_label() == "injected"]
    assert truth and np.allclose(truth[0].get_ydata(), 2.0)
    with pytest.raises(ValueError, match="shape"):
        figures.plot_bias_estimate(t, est[:, :2], std[:, :2])
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_draw_bias_estimate_without_truth():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    t = np.arange(4.0)
    line, band, truth = figures.draw_bias_estimate(ax, t, t * 0, t * 0 + 1, nsigma=3)
    assert truth is None and band.get_label() == "±3σ"
    with pytest.raises(ValueError, match="one shape"):
        figures.draw_bias_estimate(ax, t, t[:2], t)
    plt.close(fig)

