"""Figures of identification runs, written atomically as PNG, PDF or SVG."""

from __future__ import annotations

import io
import sys
from pathlib import Path

import numpy as np

from ..errors import ServoidError
from ..io.atomic import atomic_write_bytes

__all__ = ["plot_identification", "save_figure", "pyplot", "subplots", "converged_limits", "envelope",
           "ENVELOPE_BUCKETS", "add_warnings", "figure_format", "FIGURE_FORMATS"]

#: Fraction of the run, at its end, whose estimates set an estimate plot's y-limits.
CONVERGED_TAIL = 0.5


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def subplots(*args, figsize=None, **kwargs):
    """``(fig, axes)`` as ``pyplot.subplots`` gives them, on a :class:`matplotlib.figure.Figure` of its own: no
    pyplot, so no backend is chosen or switched (a notebook's stays as it was), no display is needed and nothing
    is left open; the figure draws itself in a notebook and saves to any format."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots(*args, **kwargs)


#: The formats a figure is written in, named by its file's suffix (a name without one: PNG).
FIGURE_FORMATS = ("png", "pdf", "svg")


def figure_format(path, *, option: str = "figure") -> str:
    """The format of a figure file, from its suffix: ``"png"``, ``"pdf"`` or ``"svg"`` (no suffix: ``"png"``).

    Parameters
    ----------
    path : str or Path
        The file the figure is to be written to.
    option : str
        How an error names it (``"--plot"``).

    Raises
    ------
    ServoidError
        For another suffix, naming the file and the formats written (``result.pdf`` was written as PNG bytes under
        that name, which a PDF viewer does not open).
    """
    suffix = Path(path).suffix
    fmt = suffix[1:].lower() or "png"
    if fmt not in FIGURE_FORMATS:
        names = ", ".join(f".{f}" for f in FIGURE_FORMATS)
        raise ServoidError(f"{option} {str(path)!r}: a figure is written as PNG, PDF or SVG, by the file's suffix; "
                           f"give a file name ending in one of {names} (not {suffix})")
    return fmt


def save_figure(fig, path, *, dpi: int = 110, format: str | None = None) -> None:
    """Save ``fig`` at ``path`` atomically (and close it where pyplot holds it), as PNG, PDF or SVG by the file's
    suffix (:func:`figure_format`), or as ``format`` when given (a temporary file of a set written together)."""
    fmt = format or figure_format(path)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi, bbox_inches="tight")
    plt = sys.modules.get("matplotlib.pyplot")
    if plt is not None:
        plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


#: Buckets of a long signal's plotted envelope (:func:`envelope`): about two per pixel of a 10-inch figure.
ENVELOPE_BUCKETS = 2000


def envelope(t, y, buckets: int = ENVELOPE_BUCKETS) -> tuple:
    """``(t, y)`` thinned to the minimum and the maximum of each of ``buckets`` runs of samples, in time order.

    The line drawn through them covers what the full signal's does at a figure's resolution; a 10^6-sample
    validation plot took 12 s to draw (25 s beside a second job).  A signal of at most ``2 buckets`` samples is
    returned as it is; the first and the last samples are always kept, and a NaN of a run is its minimum (a gap).

    Parameters
    ----------
    t, y : array_like
        The times and the values, of one length.
    buckets : int
        The runs of samples.

    Returns
    -------
    t, y : numpy.ndarray
        The kept samples.
    """
    t, y = np.asarray(t), np.asarray(y)
    n = y.size
    if n <= 2 * buckets:
        return t, y
    size = -(-n // buckets)
    m = (n // size) * size
    runs = y[:m].reshape(-1, size)
    start = np.arange(0, m, size)
    keep = np.concatenate(([0], start + np.argmin(runs, axis=1), start + np.argmax(runs, axis=1), np.arange(m, n),
                           [n - 1]))
    keep = np.unique(keep)
    return t[keep], y[keep]


def converged_limits(values, truth=None, *, tail: float = CONVERGED_TAIL, pad: float = 0.5):
    """y-limits ``(lo, hi)`` from the converged part of an estimate trajectory.

    The range of the last ``tail`` of ``values`` (and ``truth``, when given), widened by ``pad``
    times that range on each side (at least 5 % of the values' magnitude), so start-up spikes
    do not flatten the converged part.
    """
    v = np.asarray(values, dtype=float)
    v = v[int(v.size * (1.0 - tail)):]
    v = v[np.isfinite(v)]
    if truth is not None and np.isfinite(truth):
        v = np.append(v, float(truth))
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, 0.05 * max(abs(lo), abs(hi)), 1e-12)
    return lo - pad * span, hi + pad * span


#: Characters of each warning printed under an estimate plot (the rest is cut with "...").
WARNING_CHARS = 150


def add_warnings(fig, warnings, note: str = "") -> None:
    """List ``warnings`` under the panels of ``fig`` (after its ``tight_layout``), each cut at :data:`WARNING_CHARS`
    characters, then ``note`` (a result that was not assessed says so), so that the figure alone does not look like
    a clean result; nothing when there are neither."""
    warned = list(warnings or [])
    lines = []
    if warned:
        lines = [f"{len(warned)} warning{'s' if len(warned) > 1 else ''} (the table and --json give them in full):"]
        lines += ["- " + (w if len(w) <= WARNING_CHARS else w[:WARNING_CHARS - 3] + "...") for w in warned]
    lines += [note] if note else []
    if lines:
        fig.text(0.01, 0.0, "\n".join(lines), ha="left", va="top", fontsize=7, color="C3")


def _interval_note(theta, std, lim) -> str:
    """What a panel says about its final 95 % interval when the error bar cannot say it: ``""`` when it can."""
    if std is None:
        return ""
    if not np.isfinite(std):
        return f"std {std:g}: no 95 % interval (see the warnings)"
    if not np.isfinite(theta):
        return f"final estimate {theta:g}"
    half = 1.96 * float(std)
    if lim is not None and (theta - half < lim[0] or theta + half > lim[1]):
        return f"95 % interval +/- {half:.3g} reaches beyond the axes"
    return ""


def plot_identification(result, path=None):
    """One panel per parameter: estimate over time, true value dashed.

    y-limits come from the last half of the run (:func:`converged_limits`); when start-up
    transients fall outside them the title says so.  The final 95 % interval is an error bar; a panel
    whose std is not finite (a twin that diverged, a method that gives none for it) says so instead,
    and one whose interval reaches beyond its y-limits gives the half-width.  The result's warnings
    are listed under the panels, so the figure alone does not look like a clean result.  A long record's
    trajectories are drawn through their envelopes (:func:`envelope`), the limits read off every sample.
    """
    p = len(result.parameters)
    cols = 2 if p > 1 else 1
    rows = int(np.ceil(p / cols))
    # one parameter: a panel of its own size, not a 5.2 x 2.4-inch figure whose two-line title and legend left the
    # trajectory a third of it
    size = (5.2 * cols, 2.4 * rows) if p > 1 else (7.0, 3.6)
    fig, axes = subplots(rows, cols, figsize=size, squeeze=False, sharex=True)
    clipped = False
    for i, name in enumerate(result.parameters):
        ax = axes.flat[i]
        est = result.history.theta[:, i]
        # a long record's trajectory as its envelope (as the validation plot's lines): 10^6 samples took 8 s
        ax.plot(*envelope(result.t, est), lw=1.2, label=result.label)
        std = getattr(result, "std", None)
        if std is not None and np.isfinite(std[i]):
            # the final estimate's 95 % interval, +/- 1.96 std, as an error bar at the end of the record
            ax.errorbar([result.t[-1]], [result.theta[i]], yerr=[1.96 * std[i]], fmt="o", ms=3, capsize=3,
                        color="C3", label="final, 95 % interval")
        truth = result.truth[i] if result.truth is not None else None
        if truth is not None:
            ax.axhline(truth, color="k", ls="--", lw=0.9, label="true")
        lim = converged_limits(est, truth)
        if lim is not None:
            ax.set_ylim(*lim)
            finite = est[np.isfinite(est)]
            clipped |= bool(finite.size and (finite.min() < lim[0] or finite.max() > lim[1]))
        note = _interval_note(result.theta[i], std[i], lim) if std is not None else ""
        if note:
            ax.text(0.99, 0.03, note, transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="C3")
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
    for ax in axes.flat[p:]:
        ax.set_visible(False)
    for c in range(cols):
        # the lowest panel shown in each column carries the time axis: with an odd count the right column ends a
        # row higher, above the hidden panel to which the shared axis gave the tick labels
        ax = axes[(p - 1 - c) // cols, c]
        ax.tick_params(axis="x", labelbottom=True)
        ax.set_xlabel("t [s]")
    axes.flat[0].legend(loc="best", fontsize=8)
    note = (f"\ny-limits from the last {100 * CONVERGED_TAIL:g} % of the run: start-up transients clipped"
            if clipped else "")
    fig.suptitle(f"{result.label}: parameter estimates{note}")
    fig.tight_layout()
    # a result with no std and no checks ([identifier] uncertainty = "none") drew as a clean one: no bar, no warning
    add_warnings(fig, getattr(result, "warnings", None), getattr(result, "unassessed_note", ""))
    if path is not None:
        save_figure(fig, path)
    return fig
