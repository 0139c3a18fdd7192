"""servoid from a notebook, with a plant of the user's own (a pendulum joint with gravity, viscous and Coulomb
friction, five parameters, built from a dict) and a logger's arrays: building the Log, comparing results, the
docstrings' parameters against the signatures."""

from __future__ import annotations

import numpy as np
import pytest

import servoid

RAW = {
    "plant": {"parameters": ["J", "b", "mgl", "fc", "fv"],
              "regressor": ["input", "-velocity", "-sin(position)", "-tanh(50*velocity)", "-velocity^3"],
              "theta": [40.0, 2.0, 15.0, 1.5, 0.3]},
    "controller": {"kp": 5.0, "kd": 0.5, "reference_velocity": False},
    "reference": {"kind": "sines", "amplitudes": [0.6, 0.3], "frequencies": [0.7, 2.3]},
    "sensor": {"encoder_ppr": 4096, "seed": 7},
    "simulation": {"duration": 2.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "none"},
}


@pytest.fixture(scope="module")
def cfg():
    return servoid.load_config(RAW)


@pytest.fixture(scope="module")
def log(cfg):
    return servoid.simulate(cfg)


def test_a_log_from_a_logger_without_the_reference_velocity(cfg, log):
    # before: Log.__init__() missing 1 required positional argument: 'reference_velocity'
    lg = servoid.Log(t=log.t, position=log.position, reference=log.reference, input=log.input)
    assert lg.reference_velocity is None
    explicit = servoid.Log(t=log.t, position=log.position, reference=log.reference, reference_velocity=None,
                           input=log.input)
    np.testing.assert_array_equal(servoid.identify(lg, cfg, "batch-ls").theta,
                                  servoid.identify(explicit, cfg, "batch-ls").theta)
    # a controller that feeds it forward still names the missing column
    fed = servoid.load_config({**RAW, "controller": {**RAW["controller"], "reference_velocity": True}})
    with pytest.raises(servoid.LogError, match="column 'reference_velocity' is missing"):
        servoid.identify(lg, fed, "proposed")


def test_a_log_without_its_input_is_named_with_the_positional_order(log):
    # Log(t, y, r, u) by position: the input lands in the reference velocity's place
    with pytest.raises(servoid.LogError, match=r"column 'input' is missing.*Log\(t, position, reference, "
                                               r"reference_velocity, input\): give it by name, input=u"):
        servoid.Log(log.t, log.position, log.reference, log.input)
    with pytest.raises(servoid.LogError, match="column 'input' is missing"):
        servoid.Log(t=log.t, position=log.position, reference=log.reference)


def test_results_and_logs_compare_by_value(cfg, log):
    # before: any two that were not one object raised numpy's "truth value of an array ... is ambiguous"
    import dataclasses
    import pickle

    res = servoid.identify(log, cfg, "proposed")
    again = servoid.identify(log, cfg, "proposed")
    assert res is not again and res == again and res == pickle.loads(pickle.dumps(res))
    assert res.history == again.history
    assert res != servoid.identify(log, cfg, "batch-ls")
    moved = res.theta.copy()
    moved[-1] = np.nextafter(moved[-1], np.inf)
    assert res != dataclasses.replace(res, theta=moved)
    assert log == pickle.loads(pickle.dumps(log))
    x = log.position.copy()
    x[5] = np.nan                                   # a dropout in both: equal; in one: not
    lg = servoid.Log(**dict(log.columns, position=x), nan_columns=("position",))
    assert lg == servoid.Log(**dict(log.columns, position=x.copy()), nan_columns=("position",))
    assert lg != log and res != "proposed"
    val = servoid.validate(log, cfg, res)
    assert val == pickle.loads(pickle.dumps(val))


def _documented_parameters(doc: str) -> list:
    """The names of a numpy-style docstring's ``Parameters`` section (``a, b : type`` gives both)."""
    import re

    lines = doc.splitlines()
    names = []
    for i, line in enumerate(lines[:-1]):
        if line.strip() != "Parameters" or set(lines[i + 1].strip()) != {"-"}:
            continue
        for j in range(i + 2, len(lines)):
            if j + 1 < len(lines) and lines[j].strip() and set(lines[j + 1].strip()) == {"-"}:
                break                                   # the next section's heading
            m = re.match(r"([*\w][\w, *]*?)\s*(:|$)", lines[j])
            if m and not lines[j].startswith(" "):
                names += [n.strip().lstrip("*") for n in m.group(1).split(",") if n.strip()]
    return names


def _public_modules() -> list:
    import pkgutil

    return ["servoid"] + [m.name for m in pkgutil.walk_packages(servoid.__path__, "servoid.")
                          if not any(part.startswith("_") for part in m.name.split("."))]


