"""servoid tune: candidates scored on twins of a log; the best is written as a config."""

import copy

import numpy as np
import pytest

import servoid
from conftest import slow_without_jit, short_example
from servoid.cli import main
from servoid.experiments.tuning import candidate_grid, tune


def test_candidate_grid_is_deterministic_and_respects_the_budget():
    g = candidate_grid(10, 1e-3)
    assert len(g) == 10 and g == candidate_grid(10, 1e-3)
    assert all(w >= 12e-3 for w, _ in g)


@slow_without_jit
def test_tune_on_a_simulated_log_finds_a_candidate_that_identifies_the_twins(tmp_path):
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    raw = dict(cfg.raw, simulation={"duration": 10.0, "sample_time": 1e-3})
    cfg = servoid.io.config.parse_config(raw)
    log = servoid.simulate(cfg)
    res = tune(log, cfg, budget=6, twins=1, cores=1)
    assert res.raw["identifier"]["differentiator"]["window"] == res.best["window"]
    # re-identify an independently simulated twin (same recipe: the first estimate in the configured loop)
    # with every candidate's gains: the chosen one must identify it better than every other candidate
    from servoid.experiments.tuning import _twins
    from servoid.identification import loop_scales

    (twin,) = _twins(log, cfg, res.first, 1)
    b0, a0 = loop_scales(cfg)
    kp, kd = cfg.controller.kp, cfg.controller.kd

    def worst_error(window, m1, m2):
        raw = copy.deepcopy(res.raw)
        raw["identifier"]["differentiator"]["window"] = window
        raw["identifier"]["proposed"] = {"mu1": m1 * b0 * kp, "mu2": m2 * (a0 + b0 * kd), "mu3": 1.0,
                                         "lam": 0.9999, "T": 0.1}
        r = servoid.identify(twin, servoid.io.config.parse_config(raw), "proposed")
        err = np.max(np.abs(100.0 * (r.theta - res.first) / res.first))
        return err if np.isfinite(err) and not any("diverged" in w for w in r.warnings) else np.inf

    assert not res.best["configured"]
    key = (res.best["window"], res.best["m1"], res.best["m2"])
    chosen = worst_error(*key)
    others = [worst_error(*row[:3]) for row in res.table.rows if tuple(row[:3]) != key and row[0] != "as configured"]
    assert len(others) == len(res.table.rows) - 2 >= 4
    assert np.isfinite(chosen) and chosen == pytest.approx(res.best["score"], rel=1e-9)
    assert all(chosen < e for e in others), (chosen, others)
    assert max(others) > 2 * chosen                              # the choice matters on this log


@slow_without_jit
def test_tune_cli_writes_a_loadable_config(tmp_path, capsys):
    cfg = short_example(tmp_path, "duffing", 5.0)
    log = tmp_path / "log.csv"
    assert main(["simulate", cfg, "-o", str(log)]) == 0
    out = tmp_path / "tuned.toml"
    assert main(["tune", str(log), "-c", cfg, "--budget", "4", "--twins", "1", "--cores", "1",
                 "-o", str(out)]) == 0
    tuned = servoid.load_config(out)
    assert tuned.identifier.method == "proposed" and "best:" in capsys.readouterr().out
    assert main(["tune", str(log), "-c", cfg, "--budget", "4", "-o", str(out)]) == 2   # exists, no --force


@pytest.mark.parametrize("kw, flag", [({"budget": 0}, "--budget"), ({"twins": 0}, "--twins")])
def test_tune_arguments_are_validated(kw, flag):
    cfg = servoid.load_config(servoid.example_path("duffing"))
    log = servoid.simulate(servoid.io.config.parse_config(dict(cfg.raw, simulation={"duration": 1.0})))
    with pytest.raises(servoid.ServoidError, match=flag):
        tune(log, cfg, **kw)


@slow_without_jit
def test_tune_keeps_the_configuration_as_given_when_no_candidate_beats_it():
    """The configuration as given competes with the candidates: with exact derivatives (a simulation) no
    algebraic-source candidate does better on the twins, and tune hands back the given configuration unchanged."""
    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    raw = copy.deepcopy(cfg.raw)
    raw["simulation"] = {"duration": 6.0, "sample_time": 1e-3}
    raw["identifier"]["differentiator"] = {"kind": "exact"}
    cfg = servoid.io.config.parse_config(raw)
    res = tune(servoid.simulate(cfg), cfg, budget=3, twins=1, cores=1)
    assert res.best["configured"] and res.best["score"] == res.best["given"]
    assert res.table.rows[0][0] == "as configured"
    assert all(row[3] >= res.best["score"] for row in res.table.rows)
    want = copy.deepcopy(raw)
    want["identifier"]["method"] = "proposed"
    assert res.raw == want



