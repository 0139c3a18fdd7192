"""The identification methods, one registration each.

An entry names the method's gains dataclass (``[identifier.<name>]``), its on-line estimator
class (None for the off-line batch LS), its label and one-line description, what it needs
(velocity and acceleration estimates or not), which derived defaults it takes, whether its
sandwich std is the spread of the plant's own regression, and its fused numba kernel when it
has one.  The configuration's validation, the pipeline (:mod:`servoid.identification`), the
CLI's ``--method`` choices and help, the zoo, sweep, tune, bench and the report read
:data:`METHODS`; a new method is one module of maths plus one :func:`register` call below
(``docs/architecture.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ..errors import ConfigError
from .batch import BatchLSConfig
from .corrected import CorrectedConfig, CorrectedProposedIdentifier
from .corrected_kernels import corrected_step
from .filtered import FilteredConfig, FilteredProposedIdentifier
from .filtered_kernels import filtered_step
from .gradient import Gradient, GradientConfig, NormalizedGradient, NormalizedGradientConfig
from .kalman import KalmanConfig, KalmanFilter, kalman_step
from .kernels import gradient_step, information_step, proposed_step
from .proposed import ProposedConfig, ProposedIdentifier, RMCConfig, RMCReconstruction
from .rls import RLS, RLSConfig
from .variants import MatchedWeightConfig, MatchedWeightIdentifier

__all__ = ["Method", "METHODS", "register", "method", "method_names", "online_methods", "change_methods", "display_label",
           "descriptions"]


@dataclass(frozen=True)
class Method:
    """One identification method.

    Attributes
    ----------
    name : str
        ``[identifier] method`` and ``--method``; also the gains' section ``[identifier.<name>]``.
    description : str
        One line for ``--help`` and messages.
    config : type
        The gains' frozen dataclass.
    estimator : type or None
        The :class:`~servoid.estimators.base.OnlineEstimator` subclass; None for an off-line method.
    label : str
        The name results and tables show.
    needs_derivatives : bool
        Whether it reads the derivative source's velocity and acceleration.
    relative_p0 : bool
        Whether an unset ``P0`` defaults to ``relative_covariance(theta0)``
        (:mod:`servoid.estimators.defaults`).
    output_error_weights : bool
        Whether unset output-error weights ``mu1, mu2, mu3`` default to the scale-free rule.
    regression : bool
        Whether it fits the plant's own regression (its sandwich std is the spread of that fit;
        :mod:`servoid.assessment`).
    kernel : callable or None
        Its fused numba kernel, for reference and benchmarks.
    tag : str
        What the method is to the paper, when it is not the paper's own: ``"reconstruction"`` (RMC, whose
        ref. [25] is not available), ``"interpretation"`` (RLS, the paper's settings as this project reads
        them); :func:`display_label` adds it to every label a table or a figure shows.
    change_detection : bool
        Whether ``[identifier.change]`` can run on it: its estimator keeps an information matrix to forget
        along (``est.info``; ``tests/test_change.py`` checks the two agree for every on-line method).
    """

    name: str
    description: str
    config: type
    estimator: type | None
    label: str
    needs_derivatives: bool = True
    relative_p0: bool = False
    output_error_weights: bool = False
    regression: bool = False
    kernel: Callable | None = None
    change_detection: bool = False
    tag: str = ""

    @property
    def online(self) -> bool:
        """Whether it runs one sample at a time (has an estimator class)."""
        return self.estimator is not None


#: name -> :class:`Method`, in the order the help and messages list them.
METHODS: dict = {}


def register(entry: Method) -> Method:
    """Add a method to :data:`METHODS` (its name must be new)."""
    if entry.name in METHODS:
        raise ValueError(f"method {entry.name!r} is already registered")
    METHODS[entry.name] = entry
    return entry


def method(name: str) -> Method:
    """The registered method ``name``, else a ConfigError listing the known ones."""
    try:
        return METHODS[name]
    except (KeyError, TypeError):
        raise ConfigError("identifier.method", name, f"use one of {list(METHODS)}") from None


def method_names() -> tuple:
    """Every registered method's name."""
    return tuple(METHODS)


