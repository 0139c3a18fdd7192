"""The TOML configuration: one file describes plant, controller, reference, sensor,
simulation, identifier and log columns.  See ``docs/configuration.md`` for every key.

Every section is checked against the keys it allows; an unknown key, a missing
required key or a value that cannot be right raises :class:`~servoid.errors.ConfigError`
naming the key, the value and what is allowed.
"""

from __future__ import annotations

import math
import sys
from importlib import resources
from dataclasses import fields
from pathlib import Path

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from ..config import UNCERTAINTY, Config, IdentifierConfig
from ..control.pd import PDConfig
from ..derivatives.config import DifferentiatorConfig
from ..derivatives.registry import config_kinds
from ..control.reference import ConstantReference, Reference, SampledReference, SinesReference, paper_reference
from ..errors import ConfigError, ServoidError, did_you_mean
from ..estimators._validate import check_gain_keys, check_per_parameter
from ..estimators.change import ChangeConfig
from ..estimators.registry import METHODS as _REGISTRY
from ..estimators.registry import descriptions, method_names
from ..faults import FaultConfig
from ..models.physical import PhysicalMap
from ..models.plant import Plant
from ..sensing.encoder import SensorConfig
from ..simulation.closed_loop import SimulationConfig
from ..validators import SQUARE_LIMIT, cell_float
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
    "reference": {"kind", "value", "amplitudes", "frequencies", "offset", "name", "file", "time", "position", "velocity"},
    "sensor": {"resolution", "encoder_ppr", "noise_std", "seed", "quantizer", "phase"},
    "simulation": {"duration", "sample_time", "substeps", "change_time", "change_theta"},
    # and one gains table per registered method (added in _section: the registry is read when used)
    "identifier": {"method", "theta0", "initial_state", "differentiator", "tolerance", "uncertainty", "twins",
                   "change", "weights"},
    "log": set(LOG_COLUMNS) | set(LOG_OPTION_KEYS),
    "physical": {"gain", "inertia", "names", "inertia_value"},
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
        key = unknown[0]
        hint = did_you_mean(key, allowed)
        # a key of another section, written in this one ([simulation] initial_state is [plant]'s): it was named
        # unknown, with this section's keys only
        elsewhere = [f"[{other}]" for other, keys in _SECTIONS.items() if other != name and key in keys]
        moved = f"; {key!r} belongs in {' or '.join(elsewhere)}" if elsewhere and not hint else ""
        raise ConfigError(f"{name}.{key}", sec[key], f"unknown key{hint}{moved}; [{name}] allows {sorted(allowed)}")
    return sec


#: The largest magnitude of a parameter value (``plant.theta``, ``identifier.theta0``, ``simulation.change_theta``):
#: the default prior ``P0 = 1e4 theta0^2`` and the error's percent stay finite in double precision.  A theta0 of 1e308
#: overflowed there (numpy's RuntimeWarnings, then a misleading error); no model's parameter in any units is near it.
PARAMETER_LIMIT = SQUARE_LIMIT


def _number_list(key: str, value, *, length: int | None = None, limit: float | None = None,
                 why: str = "the prior P0 = 1e4 theta0^2", names: tuple | None = None) -> tuple:
    if not isinstance(value, (list, tuple)):
        raise ConfigError(key, value, "give a list of numbers")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(key, value, f"every entry must be a finite number (bad entry {v!r})")
        if limit is not None and abs(v) > limit:
            raise ConfigError(key, value, f"entry {v!r} is beyond +/-{limit:g}, where its square overflows double "
                                          f"precision ({why}); give the value in the record's units")
        out.append(float(v))
    if length is not None and len(out) != length:
        # a theta0 one entry short was told "give 5 values" only, not which parameter each value is
        each = (f", one per parameter {list(names)} in [plant] parameters' order (got {len(out)})"
                if names is not None else f" (got {len(out)})")
        raise ConfigError(key, value, f"give {length} values{each}")
    return tuple(out)


#: The keys of ``[reference] kind = "table"`` and their defaults (the CSV's column names).
_TABLE_KEYS = {"kind": None, "file": None, "time": "t", "position": "reference", "velocity": None}
#: (``velocity`` not given: the column ``reference_velocity`` where the file has one)


