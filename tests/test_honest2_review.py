"""Review honest2 (2026-12-24): the less-used methods' results on a user's own plants.

(a) the force-form batch LS (IDIM-LS, ``[identifier.batch-ls] form = "force"``) ran no assessment: a user's stage
identified 1.5-2 % off with a reported std of 0.3-0.5 % and no warning.
"""

import numpy as np

import servoid


def _stage(form="force", **identifier):
    """A user's linear stage with a spring and an offset (metres, a 2 um scale, 1 kHz), IDIM-LS with [physical]."""
    raw = {
        "plant": {"parameters": ["d", "k", "beta", "g"], "regressor": ["-velocity", "-position", "1", "input"],
                  "theta": [3.0, 40.0, 0.05, 2.5]},
        "physical": {"gain": 12.0, "inertia": "m", "names": {"d": "c", "k": "ks", "beta": "f0"}},
        "controller": {"kp": 400.0, "kd": 20.0},
        "reference": {"kind": "sines", "amplitudes": [0.01, 0.005], "frequencies": [0.7, 2.3]},
        "sensor": {"resolution": 2e-6, "seed": 5},
        "simulation": {"duration": 6.0, "sample_time": 0.001},
        "identifier": {"theta0": [1.5, 20.0, 0.025, 1.25], "batch-ls": {"form": form}, **identifier},
    }
    return servoid.load_config(raw)


def test_force_form_batch_ls_says_when_its_std_is_too_small():
    """The force form keeps IDIM-LS's own std (EMPS's published table), here 0.5 % with the estimates 1.8-2.2 % off
    (4-5 std): it now runs the assessment and warns, naming each parameter, with the record's wider interval, which
    holds the truth."""
    cfg = _stage(uncertainty="twins")
    log = servoid.simulate(cfg)
    res = servoid.identify(log, cfg, "batch-ls")
    truth = np.array(cfg.plant.theta)
    err = np.abs(res.theta - truth)
    assert np.all(err > 0.01 * truth) and np.all(err > 3 * res.std)  # the case: off, and outside its own interval
    assessed = np.array(res.settings["assessment"]["assessed_std"])
    assert np.all(err < 1.96 * assessed)
    found = [w for w in res.warnings if "is too small: the force-form batch LS" in w]
    assert len(found) == 1 and all(f"{n} (" in found[0] for n in cfg.plant.parameters), res.warnings
    # the cause, named: the acceleration form on the same rows is 0.4-0.6 % off, IDIM-LS 1.4-1.6 % from it; the
    # lack-of-fit test, which would name terms for that error, is skipped
    forms = [w for w in res.warnings if "the acceleration form's least squares on the same rows disagree" in w]
    assert len(forms) == 1 and all(f"{n} +1." in forms[0] for n in cfg.plant.parameters), forms
    assert "skipped" in res.settings["assessment"]["lack_of_fit"]
    # the physical parameters keep theirs, and the table, the JSON and the warnings agree
    d = res.to_dict()
    assert set(d["physical_std"]) == {"m", "c", "ks", "f0"} and d["warnings"] == res.warnings


def test_force_form_sandwich_is_the_force_fits_own():
    """The assessment reads the acceleration regression on the force form's rows with the force regressor as
    instruments (its normal equations): the IV sandwich at the force estimate is its own fit's spread, 0.96-1.52 times
    IDIM-LS's white std on this stage (its residual's correlation and the Student factor), below the warning's 2."""
    cfg = _stage(uncertainty="sandwich")
    res = servoid.identify(servoid.simulate(cfg), cfg, "batch-ls")
    ratio = np.array(res.settings["assessment"]["assessed_std"]) / res.std
    assert np.all((ratio > 0.8) & (ratio < 1.7)), ratio
    assert not [w for w in res.warnings if "is too small" in w]
    phi, y, z = (np.asarray(res.history.extras[k]) for k in ("phi", "target", "instrument"))
    ok = np.isfinite(y)
    r = y[ok] - phi[ok] @ res.theta
    assert np.all(np.abs(z[ok].T @ r) < 1e-6 * np.sqrt((z[ok] ** 2).sum(axis=0) * (r @ r)))


def _clock_log(path, step):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "position", "reference", "input"])
        for k in range(300):
            w.writerow([k * step, 0.01 * np.sin(0.05 * k), 0.01 * np.sin(0.05 * k + 0.1), np.cos(0.05 * k)])
    return path


