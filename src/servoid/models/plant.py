"""Second-order plants linear in their parameters, ``x'' = theta . phi(x, x', u)``.

The paper's plant (4) is the case ``phi = [-x2, u, -f1(x1), -f2(x2), 1]`` and its
Section 6 plant (58) the case ``phi = [-x2, u, -sin(x1), 1]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError, TermError
from .terms import Regressor

__all__ = ["Plant"]

_NAME_OK = str.isidentifier


@dataclass(frozen=True)
class Plant:
    """A plant ``x'' = sum_i theta_i * phi_i(x, x', u)``.

    Parameters
    ----------
    parameters : tuple of str
        Parameter names, one per regressor term (e.g. ``("a", "b", "c", "beta")``).
    regressor : tuple of str
        Terms in the grammar of :mod:`servoid.models.terms`.
    theta : tuple of float, optional
        True values (needed to simulate; optional when identifying a recorded log).
    initial_state : (float, float)
        ``(x(0), x'(0))`` for simulation.
    """

    parameters: tuple[str, ...]
    regressor: tuple[str, ...]
    theta: tuple[float, ...] | None = None
    initial_state: tuple[float, float] = (0.0, 0.0)
    phi: Regressor = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        params = tuple(self.parameters)
        terms = tuple(self.regressor)
        object.__setattr__(self, "parameters", params)
        object.__setattr__(self, "regressor", terms)
        if not params:
            raise ConfigError("plant.parameters", list(params), "give at least one parameter name")
        for p in params:
            if not isinstance(p, str) or not _NAME_OK(p):
                raise ConfigError("plant.parameters", p, "parameter names must be identifiers such as 'a' or 'beta'")
        if len(set(params)) != len(params):
            dup = sorted({p for p in params if params.count(p) > 1})
            raise ConfigError("plant.parameters", list(params),
                              f"parameter names must be unique ({', '.join(repr(d) for d in dup)} appear more than once)")
        if len(terms) != len(params):
            raise ConfigError(
                "plant.regressor", list(terms),
                f"plant.parameters and plant.regressor disagree: {len(params)} parameters {list(params)}, {len(terms)} "
                "terms; give exactly one term per parameter (add or remove a name or a term)",
            )
        try:
            phi = Regressor.parse(terms)
        except TermError as exc:
            raise ConfigError("plant.regressor", list(terms), str(exc)) from None
        # two terms that are the same function of the same signal (coefficients aside) give proportional columns:
        # their parameters cannot be separated by any record
        seen = {}
        for text, t in zip(terms, phi.terms):
            # sign(k z) and abs(k z) are proportional to sign(z) and abs(z) whatever the scale k, and z^n abs(z) is
            # z^(n+1) sign(z) (velocity*abs(velocity) and velocity^2*sign(velocity) are one column: Term.shape)
            key = (*t.shape, t.scale if t.shape[2] not in (0, 4) else 1.0)
            if key in seen:
                raise ConfigError("plant.regressor", list(terms),
                                  f"terms {seen[key]!r} and {text!r} are the same function of the same signal (their "
                                  "columns are proportional): no record can separate their parameters; keep one")
            seen[key] = text
        object.__setattr__(self, "phi", phi)
        if self.theta is not None:
            theta = tuple(float(v) for v in self.theta)
            if len(theta) != len(params):
                raise ConfigError("plant.theta", list(theta), f"give {len(params)} values, one per parameter {list(params)}")
            if not all(math.isfinite(v) for v in theta):
                raise ConfigError("plant.theta", list(theta), "all true parameter values must be finite")
            object.__setattr__(self, "theta", theta)
        x0 = tuple(float(v) for v in self.initial_state)
        if len(x0) != 2 or not all(math.isfinite(v) for v in x0):
            raise ConfigError("plant.initial_state", list(self.initial_state), "give [position, velocity], both finite")
        object.__setattr__(self, "initial_state", x0)

    @property
    def size(self) -> int:
        return len(self.parameters)

    def theta_array(self) -> np.ndarray:
        if self.theta is None:
            raise ConfigError("plant.theta", None, "true parameter values are needed to simulate; add theta = [...]")
        return np.array(self.theta, dtype=float)

    def acceleration(self, theta, position, velocity, input):
        """``x'' = theta . phi(x, x', u)`` at scalars or along arrays."""
        phi = self.phi(position, velocity, input)
        return phi @ np.asarray(theta, dtype=float)
