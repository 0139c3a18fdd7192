"""Figures.  The only package that imports matplotlib (lazily, with the Agg backend)."""

from .figures import plot_identification, save_figure
from .validation import plot_validation

__all__ = ["plot_identification", "plot_validation", "save_figure"]
