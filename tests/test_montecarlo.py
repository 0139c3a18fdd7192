"""Batch engine and sweeps: the fused kernel equals the Python pipeline, seeds are explicit,
local and Dask runs agree, and the compiled closed loop matches its numpy twin."""

import contextlib
import copy
import os

import numpy as np
import pytest
from conftest import example_raw, short_example, sigint_as
from naive import regressor as naive_regressor
from naive import rk4_hold as naive_rk4

import servoid
from servoid.cli import main
from servoid.experiments.montecarlo import SweepSpec, cell_label, run_sweep, summarize
from servoid.errors import ServoidError
from servoid.io.config import parse_config


def _raw(duration=2.0, **sensor):
    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = duration
    raw["sensor"].update(sensor)
    return raw


def test_fused_trial_equals_simulate_then_identify():
    raw = _raw(noise_std=1e-4)
    r = run_sweep(SweepSpec(raw, trials=1, seed=3), cores=1, progress=None).trials[0]
    # the same trial through the Python pipeline: child 0 of SeedSequence([3, 0]) drives the noise
    cfg = parse_config(copy.deepcopy(raw))
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([3, 0]).spawn(1)[0]))
    res = servoid.identify(servoid.simulate(cfg, rng=rng), cfg)
    np.testing.assert_array_equal(r.theta, res.theta)


def test_a_trial_without_weights_runs_the_rules_as_on_line_use_does():
    """A configuration that gives no proposed-method weights: ``identify`` chooses them on twins of the record, a
    sweep's trial (an on-line run, compiled or not) runs the rule's, as ``weights = "rule"`` does."""
    raw = _raw(noise_std=1e-4)
    for sec in ("proposed", "proposed-corrected"):
        for k in ("mu1", "mu2", "mu3"):
            raw["identifier"].get(sec, {}).pop(k, None)
    r = run_sweep(SweepSpec(raw, trials=1, seed=3), cores=1, progress=None).trials[0]
    rule = copy.deepcopy(raw)
    rule["identifier"]["weights"] = "rule"
    rule["identifier"]["uncertainty"] = "none"
    cfg = parse_config(rule)
    rng = np.random.Generator(np.random.PCG64(np.random.SeedSequence([3, 0]).spawn(1)[0]))
    res = servoid.identify(servoid.simulate(cfg, rng=rng), cfg)
    np.testing.assert_array_equal(r.theta, res.theta)


def test_trials_depend_only_on_seed_and_index_not_on_chunking():
    spec = SweepSpec(_raw(1.0, noise_std=1e-4), trials=6, seed=11, perturb=0.05)
    a = run_sweep(spec, cores=1, chunk=1, progress=None)
    b = run_sweep(spec, cores=2, chunk=4, progress=None)
    for x, y in zip(a.trials, b.trials):
        np.testing.assert_array_equal(x.theta, y.theta)
        np.testing.assert_array_equal(x.theta_true, y.theta_true)
    assert len({tuple(t.theta_true) for t in a.trials}) == 6


def test_sweep_on_a_local_dask_cluster_gives_the_same_numbers():
    pytest.importorskip("dask.distributed")
    spec = SweepSpec(_raw(1.0, noise_std=1e-4), trials=4, seed=5)
    local = run_sweep(spec, cores=1, progress=None)
    dask = run_sweep(spec, cores=2, dask="local", progress=None)
    assert dask.backend.startswith("dask")
    for x, y in zip(local.trials, dask.trials):
        np.testing.assert_array_equal(x.theta, y.theta)


def test_summary_statistics(rng):
    spec = SweepSpec(_raw(1.0), trials=3, seed=1, noise_std=(0.0, 1e-4))
    res = run_sweep(spec, cores=1, progress=None)
    t = summarize(res)
    assert len(t.rows) == 2 * 4
    first = res.trials[0]
    err = 100 * (first.theta - first.theta_true) / first.theta_true
    assert t.rows[0][4] == pytest.approx(err[0])      # bias of a, cell 0 (identical trials without noise)
    assert t.rows[0][5] == pytest.approx(0.0, abs=1e-12)


