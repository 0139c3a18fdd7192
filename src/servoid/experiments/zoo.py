"""The plant zoo: randomized plants that no example holds, every method with its defaults.

A user brings a machine servoid has never seen.  The zoo draws such machines, reproducibly
from a seed: a plant family (terms and parameter ranges below), its true parameters, a PD
loop designed for a drawn closed-loop bandwidth and damping, a reference of 2-4 sines inside
that bandwidth, an encoder with noise, and initial estimates off by up to 50 % with random
signs.  Each plant is simulated once; every method then identifies the same record with its
**defaults** (the configuration has no gain section, only what a user would write: plant,
controller, theta0), beside two oracles on the same record:

* ``<method> (exact derivatives)``: the proposed method fed the simulated velocity and
  acceleration, the *attainable* accuracy of the estimation-model method;
* ``LS on exact signals``: least squares of the true acceleration on the true regressor,
  what the record can tell.

Words of the summary: *success* = worst |final error| <= 1 %; *attainable* = the exact-derivative
oracle of the proposed method succeeds; *silent failure* = worst error > 1 % and no warning;
*coverage* = share of (plant, parameter) pairs of the successful runs whose true value lies in the
estimate +/- 1.96 std.

Families (``FAMILIES``; ranges are uniform unless marked log-uniform; ``+-[lo, hi]`` draws the
magnitude in ``[lo, hi]`` and a random sign):

=====================  ==========================================================================
``servo-gravity``      ``-a v - c sin x + beta + b u``; a [0.1, 3], b [10, 200] log, c [1, 30], beta +-[0.3, 2]
``joint-sharp-coulomb`` ``-a v - fc tanh(100 v) + beta + b u``; a [0.1, 2], fc [0.5, 5], beta +-[0.3, 2], b [10, 200] log
``mass-spring-coulomb`` ``-k x - a v - fc tanh(20 v) + b u``; k [5, 100], a [0.2, 3], fc [0.2, 3], b [5, 100] log
``duffing``            ``-k x - k3 x^3 - a v + b u``; k [2, 50], k3 [1, 30], a [0.2, 3], b [5, 100] log
``unbalanced-joint``   ``-a v - c1 sin x - c2 cos x - fc atan(30 v) + b u``: gravity ``c sin(x + phi0)`` with
                       c [2, 30], phi0 +-[0.2, 1.2] rad; a [0.1, 2], fc [0.3, 3], b [10, 200] log (5 parameters)
``robot-joint``        ``-a v - fc tanh(50 v) - c1 sin x - c2 cos x + beta + b u`` (6 parameters), ranges as above
``linear-stage``       metres: ``-a v - fc tanh(1000 v) + beta + b u``; a [1, 30], fc [0.05, 1], beta +-[0.05, 0.5],
                       b [50, 2000] log; linear encoder 0.5-5 um, strokes 2-10 cm
=====================  ==========================================================================

Loops: natural frequency ``wn`` in [4, 25] rad/s (log), damping ``zeta`` in [0.4, 1] (``damping``, ``servoid zoo
--damping``: lightly damped loops, e.g. 0.02-0.3, are outside the default draw); the PD law reads the exact
velocity (the paper's idealisation; ``servoid zoo --velocity-source difference``: the encoder differentiated, as a
drive does);
``kp = (wn^2 - k_lin) / b``, ``kd = (2 zeta wn - a) / b`` from the plant's linear stiffness and
damping (kp at least ``0.2 wn^2 / b``, kd at least 0).  References: 2-4 sines, frequencies in
[0.05, 0.5] wn, total amplitude 0.5-2 rad (rotary) or 2-10 cm (stage).  Encoders: 500-10000
pulses per revolution (log), additive noise 0-0.3 quantization steps.  20-30 s at 1 kHz.
"""

from __future__ import annotations

import copy
import math
import time
from contextlib import closing
from dataclasses import dataclass, field

import numpy as np

from ..api import identify, simulate
from ..control.pd import VELOCITY_SOURCES
from ..atomic import atomic_paths, atomic_write_json, atomic_write_text
from ..errors import ServoidError
from ..estimators.registry import METHODS, display_label
from ..io.config import parse_config
from ..parallel import parallel_map
from ..tables import Table

__all__ = ["FAMILIES", "Family", "ZooPlant", "draw_plants", "run_zoo", "ZooResult", "ORACLE_EXACT", "ORACLE_LS",
           "SUCCESS_PERCENT"]

