"""Regressor terms: a small, safe grammar for ``x'' = theta . phi(x, x', u)``.

A plant that is linear in its parameters is written as one term per parameter.
Each term is parsed (never evaluated with ``eval``) into a numeric code so that the
regressor can be evaluated by plain functions of arrays and scalars.

Grammar (whitespace is ignored)::

    term     := [sign] [coef "*"] factor | [sign] number
    factor   := power | call | power "*" call | call "*" power
    power    := signal ["^" integer]
    call     := func "(" [scale "*"] signal ")"
    signal   := "position" | "velocity" | "input"
    func     := "sin" | "cos" | "tanh" | "sign" | "abs" | "atan"
    sign     := "+" | "-"

A product reads one signal in both of its factors: ``velocity*abs(velocity)`` (a quadratic drag,
``v |v|``), ``velocity^2*sign(velocity)`` (the same), ``position*cos(position)``.  A product of two
signals (``input*cos(position)``) is not a term.

Examples: ``-velocity``, ``input``, ``-sin(position)``, ``-tanh(20*velocity)``,
``-sign(velocity)``, ``-position^3``, ``-velocity*abs(velocity)``, ``0.5*input``, ``1``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import TermError, closest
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
_CALL = rf"(?P<func>{_FUNC})\((?:(?P<scale>{_NUMBER})\*)?(?P<arg>{_SIGNAL})\)"
_POWER = rf"(?P<sig>{_SIGNAL})(?:\^(?P<pow>\d+))?"
#: A power of a signal times a function of a signal, in either order (the product form of the grammar).
_PRODUCT_RES = tuple(re.compile(rf"^(?P<sign>[+-])?(?:(?P<coef>{_NUMBER})\*)?{a}\*{b}$")
                     for a, b in ((_POWER, _CALL), (_CALL, _POWER)))


@dataclass(frozen=True)
class Term:
    """One parsed regressor term ``coef * signal^power``, ``coef * func(scale * signal)`` or the product
    ``coef * signal^(power - 1) * func(scale * signal)``.

    Attributes
    ----------
    text : str
        The term as written.
    signal : int
        Index into :data:`SIGNALS`, or ``-1`` for the constant term.
    power : int
        Integer power of the signal; with a function, one more than the power of the signal that multiplies
        it (1: the function alone; 2: ``velocity*abs(velocity)``).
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
    def shape(self) -> tuple[int, int, int]:
        """``(signal, power, func)`` with ``z^n abs(z)`` read as ``z^(n+1) sign(z)`` (the same column): two terms of
        one shape are proportional where the function ignores its scale (``sign``, ``abs``, none)."""
        return (self.signal, self.power + 1, 4) if self.func == 5 else (self.signal, self.power, self.func)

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


#: what a control engineer writes for a signal, and the grammar's name of it
_ALIASES = {"x": "position", "q": "position", "pos": "position", "theta": "position", "x'": "velocity",
            "v": "velocity", "vel": "velocity", "dx": "velocity", "xdot": "velocity", "qd": "velocity", "w": "velocity",
            "omega": "velocity", "u": "input", "v_in": "input", "tau": "input", "force": "input", "torque": "input"}


_ACCELERATION = ("acc", "accel", "acceleration", "ddx", "xddot", "a_meas")