def test_a_sweep_results_repr_is_a_notebooks_summary():
    # before: the dataclass's repr, the spec's whole configuration and every trial's arrays (about 220 characters a
    # trial: a 1000-trial run_sweep(...) echoed some 200 000)
    from servoid.experiments.montecarlo import SweepResult, TrialResult

    spec = SweepSpec(_raw(1.0), trials=500, noise_std=(0.0, 1e-4))
    ok = TrialResult(0, 0, np.array([0.35, 87.0, 13.2, 0.5]), np.array([0.351, 87.1, 13.2, 0.5]), np.full(4, 2.5), 0)
    trials = [ok] * 999 + [TrialResult(1, 499, ok.theta_true, np.full(4, np.nan), np.full(4, np.nan), 1)]
    text = repr(SweepResult(spec, ("a", "b", "c", "beta"), trials, 12.34, "2 processes, fused kernel"))
    assert text == ("<SweepResult: method proposed, 1000 trials in 2 cells, 1 failed, 12.3 s on 2 processes, fused "
                    "kernel; .table() shows it>")


def test_sweep_cli_writes_outputs(tmp_path, capsys):
    cfg = short_example(tmp_path, "servo-benchmark")
    assert main(["sweep", cfg, "--trials", "2", "--cores", "1", "--out", str(tmp_path),
                 "--noise-std", "0,1e-4"]) == 0
    for name in ("sweep.csv", "sweep.json", "trials.csv", "sweep.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert main(["sweep", cfg, "--trials", "2", "--noise-std", "a,b"]) == 2
    assert "--noise-std" in capsys.readouterr().err


def _naive_closed_loop(theta, codes, params, x0, v0, h, n, substeps, kp, kd, amp, freq, step):
    """The sampled loop with numpy: PD on the quantized position, RK4 with the input held."""
    x, v, rows = x0, v0, []
    for k in range(n):
        t = k * h
        r = float(sum(m * np.sin(w * t) for m, w in zip(amp, freq)))
        rv = float(sum(m * w * np.cos(w * t) for m, w in zip(amp, freq)))
        y = step * np.rint(x / step)
        u = kp * (r - y) + kd * (rv - v)
        rows.append((y, u, x, v, theta @ naive_regressor(codes, params, x, v, u)))
        x, v = naive_rk4(theta, codes, params, x, v, u, h, substeps)
    return np.array(rows)


def test_compiled_closed_loop_matches_its_numpy_twin():
    from servoid.simulation.closed_loop import plant_substeps

    cfg = parse_config(_raw(0.5))
    log = servoid.simulate(cfg)
    twin = _naive_closed_loop(np.array(cfg.plant.theta), cfg.plant.phi.codes, cfg.plant.phi.params, 0.0, 0.0,
                              1e-3, len(log), plant_substeps(cfg.plant, cfg.simulation), 1.0, 0.1,
                              cfg.reference.amplitudes, cfg.reference.frequencies, cfg.sensor.step)
    np.testing.assert_allclose(log.true_position, twin[:, 2], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(log.input, twin[:, 1], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(log.true_acceleration, twin[:, 4], rtol=1e-11, atol=1e-12)


def test_decimated_histories_on_request(tmp_path):
    spec = SweepSpec(_raw(1.0), trials=2, seed=0, every=100, keep_history=True)
    res = run_sweep(spec, cores=1, progress=None)
    assert res.trials[0].history.shape == (11, 4)
    np.testing.assert_array_equal(res.trials[0].history[-1], res.trials[0].theta)   # row k = 1000, the last
    assert SweepSpec(_raw(1.0), trials=1).every == 10 and run_sweep(SweepSpec(_raw(1.0), trials=1), cores=1,
                                                                      progress=None).trials[0].history is None
    out = tmp_path / "h.npz"
    assert main(["sweep", short_example(tmp_path, "servo-benchmark"), "--trials", "2", "--cores", "1", "--every",
                 "1000", "--history", str(out)]) == 0
    with np.load(out) as z:
        assert z["history"].shape == (2, 4, 4) and int(z["every"]) == 1000


@pytest.mark.parametrize("kw, flag", [({"every": 0}, "--every"), ({"seed": -1}, "--seed"), ({"trials": 0}, "--trials"),
                                      ({"encoder_ppr": (1.5,)}, "--encoder-ppr"), ({"perturb": -0.1}, "--perturb"),
                                      ({"resolution": (0.0,)}, "--resolution"),
                                      ({"resolution": (1e-6,), "encoder_ppr": (1000,)}, "--encoder-ppr and --resolution")])
def test_sweep_arguments_are_validated(kw, flag):
    with pytest.raises(servoid.ServoidError, match=flag):
        SweepSpec(_raw(1.0), **kw)


def test_a_sweep_of_sensor_steps_in_the_positions_own_units(tmp_path):
    """A linear stage in metres: --encoder-ppr could only put 2 pi / ppr (a step in rad) on it; --resolution gives the
    step in the position's units (a review's stage, 1 um)."""
    spec = SweepSpec(_raw(1.0), trials=1, resolution=(1e-6, 1e-5))
    cells = spec.cells()
    assert [spec.cell_config(c).sensor.step for c in cells] == [1e-6, 1e-5]
    assert spec.sensor_labels() == ["step 1e-06", "step 1e-05"] and cell_label(cells[1]) == "noise cfg, step 1e-05"
    assert SweepSpec(_raw(1.0), trials=1).sensor_labels() == ["ppr cfg"]
    out = tmp_path / "o"
    assert main(["sweep", short_example(tmp_path, "servo-benchmark"), "--trials", "1", "--cores", "1",
                 "--resolution", "0.001,0.01", "--out", str(out), "--quiet"]) == 0
    text = (out / "sweep.csv").read_text()
    assert "step 0.001" in text and "step 0.01" in text


@pytest.mark.parametrize("method", ["proposed", "proposed-corrected"])
def test_ctrl_c_in_a_one_core_sweep_ends_interrupted_with_130_and_no_output(tmp_path, method):
    # SIGINT while the fused kernel runs: numba's call of a kernel that takes a Generator runs Python code,
    # where the KeyboardInterrupt used to be raised and lost (SystemError ... returned a result with an
    # exception set, rc 1); now it is raised after the call
    import os
    import signal
    import subprocess
    import sys
    import time

    src = os.path.join(os.path.dirname(servoid.__file__), os.pardir)
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    cmd = [sys.executable, "-c", "import sys; from servoid.cli import main; sys.exit(main())", "sweep",
           "servo-benchmark", "--trials", "4000", "--method", method, "--cores", "1", "--out", str(tmp_path / "out"),
           "--history", str(tmp_path / "h.npz")]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True,
                         preexec_fn=sigint_as("default"))
    try:
        line = ""
        while "started" not in line:           # the kernels are compiled or loaded before the bar starts
            line = p.stderr.readline()
            assert line, "the sweep ended before it started"
        time.sleep(1.0)
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
    finally:
        p.kill()
    assert p.returncode == 130, err
    assert "servoid: interrupted" in err and "SystemError" not in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="reads /proc")
@pytest.mark.parametrize("cores, sigint", [(1, "default"), (2, "default"), (2, "ignored")])
def test_sigterm_in_a_sweep_ends_it_as_ctrl_c_does_with_its_workers_and_no_output(tmp_path, cores, sigint):
    # kill PID (a batch system's time limit, systemctl stop) killed the command outright: on --cores 2 its two
    # workers were left waiting for jobs for ever (rc -15); now it ends as on Ctrl-C, workers first, rc 143; also
    # when SIGINT is ignored (a command started in the background of a script)
    import signal
    import subprocess
    import sys
    import time

    from test_parallel import children, wait_gone

    src = os.path.join(os.path.dirname(servoid.__file__), os.pardir)
    env = dict(os.environ, PYTHONPATH=os.path.abspath(src))
    cmd = [sys.executable, "-c", "import sys; from servoid.cli import main; sys.exit(main())", "sweep",
           "servo-benchmark", "--trials", "4000", "--noise-std", "1e-4", "--cores", str(cores), "--out",
           str(tmp_path / "out")]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=env, text=True,
                         preexec_fn=sigint_as(sigint))
    workers = []
    try:
        line = ""
        while "started" not in line:
            line = p.stderr.readline()
            assert line, "the sweep ended before it started"
        time.sleep(1.0)
        workers = children(p.pid)
        assert len(workers) == (2 if cores == 2 else 0)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=60)
        assert wait_gone(workers)
    finally:
        p.kill()
        for w in workers:
            with contextlib.suppress(OSError):
                os.kill(w, signal.SIGKILL)
    assert p.returncode == 143, err
    assert "servoid: terminated (SIGTERM)" in err and "Traceback" not in err and "SystemError" not in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("method", ["proposed", "rls"])
