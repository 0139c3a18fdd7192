"""A review's own machines (2026-12-24): a stage logged in encoder counts, mV and ms, a pendulum at 2 ms with
dropouts and ``[faults]``; checkpoints, resumption, validate, simulate and the CLI's numbers."""

import numpy as np
import pytest

import servoid
from servoid.cli import main
from servoid.identification import identify_streaming
from servoid.io.config import parse_config as _parse
from servoid.io.config import tomllib   # tomli on Python 3.10
from conftest import slow_without_jit


def parse_config(text):
    return _parse(tomllib.loads(text))

STAGE = """
[plant]
parameters = ["a", "b", "fc"]
regressor = ["-velocity", "input", "-tanh(200*velocity)"]
theta = [8.0, 2.5, 0.05]

[controller]
kp = 500.0
kd = 20.0
velocity_source = "difference"

[reference]
kind = "sines"
amplitudes = [{amp}, 0.01]
frequencies = [3.0, 7.0]

[sensor]
resolution = 1e-6
seed = {seed}

[simulation]
duration = 2.0
sample_time = 0.001

[identifier]
theta0 = [4.0, 1.25, 0.025]
uncertainty = "none"
weights = "rule"
"""

LOG = """
[faults]
max_gap = 5

[log]
t = "t_ms"
position = "enc_cnt"
reference = "ref_cnt"
reference_velocity = "refvel_cnt_per_ms"
input = "u_mV"
time_scale = 0.001
position_scale = 1e-6
input_scale = 0.001
on_nan = "skip"
"""


def _stage_csv(path, amp=0.02, seed=3, rows=None, dropouts=True, duration=2.0):
    """The stage simulated in m and V, written as its logger writes it: ms, counts, counts per ms and mV."""
    log = servoid.simulate(parse_config(STAGE.format(amp=amp, seed=seed).replace("duration = 2.0",
                                                                                 f"duration = {duration}")))
    n = len(log) if rows is None else rows
    pos = np.rint(log.position / 1e-6)
    if dropouts:
        pos[[300, 301, 900]] = np.nan                   # encoder dropouts, handled by [faults]
    lines = ["# stage logger v2.1, axis X", "t_ms,enc_cnt,ref_cnt,refvel_cnt_per_ms,u_mV"]
    for k in range(n):
        p = "" if np.isnan(pos[k]) else str(int(pos[k]))
        lines.append(f"{k},{p},{float(log.reference[k] / 1e-6)!r},"
                     f"{float(log.reference_velocity[k] * 1e-3 / 1e-6)!r},{float(log.input[k] * 1000)!r}")
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture
def stage(tmp_path):
    cfg = parse_config(STAGE.format(amp=0.02, seed=3) + LOG)
    return cfg, tmp_path


def test_a_checkpoint_resumes_bit_identically_on_its_log_and_is_refused_on_another(stage):
    cfg, tmp = stage
    whole = servoid.read_log(_stage_csv(tmp / "a.csv"), cfg.log)
    part = servoid.read_log(_stage_csv(tmp / "a-part.csv", rows=1200), cfg.log)
    other = servoid.read_log(_stage_csv(tmp / "b.csv", amp=0.025, seed=4), cfg.log)
    assert whole.dropouts == 3
    full = servoid.identify(whole, cfg)
    ck = tmp / "ck.npz"
    identify_streaming(part, cfg, checkpoint=ck, checkpoint_every=500)
    # another log of the same configuration: refused, naming the columns that differ (it was continued without a
    # word, the estimates 32 % off on a 12 s record)
    with pytest.raises(servoid.ServoidError, match="written on another record: this log's first 1200 samples "
                                                   "differ .* in position, reference, input"):
        identify_streaming(other, cfg, resume=ck)
    # the same log, grown: the estimates and the fault counts of the uninterrupted run, to the last bit
    resumed = identify_streaming(whole, cfg, resume=ck)
    np.testing.assert_array_equal(resumed.theta, full.theta)
    assert resumed.settings["faults"] == full.settings["faults"]
    assert resumed.settings["resumed_at"] == 1200


