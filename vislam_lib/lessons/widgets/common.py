"""What every widget of the series shares: draw on release, show the figure, lay it out."""

from __future__ import annotations

__all__ = ["redraw", "explorer_box"]


def redraw(draw, default, *args):
    """Draw ``default(*args)`` into the widget's output and close it (so it is shown once),
    or, when a test hands in its own ``draw``, return ``draw(*args)`` instead."""
    if draw is not None:
        return draw(*args)
    import matplotlib.pyplot as plt
    from IPython.display import display

    fig = default(*args)
    display(fig)
    plt.close(fig)
    return None


def explorer_box(show, controls: dict, rows=None):
    """An ``ipywidgets.VBox``: the slider ``rows`` (default: all controls in one row), then the
    output that ``show(**values)`` redraws whenever a slider is released."""
    import ipywidgets as ipw

    out = ipw.interactive_output(show, controls)
    return ipw.VBox([*(rows or [ipw.HBox(list(controls.values()))]), out])