def _table_reference(sec: dict, base: Path | None) -> SampledReference:
    """``[reference] kind = "table"``: a recorded (or planned) reference, ``file`` a CSV with a header row, read at
    the columns ``time``, ``position`` and (optional) ``velocity``; a relative path is the config file's."""
    import csv

    extra = sorted(set(sec) - set(_TABLE_KEYS))
    if extra:
        raise ConfigError(f"reference.{extra[0]}", sec[extra[0]],
                          "a table reference takes file, time, position, velocity (the CSV's column names)")
    name = sec.get("file")
    if not isinstance(name, str) or not name:
        raise ConfigError("reference.file", name, "give the path of a CSV with a header row, e.g. file = \"moves.csv\" "
                          "(relative to the config file), columns t, reference and optionally reference_velocity")
    cols = {}
    for key in ("time", "position", "velocity"):
        v = sec.get(key, _TABLE_KEYS[key])
        if v is not None and (not isinstance(v, str) or not v):
            raise ConfigError(f"reference.{key}", v, "give the name of a column of reference.file")
        cols[key] = v
    path = Path(name)
    if not path.is_absolute() and base is not None:
        path = base / path
    if not path.is_file():
        raise ConfigError("reference.file", name, f"no such file ({str(path)!r}); give the path of the reference's "
                          "CSV, relative to the config file")
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader, rows, lines = csv.reader(fh), [], []
            for r in reader:
                if r and not r[0].lstrip().startswith("#"):
                    rows.append(r)
                    lines.append(reader.line_num)
    except (UnicodeDecodeError, csv.Error) as exc:
        # a spreadsheet's "Unicode Text" (UTF-16) export, or a workbook given as the table: it ended in Python's
        # UnicodeDecodeError traceback
        raise ConfigError("reference.file", name, f"{str(path)!r} is not UTF-8 CSV text ({exc}); save the table as "
                          "\"CSV UTF-8\" (comma-separated, a header row, then one row per sample)") from None
    if len(rows) < 3:
        raise ConfigError("reference.file", name, "the table needs a header row and at least two rows of samples")
    header = [h.strip() for h in rows[0]]
    if "velocity" not in sec and "reference_velocity" in header:
        cols["velocity"] = "reference_velocity"
    data = {}
    for key, col in cols.items():
        if col is None:
            continue
        if col not in header:
            raise ConfigError(f"reference.{key}", col, f"not a column of {str(path)!r}; its columns are {header}")
        j = header.index(col)
        out = np.empty(len(rows) - 1)
        for i, r in enumerate(rows[1:]):
            try:
                out[i] = cell_float(r[j])
            except (IndexError, ValueError):
                out[i] = np.nan
            if not math.isfinite(out[i]):
                raise ConfigError(f"reference.{key}", col, f"{str(path)!r} line {lines[i + 1]}: "
                                  f"{r[j] if j < len(r) else '<missing>'!r} is not a finite number; every sample of "
                                  "the table must be (a step's velocity is not logged: give 0 there, or leave the "
                                  "velocity column out)")
        data[key] = out
    t = data["time"]
    dt = np.diff(t)
    # two rows at one time are a jump (a step: the value before it, then after it; the reference takes the later
    # from that time on), a third is not
    bad = np.flatnonzero((dt < 0) | ((dt == 0) & np.concatenate(([False], dt[:-1] == 0))))
    if bad.size:
        raise ConfigError("reference.time", cols["time"], f"{str(path)!r} line {lines[bad[0] + 2]}: the time {t[bad[0] + 1]:g} "
                          f"does not follow {t[bad[0]]:g}; the table's times must increase (two rows at one time "
                          "are a step: the value before it and after it)")
    return SampledReference(t, data["position"], data.get("velocity"))


def _table_against_loop(ref: SampledReference, controller: PDConfig, sim: dict, sec: dict) -> None:
    """A table reference against the loop it drives: its velocity where the law feeds it forward, and its time span
    covering the simulation (``np.interp`` holds the end values: a short table was a set point held without a word);
    ``[simulation] duration`` not given is the table's."""
    if controller.reference_velocity and ref.velocities is None:
        raise ConfigError("reference.velocity", None, "the controller feeds the reference velocity forward "
                          "(controller.reference_velocity = true): name the table's velocity column (the profile "
                          "generator's; 0 at a step), or set controller.reference_velocity = false")
    if controller.reference_velocity:
        _table_velocity_scale(ref, sec)
    t = ref.t
    if t[0] > 1e-9 * max(1.0, abs(t[-1])):
        raise ConfigError("reference.time", sec.get("time", "t"), f"the table starts at {t[0]:g} s and the "
                          "simulation at 0: start the table at 0 (or before)")
    if "duration" not in sim:
        sim["duration"] = float(t[-1])
    else:
        d = sim["duration"]
        if isinstance(d, (int, float)) and not isinstance(d, bool) and d > t[-1] * (1 + 1e-9) + 1e-12:
            raise ConfigError("simulation.duration", d, f"the reference table ends at {t[-1]:g} s: give a duration "
                              f"of at most {t[-1]:g} s (or leave it out: the table's), or extend the table")


