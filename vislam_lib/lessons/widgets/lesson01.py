"""Lesson 01: a twist and its screw, ``draw_twist`` and the sliders ``twist_explorer``; the
same small twist applied on the right and on the left of a pose (a predict-then-move
experiment), ``draw_perturbation`` and ``perturbation_explorer``."""

from __future__ import annotations

import numpy as np

from ...core.lie import adjoint, exp_se3, exp_so3, make_pose
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_twist", "twist_explorer", "draw_perturbation", "perturbation_explorer"]


def draw_twist(v, w, tau: float = 1.0, n: int = 80, frames: int = 5):
    """Draw the rigid motion ``exp(τ ξ^)`` of the twist ``ξ = [v; ω]`` in 3-D: the start
    frame (identity, labelled ``I``), the end frame ``exp(τ ξ^)`` (labelled ``T``), the
    path of its origin for ``s ∈ [0, τ]`` and the screw axis.

    ``v``, ``w``: (3,) linear and angular parts; ``tau``: duration. Returns the Figure; its
    axes hold a line labelled ``"origin path"`` with the ``n`` path points."""
    v = np.asarray(v, dtype=float).reshape(3)
    w = np.asarray(w, dtype=float).reshape(3)
    xi = np.concatenate([v, w])
    screw = figures.screw_axis(xi)
    angle = abs(tau) * np.linalg.norm(w)
    pitch = "∞ (translation)" if not np.isfinite(screw.pitch) else f"{screw.pitch:.2f} m/rad"
    title = (r"$\exp(\tau\,\xi^\wedge)$:  angle $\tau|\omega|$ = "
             f"{np.degrees(angle):.0f}°,  pitch {pitch}")
    fig, ax = figures.axes_3d(title=title)
    figures.draw_frame(ax, np.eye(4), length=0.6, label="I")
    drawn = figures.draw_screw(ax, xi, tau, n=n, frames=frames)
    figures.draw_frame(ax, exp_se3(tau * xi), length=0.6, label="T", linewidth=3.0)
    pts = [drawn["poses"][:, :3, 3], np.zeros((1, 3)), np.eye(3) * 0.6]
    if drawn["axis"] is not None:
        pts.append(np.stack(drawn["axis"].get_data_3d(), axis=1))
    figures.set_equal_3d(ax, np.concatenate(pts), margin=0.3)
    ax.legend(handles=[h for h in (drawn["path"], drawn["axis"]) if h is not None],
              loc="upper left", fontsize=8)
    fig.tight_layout()
    return fig


def twist_explorer(v=(0.5, 0.0, 0.3), w=(0.0, 0.0, 1.0), tau: float = 4.5, draw=None):
    """Sliders for ``v``, ``ω`` (each component in [-2, 2]) and ``τ`` (in [0, 2π]) that
    redraw ``draw_twist`` on release. ``draw`` replaces the drawing callback (for tests).

    Returns an ``ipywidgets.VBox``: the sliders in two columns, ``τ`` below, then the figure."""
    import ipywidgets as ipw

    def slider(name, value, lo, hi):
        return ipw.FloatSlider(value=float(value), min=lo, max=hi, step=0.05, description=name,
                               continuous_update=False, readout_format=".2f")

    controls = {f"v{c}": slider(f"v{c}", x, -2.0, 2.0) for c, x in zip("xyz", v, strict=True)}
    controls |= {f"w{c}": slider(f"ω{c}", x, -2.0, 2.0) for c, x in zip("xyz", w, strict=True)}
    controls["tau"] = slider("τ", tau, 0.0, round(2 * np.pi, 2))

    def show(vx, vy, vz, wx, wy, wz, tau):
        return redraw(draw, draw_twist, (vx, vy, vz), (wx, wy, wz), tau)

    columns = ipw.HBox([ipw.VBox([controls[f"v{c}"] for c in "xyz"]),
                        ipw.VBox([controls[f"w{c}"] for c in "xyz"])])
    return explorer_box(show, controls, rows=[columns, controls["tau"]])


