"""What the figure modules share (:mod:`loadcap.sweeps.plots`, :mod:`loadcap.static_plots`):
matplotlib's ``Figure`` class, imported when a figure is drawn, and writing a figure in
several formats."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def figure_class():
    """matplotlib's ``Figure`` (the object interface: no global state); ImportError saying
    how to install it when matplotlib is missing."""
    try:
        from matplotlib.figure import Figure
    except ImportError as exc:
        raise ImportError(
            f"plotting needs matplotlib ({exc}); install it with: pip install loadcap[plot]"
        ) from None
    return Figure


def save_figure(fig, out_dir: Path, stem: str, formats: Sequence[str]) -> list[Path]:
    """``fig`` written as ``out_dir / stem.fmt`` for each format (120 dpi, tight box)."""
    paths = []
    for fmt in formats:
        path = out_dir / f"{stem}.{fmt}"
        fig.savefig(path, dpi=120, bbox_inches="tight")
        paths.append(path)
    return paths
