"""Lesson 01's second widget (vislam_lib.lessons.widgets.lesson01): one twist applied on the
right and on the left of a pose (``draw_perturbation``, ``perturbation_explorer``), drawn
without a kernel, and the 2-D frame it draws with (vislam_lib.lessons.figures.draw_frame_2d).
The twist widget is tested in test_plot_widgets.py."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core import lie
from vislam_lib.core.errors import LieShapeError
from vislam_lib.lessons import figures
from vislam_lib.lessons.widgets import draw_perturbation, perturbation_explorer


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


def _pose(theta_deg, p=(2.0, 1.0)):
    return lie.make_pose(lie.exp_so3([0.0, 0.0, np.radians(theta_deg)]), [p[0], p[1], 0.0])


# ------------------------------------------------------------------ figures.draw_frame_2d
def test_draw_frame_2d_draws_the_x_and_y_axes_from_above():
    fig, ax = plt.subplots()
    T = lie.make_pose(lie.exp_so3([0.0, 0.0, np.pi / 2]), [1.0, 2.0, 3.0])
    origin, x_arrow, y_arrow = figures.draw_frame_2d(ax, T, length=0.5, label="T")
    assert origin.get_label() == "T" and np.allclose(origin.get_xydata(), [[1.0, 2.0]])
    # the arrows start at the origin and end at origin + length · (the axis, from above)
    for arrow, axis in ((x_arrow, [0.0, 0.5]), (y_arrow, [-0.5, 0.0])):
        verts = arrow.get_xy()
        tip = verts[np.argmax(verts @ np.asarray(axis))]
        assert np.allclose(tip, np.array([1.0, 2.0]) + axis, atol=1e-9)
    assert x_arrow.get_facecolor()[:3] == plt.matplotlib.colors.to_rgb("tab:red")
    with pytest.raises(LieShapeError, match=r"\(4, 4\)"):
        figures.draw_frame_2d(ax, np.eye(3))
    plt.close(fig)


# ------------------------------------------------------------------ draw_perturbation
@pytest.mark.parametrize("theta, step, turn", [(90.0, 0.5, 0.0), (0.0, 0.5, 0.0),
                                               (30.0, 0.5, 0.2), (-135.0, -1.0, -0.5)])
def test_draw_perturbation_draws_right_and_left(theta, step, turn):
    fig = draw_perturbation(theta, step, turn)
    fig.canvas.draw()
    ax = fig.axes[0]
    T = _pose(theta)
    delta = np.array([step, 0, 0, 0, 0, turn])
    right, left = T @ lie.exp_se3(delta), lie.exp_se3(delta) @ T
    assert np.allclose(_line(ax, "T").get_xydata(), [T[:2, 3]])
    assert np.allclose(_line(ax, "T exp(δ^)  (right)").get_xydata(), [right[:2, 3]])
    assert np.allclose(_line(ax, "exp(δ^) T  (left)").get_xydata(), [left[:2, 3]])
    # the paths: the right one along T's own axes, the left one about the world origin
    s = np.linspace(0, 1, 40)[:, None]
    assert np.allclose(_line(ax, "right: T exp(sδ^)").get_xydata(),
                       (T @ lie.exp_se3(s * delta))[:, :2, 3])
    assert np.allclose(_line(ax, "left: exp(sδ^) T").get_xydata(),
                       (lie.exp_se3(s * delta) @ T)[:, :2, 3])
    assert np.allclose(_line(ax, "apart").get_xydata(), [right[:2, 3], left[:2, 3]])
    apart = np.linalg.norm(right[:3, 3] - left[:3, 3])
    ad = lie.adjoint(T) @ delta
    title = ax.get_title()
    assert f"T turned {theta:.0f}°" in title and f"{apart:.2f} m apart" in title
    assert f"Ad(T) δ = [{ad[0]:.2f}, {ad[1]:.2f}, 0 | 0, 0, {ad[5]:.2f}]" in title
    assert ax.get_xlabel() == "world x (m)" and ax.get_aspect() == 1.0
    plt.close(fig)


def test_draw_perturbation_distances_are_the_adjoint():
    """A step ρ: the origins end 2|ρ| sin(θ/2) apart; a turn φ: the left frame swings about
    the world origin by 2|p| sin(φ/2), whatever θ, while the right one turns in place."""
    for theta in (0.0, 45.0, 90.0, 180.0):
        title = draw_perturbation(theta, 0.5, 0.0).axes[0].get_title()
        assert f"{2 * 0.5 * np.sin(np.radians(theta) / 2):.2f} m apart" in title
        fig = draw_perturbation(theta, 0.0, 0.2)
        ax = fig.axes[0]
        assert np.allclose(_line(ax, "T exp(δ^)  (right)").get_xydata(), [[2.0, 1.0]])
        assert f"{2 * np.hypot(2, 1) * np.sin(0.1):.2f} m apart" in ax.get_title()
        plt.close("all")


# ------------------------------------------------------------------ the explorers' wiring
def test_perturbation_explorer_sliders_call_the_drawing():
    calls = []
    box = perturbation_explorer(theta=90.0, step=0.5, turn=0.0,
                                draw=lambda *a: calls.append(a))
    sliders, _out = box.children
    theta, step, turn = sliders.children
    assert [s.description for s in (theta, step, turn)] == ["angle of T (°)", "δ step (m)",
                                                            "δ turn (rad)"]
    assert all(s.continuous_update is False for s in (theta, step, turn))
    assert (theta.min, theta.max, step.min, step.max, turn.min, turn.max) == \
        (-180.0, 180.0, -1.0, 1.0, -0.5, 0.5)
    assert calls == [(90.0, 0.5, 0.0)]  # drawn once when built
    theta.value = 30.0
    turn.value = 0.2
    assert calls[-1] == (30.0, 0.5, 0.2)


def test_perturbation_explorer_default_drawing_runs():
    box = perturbation_explorer()
    box.children[0].children[0].value = 45.0
    assert plt.get_fignums() == []  # the callback closes its figure
