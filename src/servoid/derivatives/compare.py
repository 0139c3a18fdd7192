r"""Measurement: the errors of every differentiator on the same signals.

:func:`compare_differentiators` runs each differentiator of a list of specs on
the measured position of a simulated log and compares its velocity and
acceleration with the true ones,

* at the **same instant**: :math:`e_k = \hat v_k - v(t_k)`, the error a user
  sees when treating the estimate as current;
* at the **delayed instant**: :math:`e_k = \hat v_k - v(t_k - \delta)`, with
  :math:`\delta` the differentiator's stated delay (for the dirty derivative
  :math:`\tau` for the velocity and :math:`2\tau` for the acceleration), the
  true signal being interpolated by a cubic spline. This isolates noise and
  model error from the lag.

Both are given as RMS and maximum of :math:`|e_k|`, in percent of the RMS of
the true signal, over the samples where every differentiator is valid, after
a settling time and before an end margin (both common to all rows).

:data:`BENCHMARK_SPECS` are the specs of the study of ``docs/differentiators.md``
(:func:`servoid.experiments.differentiators.run_benchmark`).
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ServoidError
from ..tables import Table
from ..validators import is_real
from .base import Differentiator
from .registry import SOURCES, spec_kinds

__all__ = [
    "compare_differentiators",
    "make_differentiator",
    "spec_label",
    "BENCHMARK_SPECS",
    "KINDS",
]

#: Spec kinds and the constructor parameters each accepts (besides ``sample_time``): the registry's
#: sources that have a class (:data:`servoid.derivatives.registry.SOURCES`).
KINDS = {k: SOURCES[k].parameters for k in spec_kinds()}

#: The specs of the study in ``docs/differentiators.md``.
BENCHMARK_SPECS = (
    [{"kind": "algebraic", "window": w} for w in (0.2, 0.4, 0.7)]
    + [{"kind": "jacobi", "window": w, "alpha": 2, "beta": 2, "N": 0} for w in (0.05, 0.1, 0.2, 0.3)]
    + [{"kind": "jacobi", "window": w, "alpha": 2, "beta": 2, "N": 1} for w in (0.05, 0.1, 0.2, 0.3)]
    + [{"kind": "jacobi", "window": w, "alpha": 2, "beta": 2, "N": 2} for w in (0.2, 0.4)]
    + [{"kind": "jacobi", "window": w, "alpha": 4, "beta": 4, "N": 1} for w in (0.2, 0.3)]
    + [{"kind": "jacobi", "window": w, "alpha": 2, "beta": 2, "N": 1, "delay": "zero"} for w in (0.1, 0.2)]
    + [{"kind": "jacobi", "window": 0.25, "alpha": 1.5, "beta": 1.5, "N": 2, "delay": "zero"},
       {"kind": "jacobi", "window": 0.4, "alpha": 2, "beta": 4, "N": 2, "delay": "zero"},
       {"kind": "jacobi", "window": 0.4, "alpha": 1.5, "beta": 1.5, "N": 3, "delay": "zero"}]
    + [{"kind": "dirty", "tau": tau} for tau in (0.005, 0.01, 0.02, 0.05)]
    + [{"kind": "central", "lowpass_hz": f} for f in (None, 10.0, 30.0)]
)


def _spec_dict(spec):
    if not isinstance(spec, dict):
        raise ServoidError(f"spec = {spec!r}: must be a dict with 'kind' ({', '.join(KINDS)}) and its parameters, "
                           "e.g. {'kind': 'jacobi', 'window': 0.1}")
    kind = spec.get("kind")
    if kind not in KINDS:
        raise ServoidError(f"spec kind = {kind!r}: choose one of {', '.join(map(repr, KINDS))}")
    params = {k: v for k, v in spec.items() if k not in ("kind", "label")}
    bad = sorted(set(params) - set(KINDS[kind]))
    if bad:
        raise ServoidError(f"spec {spec!r}: unknown parameter {bad[0]!r} for kind {kind!r}; "
                           f"allowed: {', '.join(KINDS[kind])}")
    return kind, params


def make_differentiator(spec, sample_time) -> Differentiator:
    """Build the differentiator a spec describes, e.g. ``{"kind": "dirty", "tau": 0.01}``."""
    kind, params = _spec_dict(spec)
    return SOURCES[kind].cls(sample_time=sample_time, **params)


def spec_label(spec) -> str:
    """A short row label: ``spec["label"]`` if given, else the kind and its parameters."""
    kind, params = _spec_dict(spec)
    if "label" in spec:
        return str(spec["label"])
    return SOURCES[kind].label(params)


def _rel(e, scale):
    return 100.0 * math.sqrt(float(np.mean(e * e))) / scale, 100.0 * float(np.max(np.abs(e))) / scale


def compare_differentiators(log, specs, *, settle: float = 1.0, end_margin: float = 0.0,
                            key: str = "differentiators", title: str | None = None, unit: str | None = None):
    """Errors of every differentiator in ``specs`` on the same log.

    Parameters
    ----------
    log : servoid.io.log.Log or similar
        Needs ``position``, ``true_velocity``, ``true_acceleration`` and
        ``sample_time`` (``t`` is used when present, else ``k * sample_time``).
    specs : sequence of dict
        Each ``{"kind": ..., **params}`` with kind in :data:`KINDS`;
        optional ``"label"``.
    settle : float
        Seconds skipped at the start (after which every estimate must be valid).
    end_margin : float
        Seconds skipped at the end (edge effects of the off-line filters).
    key, title : str
        Of the returned :class:`~servoid.tables.Table`.
    unit : str, optional
        The position's unit (e.g. ``"rad"``): the note gives the true signals' RMS in it, per s and per s^2;
        without it, in "position units".

    Returns
    -------
    servoid.tables.Table
        One row per spec: label, delays of v and a (ms), then for v and a the
        RMS and max error at the same instant and at the delayed instant,
        in percent of the RMS of the true signal.
    """
    from scipy.interpolate import CubicSpline
    missing = [n for n in ("position", "true_velocity", "true_acceleration", "sample_time")
               if getattr(log, n, None) is None]
    if missing:
        raise ServoidError(f"log: has no {missing[0]}; compare_differentiators needs a simulated log "
                           "(servoid.simulate(cfg)) with the true velocity and acceleration")
    h = float(log.sample_time)
    x = np.asarray(log.position, dtype=float)
    v_true = np.asarray(log.true_velocity, dtype=float)
    a_true = np.asarray(log.true_acceleration, dtype=float)
    n = x.shape[0]
    t = np.asarray(log.t, dtype=float) if getattr(log, "t", None) is not None else np.arange(n) * h
    if not is_real(settle) or not settle >= 0:
        raise ServoidError(f"settle = {settle!r}: give the seconds to skip at the start (>= 0)")
    if not is_real(end_margin) or not end_margin >= 0:
        raise ServoidError(f"end_margin = {end_margin!r}: give the seconds to skip at the end (>= 0)")
    try:
        if isinstance(specs, (dict, str)):
            raise TypeError
        specs = list(specs)                     # a generator too
    except TypeError:
        raise ServoidError(f"specs = {specs!r}: give a list of differentiator specs, e.g. "
                           "[{'kind': 'dirty', 'tau': 0.01}]") from None
    if len(specs) == 0:
        raise ServoidError("specs: is empty; give at least one differentiator spec")

    runs = []
    for spec in specs:
        d = make_differentiator(spec, h)
        v, a = d.run(x)
        runs.append((spec_label(spec), d.delay, getattr(d, "acceleration_delay", d.delay), v, a))

    mask = (t >= t[0] + settle) & (t <= t[-1] - end_margin)
    max_delay = max(max(r[1], r[2]) for r in runs)
    mask &= t - max_delay >= t[0]
    for _, _, _, v, a in runs:
        mask &= np.isfinite(v) & np.isfinite(a)
    if not np.any(mask):
        raise ServoidError(f"settle = {settle!r}, end_margin = {end_margin!r}: no sample left where every "
                           "differentiator is valid; use a longer record or a shorter settling time")
    spline_v = CubicSpline(t, v_true)
    spline_a = CubicSpline(t, a_true)
    tm = t[mask]
    rms_v = math.sqrt(float(np.mean(v_true[mask] ** 2)))
    rms_a = math.sqrt(float(np.mean(a_true[mask] ** 2)))
    rows = []
    for label, dv, da, v, a in runs:
        ev_now = v[mask] - v_true[mask]
        ea_now = a[mask] - a_true[mask]
        ev_del = v[mask] - spline_v(tm - dv)
        ea_del = a[mask] - spline_a(tm - da)
        rows.append([label, 1e3 * dv, 1e3 * da,
                     *_rel(ev_now, rms_v), *_rel(ev_del, rms_v),
                     *_rel(ea_now, rms_a), *_rel(ea_del, rms_a)])
    columns = ["differentiator", "delay v [ms]", "delay a [ms]",
               "v rms %", "v max %", "v rms % (delayed)", "v max % (delayed)",
               "a rms %", "a max %", "a rms % (delayed)", "a max % (delayed)"]
    u = unit or "position units"
    note = (f"Errors in percent of the RMS of the true signal (v: {rms_v:.4g} {u}/s, a: {rms_a:.4g} {u}/s^2) over "
            f"{int(mask.sum())} samples (t in [{tm[0]:g}, {tm[-1]:g}] s, every estimate valid). "
            "'delayed': against the true signal at t - delay (cubic-spline interpolation).")
    return Table(key, title or "Differentiator errors against the true velocity and acceleration",
                 columns, rows, note)