def test_cli_resume_on_another_log_is_refused_and_on_its_own_is_bit_identical(stage, capsys):
    cfg, tmp = stage
    conf = tmp / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3) + LOG)
    a, b = _stage_csv(tmp / "a.csv"), _stage_csv(tmp / "b.csv", amp=0.025, seed=4)
    part = _stage_csv(tmp / "a-part.csv", rows=1500)
    ck = tmp / "ck.npz"
    assert main(["identify", str(part), "-c", str(conf), "--checkpoint", str(ck), "--checkpoint-every", "400"]) == 0
    capsys.readouterr()
    assert main(["identify", str(b), "-c", str(conf), "--resume", str(ck)]) == 2
    err = capsys.readouterr().err
    assert "was written on another record" in err and "Traceback" not in err
    assert main(["identify", str(a), "-c", str(conf), "--resume", str(ck), "--json", str(tmp / "r.json")]) == 0
    assert main(["identify", str(a), "-c", str(conf), "--json", str(tmp / "w.json")]) == 0
    import json

    r, w = (json.loads((tmp / f).read_text())["parameters"] for f in ("r.json", "w.json"))
    assert r == w


@pytest.mark.parametrize("text, shown", [("NaN", "b = nan is not finite"), ("-Infinity", "b = -inf is not finite"),
                                         ("1e400", "b = inf is not finite")])
def test_validate_names_the_parameter_that_is_not_finite(tmp_path, capsys, text, shown):
    conf = tmp_path / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3))
    assert main(["simulate", str(conf), "-o", str(tmp_path / "log.csv")]) == 0
    par = tmp_path / "p.json"
    par.write_text('{"parameters": {"a": 8.0, "b": %s, "fc": 0.05}}' % text)
    capsys.readouterr()
    assert main(["validate", str(tmp_path / "log.csv"), "-c", str(conf), "--parameters", str(par)]) == 2
    err = capsys.readouterr().err
    # the parameter by name, not the whole dict "are not all finite"
    assert shown in err and "'a': 8.0" not in err and "Traceback" not in err


UNCONTROLLED = """
[plant]
parameters = ["a", "k"{extra_name}]
regressor = ["-velocity", "position"{extra_term}]
theta = [0.5, {k}{extra_theta}]
initial_state = [0.3, 0.0]

[controller]
kp = 10.0
kd = 0.8

[reference]
kind = "sines"
amplitudes = [0.8]
frequencies = [1.5]

[simulation]
duration = {duration}
sample_time = 0.002
"""


@pytest.mark.parametrize("k, duration, where", [(4.0, 5.0, "does not follow the reference"),
                                                (1e4, 10.0, "the closed loop diverged at")])
@pytest.mark.parametrize("input_term", [False, True])
def test_simulate_of_a_plant_without_input_names_the_model_not_the_gains(k, duration, where, input_term):
    # an unstable plant without an input term (or with its gain at 0): the message blamed kp and kd ("use gains that
    # stabilise this plant"), which no gains can do
    extra = dict(extra_name=', "b"', extra_term=', "input"', extra_theta=", 0.0") if input_term else \
        dict(extra_name="", extra_term="", extra_theta="")
    cfg = parse_config(UNCONTROLLED.format(k=k, duration=duration, **extra))
    with pytest.raises(servoid.ConfigError) as err:
        servoid.simulate(cfg)
    msg = str(err.value)
    assert where in msg and "use gains" not in msg
    if input_term:
        assert msg.startswith("config: plant.theta = [0.5, ") and "the input's parameter b is 0" in msg
    else:
        assert msg.startswith("config: plant.regressor = ") and "the plant's model has no input term" in msg