def test_the_docstrings_examples_run():
    import doctest
    import importlib

    attempted = 0
    for name in _public_modules():
        out = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
        assert out.failed == 0, name
        attempted += out.attempted
    assert attempted >= 15                              # the differentiators' examples ran


def test_every_documented_parameter_is_the_signatures():
    # before: simulate_closed_loop, InformationForm, model_corrected_iv, ScaleProbe, MatchedWeightIdentifier and
    # LiveSession documented some of their parameters and left others out
    import importlib
    import inspect

    seen, wrong = set(), []
    for name in _public_modules():
        module = importlib.import_module(name)
        for public in getattr(module, "__all__", ()):
            obj = getattr(module, public)
            members = [(public, obj)]
            if inspect.isclass(obj):
                members += [(f"{public}.{k}", getattr(v, "__func__", v)) for k, v in vars(obj).items()
                            if not k.startswith("_")]
            for label, member in members:
                member = getattr(member, "py_func", member)     # a kernel: its Python function, JIT or not
                if not (inspect.isfunction(member) or inspect.isclass(member)) or id(member) in seen:
                    continue
                seen.add(id(member))
                documented = _documented_parameters(inspect.cleandoc(member.__doc__ or ""))
                if not documented:
                    continue
                params = inspect.signature(member.__init__ if inspect.isclass(member) else member).parameters
                kinds = {p.kind for p in params.values()}
                given = [p for p, v in params.items() if p not in ("self", "cls")
                         and v.kind not in (v.VAR_POSITIONAL, v.VAR_KEYWORD)]
                unknown = [] if inspect.Parameter.VAR_KEYWORD in kinds else sorted(set(documented) - set(params))
                left_out = [p for p in given if p not in documented]
                if unknown or left_out:
                    wrong.append(f"{name}.{label}: documented but not a parameter {unknown}, a parameter not "
                                 f"documented {left_out}")
    assert len(seen) > 300
    assert wrong == [], "\n".join(wrong)


def test_a_logs_repr_is_a_notebooks_summary(log):
    # before: the dataclass's repr, eight columns of array text (1165 characters for 5001 samples)
    text = repr(log)
    assert text.startswith(f"<Log: {len(log)} samples, sample time 0.001 s (1000 Hz), t = 0 to 2 s; columns t, "
                           "position, reference, reference_velocity, input, true_position")
    assert "array(" not in text and len(text) < 300
    x = log.position.copy()
    x[10:13] = np.nan
    assert ", 3 dropped," in repr(servoid.Log(**dict(log.columns, position=x), nan_columns=("position",)))


def test_a_log_from_arrays_is_told_the_logs_arguments_not_the_files_keys():
    # before: "set [log] time_tolerance = 0.003" and "[log] on_nan = "skip"" to a Log built from arrays
    import re

    t = np.arange(30001) * 1e-3
    x = 0.5 * np.sin(2 * np.pi * t)
    stamps = t.astype(np.float32)                   # a logger's float32 clock: its stamps jitter by 0.14 % at 30 s
    with pytest.raises(servoid.LogError, match="float32.*build the Log with time_tolerance=") as err:
        servoid.Log(t=stamps, position=x, reference=x, input=x)
    assert "[log]" not in str(err.value)
    tolerance = float(re.search(r"time_tolerance=([0-9.e-]+)", str(err.value)).group(1))
    lg = servoid.Log(t=stamps, position=x, reference=x, input=x, time_tolerance=tolerance)   # the fix, as given
    assert abs(lg.sample_time - 1e-3) < 1e-9
    dropped = np.r_[0:100, 103:300]                 # three rows the logger lost
    with pytest.raises(servoid.LogError, match=r"3 samples are missing.*nan_columns=\(\"position\",\) in the Log"):
        servoid.Log(t=t[dropped], position=x[dropped], reference=x[dropped], input=x[dropped])
    lg = servoid.Log(t=t[dropped], position=x[dropped], reference=x[dropped], input=x[dropped],
                     nan_columns=("position",))
    assert len(lg) == 300 and lg.dropouts == 3


@pytest.mark.parametrize("make", ["OnlineIdentifier", "guarded_identifier"])
@pytest.mark.parametrize("method", ["proposed", "rls"])
def test_update_reads_a_loggers_number_types_as_floats(cfg, log, make, method):
    # before: a 0-d array stopped the kernels with numba's TypingError, and float32 or int samples compiled the
    # kernels once more for their types
    from servoid import _jit

    n = 300
    samples = np.column_stack([log.position, log.input, log.reference, np.zeros(len(log))])[:n].astype(np.float32)
    as_float = getattr(servoid, make)(cfg, log.sample_time, method)
    want = [as_float.update(*map(float, row)) for row in samples]
    compiled = sum(len(getattr(d, "signatures", ())) for d in _jit._DISPATCHERS)
    for kind in ("float32", "0-d array", "int"):
        ident = getattr(servoid, make)(cfg, log.sample_time, method)
        for k, row in enumerate(samples):
            values = {"float32": list(row), "0-d array": [np.array(v) for v in row],
                      "int": [int(v) if v == int(v) else float(v) for v in row]}[kind]
            np.testing.assert_array_equal(ident.update(*values), want[k], err_msg=kind)
    assert sum(len(getattr(d, "signatures", ())) for d in _jit._DISPATCHERS) == compiled
    with pytest.raises(TypeError, match=r"input = True: give one sample's value, a real number"):
        ident.update(0.0, True, 0.0, 0.0)


