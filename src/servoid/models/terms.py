"""Regressor terms: a small, safe grammar for ``x'' = theta . phi(x, x', u)``.

A plant that is linear in its parameters is written as one term per parameter.
Each term is parsed (never evaluated with ``eval``) into a numeric code so that the
regressor can be evaluated by plain functions of arrays and scalars.

Grammar (whitespace is ignored)::

    term     := [sign] [coef "*"] factor | [sign] number
    factor   := signal ["^" integer] | func "(" [scale "*"] signal ")"
    signal   := "position" | "velocity" | "input"
    func     := "sin" | "cos" | "tanh" | "sign" | "abs" | "atan"
    sign     := "+" | "-"

Examples: ``-velocity``, ``input``, ``-sin(position)``, ``-tanh(20*velocity)``,
``-sign(velocity)``, ``-position^3``, ``0.5*input``, ``1``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from ..errors import TermError
from .kernels import evaluate_regressor

__all__ = [
    "SIGNALS",
    "FUNCTIONS",
    "Term",
    "parse_term",
    "Regressor",
    "evaluate_regressor",
]

#: Signals a term may use, in code order.
SIGNALS = ("position", "velocity", "input")
#: Functions a term may apply to a (scaled) signal, in code order (code 0 = none).
FUNCTIONS = ("sin", "cos", "tanh", "sign", "abs", "atan")

#: Code of the constant term in :attr:`Term.signal`.
CONSTANT = -1

_NUMBER = r"(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_SIGNAL = "|".join(SIGNALS)
_FUNC = "|".join(FUNCTIONS)
_TERM_RE = re.compile(
    rf"^(?P<sign>[+-])?"
    rf"(?:(?P<const>{_NUMBER})$"
    rf"|(?:(?P<coef>{_NUMBER})\*)?"
    rf"(?:(?P<sig>{_SIGNAL})(?:\^(?P<pow>\d+))?"
    rf"|(?P<func>{_FUNC})\((?:(?P<scale>{_NUMBER})\*)?(?P<arg>{_SIGNAL})\))$)"
)


@dataclass(frozen=True)
class Term:
    """One parsed regressor term ``coef * func(scale * signal)`` or ``coef * signal^power``.

    Attributes
    ----------
    text : str
        The term as written.
    signal : int
        Index into :data:`SIGNALS`, or ``-1`` for the constant term.
    power : int
        Integer power of the signal (1 when a function is applied).
    func : int
        0 for none, else ``1 + index`` into :data:`FUNCTIONS`.
    scale : float
        Factor applied to the signal inside the function.
    coef : float
        Signed numeric coefficient of the whole term.
    """

    text: str
    signal: int
    power: int
    func: int
    scale: float
    coef: float

    @property
    def signal_name(self) -> str:
        return "constant" if self.signal == CONSTANT else SIGNALS[self.signal]

    @property
    def is_linear(self) -> bool:
        """True when the term is ``coef * signal`` (or constant): a linear operator commutes with it."""
        return self.func == 0 and self.power == 1 or self.signal == CONSTANT

    def __call__(self, position: float, velocity: float, input: float) -> float:
        out = np.empty(1)
        evaluate_regressor(
            np.array([[self.signal, self.power, self.func]], dtype=np.int64),
            np.array([[self.scale, self.coef]]),
            position, velocity, input, out,
        )
        return float(out[0])


def parse_term(text: str) -> Term:
    """Parse one term of the grammar in the module docstring.

    Raises
    ------
    TermError
        With the offending text and the allowed forms.
    """
    if not isinstance(text, str):
        raise TermError(f"regressor term {text!r} is not a string; write terms such as '-velocity' or '-sin(position)'")
    src = re.sub(r"\s+", "", text)
    m = _TERM_RE.match(src)
    if not m:
        raise TermError(
            f"regressor term {text!r} is not understood. Allowed: [sign][coef*]signal[^n] with signal in "
            f"{', '.join(SIGNALS)}; [sign][coef*]func([scale*]signal) with func in {', '.join(FUNCTIONS)}; "
            f"or a number such as 1. Examples: '-velocity', '-tanh(20*velocity)', '-position^3', '1'."
        )
    sgn = -1.0 if m["sign"] == "-" else 1.0
    if m["const"] is not None:
        value = sgn * float(m["const"])
        if value == 0.0:
            raise TermError(f"regressor term {text!r} is identically zero; its parameter could never be identified")
        return Term(text, CONSTANT, 1, 0, 1.0, value)
    coef = sgn * (float(m["coef"]) if m["coef"] else 1.0)
    if coef == 0.0:
        raise TermError(f"regressor term {text!r} has a zero coefficient; its parameter could never be identified")
    if m["sig"] is not None:
        power = int(m["pow"]) if m["pow"] else 1
        if power < 1 or power > 9:
            raise TermError(f"regressor term {text!r}: power {power} is outside 1..9")
        return Term(text, SIGNALS.index(m["sig"]), power, 0, 1.0, coef)
    scale = float(m["scale"]) if m["scale"] else 1.0
    if scale == 0.0:
        raise TermError(f"regressor term {text!r}: scale 0 makes the term constant; use '1' instead")
    return Term(text, SIGNALS.index(m["arg"]), 1, 1 + FUNCTIONS.index(m["func"]), scale, coef)


@dataclass(frozen=True)
class Regressor:
    """The regressor ``phi(x, x', u)``: parsed terms and their numeric code tables.

    ``codes[i] = (signal, power, func)`` and ``params[i] = (scale, coef)`` are what the
    evaluation kernels read.
    """

    terms: tuple[Term, ...]

    @classmethod
    def parse(cls, texts) -> "Regressor":
        return cls(tuple(parse_term(t) for t in texts))

    @property
    def size(self) -> int:
        return len(self.terms)

    @property
    def codes(self) -> np.ndarray:
        return np.array([[t.signal, t.power, t.func] for t in self.terms], dtype=np.int64).reshape(-1, 3)

    @property
    def params(self) -> np.ndarray:
        return np.array([[t.scale, t.coef] for t in self.terms], dtype=float).reshape(-1, 2)

    @property
    def texts(self) -> tuple[str, ...]:
        return tuple(t.text for t in self.terms)

    def uses(self, signal: str) -> bool:
        """True when any term reads ``signal``."""
        k = SIGNALS.index(signal)
        return any(t.signal == k for t in self.terms)

    def __call__(self, position, velocity, input) -> np.ndarray:
        """Evaluate ``phi`` at scalars, or column-wise at equal-length arrays -> shape (N, p)."""
        x, v, u = (np.asarray(a, dtype=float) for a in (position, velocity, input))
        if x.ndim == 0:
            out = np.empty(self.size)
            evaluate_regressor(self.codes, self.params, float(x), float(v), float(u), out)
            return out
        return evaluate_regressor_columns(self.codes, self.params, x, v, u)


_VECTOR_FUNCS = (np.sin, np.cos, np.tanh, np.sign, np.abs, np.arctan)


def evaluate_regressor_columns(codes, params, position, velocity, input) -> np.ndarray:
    """Vectorised twin of :func:`evaluate_regressor` over whole records -> shape (N, p)."""
    sig = (position, velocity, input)
    n = np.broadcast(position, velocity, input).shape[0]
    out = np.empty((n, codes.shape[0]))
    for i in range(codes.shape[0]):
        s, power, func = codes[i]
        scale, coef = params[i]
        if s < 0:
            out[:, i] = coef
        elif func == 0:
            # z^power by repeated multiplication, as the kernel does: the same roundings, and numpy's pow
            # for an integer exponent above 2 costs about 100 times as much
            z = np.asarray(sig[s], dtype=float)
            f = z
            for _ in range(int(power) - 1):
                f = f * z
            out[:, i] = coef * f
        else:
            out[:, i] = coef * _VECTOR_FUNCS[func - 1](scale * sig[s])
    return out