def test_cli_simulate_of_a_stable_plant_without_input_warns(tmp_path, capsys):
    conf = tmp_path / "free.toml"
    conf.write_text(UNCONTROLLED.format(k=-20.0, duration=2.0, extra_name="", extra_term="", extra_theta=""))
    assert main(["simulate", str(conf), "-o", str(tmp_path / "log.csv")]) == 0
    out = capsys.readouterr().out
    assert "warning: plant.regressor = " in out and "no input term" in out and "free motion" in out


def _run(argv):
    try:
        return main(argv)
    except SystemExit as exc:            # argparse's own errors
        return exc.code


@pytest.mark.parametrize("argv", [["zoo", "--seed", "-1", "--plants", "1"],
                                  ["load-change", "--seed", "-1", "--plants", "0"],
                                  ["replay", "LOG", "-c", "CONF", "--to", "udp://127.0.0.1:9", "--seed", "-1"]])
def test_a_negative_seed_is_refused_by_name(tmp_path, capsys, argv):
    conf = tmp_path / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3))
    argv = [str(conf) if a == "CONF" else str(tmp_path / "log.csv") if a == "LOG" else a for a in argv]
    if "replay" in argv:
        assert main(["simulate", str(conf), "-o", str(tmp_path / "log.csv")]) == 0
    capsys.readouterr()
    # numpy's "ValueError: expected non-negative integer" with a traceback, before
    assert _run(argv + ["--out", str(tmp_path / "out")] if "replay" not in argv else argv) == 2
    err = capsys.readouterr().err
    assert "--seed -1: give a whole number >= 0" in err and "Traceback" not in err


@pytest.mark.parametrize("option, value, shown", [("--noise-std", "-1e-4", "--noise-std -0.0001: give standard "
                                                   "deviations >= 0"),
                                                  ("--noise-std", "-1e-4,0", "--noise-std -0.0001"),
                                                  ("--perturb", "-1e-1", "--perturb -0.1: give a relative")])
def test_a_negative_number_with_an_exponent_reaches_its_option(tmp_path, capsys, option, value, shown):
    conf = tmp_path / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3))
    # argparse took -1e-4 for an option: "argument --noise-std: expected one argument"
    assert _run(["sweep", str(conf), option, value, "--trials", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert shown in err and "expected one argument" not in err


@pytest.mark.parametrize("flags", [["--checkpoint", "same", "--json", "same"], ["--checkpoint", "same", "--plot", "same"],
                                   ["--resume", "same", "--json", "same", "--force"]])
def test_identify_refuses_a_checkpoint_that_is_also_an_output(tmp_path, capsys, flags):
    conf = tmp_path / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3))
    assert main(["simulate", str(conf), "-o", str(tmp_path / "log.csv")]) == 0
    same = tmp_path / "same"
    if "--resume" in flags:
        same.write_bytes(b"kept")
    capsys.readouterr()
    # the checkpoint was written, then the JSON over it, without a word
    assert main(["identify", str(tmp_path / "log.csv"), "-c", str(conf)]
                + [str(same) if f == "same" else f for f in flags]) == 2
    assert "is given twice" in capsys.readouterr().err
    assert not same.exists() or same.read_bytes() == b"kept"


def test_a_file_that_is_not_a_checkpoint_is_named_without_numpy_s_pickle_advice(tmp_path):
    from servoid.checkpoint import load_checkpoint

    junk = tmp_path / "ck.npz"
    junk.write_text("[plant]\n")
    # numpy's "This file contains pickled (object) data. If you trust the file you can load it unsafely ..."
    with pytest.raises(servoid.ServoidError, match="is not a servoid checkpoint: it is not an .npz archive") as err:
        load_checkpoint(junk, object())
    assert "unsafely" not in str(err.value)