#: A table's velocity column between these times the rate of its position is taken as the position's velocity.
_TABLE_VELOCITY_SCALE = (0.5, 2.0)


def _table_velocity_scale(ref: SampledReference, sec: dict) -> None:
    """The table's velocity column against the rate of its position, which the law feeds forward: its integral
    between rows (the trapezoid) fitted to the position's change over them; a scale outside
    :data:`_TABLE_VELOCITY_SCALE` is refused (a profile's velocity in deg/s beside a position in rad was fed forward
    57.3 times too large, and ``simulate`` wrote the loop without a word).  A column of zeros (a set point's) is not
    checked."""
    dt = np.diff(ref.t)
    move = dt > 0                                    # two rows at one time are a step: no rate between them
    dp = np.diff(ref.values)[move]
    area = 0.5 * (ref.velocities[1:] + ref.velocities[:-1])[move] * dt[move]
    if not (dp @ dp > 0 and area @ area > 0):
        return
    k = float(area @ dp / (dp @ dp))
    lo, hi = _TABLE_VELOCITY_SCALE
    if lo <= k <= hi:
        return
    unit = next((f"; it looks {why}" for value, why in ((180 / math.pi, "in deg/s beside a position in rad"),
                                                         (30 / math.pi, "in rpm beside a position in rad"),
                                                         (-1.0, "of the opposite sign"))
                 if abs(k / value - 1) < 0.05), "")
    col = sec.get("velocity", "reference_velocity")
    raise ConfigError("reference.velocity", col, f"the table's velocity is {k:.3g} times the rate of its position "
                      f"(its integral between rows against the position's change){unit}; give it in position units "
                      "per second (pos/s) of the position column, or set controller.reference_velocity = false")


def _reference(sec: dict, base: Path | None = None) -> Reference | None:
    if not sec:
        return None
    kind = sec.get("kind")
    if kind == "table":
        return _table_reference(sec, base)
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
        extra = sorted(set(sec) - {"kind", "name"})
        if extra:
            # a preset is one of the paper's references as printed: amplitudes = [2.0] beside name = "xd2" was
            # ignored without a word
            raise ConfigError(f"reference.{extra[0]}", sec[extra[0]], "a preset reference takes only 'name' (the "
                              "paper's xd0..xd4 as printed); for other amplitudes or frequencies use kind = 'sines'")
        name = sec.get("name")
        if not isinstance(name, str) or name not in {f"xd{i}" for i in range(5)}:
            raise ConfigError("reference.name", name, "use one of the paper's references xd0, xd1, xd2, xd3, xd4 (57)")
        return paper_reference(int(name[2]))
    unknown = "" if kind is None else f"unknown kind{did_you_mean(kind, ('constant', 'sines', 'preset', 'table'))}; "
    raise ConfigError("reference.kind", kind, f"{unknown}use 'constant' (with value), 'sines' (amplitudes, frequencies, offset), "
                      "'preset' (name = 'xd0'..'xd4') or 'table' (file = a CSV of the reference: moves, steps)")


def _sines_below_nyquist(reference: SinesReference, h: float, given: bool) -> None:
    """A reference sine at or above the sampled loop's Nyquist frequency ``pi / h`` is an alias in every sample the
    loop takes (2000 and 7000 rad/s, Hz times 1000 or rad/s mistyped, were simulated at 1 kHz without a word)."""
    w = max(float(v) for v in reference.frequencies)
    nyquist = math.pi / h
    if w >= nyquist:
        where = "[simulation] sample_time" if given else "[simulation] sample_time's default"
        raise ConfigError("reference.frequencies", list(reference.frequencies),
                          f"{w:g} rad/s is at or above the loop's Nyquist frequency pi / sample_time = {nyquist:.5g} "
                          f"rad/s ({where} {h:g} s): the sampled loop sees only an alias of it; frequencies are in "
                          "rad/s (2 pi f for f in Hz), of a motion the loop can follow (well below its bandwidth)")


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
        raise ConfigError(f"identifier.{name}.{bad[0]}", sec[bad[0]],
                          f"unknown key{did_you_mean(bad[0], allowed)}; allowed keys: {sorted(allowed)}")
    return _build(cls, f"identifier.{name}", sec)