def test_a_time_scale_for_the_wrong_unit_names_the_clock(tmp_path):
    """(b) A us clock (t = 0, 1000, 2000, ...) read with the ms scale 1e-3 was one sample per second, which the clock
    check skipped for any time_scale: batch-ls failed on 'cutoff_hz = 30.0 above Nyquist 0.5 Hz', rls and kalman ran
    with nonsense warnings; read with 1e-9, a 1 MHz record whose message was a rate_time_scale.  Both now name the
    clock and the scale that reads it; the right scale, or a confirmed sample_time, reads it."""
    import pytest

    from servoid.errors import LogError
    from servoid.io.readers import LogOptions, read_log

    p = _clock_log(tmp_path / "us.csv", 1000)
    for scale in (1e-3, 1e-9):
        with pytest.raises(LogError, match=rf"with \[log\] time_scale = {scale:g} \(a step of 1000 in the file's "
                                           r"clock\) .* looks like microseconds: set time_scale = 1e-06"):
            read_log(p, LogOptions(time_scale=scale))
    assert read_log(p, LogOptions(time_scale=1e-6)).sample_time == pytest.approx(1e-3)
    assert read_log(p, LogOptions(time_scale=1e-3, sample_time=1.0)).sample_time == pytest.approx(1.0)


def test_a_jittering_us_clock_is_named_as_a_us_clock(tmp_path):
    """(b) A us counter whose stamps jitter by a few us (999-1003 per sample) was told of intervals of "1002 s" and
    offered a time_tolerance; only with that set did the clock's unit come up.  The clock comes first now."""
    import csv

    import pytest

    from servoid.errors import LogError
    from servoid.io.readers import read_log

    p = _clock_log(tmp_path / "us.csv", 1000)
    rows = list(csv.reader(open(p)))
    for k, r in enumerate(rows[1:]):
        r[0] = str(1000 * k + (0, 2, -1, 3)[k % 4])
    with open(p, "w", newline="") as f:
        csv.writer(f).writerows(rows)
    with pytest.raises(LogError, match=r"median sample time 10\d\d s .* looks like microseconds: set "
                                       r"time_scale = 1e-06 .* sample interval .* differs from the median"):
        read_log(p)


def _decimated(log, k):
    """A log of every ``k``-th sample of ``log``, as a logger slower than the loop writes it (not a simulation's)."""
    pick = slice(None, None, k)
    return servoid.Log(t=log.t[pick], position=log.position[pick], reference=log.reference[pick],
                       reference_velocity=log.reference_velocity[pick], input=log.input[pick])


def test_a_log_decimated_against_the_controller_is_named():
    """(c) A 1 kHz loop logged at 500 Hz identified 0.5 % off at 4-18 std (the stage; a Duffing flexure's damping
    1.1 %) with no warning: every method holds each logged command over a log sample.  The configuration states the
    loop's period ([simulation] sample_time): a log at 2 times it is named; the log at the loop's rate is not."""
    cfg = _stage("acceleration", uncertainty="sandwich")
    full = servoid.simulate(cfg)
    found = [w for w in servoid.identify(_decimated(full, 2), cfg, "rls").warnings if "decimated against" in w]
    assert len(found) == 1 and "0.002 s (500 Hz) is 2 times the configuration's [simulation] sample_time 0.001 s" \
        in found[0]
    assert not [w for w in servoid.identify(_decimated(full, 1), cfg, "rls").warnings if "decimated against" in w]
    # without a stated [simulation] sample_time nothing is known of the loop's rate: nothing is said
    raw = {k: v for k, v in cfg.raw.items() if k != "simulation"}
    quiet = servoid.load_config(raw)
    assert not [w for w in servoid.identify(_decimated(full, 2), quiet, "rls").warnings if "decimated against" in w]


def test_a_decimated_log_of_a_differencing_drive_names_decimation_without_a_simulation_section():
    """(c) Without [simulation] nothing states the loop's rate; a drive that differences its encoder leaves a log
    decimated by 2 that no PD law reproduces, and the controller check, which said so, now names decimation among
    the causes (a review's 5000-count spring axis: rls 2-17 % off)."""
    cfg = _stage("acceleration", uncertainty="sandwich")
    raw = {k: v for k, v in cfg.raw.items() if k != "simulation"}
    raw["controller"] = {**raw["controller"], "velocity_source": "difference"}
    diff = servoid.load_config(raw)
    log = _decimated(servoid.simulate(diff), 2)
    found = [w for w in servoid.identify(log, diff, "rls").warnings if "no PD law of this form reproduces it" in w]
    assert len(found) == 1 and "the log keeps every n-th sample of a faster loop" in found[0], found
