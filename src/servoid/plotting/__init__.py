"""Figures.  The only package that imports matplotlib (lazily, with the Agg backend)."""

from .figures import plot_identification, save_figure

__all__ = ["plot_identification", "save_figure"]
