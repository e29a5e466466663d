"""What lesson 01 draws (vislam_lib.lessons.figures.frames, vislam_lib.lessons.widgets.lesson01),
the lesson 06 bias widget, and the lesson helpers (vislam_lib.lessons.source): the figures hold
the numbers they claim to show."""

import matplotlib.pyplot as plt
import numpy as np
import pytest

from vislam_lib.core import lie
from vislam_lib.core.numdiff import fd_jacobian
from vislam_lib.lessons import figures
from vislam_lib.lessons.source import Source, SourceError, show_source
from vislam_lib.lessons.widgets import draw_twist, twist_explorer


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _line(ax, label):
    return next(line for line in ax.lines if line.get_label() == label)


# ------------------------------------------------------------------ plot: frames and screws
def test_draw_frame_draws_the_rotation_columns():
    T = lie.make_pose(lie.exp_so3([0.0, 0.0, np.pi / 2]), [1.0, 2.0, 3.0])
    fig, ax = figures.axes_3d()
    artists = figures.draw_frame(ax, T, length=2.0, label="imu")
    assert len(artists) == 4  # x, y, z lines and the label
    for k, name in enumerate("xyz"):
        xyz = np.stack(_line(ax, f"imu {name}").get_data_3d(), axis=1)
        assert np.allclose(xyz[0], [1, 2, 3])
        assert np.allclose(xyz[1], T[:3, 3] + 2.0 * T[:3, k])
        assert _line(ax, f"imu {name}").get_color() == figures.FRAME_COLORS[k]


def test_draw_frame_rejects_a_batch():
    fig, ax = figures.axes_3d()
    with pytest.raises(lie.LieShapeError, match=r"\(4, 4\)"):
        figures.draw_frame(ax, np.tile(np.eye(4), (2, 1, 1)))


@pytest.mark.parametrize("xi", [
    [0.5, 0.0, 0.3, 0.0, 0.0, 1.0],    # helix about an offset axis
    [0.2, -0.4, 0.1, 0.3, -0.8, 0.5],  # general screw
    [0.0, 0.7, 0.0, 2.0, 0.0, 0.0],    # v ⟂ ω: pitch 0
])
def test_screw_axis_chasles(xi):
    """Points on the screw axis move along it (ω × q + v = h ω), every point keeps its
    distance to the axis, and the advance along it is h |ω| s."""
    xi = np.asarray(xi)
    v, w = xi[:3], xi[3:]
    q, a, h = figures.screw_axis(xi)
    assert np.isclose(np.linalg.norm(a), 1.0) and np.allclose(np.cross(a, w), 0)
    assert np.allclose(np.cross(w, q) + v, h * w)
    tau, n = 5.0, 40
    poses = figures.screw_path(xi, tau, n)
    s = np.linspace(0, tau, n)
    rel = poses[:, :3, 3] - q
    along = rel @ a
    radius = np.linalg.norm(rel - np.outer(along, a), axis=1)
    assert np.ptp(radius) < 1e-12
    assert np.allclose(along - along[0], h * np.linalg.norm(w) * s)
    # the axis points themselves stay on the axis
    Tq = poses @ np.append(q, 1.0)
    assert np.allclose(np.cross(Tq[:, :3] - q, a), 0, atol=1e-12)


def test_screw_axis_of_a_translation():
    q, a, h = figures.screw_axis([0.0, 3.0, 4.0, 0.0, 0.0, 0.0])
    assert np.isinf(h) and np.allclose(a, [0, 0.6, 0.8]) and np.allclose(q, 0)


def test_screw_path_matches_exp():
    xi = np.array([0.1, 0.2, 0.3, -0.4, 0.5, 0.6])
    poses = figures.screw_path(xi, 2.0, 11)
    assert poses.shape == (11, 4, 4)
    assert np.allclose(poses[0], np.eye(4))
    assert np.allclose(poses[5], lie.exp_se3(1.0 * xi))
    assert np.allclose(poses[-1], lie.exp_se3(2.0 * xi))


