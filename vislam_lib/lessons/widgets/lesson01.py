"""Lesson 01: a twist and its screw, ``draw_twist`` and the sliders ``twist_explorer``."""

from __future__ import annotations

import numpy as np

from ...core.lie import exp_se3
from .. import figures
from .common import explorer_box, redraw

__all__ = ["draw_twist", "twist_explorer"]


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
