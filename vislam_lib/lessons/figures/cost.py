"""Lesson 04 (and ``benchmarks/slam.py``): the cost of a joint EKF update.

``plot_update_cost``: the state size per step, and each update's time against the flop count
``N² m`` of the symmetric downdate, beside one BLAS ``syrk`` of the same size (measured by
:mod:`vislam_lib.experiments.update_cost`).
"""

from __future__ import annotations

import numpy as np

from ...experiments.update_cost import update_cost

__all__ = ["plot_update_cost"]

def plot_update_cost(runs: dict, reference=None, axes=None, figsize=(11, 4)):
    """Two panels for SLAM runs {label: SlamResult}: the state size N per step (left), and
    each step's update time against ``N² m`` (right, log-log), the flop count of the
    symmetric downdate. ``reference``: optional ``(N, m, seconds)`` arrays of ``syrk``
    timings, drawn as black crosses. Returns ``(fig, (ax_size, ax_time))``; the scatter
    of run ``label`` carries that label."""
    import matplotlib.pyplot as plt

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=figsize)
    else:
        fig = axes[0].figure
    ax_n, ax_t = axes
    for label, res in runs.items():
        (line,) = ax_n.plot(np.asarray(res.state_size), lw=1.2, label=label)
        N, m, secs = update_cost(res.state_size, res.update_rows, res.update_time)
        ax_t.scatter(N.astype(float) ** 2 * m, secs * 1e3, s=6, alpha=0.5,
                     color=line.get_color(), label=label)
    if reference is not None:
        N, m, secs = (np.asarray(a) for a in reference)
        ax_t.scatter(N.astype(float) ** 2 * m, secs * 1e3, s=25, marker="x", color="black",
                     label="one syrk (B Bᵀ), same N, m")
    ax_n.set_xlabel("step")
    ax_n.set_ylabel("state dimension N")
    ax_n.grid(alpha=0.3)
    ax_n.legend(fontsize=8)
    ax_t.set_xscale("log")
    ax_t.set_yscale("log")
    ax_t.set_xlabel("N² m  (multiply-adds of the downdate Σ − BᵀB)")
    ax_t.set_ylabel("update time (ms)")
    ax_t.grid(alpha=0.3, which="both")
    ax_t.legend(fontsize=8)
    fig.tight_layout()
    return fig, (ax_n, ax_t)
