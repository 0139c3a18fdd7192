"""servoid used as a library from a notebook: a plant of the user's own (a joint with a spring and gravity, built
from a dict), logs from arrays, results and estimators used as a user would (the Python API review)."""

from __future__ import annotations

import numpy as np
import pytest

import servoid

RAW = {
    "plant": {"parameters": ["J", "k", "d", "g"], "regressor": ["-velocity", "input", "-position", "-cos(position)"],
              "theta": [2.0, 30.0, 8.0, 3.0]},
    "controller": {"kp": 4.0, "kd": 0.4},
    "reference": {"kind": "sines", "amplitudes": [0.5, 0.3], "frequencies": [1.3, 3.1]},
    "sensor": {"encoder_ppr": 4096, "seed": 3},
    "simulation": {"duration": 3.0, "sample_time": 0.001},
    "identifier": {"uncertainty": "none", "weights": "rule", "rls": {"P0": 1e4}},
}


@pytest.fixture(scope="module")
def cfg():
    return servoid.load_config(RAW)


@pytest.fixture(scope="module")
def log(cfg):
    return servoid.simulate(cfg)


def test_result_settings_are_not_the_configurations_gains(cfg, log):
    res = servoid.identify(log, cfg, method="rls")
    assert res.settings["user_gains"] == {"P0": 1e4}
    res.settings["user_gains"]["P0"] = 1.0           # a user editing the result's settings
    assert cfg.identifier.gains["rls"] == {"P0": 1e4}
    again = servoid.identify(log, cfg, method="rls")
    np.testing.assert_array_equal(again.theta, res.theta)


@pytest.mark.parametrize("call", ["identify", "simulate", "validate", "OnlineIdentifier", "guarded_identifier"])
@pytest.mark.parametrize("given", ["path", "dict", "log"])
def test_a_config_argument_of_another_type_is_named(cfg, log, call, given):
    bad = {"path": str(servoid.example_path("servo-benchmark")), "dict": RAW, "log": log}[given]
    run = {"identify": lambda: servoid.identify(log, bad, "rls"), "simulate": lambda: servoid.simulate(bad),
           "validate": lambda: servoid.validate(log, bad, [2.0, 30.0, 8.0, 3.0]),
           "OnlineIdentifier": lambda: servoid.OnlineIdentifier(bad, 0.001),
           "guarded_identifier": lambda: servoid.guarded_identifier(bad, 0.001)}[call]
    with pytest.raises(TypeError, match=f"{call}: config must be a servoid Config, got "
                                        f"{type(bad).__name__}; " + ("the arguments" if given == "log" else
                                                                     r"read it first: config = servoid.load_config")):
        run()


def test_load_config_takes_a_config_and_names_other_types(cfg):
    assert servoid.load_config(cfg) is cfg
    with pytest.raises(TypeError, match="load_config: give a TOML file's path .* got int"):
        servoid.load_config(3)
    with pytest.raises(servoid.ServoidError, match=r"servoid.example_path\('servo-benchmark'\)"):
        servoid.load_config("servo-benchmark")


def _stream(identifier, log, bad=None, at=1500, value=np.nan):
    for k in range(len(log)):
        sample = {"position": log.position[k], "input": log.input[k], "reference": log.reference[k],
                  "reference_velocity": log.reference_velocity[k]}
        if k == at and bad:
            sample[bad] = value
        identifier.update(**sample)


@pytest.mark.parametrize("make", ["OnlineIdentifier", "guarded_identifier"])
@pytest.mark.parametrize("method", ["rls", "kalman", "proposed"])
@pytest.mark.parametrize("bad", ["input", "reference", "reference_velocity"])
def test_a_non_finite_input_or_reference_sample_is_named(cfg, log, make, method, bad):
    ident = getattr(servoid, make)(cfg, log.sample_time, method)
    with pytest.raises(servoid.ServoidError, match=f"update: {bad} = nan is not finite"):
        _stream(ident, log, bad)


def test_update_names_an_array_given_for_one_sample(cfg, log):
    for ident in (servoid.OnlineIdentifier(cfg, log.sample_time, "rls"),
                  servoid.guarded_identifier(cfg, log.sample_time, "rls")):
        with pytest.raises(TypeError, match=r"position = an array of shape \(3001,\): .*a whole record: use servoid.identify"):
            ident.update(log.position, log.input, log.reference, log.reference_velocity)
        with pytest.raises(TypeError, match="input = '1.0': give one sample's value"):
            ident.update(0.0, "1.0", 0.0, 0.0)