#: Worst |final error| (percent) that counts as success.
SUCCESS_PERCENT = 1.0
#: Names of the two oracles in the results.
ORACLE_EXACT = "proposed (exact derivatives)"
ORACLE_LS = "LS on exact signals"


@dataclass(frozen=True)
class Family:
    """A plant family: its parameters, regressor terms, and a sampler of true values.

    ``ranges`` maps a parameter to ``(lo, hi, kind)`` with kind ``"u"`` (uniform), ``"log"``
    (log-uniform) or ``"pm"`` (magnitude uniform in ``[lo, hi]``, random sign).  ``gravity``
    (when set) names the parameters ``(c1, c2)`` drawn as ``c sin(x + phi0)`` instead.
    ``unit``: ``"rad"`` (rotary, encoder in pulses per revolution) or ``"m"`` (linear stage).
    """

    name: str
    parameters: tuple
    regressor: tuple
    ranges: dict
    gravity: tuple | None = None
    unit: str = "rad"

    def draw_theta(self, rng: np.random.Generator) -> np.ndarray:
        theta = {}
        for p in self.parameters:
            if self.gravity and p in self.gravity:
                continue
            lo, hi, kind = self.ranges[p]
            if kind == "log":
                theta[p] = float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
            elif kind == "pm":
                theta[p] = float(rng.choice((-1.0, 1.0)) * rng.uniform(lo, hi))
            else:
                theta[p] = float(rng.uniform(lo, hi))
        if self.gravity:
            c = rng.uniform(*self.ranges["c"][:2])
            phi0 = rng.choice((-1.0, 1.0)) * rng.uniform(*self.ranges["phi0"][:2])
            # c sin(x + phi0) = c cos(phi0) sin x + c sin(phi0) cos x
            theta[self.gravity[0]] = float(c * math.cos(phi0))
            theta[self.gravity[1]] = float(c * math.sin(phi0))
        return np.array([theta[p] for p in self.parameters])


_B_ROT = (10.0, 200.0, "log")
_GRAV = {"c": (2.0, 30.0, "u"), "phi0": (0.2, 1.2, "pm")}

#: The zoo's plant families (documented in the module docstring).
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("servo-gravity", ("a", "b", "c", "beta"), ("-velocity", "input", "-sin(position)", "1"),
           {"a": (0.1, 3.0, "u"), "b": _B_ROT, "c": (1.0, 30.0, "u"), "beta": (0.3, 2.0, "pm")}),
    Family("joint-sharp-coulomb", ("a", "fc", "beta", "b"), ("-velocity", "-tanh(100*velocity)", "1", "input"),
           {"a": (0.1, 2.0, "u"), "fc": (0.5, 5.0, "u"), "beta": (0.3, 2.0, "pm"), "b": _B_ROT}),
    Family("mass-spring-coulomb", ("k", "a", "fc", "b"), ("-position", "-velocity", "-tanh(20*velocity)", "input"),
           {"k": (5.0, 100.0, "u"), "a": (0.2, 3.0, "u"), "fc": (0.2, 3.0, "u"), "b": (5.0, 100.0, "log")}),
    Family("duffing", ("k", "k3", "a", "b"), ("-position", "-position^3", "-velocity", "input"),
           {"k": (2.0, 50.0, "u"), "k3": (1.0, 30.0, "u"), "a": (0.2, 3.0, "u"), "b": (5.0, 100.0, "log")}),
    Family("unbalanced-joint", ("a", "c1", "c2", "fc", "b"),
           ("-velocity", "-sin(position)", "-cos(position)", "-atan(30*velocity)", "input"),
           {"a": (0.1, 2.0, "u"), "fc": (0.3, 3.0, "u"), "b": _B_ROT, **_GRAV}, gravity=("c1", "c2")),
    Family("robot-joint", ("a", "fc", "c1", "c2", "beta", "b"),
           ("-velocity", "-tanh(50*velocity)", "-sin(position)", "-cos(position)", "1", "input"),
           {"a": (0.1, 2.0, "u"), "fc": (0.3, 3.0, "u"), "beta": (0.3, 2.0, "pm"), "b": _B_ROT, **_GRAV},
           gravity=("c1", "c2")),
    Family("linear-stage", ("a", "fc", "beta", "b"), ("-velocity", "-tanh(1000*velocity)", "1", "input"),
           {"a": (1.0, 30.0, "u"), "fc": (0.05, 1.0, "u"), "beta": (0.05, 0.5, "pm"), "b": (50.0, 2000.0, "log")},
           unit="m"),
)}