def test_a_tune_results_repr_is_a_notebooks_summary():
    # before: the dataclass's repr, the written configuration twice (raw and best["raw"]) and the table's rows:
    # tune(...) of the EMPS record echoed 3558 characters
    from servoid.experiments.tuning import TuneResult
    from servoid.tables import Table

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    rows = [[0.7, 9.0, 5.0, 0.279], ["as configured", "-", "-", 0.31]] + [[0.4, 3.0, 2.0, 1.5]] * 22
    best = {"window": 0.7, "m1": 9.0, "m2": 5.0, "configured": False, "raw": raw, "score": 0.279, "given": 0.31}
    res = TuneResult(np.array([0.35, 87.0, 13.2, 0.5]), best, Table("tune", "servoid tune", ["w", "m1", "m2", "e"],
                     rows), raw, ("the residual is far above the sensor's noise floor",))
    assert repr(res) == ("<TuneResult: best window 0.7 s, m1 9, m2 5 (worst error on twins 0.279 %) of 24 scored; "
                         "1 warning of the first estimate; .table.to_text() shows it>")
    given = TuneResult(res.first, dict(best, configured=True, window="-"), res.table, raw)
    assert repr(given).startswith("<TuneResult: best the configuration as given (worst error on twins 0.279 %) of 24 "
                                  "scored; 0 warnings")

@slow_without_jit
def test_tune_relays_what_the_first_estimates_batch_ls_says_of_the_record(tmp_path, capsys):
    """A record whose inertia doubled mid-way: the batch LS the twins are built from mixes the two plants and says so
    (its residual 144 times its twins'), but tune printed only its table; now the first estimate's warnings come
    with it (a review), and a record that fits passes none on."""
    import tomli_w

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    raw["simulation"].update(duration=8.0, change_time=4.0, change_theta=[0.175, 43.5, 6.6, 0.25])
    conf = tmp_path / "changed.toml"
    conf.write_text(tomli_w.dumps(raw))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(conf), "-o", str(log)]) == 0
    capsys.readouterr()
    assert main(["tune", str(log), "-c", str(conf), "--budget", "1", "--twins", "1", "--cores", "1"]) == 0
    out = capsys.readouterr().out
    assert "warning: the first estimate (the batch LS the twins are built from): the residual is" in out, out
    res = tune(servoid.simulate(servoid.io.config.parse_config(dict(raw, simulation={"duration": 8.0}))),
               servoid.io.config.parse_config(dict(raw, simulation={"duration": 8.0})), budget=1, twins=1, cores=1)
    assert not any("residual" in w for w in res.first_warnings), res.first_warnings


@pytest.mark.parametrize("budget, source", [(4, "algebraic"), (1000, "algebraic"), (4, None)])
def test_tunes_advice_on_a_poor_best_names_only_what_is_left_to_try(tmp_path, capsys, monkeypatch, budget, source):
    """A best choice above the tolerance: the advice said "try a larger --budget, the default derivative source" to
    a run that had scored the whole grid on a configuration already on the default source."""
    import tomli_w

    import servoid.experiments.tuning as tuning
    from servoid.tables import Table

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("duffing")).raw)
    raw["simulation"]["duration"] = 1.0
    if source is None:
        del raw["identifier"]["differentiator"]
    conf = tmp_path / "c.toml"
    conf.write_text(tomli_w.dumps(raw))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(conf), "-o", str(log)]) == 0
    cfg = servoid.load_config(conf)

    def poor(log_, cfg_, **kw):          # the scoring itself is tested above: here, what the command makes of it
        return tuning.TuneResult(np.ones(cfg_.plant.size), {"configured": True, "score": 40.0, "given": 40.0},
                                 Table("tune", "t", ["x"], [[1]]), cfg_.raw)

    monkeypatch.setattr(tuning, "tune", poor)
    capsys.readouterr()
    assert main(["tune", str(log), "-c", str(conf), "--budget", str(budget)]) == 0
    out = capsys.readouterr().out
    # without -o nothing is written: "so the written config is the given one" named a file that was not there
    assert "the configuration as given stands" in out and "written config" not in out, out
    (warning,) = [ln for ln in out.splitlines() if "no candidate identifies" in ln]
    grid = len(candidate_grid(10 ** 9, 1e-3))
    assert ("--budget" in warning) == (budget < grid), warning
    if budget < grid:
        assert f"scored {budget} of the grid's {grid} candidates" in warning
    assert ("default derivative source" in warning) == (cfg.identifier.differentiator.kind != "auto"), warning