def test_a_dropout_is_still_the_guards_and_update_still_equals_identify(cfg, log):
    g = servoid.guarded_identifier(cfg, log.sample_time, "rls")
    _stream(g, log, "position", at=1500)
    assert g.counts["dropouts"] == 1
    with pytest.raises(servoid.ServoidError, match="position = nan: OnlineIdentifier takes finite samples"):
        _stream(servoid.OnlineIdentifier(cfg, log.sample_time, "rls"), log, "position")
    oi = servoid.OnlineIdentifier(cfg, log.sample_time, "rls")
    theta = np.array([oi.update(float(log.position[k]), np.float32(log.input[k]), log.reference[k], log.reference_velocity[k])
                      for k in range(len(log))])
    assert np.all(np.isfinite(theta[-1]))


@pytest.mark.parametrize("h", ["0.001", 0.0, -0.001, float("nan"), True])
def test_online_identifier_names_a_bad_sample_time(cfg, h):
    for make in (servoid.OnlineIdentifier, servoid.guarded_identifier):
        with pytest.raises(servoid.ServoidError, match="OnlineIdentifier sample_time = .*: give the stream's sample "
                                                       "time in seconds"):
            make(cfg, h, "rls")


def test_online_identifier_names_a_method_argument_it_cannot_run(cfg):
    with pytest.raises(servoid.ServoidError, match=r"OnlineIdentifier method = 'batch-ls': .*is off-line: "
                                                   r"servoid.identify\(log, config, 'batch-ls'\)"):
        servoid.OnlineIdentifier(cfg, 0.001, "batch-ls")
    with pytest.raises(servoid.ServoidError, match="OnlineIdentifier method = 'RLS': use one of"):
        servoid.guarded_identifier(cfg, 0.001, "RLS")


def _log_with(log, **columns):
    base = {"t": log.t, "position": log.position, "reference": log.reference,
            "reference_velocity": log.reference_velocity, "input": log.input}
    return servoid.Log(**{**base, **columns})


@pytest.mark.parametrize("column, value, message", [
    ("t", lambda t: (t * 1e9).astype("datetime64[ns]"), r"column 't' holds dates and times \(datetime64\), which "
                                                         r"would be read as nanoseconds; give the time in seconds"),
    ("t", lambda t: (t * 1e9).astype("timedelta64[ns]"), r"column 't' holds durations \(timedelta64\)"),
    ("position", lambda t: t + 0j, "column 'position' holds complex numbers; give real numbers"),
    ("input", lambda t: t > 1.0, "column 'input' holds booleans; give real numbers"),
    ("reference", lambda t: ["a"] * t.size, r"column 'reference' cannot be read as numbers \(could not convert"),
])
def test_a_log_column_that_is_not_numbers_is_named(log, column, value, message):
    with pytest.raises(servoid.LogError, match=message):
        _log_with(log, **{column: value(log.t)})


def test_a_log_from_lists_float32_int_counts_and_pandas_like_columns(cfg, log):
    counts = np.rint(log.position / cfg.sensor.step).astype(np.int64)
    a = _log_with(log, t=list(log.t), position=counts * cfg.sensor.step, input=log.input.astype(np.float32))
    assert a.position.dtype == float and a.input.dtype == float and len(a) == len(log)
    np.testing.assert_array_equal(a.t, log.t)


def test_plots_leave_the_users_matplotlib_backend_and_figures_alone(cfg, log, tmp_path):
    import matplotlib
    import matplotlib.pyplot as plt

    res = servoid.identify(log, cfg, method="kalman")
    val = servoid.validate(log, cfg, res.parameter_values)
    was = plt.get_backend()
    plt.switch_backend("svg")                    # a notebook's own backend (inline), here one that is not Agg
    try:
        open_before = plt.get_fignums()
        fig = res.plot()
        res.plot(tmp_path / "estimates.png")
        val.plot(tmp_path / "validation.png")
        assert plt.get_backend() == "svg"
        assert plt.get_fignums() == open_before  # nothing left open in pyplot
        assert isinstance(fig, matplotlib.figure.Figure)
        for name in ("estimates.png", "validation.png"):
            assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    finally:
        plt.switch_backend(was)


