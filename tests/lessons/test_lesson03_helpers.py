"""What lesson 03 draws (vislam_lib.lessons.figures.maps, vislam_lib.lessons.widgets.lesson03): the
ellipses have the sizes of the covariances, the widget shows the landmarks of its window
coloured by their error. The map history it draws is tested in tests/experiments/."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core.camera import stereo_depth_std
from vislam_lib.core.lie import exp_so3
from vislam_lib.core.mapping import OUTCOMES
from vislam_lib.data.sim import simulate
from vislam_lib.experiments.map_history import record_mapping
from vislam_lib.lessons import figures, widgets


@pytest.fixture(scope="module")
def drive():
    return simulate(n_steps=120, seed=21)


@pytest.fixture(scope="module")
def history(drive):
    return record_mapping(drive, drive.gt_poses)


def _collection(ax, gid="landmark ellipses"):
    return next(c for c in ax.collections if c.get_gid() == gid)


# ------------------------------------------------------------------ plot: ellipses
def test_ellipse_axes_of_a_rotated_covariance():
    R = exp_so3([0.0, 0.0, np.radians(30.0)])
    C = R @ np.diag([9.0, 1.0, 4.0]) @ R.T
    w, h, a = figures.ellipse_axes(C[None], nsigma=2.0)
    assert np.allclose([w[0], h[0]], [12.0, 4.0])
    assert np.isclose(a[0] % 180, 30.0)
    with pytest.raises(ValueError, match=r"\(n, 3, 3\)"):
        figures.ellipse_axes(np.eye(3))


def test_draw_landmark_ellipses_sizes_colours_and_highlight(rng):
    n = 6
    means = rng.normal(size=(n, 3)) * 10
    A = rng.normal(size=(n, 3, 3))
    covs = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(3)
    errors = np.linspace(0.1, 1.2, n)
    seen = np.array([True, False, False, True, False, False])
    fig, ax = plt.subplots()
    drawn = figures.draw_landmark_ellipses(ax, means, covs, errors, nsigma=3.0, vmax=1.0,
                                        highlight=seen)
    assert _collection(ax) is drawn.collection and len(drawn.ellipses) == n
    for e, m, C in zip(drawn.ellipses, means, covs, strict=True):
        lam = np.linalg.eigvalsh(C[:2, :2])
        assert np.allclose(e.center, m[:2])
        assert np.allclose([e.width, e.height], 6.0 * np.sqrt(lam[::-1]))
    assert np.allclose(drawn.collection.get_array(), errors)
    assert drawn.collection.get_clim() == (0.0, 1.0)
    lw = drawn.collection.get_linewidths()
    assert np.allclose(lw, np.where(seen, 2.4, 0.8))
    assert np.allclose(_collection(ax, "landmark means").get_offsets(), means[:, :2])


def test_plot_landmark_map_draws_only_the_window():
    means = np.array([[0.0, 0, 0], [5, 5, 1], [30, 0, 2], [np.nan, 0, 0], [-9, 9, 0]])
    covs = np.tile(np.eye(3) * 0.25, (5, 1, 1))
    errors = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    fig, ax = figures.plot_landmark_map(means, covs, errors, center=(0, 0), half_width=10.0)
    coll = _collection(ax)
    assert len(coll.get_paths()) == 3
    assert np.allclose(coll.get_array(), [0.1, 0.2, 0.5])
    assert ax.get_xlim() == (-10.0, 10.0) and ax.get_ylim() == (-10.0, 10.0)
    assert len(fig.axes) == 2  # the map and its colour bar


def test_plot_error_vs_depth_lines():
    depth = np.linspace(2, 50, 500)
    err = stereo_depth_std(depth, 550.0, 0.6) * 0.5
    fig, ax = figures.plot_error_vs_depth(depth, err, 550.0, 0.6, bins=5)
    lines = {line.get_label(): line for line in ax.lines}
    x, y = lines["σ_z of one stereo pair"].get_data()
    assert np.allclose(y, x**2 * np.sqrt(2) / (550.0 * 0.6))
    xb, yb = lines["RMS error per bin"].get_data()
    assert len(xb) == 5 and (np.diff(yb) > 0).all()
    assert ax.get_yscale() == "log"


# ------------------------------------------------------------------ widget
def test_draw_map_step_shows_the_window_coloured_by_error(drive, history):
    step = 60
    fig = widgets.draw_map_step(history, step, half_width=30.0, nsigma=2.0, vmax=1.5)
    ax = fig.axes[0]
    ids, means, covs, _ = history.state_at(step)
    T = drive.gt_poses[step]
    center = T[:2, 3] + 15.0 * T[:2, 0] / np.linalg.norm(T[:2, 0])
    sel = (np.abs(means[:, :2] - center) <= 30.0).all(axis=1)
    coll = _collection(ax)
    assert len(coll.get_paths()) == sel.sum() > 20
    err = np.linalg.norm(means[sel] - drive.gt_landmarks[ids[sel]], axis=1)
    assert np.allclose(coll.get_array(), err)
    width, _, _ = figures.ellipse_axes(covs[sel], 2.0)
    assert f"{sel.sum()} landmarks in view" in ax.get_title()
    assert f"median 2σ ellipse {np.median(width):.2f} m" in ax.get_title()
    # the landmarks that this step's observations updated (or started) are drawn thicker
    a, b = drive.step_starts[step], drive.step_starts[step + 1]
    used = np.isin(history.outcome[a:b], [OUTCOMES.index("updated"),
                                          OUTCOMES.index("initialized")])
    seen = np.isin(ids[sel], drive.obs_landmark[a:b][used])
    assert 10 < seen.sum() < sel.sum()
    assert np.allclose(coll.get_linewidths(), np.where(seen, 2.4, 0.8))


def test_draw_map_step_ellipses_shrink_over_time(history):
    """The same landmarks, a few steps apart: their median ellipse width goes down."""
    ids0, _, covs0, _ = history.state_at(20)
    ids1, _, covs1, _ = history.state_at(40)
    both = np.intersect1d(ids0, ids1)
    w0 = figures.ellipse_axes(covs0[np.isin(ids0, both)])[0]
    w1 = figures.ellipse_axes(covs1[np.isin(ids1, both)])[0]
    assert len(both) > 50 and np.median(w1) < 0.8 * np.median(w0)


def test_map_explorer_sliders_call_the_drawing(history):
    calls = []
    box = widgets.map_explorer(history, step=10, half_width=25.0,
                               draw=lambda h, s, w: calls.append((h, s, w)))
    (controls, _out) = box.children
    step, width = controls.children
    assert not step.continuous_update and not width.continuous_update
    assert (step.min, step.max) == (0, history.n_steps - 1)
    assert calls[-1] == (history, 10, 25.0)
    step.value = 99
    assert calls[-1] == (history, 99, 25.0)


# ------------------------------------------------------------------ widget: the wrong dπ/dq
K_S = np.array([[550.0, 0, 600, 0], [0, 550, 200, 0], [550, 0, 600, -330], [0, 550, 200, 0]])


def test_misprinted_jacobians_are_the_errata():
    from vislam_lib.core.camera import dpi_dq

    q = np.array([[2.0, 1.5, 12.0, 1.0], [-1.0, 3.0, 40.0, 1.0]])
    report = widgets.dpi_dq_as_printed(q)
    assert np.allclose(report[:, 3, 2], -1.0 / (q[:, 1] * q[:, 2]))  # (1/q₃)(-q₄/q₂)
    mask = np.ones((4, 4), bool)
    mask[3, 2] = False
    assert np.allclose(report[:, mask], dpi_dq(q)[:, mask])  # nothing else differs
    assert np.allclose(widgets.dpi_dq_without_leading(q), q[:, 2, None, None] * dpi_dq(q))


def test_jacobian_errors_against_depth():
    from vislam_lib.experiments.projection_jacobian import jacobian_errors, pixel_shifts
    from vislam_lib.lessons.widgets.lesson03 import JACOBIANS

    depths = np.array([1.0, 1.5, 12.0, 60.0])
    e = jacobian_errors(JACOBIANS, depths, x=2.0, y=1.5)
    assert (e["dpi_dq (library)"] < 1e-8).all()
    assert np.allclose(e["without the leading 1/q3"], depths - 1.0, atol=1e-7)  # q₃ J vs J
    assert e["report: -q4/q2"][1] < 1e-8 < e["report: -q4/q2"][[0, 2, 3]].min()  # exact at q₃ = q₂
    exact, lin = pixel_shifts(JACOBIANS, K_S, 20.0, x=2.0, y=1.5, move=0.02)
    assert np.allclose(lin["dpi_dq (library)"], exact, rtol=0.05)
    wrong = lin["report: -q4/q2"] - lin["dpi_dq (library)"]
    assert np.allclose(wrong[[0, 1, 3]], 0.0) and abs(wrong[2]) > 0.5  # only u_R
    assert np.allclose(lin["without the leading 1/q3"], 20.0 * lin["dpi_dq (library)"])


def test_draw_jacobian_depth_draws_the_errors():
    from vislam_lib.experiments.projection_jacobian import jacobian_errors
    from vislam_lib.lessons.widgets.lesson03 import JACOBIANS

    fig = widgets.draw_jacobian_depth(K_S, depth=12.0, y=1.5)
    fig.canvas.draw()
    ax_e, ax_p = fig.axes
    lines = {ln.get_label(): ln for ln in ax_e.lines}
    for label in JACOBIANS:
        x, y = lines[label].get_data()
        assert x.min() == 1.0 and x.max() == 60.0
        expected = jacobian_errors({label: JACOBIANS[label]}, x)[label]
        assert np.allclose(y, np.maximum(expected, 1e-16))
    assert ax_e.get_yscale() == "log"
    assert "0.33 (report)" in ax_e.get_title() and "11 (no 1/q3)" in ax_e.get_title()
    assert [t.get_text() for t in ax_p.get_xticklabels()] == ["uL", "vL", "uR", "vR"]
    assert len(ax_p.patches) == 4 * 4  # exact + three Jacobians, four pixels
    assert "uR off by" in ax_p.get_title()
    plt.close(fig)


def test_jacobian_depth_explorer_sliders_call_the_drawing():
    calls = []
    box = widgets.jacobian_depth_explorer(K_S, depth=12.0, y=1.5,
                                          draw=lambda K, d, y: calls.append((K, d, y)))
    (row, _out) = box.children
    depth, y = row.children
    assert not depth.continuous_update and not y.continuous_update
    assert (depth.min, depth.max) == (1.0, 60.0) and y.min > 0
    assert calls[-1][1:] == (12.0, 1.5) and calls[-1][0] is K_S
    depth.value = 45.0
    y.value = 2.5
    assert calls[-1][1:] == (45.0, 2.5)