@slow_without_jit
def test_tune_is_reproducible_and_its_twins_follow_the_sensor_seed():
    """What docs/tuning.md and --help say: the twins' noise comes from [sensor] seed; the same log and configuration
    give the same table on one core or two, and another seed other twins (so other scores)."""
    from servoid.io.config import parse_config

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("duffing")).raw)
    raw["simulation"]["duration"] = 3.0
    raw["sensor"]["noise_std"] = 1e-4
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    a = tune(log, cfg, budget=2, twins=1, cores=1)
    assert tune(log, cfg, budget=2, twins=1, cores=2).table.rows == a.table.rows
    raw["sensor"]["seed"] = cfg.sensor.seed + 1
    other = tune(log, parse_config(raw), budget=2, twins=1, cores=1)
    assert sorted(r[3] for r in other.table.rows) != sorted(r[3] for r in a.table.rows)


def test_a_log_whose_first_estimate_does_not_settle_is_refused_before_any_candidate(tmp_path, capsys, monkeypatch):
    """A 1 s record of the servo benchmark: the batch LS the twins are built from moves by 4.8 % at its last step (on
    a user's joint held at a set point, by an infinite one: mgl = -4188 for a true 9); tune scored the candidates on
    twins of that estimate and wrote the best over the user's configuration.  It is refused now, with the reason and
    the fix, before a candidate runs and with nothing written; the same plant on 3 s settles and is tuned."""
    import tomli_w

    import servoid.experiments.tuning as tuning

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("servo-benchmark")).raw)
    raw["simulation"]["duration"] = 1.0
    conf = tmp_path / "c.toml"
    conf.write_text(tomli_w.dumps(raw))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(conf), "-o", str(log)]) == 0

    def never(*a, **k):
        raise AssertionError("the candidates were scored")

    monkeypatch.setattr(tuning, "parallel_map", never)
    out = tmp_path / "tuned.toml"
    capsys.readouterr()
    assert main(["tune", str(log), "-c", str(conf), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "the log cannot support tuning" in err and "had not settled" in err and "(last step 4.8" in err, err
    assert "uncertain by more than 1 %" in err
    assert "longer or richer record" in err and not out.exists()
    # settled: the check lets it through (to the candidates, which are not run here)
    raw["simulation"]["duration"] = 3.0
    cfg = servoid.io.config.parse_config(raw)
    with pytest.raises(AssertionError, match="the candidates were scored"):
        tune(servoid.simulate(cfg), cfg, budget=1, twins=1, cores=1)


@slow_without_jit
def test_the_tuned_config_reads_the_log_it_was_tuned_on(tmp_path, monkeypatch):
    """``servoid tune today.csv -c axis.toml -o tuned.toml`` with ``[log] path = "yesterday.csv"`` in axis.toml wrote
    yesterday's path: ``servoid identify -c tuned.toml`` then identified another record than the one tuned on."""
    import shutil

    import tomli_w

    raw = copy.deepcopy(servoid.load_config(servoid.example_path("duffing")).raw)
    raw["simulation"]["duration"] = 3.0
    raw["log"] = {"path": "yesterday.csv"}
    conf = tmp_path / "axis.toml"
    conf.write_text(tomli_w.dumps(raw))
    assert main(["simulate", str(conf), "-o", str(tmp_path / "yesterday.csv")]) == 0
    (tmp_path / "run").mkdir()
    shutil.copy(tmp_path / "yesterday.csv", tmp_path / "run" / "today.csv")
    monkeypatch.chdir(tmp_path / "run")                    # a relative LOG, resolved from where tune ran
    assert main(["tune", "today.csv", "-c", str(conf), "--budget", "1", "--twins", "1", "--cores", "1", "--quiet",
                 "-o", "tuned.toml"]) == 0
    text = (tmp_path / "run" / "tuned.toml").read_text()
    assert text.splitlines()[0].endswith(f" on {tmp_path / 'run' / 'today.csv'}")
    monkeypatch.chdir(tmp_path)                            # found from any folder
    assert servoid.load_config(tmp_path / "run" / "tuned.toml").log.path == str(tmp_path / "run" / "today.csv")
