"""Figures.  The only package that imports matplotlib (lazily): each figure is a ``matplotlib.figure.Figure`` of its
own, made without pyplot (:func:`~servoid.plotting.figures.subplots`), so no backend is chosen or switched."""

from .figures import plot_identification, save_figure
from .validation import plot_validation

__all__ = ["plot_identification", "plot_validation", "save_figure"]