def _term_hint(src: str) -> str:
    """What went wrong in a term the grammar does not read, as a clause (``""`` where nothing specific is seen): the
    acceleration, another name of a signal (``x'``, ``u``), a misspelt function (``sinn``), a product of signals, an
    offset inside a function, parentheses that do not close."""
    hints = []
    if "''" in src or any(n.lower() in _ACCELERATION for n in re.findall(r"[A-Za-z_]\w*", src)):
        hints.append("the acceleration is the model's left side (x'' = theta . phi), not a term")
    # the numbers out first (their exponent's e is no name; 50velocity is the signal velocity, not 'elocity')
    bare = re.sub(rf"(?<![\w.]){_NUMBER}", " ", re.sub(r"[A-Za-z_]\w*''", "", src))
    names = [n for n in re.findall(r"[A-Za-z_]\w*'?", bare) if n.lower() not in _ACCELERATION]
    known = [n for n in names if n in SIGNALS or n in FUNCTIONS]
    for n in names:
        if n in SIGNALS or n in FUNCTIONS:
            continue
        meant = _ALIASES.get(n) or _ALIASES.get(n.lower()) or (closest(n, SIGNALS + FUNCTIONS) if len(n) > 2 else None)
        hints.append(f"write {n!r} as {meant!r}" if meant else f"{n!r} is neither a signal nor a function")
    outside = re.sub(r"\([^()]*\)", "()", src)
    if re.search(r"\*[+-]", outside):
        hints.append("a term has one sign, in front: -2*-velocity is 2*velocity")
    elif re.search(r"[^eE+-][+-]", outside):
        hints.append("a sum is several terms, one parameter each")
    elif len({n if n in SIGNALS else _ALIASES.get(n) for n in names} & set(SIGNALS)) > 1:
        hints.append("a term reads one signal: a product of two signals (input*cos(position)) is not a term")
    elif re.search(r"\((?:[^()]*\*)?[+-][^()+-]*\)", src):
        hints.append("a function's scale and signal are unsigned: the sign goes in front (sin, tanh, sign and atan are "
                     "odd, -tanh(-50*velocity) is tanh(50*velocity); cos and abs are even, cos(-position) is "
                     "cos(position))")
    elif (re.search(r"\([^()]*[+-][^()]*\)", re.sub(r"(?<=\d)[eE][+-](?=\d)", "e", src.lstrip("+-")))
          and not re.fullmatch(r"[+-]?[\d.eE+-]+", src)):
        # (an exponent's sign, tanh(1e+3*velocity), is no offset)
        hints.append("a function reads scale*signal only: an offset inside it (sin(position + 0.1)) is not a term; "
                     "sin(x + c) = cos(c) sin(x) + sin(c) cos(x) is two terms, -sin(position) and -cos(position)")
    elif len(known) > 2:
        # after the checks inside a function: velocity*abs(-velocity) is a well-formed product with a signed signal
        hints.append("a product is a power of the signal times one function of it (velocity*abs(velocity), "
                     "velocity^2*sign(velocity)), with the coefficient first")
    if re.search(rf"(?<![\w.]){_NUMBER}(?=[A-Za-z_(])", src.replace("e+", "").replace("e-", "")):
        hints.append("a coefficient or a scale multiplies with '*' (50*velocity)")
    if "/" in src:
        # the term's own division turned into its factor (a gear's scale, sin(position/50)): it was told the example
        # velocity/0.02 whatever the term held
        div = re.search(rf"(?<![\w.])({'|'.join(SIGNALS)})/({_NUMBER})(?![\w.])", src)
        value = float(div[2]) if div else 0.0
        mine = (f"write {div[1]}/{div[2]} as {1.0 / value:.12g}*{div[1]}"
                if value != 0.0 and math.isfinite(1.0 / value) else "write velocity/0.02 as 50*velocity")
        hints.append(f"a scale is a factor: {mine}")
    if "|" in src:
        bars = re.search(r"\|([^|]*)\|", src)
        inner = bars[1] if bars and bars[1] else "velocity"
        hints.append(f"an absolute value is a function: write |{inner}| as abs({inner}) (a quadratic drag: "
                     "-velocity*abs(velocity))")
    if src.count("(") != src.count(")"):
        hints.append("its parentheses do not balance")
    return (": " + "; ".join(dict.fromkeys(hints))) if hints else ""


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
        product = next((p.match(src) for p in _PRODUCT_RES if p.match(src)), None)
        if product is not None:
            return _product_term(text, product)
        raise TermError(
            f"regressor term {text!r} is not understood{_term_hint(src)}. Allowed: [sign][coef*]signal[^n] with signal in "
            f"{', '.join(SIGNALS)}; [sign][coef*]func([scale*]signal) with func in {', '.join(FUNCTIONS)}; the product "
            f"[sign][coef*]signal[^n]*func([scale*]signal) of one signal; or a number such as 1. Examples: '-velocity', "
            f"'-tanh(20*velocity)', '-position^3', '-velocity*abs(velocity)', '1'."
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


def _product_term(text: str, m) -> Term:
    """The term of a match of :data:`_PRODUCT_RES`: ``coef * signal^n * func(scale * signal)``."""
    if m["sig"] != m["arg"]:
        raise TermError(f"regressor term {text!r}: a product reads one signal in both factors, and this one reads "
                        f"{m['sig']} and {m['arg']}: a product of two signals (a gain that depends on the position, "
                        "input*cos(position)) cannot be written as a term; the model's terms are functions of one "
                        "signal each, such as velocity*abs(velocity)")
    coef = (-1.0 if m["sign"] == "-" else 1.0) * (float(m["coef"]) if m["coef"] else 1.0)
    if coef == 0.0:
        raise TermError(f"regressor term {text!r} has a zero coefficient; its parameter could never be identified")
    power = int(m["pow"]) if m["pow"] else 1
    if power < 1 or power > 8:
        raise TermError(f"regressor term {text!r}: power {power} of the product's signal is outside 1..8")
    scale = float(m["scale"]) if m["scale"] else 1.0
    if scale == 0.0:
        bare = m["sig"] if power == 1 else f"{m['sig']}^{power}"
        if m["func"] == "cos":
            raise TermError(f"regressor term {text!r}: scale 0 makes the function constant, cos(0) = 1; write {bare} "
                            "instead")
        raise TermError(f"regressor term {text!r}: scale 0 makes the term identically zero ({m['func']}(0) = 0); its "
                        "parameter could never be identified: give the function's scale, or drop the term")
    return Term(text, SIGNALS.index(m["sig"]), power + 1, 1 + FUNCTIONS.index(m["func"]), scale, coef)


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
            z = np.asarray(sig[s], dtype=float)
            f = _VECTOR_FUNCS[func - 1](scale * z)
            if power > 1:
                # a product: the function times the signal's power - 1, in the kernel's order
                m = z
                for _ in range(int(power) - 2):
                    m = m * z
                f = f * m
            out[:, i] = coef * f
    return out
