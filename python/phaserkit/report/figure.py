"""The house figure: every report's and plot's figure is made and saved here.

matplotlib is imported inside the functions only, so importing this module (or phaserkit) never
pulls it in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Union

from .. import _atomic
from .._validate import positive

__all__ = ["new_figure", "save_png"]


def new_figure(
    nrows: int = 1,
    ncols: int = 1,
    size: tuple[float, float] = (6.4, 4.2),
    *,
    sharex: bool = False,
    pyplot: bool = False,
) -> tuple[Any, Any]:
    """A new figure and its grid of axes (always 2-D: ``axes[row][column]``).

    Parameters
    ----------
    nrows, ncols : int
        Grid of axes.
    size : (float, float)
        Figure size in inches.
    sharex : bool
        Axes share their x axis.
    pyplot : bool
        False (reports): a figure of its own with constrained layout, drawn by Agg, that no
        pyplot state holds (written by `save_png`, then dropped). True (the interactive plots of
        :mod:`phaserkit.plots`): a pyplot figure on the current backend with pyplot's defaults,
        shown by ``plt.show()`` and kept until closed.

    Returns
    -------
    (Figure, ndarray of Axes)
    """
    if pyplot:
        import matplotlib.pyplot as plt

        return plt.subplots(nrows, ncols, sharex=sharex, figsize=size, squeeze=False)
    # A bare Figure is not registered with pyplot and saves through its own Agg canvas: no
    # matplotlib.use() here, which would switch a user's interactive pyplot backend to Agg.
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, squeeze=False)
    return fig, axes


def save_png(fig: Any, path: Union[str, Path], dpi: int = 110) -> Path:
    """Write `fig` as PNG (whole: an interrupted write leaves the earlier file) and release it."""
    if not hasattr(fig, "savefig"):
        raise TypeError(f"fig: expected a matplotlib Figure, got {type(fig).__name__}")
    d = positive(dpi, "dpi")
    if not 10 <= d <= 2400:
        raise ValueError(f"dpi: must lie in [10, 2400], got {d!r}")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with _atomic.replacing(p, "wb") as fh:
        # the format from the name, as savefig(path) takes it (a file object has no name to read)
        fig.savefig(fh, dpi=dpi, format=p.suffix[1:].lower() or None)
    return p
