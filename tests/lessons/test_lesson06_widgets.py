"""Lesson 06's widgets (vislam_lib.lessons.widgets.lesson06): the pixel noise told to the
filter against the gate and the NIS (``draw_pixel_noise``, ``pixel_noise_explorer``), drawn
from precomputed runs without a kernel; the runs (vislam_lib.experiments.pixel_noise) and
the figure helper (vislam_lib.lessons.figures.draw_against_sigma_px). The bias widget's runs
are tested in tests/experiments/test_slam_reruns.py."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core.metrics import nis_gate, real_data_figures
from vislam_lib.core.slam import SlamConfig, run_slam
from vislam_lib.data import subsample
from vislam_lib.data.sim import simulate
from vislam_lib.experiments import pixel_noise
from vislam_lib.lessons import figures, widgets


@pytest.fixture(scope="module")
def small():
    return subsample(simulate(n_steps=60, seed=3, sigma_px=0.5), every=3)


@pytest.fixture(scope="module")
def heavy(small):
    return pixel_noise.heavy_tailed_pixels(small, share=0.2, sigma_tail=3.0, seed=1)


@pytest.fixture(scope="module")
def sweep(heavy):
    return pixel_noise.sigma_px_sweep(heavy, sigmas=(0.5, 2.0), prior_std=0.0)


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ experiments.pixel_noise
def test_heavy_tailed_pixels_changes_a_share_of_the_observations(small, heavy):
    changed = np.any(heavy.obs_z != small.obs_z, axis=1)
    assert changed.sum() == heavy.meta["heavy_tail"]["changed"]
    assert abs(changed.mean() - 0.2) < 0.03
    extra = (heavy.obs_z - small.obs_z)[changed]
    assert np.isclose(extra.std(), 3.0, rtol=0.1)
    assert np.array_equal(heavy.obs_step, small.obs_step) and heavy.gt_poses is small.gt_poses
    again = pixel_noise.heavy_tailed_pixels(small, share=0.2, sigma_tail=3.0, seed=1)
    assert np.array_equal(again.obs_z, heavy.obs_z)               # seeded
    with pytest.raises(ValueError, match="share"):
        pixel_noise.heavy_tailed_pixels(small, share=1.0)


def test_sigma_px_sweep_keeps_what_the_filter_measured(heavy, sweep):
    assert sorted(sweep) == [0.5, 2.0]
    r = run_slam(heavy, SlamConfig(sigma_px=2.0, prior_std=0.0))
    f = real_data_figures(r)
    run = sweep[2.0]
    assert run.sigma_px == 2.0
    assert np.isclose(run.gate_accept_share, f["gate_accept_share"])
    assert np.isclose(run.mean_nis, f["mean_nis"])
    assert np.allclose(run.nis, r.nis)
    # a larger σ_px accepts more of the tail and lowers the NIS of the rest
    assert sweep[2.0].gate_accept_share > sweep[0.5].gate_accept_share
    assert sweep[2.0].mean_nis < sweep[0.5].mean_nis
    with pytest.raises(ValueError, match="σ_px"):
        pixel_noise.sigma_px_sweep(heavy, sigmas=(0.0,))


# ------------------------------------------------------------------ figures.draw_against_sigma_px
def test_draw_against_sigma_px_draws_the_values():
    fig, ax = plt.subplots()
    line, target, marker = figures.draw_against_sigma_px(ax, [0.5, 1, 2], [0.7, 0.8, 0.9], 0.9,
                                                         current=1.1, label="gate accepts")
    assert np.allclose(line.get_ydata(), [0.7, 0.8, 0.9])
    assert np.allclose(target.get_ydata(), [0.9, 0.9])
    assert np.allclose(marker.get_xydata(), [[1.0, 0.8]])       # the nearest run is ringed
    assert ax.get_xscale() == "log"
    with pytest.raises(ValueError, match="one shape"):
        figures.draw_against_sigma_px(ax, [1, 2], [1.0])
    plt.close(fig)


# ------------------------------------------------------------------ widget: σ_px sweep
def test_draw_pixel_noise_draws_the_sweep(sweep):
    plt.close(widgets.draw_pixel_noise(sweep, sigma_px=0.5))  # the first draw loads fonts
    fig = widgets.draw_pixel_noise(sweep, sigma_px=2.0)  # a redraw, as the slider does it
    ax_a, ax_n, ax_h = fig.axes
    acc = _line(ax_a, "gate accepts")
    assert np.allclose(acc.get_xdata(), [0.5, 2.0])
    assert np.allclose(acc.get_ydata(), [sweep[0.5].gate_accept_share,
                                         sweep[2.0].gate_accept_share])
    assert np.allclose(_line(ax_n, "mean NIS").get_ydata(), [sweep[0.5].mean_nis,
                                                             sweep[2.0].mean_nis])
    assert np.allclose(_line(ax_a, "90 %").get_ydata(), 0.9)
    assert np.allclose(_line(ax_n, "4 (consistent)").get_ydata(), 4.0)
    run = sweep[2.0]
    counts, _ = np.histogram(run.nis, bins=np.linspace(0, nis_gate(4), 41))
    assert f"({int(counts.sum())})" in ax_h.get_legend().get_texts()[0].get_text()
    assert ax_h.get_title() == "NIS at σ_px = 2 px"
    title = fig._suptitle.get_text()
    assert f"gate accepts {run.gate_accept_share:.1%}, mean NIS {run.mean_nis:.2f}" in title
    assert f"ATE {run.ate:.2f} m" in title
    plt.close(fig)


def test_pixel_noise_explorer_slider_calls_the_drawing(sweep):
    calls = []
    box = widgets.pixel_noise_explorer(sweep, sigma_px=0.4, draw=lambda *a: calls.append(a))
    row, _out = box.children
    (slider,) = row.children
    assert slider.continuous_update is False and slider.description == "σ_px (px)"
    assert [label for label, _ in slider.options] == ["0.5", "2"]
    assert calls == [(sweep, 0.5)]  # drawn once when built, at the nearest precomputed run
    slider.value = 2.0
    assert calls[-1] == (sweep, 2.0)


def test_pixel_noise_explorer_default_drawing_runs(sweep, monkeypatch):
    def no_filter(*a, **k):
        raise AssertionError("moving the slider must not run the filter")

    monkeypatch.setattr("vislam_lib.core.slam.run_slam", no_filter)
    box = widgets.pixel_noise_explorer(sweep)
    box.children[0].children[0].value = 2.0
    assert plt.get_fignums() == []  # the callback closes its figure