def draw_perturbation(theta: float = 90.0, step: float = 0.5, turn: float = 0.0,
                      p=(2.0, 1.0), n: int = 40):
    """One small twist ``δ = [step, 0, 0 | 0, 0, turn]`` applied to the pose ``T`` (turned by
    ``theta`` degrees about z, at ``p`` = (x, y) m) on the right, ``T exp(δ^)`` (δ in T's
    own frame), and on the left, ``exp(δ^) T`` (δ in the world frame), seen from above.

    Draws the world frame, ``T``, both perturbed frames, the paths of their origins for
    ``s δ``, ``s ∈ [0, 1]`` (``n`` points), and the segment between the two end origins.
    The title gives their distance and ``Ad(T) δ``, the left twist that lands on the right
    frame (``T exp(δ^) = exp((Ad(T) δ)^) T``). Returns the Figure; its axes hold the
    lines ``"T"``, ``"T exp(δ^)  (right)"``, ``"exp(δ^) T  (left)"``, ``"right: T exp(sδ^)"``,
    ``"left: exp(sδ^) T"`` and ``"apart"`` (the segment)."""
    import matplotlib.pyplot as plt

    p = np.asarray(p, dtype=float).reshape(2)
    T = make_pose(exp_so3([0.0, 0.0, np.radians(theta)]), [p[0], p[1], 0.0])
    delta = np.array([step, 0.0, 0.0, 0.0, 0.0, turn], dtype=float)
    s = np.linspace(0.0, 1.0, n)[:, None]
    right_path, left_path = T @ exp_se3(s * delta), exp_se3(s * delta) @ T
    right, left = right_path[-1], left_path[-1]
    apart = float(np.linalg.norm(right[:3, 3] - left[:3, 3]))
    ad = adjoint(T) @ delta
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    figures.draw_frame_2d(ax, np.eye(4), length=0.6, label="world", alpha=0.45, marker="+",
                          color="0.3")
    figures.draw_frame_2d(ax, T, label="T", color="black")
    figures.draw_frame_2d(ax, right, label="T exp(δ^)  (right)", color="tab:blue", marker="o")
    figures.draw_frame_2d(ax, left, label="exp(δ^) T  (left)", color="tab:orange", marker="s")
    ax.plot(*right_path[:, :2, 3].T, color="tab:blue", lw=1.2, label="right: T exp(sδ^)")
    ax.plot(*left_path[:, :2, 3].T, color="tab:orange", lw=1.2, ls="--",
            label="left: exp(sδ^) T")
    ax.plot(*np.stack([right[:2, 3], left[:2, 3]], axis=1), color="black", ls=":", lw=1.0,
            label="apart")
    pts = np.concatenate([[[0.0, 0.0]], right_path[:, :2, 3], left_path[:, :2, 3]])
    lo, hi = pts.min(axis=0) - 0.8, pts.max(axis=0) + 0.8
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("world x (m)")
    ax.set_ylabel("world y (m)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(f"T turned {theta:.0f}°; δ = {step:.2f} m step, {turn:.2f} rad turn: the "
                 f"origins are {apart:.2f} m apart\nthe left twist that lands on T exp(δ^): "
                 f"Ad(T) δ = [{ad[0]:.2f}, {ad[1]:.2f}, 0 | 0, 0, {ad[5]:.2f}]", fontsize=9)
    fig.tight_layout()
    return fig


def perturbation_explorer(theta: float = 90.0, step: float = 0.5, turn: float = 0.0,
                          draw=None):
    """Sliders for the angle of ``T`` (-180 .. 180°), the step (-1 .. 1 m) and the turn
    (-0.5 .. 0.5 rad) of ``δ`` that redraw ``draw_perturbation(theta, step, turn)`` on
    release. ``draw`` replaces the drawing callback (for tests). Returns an
    ``ipywidgets.VBox``: the sliders, then the figure."""
    import ipywidgets as ipw

    def slider(name, value, lo, hi, step_, fmt):
        return ipw.FloatSlider(value=float(value), min=lo, max=hi, step=step_,
                               description=name, continuous_update=False, readout_format=fmt,
                               style={"description_width": "initial"})

    controls = {"theta": slider("angle of T (°)", theta, -180.0, 180.0, 15.0, ".0f"),
                "step": slider("δ step (m)", step, -1.0, 1.0, 0.1, ".1f"),
                "turn": slider("δ turn (rad)", turn, -0.5, 0.5, 0.05, ".2f")}

    def show(theta, step, turn):
        return redraw(draw, draw_perturbation, theta, step, turn)

    return explorer_box(show, controls)