def test_tune_of_an_rls_config_says_it_writes_the_proposed_method(tmp_path, capsys):
    conf = tmp_path / "stage.toml"
    conf.write_text(STAGE.format(amp=0.02, seed=3).replace('uncertainty = "none"', 'method = "rls"\nuncertainty = "none"')
                    + LOG.replace('on_nan = "skip"', ""))
    cfg = parse_config(conf.read_text())
    assert cfg.identifier.method == "rls" and cfg.log.position_scale == 1e-6
    log = _stage_csv(tmp_path / "a.csv", dropouts=False)          # tune needs a complete record
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(log), "-c", str(conf), "--budget", "1", "--twins", "1", "--cores", "1", "--quiet",
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    # "the written config is the given one" while it now names method = "proposed"
    assert "the config's [identifier] method is 'rls'" in text
    tuned = parse_config(out.read_text().split("\n", 1)[1])
    assert tuned.identifier.method == "proposed"
    # in the log's units: the twins' truth is the batch LS's estimate in m, V and s, not counts, mV and ms
    assert "{'a': 8.0" in text or "{'a': 7.99" in text


PENDULUM = """
[plant]
parameters = ["a", "g", "b"]
regressor = ["-velocity", "-sin(position)", "input"]
theta = [0.5, 20.0, 15.0]

[controller]
kp = 10.0
kd = 0.8
velocity_source = "difference"

[reference]
kind = "sines"
amplitudes = [0.8, 0.4]
frequencies = [1.5, 3.5]

[sensor]
encoder_ppr = 4096

[simulation]
duration = 6.0
sample_time = 0.002
"""


def test_the_controller_check_leaves_out_a_spike_the_fault_guard_removes():
    from servoid.consistency import controller_consistency

    log = servoid.simulate(parse_config(PENDULUM))
    log.position[2000] += np.deg2rad(30.0)           # one corrupted sample in the log, not in the loop
    plain = controller_consistency(log, parse_config(PENDULUM))
    guarded = controller_consistency(log, parse_config(PENDULUM + "\n[faults]\nspike = 0.2\n"))
    # without [faults] spike the one sample spoils the check (it cannot know); with it the sample is a dropout to
    # the guard, and the check said "no PD law of this form reproduces it" (530 % rms mismatch) beside "spikes 1"
    assert not plain.consistent and plain.mismatch > 1.0
    assert guarded.consistent and guarded.warning is None and guarded.mismatch < 0.01


def test_a_cell_written_as_a_numpy_repr_is_quoted_as_the_file_holds_it(tmp_path):
    # a logger of the user's own that wrote f"{x!r}" with numpy 2: the message said "'0.0' is not a number"
    path = tmp_path / "log.csv"
    path.write_text("t,position,reference,input\n0,0,np.float64(0.0),1\n0.001,0,1,1\n")
    with pytest.raises(servoid.ServoidError) as err:
        servoid.read_log(path)
    msg = str(err.value)
    assert "'np.float64(0.0)' is not a number" in msg and "numpy number's repr()" in msg
    assert "x = 1.5" in str(servoid.ServoidError(f"x = {np.float64(1.5)!r}"))     # a message's own numbers stay plain


@slow_without_jit
def test_a_resume_on_a_grown_log_says_its_weights_were_chosen_on_the_shorter_record(tmp_path, monkeypatch):
    import servoid.weight_choice

    monkeypatch.setattr(servoid.weight_choice, "AUTO_WEIGHTS", "choose")      # the pure-Python run's "rule"
    text = STAGE.format(amp=0.02, seed=3).replace('weights = "rule"\n', "").replace("duration = 2.0", "duration = 4.0")
    cfg = parse_config(text + LOG)
    whole = servoid.read_log(_stage_csv(tmp_path / "a.csv", dropouts=False, duration=4.0), cfg.log)
    part = servoid.read_log(_stage_csv(tmp_path / "p.csv", rows=2000, dropouts=False, duration=4.0), cfg.log)
    ck = tmp_path / "ck.npz"
    first = identify_streaming(part, cfg, checkpoint=ck)
    full = identify_streaming(whole, cfg)
    resumed = identify_streaming(whole, cfg, resume=ck)
    # on the first 2 s the choice is half the rule's bandwidth, on the whole 4 s the rule's: the resumed run keeps the
    # first, and said "the estimates are those of an uninterrupted run" (fc 0.69 % off against 0.004 % on 12 s)
    assert first.settings["weight_choice"]["chosen_factor"] != full.settings["weight_choice"]["chosen_factor"]
    assert not np.array_equal(resumed.theta, full.theta)
    assert resumed.settings["weight_choice"]["chosen_on_samples"] == 2000
    msg = next(w for w in resumed.warnings if w.startswith("resumed at sample 2000 of 4001"))
    assert "weights chosen on the first 2000 samples" in msg and "may give other estimates" in msg
    # a run on its own log: its checkpoints say the weights were chosen on all of it (a resume of it has no caveat)
    identify_streaming(whole, cfg, checkpoint=ck, checkpoint_every=1500)
    import json

    with np.load(ck) as z:
        meta = json.loads(str(z["__meta__"]))
    assert meta["sample"] == 4001 and meta["weights_samples"] == 4001