def _linear_part(family: Family, theta: np.ndarray) -> tuple[float, float, float]:
    """``(k_lin, a_lin, b)``: stiffness, damping and input gain of the plant's linear terms at rest."""
    k = a = b = 0.0
    for th, term in zip(theta, family.regressor):
        t = term.replace(" ", "")
        if t == "-position" or t == "-sin(position)":
            k += th
        elif t == "-velocity":
            a += th
        elif t == "input":
            b += th
    return k, a, b


@dataclass(frozen=True)
class ZooPlant:
    """One drawn plant: its name, family and the configuration table that simulates and identifies it."""

    name: str
    family: str
    raw: dict
    wn: float
    zeta: float


def draw_plants(n: int, seed: int, *, families=None, duration: tuple = (20.0, 30.0),
                damping: tuple = (0.4, 1.0), velocity_source: str | None = None) -> list[ZooPlant]:
    """``n`` plants, cycling through ``families`` (all by default), reproducible from ``seed``.

    Plant ``i`` uses its own generator ``SeedSequence(seed).spawn(n)[i]``, so plant ``i`` is the
    same whatever ``n`` is.  ``damping`` is the range the loops' damping ratio is drawn from (the kd that would
    give it, at least 0: a plant whose own friction damps more keeps that); another range changes only the gains.
    ``velocity_source`` is the velocity the loops' PD law reads (``[controller] velocity_source``; None: the
    default, the exact state, the paper's idealisation); every draw is the same whatever it is.
    """
    if velocity_source is not None and velocity_source not in VELOCITY_SOURCES:
        raise ServoidError(f"velocity_source = {velocity_source!r}: use one of {list(VELOCITY_SOURCES)} (the velocity "
                           "the loops' PD law reads)")
    lo_zeta, hi_zeta = (float(v) for v in damping)
    if not 0.0 <= lo_zeta <= hi_zeta:
        raise ServoidError(f"damping = {damping!r}: give 0 <= lo <= hi (the loops' damping ratio; default 0.4, 1)")
    names = list(families or FAMILIES)
    bad = [f for f in names if f not in FAMILIES]
    if bad:
        raise ServoidError(f"zoo family {bad[0]!r} is unknown; use some of {list(FAMILIES)}")
    children = np.random.SeedSequence(seed).spawn(n)
    out = []
    for i in range(n):
        rng = np.random.default_rng(children[i])
        fam = FAMILIES[names[i % len(names)]]
        theta = fam.draw_theta(rng)
        wn = float(math.exp(rng.uniform(math.log(4.0), math.log(25.0))))
        # the same draw for any range (the default's own number, bit for bit; another range maps it linearly)
        u = float(rng.uniform(0.4, 1.0))
        zeta = u if (lo_zeta, hi_zeta) == (0.4, 1.0) else lo_zeta + (hi_zeta - lo_zeta) * (u - 0.4) / 0.6
        k_lin, a_lin, b = _linear_part(fam, theta)
        kp = max(wn * wn - k_lin, 0.2 * wn * wn) / b
        kd = max(2.0 * zeta * wn - a_lin, 0.0) / b
        ns = int(rng.integers(2, 5))
        freqs = np.sort(rng.uniform(0.05, 0.5, ns)) * wn
        share = rng.dirichlet(np.ones(ns))
        if fam.unit == "m":
            total = rng.uniform(0.02, 0.10)
            sensor = {"resolution": float(rng.uniform(0.5e-6, 5e-6))}
            step = sensor["resolution"]
        else:
            total = rng.uniform(0.5, 2.0)
            ppr = int(round(math.exp(rng.uniform(math.log(500), math.log(10000)))))
            sensor = {"encoder_ppr": ppr}
            step = 2.0 * math.pi / ppr
        sensor["noise_std"] = float(rng.uniform(0.0, 0.3) * step)
        sensor["seed"] = int(rng.integers(0, 2**31 - 1))
        off = rng.uniform(0.1, 0.5, theta.size) * rng.choice((-1.0, 1.0), theta.size)
        theta0 = theta * (1.0 + off)
        raw = {
            "plant": {"parameters": list(fam.parameters), "regressor": list(fam.regressor),
                      "theta": [float(v) for v in theta]},
            "controller": {"kp": float(kp), "kd": float(kd), "reference_velocity": True,
                           **({"velocity_source": velocity_source} if velocity_source else {})},
            "reference": {"kind": "sines", "amplitudes": [float(v) for v in total * share],
                          "frequencies": [float(v) for v in freqs]},
            "sensor": sensor,
            "simulation": {"duration": float(round(rng.uniform(*duration), 3)), "sample_time": 0.001},
            "identifier": {"theta0": [float(v) for v in theta0]},
        }
        out.append(ZooPlant(f"{fam.name}-{i:03d}", fam.name, raw, wn, zeta))
    return out


