"""Lesson 05: consistency over Monte Carlo runs (the NIS histogram also in lessons 03, 06).

``plot_anees_sweep`` (ANEES against a parameter), ``draw_rms_error_vs_sigma`` (errors against
the filter's σ), ``plot_nis_histogram`` (NIS against the truncated χ² density,
``core.metrics.truncated_chi2_pdf``) and ``draw_band_against_runs`` (the ANEES band against
the number of runs, ``experiments.consistency_band.band_against_runs``).
"""

from __future__ import annotations

import numpy as np

from ...core.metrics import truncated_chi2_pdf
from .common import figure_axes

__all__ = ["plot_anees_sweep", "draw_rms_error_vs_sigma", "plot_nis_histogram",
           "draw_band_against_runs"]


def plot_anees_sweep(values, anees: dict, band, dof: int = 6, xlabel: str = "",
                     slope: float | None = None, ax=None, title: str | None = None,
                     figsize=(5.0, 3.6)):
    """ANEES against a parameter (e.g. σ_px), one line per filter {label: (n,)} at
    ``values`` (n,), log-log, with the χ² band (2,) shaded and the expected ``dof`` dashed;
    ``slope`` adds a reference ``∝ value^slope`` through the first line's first point.
    Returns ``(fig, ax)``."""

    values = np.asarray(values, dtype=float)
    fig, ax = figure_axes(ax, figsize)
    lo, hi = np.asarray(band, dtype=float)
    ax.axhspan(lo, hi, color="0.6", alpha=0.3, lw=0, label=f"95% band [{lo:.2f}, {hi:.2f}]")
    ax.axhline(dof, color="0.3", ls="--", lw=1.0, label=f"expected {dof}")
    colors = ("tab:red", "tab:blue", "tab:orange", "tab:green", "tab:purple")
    first = None
    for k, (label, a) in enumerate(anees.items()):
        a = np.asarray(a, dtype=float)
        if a.shape != values.shape:
            raise ValueError(f"plot_anees_sweep: {label!r} has shape {a.shape}, the values "
                             f"{values.shape}")
        ax.plot(values, a, "o-", color=colors[k % len(colors)], label=label)
        first = a if first is None else first
    if slope is not None and first is not None:
        ref = first[0] * (values / values[0]) ** slope
        ax.plot(values, ref, ":", color="0.2", lw=1.0, label=f"∝ {xlabel or 'x'}^{slope:g}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("ANEES")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, loc="upper left")
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


def draw_rms_error_vs_sigma(ax, t, err, std, label: str, color: str = "tab:blue",
                            scale: float = 1.0):
    """Over R runs: the RMS of the errors ``err`` (R, T) (solid) and the RMS of the filter's
    standard deviations ``std`` (R, T) (dashed), both times ``scale`` (e.g. 180/π for
    degrees). A consistent filter has the two on top of each other.
    Returns ``(error_line, sigma_line)``."""
    err, std = np.asarray(err, dtype=float), np.asarray(std, dtype=float)
    if err.ndim != 2 or err.shape != std.shape or err.shape[1] != len(t):
        raise ValueError(f"draw_rms_error_vs_sigma: expected err and std of shape (R, T) with "
                         f"T = len(t) = {len(t)}, got {err.shape} and {std.shape}")
    rms_err = scale * np.sqrt(np.mean(err**2, axis=0))
    rms_std = scale * np.sqrt(np.mean(std**2, axis=0))
    (line_e,) = ax.plot(t, rms_err, color=color, lw=1.4, label=f"{label}: RMS error")
    (line_s,) = ax.plot(t, rms_std, color=color, lw=1.2, ls="--", label=f"{label}: filter σ")
    return line_e, line_s


def plot_nis_histogram(counts, bins, dof: int = 4, gate: float | None = None, ax=None,
                       label: str = "accepted NIS", title: str | None = None,
                       figsize=(5.0, 3.4)):
    """A histogram of NIS values given as ``counts`` (n_bins,) or (R, n_bins) (summed over
    runs) on the edges ``bins`` (n_bins + 1,), normalized to a density, against the χ²_dof
    density truncated at ``gate`` (default: the last edge). Returns ``(fig, ax)``."""

    counts = np.asarray(counts, dtype=float)
    counts = counts.sum(axis=0) if counts.ndim == 2 else counts
    bins = np.asarray(bins, dtype=float)
    if counts.ndim != 1 or bins.shape != (len(counts) + 1,):
        raise ValueError(f"plot_nis_histogram: expected counts (n,) or (R, n) and bins "
                         f"(n + 1,), got {counts.shape} and {bins.shape}")
    fig, ax = figure_axes(ax, figsize)
    gate = float(bins[-1]) if gate is None else gate
    density = counts / (counts.sum() * np.diff(bins))
    ax.stairs(density, bins, fill=True, alpha=0.45, color="tab:blue",
              label=f"{label} ({int(counts.sum())})")
    x = np.linspace(bins[0], bins[-1], 300)
    ax.plot(x, truncated_chi2_pdf(x, dof, gate), color="black", lw=1.3,
            label=f"$\\chi^2_{{{dof}}}$ truncated at {gate:.3g}")
    ax.set_xlabel("NIS")
    ax.set_ylabel("density")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax


def draw_band_against_runs(ax, runs, lo, hi, dof: int = 6, approx=None):
    """The band of the ANEES against the number of runs: the edges ``lo``, ``hi`` (n,) at
    ``runs`` (n,) shaded (lines ``"band edges"``), the expected ``dof`` dashed and, with
    ``approx`` (n,) the half-width of the normal approximation, ``dof ± approx`` dotted
    (line ``"dof ± z·√(2·dof/R)"``); log x axis. Returns the list of lines it drew."""
    runs = np.asarray(runs, dtype=float)
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    ax.fill_between(runs, lo, hi, color="0.6", alpha=0.3, lw=0)
    lines = ax.plot(runs, hi, color="0.25", lw=1.3, label="band edges")
    lines += ax.plot(runs, lo, color="0.25", lw=1.3)
    lines += ax.plot(runs, np.full_like(runs, float(dof)), color="0.3", ls="--", lw=1.0,
                     label=f"expected {dof}")
    if approx is not None:
        approx = np.asarray(approx, dtype=float)
        lines += ax.plot(runs, dof + approx, color="tab:green", ls=":", lw=1.5,
                         label=f"{dof} ± z·√(2·{dof}/R)")
        lines += ax.plot(runs, dof - approx, color="tab:green", ls=":", lw=1.5)
    ax.set_xscale("log")
    ax.set_xlabel("number of runs R")
    ax.set_ylabel("ANEES")
    ax.grid(alpha=0.3, which="both")
    return lines
