"""The EMPS study: on-line identification of a real record against the IDIM-LS reference.

IDIM-LS (the benchmark's off-line method, reproduced to every printed digit) gives the
reference physical parameters; each on-line method starts from ``theta0`` (50 % off) and
is judged by its final deviation from them, the time after which it stays within 1 % and
2 %, and the validation by re-simulation of its final parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..api import example_path, identify, load_config
from ..estimators.registry import display_label
from ..io.readers import read_log
from ..validation import validate
from .metrics import time_to_band
from ..tables import Table

__all__ = ["EMPSStudy", "run_emps_study", "EMPS_METHODS", "PUBLISHED_VALIDATION"]

#: On-line methods of the study: the published form, the documented variant, RLS.
EMPS_METHODS = ("proposed", "matched", "rls")
#: Validation errors (%) the benchmark publishes for IDIM-LS: position, velocity, acceleration, force.
PUBLISHED_VALIDATION = {"position": 0.014, "velocity": 0.23, "acceleration": 8.6, "force": 5.8}


@dataclass
class EMPSStudy:
    names: list
    reference: dict
    results: dict          # method -> Identification
    physical_history: dict  # method -> (t, (N, 4) physical trajectories)
    validation: dict       # method -> Validation


def run_emps_study(methods=EMPS_METHODS) -> EMPSStudy:
    cfg = load_config(example_path("emps"))
    log = read_log(cfg.log.path, cfg.log)
    ref = identify(log, cfg, "batch-ls")
    names = list(ref.physical)
    results, hist, val = {"batch-ls": ref}, {}, {}
    val["batch-ls"] = validate(log, cfg, dict(zip(cfg.plant.parameters, ref.theta)))
    for m in methods:
        res = identify(log, cfg, m)
        results[m] = res
        sl = slice(None, None, 10)
        th = res.history.theta[sl]
        phys = np.array([list(cfg.physical.to_physical(row, cfg.plant.parameters, cfg.plant.phi).values())
                         for row in th])
        hist[m] = (res.t[sl], phys)
        val[m] = validate(log, cfg, dict(zip(cfg.plant.parameters, res.theta)))
    return EMPSStudy(names, ref.physical, results, hist, val)


def emps_tables(study: EMPSStudy) -> list[Table]:
    ref = np.array([study.reference[n] for n in study.names])
    rows = [["IDIM-LS (reference)", *ref, *[0.0] * len(ref), "", ""]]
    for m, (t, phys) in study.physical_history.items():
        res = study.results[m]
        final = np.array([res.physical[n] for n in study.names])
        dev = 100.0 * (final - ref) / np.abs(ref)
        t1 = time_to_band(t, phys, ref, 0.01)
        t2 = time_to_band(t, phys, ref, 0.02)
        fmt_t = lambda v: "-" if np.isnan(v) else f"{v:.2f}"  # noqa: E731
        rows.append([display_label(m, res.label), *final, *dev, " / ".join(fmt_t(v) for v in t1),
                     " / ".join(fmt_t(v) for v in t2)])
    each = " / ".join(study.names)
    t_id = Table("emps-identification", "EMPS: on-line estimates from a start 50 % off, against IDIM-LS",
                 ["method", *study.names, *[f"dev {n} %" for n in study.names], f"t1% {each} (s)",
                  f"t2% {each} (s)"], rows,
                 note="Deviation from the IDIM-LS estimate; t1%/t2%: time after which the estimate stays within "
                      "1 % / 2 % of it ('-' = not at the end of the 24.8 s record).")
    keys = list(PUBLISHED_VALIDATION)
    vrows = [["IDIM-LS, published (benchmark)", *[PUBLISHED_VALIDATION[k] for k in keys]]]
    for m, v in study.validation.items():
        vrows.append([display_label(m, study.results[m].label), *[v.errors_percent[k] for k in keys]])
    t_val = Table("emps-validation", "EMPS: validation by re-simulation in the known loop (relative error %)",
                  ["parameters from", *keys], vrows,
                  note="servoid validate: the model in the nested PD loop with 10 V saturation and the 5e-8 m "
                       "encoder, driven by the recorded reference.")
    return [t_id, t_val]
