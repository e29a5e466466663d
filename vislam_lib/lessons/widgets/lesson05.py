"""Lesson 05: the single Monte Carlo runs behind an ANEES, ``draw_nees_runs`` and the
controls ``nees_explorer``; the ANEES band against the number of runs, with one overconfident
run among them, ``draw_anees_band`` and ``anees_band_explorer`` (simulated χ² draws,
``experiments.consistency_band``)."""

from __future__ import annotations

import numpy as np

from ...core.metrics import anees, nees_band
from ...experiments.consistency_band import band_against_runs, sample_anees, share_outside
from .. import figures
from .common import explorer_box, redraw

__all__ = ["NEES_BLOCKS", "draw_nees_runs", "nees_explorer", "BAND_RUNS", "draw_anees_band",
           "anees_band_explorer"]

#: the numbers of runs the band of ``draw_anees_band`` is drawn against
BAND_RUNS = np.unique(np.round(np.logspace(0, np.log10(400), 60)).astype(int))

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


def draw_anees_band(runs: int = 25, bad_mean: float = 12.0, dof: int = 6, n_draws: int = 2000,
                    seed: int = 5):
    """The 95 % band of the ANEES of ``runs`` runs, and ``n_draws`` simulated averages of
    χ²_dof draws (``consistency_band.sample_anees``, seeded by ``seed``): all runs consistent,
    and the same draws with one overconfident run of mean NEES ``bad_mean``.

    Left: the band edges against R (:data:`BAND_RUNS`, with the normal approximation
    ``dof ± z·√(2·dof/R)``), R = ``runs`` marked and 200 of the averages at R (lines
    ``"band edges"``; scatter ``"all runs consistent"``, ``"one run of mean NEES …"``).
    Right: the histograms of both sets of averages against the band. The title gives the
    band, its width, the shift of the mean that the bad run causes and the share of the
    averages outside the band, without and with it. Returns the Figure."""
    import matplotlib.pyplot as plt

    runs = int(runs)
    lo, hi = nees_band(dof, runs)
    good = sample_anees(dof, runs, n_draws, rng=seed)
    bad = sample_anees(dof, runs, n_draws, bad_mean=bad_mean, rng=seed)
    out_good, out_bad = share_outside(good, dof, runs), share_outside(bad, dof, runs)

    fig, (ax_r, ax_h) = plt.subplots(1, 2, figsize=(11, 4.0),
                                     gridspec_kw={"width_ratios": [1.3, 1]})
    b_lo, b_hi, approx = band_against_runs(dof, BAND_RUNS)
    figures.draw_band_against_runs(ax_r, BAND_RUNS, b_lo, b_hi, dof=dof, approx=approx)
    ax_r.axvline(runs, color="tab:purple", lw=1.0)
    jitter = np.exp(np.random.default_rng(seed).uniform(-0.06, 0.06, 200))
    ax_r.scatter(runs * jitter, good[:200], s=5, color="tab:blue", alpha=0.5,
                 label="all runs consistent")
    ax_r.scatter(runs * jitter, bad[:200], s=5, color="tab:red", alpha=0.5,
                 label=f"one run of mean NEES {bad_mean:g}")
    ax_r.set_ylim(0, max(3.0 * dof, float(np.percentile(bad, 99.5)) * 1.05))
    ax_r.legend(loc="upper right", fontsize=7)
    ax_r.set_title(f"the band narrows with R; {n_draws} simulated averages at R = {runs}",
                   fontsize=9)

    edges = np.linspace(min(good.min(), bad.min()), max(good.max(), bad.max()), 50)
    ax_h.hist(good, bins=edges, color="tab:blue", alpha=0.45,
              label=f"all consistent: {out_good:.1%} outside")
    ax_h.hist(bad, bins=edges, color="tab:red", alpha=0.45,
              label=f"one bad run: {out_bad:.1%} outside")
    ax_h.axvspan(lo, hi, color="0.6", alpha=0.25, lw=0, label=f"band [{lo:.2f}, {hi:.2f}]")
    ax_h.axvline(dof, color="0.3", ls="--", lw=1.0)
    ax_h.set_xlabel(f"ANEES of {runs} runs")
    ax_h.set_ylabel("draws")
    ax_h.legend(fontsize=7)
    ax_h.grid(alpha=0.3)
    fig.suptitle(f"R = {runs}: band [{lo:.2f}, {hi:.2f}] (width {hi - lo:.2f}); one run of mean "
                 f"NEES {bad_mean:g} moves the mean by {(bad_mean - dof) / runs:.2f}; outside "
                 f"the band {out_good:.1%} → {out_bad:.1%}", fontsize=9)
    fig.tight_layout()
    return fig


def anees_band_explorer(runs: int = 25, bad_mean: float = 12.0, dof: int = 6, draw=None):
    """Sliders for the number of runs R (1 .. 400) and the mean NEES of one overconfident run
    (6 .. 120) that redraw ``draw_anees_band(runs, bad_mean, dof)`` on release. ``draw``
    replaces the drawing callback (for tests). Returns an ``ipywidgets.VBox``."""
    import ipywidgets as ipw

    controls = {
        "runs": ipw.IntSlider(value=int(runs), min=1, max=int(BAND_RUNS[-1]), step=1,
                              description="runs R", continuous_update=False),
        "bad_mean": ipw.FloatSlider(value=float(bad_mean), min=float(dof), max=120.0, step=1.0,
                                    description="bad run NEES", continuous_update=False,
                                    style={"description_width": "initial"}),
    }

    def show(runs, bad_mean):
        return redraw(draw, draw_anees_band, runs, bad_mean, dof)

    return explorer_box(show, controls)