def test_a_sweep_whose_identifier_never_starts_is_refused_as_identify_refuses_it(method):
    # a 0.3 s record, shorter than the 0.7 s window's warm-up (and rls's filter start-up): identify refuses it; the
    # fused trials ended at theta0 and the table read a 20-50 % "bias" with no trial failed
    raw = _raw(duration=0.3, noise_std=1e-4)
    with pytest.raises(ServoidError, match=r"sweep trial 0 of cell 'noise cfg, ppr cfg' \(seed 5, method "
                                           rf"{method}\): the identifier never started"):
        run_sweep(SweepSpec(raw, trials=3, seed=5, method=method), cores=1, progress=None)


def test_an_identification_error_in_a_worker_names_the_trial_its_cell_and_the_seed():
    # raised in a worker process, the batch LS's refusal reached the user as the bare message
    raw = _raw(duration=0.3)
    raw["identifier"]["batch-ls"] = {"skip_start": 200, "skip_end": 200}
    with pytest.raises(ServoidError, match=r"^sweep trial 0 of cell 'noise 0.0001, ppr cfg' \(seed 1, method "
                                           r"batch-ls\): the record has 301 samples"):
        run_sweep(SweepSpec(raw, trials=2, seed=1, method="batch-ls", noise_std=(1e-4,)), cores=2, progress=None)