def ls_exact(log, config) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of the true acceleration on the true regressor (the record's information).

    Returns the estimate and its standard deviations (residual variance times the diagonal of
    the inverse normal matrix).
    """
    phi = config.plant.phi(log.true_position, log.true_velocity, log.input)
    y = log.true_acceleration
    theta, *_ = np.linalg.lstsq(phi, y, rcond=None)
    r = y - phi @ theta
    dof = max(len(y) - theta.size, 1)
    cov = np.linalg.pinv(phi.T @ phi) * float(r @ r) / dof
    return theta, np.sqrt(np.maximum(np.diag(cov), 0.0))


@dataclass
class ZooRow:
    """One (plant, method) outcome."""

    plant: str
    family: str
    method: str
    worst_percent: float
    error_percent: list
    std: list | None
    covered: list | None
    warnings: list
    raised: str = ""
    seconds: float = 0.0

    @property
    def success(self) -> bool:
        return not self.raised and self.worst_percent <= SUCCESS_PERCENT

    @property
    def warned(self) -> bool:
        return bool(self.raised or self.warnings)

    @property
    def silent_failure(self) -> bool:
        return not self.success and not self.warned


def _row(plant, method, truth, theta, std, warnings, seconds, raised=""):
    if raised:
        return ZooRow(plant.name, plant.family, method, float("inf"), [], None, None, [], raised, seconds)
    err = 100.0 * (np.asarray(theta) - truth) / np.abs(truth)
    worst = float(np.max(np.abs(err))) if np.all(np.isfinite(err)) else float("inf")
    covered = None
    if std is not None and np.all(np.isfinite(std)):
        covered = [bool(c) for c in (np.abs(np.asarray(theta) - truth) <= 1.96 * np.asarray(std))]
    return ZooRow(plant.name, plant.family, method, worst, [float(e) for e in err],
                  None if std is None else [float(s) for s in std], covered, list(warnings), "", seconds)


#: How the identifications of a zoo run see the reference (``servoid zoo --reference``): ``"named"``, the drawn
#: sines in ``[reference]`` as the plant's configuration has them; ``"recorded"``, no ``[reference]``, as a user
#: identifies a log whose reference is one of its columns (the defaults then read the logged sines,
#: :func:`servoid.identification.recorded_reference`).
REFERENCE_MODES = ("named", "recorded")


def run_plant(args) -> list[ZooRow]:
    """Simulate one plant and identify it with every method and both oracles; ``args`` is ``(plant, methods)`` or
    ``(plant, methods, reference)`` (:data:`REFERENCE_MODES`)."""
    plant, methods, reference = (*args, "named")[:3]
    cfg = parse_config(copy.deepcopy(plant.raw))
    log = simulate(cfg)
    if reference == "recorded":
        # simulated with its sines, identified as a log whose reference is a column
        cfg = parse_config({k: copy.deepcopy(v) for k, v in plant.raw.items() if k != "reference"})
    truth = np.array(cfg.plant.theta)
    rows = []
    # the batch LS first: the on-line methods' comparison reads it from the memo, and its row keeps its own time
    for method in sorted(methods, key=lambda m: m != "batch-ls"):
        t0 = time.perf_counter()
        try:
            res = identify(log, cfg, method)
        except Exception as exc:  # noqa: BLE001 - a raise on a zoo plant is a result to report
            rows.append(_row(plant, method, truth, None, None, [], time.perf_counter() - t0,
                             raised=f"{type(exc).__name__}: {exc}"))
            continue
        rows.append(_row(plant, method, truth, res.theta, res.std, res.warnings, time.perf_counter() - t0))
    rows.sort(key=lambda r: list(methods).index(r.method))
    raw = {k: copy.deepcopy(v) for k, v in plant.raw.items() if not (reference == "recorded" and k == "reference")}
    raw["identifier"]["differentiator"] = {"kind": "exact"}
    t0 = time.perf_counter()
    try:
        res = identify(log, parse_config(raw), "proposed")
        rows.append(_row(plant, ORACLE_EXACT, truth, res.theta, res.std, res.warnings, time.perf_counter() - t0))
    except Exception as exc:  # noqa: BLE001
        rows.append(_row(plant, ORACLE_EXACT, truth, None, None, [], time.perf_counter() - t0,
                         raised=f"{type(exc).__name__}: {exc}"))
    t0 = time.perf_counter()
    theta, std = ls_exact(log, cfg)
    # no std: on a noise-free record it is round-off, and its coverage would mean nothing
    rows.append(_row(plant, ORACLE_LS, truth, theta, None, [], time.perf_counter() - t0))
    return rows


@dataclass
class ZooResult:
    """Rows of a zoo run, its plants and settings; ``summary()`` is the table of the issue."""

    seed: int
    plants: list
    methods: tuple
    rows: list
    seconds: float = 0.0
    settings: dict = field(default_factory=dict)

    def __repr__(self) -> str:
        # a notebook's echo (run_zoo(...)): what ran, not every plant's configuration and every row's lists
        raised, n = sum(bool(r.raised) for r in self.rows), len(self.plants)
        return (f"<ZooResult: seed {self.seed}, {n} plant{'' if n == 1 else 's'}, methods {', '.join(self.methods)} and the "
                f"oracles; {len(self.rows)} rows, {raised} raised, {self.seconds:.1f} s; .summary() shows it>")

    def by_method(self) -> dict:
        out = {}
        for r in self.rows:
            out.setdefault(r.method, []).append(r)
        return out

    def attainable(self) -> set:
        return {r.plant for r in self.rows if r.method == ORACLE_EXACT and r.success}

    def summary(self) -> Table:
        att = self.attainable()
        body = []
        for method, rows in self.by_method().items():
            n = len(rows)
            succ = [r for r in rows if r.success]
            on_att = [r for r in rows if r.plant in att]
            worst = np.array([r.worst_percent for r in rows])
            pairs = [c for r in succ if r.covered is not None for c in r.covered]
            body.append([
                display_label(method, method), n,
                100.0 * len(succ) / n,
                100.0 * sum(r.success for r in on_att) / len(on_att) if on_att else float("nan"),
                float(np.median(worst)),
                100.0 * sum(r.silent_failure for r in rows) / n,
                sum(bool(r.raised) for r in rows),
                100.0 * sum(r.warned for r in rows) / n,
                100.0 * sum(pairs) / len(pairs) if pairs else float("nan"),
            ])
        return Table("zoo", f"Plant zoo, seed {self.seed}: {len(self.plants)} plants, every method with its defaults",
                     ["method", "plants", "success %", "success on attainable %", "median worst error %",
                      "silent failures %", "raised", "warned %", "95 % coverage (successes) %"], body,
                     note=f"success: worst final error <= {SUCCESS_PERCENT:g} %; attainable: {ORACLE_EXACT} succeeds "
                          f"({len(att)} of {len(self.plants)} plants); silent failure: > {SUCCESS_PERCENT:g} % off "
                          "with no warning; coverage: true value inside estimate +/- 1.96 std, over the (plant, "
                          "parameter) pairs of successful runs that report a std.")

    def family_table(self) -> Table:
        fams = sorted({r.family for r in self.rows})
        body = []
        for method, rows in self.by_method().items():
            cells = []
            for f in fams:
                w = [r.worst_percent for r in rows if r.family == f]
                cells.append(float(np.median(w)) if w else float("nan"))
            body.append([display_label(method, method), *cells])
        return Table("zoo-families", f"Plant zoo, seed {self.seed}: median worst error (%) per family",
                     ["method", *fams], body)

    def to_records(self) -> list[dict]:
        return [dict(plant=r.plant, family=r.family, method=r.method, worst_percent=r.worst_percent,
                     success=r.success, warned=r.warned, silent_failure=r.silent_failure, raised=r.raised,
                     warnings=r.warnings, error_percent=r.error_percent, std=r.std, covered=r.covered,
                     seconds=r.seconds) for r in self.rows]

    def plot(self, path=None):
        """Error distribution per method; delegates to :mod:`servoid.plotting`."""
        from ..plotting.zoo import plot_zoo

        return plot_zoo(self, path)


#: Methods a zoo run uses by default: every method servoid knows but ``proposed-corrected``, which is what
#: ``proposed`` runs on a zoo plant (no derivative source named: ``kind = "auto"``); ``--methods`` adds it.
DEFAULT_METHODS = tuple(m for m in METHODS if m != "proposed-corrected")


def run_zoo(*, plants: int = 48, seed: int = 2, methods=None, cores: int | None = None, dask: str | None = None,
            families=None, duration: tuple = (20.0, 30.0), damping: tuple = (0.4, 1.0),
            velocity_source: str | None = None, reference: str = "named", progress=None) -> ZooResult:
    """Draw ``plants`` plants from ``seed`` (:func:`draw_plants`) and run every method and both oracles on each;
    ``reference``: how the identifications see the reference (:data:`REFERENCE_MODES`)."""
    if reference not in REFERENCE_MODES:
        raise ServoidError(f"zoo reference {reference!r} is unknown; use one of {list(REFERENCE_MODES)}")
    # a method named twice ran twice, and the summary counted it on twice the plants ("plants 2" for a 1-plant zoo)
    methods = tuple(dict.fromkeys(methods or DEFAULT_METHODS))
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise ServoidError(f"zoo method {bad[0]!r} is unknown; use some of {list(METHODS)}")
    drawn = draw_plants(plants, seed, families=families, duration=duration, damping=damping,
                        velocity_source=velocity_source)
    jobs = [(p, methods, reference) for p in drawn]
    t0 = time.perf_counter()
    rows = []
    with closing(parallel_map(run_plant, jobs, cores=cores, dask=dask, purpose="zoo --dask")) as results:
        for part in results:
            rows.extend(part)
            if progress:
                progress()
    order = {p.name: i for i, p in enumerate(drawn)}
    rows.sort(key=lambda r: order[r.plant])
    return ZooResult(seed, drawn, methods, rows, time.perf_counter() - t0,
                     {"plants": plants, "duration": list(duration), "damping": list(damping),
                      "velocity_source": velocity_source or "state", "reference": reference,
                      "families": list(families or FAMILIES)})


#: Files a zoo run writes into its output folder.
ZOO_FILES = ("summary.md", "summary.csv", "zoo.csv", "zoo.json", "plants.json", "zoo.png")


def write_zoo(result: ZooResult, out) -> list:
    """Write the summary (Markdown, CSV), every (plant, method) row (CSV, JSON), the plants'
    configurations and the error-distribution figure into ``out``: every file or none
    (:class:`~servoid.atomic.atomic_paths`; an interrupt while the figure was drawn left the other five, which
    ``servoid zoo`` without ``--force`` then refused to overwrite)."""
    import csv
    import io
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary, fams = result.summary(), result.family_table()
    recs = result.to_records()
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["plant", "family", "method", "worst_percent", "success", "warned", "silent_failure", "raised",
                "warnings", "error_percent", "std"])
    for r in recs:
        w.writerow([r["plant"], r["family"], r["method"], r["worst_percent"], r["success"], r["warned"],
                    r["silent_failure"], r["raised"], " | ".join(r["warnings"]),
                    " ".join(f"{e:.6g}" for e in r["error_percent"]),
                    "" if r["std"] is None else " ".join(f"{s:.6g}" for s in r["std"])])
    with atomic_paths([out / f for f in ZOO_FILES]) as tmps:
        tmp = dict(zip(ZOO_FILES, tmps))
        atomic_write_text(tmp["summary.md"], summary.to_markdown() + "\n\n" + fams.to_markdown() + "\n")
        atomic_write_text(tmp["summary.csv"], summary.to_csv())
        atomic_write_text(tmp["zoo.csv"], buf.getvalue())
        atomic_write_json(tmp["zoo.json"], {"seed": result.seed, "settings": result.settings,
                                            "seconds": result.seconds, "rows": recs},
                          indent=1, newline=False, default=float)
        atomic_write_json(tmp["plants.json"], [{"name": p.name, "family": p.family, "wn": p.wn, "zeta": p.zeta,
                                                "config": p.raw} for p in result.plants], indent=1, newline=False)
        from ..plotting.figures import save_figure

        save_figure(result.plot(), tmp["zoo.png"], format="png")       # a temporary file: no suffix to read
    return [out / f for f in ZOO_FILES]
