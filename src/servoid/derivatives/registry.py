"""The derivative sources, one registration each.

A *source* gives the identifier the plant's velocity and acceleration.  Each entry names its
class (``None`` for ``exact``, the log's true derivatives), the constructor parameters a spec
may set, how a spec is labelled in tables, and whether ``[identifier.differentiator] kind``
accepts it (the off-line central difference is for comparisons only).  Everything that lists or
builds sources (the configuration, :class:`~servoid.derivatives.config.DifferentiatorConfig`,
:func:`~servoid.derivatives.compare.compare_differentiators`) reads :data:`SOURCES`; a new
differentiator is one module plus one :func:`register` call below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from .algebraic import AlgebraicDifferentiator
from .jacobi import JacobiDifferentiator
from .simple import CentralDifference, DirtyDerivative

__all__ = ["Source", "SOURCES", "register", "source", "config_kinds", "spec_kinds"]


@dataclass(frozen=True)
class Source:
    """One derivative source.

    Attributes
    ----------
    name : str
        The ``kind`` in specs and in ``[identifier.differentiator]``.
    cls : type or None
        The differentiator class (``cls(sample_time=..., **parameters)``); None for ``exact``.
    parameters : tuple of str
        The constructor parameters a spec may give (besides ``sample_time``).
    label : callable
        ``label(params) -> str``: a short row label for a spec's parameters.
    identifier : bool
        Whether ``[identifier.differentiator] kind`` accepts it (an on-line source).
    """

    name: str
    cls: type | None
    parameters: tuple
    label: Callable[[dict], str]
    identifier: bool = True


#: name -> :class:`Source`, in the order messages list them.
SOURCES: dict = {}


def register(entry: Source) -> Source:
    """Add a source to :data:`SOURCES` (its name must be new)."""
    if entry.name in SOURCES:
        raise ValueError(f"derivative source {entry.name!r} is already registered")
    SOURCES[entry.name] = entry
    return entry


def source(name: str) -> Source:
    """The registered source ``name`` (KeyError if unknown)."""
    return SOURCES[name]


def config_kinds() -> tuple:
    """The kinds ``[identifier.differentiator] kind`` accepts."""
    return tuple(n for n, s in SOURCES.items() if s.identifier)


def spec_kinds() -> tuple:
    """The kinds a comparison spec accepts (the sources with a class)."""
    return tuple(n for n, s in SOURCES.items() if s.cls is not None)


def _jacobi_label(params: dict) -> str:
    a, b = params.get("alpha", 2), params.get("beta", 2)
    ab = f"a=b={a:g}" if a == b else f"a={a:g} b={b:g}"
    d = params.get("delay", "minimal")
    dtxt = "" if d == "minimal" else (" zero-delay" if d == "zero" else f" delay={d:g}")
    return f"jacobi T={params['window']:g} {ab} N={params.get('N', 0)}{dtxt}"


def _central_label(params: dict) -> str:
    f = params.get("lowpass_hz")
    return "central (off-line)" if f is None else f"central (off-line) lowpass {f:g} Hz"


register(Source("algebraic", AlgebraicDifferentiator, ("window",),
                lambda p: f"algebraic (paper) T={p['window']:g}"))
#: ``kind = "auto"`` (the default): the proposed method runs on its centred, shadow-corrected source
#: (``servoid.assembly.resolve_method``); every other method on the algebraic differentiator.
register(Source("auto", AlgebraicDifferentiator, ("window",),
                lambda p: f"auto (algebraic T={p['window']:g}; proposed: centred, shadow-corrected)"))
register(Source("jacobi", JacobiDifferentiator, ("window", "alpha", "beta", "N", "delay", "interpolation_degree"),
                _jacobi_label))
register(Source("dirty", DirtyDerivative, ("tau",), lambda p: f"dirty tau={p['tau']:g}"))
register(Source("central", CentralDifference, ("lowpass_hz", "lowpass_order"), _central_label, identifier=False))
register(Source("exact", None, (), lambda p: "exact (true derivatives)"))
