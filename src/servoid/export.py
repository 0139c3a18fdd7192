"""Exporting an identified model: JSON (always) and a python-control system (optional).

``to_json_dict`` carries the parameters, their standard deviations when the method gives
them, the physical parameters, the configuration the model came from and servoid's
version.  ``to_control`` builds a ``control.NonlinearIOSystem`` with state
``(x, x')``, input ``u`` and output ``x`` when python-control is installed
(``pip install 'servoid[control]'``).
"""

from __future__ import annotations

import numpy as np

from ._version import __version__
from .extras import require
from .models.kernels import acceleration
from .validation import parameter_array

__all__ = ["to_json_dict", "to_control"]


def to_json_dict(result, config) -> dict:
    """The identification result plus its provenance (the config table it came from)."""
    out = result.to_dict()
    out["model"] = {"parameters": list(config.plant.parameters), "regressor": list(config.plant.regressor),
                    "equation": "x'' = theta . phi(x, x', u)"}
    out["config"] = config.raw
    out["servoid_version"] = __version__
    return out


def to_control(parameters, config, *, name: str = "servoid_plant"):
    """``control.NonlinearIOSystem`` of ``x'' = theta . phi(x, x', u)`` with the given parameters.

    Parameters
    ----------
    parameters : dict or sequence or Identification
        As :func:`servoid.validate` takes them (:func:`servoid.validation.parameter_array`): {name: value} with
        exactly the plant's names (a name the plant has not, or a null, NaN or inf, is refused: the system ran
        without the one and with the other), the values in the plant's order, or a result of
        :func:`servoid.identify`.
    config : Config
        Its ``[plant]``.
    name : str
        The system's name.
    """
    control = require("control", "control", "to_control")
    names = config.plant.parameters
    theta = parameter_array(parameters, names, "to_control")
    codes, params = config.plant.phi.codes, config.plant.phi.params
    work = np.empty(len(names))

    def updfcn(t, x, u, p):
        uu = float(np.atleast_1d(u)[0])
        return np.array([x[1], acceleration(theta, codes, params, float(x[0]), float(x[1]), uu, work)])

    def outfcn(t, x, u, p):
        return np.array([x[0]])

    return control.NonlinearIOSystem(updfcn, outfcn, states=["position", "velocity"], inputs=["u"],
                                     outputs=["position"], name=name)