#: The largest integer a key takes: a float's range (TOML reads any integer; ``kp = 1`` followed by 400 zeros ended in
#: Python's ``OverflowError: int too large to convert to float``).
_FLOAT_MAX = float.fromhex("0x1.fffffffffffffp+1023")
#: tomllib's own ``ValueError`` (not a TOMLDecodeError) for an integer literal past Python's digit limit
_LONG_INTEGER = "an integer of more than 4300 digits, beyond double precision (about 1.8e308), which no key takes"


def _huge_integers(table: dict, where: str = "") -> None:
    """Refuse an integer beyond the float range anywhere in ``table``, naming its key (nested tables, lists)."""
    for key, value in table.items():
        name = f"{where}{key}"
        stack = [value]
        while stack:
            v = stack.pop()
            if isinstance(v, dict):
                _huge_integers(v, f"{name}.")
            elif isinstance(v, (list, tuple)):
                stack.extend(v)
            elif isinstance(v, int) and not isinstance(v, bool) and abs(v) > _FLOAT_MAX:
                raise ConfigError(name, value, f"an integer of {len(str(abs(v)))} digits, beyond double precision "
                                               "(about 1.8e308), which no key takes: check the value")


def parse_config(raw: dict, *, source: str = "<memory>") -> Config:
    """Build a :class:`Config` from a parsed TOML table."""
    if not isinstance(raw, dict):
        raise ConfigError("<root>", raw, "the configuration must be a TOML table")
    _huge_integers(raw)
    unknown = sorted(set(raw) - set(_SECTIONS))
    if unknown:
        raise ConfigError(unknown[0], raw[unknown[0]],
                          f"unknown section{did_you_mean(unknown[0], _SECTIONS)}; allowed sections: {sorted(_SECTIONS)}")

    p = _section(raw, "plant")
    for k in ("parameters", "regressor"):
        if k not in p:
            raise ConfigError(f"plant.{k}", None, "required: the parameter names and one regressor term per parameter")
    for k in ("parameters", "regressor"):
        if not isinstance(p[k], list):
            # the key that is not a list (a regressor written as one string was reported as plant.parameters)
            raise ConfigError(f"plant.{k}", p[k], "parameters and regressor must be lists of strings, e.g. "
                              "parameters = [\"a\", \"b\"], regressor = [\"-velocity\", \"input\"]")
    # theta's length is the Plant's to check, after the parameters and the regressor agree with each other
    theta = _number_list("plant.theta", p["theta"], limit=PARAMETER_LIMIT) if "theta" in p else None
    # a start of 1e308 rad made simulate say the loop diverged and to choose stabilising gains
    x0 = _number_list("plant.initial_state", p.get("initial_state", [0.0, 0.0]), length=2, limit=SQUARE_LIMIT,
                      why="the loop's energy and the RK4 stages")
    plant = Plant(tuple(p["parameters"]), tuple(p["regressor"]), theta, x0)

    c = _section(raw, "controller")
    for k in ("kp", "kd"):
        if k not in c:
            raise ConfigError(f"controller.{k}", None, "required: the PD gains kp and kd")
    controller = _build(PDConfig, "controller", c)
    base = Path(source).parent if source not in ("<memory>", "") and Path(source).exists() else None
    reference = _reference(_section(raw, "reference"), base)
    if isinstance(reference, SampledReference) and base is not None and not Path(raw["reference"]["file"]).is_absolute():
        # the table's path as read (a copy of raw): sweep, tune and the twins parse copies of raw without the config
        # file's folder, which found no "ref.csv" there, and tune's written config is read from another folder
        raw = {**raw, "reference": {**raw["reference"], "file": str((base / raw["reference"]["file"]).resolve())}}
    sensor = _build(SensorConfig, "sensor", _section(raw, "sensor"))
    sim = dict(_section(raw, "simulation"))
    if isinstance(reference, SampledReference):
        _table_against_loop(reference, controller, sim, _section(raw, "reference"))
    if "change_theta" in sim:
        sim["change_theta"] = _number_list("simulation.change_theta", sim["change_theta"], length=plant.size,
                                           limit=PARAMETER_LIMIT, names=plant.parameters)
    simulation = _build(SimulationConfig, "simulation", sim)
    if isinstance(reference, SinesReference) and reference.frequencies:
        _sines_below_nyquist(reference, simulation.sample_time, "sample_time" in sim)

    i = dict(_section(raw, "identifier"))
    method = i.pop("method", "proposed")
    if not isinstance(method, str) or method not in _REGISTRY:
        raise ConfigError("identifier.method", method, f"unknown method{did_you_mean(method, _REGISTRY)}; use one of "
                          f"{list(_REGISTRY)}")
    theta0 = (_number_list("identifier.theta0", i.pop("theta0"), length=plant.size, limit=PARAMETER_LIMIT,
                           names=plant.parameters)
              if "theta0" in i else None)
    w0 = (_number_list("identifier.initial_state", i.pop("initial_state"), length=2, limit=SQUARE_LIMIT,
                       why="the loop's energy and the RK4 stages") if "initial_state" in i else None)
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
            # every method's table, the one run or not: a misspelt key of another method's table was ignored until
            # that method ran (a sweep's or tune's later cell)
            check_gain_keys(f"identifier.{name}", sec, _REGISTRY[name].config)
            # the lists of one value per parameter (P0, Q, gamma), against this plant, named by the table given
            check_per_parameter(f"identifier.{name}", sec, _REGISTRY[name].config, plant.parameters)
            # and its values, as the run builds them (the keys given; the rest the run derives): mu1 = -1 or
            # lam = nan loaded and was refused only when that method ran (a sweep's later cell, or never)
            _build(_REGISTRY[name].config, f"identifier.{name}", sec)
    identifier = IdentifierConfig(method, theta0, w0, diff, gains, float(tol), unc, twins, change, weights)

    log = LogOptions.from_section(_section(raw, "log"), base)
    phys = _section(raw, "physical")
    physical = None
    if "physical" in raw:  # an empty [physical] (its keys forgotten, or commented out) was ignored without a word
        if "gain" not in phys and "inertia_value" not in phys:
            raise ConfigError("physical.gain", None, "required: the drive gain (force or torque per unit input), or "
                              "inertia_value where the inertia is the number you know")
        physical = _build(PhysicalMap, "physical", phys)
        bad = sorted(set(physical.names) - set(plant.parameters))
        if bad:
            raise ConfigError(f"physical.names.{bad[0]}", physical.names[bad[0]],
                              f"not a plant parameter; parameters are {list(plant.parameters)}")
        physical.check_names(plant.parameters, plant.phi)

    faults = _build(FaultConfig, "faults", _section(raw, "faults")) if "faults" in raw else None

    return Config(plant, controller, reference, sensor, simulation, identifier, log, raw, source, physical, faults)