@pytest.mark.parametrize("bad", [np.zeros(3), np.zeros((2, 6))])
def test_screw_functions_reject_bad_shapes(bad):
    with pytest.raises(lie.LieShapeError, match=r"\(6,\)"):
        figures.screw_axis(bad)
    with pytest.raises(lie.LieShapeError, match=r"\(6,\)"):
        figures.screw_path(bad, 1.0)


def test_screw_path_needs_two_samples():
    with pytest.raises(ValueError, match="n >= 2"):
        figures.screw_path(np.ones(6), 1.0, 1)


def test_draw_screw_returns_what_it_drew():
    xi = np.array([0.5, 0.0, 0.3, 0.0, 0.0, 1.0])
    fig, ax = figures.axes_3d()
    drawn = figures.draw_screw(ax, xi, 4.5, n=30, frames=4)
    assert np.allclose(np.stack(drawn["path"].get_data_3d(), 1), drawn["poses"][:, :3, 3])
    assert len(drawn["frames"]) == 4 * 3
    ends = np.stack(drawn["axis"].get_data_3d(), 1)
    q, a, _ = figures.screw_axis(xi)
    assert np.allclose(np.cross(ends - q, a), 0)  # the dashed line is the screw axis
    fig, ax = figures.axes_3d()
    assert figures.draw_screw(ax, np.array([1.0, 0, 0, 0, 0, 0]), 1.0)["axis"] is None


def test_set_equal_3d_makes_a_cube():
    fig, ax = figures.axes_3d()
    figures.set_equal_3d(ax, np.array([[0, 0, 0], [4, 1, 2]]), margin=0.5)
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert np.allclose(spans, 5.0)
    assert np.allclose(np.mean(ax.get_ylim()), 0.5)


# ------------------------------------------------------------------ widgets: twist explorer
def test_draw_twist_draws_exp_of_the_twist():
    v, w, tau = np.array([0.5, 0.0, 0.3]), np.array([0.0, 0.0, 1.0]), 4.5
    fig = draw_twist(v, w, tau, n=50)
    (ax,) = fig.axes
    xyz = np.stack(_line(ax, "origin path").get_data_3d(), axis=1)
    s = np.linspace(0, tau, 50)
    assert np.allclose(xyz, lie.exp_se3(s[:, None] * np.concatenate([v, w]))[:, :3, 3])
    # the end frame T = exp(τ ξ^), its x axis drawn from its origin
    T = lie.exp_se3(tau * np.concatenate([v, w]))
    x_axis = np.stack(_line(ax, "T x").get_data_3d(), axis=1)
    assert np.allclose(x_axis[0], T[:3, 3]) and np.allclose(x_axis[1] - x_axis[0], 0.6 * T[:3, 0])
    assert "258°" in ax.get_title() and "0.30 m/rad" in ax.get_title()
    # every path point is inside the (cubic) view
    for k, lim in enumerate((ax.get_xlim(), ax.get_ylim(), ax.get_zlim())):
        assert lim[0] <= xyz[:, k].min() and xyz[:, k].max() <= lim[1]


def test_draw_twist_translation_has_no_axis():
    fig = draw_twist([1.0, 0.5, 0.0], [0.0, 0.0, 0.0], 2.0)
    (ax,) = fig.axes
    labels = [line.get_label() for line in ax.lines]
    assert "screw axis" not in labels and "translation" in ax.get_title()


def test_draw_twist_png_is_nonblank(tmp_path):
    fig = draw_twist([0.5, 0.0, 0.3], [0.0, 0.0, 1.0], 3.0)
    fig.savefig(tmp_path / "twist.png")
    img = plt.imread(tmp_path / "twist.png")
    assert img.shape[0] > 300 and img.shape[1] > 300
    assert (img[..., :3] < 0.5).mean() > 0.005  # something dark was drawn