def online_methods() -> tuple:
    """The names of the on-line methods."""
    return tuple(n for n, m in METHODS.items() if m.online)


def display_label(name: str, label: str | None = None) -> str:
    """The label tables and figures show for method ``name``: ``label`` (default: the registered one; a study
    passes its own, e.g. the method's name or "RLS, state-variable filter") with the method's
    :attr:`Method.tag` added where it is not in it already: "RLS" -> "RLS (interpretation)", "rmc" ->
    "rmc (reconstruction)", "RLS (state-variable filter, interpretation)" unchanged.  The one place the
    reconstruction and interpretation labels come from; a name that is no method (an oracle) is unchanged."""
    entry = METHODS.get(name)
    text = label if label is not None else (entry.label if entry is not None else name)
    tag = entry.tag if entry is not None else ""
    if not tag or tag in text:
        return text
    return f"{text[:-1]}, {tag})" if text.endswith(")") else f"{text} ({tag})"


def change_methods() -> tuple:
    """The names of the methods the change detector (``[identifier.change]``) runs on."""
    return tuple(n for n, m in METHODS.items() if m.change_detection)


def descriptions() -> dict:
    """name -> one-line description."""
    return {n: m.description for n, m in METHODS.items()}


register(Method("proposed", "the paper's on-line closed-loop identifier (estimation system, forgetting LS)",
                ProposedConfig, ProposedIdentifier, ProposedIdentifier.label, relative_p0=True,
                output_error_weights=True, kernel=proposed_step, change_detection=True))
register(Method("rls", "on-line RLS with forgetting (state-variable filter: an interpretation of the paper)",
                RLSConfig, RLS, RLS.label, relative_p0=True, regression=True, kernel=information_step, change_detection=True,
                tag="interpretation"))
register(Method("batch-ls", "off-line batch least squares over the whole record (or IDIM-LS with form = force)",
                BatchLSConfig, None, "LS (off-line batch)", regression=True))
register(Method("rmc", "RMC, a reconstruction of the paper's ref. [25] (plant regressor, no forgetting)",
                RMCConfig, RMCReconstruction, RMCReconstruction.label, kernel=proposed_step, change_detection=True,
                tag="reconstruction"))
register(Method("gradient", "on-line gradient estimator on the plant regression",
                GradientConfig, Gradient, Gradient.label, regression=True, kernel=gradient_step))
register(Method("normalized-gradient", "on-line normalised-gradient estimator on the plant regression",
                NormalizedGradientConfig, NormalizedGradient, NormalizedGradient.label, regression=True,
                kernel=gradient_step))
register(Method("matched", "variant of proposed: output-error weights matched to the estimated loop",
                MatchedWeightConfig, MatchedWeightIdentifier, MatchedWeightIdentifier.label, relative_p0=True,
                kernel=proposed_step, change_detection=True))
register(Method("proposed-filtered",
                "variant of proposed without velocity or acceleration estimates (derivative-free)",
                FilteredConfig, FilteredProposedIdentifier, FilteredProposedIdentifier.label,
                needs_derivatives=False, relative_p0=True, kernel=filtered_step, change_detection=True))
register(Method("proposed-corrected",
                "variant of proposed: centred Jacobi derivatives corrected by a shadow estimation system",
                CorrectedConfig, CorrectedProposedIdentifier, CorrectedProposedIdentifier.label,
                needs_derivatives=False, relative_p0=True, output_error_weights=True, kernel=corrected_step, change_detection=True))
register(Method("kalman", "on-line Kalman filter on the parameters (random walk) on the plant regression",
                KalmanConfig, KalmanFilter, KalmanFilter.label, relative_p0=True, regression=True, kernel=kalman_step))