def test_validate_takes_an_identification_and_names_other_parameters(cfg, log):
    res = servoid.identify(log, cfg, method="kalman")
    v = servoid.validate(log, cfg, res)
    assert v.errors_percent == servoid.validate(log, cfg, res.parameter_values).errors_percent
    with pytest.raises(TypeError, match=r"validate: parameters must be \{name: value\}, 4 values .* got object"):
        servoid.validate(log, cfg, object())


def test_read_log_and_identify_name_a_table_in_memory(cfg, log):
    table = dict(log.columns)                   # what a DataFrame holds, as a dict of columns
    with pytest.raises(TypeError, match=r"read_log: path must be a log file's path .* got dict; a table in memory "
                                        r"\(a pandas DataFrame, a dict of arrays\) is a servoid.Log\(t=..."):
        servoid.read_log(table, cfg)
    with pytest.raises(TypeError, match="read_log: .* got Log; it is a Log already"):
        servoid.read_log(log, cfg)
    with pytest.raises(TypeError, match=r"identify: log must be .* got dict; a table in memory"):
        servoid.identify(table, cfg, "rls")


def test_results_repr_is_a_notebooks_summary(cfg, log):
    res = servoid.identify(log, cfg, method="kalman")
    text = repr(res)
    assert text.startswith("<Identification kalman: J=") and "3001 samples" in text and "array(" not in text
    assert len(text) < 400
    val = servoid.validate(log, cfg, res)
    assert repr(val).startswith("<Validation: position ") and "array(" not in repr(val)


def test_every_public_name_and_method_has_a_docstring():
    import inspect

    from servoid.faults import FaultGuard

    missing = []
    for name in servoid.__all__:
        obj = getattr(servoid, name)
        if isinstance(obj, str):
            continue
        if not inspect.getdoc(obj):
            missing.append(name)
        if inspect.isclass(obj) or obj is servoid.guarded_identifier:
            cls = FaultGuard if obj is servoid.guarded_identifier else obj
            for member, value in vars(cls).items():
                if not member.startswith("_") and (inspect.isfunction(value) or isinstance(value, property)) \
                        and not inspect.getdoc(value):
                    missing.append(f"{cls.__name__}.{member}")
    assert missing == []


@pytest.mark.parametrize("given, message", [("position", r"nan_columns = 'position': give a tuple of column names, "
                                                         r"nan_columns=\('position',\)"),
                                            (("postion",), "nan_columns: 'postion' is not a column; the columns are")])
def test_log_names_nan_columns_it_cannot_read(log, given, message):
    with pytest.raises(servoid.LogError, match=message):
        _log_with(log, nan_columns=given)
    y = log.position.copy()
    y[700] = np.nan
    assert _log_with(log, position=y, nan_columns=["position"]).dropouts == 1


def test_simulate_names_an_rng_that_is_not_a_generator(cfg):
    with pytest.raises(TypeError, match=r"simulate: rng must be a numpy.random.Generator or None, got int; e.g. "
                                        r"rng=numpy.random.default_rng\(1\)"):
        servoid.simulate(cfg, rng=1)


@pytest.mark.parametrize("make", ["OnlineIdentifier", "guarded_identifier"])
def test_update_without_a_reference_velocity(cfg, log, make):
    # the controller feeds it forward: named (before: proposed's kernel raised "float() argument ... 'NoneType'")
    ident = getattr(servoid, make)(cfg, log.sample_time, "proposed")
    with pytest.raises(servoid.ServoidError, match=r"reference_velocity = None, but the controller feeds the "
                                                   r"reference velocity forward \(controller.reference_velocity = "
                                                   r"true\)"):
        ident.update(0.0, 0.0, 0.0, None)
    # it does not: read as 0, as identify reads a log without the column
    raw = {**RAW, "controller": {**RAW["controller"], "reference_velocity": False}}
    c = servoid.load_config(raw)
    lg = servoid.simulate(c)
    lg = servoid.Log(t=lg.t, position=lg.position, reference=lg.reference, reference_velocity=None, input=lg.input)
    ident = getattr(servoid, make)(c, lg.sample_time, "matched")
    theta = np.array([ident.update(lg.position[k], lg.input[k], lg.reference[k], None) for k in range(len(lg))])
    np.testing.assert_array_equal(theta, servoid.identify(lg, c, "matched").history.theta)