def test_twist_explorer_sliders_call_the_drawing():
    calls = []
    box = twist_explorer(v=(0.5, 0.0, 0.3), w=(0.0, 0.0, 1.0), tau=4.5,
                         draw=lambda v, w, tau: calls.append((v, w, tau)))
    columns, tau_slider, _out = box.children
    v_sliders, w_sliders = (col.children for col in columns.children)
    sliders = [*v_sliders, *w_sliders, tau_slider]
    assert [s.description for s in sliders] == ["vx", "vy", "vz", "ωx", "ωy", "ωz", "τ"]
    assert all(s.continuous_update is False for s in sliders)
    assert calls == [((0.5, 0.0, 0.3), (0.0, 0.0, 1.0), 4.5)]  # drawn once when built
    w_sliders[1].value = -1.0
    tau_slider.value = 1.0
    assert calls[-1] == ((0.5, 0.0, 0.3), (0.0, -1.0, 1.0), 1.0)
    assert tau_slider.max >= 2 * np.pi - 0.01


def test_twist_explorer_default_drawing_runs(capsys):
    """Without a kernel the figure is displayed as text; the callback must not fail."""
    box = twist_explorer()
    box.children[1].value = 2.0
    assert plt.get_fignums() == []  # the callback closes its figure


# ------------------------------------------------------------------ lesson helpers
def test_show_source_shows_the_code():
    src = show_source(lie.exp_so3, lie.hat)
    assert isinstance(src, Source)
    text = repr(src)
    assert text.startswith("def exp_so3(w)") and "def hat(x)" in text
    md = src._repr_markdown_()
    assert "`vislam_lib.core.lie.exp_so3`" in md and md.count("```python") == 2


def test_show_source_errors():
    with pytest.raises(SourceError, match="max"):
        show_source(max)
    with pytest.raises(SourceError, match="at least one"):
        show_source()


def test_fd_jacobian_of_a_known_function():
    A = np.array([[1.0, 2.0, 0.0], [0.0, -1.0, 3.0]])
    f = lambda x: A @ x + np.sin(x[0])  # noqa: E731
    x = np.array([0.3, -0.2, 0.5])
    expected = A + np.outer(np.ones(2), [np.cos(0.3), 0, 0])
    assert np.allclose(fd_jacobian(f, x), expected, atol=1e-9)
    # matrix-valued functions are flattened row-major
    J = fd_jacobian(lambda s: lie.exp_so3(s), np.zeros(3))
    assert J.shape == (9, 3)
    assert np.allclose(J[:, 2].reshape(3, 3), lie.hat([0, 0, 1.0]))
    with pytest.raises(ValueError, match=r"\(n,\)"):
        fd_jacobian(f, np.zeros((3, 1)))


def test_bias_filter_figure_and_explorer():
    """Lesson 06's widget: the drawing function runs the bias filter and draws three axes;
    the explorer wires two log sliders to it."""
    from vislam_lib.data.sim import Faults, simulate
    from vislam_lib.lessons import widgets

    ds = simulate(n_steps=120, seed=4, sigma_v=0.1, sigma_w=0.01,
                  faults=Faults(gyro_bias=(-0.01, -0.01, 0.0)))
    fig = widgets.draw_bias_filter(ds, bias_walk=1e-4, truth=np.array([-0.01, -0.01, 0.0]))
    assert len(fig.axes) == 3 and "gate accepts" in fig._suptitle.get_text()
    assert len(fig.axes[0].lines) >= 2  # the estimate and the injected value
    seen = []
    box = widgets.bias_explorer(ds, draw=lambda d, w, p: seen.append((w, p)))
    sliders = box.children[0].children
    assert [s.description for s in sliders] == ["bias walk", "bias prior"]
    assert all(not s.continuous_update for s in sliders)
    sliders[0].value = 1e-3
    assert seen[-1][0] == sliders[0].value