def test_a_sweep_counts_a_trial_the_fault_guard_stopped_as_failed():
    from servoid.experiments.montecarlo import SweepSpec, run_sweep, summarize

    # theta0 at half the truth and [faults] diverge = 1: the guard stops every trial at g beyond 11 (g = 20)
    raw = tomllib.loads(PENDULUM.replace("duration = 6.0", "duration = 2.0") + "\n[faults]\ndiverge = 1.0\n")
    spec = SweepSpec(raw, trials=2, seed=0, noise_std=(1e-4,), encoder_ppr=(None,), perturb=0.0, method="proposed",
                     every=10, keep_history=False)
    res = run_sweep(spec, cores=1, progress=None)
    # counted a success with its estimates frozen where the guard stopped them (b -99.8 %, "failed 0")
    assert [t.status for t in res.trials] == [3, 3]
    assert "2       2" in summarize(res).to_text()


def test_validate_of_parameters_with_the_input_gain_at_zero_says_so(tmp_path):
    cfg = parse_config(STAGE.format(amp=0.02, seed=3))
    log = servoid.simulate(cfg)
    # the re-simulation never moved and the verdict divided by its zero errors: ZeroDivisionError
    with pytest.raises(servoid.ServoidError, match="the input's parameter b is 0, so the controller's command never "
                                                   "reaches the plant"):
        servoid.validate(log, cfg, {"a": 8.0, "b": 0.0, "fc": 0.05})


def test_a_checkpoint_of_another_configuration_names_the_sections_that_differ(stage):
    cfg, tmp = stage
    part = servoid.read_log(_stage_csv(tmp / "p.csv", rows=1200), cfg.log)
    ck = tmp / "ck.npz"
    identify_streaming(part, cfg, checkpoint=ck)
    # the scale corrected from um to mm counts, and the fault handling changed: "another configuration" said neither
    other = parse_config(STAGE.format(amp=0.02, seed=3) + LOG.replace("position_scale = 1e-6", "position_scale = 1e-3")
                         .replace("max_gap = 5", "max_gap = 8"))
    whole = servoid.read_log(_stage_csv(tmp / "a.csv"), other.log)
    with pytest.raises(servoid.ServoidError, match=r"another configuration \(the \[faults\], \[log\] section\(s\) "
                                                   r"differ\)"):
        identify_streaming(whole, other, resume=ck)


