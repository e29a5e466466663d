"""Lesson 05's widgets (vislam_lib.lessons.widgets.lesson05): the single runs behind an ANEES
(``draw_nees_runs``) and the ANEES band against the number of runs with one overconfident run
(``draw_anees_band``), drawn without a kernel; the simulated χ² averages they draw
(vislam_lib.experiments.consistency_band) and the band figure helper
(vislam_lib.lessons.figures.draw_band_against_runs)."""

import matplotlib.pyplot as plt
import numpy as np
import pytest
from scipy.stats import chi2

from vislam_lib.core.metrics import nees_band
from vislam_lib.experiments import consistency_band
from vislam_lib.lessons import figures
from vislam_lib.lessons.widgets import (
    BAND_RUNS,
    anees_band_explorer,
    draw_anees_band,
    draw_nees_runs,
    nees_explorer,
)


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ experiments.consistency_band
def test_band_against_runs_is_nees_band_and_its_normal_approximation():
    runs = np.array([1, 10, 25, 100])
    lo, hi, approx = consistency_band.band_against_runs(6, runs)
    for r, a, b in zip(runs, lo, hi, strict=True):
        assert np.allclose([a, b], nees_band(6, int(r)))
    assert np.allclose(approx, 1.959964 * np.sqrt(12.0 / runs), rtol=1e-6)
    assert np.isclose(approx[2] / approx[3], 2.0)          # four times the runs: half the band
    assert abs((hi[3] - lo[3]) / 2 - approx[3]) < 0.02      # the approximation holds at R = 100


def test_sample_anees_is_the_average_of_chi2_draws():
    a = consistency_band.sample_anees(6, 25, n_draws=20000, rng=1)
    assert a.shape == (20000,)
    assert abs(a.mean() - 6.0) < 0.02
    assert np.isclose(a.var(), 2 * 6 / 25, rtol=0.05)       # var of χ²₆ / R
    assert abs(consistency_band.share_outside(a, 6, 25) - 0.05) < 0.006
    bad = consistency_band.sample_anees(6, 25, n_draws=20000, bad_mean=12.0, rng=1)
    assert np.isclose(bad.mean() - a.mean(), (12.0 - 6.0) / 25, atol=0.01)
    # the same seed gives the same consistent draws: only the bad run's share changes
    assert np.all(bad >= a)
    with pytest.raises(ValueError, match="runs >= 1"):
        consistency_band.sample_anees(6, 0)
    with pytest.raises(ValueError, match="bad_mean"):
        consistency_band.sample_anees(6, 5, bad_mean=-1.0)


def test_one_bad_run_is_visible_only_in_few_runs():
    lo, hi = nees_band(6, 1)
    # one run of mean NEES 12: its NEES is 2·χ²₆, outside the single-run band this often
    expected = chi2.sf(hi / 2, 6) + chi2.cdf(lo / 2, 6)
    bad1 = consistency_band.sample_anees(6, 1, n_draws=20000, bad_mean=12.0, rng=2)
    assert abs(consistency_band.share_outside(bad1, 6, 1) - expected) < 0.01
    bad25 = consistency_band.sample_anees(6, 25, n_draws=20000, bad_mean=12.0, rng=2)
    assert consistency_band.share_outside(bad25, 6, 25) < 0.1


# ------------------------------------------------------------------ figures.draw_band_against_runs
def test_draw_band_against_runs_draws_the_given_edges():
    fig, ax = plt.subplots()
    runs = np.array([1, 5, 25])
    lo, hi, approx = consistency_band.band_against_runs(6, runs)
    lines = figures.draw_band_against_runs(ax, runs, lo, hi, dof=6, approx=approx)
    assert np.allclose(_line(ax, "band edges").get_ydata(), hi)
    assert np.allclose(lines[1].get_ydata(), lo)
    assert np.allclose(_line(ax, "6 ± z·√(2·6/R)").get_ydata(), 6 + approx)
    assert ax.get_xscale() == "log"
    plt.close(fig)


