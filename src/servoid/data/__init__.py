"""Data shipped with servoid.

``DATA_EMPS.mat``: the estimation record of the EMPS benchmark (A. Janot, M. Gautier
and M. Brunot, "Data Set and Reference Models of EMPS", 2019 Workshop on Nonlinear
System Identification Benchmarks, Eindhoven; nonlinearbenchmark.org).  See README.md
in this folder for the variables and the citation.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["emps_path", "load_emps"]


def emps_path() -> Path:
    """Path of the shipped ``DATA_EMPS.mat``."""
    return Path(str(resources.files("servoid") / "data" / "DATA_EMPS.mat"))


def load_emps() -> dict:
    """The EMPS record as ``{name: value}``: 1-D arrays ``t, qm, qg, vir`` and floats ``kp, kv, gtau``."""
    import numpy as np
    from scipy.io import loadmat

    raw = loadmat(emps_path())
    out = {}
    for k in ("t", "qm", "qg", "vir", "kp", "kv", "gtau"):
        v = np.asarray(raw[k], dtype=float).squeeze()
        out[k] = float(v) if v.ndim == 0 else v
    return out