def test_the_note_says_how_much_of_the_time_went_into_the_kernels(monkeypatch):
    # a first run's note read "40 trials in 80.5 s" where the trials took 1.2 s and the compilation the rest
    import time

    from servoid.experiments.fused import FusedTrial

    load = FusedTrial.load

    def slow_load(self):
        time.sleep(1.0)                         # a compilation, or a slow disk cache
        load(self)

    monkeypatch.setattr(FusedTrial, "load", slow_load)
    res = run_sweep(SweepSpec(_raw(duration=0.5), trials=1), cores=1, progress=None)
    assert 1.0 <= res.load_seconds <= res.seconds
    assert "of it compiling or loading the kernels" in summarize(res).note
    assert f"{res.load_seconds:.1f} s of it" in summarize(res).note


def test_a_perturbation_never_flips_a_sign_and_small_ones_are_the_plain_gaussian():
    from servoid.experiments.montecarlo import perturbed

    theta = np.array([12.0, 0.3, -0.15, 600.0])
    rng = np.random.default_rng(4)
    draws = np.array([perturbed(theta, 0.8, rng) for _ in range(4000)])
    factor = draws / theta
    assert np.all(factor > 0) and np.all(factor < 2)
    # before: theta * (1 + 0.8 z) flipped a sign in 10.6 % of the parameters
    a, b = np.random.default_rng(9), np.random.default_rng(9)
    assert np.array_equal(perturbed(theta, 0.05, a), theta * (1 + 0.05 * b.standard_normal(4)))


@pytest.mark.parametrize("method", ["proposed", "batch-ls"])      # the fused kernel, the Python pipeline
def test_a_trial_whose_loop_diverges_counts_as_failed_and_stays_out_of_the_statistics(method):
    # b < 0: positive feedback; over 2 s the position grows to about 1e8, finite, far off the reference (perturbed, so
    # that the sweep runs its trials: an unperturbed plant whose loop diverges is refused before them, below)
    raw = _raw(2.0)
    raw["plant"]["theta"] = [0.35, -87.0, 13.2, 0.5]
    res = run_sweep(SweepSpec(raw, trials=2, method=method, perturb=1e-3), cores=1, progress=None)
    assert [r.status for r in res.trials] == [1, 1]
    table = summarize(res)
    cols = table.columns
    for row in table.rows:
        assert row[cols.index("failed")] == 2 and np.isnan(row[cols.index("bias %")])
    good = summarize(run_sweep(SweepSpec(_raw(2.0), trials=2, method=method), cores=1, progress=None))
    assert all(row[cols.index("failed")] == 0 for row in good.rows)