# ------------------------------------------------------------------ widget: the ANEES band
def test_draw_anees_band_draws_the_band_and_the_draws():
    plt.close(draw_anees_band(runs=10))  # the first draw loads fonts and scipy
    fig = draw_anees_band(runs=25, bad_mean=12.0, n_draws=2000, seed=5)  # a redraw
    ax_r, ax_h = fig.axes
    lo, hi = nees_band(6, 25)
    edges = _line(ax_r, "band edges")
    assert np.array_equal(edges.get_xdata(), BAND_RUNS)
    assert np.allclose(edges.get_ydata(), [nees_band(6, int(r))[1] for r in BAND_RUNS])
    good = consistency_band.sample_anees(6, 25, 2000, rng=5)
    bad = consistency_band.sample_anees(6, 25, 2000, bad_mean=12.0, rng=5)
    scatter = {c.get_label(): c for c in ax_r.collections if c.get_label()}
    assert np.allclose(scatter["all runs consistent"].get_offsets()[:, 1], good[:200])
    assert np.allclose(scatter["one run of mean NEES 12"].get_offsets()[:, 1], bad[:200])
    assert ax_r.get_xscale() == "log" and ax_h.get_xlabel() == "ANEES of 25 runs"
    title = fig._suptitle.get_text()
    assert f"band [{lo:.2f}, {hi:.2f}] (width {hi - lo:.2f})" in title
    assert "moves the mean by 0.24" in title
    out_good = consistency_band.share_outside(good, 6, 25)
    out_bad = consistency_band.share_outside(bad, 6, 25)
    assert f"{out_good:.1%} → {out_bad:.1%}" in title
    plt.close(fig)


def test_anees_band_explorer_sliders_call_the_drawing():
    calls = []
    box = anees_band_explorer(runs=25, bad_mean=12.0, draw=lambda *a: calls.append(a))
    row, _out = box.children
    runs, bad = row.children
    assert [s.description for s in (runs, bad)] == ["runs R", "bad run NEES"]
    assert all(s.continuous_update is False for s in (runs, bad))
    assert calls == [(25, 12.0, 6)]  # drawn once when built
    runs.value = 100
    bad.value = 30.0
    assert calls[-1] == (100, 30.0, 6)
    assert runs.min == 1 and runs.max == BAND_RUNS[-1]


def test_anees_band_explorer_default_drawing_runs():
    box = anees_band_explorer()
    box.children[0].children[0].value = 5
    assert plt.get_fignums() == []  # the callback closes its figure


# ------------------------------------------------------------------ widget: the single runs
@pytest.fixture(scope="module")
def mc():
    rng = np.random.default_rng(0)
    nees = {k: rng.chisquare(d, size=(4, 30)) for k, d in (("nees", 6), ("nees_pos", 3),
                                                            ("nees_rot", 3))}
    return {"ekf": nees, "iekf": {k: 2 * v for k, v in nees.items()}}


def test_draw_nees_runs_draws_the_run_and_the_average(mc):
    fig = draw_nees_runs(mc, run=2, block="nees_pos", labels={"ekf": "EKF", "iekf": "IEKF"})
    ax0, ax1 = fig.axes
    assert np.allclose(_line(ax0, "run 2").get_ydata(), mc["ekf"]["nees_pos"][2])
    assert np.allclose(_line(ax1, "average").get_ydata(), mc["iekf"]["nees_pos"].mean(axis=0))
    assert ax0.get_title() == "EKF: position NEES (3 dof)"
    with pytest.raises(ValueError, match="run must be in"):
        draw_nees_runs(mc, run=4)
    plt.close(fig)


def test_nees_explorer_controls_call_the_drawing(mc):
    calls = []
    box = nees_explorer(mc, draw=lambda *a: calls.append(a))
    run, block = box.children[0].children
    assert run.continuous_update is False and run.max == 3
    run.value = 3
    block.value = "nees_rot"
    assert calls[-1][1:3] == (3, "nees_rot")
