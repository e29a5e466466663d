"""Lesson 05: the single Monte Carlo runs behind an ANEES, ``draw_nees_runs`` and the
controls ``nees_explorer``."""

from __future__ import annotations

import numpy as np

from ...core.metrics import anees, nees_band
from .common import explorer_box, redraw

__all__ = ["NEES_BLOCKS", "draw_nees_runs", "nees_explorer"]

#: the NEES blocks of ``experiments.slam_nees.pose_consistency``: key -> (name, dof)
NEES_BLOCKS = {"nees": ("pose", 6), "nees_pos": ("position", 3), "nees_rot": ("rotation", 3)}


def draw_nees_runs(mc: dict, run: int = 0, block: str = "nees", labels: dict | None = None,
                   dt: float = 0.1):
    """The NEES of one Monte Carlo run against the single-run χ² band, for every estimator of
    ``mc`` ({key: {"nees": (R, T), ...}}, as ``run_monte_carlo(slam_nees.compare_nees_run,
    ...)`` returns): one panel per estimator, the run's NEES (thin), the average over all runs
    (thick) and the two-sided 95 % band of a single run (``metrics.nees_band(dof, runs=1)``);
    log y axis. ``block``: a key of :data:`NEES_BLOCKS`; steps are ``dt`` s apart.
    Returns the Figure; each panel holds lines labelled ``"run {run}"`` and ``"average"``."""
    import matplotlib.pyplot as plt

    if block not in NEES_BLOCKS:
        raise ValueError(f"draw_nees_runs: block must be one of {list(NEES_BLOCKS)}, "
                         f"got {block!r}")
    labels = labels or {k: k for k in mc}
    name, dof = NEES_BLOCKS[block]
    first = np.asarray(mc[next(iter(labels))][block])
    if not 0 <= run < len(first):
        raise ValueError(f"draw_nees_runs: run must be in [0, {len(first) - 1}], got {run}")
    t = dt * np.arange(1, first.shape[1] + 1)
    lo, hi = nees_band(dof, runs=1)
    fig, axes = plt.subplots(1, len(labels), figsize=(3.7 * len(labels), 3.4), sharey=True,
                             squeeze=False)
    for ax, (key, label) in zip(axes[0], labels.items(), strict=True):
        v = np.asarray(mc[key][block], dtype=float)
        ax.axhspan(lo, hi, color="0.6", alpha=0.3, lw=0, label=f"one run: [{lo:.2f}, {hi:.2f}]")
        ax.axhline(dof, color="0.3", ls="--", lw=1.0)
        ax.plot(t, v[run], color="tab:blue", lw=0.8, label=f"run {run}")
        ax.plot(t, anees(v), color="black", lw=1.6, label="average")
        ax.set_yscale("log")
        ax.set_title(f"{label}: {name} NEES ({dof} dof)", fontsize=10)
        ax.set_xlabel("time (s)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    return fig


def nees_explorer(mc: dict, labels: dict | None = None, run: int = 0, block: str = "nees",
                  draw=None):
    """A slider over the runs and a choice of block (pose, position, rotation) that redraw
    ``draw_nees_runs(mc, run, block, labels)`` on release. ``draw`` replaces the drawing
    callback (for tests). Returns an ``ipywidgets.VBox``: the controls, then the figure."""
    import ipywidgets as ipw

    n_runs = len(np.asarray(mc[next(iter(labels or mc))]["nees"]))
    controls = {
        "run": ipw.IntSlider(value=int(run), min=0, max=n_runs - 1, step=1, description="run",
                             continuous_update=False),
        "block": ipw.Dropdown(options=[(f"{n} ({d} dof)", k) for k, (n, d) in NEES_BLOCKS.items()],
                              value=block, description="block"),
    }

    def show(run, block):
        return redraw(draw, draw_nees_runs, mc, run, block, labels)

    return explorer_box(show, controls)