def test_validate_takes_a_results_json_read_back(cfg, log, tmp_path):
    # before: the dict of identify --json (or to_dict) was refused: "['method', 'label', ...] which the plant has
    # not ... give the JSON that servoid identify --json wrote", though servoid validate --params reads that file
    import json

    from servoid.atomic import json_text

    res = servoid.identify(log, cfg, "batch-ls")
    path = tmp_path / "result.json"
    path.write_text(json_text(res.to_dict()))
    read = json.loads(path.read_text())
    assert servoid.validate(log, cfg, read) == servoid.validate(log, cfg, res)
    with pytest.raises(servoid.ServoidError, match=r"parameters: \['fv'\] missing"):
        servoid.validate(log, cfg, {**read, "parameters": {k: v for k, v in read["parameters"].items() if k != "fv"}})


def test_a_log_from_arrays_in_encoder_counts_is_told_to_scale_its_arrays(cfg, log):
    # before: "set [log] position_scale = 0.00153..." for a Log built from arrays, which [log] does not scale: set,
    # it changed nothing and the warning came back
    import math

    step = 2 * math.pi / 4096
    counts = np.rint(log.position / step)
    lg = servoid.Log(t=log.t, position=counts, reference=log.reference, input=log.input)
    with np.errstate(over="ignore", invalid="ignore"):   # velocity^3 of counts per second, pure-Python kernels
        grid = [w for w in servoid.identify(lg, cfg, "batch-ls").warnings if w.startswith("sensor:")]
    assert len(grid) == 1 and "raw encoder counts" in grid[0] and "[log] position_scale" not in grid[0], grid
    scale = float(grid[0].split("multiply the Log's position by ")[1].split(" ")[0])
    assert scale == step
    fixed = servoid.Log(t=log.t, position=counts * scale, reference=log.reference, input=log.input)
    assert not [w for w in servoid.identify(fixed, cfg, "batch-ls").warnings if w.startswith("sensor:")]


def test_a_results_history_repr_is_a_notebooks_summary(cfg, log):
    # before: the dataclass's repr, six per-sample arrays and the extras' arrays
    hist = servoid.identify(log, cfg, "proposed").history
    text = repr(hist)
    assert text.startswith(f"<EstimatorHistory: {len(log)} samples x 5 parameters (.theta), "
                           f"{int(np.count_nonzero(hist.active))} updated (.active)")
    assert "array(" not in text and "extras phi, target" in text


@pytest.mark.parametrize("run", [servoid.identify, servoid.identification.identify_streaming])
def test_an_empty_method_name_is_refused_not_read_as_the_default(cfg, log, run):
    # identify(log, cfg, method="") ran [identifier] method without a word (a notebook's unfilled variable)
    with pytest.raises(servoid.ServoidError, match="method '' is unknown; use one of"):
        run(log, cfg, "")
    with pytest.raises(servoid.ServoidError, match="method 'rsl' is unknown \\(did you mean 'rls'\\?\\)"):
        run(log, cfg, "rsl")


def test_a_tables_repr_is_a_notebooks_summary():
    # before: the dataclass's repr, every row's cells (run_benchmark(), docs/differentiators.md: 6103 characters)
    from servoid.tables import Table

    columns = ["differentiator", "delay v [ms]", "v rms %", "v max %", "a rms %"]
    rows = [[f"jacobi T={i / 100:g}", 0.5 * i, 1.0 / (i + 1), 2.0, 3.0] for i in range(500)]
    table = Table("differentiators", "Differentiator errors", columns, rows, note="percent of the RMS")
    text = repr(table)
    assert text.startswith("<Table differentiators: Differentiator errors; 500 rows x 5 columns (differentiator, "
                           "delay v [ms], v rms %, v max %, ...)")
    assert "jacobi" not in text and len(text) < 200 and ".to_text()" in text
    assert table == Table("differentiators", "Differentiator errors", columns, rows, "percent of the RMS")
    assert repr(Table("t", "one", ["a"], [[1]])) == "<Table t: one; 1 row x 1 column (a); .to_text() shows it>"
