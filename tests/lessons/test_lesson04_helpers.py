"""Lesson 04's figures: the update-cost figure (vislam_lib.lessons.figures.cost) and the V/W re-run
widget (vislam_lib.lessons.widgets.lesson04): the figures hold the numbers they claim. What they
draw is tested in tests/experiments/ (test_update_cost.py, test_slam_reruns.py)."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core.errors import FilterHealthError
from vislam_lib.core.slam import default_noise, run_slam
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.slam_reruns import rerun_slam
from vislam_lib.experiments.update_cost import update_cost
from vislam_lib.lessons import figures, widgets


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=60, seed=3), every=6)


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ plot: update cost
def test_plot_update_cost_draws_the_measured_points(small):
    res = run_slam(small)
    ref = (np.array([100, 200]), np.array([40, 40]), np.array([1e-4, 4e-4]))
    fig, (ax_n, ax_t) = figures.plot_update_cost({"window": res}, reference=ref)
    assert np.array_equal(_line(ax_n, "window").get_ydata(), res.state_size)
    N, m, t = update_cost(res.state_size, res.update_rows, res.update_time)
    scatter = next(c for c in ax_t.collections if c.get_label() == "window")
    assert np.allclose(scatter.get_offsets(), np.c_[N.astype(float) ** 2 * m, t * 1e3])
    cross = next(c for c in ax_t.collections if "syrk" in c.get_label())
    assert np.allclose(cross.get_offsets(), [[4e5, 0.1], [1.6e6, 0.4]])
    assert ax_t.get_xscale() == "log" and ax_t.get_yscale() == "log"


# ------------------------------------------------------------------ widgets: V and W re-run
def test_draw_slam_rerun_draws_the_run(small):
    fig = widgets.draw_slam_rerun(small, sigma_px=1.5, v_scale=2.0, w_scale=0.5)
    ax_map, ax_err = fig.axes
    run = rerun_slam(small, sigma_px=1.5, v_scale=2.0, w_scale=0.5)
    line = _line(ax_map, "SLAM")
    assert np.allclose(np.c_[line.get_xdata(), line.get_ydata()], run.result.poses[:, :2, 3])
    err = _line(ax_err, "dead reckoning").get_ydata()
    assert np.allclose(err, np.linalg.norm(run.dead_reckoning[:, :3, 3]
                                           - small.gt_poses[:, :3, 3], axis=1))
    assert f"SLAM {run.ate_slam:.2f} m" in ax_map.get_title()
    sv, sw = default_noise(small)
    assert f"({2 * sv:.3g} m/s)" in fig._suptitle.get_text()
    assert f"({0.5 * sw:.3g} rad/s)" in fig._suptitle.get_text()


def test_draw_slam_rerun_shows_a_breakdown(small, monkeypatch):
    def broken(ds, config):
        raise FilterHealthError("step 7: Σ has a negative variance")

    monkeypatch.setattr("vislam_lib.core.slam.run_slam", broken)
    fig = widgets.draw_slam_rerun(small)
    ax_map = fig.axes[0]
    assert "SLAM" not in [line.get_label() for line in ax_map.lines]
    assert "broke down" in ax_map.get_title() and "step 7" in ax_map.get_title()


def test_slam_noise_explorer_sliders_call_the_drawing(small):
    calls = []
    box = widgets.slam_noise_explorer(small, sigma_px=1.0, v_scale=1.0, w_scale=1.0,
                                      draw=lambda ds, *a: calls.append((ds, *a)))
    row, _out = box.children
    px, v, w = row.children
    assert [s.description for s in (px, v, w)] == ["σ_px", "σ_v ×", "σ_ω ×"]
    assert all(s.continuous_update is False for s in (px, v, w))
    assert calls == [(small, 1.0, 1.0, 1.0)]  # drawn once when built
    px.value = 2.5
    w.value = 10.0
    assert calls[-1] == (small, 2.5, 1.0, 10.0)
    assert 10.0 ** v.min == pytest.approx(0.1) and 10.0 ** v.max == pytest.approx(10.0)


def test_slam_noise_explorer_default_drawing_runs(small):
    box = widgets.slam_noise_explorer(small)
    box.children[0].children[0].value = 2.0
    assert plt.get_fignums() == []  # the callback closes its figure


# ------------------------------------------------------------------ widget: the marginalization age
@pytest.fixture(scope="module")
def age_runs():
    from vislam_lib.experiments.marginalization import max_age_sweep, miss_observations

    gappy = miss_observations(subsample(simulate(n_steps=80, seed=3), every=4), 0.3, seed=1)
    return gappy, max_age_sweep(gappy, ages=(1, 3, None))


def test_miss_observations_and_the_sweep(age_runs, small):
    from vislam_lib.core.metrics import ate
    from vislam_lib.core.slam import SlamConfig
    from vislam_lib.experiments.marginalization import miss_observations

    assert miss_observations(small, 0.0).n_observations == small.n_observations
    gappy, runs = age_runs
    assert [r.label for r in runs] == ["1", "3", "keep all"]
    res = run_slam(gappy, SlamConfig(max_age=1))
    assert runs[0].ate == pytest.approx(ate(res.poses, gappy.gt_poses).rmse)
    assert runs[0].reinitialized == res.stats["reinitialized"] > runs[-1].reinitialized == 0
    assert runs[-1].max_state > runs[0].max_state
    assert np.array_equal(runs[0].state_size, res.state_size)
    with pytest.raises(ValueError, match="share"):
        miss_observations(small, 1.0)


def test_draw_max_age_draws_the_runs(age_runs):
    _, runs = age_runs
    fig = widgets.draw_max_age(runs, 3)
    fig.canvas.draw()
    ax_a, ax_n = fig.axes[:2]
    assert np.allclose(_line(ax_a, "ATE").get_ydata(), [r.ate for r in runs])
    ax_t = fig.axes[2]
    assert np.allclose(_line(ax_t, "update time").get_ydata(), [r.ms_per_step for r in runs])
    assert ax_t.get_yscale() == "log"
    assert np.array_equal(_line(ax_n, "N, max_age=3").get_ydata(), runs[1].state_size)
    assert np.array_equal(_line(ax_n, "N, keep all").get_ydata(), runs[2].state_size)
    title = fig._suptitle.get_text()
    assert f"ATE {runs[1].ate:.3f} m" in title and f"largest N = {runs[1].max_state}" in title
    plt.close(fig)
    fig = widgets.draw_max_age(runs, None)  # keep all: no second N line
    assert [ln.get_label() for ln in fig.axes[1].lines] == ["N, max_age=keep all"]
    assert "max_age = keep all" in fig._suptitle.get_text()
    with pytest.raises(ValueError, match="max_age=7"):
        widgets.draw_max_age(runs, 7)


def test_max_age_explorer_slider_calls_the_drawing(age_runs):
    _, runs = age_runs
    calls = []
    box = widgets.max_age_explorer(runs, max_age=3, draw=lambda r, a: calls.append((r, a)))
    (row, _out) = box.children
    (slider,) = row.children
    assert slider.continuous_update is False
    assert list(slider.options) == ["1", "3", "keep all"]
    assert calls == [(runs, "3")]
    slider.value = "keep all"
    assert calls[-1] == (runs, "keep all")
