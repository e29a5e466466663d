"""Lesson 07: how long a window the smoother needs, ``draw_lag`` and ``lag_explorer`` (the
runs are precomputed by ``experiments.filter_vs_batch.lag_sweep``, so a redraw is instant)."""

from __future__ import annotations

import numpy as np

from .common import explorer_box, redraw

__all__ = ["draw_lag", "lag_explorer"]


def draw_lag(sweep, lag: float):
    """The smoother of window ``lag`` s (one of ``sweep.lags``) against the EKF and the batch.

    Left: position error (m) against time, log scale: the filtering estimate (each pose when
    it was the newest, ``"smoother, filtering"``), the smoothed one (each pose as it left the
    window, ``"smoother, smoothed"``), the EKF and the batch. Right: ATE against the lag, both
    estimates, the EKF and the batch as horizontal lines, ``lag`` marked. Returns the Figure."""
    import matplotlib.pyplot as plt

    lag = float(lag)
    if lag not in sweep.errors:
        raise ValueError(f"draw_lag: lag must be one of {list(sweep.lags)}, got {lag}")
    filt, smooth = sweep.errors[lag]
    t = sweep.t
    fig, (ax, ax_l) = plt.subplots(1, 2, figsize=(11, 3.8), gridspec_kw={"width_ratios": [1.6, 1]})
    ax.plot(t[1:], sweep.ekf[1:], color="tab:red", lw=1.0, label="EKF")
    ax.plot(t[1:], filt[1:], color="tab:green", lw=1.1, label="smoother, filtering")
    ax.plot(t[1:], smooth[1:], color="tab:olive", lw=1.1, ls="--", label="smoother, smoothed")
    ax.plot(t[1:], sweep.batch[1:], color="tab:blue", lw=1.1, label="batch optimum")
    ax.set_yscale("log")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("position error (m)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3, which="both")
    lags = np.array(sweep.lags)
    a = np.array([sweep.ate[x] for x in sweep.lags])
    ax_l.plot(lags, a[:, 0], "o-", color="tab:green", label="smoother, filtering")
    ax_l.plot(lags, a[:, 1], "s--", color="tab:olive", label="smoother, smoothed")
    ax_l.axhline(sweep.ate_ekf, color="tab:red", lw=1.0, label=f"EKF {sweep.ate_ekf:.3f} m")
    ax_l.axhline(sweep.ate_batch, color="tab:blue", lw=1.0,
                 label=f"batch {sweep.ate_batch:.3f} m")
    ax_l.axvline(lag, color="0.4", ls=":", lw=1.0)
    ax_l.set_yscale("log")
    ax_l.set_xlabel("lag (s)")
    ax_l.set_ylabel("ATE (m)")
    ax_l.legend(fontsize=7)
    ax_l.grid(alpha=0.3, which="both")
    f, s = sweep.ate[lag]
    fig.suptitle(f"lag {lag:g} s: ATE filtering {f:.3f} m, smoothed {s:.3f} m "
                 f"(EKF {sweep.ate_ekf:.3f} m, batch {sweep.ate_batch:.3f} m)", fontsize=10)
    fig.tight_layout()
    return fig


def lag_explorer(sweep, lag: float | None = None, draw=None):
    """A slider over ``sweep.lags`` that redraws ``draw_lag(sweep, lag)`` on release. ``draw``
    replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    lag = sweep.lags[0] if lag is None else float(lag)
    controls = {"lag": ipw.SelectionSlider(options=[(f"{x:g} s", x) for x in sweep.lags],
                                           value=lag, description="lag",
                                           continuous_update=False)}

    def show(lag):
        return redraw(draw, draw_lag, sweep, lag)

    return explorer_box(show, controls)
