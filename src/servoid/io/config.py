"""The TOML configuration: one file describes plant, controller, reference, sensor,
simulation, identifier and log columns.  See ``docs/configuration.md`` for every key.

Every section is checked against the keys it allows; an unknown key, a missing
required key or a value that cannot be right raises :class:`~servoid.errors.ConfigError`
naming the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import sys
from dataclasses import fields
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..config import UNCERTAINTY, Config, IdentifierConfig
from ..control.pd import PDConfig
from ..derivatives.config import DifferentiatorConfig
from ..derivatives.registry import config_kinds
from ..control.reference import ConstantReference, Reference, SinesReference, paper_reference
from ..errors import ConfigError, ServoidError
from ..estimators._validate import check_per_parameter
from ..estimators.change import ChangeConfig
from ..estimators.registry import METHODS as _REGISTRY
from ..estimators.registry import descriptions, method_names
from ..faults import FaultConfig
from ..models.physical import PhysicalMap
from ..models.plant import Plant
from ..sensing.encoder import SensorConfig
from ..simulation.closed_loop import SimulationConfig
from .log import LOG_COLUMNS
from .readers import LOG_OPTION_KEYS, LogOptions

__all__ = ["Config", "IdentifierConfig", "DifferentiatorConfig", "load_config", "parse_config", "METHODS"]

# Config, IdentifierConfig and DifferentiatorConfig are the concepts' own; imported here for compatibility.

#: Identification methods known to the configuration (``[identifier] method``): the registry's.
METHODS = method_names()

#: One line per method, for ``--help`` and messages.
METHOD_DESCRIPTIONS = descriptions()

#: Derivative sources known to ``[identifier.differentiator] kind`` (the registry's).
DIFFERENTIATORS = config_kinds()

_SECTIONS = {
    "plant": {"parameters", "regressor", "theta", "initial_state"},
    "controller": {"kp", "kd", "reference_velocity", "saturation", "velocity_source"},
    "reference": {"kind", "value", "amplitudes", "frequencies", "offset", "name"},
    "sensor": {"resolution", "encoder_ppr", "noise_std", "seed", "quantizer", "phase"},
    "simulation": {"duration", "sample_time", "substeps", "change_time", "change_theta"},
    # and one gains table per registered method (added in _section: the registry is read when used)
    "identifier": {"method", "theta0", "initial_state", "differentiator", "tolerance", "uncertainty", "twins",
                   "change", "weights"},
    "log": set(LOG_COLUMNS) | set(LOG_OPTION_KEYS),
    "physical": {"gain", "inertia", "names"},
    "faults": {"spike", "max_gap", "frozen_time", "frozen_motion", "change_ratio", "change_time", "change_memory", "reset_factor",
               "bounds", "diverge"},
}


def _section(raw: dict, name: str) -> dict:
    sec = raw.get(name, {})
    if not isinstance(sec, dict):
        raise ConfigError(name, sec, f"[{name}] must be a table")
    allowed = _SECTIONS[name] | (set(_REGISTRY) if name == "identifier" else set())
    unknown = sorted(set(sec) - allowed)
    if unknown:
        raise ConfigError(f"{name}.{unknown[0]}", sec[unknown[0]], f"unknown key; [{name}] allows {sorted(allowed)}")
    return sec


def _number_list(key: str, value, *, length: int | None = None) -> tuple:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(key, value, "give a list of numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(key, value, f"every entry must be a finite number (bad entry {v!r})")
        out.append(float(v))
    if length is not None and len(out) != length:
        raise ConfigError(key, value, f"give {length} values")
    return tuple(out)


def _reference(sec: dict) -> Reference | None:
    if not sec:
        return None
    kind = sec.get("kind")
    if kind == "constant":
        extra = sorted(set(sec) - {"kind", "value"})
        if extra:
            raise ConfigError(f"reference.{extra[0]}", sec[extra[0]], "a constant reference takes only 'value'")
        if "value" not in sec:
            raise ConfigError("reference.value", None, "a constant reference needs value = <position>")
        v = sec["value"]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError("reference.value", v, "give a finite number")
        return ConstantReference(float(v))
    if kind == "sines":
        extra = sorted(set(sec) - {"kind", "amplitudes", "frequencies", "offset"})
        if extra:
            raise ConfigError(f"reference.{extra[0]}", sec[extra[0]], "a sines reference takes amplitudes, frequencies, offset")
        for k in ("amplitudes", "frequencies"):
            if k not in sec:
                raise ConfigError(f"reference.{k}", None, "a sines reference needs amplitudes and frequencies (rad/s)")
        a = _number_list("reference.amplitudes", sec["amplitudes"])
        w = _number_list("reference.frequencies", sec["frequencies"])
        if len(w) != len(a):
            raise ConfigError("reference.frequencies", sec["frequencies"],
                              f"give one frequency (rad/s) per amplitude: reference.amplitudes has {len(a)} "
                              f"{'entry' if len(a) == 1 else 'entries'}, frequencies {len(w)}")
        off = sec.get("offset", 0.0)
        if isinstance(off, bool) or not isinstance(off, (int, float)) or not math.isfinite(off):
            raise ConfigError("reference.offset", off, "give a finite number")
        return SinesReference(a, w, float(off))
    if kind == "preset":
        name = sec.get("name")
        if not isinstance(name, str) or name not in {f"xd{i}" for i in range(5)}:
            raise ConfigError("reference.name", name, "use one of the paper's references xd0, xd1, xd2, xd3, xd4 (57)")
        return paper_reference(int(name[2]))
    raise ConfigError("reference.kind", kind, "use 'constant' (with value), 'sines' (amplitudes, frequencies, offset) or 'preset' (name = 'xd0'..'xd4')")


def _build(cls, key: str, sec: dict, **extra):
    try:
        return cls(**sec, **extra)
    except TypeError as exc:
        raise ConfigError(key, sec, f"malformed section: {exc}") from None


def _subtable(identifier: dict, name: str, cls, hint: str):
    """``[identifier.<name>]`` popped from ``identifier`` and built as ``cls``, its keys checked against the fields."""
    sec = identifier.pop(name, {})
    if not isinstance(sec, dict):
        raise ConfigError(f"identifier.{name}", sec, hint)
    allowed = {f.name for f in fields(cls)}
    bad = sorted(set(sec) - allowed)
    if bad:
        raise ConfigError(f"identifier.{name}.{bad[0]}", sec[bad[0]], f"allowed keys: {sorted(allowed)}")
    return _build(cls, f"identifier.{name}", sec)


def parse_config(raw: dict, *, source: str = "<memory>") -> Config:
    """Build a :class:`Config` from a parsed TOML table."""
    if not isinstance(raw, dict):
        raise ConfigError("<root>", raw, "the configuration must be a TOML table")
    unknown = sorted(set(raw) - set(_SECTIONS))
    if unknown:
        raise ConfigError(unknown[0], raw[unknown[0]], f"unknown section; allowed sections: {sorted(_SECTIONS)}")

    p = _section(raw, "plant")
    for k in ("parameters", "regressor"):
        if k not in p:
            raise ConfigError(f"plant.{k}", None, "required: the parameter names and one regressor term per parameter")
    if not isinstance(p["parameters"], list) or not isinstance(p["regressor"], list):
        raise ConfigError("plant.parameters", p["parameters"], "parameters and regressor must be lists of strings")
    # theta's length is the Plant's to check, after the parameters and the regressor agree with each other
    theta = _number_list("plant.theta", p["theta"]) if "theta" in p else None
    x0 = _number_list("plant.initial_state", p.get("initial_state", [0.0, 0.0]), length=2)
    plant = Plant(tuple(p["parameters"]), tuple(p["regressor"]), theta, x0)

    c = _section(raw, "controller")
    for k in ("kp", "kd"):
        if k not in c:
            raise ConfigError(f"controller.{k}", None, "required: the PD gains kp and kd")
    controller = _build(PDConfig, "controller", c)
    reference = _reference(_section(raw, "reference"))
    sensor = _build(SensorConfig, "sensor", _section(raw, "sensor"))
    sim = dict(_section(raw, "simulation"))
    if "change_theta" in sim:
        sim["change_theta"] = _number_list("simulation.change_theta", sim["change_theta"], length=plant.size)
    simulation = _build(SimulationConfig, "simulation", sim)

    i = dict(_section(raw, "identifier"))
    method = i.pop("method", "proposed")
    if not isinstance(method, str) or method not in _REGISTRY:
        raise ConfigError("identifier.method", method, f"use one of {list(_REGISTRY)}")
    theta0 = _number_list("identifier.theta0", i.pop("theta0"), length=plant.size) if "theta0" in i else None
    w0 = _number_list("identifier.initial_state", i.pop("initial_state"), length=2) if "initial_state" in i else None
    tol = i.pop("tolerance", 1.0)
    if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not (math.isfinite(tol) and tol > 0):
        raise ConfigError("identifier.tolerance", tol, "give the accuracy you need in percent of each value (> 0)")
    unc = i.pop("uncertainty", "auto")
    if unc not in UNCERTAINTY:
        raise ConfigError("identifier.uncertainty", unc, f"use one of {list(UNCERTAINTY)}")
    twins = i.pop("twins", 3)
    if isinstance(twins, bool) or not isinstance(twins, int) or not 2 <= twins <= 100:
        raise ConfigError("identifier.twins", twins, "give a whole number of simulated twins, 2 to 100")
    weights = i.pop("weights", "auto")
    if weights not in ("auto", "rule"):
        raise ConfigError("identifier.weights", weights, "use \"auto\" (the proposed method's weights chosen on "
                          "simulated twins of the record where none are given) or \"rule\" (the rule's weights)")
    diff = _subtable(i, "differentiator", DifferentiatorConfig, "must be a table with kind and window")
    change = _subtable(i, "change", ChangeConfig, "must be a table, e.g. [identifier.change] enabled = true")
    gains = {}
    for name, sec in i.items():
        if not isinstance(sec, dict):
            raise ConfigError(f"identifier.{name}", sec, f"[identifier.{name}] must be a table of that method's gains")
        gains[name] = dict(sec)
        if name in _REGISTRY:
            # the lists of one value per parameter (P0, Q, gamma), against this plant, named by the table given
            check_per_parameter(f"identifier.{name}", sec, _REGISTRY[name].config, plant.parameters)
    identifier = IdentifierConfig(method, theta0, w0, diff, gains, float(tol), unc, twins, change, weights)

    base = Path(source).parent if source not in ("<memory>", "") and Path(source).exists() else None
    log = LogOptions.from_section(_section(raw, "log"), base)
    phys = _section(raw, "physical")
    physical = None
    if phys:
        if "gain" not in phys:
            raise ConfigError("physical.gain", None, "required: the drive gain (force or torque per unit input)")
        physical = _build(PhysicalMap, "physical", phys)
        bad = sorted(set(physical.names) - set(plant.parameters))
        if bad:
            raise ConfigError(f"physical.names.{bad[0]}", physical.names[bad[0]],
                              f"not a plant parameter; parameters are {list(plant.parameters)}")
        physical.input_index(plant.phi)

    faults = _build(FaultConfig, "faults", _section(raw, "faults")) if "faults" in raw else None

    return Config(plant, controller, reference, sensor, simulation, identifier, log, raw, source, physical, faults)


def load_config(path) -> Config:
    """Read and validate a configuration: a TOML file's path, a TOML text (a string that holds a newline, e.g. a
    notebook's triple-quoted string), or a dict of its tables as ``tomllib`` gives them (copied, not kept)."""
    if isinstance(path, dict):
        import copy

        return parse_config(copy.deepcopy(path), source="<dict>")
    if isinstance(path, str) and "\n" in path:
        try:
            raw = tomllib.loads(path)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("<text>", "<text>", f"not valid TOML: {exc}") from None
        return parse_config(raw, source="<text>")
    path = Path(path)
    if path.is_dir():
        raise ServoidError(f"config file {str(path)!r} is a directory; give the path of the configuration's .toml file")
    if not path.is_file():
        raise ServoidError(f"config file {str(path)!r} does not exist")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(str(path), "<file>", f"not valid TOML: {exc}") from None
    return parse_config(raw, source=str(path))