def test_a_sweep_of_a_loop_that_diverges_is_refused_before_its_trials():
    # a user's config sampled at 1 s: every trial failed (24 s for 4), the table blank and no cause given
    raw = _raw(15.0)
    raw["simulation"]["sample_time"] = 1.0
    raw["controller"]["kp"] = 50.0
    with pytest.raises(servoid.ConfigError, match=r"controller = \{kp = 50\.0, kd = 0\.1\}: the closed loop does not "
                                                  r"follow the reference"):
        run_sweep(SweepSpec(raw, trials=2, seed=0), cores=1, progress=None)


def test_a_row_of_trials_csv_reruns_alone_from_its_cell_trial_and_seed(tmp_path):
    """trials.csv names each trial's cell (index and label), its index, the sweep's seed and its status in words,
    and run_trial reruns that row alone to the same estimates (the file held the cell's index and a bare status,
    and nothing reran one trial)."""
    import csv

    from servoid.experiments.montecarlo import run_trial, trial_results

    spec = SweepSpec(_raw(1.0), trials=3, seed=4, noise_std=(0.0, 1e-4), perturb=0.05)
    res = run_sweep(spec, cores=1, progress=None)
    path = tmp_path / "trials.csv"
    path.write_text(trial_results(res).to_csv())
    with path.open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6
    row = rows[5]
    assert row["cell label"] == cell_label(spec.cells()[1]) == "noise 0.0001, ppr cfg"
    # a noise of 0 as %g prints it, beside the other cells (it read "noise 0.0")
    assert rows[0]["cell label"] == cell_label(spec.cells()[0]) == "noise 0, ppr cfg"
    assert row["status text"] == "ok"
    again = run_trial(SweepSpec(_raw(1.0), trials=3, seed=int(row["seed"]), noise_std=(0.0, 1e-4), perturb=0.05),
                      int(row["cell"]), int(row["trial"]))
    np.testing.assert_array_equal(again.theta, res.trials[5].theta)
    np.testing.assert_array_equal(again.theta_true, res.trials[5].theta_true)
    assert [float(row[f"est {n}"]) for n in res.parameters] == list(again.theta)
    with pytest.raises(ServoidError, match="run_trial index = 3: give a whole number from 0 to 2"):
        run_trial(spec, 1, 3)


def test_a_spec_without_a_method_runs_the_configurations_as_the_command_line_does():
    # the README's rerun of a trials.csv row, run_trial(SweepSpec(raw, seed=...), c, i), ran proposed on a config of
    # rls (SweepSpec's method defaulted to "proposed"), where `servoid sweep` runs the config's method: other numbers
    from servoid.experiments.montecarlo import run_trial

    raw = _raw(2.0, noise_std=1e-4)                      # rls's filter starts up after 1.38 s
    raw["identifier"]["method"] = "rls"
    spec = SweepSpec(raw, trials=1, seed=2)
    assert spec.method == "rls"
    np.testing.assert_array_equal(run_trial(spec, 0, 0).theta,
                                  run_trial(SweepSpec(raw, trials=1, seed=2, method="rls"), 0, 0).theta)
    del raw["identifier"]["method"]                      # a config that names none runs the default, proposed
    assert SweepSpec(raw, trials=1).method == "proposed"
    assert SweepSpec(raw, trials=1, method="kalman").method == "kalman"


