"""The result of an identification: :class:`Identification` (estimates, history, std, warnings)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ._version import __version__
from .equality import value_eq
from .estimators.base import EstimatorHistory

__all__ = ["Identification"]


def _column(value, width: int, spec: str) -> str:
    """``value`` right-aligned in ``width`` characters, always after at least one space.

    A value too long for ``spec`` (e.g. a diverged estimate in ``.3f``) falls back to fewer
    significant digits, so it never runs into the neighbouring column.
    """
    text = format(value, spec)
    if spec.endswith("f") and value and math.isfinite(value) and float(text) == 0:
        text = format(value, ".2g")                 # a small nonzero value is not printed as 0.000
    for fallback in (".6g", ".4g", ".2g"):
        if len(text) < width:
            break
        text = format(value, fallback)
    return " " + text.rjust(width - 1)


@dataclass
class Identification:
    """Result of :func:`identify`.

    Attributes
    ----------
    method, label : str
    parameters : tuple of parameter names, in the regressor's order (``("a", "b", ...)``).  The JSON's (and
        :meth:`to_dict`'s) ``parameters`` is another thing: ``{name: final estimate}``, which is
        :attr:`parameter_values` here; ``theta`` holds the same values as an array.
    theta : final estimates
    theta0 : initial estimates
    truth : true values when the config has them, else None
    t : time axis of the record
    history : per-sample estimates and diagnostics (constant for the off-line batch LS)
    std : standard deviations of the estimates, when the method gives them
    warnings : what the user must know about this result (divergence, poor excitation)

    Two results are equal (``==``) when every field holds the same values, arrays element by element (NaN equal to
    NaN): a result equals its pickled copy and another run on the same record and configuration.
    """

    method: str
    label: str
    parameters: tuple
    theta: np.ndarray
    theta0: np.ndarray
    truth: np.ndarray | None
    t: np.ndarray
    history: EstimatorHistory
    settings: dict
    std: np.ndarray | None = None
    warnings: list = dataclasses.field(default_factory=list)
    physical: dict | None = None
    physical_std: dict | None = None

    #: value by value (arrays element by element): a result equals its pickled copy and another run of one seed
    __eq__ = value_eq

    def __repr__(self) -> str:
        # a notebook's echo: the estimates and what to read next, not the history's arrays and the settings' tables
        std = self.std if self.std is not None else [None] * len(self.parameters)
        est = ", ".join(f"{n}={float(v):.6g}" + ("" if s is None else f" (std {float(s):.3g})")
                        for n, v, s in zip(self.parameters, self.theta, std))
        n = len(self.warnings)
        return (f"<Identification {self.method}: {est}; {len(self.t)} samples, {n} warning{'' if n == 1 else 's'}; "
                ".table() shows it all>")

    @property
    def parameter_values(self) -> dict:
        """``{name: final estimate}``: what the JSON's (:meth:`to_dict`'s) ``parameters`` holds (:attr:`parameters`
        is the tuple of the names)."""
        return {n: float(v) for n, v in zip(self.parameters, self.theta)}

    @property
    def errors_percent(self) -> np.ndarray | None:
        """``100 (theta - truth) / truth`` per parameter (NaN where the true value is 0); None without the truth."""
        if self.truth is None:
            return None
        return 100.0 * (self.theta - self.truth) / np.where(self.truth == 0, np.nan, self.truth)

    def table(self) -> str:
        """Final estimates (and true values and errors when known) as text."""
        head = f"{'parameter':<12}{'estimate':>14}"
        if self.std is not None:
            head += f"{'std':>12}{'95 % +/- %':>12}"
        if self.truth is not None:
            head += f"{'true':>14}{'error %':>11}"
        lines = [f"method: {self.label}", head]
        err = self.errors_percent
        for i, name in enumerate(self.parameters):
            row = f"{name:<12}" + _column(self.theta[i], 14, ".6g")
            if self.std is not None:
                rel = 196.0 * self.std[i] / abs(self.theta[i]) if self.theta[i] else math.inf
                row += _column(self.std[i], 12, ".4g") + _column(rel, 12, ".3g")
            if self.truth is not None:
                row += _column(self.truth[i], 14, ".6g") + _column(err[i], 11, ".3f")
            lines.append(row)
        if "condition_number" in self.settings:
            lines.append(f"condition number {self.settings['condition_number']:.6g}, relative residual "
                         f"{self.settings['relative_error_percent']:.5g} %, {self.settings['rows']} rows")
        if self.truth is not None and np.any(self.truth == 0):
            zero = [f"{n}: estimate - true = {self.theta[i] - self.truth[i]:.4g}"
                    for i, n in enumerate(self.parameters) if self.truth[i] == 0]
            lines.append(f"error % is nan where the true value is 0 ({'; '.join(zero)})")
        if self.physical:
            known = self.physical_std or {}
            lines.append("physical parameters (no std: this method's result does not propagate the model "
                         "parameters' std to them; [physical] PhysicalMap.to_physical_std does):"
                         if self.std is not None and not known else "physical parameters:")
            for name, v in self.physical.items():
                sd = (f"  (std {known[name]:.4g})" if name in known else "  (std not given)") if known else ""
                lines.append(f"  {name:<10}{v:>14.6g}{sd}")
        lines += [f"warning: {w}" for w in self.warnings]
        if self.unassessed_note:
            # a table (or a log of one) read later must not pass for a checked result
            lines.append(self.unassessed_note)
        return "\n".join(lines)

    @property
    def unassessed_note(self) -> str:
        """What a result that was not assessed (``[identifier] uncertainty = "none"``) says of itself, the last line
        of its table and of its figure's notes; ``""`` for an assessed one."""
        if self.std is None and (self.settings.get("assessment") or {}).get("uncertainty") == "none":
            return ("not assessed: no std and no checks but the sensor's grid ([identifier] uncertainty = "
                    "\"none\"); leave it out (\"auto\") for the std and the warnings")
        return ""

    def to_dict(self) -> dict:
        """The result as plain Python values: what ``identify --json`` writes, without its ``model`` and ``config``.

        Returns
        -------
        dict
            ``method``, ``label``, ``parameters`` (``{name: estimate}``), ``theta0``, ``servoid_version``,
            ``settings``, ``std`` (when the method gives it), ``warnings``, ``physical`` and ``physical_std``
            (with ``[physical]``), ``true`` and ``error_percent`` (when the truth is known).  A value that is
            not finite stays a float ``inf`` or ``nan`` here: ``json.dumps`` would write the non-standard
            tokens ``Infinity``/``NaN``; :func:`servoid.atomic.json_text` (what ``--json`` uses) writes
            ``null``.
        """
        out = {
            "method": self.method,
            "label": self.label,
            "parameters": self.parameter_values,
            "theta0": {n: float(v) for n, v in zip(self.parameters, self.theta0)},
            "servoid_version": __version__,
            "settings": self.settings,
        }
        if self.std is not None:
            out["std"] = {n: float(v) for n, v in zip(self.parameters, self.std)}
        out["warnings"] = list(self.warnings)
        if self.physical:
            out["physical"] = dict(self.physical)
            if self.physical_std:
                out["physical_std"] = dict(self.physical_std)
        if self.truth is not None:
            out["true"] = {n: float(v) for n, v in zip(self.parameters, self.truth)}
            out["error_percent"] = {n: float(v) for n, v in zip(self.parameters, self.errors_percent)}
        return out

    def plot(self, path=None):
        """Estimate trajectories (true values dashed), as a :class:`matplotlib.figure.Figure` (drawn by a notebook),
        also saved at ``path`` when given, as PNG, PDF or SVG by its suffix (another is refused); delegates to
        :mod:`servoid.plotting`."""
        from .plotting import plot_identification  # matplotlib: imported when a figure is asked for

        return plot_identification(self, path)