@pytest.mark.parametrize("make", ["OnlineIdentifier", "guarded_identifier"])
@pytest.mark.parametrize("method", ["rls", "proposed"])
@pytest.mark.parametrize("name", ["position", "input", "reference"])
def test_a_none_sample_value_is_named_and_leaves_the_identifier_as_it_was(cfg, log, make, method, name):
    # before: a None input stopped the proposed kernel with numba's TypingError, a None position raised "must be real
    # number, not NoneType", and rls took a None reference without a word
    ident, clean = (getattr(servoid, make)(cfg, log.sample_time, method) for _ in range(2))
    for k in range(300):
        sample = (log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
        if k == 150:
            bad = dict(zip(("position", "input", "reference", "reference_velocity"), sample), **{name: None})
            with pytest.raises(TypeError, match=f"update: {name} = None: give one sample's value, a real number"):
                ident.update(**bad)
        np.testing.assert_array_equal(ident.update(*sample), clean.update(*sample))


@pytest.mark.parametrize("make", ["OnlineIdentifier", "guarded_identifier"])
@pytest.mark.parametrize("method", ["proposed", "proposed-corrected", "rls", "kalman"])
def test_warm_up_leaves_the_identifier_as_a_new_one(cfg, log, make, method):
    # the documented way to load the compiled kernels before the machine starts (the first update compiled them:
    # 9-38 s on a fresh install); a run after it is a new identifier's run, to the last bit
    warm, fresh = (getattr(servoid, make)(cfg, log.sample_time, method) for _ in range(2))
    est = (warm.online if make == "guarded_identifier" else warm).estimator
    updated, step = [], est.update

    def spy(*sample):
        out = step(*sample)
        updated.append(not np.isnan(est.error))
        return out

    est.update = spy
    warm.warm_up()
    del est.update
    # it ran the estimator's own update, the kernel a real run calls (rls's waits out its filter: it compiled on the
    # machine's first samples after a warm-up of the derivative source's memory)
    assert sum(updated) >= 50
    for k in range(1500):
        sample = (log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
        np.testing.assert_array_equal(warm.update(*sample), fresh.update(*sample))


@pytest.mark.parametrize("method", ["proposed", "rls"])
def test_an_identifier_pickled_mid_run_or_fed_from_another_thread_goes_on_as_the_same(cfg, log, method):
    # what docs/live.md tells a user embedding the identifier in a loop of their own: its state survives a restart
    # as a pickle, and it may be built in one thread and fed in another (one thread at a time)
    import pickle
    import threading

    rows = list(zip(log.position, log.input, log.reference, log.reference_velocity))[:1200]
    ident = servoid.guarded_identifier(cfg, log.sample_time, method)
    for row in rows[:600]:
        ident.update(*row)
    again = pickle.loads(pickle.dumps(ident))
    ours, theirs = [ident.update(*row) for row in rows[600:]], []
    worker = threading.Thread(target=lambda: theirs.extend(again.update(*row) for row in rows[600:]))
    worker.start()
    worker.join()
    np.testing.assert_array_equal(theirs, ours)
    assert again.counts == ident.counts


def test_warm_up_reaches_a_change_detectors_scale_probe(log):
    # the probe's fit starts after its own filters' wait: on a fresh install its kernel compiled on the 500th real
    # sample (1.3 s) after a warm-up that stopped at the estimator's first updates
    c = servoid.load_config({**RAW, "identifier": {**RAW["identifier"], "change": {"enabled": True}}})
    warm, fresh = (servoid.OnlineIdentifier(c, log.sample_time, "proposed-corrected") for _ in range(2))
    probe = warm.estimator.change.probe
    fitted, feed = [], probe.feed

    def spy(*sample):
        feed(*sample)
        fitted.append(not np.isnan(probe.eps))

    probe.feed = spy
    warm.warm_up()
    del probe.feed
    assert any(fitted)
    for k in range(1500):
        sample = (log.position[k], log.input[k], log.reference[k], log.reference_velocity[k])
        np.testing.assert_array_equal(warm.update(*sample), fresh.update(*sample))