def test_a_resume_on_a_grown_log_whose_mean_step_moved_goes_on_at_the_checkpoint_s(tmp_path, monkeypatch):
    # a logger's epoch clock in ms: the mean step of 5000 rows and of 12001 differ in the last digits, and the resume
    # was refused as "written with other settings of the estimator ... servoid 0.1.0 derived them differently".  A
    # clock of fractional ms (whole numbers are now read exactly from their first row: their mean steps agree)
    cfg = parse_config(STAGE.format(amp=0.02, seed=3) + LOG)
    text = _stage_csv(tmp_path / "a.csv").read_text().splitlines()
    rows = text[:2] + [f"{int(r.split(',', 1)[0]) + 1735000000000.25!r},{r.split(',', 1)[1]}" for r in text[2:]]
    (tmp_path / "e.csv").write_text("\n".join(rows) + "\n")
    (tmp_path / "p.csv").write_text("\n".join(rows[:1602]) + "\n")
    whole, part = (servoid.read_log(tmp_path / f, cfg.log) for f in ("e.csv", "p.csv"))
    assert part.sample_time != whole.sample_time and abs(part.sample_time / whole.sample_time - 1) < 1e-6
    ck = tmp_path / "ck.npz"
    identify_streaming(part, cfg, checkpoint=ck)
    resumed = identify_streaming(whole, cfg, resume=ck)
    assert resumed.settings["resumed_sample_time"] == part.sample_time
    assert any(f"at the checkpoint's sample time {part.sample_time!r} s" in w for w in resumed.warnings)
    # and the run it continues: the record the checkpoint started on, grown, at that record's sample time
    np.testing.assert_allclose(resumed.theta, servoid.identify(whole, cfg).theta, rtol=1e-6)
    # with weights chosen on the shorter record, both are said (the sample time inside the sentence the weights'
    # rewording replaces lost it)
    # the weights chosen as by default (the suite without the JIT sets the rule instead, conftest.py)
    monkeypatch.setattr(servoid.weight_choice, "AUTO_WEIGHTS", "choose")
    chosen = parse_config((STAGE.format(amp=0.02, seed=3) + LOG).replace('weights = "rule"\n', ""))
    ck2 = tmp_path / "ck2.npz"
    identify_streaming(part, chosen, checkpoint=ck2)
    (w,) = [w for w in identify_streaming(whole, chosen, resume=ck2).warnings if w.startswith("resumed at sample")]
    assert f"at the checkpoint's sample time {part.sample_time!r} s" in w and "weights chosen on the first 1600" in w, w


def test_a_log_moved_or_renamed_resumes_its_checkpoint_and_another_record_is_still_refused(stage):
    """``[log] path`` moved with the file (a log copied to another disk) made the checkpoint 'another configuration';
    a checkpoint that holds its record's digests now knows the record by its samples, so the moved log resumes, to
    the last bit, and another record under the old name is still refused by those digests."""
    import shutil

    _, tmp = stage
    a, part, b = _stage_csv(tmp / "a.csv"), _stage_csv(tmp / "a-part.csv", rows=1200), \
        _stage_csv(tmp / "b.csv", amp=0.025, seed=4)
    text = STAGE.format(amp=0.02, seed=3) + LOG.replace("[log]\n", "[log]\npath = \"{path}\"\n")
    cfg_part = parse_config(text.format(path=str(part)))
    ck = tmp / "ck.npz"
    identify_streaming(servoid.read_log(part, cfg_part.log), cfg_part, checkpoint=ck, checkpoint_every=500)
    moved = tmp / "elsewhere" / "renamed.csv"
    moved.parent.mkdir()
    shutil.copy(a, moved)
    cfg_moved = parse_config(text.format(path=str(moved)))
    whole = servoid.read_log(moved, cfg_moved.log)
    resumed = identify_streaming(whole, cfg_moved, resume=ck)
    np.testing.assert_array_equal(resumed.theta, servoid.identify(whole, cfg_moved).theta)
    cfg_b = parse_config(text.format(path=str(b)))
    with pytest.raises(servoid.ServoidError, match="written on another record"):
        identify_streaming(servoid.read_log(b, cfg_b.log), cfg_b, resume=ck)
    # another setting of [log] is still another configuration
    cfg_scaled = parse_config(text.format(path=str(moved)).replace("input_scale = 0.001", "input_scale = 0.002"))
    with pytest.raises(servoid.ServoidError, match=r"another configuration \(the \[log\] section"):
        identify_streaming(servoid.read_log(moved, cfg_scaled.log), cfg_scaled, resume=ck)
