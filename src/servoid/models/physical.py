"""Physical parameters of a drive from the model parameters, and back.

A drive with force (or torque) ``gain * u`` and inertia ``M`` obeys the inverse dynamic
model ``gain u = M x'' + sum_i P_i psi_i(x, x')`` with ``psi_i`` the bare functions of the
non-input terms (their coefficients stripped).  Dividing by ``M`` gives the model
``x'' = theta . phi`` with

    theta_input = gain / (M coef_input),      theta_i = -P_i / (M coef_i),

i.e. ``M = gain / (theta_input coef_input)`` and ``P_i = -theta_i M coef_i``.  For EMPS
(``phi = [-velocity, input, -sign(velocity), 1]``): ``M = gtau / b``, ``Fv = a M``,
``Fc = c2 M``, ``offset = -beta M``.

A record fixes only the ratios ``theta``: one of ``gain`` and ``M`` must be known.  With the
inertia known instead (``inertia_value``), ``gain = M theta_input coef_input`` is the estimate and
``P_i = -theta_i M coef_i`` as before.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .terms import Regressor

__all__ = ["PhysicalMap"]


@dataclass(frozen=True)
class PhysicalMap:
    """``[physical]``: the drive ``gain`` (or, where it is the inertia that is known, ``inertia_value``), the
    inertia's name and a name per other parameter."""

    gain: float | None = None
    inertia: str = "M"
    names: dict = field(default_factory=dict)
    inertia_value: float | None = None

    def __post_init__(self):
        if (self.gain is None) == (self.inertia_value is None):
            given = {"gain": self.gain, "inertia_value": self.inertia_value}
            raise ConfigError("physical", {k: v for k, v in given.items() if v is not None} or None,
                              "give the drive gain (gain = force or torque per unit input) or, where the inertia is "
                              "what you know, inertia_value = its value; exactly one of them (a record fixes only "
                              "their ratio)")
        for key, g in (("gain", self.gain), ("inertia_value", self.inertia_value)):
            if g is not None and (isinstance(g, bool) or not isinstance(g, (int, float))
                                  or not (math.isfinite(g) and g > 0)):
                raise ConfigError(f"physical.{key}", g, "give the drive gain (force or torque per unit input) > 0"
                                  if key == "gain" else "give the inertia (force per unit acceleration) > 0")
        if not isinstance(self.names, dict) or not all(isinstance(v, str) for v in self.names.values()):
            raise ConfigError("physical.names", self.names, "give a table {parameter = \"physical name\"}")

    def input_index(self, regressor: Regressor) -> int:
        idx = [i for i, t in enumerate(regressor.terms) if t.signal == 2 and t.func == 0 and t.power == 1]
        if len(idx) != 1:
            inputs = [t.text for t in regressor.terms if t.signal == 2]
            has = (f"{len(idx)} linear ones among its input terms {inputs}" if idx else
                   f"none among its input terms {inputs}" if inputs else "no input term")
            given = {"gain": self.gain} if self.gain is not None else {"inertia_value": self.inertia_value}
            raise ConfigError("physical", given,
                              "the physical map reads the drive gain off exactly one linear 'input' term (gain u = "
                              f"M x'' + sum_i P_i psi_i), and plant.regressor has {has}; write the actuator's term "
                              "as 'input' with the gain in its parameter, or, for a force not proportional to the "
                              "command (a propeller's thrust input*abs(input)), leave [physical] out: such a drive has "
                              "no single gain to divide by")
        return idx[0]

    def check_names(self, parameters, regressor: Regressor) -> None:
        """Refuse names that would lose or mislabel a physical value: a name for the input term's parameter (its
        value is the inertia's, named by ``inertia``), and two values with one name (``names = { a = "M" }`` reported
        Fv as the inertia M; ``{ a = "F", fc = "F" }`` dropped a's value).

        Parameters
        ----------
        parameters : sequence of str
            The plant's parameters, in the regressor's order.
        regressor : Regressor

        Raises
        ------
        ConfigError
            Naming the key, the value and the fix.
        """
        if not isinstance(self.inertia, str) or not self.inertia:
            raise ConfigError("physical.inertia", self.inertia, "give the inertia's name, e.g. \"M\" or \"J\"")
        b = parameters[self.input_index(regressor)]
        if b in self.names and self.gain is not None:
            raise ConfigError(f"physical.names.{b}", self.names[b],
                              f"{b} is the input term's parameter, whose physical value is the inertia "
                              f"(gain / {b}): name it with physical.inertia = {self.names[b]!r} instead")
        # the inertia's name is taken where the inertia is given, not reported (the default names read it: a*J)
        shown = self.physical_names(parameters, regressor)
        owners = ["the inertia" if self.gain is not None else f"{b} (the gain)"] + [p for p in parameters if p != b]
        if self.gain is None:
            shown, owners = [self.inertia] + shown, ["the inertia"] + owners
        for name in dict.fromkeys(shown):
            who = [o for o, n in zip(owners, shown) if n == name]
            if len(who) > 1:
                raise ConfigError("physical.names", self.names,
                                  f"{name!r} names {' and '.join(who)}: each physical value needs a name of its own "
                                  "(one would replace the other in the results)")

    def physical_names(self, parameters, regressor: Regressor) -> list[str]:
        """The names of :meth:`to_physical`'s values: the inertia (the gain, ``names`` of the input term's parameter
        or ``"gain"``, where ``inertia_value`` gives the inertia), then each other parameter's."""
        b = self.input_index(regressor)
        head = self.inertia if self.gain is not None else self.names.get(parameters[b], "gain")
        return [head] + [self.names.get(p, f"{p}*{self.inertia}") for i, p in enumerate(parameters) if i != b]

    def _inertia(self, theta, b: int, regressor: Regressor):
        """The inertia: given, or ``gain / (theta_b coef_b)``."""
        if self.gain is None:
            return float(self.inertia_value)
        return self.gain / (theta[b] * regressor.terms[b].coef)

    def to_physical(self, theta, parameters, regressor: Regressor) -> dict:
        """``{M: ..., P_i: ...}`` from the model parameters (``{gain: ..., P_i: ...}`` with ``inertia_value``)."""
        theta = np.asarray(theta, dtype=float)
        b = self.input_index(regressor)
        M = self._inertia(theta, b, regressor)
        names = self.physical_names(parameters, regressor)
        head = M if self.gain is not None else M * theta[b] * regressor.terms[b].coef
        out = {names[0]: float(head)}
        for name, i in zip(names[1:], [i for i in range(len(parameters)) if i != b]):
            out[name] = float(-theta[i] * M * regressor.terms[i].coef)
        return out

    def to_physical_std(self, theta, std, parameters, regressor: Regressor, cov=None) -> dict:
        """Standard deviations of :meth:`to_physical`'s values by the delta method.

        Parameters
        ----------
        theta : array_like
            The model parameters (estimates).
        std : array_like
            Their standard deviations; used when ``cov`` is not given, the estimates' errors then
            taken as independent (the correlation of ``theta_i`` with the input's ``theta_b`` is
            dropped from ``P_i = -coef_i gain theta_i / (coef_b theta_b)``).
        parameters : sequence of str
            The parameters' names, in the regressor's order.
        regressor : Regressor
            The plant's regressor.
        cov : array_like, optional
            The estimates' covariance; when given it replaces ``std``.

        Returns
        -------
        dict
            ``{name: std}`` with :meth:`to_physical`'s names; ``inf`` where an input std is infinite,
            NaN where it is NaN.  With ``inertia_value`` every value is linear in one parameter (the inertia
            is given, its own error not held).
        """
        theta = np.asarray(theta, dtype=float)
        p = theta.size
        cov = (np.diag(np.asarray(std, dtype=float) ** 2) if cov is None else np.asarray(cov, dtype=float))
        if cov.shape != (p, p):
            raise ConfigError("physical", cov.shape, f"give {p} standard deviations (or a {p} x {p} covariance), "
                              "one per model parameter")
        values = self.to_physical(theta, parameters, regressor)
        b = self.input_index(regressor)
        M = self._inertia(theta, b, regressor)
        out = {}
        for (name, value), i in zip(values.items(), [b] + [i for i in range(p) if i != b]):
            g = np.zeros(p)
            if self.gain is not None:
                # d ln M / d theta_b = -1 / theta_b;  d ln P_i / d theta_i = 1 / theta_i, d ln P_i / d theta_b = -1 / theta_b
                g[b] = -value / theta[b]
            elif i == b:
                g[b] = M * regressor.terms[b].coef          # gain = M theta_b coef_b
            if i != b:
                g[i] = -regressor.terms[i].coef * M
            sel = g != 0                                    # a parameter the value does not use cannot spoil it
            sub, gs = cov[np.ix_(sel, sel)], g[sel]
            with np.errstate(invalid="ignore"):
                var = float(gs @ sub @ gs) if np.all(np.isfinite(sub)) else \
                    float(np.sum((gs * np.sqrt(np.abs(np.diag(sub)))) ** 2))
            out[name] = math.sqrt(var) if var >= 0 else math.nan
        return out

    def to_model(self, physical: np.ndarray, regressor: Regressor) -> np.ndarray:
        """Model parameters from ``(M, P_i ...)`` in :meth:`physical_names` order (``(gain, P_i ...)`` with
        ``inertia_value``)."""
        b = self.input_index(regressor)
        M = float(physical[0]) if self.gain is not None else float(self.inertia_value)
        gain = self.gain if self.gain is not None else float(physical[0])
        theta = np.empty(regressor.size)
        theta[b] = gain / (M * regressor.terms[b].coef)
        j = 1
        for i, t in enumerate(regressor.terms):
            if i != b:
                theta[i] = -physical[j] / (M * t.coef)
                j += 1
        return theta
