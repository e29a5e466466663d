"""Lesson 06 on the course's real 03: the ablation's rows separate the causes (skipped without
the file), plus the flatness of a drive (core.metrics.altitude_ranges), the plot helpers of
lessons.figures.real_data (the QQ plot of the NIS among them) and the report script's refusal
of a missing file (always run)."""

import importlib.util
from pathlib import Path

import matplotlib
import numpy as np
import pytest

from vislam_lib.core import metrics
from vislam_lib.core.lie import exp_so3
from vislam_lib.core.slam import robust
from vislam_lib.data import load
from vislam_lib.experiments import ablation
from vislam_lib.experiments.diagnose import diagnose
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
    return load(real_03_path, extrinsic="auto", quiet=True)


def test_the_ablation_separates_the_causes_on_the_real_03(real):
    """Lesson 06's rows on 03: the gyro bias taken off ω alone cuts the altitude range the
    most; the data fixes together raise the gate's acceptance above 90 %; the fitted
    Student-t update and the landmark check keep >= 90 % with the NIS its model expects."""
    rows = {r.label: r for r in ablation.ablation(real, diagnose(real))}
    raw, bias_only = rows["raw data, report's filter"], rows["only: gyro bias off ω"]
    assert raw.altitude > 100 and raw.accepted < 0.75, raw
    assert bias_only.altitude < 0.5 * raw.altitude
    assert rows["all data fixes"].accepted >= 0.9 > raw.accepted
    best = rows["+ landmark health"]
    assert best.altitude <= 30 and best.accepted >= 0.9, best
    assert abs(best.mean_nis / best.expected_nis - 1) < 0.1, (best.mean_nis, best.expected_nis)
    assert best.config.robust_dof < 4  # 03's residuals: heavier-tailed than ν = 4
    for r in rows.values():
        assert np.isfinite(r.altitude) and np.isfinite(r.mean_nis)


# ------------------------------------------------------------------ always run
def test_report_script_refuses_a_missing_file(tmp_path, capsys):
    assert _benchmark().main([str(tmp_path / "absent.npz")]) == 2
    assert "absent" in capsys.readouterr().err


def test_goal_check_reads_the_thresholds():
    bench = _benchmark()
    ok = bench.goal_check({"altitude_range_m": 20.0, "mean_nis": 4.0, "gate_accept_share": 0.95,
                           "wall_s": 3.0})
    assert all(met for _, met in ok.values())
    bad = bench.goal_check({"altitude_range_m": 31.0, "mean_nis": 2.9, "gate_accept_share": 0.89,
                            "wall_s": 11.0})
    assert not any(met for _, met in bad.values())
    assert len(ok) == len(bad) == 4  # the time judged is the whole command's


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



def test_draw_nis_qq_puts_a_sample_of_the_law_on_the_diagonal():
    import matplotlib.pyplot as plt

    law = robust.nis_distribution("student-t", 4.0)
    gate = 25.0
    x = law.rvs(size=20000, random_state=np.random.default_rng(3))
    x = x[x <= gate]
    fig, ax = plt.subplots()
    points, _ = figures.draw_nis_qq(ax, x, law, gate, max_points=500)
    q, v = points.get_xdata(), points.get_ydata()
    assert len(q) == 500 and np.all(np.diff(v) >= 0) and v.max() <= gate
    assert np.median(np.abs(v - q)) < 0.05                      # on the diagonal
    # against χ²₄ (both truncated at 9.488) the same sample leaves it, against its own law not
    for dist, off in ((robust.nis_distribution(None), True), (law, False)):
        p2, _ = figures.draw_nis_qq(ax, x[x <= 9.488], dist, 9.488)
        assert (np.median(np.abs(p2.get_ydata() - p2.get_xdata())) > 0.1) == off
    with pytest.raises(ValueError, match="at least one"):
        figures.draw_nis_qq(ax, [], law, gate)
    plt.close(fig)
