"""Review r1: the sweep, tune, validate and demo commands on a user's own plants (defects found and fixed)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import servoid
from servoid.cli import main
from servoid.io.config import tomllib   # tomli on Python 3.10
from conftest import slow_without_jit

SRC = str(Path(servoid.__file__).resolve().parent.parent)


def test_python_dash_m_servoid_runs_the_cli():
    # README and the review brief run `python -m servoid ...`; without __main__.py it was "No module named
    # servoid.__main__; 'servoid' is a package and cannot be directly executed"
    env = dict(os.environ, PYTHONPATH=SRC + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-m", "servoid", "--help"], capture_output=True, text=True, env=env,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert "sweep" in out.stdout and "tune" in out.stdout


SHORT = """
[plant]
parameters = ["a", "b", "k", "fc", "beta"]
regressor = ["-velocity", "input", "-position", "-tanh(100*velocity)", "1"]
theta = [2.0, 120.0, 3.0, 4.0, 0.7]
[controller]
kp = 1.875
kd = 0.158
[reference]
kind = "sines"
amplitudes = [0.8, 0.4]
frequencies = [1.5, 3.1]
[sensor]
encoder_ppr = 20000
[simulation]
duration = 0.6
sample_time = 0.001
[identifier]
theta0 = [1.2, 168.0, 1.8, 5.6, 0.42]
uncertainty = "none"
[identifier.differentiator]
kind = "algebraic"
window = 0.2
"""


@pytest.fixture
def stage(tmp_path):
    p = tmp_path / "stage.toml"
    p.write_text(SHORT)
    return p


@pytest.mark.slow  # about 2 s: a simulation, an identification and a figure
def test_demo_with_a_config_path_writes_into_out(tmp_path, stage, monkeypatch):
    # `servoid demo --example /abs/stage.toml --out demo` wrote /abs/stage.toml.json beside the config (Path(out) /
    # an absolute path is that path) and left --out empty
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "demo"
    assert main(["demo", "--example", str(stage), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["stage.json", "stage.png"]
    assert not (tmp_path / "stage.toml.json").exists()


def test_sweep_interrupted_while_writing_leaves_no_outputs(tmp_path, stage, monkeypatch):
    # Ctrl-C while sweep.png was drawn left sweep.csv, sweep.json and trials.csv, and the rerun without --force
    # refused them as existing outputs
    import servoid.plotting.sweep as plotting

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(plotting, "plot_sweep", interrupted)
    out = tmp_path / "sw"
    hist = tmp_path / "h.npz"
    assert main(["sweep", str(stage), "--trials", "1", "--cores", "1", "--quiet", "--out", str(out),
                 "--history", str(hist)]) == 130
    assert not hist.exists()
    assert [p.name for p in out.iterdir()] == []


def test_sweep_unwritable_out_is_named_before_the_trials(tmp_path, stage, monkeypatch, capsys):
    # `--out /proc/x` ran every trial and then failed with "No such file or directory (/proc/x)"
    import servoid.experiments.montecarlo as mc

    def never(*a, **k):
        raise AssertionError("the trials ran before the output folder was checked")

    monkeypatch.setattr(mc, "run_sweep", never)
    blocker = tmp_path / "ro"
    blocker.mkdir()
    monkeypatch.setattr("servoid.atomic.tempfile.mkstemp", lambda *a, **k: (_ for _ in ()).throw(
        PermissionError(13, "Permission denied")))
    assert main(["sweep", str(stage), "--trials", "1", "--out", str(blocker / "x")]) != 0
    err = capsys.readouterr().err
    assert "--out" in err and "cannot be written" in err


def _sweep(raw_text, **kw):
    from servoid.experiments.montecarlo import SweepSpec, run_sweep

    return run_sweep(SweepSpec(tomllib.loads(raw_text), **kw), cores=1)


def test_sweep_with_a_true_zero_parameter_reports_nan_not_inf(recwarn):
    # a plant without an offset (beta = 0): the table said bias inf, "in 2 % band at end" 0 %, and the figure leaked
    # "RuntimeWarning: divide by zero"; identify's table shows NaN for the same parameter
    import math

    from servoid.experiments.montecarlo import summarize
    from servoid.plotting.sweep import plot_sweep

    res = _sweep(SHORT.replace("0.7]\n[controller]", "0.0]\n[controller]"), trials=2, noise_std=(1e-5,))
    table = summarize(res)
    beta = [r for r in table.rows if r[1] == "beta"][0]
    assert all(math.isnan(v) for v in beta[4:]), beta
    assert "True value 0 (beta)" in table.note
    plot_sweep(res)
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_sweep_of_identical_trials_says_so():
    # no noise and no perturbation: every trial is the same run (std 0 %), and nothing said so
    from servoid.experiments.montecarlo import summarize

    note = summarize(_sweep(SHORT, trials=3)).note
    assert "are the same run" in note and "--noise-std or --perturb" in note
    assert "same run" not in summarize(_sweep(SHORT, trials=3, noise_std=(1e-5,))).note


@pytest.fixture(scope="module")
def stage_log():
    cfg = servoid.load_config(SHORT)
    return cfg, servoid.simulate(cfg)


@pytest.mark.parametrize("value", [True, "2.0"])
def test_validate_refuses_a_parameter_that_is_not_a_json_number(stage_log, value):
    # {"a": true} was re-simulated as a = 1.0 and {"a": "2.0"} as 2.0, without a word
    cfg, log = stage_log
    params = {"a": value, "b": 120.0, "k": 3.0, "fc": 4.0, "beta": 0.7}
    with pytest.raises(servoid.ServoidError, match=r"parameters: a = .* is not a number"):
        servoid.validate(log, cfg, params)


def test_validate_names_the_parameters_when_their_re_simulation_diverges(stage_log):
    # b = 1e6 in the JSON: "config: controller = {kp = 1.875, kd = 0.158}: the closed loop diverged ...; use gains
    # that stabilise this plant" blamed the gains that ran the record
    cfg, log = stage_log
    params = {"a": 2.0, "b": 1e6, "k": 3.0, "fc": 4.0, "beta": 0.7}
    with pytest.raises(servoid.ServoidError) as err:
        servoid.validate(log, cfg, params)
    msg = str(err.value)
    assert msg.startswith("parameters: ") and "1000000.0" in msg and "re-simulation diverged" in msg
    assert "use gains" not in msg


def test_tune_window_is_written_without_float_noise():
    # 2 * 0.004 * 87 = 0.6960000000000001 was written to the tuned TOML as is
    from servoid.experiments.tuning import _snap

    assert _snap(0.7, 0.004) == 0.696
    assert repr(_snap(0.4, 0.003)) == "0.402"


def test_tune_names_dropouts_as_its_own_limit(stage_log):
    # the batch LS's message said "use an on-line method, which bridges or skips them": tune has no such choice
    import dataclasses

    from servoid.experiments.tuning import tune

    cfg, log = stage_log
    position = log.position.copy()
    position[[100, 200, 300]] = np.nan
    log = dataclasses.replace(log, position=position, nan_columns=("position",))
    with pytest.raises(servoid.ServoidError, match=r"^tune: the log has 3 dropped position samples"):
        tune(log, cfg, budget=1, twins=1, cores=1)


def test_tune_warns_when_even_the_best_choice_misses_the_tolerance(tmp_path, stage, capsys):
    # the best of the grid was printed as "best: ..." with nothing said when it was still tens of % off
    log = tmp_path / "log.csv"
    cfg = tmp_path / "strict.toml"
    cfg.write_text(SHORT.replace('uncertainty = "none"', 'uncertainty = "none"\ntolerance = 1e-9')
                   .replace("duration = 0.6", "duration = 2.0"))
    assert main(["simulate", str(cfg), "-o", str(log)]) == 0
    assert main(["tune", str(log), "-c", str(cfg), "--budget", "1", "--twins", "1", "--cores", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "warning: the best choice is still" in out and "above the tolerance of 1e-09 %" in out


def test_progress_goes_to_the_current_stderr_not_the_one_at_import():
    # Progress(stream=sys.stderr) and run_sweep(progress=sys.stderr) bound the stderr of import time:
    # under contextlib.redirect_stderr the lines went elsewhere, and after a test runner's capture closed that
    # stream the next sweep failed with "ValueError: I/O operation on closed file"
    import contextlib
    import io

    from servoid.progress import Progress

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        with Progress(2, "sweep", unit="trials") as bar:
            bar.advance()
            bar.advance()
    assert "sweep: started, 2 trials" in buf.getvalue()


@slow_without_jit
def test_sweep_of_an_off_line_method_has_no_time_to_the_band():
    # batch-ls's estimate is held from t = 0: the table said "median t2% (s)" 0, instant convergence
    import math

    from servoid.experiments.montecarlo import summarize

    table = summarize(_sweep(SHORT.replace("duration = 0.6", "duration = 2.0"), trials=2, noise_std=(1e-5,),
                             method="batch-ls"))
    assert all(math.isnan(r[8]) for r in table.rows)
    assert "batch-ls is off-line" in table.note


def test_sweep_cells_name_the_encoder_as_a_whole_number():
    # --encoder-ppr 4096 was shown as "ppr 4096.0"
    from servoid.experiments.montecarlo import summarize

    table = summarize(_sweep(SHORT, trials=1, encoder_ppr=(4096.0,), noise_std=(1e-5,)))
    assert table.rows[0][0] == "noise 1e-05, ppr 4096"


def test_simulate_warns_when_the_command_sits_at_its_limit(tmp_path, capsys):
    # saturation = 0.01 on the stage: the command at the limit on nearly every sample, the position nowhere near
    # the reference, and "wrote log.csv: ... samples" was all simulate said
    cfg = tmp_path / "sat.toml"
    cfg.write_text(SHORT.replace("kd = 0.158", "kd = 0.158\nsaturation = 0.01"))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "log.csv")]) == 0
    out = capsys.readouterr().out
    assert "warning: the command is at controller.saturation = 0.01 on" in out
    cfg.write_text(SHORT.replace("kd = 0.158", "kd = 0.158\nsaturation = 100.0"))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "log2.csv")]) == 0
    assert "warning" not in capsys.readouterr().out


def test_validate_interrupted_while_drawing_leaves_no_json(tmp_path, stage, monkeypatch):
    # --json and --plot: Ctrl-C while the figure was drawn left the JSON, and the rerun refused it without --force
    import json

    import servoid.validation as validation

    log = tmp_path / "log.csv"
    assert main(["simulate", str(stage), "-o", str(log)]) == 0
    params = tmp_path / "p.json"
    params.write_text(json.dumps({"parameters": {"a": 2.0, "b": 120.0, "k": 3.0, "fc": 4.0, "beta": 0.7}}))

    def interrupted(self, path=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(validation.Validation, "plot", interrupted)
    assert main(["validate", str(log), "-c", str(stage), "--parameters", str(params), "--json",
                 str(tmp_path / "v.json"), "--plot", str(tmp_path / "v.png")]) == 130
    assert not (tmp_path / "v.json").exists() and not (tmp_path / "v.png").exists()


def test_sweep_refuses_every_that_keeps_only_the_first_estimate():
    # --every 100000 on a 20001-sample record: the band statistics read theta0 alone ("0 % in the 2 % band" for a
    # final error of 0.2 %)
    with pytest.raises(servoid.ServoidError, match=r"^--every 100000: the record has 601 samples"):
        _sweep(SHORT, trials=1, every=100000)


def test_sweep_std_is_the_sample_std():
    # np.std with ddof = 0: 4 trials understated the spread by 13 %
    import numpy as np

    from servoid.experiments.montecarlo import summarize

    res = _sweep(SHORT, trials=4, noise_std=(1e-4,))
    err = np.array([100 * (r.theta[0] - r.theta_true[0]) / r.theta_true[0] for r in res.trials])
    assert summarize(res).rows[0][5] == pytest.approx(np.std(err, ddof=1))


def test_an_unreachable_dask_scheduler_is_named_as_such():
    # --dask nowhere:1: "Timed out trying to connect to tcp://nowhere:1 after 30 s (output); check the path and its
    # permissions, and the free disk space" (a TimeoutError is an OSError, read as a file's)
    from servoid.parallel import _dask_map

    class Distributed:
        @staticmethod
        def Client(address):
            raise TimeoutError("Timed out trying to connect to tcp://nowhere:1 after 30 s")

    with pytest.raises(servoid.ServoidError, match=r"^--dask 'nowhere:1': cannot reach the Dask scheduler"):
        list(_dask_map(abs, [1], 1, "nowhere:1", Distributed))


def test_demo_of_a_recorded_example_points_to_identify(capsys):
    # demo --example emps: "config: reference is missing: simulation needs a [reference] section"
    assert main(["demo", "--example", "emps", "--out", "never-written"]) == 2
    err = capsys.readouterr().err
    assert "servoid identify --example emps" in err
    assert not Path("never-written").exists()


def test_tune_matched_names_its_multipliers_kappa(tmp_path, capsys):
    # --method matched: the note read "mu1/mu3 = m1 b0 kp, mu2/mu3 = m2 (a0 + b0 kd)" while the written config
    # has kappa1 = m1, kappa2 = m2
    cfg = tmp_path / "long.toml"
    cfg.write_text(SHORT.replace("duration = 0.6", "duration = 2.0"))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(cfg), "-o", str(log)]) == 0
    assert main(["tune", str(log), "-c", str(cfg), "--method", "matched", "--budget", "1", "--twins", "1",
                 "--cores", "1", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "kappa1, kappa2" in out and "mu1/mu3 = m1 b0 kp" not in out


def test_sweep_history_names_its_parameters_and_sample_time(tmp_path, stage):
    # h.npz held history, theta_true, cell and every: not which column is which parameter, nor the time step
    hist = tmp_path / "h.npz"
    assert main(["sweep", str(stage), "--trials", "1", "--cores", "1", "--quiet", "--history", str(hist)]) == 0
    with np.load(hist) as f:
        assert list(f["parameters"]) == ["a", "b", "k", "fc", "beta"]
        assert float(f["sample_time"]) == 0.001
        assert f["history"].shape[2] == 5


CHANGE = SHORT.replace("sample_time = 0.001", "sample_time = 0.001\nchange_time = 0.3\n"
                       "change_theta = [2.0, 60.0, 3.0, 4.0, 0.7]")


def test_sweep_of_a_changing_plant_judges_the_estimates_against_the_plant_after_the_change():
    # [simulation] change_theta: the errors were computed against theta, the plant before the change (a halved b
    # read -33 % where identify's table, against the new value, said +34 %)
    from servoid.experiments.montecarlo import summarize

    res = _sweep(CHANGE, trials=1, noise_std=(1e-5,))
    (trial,) = res.trials
    assert list(trial.theta_true) == [2.0, 60.0, 3.0, 4.0, 0.7]
    b = [r for r in summarize(res).rows if r[1] == "b"][0]
    assert b[4] == pytest.approx(100 * (trial.theta[1] - 60.0) / 60.0)


def test_sweep_refuses_perturb_with_a_parameter_change():
    with pytest.raises(servoid.ServoidError, match=r"^--perturb 0.1: the config's plant changes"):
        _sweep(CHANGE, trials=1, perturb=0.1)


def test_validate_names_a_bounded_divergence_of_the_re_simulation(stage_log):
    # b = -120 (a sign flipped in the JSON): the re-simulation grew to 1e110 without an overflow, and the table
    # printed position errors of 4e+110 % with the usual "do not explain the log" warning
    cfg, log = stage_log
    params = {"a": 2.0, "b": -120.0, "k": 3.0, "fc": 4.0, "beta": 0.7}
    with pytest.raises(servoid.ServoidError, match=r"^parameters: .*'b': -120.0.*does not follow the reference"):
        servoid.validate(log, cfg, params)


def test_one_file_given_for_two_outputs_is_refused_before_the_work(tmp_path, stage, monkeypatch, capsys):
    # `validate --json x --plot x` left x empty (two temporary files renamed in turn onto x); `sweep --history
    # out/sweep.csv` ran every trial first
    import servoid.experiments.montecarlo as mc

    def never(*a, **k):
        raise AssertionError("the trials ran before the outputs were checked")

    monkeypatch.setattr(mc, "run_sweep", never)
    out = tmp_path / "sw"
    assert main(["sweep", str(stage), "--trials", "1", "--out", str(out), "--history", str(out / "sweep.csv")]) != 0
    assert "is given twice" in capsys.readouterr().err
    x = tmp_path / "x.png"        # a figure's name: the --plot suffix check passes, the twice check is left
    assert main(["validate", str(tmp_path / "no-log.csv"), "-c", str(stage), "--parameters", str(tmp_path / "p.json"),
                 "--json", str(x), "--plot", str(x)]) != 0
    err = capsys.readouterr().err
    assert "is given twice" in err and "give each output its own file name" in err
    assert not x.exists()


def test_identify_interrupted_while_drawing_leaves_no_json(tmp_path, monkeypatch):
    # identify --json --plot: Ctrl-C while the figure was drawn left the JSON without its PNG (validate and demo
    # already wrote their pair together)
    import re

    import servoid.result as result

    stage = tmp_path / "servo.toml"
    stage.write_text(re.sub(r"(?m)^duration = .*$", "duration = 5.0",
                            servoid.example_path("servo-benchmark").read_text(), count=1))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(stage), "-o", str(log)]) == 0

    def interrupted(self, path=None, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(result.Identification, "plot", interrupted)
    assert main(["identify", str(log), "-c", str(stage), "--method", "rls", "--json", str(tmp_path / "r.json"),
                 "--plot", str(tmp_path / "r.png")]) == 130
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "r.png").exists()


@pytest.mark.parametrize("sensor, given", [("encoder_ppr = 1", "sensor.encoder_ppr = 1"),
                                           ("resolution = 1.0", "sensor.resolution = 1")])
def test_simulate_warns_when_the_sensor_is_coarse_against_the_motion(tmp_path, capsys, sensor, given):
    # a pulse count, or a count written for the step (resolution = 1), on a +/-1.2 rad reference: the loop read a
    # staircase of a few counts and wandered, and "wrote log.csv: ... samples" was all simulate said
    cfg = tmp_path / "coarse.toml"
    cfg.write_text(SHORT.replace("encoder_ppr = 20000", sensor))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "log.csv")]) == 0
    out = capsys.readouterr().out
    assert re.search(r"warning: the motion asked for \([0-9.]+: the reference's range and the initial error\) is "
                     r"[0-9.]+ steps of the sensor's [0-9.]+ \(" + re.escape(given) + r"\)", out), out
    # 2000 counts on it: no warning
    cfg.write_text(SHORT.replace("encoder_ppr = 20000", "encoder_ppr = 2000"))
    assert main(["simulate", str(cfg), "-o", str(tmp_path / "log2.csv")]) == 0
    assert "warning" not in capsys.readouterr().out


@pytest.mark.parametrize("command, study", [
    (["zoo", "--plants", "1", "--out", "OUT"], "servoid.experiments.zoo.run_zoo"),
    (["load-change", "--plants", "0", "--out", "OUT"], "servoid.experiments.load_change.run_load_change"),
    (["reproduce", "--quick", "--out", "OUT"], "servoid.experiments.report.run_paper_study"),
    (["bench", "--trials", "1", "--json", "OUT/bench.json"], "servoid.experiments.bench.run_bench"),
])
def test_every_study_names_an_unwritable_output_folder_before_it_runs(tmp_path, monkeypatch, capsys, command, study):
    # a read-only --out: zoo, load-change, reproduce (94 s --quick) and bench --json (190 s) ran the whole study,
    # then failed writing, where sweep and tune refused at once
    def never(*a, **k):
        raise AssertionError("the study ran before its output folder was checked")

    monkeypatch.setattr(study, never)
    monkeypatch.setattr("servoid.atomic.tempfile.mkstemp", lambda *a, **k: (_ for _ in ()).throw(
        OSError(30, "Read-only file system")))
    out = tmp_path / "ro" / "x"
    assert main([str(out) + a[3:] if a.startswith("OUT") else a for a in command]) == 2
    err = capsys.readouterr().err
    assert "cannot be written (Read-only file system)" in err and str(out) in err
    assert not (tmp_path / "ro").exists()
