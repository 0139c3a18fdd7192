"""The PD law (28)/(29) of the paper, sampled, with optional saturation.

``u = kp (r - x) + kd (r' - x')`` (28), or without reference velocity
``u = kp (r - x) - kd x'``; the estimation system uses the same law on its own
states (29).  The velocity the law reads is either the exact state (the paper's
idealisation) or a backward difference of the measured position, as real drives do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, did_you_mean
from .._jit import njit
from .kernels import pd_output

__all__ = ["PDConfig", "PDController", "VELOCITY_SOURCES", "pd_command"]

#: How the controller obtains the velocity it feeds back.
#: ``state``: the exact velocity state; ``difference``: (x_k - x_{k-1}) / dt of the
#: measured position; ``difference2``: (x_k - x_{k-2}) / (2 dt), the backward difference
#: of the two-sample average used by the EMPS drive.
VELOCITY_SOURCES = ("state", "difference", "difference2")


@dataclass(frozen=True)
class PDConfig:
    """Gains and options of the PD law.

    Parameters
    ----------
    kp, kd : float
        Proportional and derivative gains (the paper's k1, k2), both >= 0, kp > 0.
    reference_velocity : bool
        True for (28) ``kd (r' - x')``; False for ``-kd x'``.
    saturation : float or None
        Symmetric actuator limit ``|u| <= saturation``; None for none.
    velocity_source : str
        One of :data:`VELOCITY_SOURCES`.
    """

    kp: float
    kd: float
    reference_velocity: bool = True
    saturation: float | None = None
    velocity_source: str = "state"

    def __post_init__(self):
        for key in ("kp", "kd"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"controller.{key}", v, "give a finite number")
            object.__setattr__(self, key, float(v))
        if self.kp <= 0:
            raise ConfigError("controller.kp", self.kp, "the proportional gain must be > 0 for a stabilising PD")
        if self.kd < 0:
            raise ConfigError("controller.kd", self.kd, "the derivative gain must be >= 0")
        if not isinstance(self.reference_velocity, bool):
            raise ConfigError("controller.reference_velocity", self.reference_velocity, "give true or false")
        if self.saturation is not None:
            s = self.saturation
            if isinstance(s, bool) or not isinstance(s, (int, float)) or not (s > 0 and math.isfinite(s)):
                raise ConfigError("controller.saturation", s, "give a limit > 0, or leave the key out for none")
            object.__setattr__(self, "saturation", float(s))
        if self.velocity_source not in VELOCITY_SOURCES:
            raise ConfigError("controller.velocity_source", self.velocity_source,
                              f"unknown source{did_you_mean(self.velocity_source, VELOCITY_SOURCES)}; use one of "
                              f"{list(VELOCITY_SOURCES)}")

    def kernel_array(self) -> np.ndarray:
        """``(kp, kd, reference_velocity, saturation or 0, velocity_source index)`` for the kernels."""
        return np.array([self.kp, self.kd, float(self.reference_velocity), self.saturation or 0.0,
                         float(VELOCITY_SOURCES.index(self.velocity_source))])


class PDController:
    """Sampled PD law with memory for the difference velocity.

    ``output(x, v, r, rv)`` is called once per sample; ``v`` is used only when
    ``velocity_source == "state"``.  The maths is :func:`servoid.control.kernels.pd_output`.
    """

    def __init__(self, config: PDConfig, sample_time: float):
        self.config = config
        self.dt = float(sample_time)
        self.cfg = config.kernel_array()
        self.mem = np.full(2, np.nan)

    def reset(self) -> None:
        self.mem[:] = np.nan

    def output(self, x: float, v: float, r: float, rv: float, extra: float = 0.0) -> float:
        """(28)/(29): ``u = kp (r - x) + kd (r' - x') + extra`` (or ``- kd x'``), then saturation.

        ``extra`` is an additive command (e.g. a recorded dither or feed-forward).
        """
        return pd_output(self.cfg, self.mem, x, v, r, rv, extra, self.dt)


@njit(cache=True)
def _pd_series(cfg, x, v, r, rv, extra, h, out):
    """:func:`~servoid.control.kernels.pd_output` over a record from the law's start (its memory empty)."""
    mem = np.full(2, np.nan)
    for k in range(x.shape[0]):
        out[k] = pd_output(cfg, mem, x[k], v[k], r[k], rv[k], extra[k], h)


def pd_command(config: PDConfig, sample_time: float, position, reference, reference_velocity=None, *,
               velocity=None, additive_input=None) -> np.ndarray:
    """The commands the law ``config`` gives over a recorded loop, as :class:`PDController` would, sample by sample.

    Parameters
    ----------
    config : PDConfig
        The law (its ``velocity_source`` says which velocity it feeds back).
    sample_time : float
        The law's period (s): the difference velocities divide by it.
    position, reference : (N,) arrays
        The measured position the law read and the reference.
    reference_velocity : (N,) array, optional
        The reference's velocity (read only with ``reference_velocity = True``; None: zero).
    velocity : (N,) array, optional
        The velocity state, read only with ``velocity_source = "state"`` (None: zero).
    additive_input : (N,) array, optional
        A command added to the law's output before the saturation (None: zero), as the simulator adds it.

    Returns
    -------
    (N,) array
        ``u_k``, from the law's start (the difference velocities read 0 before their first samples).
    """
    x = np.ascontiguousarray(position, dtype=float)
    n = x.shape[0]

    def column(a):
        return np.zeros(n) if a is None else np.ascontiguousarray(a, dtype=float)

    out = np.empty(n)
    _pd_series(config.kernel_array(), x, column(velocity), column(reference), column(reference_velocity),
              column(additive_input), float(sample_time), out)
    return out