@pytest.mark.parametrize("method", ["proposed", "rls", "batch-ls"])
def test_a_trials_record_and_configuration_identify_to_its_estimates(method):
    """trial_record gives a trial's log and configuration (the true parameters of that trial): identified without
    the assessment, as the sweep's trials are, the log gives the trial's estimates to the last bit, on the fused
    path (proposed, rls) and the Python pipeline's (batch-ls).  Before, nothing gave a trial's record: a failed row
    of trials.csv could only be rerun to the same numbers."""
    from servoid.experiments.montecarlo import run_trial, trial_record

    spec = SweepSpec(_raw(2.0), trials=3, seed=4, noise_std=(0.0, 1e-4), perturb=0.05, method=method)
    trial = run_trial(spec, 1, 2)
    log, raw = trial_record(spec, 1, 2)
    assert raw["plant"]["theta"] == list(trial.theta_true) and raw["identifier"]["method"] == method
    raw["identifier"].update(uncertainty="none", weights="rule")
    res = servoid.identify(log, parse_config(raw))
    np.testing.assert_array_equal(res.theta, trial.theta)
    # another trial is another record
    other, _ = trial_record(spec, 1, 1)
    assert not np.array_equal(other.position, log.position)
    with pytest.raises(ServoidError, match="trial cell = 2: give a whole number from 0 to 1"):
        trial_record(spec, 2, 0)


def test_sweep_trial_writes_a_record_that_identify_reads(tmp_path, capsys):
    """servoid sweep ... --trial CELL:INDEX --out DIR writes trial-CELL-INDEX.csv and .toml (whose [log] names the
    record, not the configuration's own columns) and prints the trial as the sweep ran it; identify -c reads them.
    A malformed --trial, or none of --out, is refused naming the form."""
    cfg = short_example(tmp_path, "servo-benchmark")
    out = tmp_path / "trials"
    base = ["sweep", cfg, "--trials", "3", "--noise-std", "0,1e-4", "--perturb", "0.05"]
    assert main(base + ["--trial", "1:2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "sweep trial 2 of cell 1 (noise 0.0001, ppr cfg), seed 0, method proposed: ok" in text
    assert (out / "trial-1-2.csv").stat().st_size > 0
    assert main(["identify", "-c", str(out / "trial-1-2.toml")]) == 0
    assert "true" in capsys.readouterr().out
    assert main(base + ["--trial", "2"]) == 2
    assert "give CELL:INDEX, e.g. 1:137" in capsys.readouterr().err
    assert main(base + ["--trial", "1:2"]) == 2
    assert "give --out DIR" in capsys.readouterr().err
    # written once: again without --force is refused, as every output is
    assert main(base + ["--trial", "1:2", "--out", str(out)]) == 2


def test_the_summary_note_defines_its_columns_and_the_cells_units():
    """The note defines bias, std, RMS, max, the 2 % band columns and a cell's noise and step (in the position's
    units, not rad or ppr): the table printed 'bias %' and 'noise 1e-06, step 1e-06' and said what neither was."""
    spec = SweepSpec(_raw(1.0), trials=2, seed=1, noise_std=(1e-4,), resolution=(1e-5,))
    t = summarize(run_sweep(spec, cores=1, progress=None))
    assert t.rows[0][0] == "noise 0.0001, step 1e-05"
    for term in ("100 (estimate - true) / true", "bias is its mean", "sample standard deviation (n - 1)",
                 "RMS its root mean square", "max |error| its largest", "median t2% is the median",
                 "in 2 % band at end the share", "sensor noise's standard deviation", "in the position's units",
                 "pulses per revolution"):
        assert term in t.note, term
    assert t.note.count("sample standard deviation") == 1


def test_a_config_with_a_resolution_names_its_cells_by_that_step_not_ppr():
    """A linear stage's config gives [sensor] resolution (metres): its cells read 'ppr cfg', an encoder's pulses
    per revolution it does not have; they now read its step, and the cell's config is the config itself."""
    raw = _raw(1.0, noise_std=1e-4)
    raw["sensor"].pop("encoder_ppr")
    raw["sensor"]["resolution"] = 1e-5
    spec = SweepSpec(raw, trials=1)
    assert spec.sensor_labels() == ["step 1e-05"] and cell_label(spec.cells()[0]) == "noise cfg, step 1e-05"
    assert spec.cell_config(spec.cells()[0]).sensor == parse_config(copy.deepcopy(raw)).sensor
    assert SweepSpec(_raw(1.0), trials=1).sensor_labels() == ["ppr cfg"]       # an encoder's config: as before
    both = _raw(1.0)
    both["sensor"]["resolution"] = 1e-5                  # both keys: still refused by the config, not hidden
    with pytest.raises(ServoidError):
        SweepSpec(both, trials=1).cell_config(SweepSpec(both, trials=1).cells()[0])
