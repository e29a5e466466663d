"""Lesson 03: landmark maps and their uncertainty.

``MAP_CMAP``, ``ellipse_axes`` (the x-y ellipses of 3-D covariances), ``window_mask``,
``LandmarkEllipses``, ``draw_landmark_ellipses``, ``plot_landmark_map`` (a window of the map,
coloured by error) and ``plot_error_vs_depth`` (errors against the one-pair stereo depth
std, ``core.camera.stereo_depth_std``).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ...core.camera import stereo_depth_std
from .common import figure_axes
from .trajectories import draw_trajectory_2d

__all__ = [
    "MAP_CMAP",
    "ellipse_axes",
    "window_mask",
    "LandmarkEllipses",
    "draw_landmark_ellipses",
    "plot_landmark_map",
    "plot_error_vs_depth",
]

MAP_CMAP = "viridis"  # landmark error colours: dark = small error, yellow = large


def ellipse_axes(covs, nsigma: float = 2.0):
    """The ``nsigma`` ellipses of the x-y marginals of covariances (n, 3, 3) (or (n, 2, 2)):
    full ``width`` along the major axis, ``height`` along the minor one (both (n,), in the
    units of the covariance's square root) and the ``angle`` (n,) of the major axis from x,
    in degrees, as :class:`matplotlib.patches.Ellipse` takes them.

    >>> w, h, a = ellipse_axes(np.diag([4.0, 1.0, 9.0])[None], nsigma=1.0)
    >>> float(w[0]), float(h[0]), float(a[0]) % 180
    (4.0, 2.0, 0.0)
    """
    C = np.asarray(covs, dtype=float)
    if C.ndim != 3 or C.shape[1:] not in ((2, 2), (3, 3)):
        raise ValueError(f"ellipse_axes: expected covariances of shape (n, 3, 3) or (n, 2, 2), "
                         f"got {C.shape}")
    vals, vecs = np.linalg.eigh(C[:, :2, :2])  # ascending eigenvalues
    vals = np.clip(vals, 0.0, None)
    width = 2 * nsigma * np.sqrt(vals[:, 1])
    height = 2 * nsigma * np.sqrt(vals[:, 0])
    angle = np.degrees(np.arctan2(vecs[:, 1, 1], vecs[:, 0, 1]))
    return width, height, angle


def window_mask(points, center=None, half_width: float | None = None) -> np.ndarray:
    """(n,) bool: the points (n, ≥2) with a finite x-y inside the square of side
    ``2·half_width`` around ``center`` (2,) (everything finite if either is None)."""
    p = np.asarray(points, dtype=float)
    ok = np.isfinite(p[:, :2]).all(axis=1)
    if center is not None and half_width is not None:
        c = np.asarray(center, dtype=float)[:2]
        ok &= (np.abs(p[:, :2] - c) <= half_width).all(axis=1)
    return ok


class LandmarkEllipses(NamedTuple):
    """What :func:`draw_landmark_ellipses` drew: the ``collection`` (gid
    ``"landmark ellipses"``, one patch per landmark, in input order), the ``ellipses``
    (matplotlib Ellipse patches with their width, height and angle) and the ``means``
    scatter (gid ``"landmark means"``)."""

    collection: object
    ellipses: list
    means: object


def draw_landmark_ellipses(ax, means, covs, errors=None, nsigma: float = 2.0,
                           vmax: float | None = None, highlight=None,
                           linewidth: float = 0.8) -> LandmarkEllipses:
    """Landmarks seen from above: the ``nsigma`` ellipse of each x-y marginal covariance and a
    dot at each mean. means: (n, 3) world (m); covs: (n, 3, 3); errors: (n,) distances to the
    true landmarks (m) that colour the ellipses and dots (``MAP_CMAP`` from 0 to ``vmax``,
    default the largest error), or None for plain green; highlight: (n,) bool, drawn with
    three times the line width (e.g. the landmarks observed at this step)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Ellipse

    means = np.asarray(means, dtype=float).reshape(-1, 3)
    covs = np.asarray(covs, dtype=float).reshape(-1, 3, 3)
    if len(means) != len(covs):
        raise ValueError(f"draw_landmark_ellipses: {len(means)} means but {len(covs)} "
                         "covariances")
    width, height, angle = ellipse_axes(covs, nsigma) if len(covs) else (np.zeros(0),) * 3
    ellipses = [Ellipse(tuple(c), w, h, angle=a)
                for c, w, h, a in zip(means[:, :2], width, height, angle, strict=True)]
    lw = np.full(len(means), linewidth)
    if highlight is not None:
        lw[np.asarray(highlight, dtype=bool)] = 3 * linewidth
    if errors is not None:
        errors = np.asarray(errors, dtype=float).reshape(-1)
        if errors.shape != (len(means),):
            raise ValueError(f"draw_landmark_ellipses: expected {len(means)} errors, got "
                             f"{errors.shape}")
        top = vmax if vmax is not None else (float(np.nanmax(errors)) if len(errors) else 1.0)
        coll = PatchCollection(ellipses, facecolor="none", linewidths=lw, cmap=MAP_CMAP)
        coll.set_array(errors)
        coll.set_clim(0.0, top)
        dots = ax.scatter(means[:, 0], means[:, 1], c=errors, s=3, cmap=MAP_CMAP, vmin=0.0,
                          vmax=top, zorder=3)
    else:
        coll = PatchCollection(ellipses, facecolor="none", edgecolor="tab:green",
                               linewidths=lw)
        dots = ax.scatter(means[:, 0], means[:, 1], color="tab:green", s=3, zorder=3)
    coll.set_gid("landmark ellipses")
    dots.set_gid("landmark means")
    ax.add_collection(coll)
    return LandmarkEllipses(coll, ellipses, dots)


def plot_landmark_map(means, covs, errors=None, trajectories: dict | None = None,
                      center=None, half_width: float | None = None, nsigma: float = 2.0,
                      vmax: float | None = None, highlight=None, ax=None,
                      title: str | None = None, figsize=(7, 6)):
    """A map from above: the landmarks inside the window (``center`` (2,), ``half_width``
    m; all finite ones without a window) as ``nsigma`` covariance ellipses coloured by their
    error (with a colour bar), over trajectories {label: (T, 4, 4)} drawn in the series'
    styles. Returns ``(fig, ax)``; the drawn ellipses are the collection with gid
    ``"landmark ellipses"``, in the order of the selected landmarks."""

    fig, ax = figure_axes(ax, figsize)
    means = np.asarray(means, dtype=float).reshape(-1, 3)
    sel = window_mask(means, center, half_width)
    for label, poses in (trajectories or {}).items():
        draw_trajectory_2d(ax, poses, label, arrows=0)
    drawn = draw_landmark_ellipses(
        ax, means[sel], np.asarray(covs, dtype=float).reshape(-1, 3, 3)[sel],
        None if errors is None else np.asarray(errors, dtype=float)[sel], nsigma, vmax,
        None if highlight is None else np.asarray(highlight, dtype=bool)[sel])
    if errors is not None:
        fig.colorbar(drawn.collection, ax=ax, shrink=0.8,
                     label="landmark error |m̂ − m| (m)")
    if center is not None and half_width is not None:
        ax.set_xlim(center[0] - half_width, center[0] + half_width)
        ax.set_ylim(center[1] - half_width, center[1] + half_width)
        ax.set_aspect("equal", adjustable="box")
    else:
        ax.autoscale_view()
        ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(alpha=0.3)
    if trajectories:
        ax.legend(loc="upper left", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax

def plot_error_vs_depth(depth, errors, f: float, b: float, sigma_px: float = 1.0,
                        bins: int = 12, ax=None, xlabel: str = "closest depth seen (m)",
                        title: str | None = None, figsize=(7, 4.2)):
    """Landmark errors (n,) (m) against a depth (n,) (m): a scatter, the RMS error per
    depth bin (line ``"RMS error per bin"``) and the one-pair stereo depth std
    ``core.camera.stereo_depth_std`` (dashed line ``"σ_z of one stereo pair"``), on a log y
    axis. Returns ``(fig, ax)``."""

    depth = np.asarray(depth, dtype=float).reshape(-1)
    errors = np.asarray(errors, dtype=float).reshape(-1)
    if depth.shape != errors.shape:
        raise ValueError(f"plot_error_vs_depth: expected depth and errors of one shape (n,), "
                         f"got {depth.shape} and {errors.shape}")
    fig, ax = figure_axes(ax, figsize)
    ok = np.isfinite(depth) & np.isfinite(errors) & (errors > 0)
    depth, errors = depth[ok], errors[ok]
    ax.scatter(depth, errors, s=2, alpha=0.25, color="tab:blue", label="one landmark")
    edges = np.linspace(depth.min(), depth.max(), bins + 1) if len(depth) else np.zeros(2)
    idx = np.clip(np.searchsorted(edges, depth, side="right") - 1, 0, bins - 1)
    count = np.bincount(idx, minlength=bins)
    rms = np.sqrt(np.bincount(idx, weights=errors**2, minlength=bins) / np.maximum(count, 1))
    mid = 0.5 * (edges[1:] + edges[:-1])
    has = count > 0
    ax.plot(mid[has], rms[has], "o-", color="black", lw=1.5, ms=4, label="RMS error per bin")
    zz = np.linspace(max(edges[0], 1e-3), edges[-1], 200)
    ax.plot(zz, stereo_depth_std(zz, f, b, sigma_px), "--", color="tab:red", lw=1.5,
            label="σ_z of one stereo pair")
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("error |m̂ − m| (m)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(loc="lower right", fontsize=8)
    if title:
        ax.set_title(title, fontsize=10)
    return fig, ax
