"""What the figures share."""

from __future__ import annotations

__all__ = ["figure_axes"]


def figure_axes(ax=None, figsize=(6.0, 4.0)):
    """``(fig, ax)``: a new figure with one axes of ``figsize``, or the figure of ``ax``."""
    if ax is not None:
        return ax.figure, ax
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize)