def load_config(path) -> Config:
    """Read and validate a configuration: a TOML file's path, a TOML text (a string that holds a newline, e.g. a
    notebook's triple-quoted string), or a dict of its tables as ``tomllib`` gives them (copied, not kept).  A
    :class:`Config` is returned as it is; anything else is a TypeError."""
    if isinstance(path, Config):
        return path
    if not isinstance(path, (str, dict)) and not hasattr(path, "__fspath__"):
        raise TypeError(f"load_config: give a TOML file's path (str or os.PathLike), a TOML text or a dict of its "
                        f"tables, got {type(path).__name__}")
    if isinstance(path, dict):
        import copy

        return parse_config(copy.deepcopy(path), source="<dict>")
    if isinstance(path, str) and "\n" in path:
        try:
            raw = tomllib.loads(path)
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError("<text>", "<text>", f"not valid TOML: {exc}") from None
        except ValueError as exc:
            raise ConfigError("<text>", "<text>", f"{_LONG_INTEGER} ({exc})") from None
        return parse_config(raw, source="<text>")
    path = Path(path)
    if path.is_dir():
        raise ServoidError(f"config file {str(path)!r} is a directory; give the path of the configuration's .toml file")
    if not path.is_file():
        # the command line takes an example's name where it takes a path; load_config takes the path
        shipped = resources.files("servoid") / "examples" / f"{path.name.removesuffix('.toml')}.toml"
        hint = (f"; for the shipped example, load_config(servoid.example_path({path.name.removesuffix('.toml')!r}))"
                if len(path.parts) == 1 and shipped.is_file() else "")
        raise ServoidError(f"config file {str(path)!r} does not exist{hint}")
    try:
        raw = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        suffixes = [x.lower() for x in path.suffixes]
        # the log given where the configuration belongs (servoid identify -c log.csv config.toml) read "Expected '='
        # after a key in a key/value pair"
        mixed = ("; this looks like a log, not a configuration: give the configuration's .toml file with -c CONFIG "
                 "and the log as the first argument (servoid identify LOG -c CONFIG)"
                 if set(suffixes) & {".csv", ".tsv", ".txt", ".dat", ".gz", ".mat", ".parquet", ".pq"} else "")
        raise ConfigError(str(path), "<file>", f"not valid TOML: {exc}{mixed}") from None
    except ValueError as exc:
        raise ConfigError(str(path), "<file>", f"{_LONG_INTEGER} ({exc})") from None
    return parse_config(raw, source=str(path))
