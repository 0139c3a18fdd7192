import json

import pytest
from conftest import slow_without_jit

from servoid.cli import main

SHORT = """
[plant]
parameters = ["d", "k", "k3", "g"]
regressor = ["-velocity", "-position", "-position^3", "input"]
theta = [0.5, 4.0, 2.0, 10.0]
[controller]
kp = 8.0
kd = 0.6
[reference]
kind = "sines"
amplitudes = [1.0, 0.6]
frequencies = [1.0, 2.5]
[simulation]
duration = 1.0
sample_time = 0.001
[identifier.differentiator]
window = 0.2
"""


@pytest.fixture
def config(tmp_path):
    p = tmp_path / "cfg.toml"
    p.write_text(SHORT)
    return p


def test_simulate_identify_roundtrip(tmp_path, config, capsys):
    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "-o", str(log)]) == 0
    assert log.read_text().startswith("t,position,reference,reference_velocity,input,true_position")
    out_json, out_png = tmp_path / "r.json", tmp_path / "r.png"
    assert main(["identify", str(log), "-c", str(config), "--json", str(out_json), "--plot", str(out_png)]) == 0
    res = json.loads(out_json.read_text())
    assert res["method"] == "proposed" and set(res["parameters"]) == {"d", "k", "k3", "g"}
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = capsys.readouterr().out
    assert "parameter" in text and "error %" in text


def test_a_plot_is_written_in_the_format_its_suffix_names(tmp_path, config):
    # --plot result.pdf was refused (PNG only), and a report wants vector figures; the figure goes through a
    # temporary file, whose name ends in .tmp, so the format is the output's
    log, params = tmp_path / "log.csv", tmp_path / "r.json"
    assert main(["simulate", str(config), "-o", str(log)]) == 0
    assert main(["identify", str(log), "-c", str(config), "--json", str(params), "--plot",
                 str(tmp_path / "r.pdf")]) == 0
    assert (tmp_path / "r.pdf").read_bytes()[:5] == b"%PDF-"
    assert main(["validate", str(log), "-c", str(config), "--parameters", str(params), "--plot",
                 str(tmp_path / "v.SVG")]) == 0
    assert b"<svg" in (tmp_path / "v.SVG").read_bytes()[:1000]
    assert not list(tmp_path.glob(".*.tmp"))


def test_existing_outputs_are_not_overwritten(tmp_path, config, capsys):
    log = tmp_path / "log.csv"
    log.write_text("precious")
    assert main(["simulate", str(config), "-o", str(log)]) == 2
    assert log.read_text() == "precious"
    assert "--force" in capsys.readouterr().err
    assert main(["simulate", str(config), "-o", str(log), "--force"]) == 0


def test_errors_are_one_line_with_exit_status_2(tmp_path, config, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(SHORT.replace('"-position^3"', '"exp(position)"'))
    assert main(["simulate", str(bad), "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("servoid: error: config: plant.regressor") and "exp(position)" in err
    assert not (tmp_path / "x.csv").exists()
    assert main(["identify", str(tmp_path / "missing.csv"), "-c", str(config)]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_examples_are_listed_and_usable_by_name(tmp_path, capsys):
    assert main(["examples"]) == 0
    names = capsys.readouterr().out
    for n in ("paper-section6", "servo-benchmark", "paper-table1", "mass-spring-coulomb", "duffing"):
        assert n in names


# -- JSON outputs are legal JSON ------------------------------------------------------------------


def _strict_json(text):
    """``text`` parsed by a strict parser: ``Infinity``, ``-Infinity`` and ``NaN`` are errors."""
    def refuse(name):
        raise ValueError(f"not JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def test_identify_json_with_an_infinite_and_a_nan_std_is_legal_json(tmp_path, config, monkeypatch):
    import numpy as np

    import servoid.cli

    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "-o", str(log)]) == 0
    real = servoid.cli.identify

    def unbounded(*args, **kwargs):
        res = real(*args, **kwargs)
        res.std = np.array([np.inf, np.nan, 1.0, -np.inf])
        res.settings["lambda"] = float("nan")
        return res

    monkeypatch.setattr(servoid.cli, "identify", unbounded)
    out = tmp_path / "r.json"
    assert main(["identify", str(log), "-c", str(config), "--method", "batch-ls", "--json", str(out)]) == 0
    data = _strict_json(out.read_text())
    assert data["std"] == {"d": None, "k": None, "k3": 1.0, "g": None} and data["settings"]["lambda"] is None


def test_json_text_cleans_every_non_finite_number_and_fails_loudly_on_a_missed_one():
    import numpy as np

    from servoid.atomic import json_text
    from servoid.tables import Table

    text = json_text({"a": [1.5, np.float32(np.inf), (np.nan, -np.inf)], "b": np.array([2.0, np.nan]),
                      "c": {"d": np.float64(np.inf), "e": np.int64(3), "f": np.True_}})
    assert _strict_json(text) == {"a": [1.5, None, [None, None]], "b": [2.0, None],
                                  "c": {"d": None, "e": 3, "f": True}}
    table = Table("k", "title", ["x", "settle", "delay"], [["a", float("inf"), float("nan")]])
    assert _strict_json(table.to_json())["rows"] == [["a", None, None]]
    with pytest.raises(ValueError):
        json_text([object()], default=lambda o: float("inf"))   # a non-finite number made after cleaning


def test_live_wire_json_sends_a_lost_position_as_null():
    from servoid.live.wire import decode, encode_json

    data = encode_json([0, 1], [0.0, 0.001], [0.5, float("nan")], [0.1, 0.2], [0.0, 0.0], [0.0, 0.0])
    assert _strict_json(data.decode())[1]["position"] is None
    rec = decode(data)
    assert rec["position"][0] == 0.5 and rec["position"][1] != rec["position"][1]


def test_load_change_json_of_a_method_that_never_settles_is_legal_json(tmp_path):
    from servoid.experiments.load_change import LoadChangeResult, LoadChangeRow, write_load_change

    nan, inf = float("nan"), float("inf")
    rows = [LoadChangeRow("benchmark", "rls", "off", 0.5, 0, inf, inf, nan, nan, 3.0),
            LoadChangeRow("benchmark", "rls", "on", 0.5, 0, 1.5, 1.0, 0.2, 0.3, 0.1)]
    write_load_change(LoadChangeResult(7, 2.0, 0.01, 5.0, rows, 1.0), tmp_path)
    data = _strict_json((tmp_path / "load-change.json").read_text())
    assert data["rows"][0]["settle"] is None and data["rows"][0]["delay"] is None
    assert data["rows"][1]["settle"] == 1.5


# -- outputs: refused up front, nothing half-written, no temporary file left ----------------------


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_an_output_that_is_a_directory_is_refused_before_any_output_is_written(tmp_path, config, capsys):
    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "-o", str(log)]) == 0
    adir = tmp_path / "adir"
    adir.mkdir()
    out_json = tmp_path / "f.json"
    argv = ["identify", str(log), "-c", str(config), "--method", "batch-ls", "--json", str(out_json),
            "--plot", str(adir), "--force"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"output {str(adir)!r} is a directory" in err and "give a file name" in err and ".tmp" not in err
    assert not out_json.exists() and _leftovers(tmp_path) == []
    assert main(["simulate", str(config), "-o", str(adir), "--force"]) == 2
    assert "is a directory" in capsys.readouterr().err and _leftovers(tmp_path) == []


def test_a_device_or_a_pipe_is_never_replaced_even_with_force(tmp_path, config, capsys):
    import os
    import stat

    from servoid.atomic import check_output
    from servoid.errors import ServoidError

    # a named pipe stands for /dev/null in the command: renaming a file over the real device, as the code
    # before this test did, would replace the machine's /dev/null
    pipe = tmp_path / "pipe"
    os.mkfifo(pipe)
    assert main(["simulate", str(config), "-o", str(pipe), "--force"]) == 2
    err = capsys.readouterr().err
    assert f"output {str(pipe)!r} is a named pipe" in err and "never replaces" in err
    assert stat.S_ISFIFO(os.stat(pipe).st_mode) and _leftovers(tmp_path) == []
    with pytest.raises(ServoidError, match=f"output {os.devnull!r} is a device"):
        check_output(os.devnull, overwrite=True)


@pytest.mark.parametrize("argv", [["zoo", "--plants", "1"], ["load-change", "--plants", "0"],
                                  ["reproduce", "--quick"], ["demo"], ["sweep", "CFG", "--trials", "1"],
                                  ["live", "-c", "CFG", "--listen", "-"]])
def test_an_out_folder_that_is_a_file_is_refused_before_any_work(tmp_path, config, capsys, argv):
    afile = tmp_path / "afile"
    afile.write_text("precious")
    argv = [str(config) if a == "CFG" else a for a in argv]
    assert main(argv + ["--out", str(afile)]) == 2
    err = capsys.readouterr().err
    assert f"--out {str(afile)!r} is a file, not a folder" in err and "File exists" not in err
    assert afile.read_text() == "precious"
    assert main(argv + ["--out", str(afile / "sub")]) == 2
    assert f"lies under {str(afile)!r}, which is a file" in capsys.readouterr().err


def test_a_failed_rename_removes_the_temporary_file_and_names_the_target(tmp_path, monkeypatch):
    import errno
    import os

    from servoid.atomic import atomic_path, atomic_write_text
    from servoid.errors import ServoidError

    target = tmp_path / "out.json"
    with pytest.raises(ServoidError, match="is a directory"):
        with atomic_path(target) as tmp:
            tmp.write_text("x")
            target.mkdir()                   # the target turned into a directory while the command ran
    assert _leftovers(tmp_path) == []
    target.rmdir()

    def full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device", str(src))

    monkeypatch.setattr(os, "replace", full)
    with pytest.raises(OSError) as info:
        atomic_write_text(target, "text")
    assert info.value.filename == str(target) and _leftovers(tmp_path) == [] and not target.exists()


@pytest.mark.parametrize("command", [["sweep", "duffing", "--trials", "2"], ["zoo", "--plants", "1"],
                                     ["load-change", "--plants", "0"], ["bench"], ["reproduce", "--quick"],
                                     ["tune", "--example", "emps"]])
@pytest.mark.parametrize("cores", ["0", "-1"])
def test_every_command_refuses_cores_below_one_alike_before_any_work(tmp_path, monkeypatch, capsys, command, cores):
    monkeypatch.chdir(tmp_path)
    assert main(command + ["--cores", cores]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"servoid: error: --cores {cores}: give at least 1 worker process (or leave it out for every core)"
    assert list(tmp_path.iterdir()) == []


def test_zoo_help_names_the_methods_a_zoo_run_uses_by_default(capsys):
    import re

    import servoid.cli
    from servoid.experiments.zoo import DEFAULT_METHODS

    assert servoid.cli.ZOO_DEFAULT_METHODS == DEFAULT_METHODS
    with pytest.raises(SystemExit):
        main(["zoo", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    default = re.search(r"comma-separated methods \(default: ([^;]*);", text).group(1)
    assert tuple(m.strip() for m in default.split(",")) == DEFAULT_METHODS


def test_demo_help_says_what_it_writes(capsys):
    # "--out OUT  output folder": the help did not say that the result and its figure go there, nor their names
    with pytest.raises(SystemExit):
        main(["demo", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "NAME.json (the result, as identify --json) and NAME.png (the estimate plot)" in text
    assert "--out OUT folder for NAME.json and NAME.png (default: servoid-out)" in text


def test_live_help_lists_only_the_methods_live_runs(capsys):
    from servoid.estimators.registry import METHODS, online_methods

    with pytest.raises(SystemExit):
        main(["live", "--help"])
    listed = capsys.readouterr().out.split("methods (on-line):\n", 1)[1].split("\n\n", 1)[0]
    names = tuple(line.split()[0] for line in listed.splitlines())
    assert names == online_methods() and "batch-ls" in METHODS and "batch-ls" not in names


@pytest.mark.parametrize("argv, option", [
    (["tune", "LOG", "-c", "CFG", "-o"], "-o"), (["identify", "LOG", "-c", "CFG", "--json"], "--json"),
    (["identify", "LOG", "-c", "CFG", "--plot"], "--plot"), (["identify", "LOG", "-c", "CFG", "--checkpoint"], "--checkpoint"),
    (["validate", "LOG", "-c", "CFG", "--parameters", "P", "--json"], "--json"), (["simulate", "CFG", "-o"], "-o")])
def test_an_output_in_a_folder_that_cannot_be_written_is_refused_before_any_work(tmp_path, config, capsys, monkeypatch,
                                                                                 argv, option):
    """``servoid tune -o /proc/x/tuned.toml`` (or a file's name as the folder) scored every candidate, then failed
    writing with "No such file or directory (/proc/x)"; identify and validate ran their whole identification."""
    import servoid.cli as cli

    def never(*a, **k):
        raise AssertionError("the run started before its output's folder was checked")

    for name in ("read_log", "simulate"):
        monkeypatch.setattr(cli, name, never)
    afile = tmp_path / "afile"
    afile.write_text("precious")
    subs = {"LOG": str(tmp_path / "log.csv"), "CFG": str(config), "P": str(tmp_path / "p.json")}
    name = {"--plot": "out.png", "--checkpoint": "ck.npz"}.get(option, "out.x")
    assert main([subs.get(a, a) for a in argv] + [str(afile / name)]) == 2
    err = capsys.readouterr().err
    assert f"{option}'s folder {str(afile)!r} is a file, not a folder" in err, err
    assert afile.read_text() == "precious"


@pytest.mark.parametrize("argv, option, what", [
    (["identify", "LOG", "-c", "CFG", "--json", "LOG"], "--json", "log"),
    (["identify", "LOG", "-c", "CFG", "--json", "CFGLINK"], "--json", "configuration"),
    (["identify", "LOG", "-c", "CFG", "--checkpoint", "LOG"], "--checkpoint", "log"),
    (["validate", "LOG", "-c", "CFG", "--parameters", "P", "--json", "P"], "--json", "--parameters file"),
    (["validate", "LOG", "-c", "CFG", "--parameters", "P", "--json", "LOG"], "--json", "log"),
    (["tune", "LOG", "-c", "CFG", "-o", "LOG"], "-o", "log"),
    (["simulate", "CFG", "-o", "CFGLINK"], "-o", "configuration")])
def test_an_output_that_is_one_of_the_commands_inputs_is_refused_even_with_force(tmp_path, config, capsys,
                                                                                 monkeypatch, argv, option, what):
    """``servoid identify log.csv --json log.csv --force`` replaced the log with its own result (and ``simulate -o``
    the configuration with a CSV); the same file under another name (a symbolic link) is the same input."""
    import servoid.cli as cli

    def never(*a, **k):
        raise AssertionError("the run started before its outputs were checked against its inputs")

    for name in ("read_log", "simulate"):
        monkeypatch.setattr(cli, name, never)
    log, params = tmp_path / "log.csv", tmp_path / "p.json"
    log.write_text("t,position\n0,0\n")
    params.write_text('{"parameters": {}}')
    (tmp_path / "cfg-link.toml").symlink_to(config)
    subs = {"LOG": str(log), "CFG": str(config), "P": str(params), "CFGLINK": str(tmp_path / "cfg-link.toml")}
    before = {p: p.read_bytes() for p in (log, params, config)}
    assert main([subs.get(a, a) for a in argv] + ["--force"]) == 2
    err = capsys.readouterr().err
    assert f"{option} " in err and f"is the {what} this command reads" in err, err
    assert {p: p.read_bytes() for p in before} == before


def test_tune_may_write_its_tuned_configuration_over_the_configuration_itself(tmp_path, config):
    from servoid.atomic import check_outputs_spare_inputs

    # the tuned file replaces the given one whole (atomically) when asked to: that is an update, not a lost input
    check_outputs_spare_inputs([("-o", config)], [("log", tmp_path / "log.csv")])


@pytest.mark.parametrize("command", ["identify", "validate"])
def test_a_plot_named_for_another_format_is_refused_before_any_work(tmp_path, config, capsys, command, monkeypatch):
    # --plot result.pdf wrote PNG bytes under that name (a PDF viewer does not open it), after the whole run; it is
    # a PDF now (test_plots), and a format servoid does not write is refused before the log is read
    import servoid.cli as cli

    def never(*a, **k):
        raise AssertionError("the log was read: the run started")

    monkeypatch.setattr(cli, "read_log", never)
    extra = ["--parameters", str(tmp_path / "r.json")] if command == "validate" else []
    assert main([command, str(tmp_path / "log.csv"), "-c", str(config), "--plot", str(tmp_path / "r.jpg"),
                 *extra]) == 2
    err = capsys.readouterr().err
    assert f"--plot '{tmp_path / 'r.jpg'}': a figure is written as PNG, PDF or SVG" in err
    assert "give a file name ending in one of .png, .pdf, .svg (not .jpg)" in err
    assert not (tmp_path / "r.jpg").exists()


def test_running_out_of_memory_is_an_error_line_not_a_traceback(tmp_path, config, capsys, monkeypatch):
    import servoid.cli as cli

    def huge(*a, **k):
        raise MemoryError("Unable to allocate 7.28 TiB")

    monkeypatch.setattr(cli, "simulate", huge)
    assert main(["simulate", str(config), "-o", str(tmp_path / "x.csv")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("servoid: error: out of memory: the run needs more memory than this machine has")
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("argv", [["demo", "--example", "servo-bench"], ["simulate", "servo-benchmak", "-o", "x.csv"]])
def test_a_misspelt_example_names_the_example_meant(tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert "(did you mean 'servo-benchmark'?)" in capsys.readouterr().err


def test_load_change_interrupted_while_writing_leaves_none_of_its_files(tmp_path, monkeypatch):
    # an interrupt after load-change.md and .csv were written left them, and the rerun without --force refused them
    import servoid.experiments.load_change as lc

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(lc, "atomic_write_json", interrupted)
    rows = [lc.LoadChangeRow("benchmark", "rls", "on", 0.5, 0, 1.5, 1.0, 0.2, 0.3, 0.1)]
    with pytest.raises(KeyboardInterrupt):
        lc.write_load_change(lc.LoadChangeResult(7, 2.0, 0.01, 5.0, rows, 1.0), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_load_change_runs_a_method_named_twice_once():
    # --methods rls,rls ran rls twice on every plant: every row twice, and the summary's counts doubled
    from conftest import JIT_DISABLED

    from servoid.experiments.load_change import MODES, run_load_change

    if JIT_DISABLED:
        pytest.skip("three identifications of a 20 s record with the JIT disabled: most of a minute")
    res = run_load_change(plants=0, methods=("rls", "rls"), cores=1)
    assert [(r.method, r.detector) for r in res.rows] == [("rls", m) for m in MODES]


def test_simulate_and_sweep_take_the_configuration_as_c_too(tmp_path, config, capsys, monkeypatch):
    # `servoid simulate -c axis.toml -o log.csv`, as identify, validate and tune take it: "unrecognized arguments: -c"
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert main(["simulate", str(config), "-o", str(a)]) == 0
    assert main(["simulate", "-c", str(config), "-o", str(b)]) == 0
    assert a.read_bytes() == b.read_bytes()
    assert main(["simulate", "-o", str(tmp_path / "c.csv")]) == 2
    assert "give the configuration" in capsys.readouterr().err
    assert main(["simulate", str(config), "-c", "servo-benchmark", "-o", str(tmp_path / "c.csv")]) == 2
    assert "two configurations given" in capsys.readouterr().err and not (tmp_path / "c.csv").exists()
    import servoid.experiments.montecarlo as mc

    seen = []

    def recorded(spec, **kw):
        seen.append(tuple(spec.raw["plant"]["parameters"]))
        raise KeyboardInterrupt

    monkeypatch.setattr(mc, "run_sweep", recorded)
    assert main(["sweep", "-c", str(config), "--trials", "1"]) == 130      # the interrupt: after the config was read
    assert seen == [("d", "k", "k3", "g")]


def test_sweep_runs_the_configured_method_unless_given_one(tmp_path, config, monkeypatch):
    # a config with [identifier] method = "rls" was swept with proposed (sweep's --method defaulted to it), where
    # identify, validate and live run the config's method
    import servoid.experiments.montecarlo as mc

    rls = tmp_path / "rls.toml"
    rls.write_text(SHORT + '[identifier]\nmethod = "rls"\n')
    seen = []

    def recorded(spec, **kw):
        seen.append(spec.method)
        raise KeyboardInterrupt

    monkeypatch.setattr(mc, "run_sweep", recorded)
    assert main(["sweep", str(rls), "--trials", "1"]) == 130
    assert main(["sweep", str(rls), "--trials", "1", "--method", "kalman"]) == 130
    assert main(["sweep", str(config), "--trials", "1"]) == 130
    assert seen == ["rls", "kalman", "proposed"]


@slow_without_jit
def test_identify_of_a_long_record_names_its_stages_on_stderr(tmp_path, config, capsys, monkeypatch):
    """A 25-minute record took minutes in identify with nothing on the terminal.  From PROGRESS_SAMPLES samples on
    (lowered here to the test's short record) identify names each stage on stderr with the elapsed time: the
    method's run, the record's checks, each twin of the assessment, the comparison's batch LS and its own twins
    (prefixed), not the stages of each twin's own identification; --quiet writes none, and stdout is the same.  The
    elapsed time counts from the command's start (the reading of 10^6 rows took seconds before the first line, and
    was not in it): the record's reading is the first line, each twin names how many there are, and the end is
    said."""
    import re

    import servoid.cli as cli

    config.write_text(SHORT.replace("duration = 1.0", "duration = 3.0"))
    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "-o", str(log)]) == 0
    capsys.readouterr()
    monkeypatch.setattr(cli, "PROGRESS_SAMPLES", 500)
    assert main(["identify", str(log), "-c", str(config)]) == 0
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert lines and all(re.fullmatch(r"identify: .+ \(\d+\.\d s\)", ln) for ln in lines), err
    assert any(ln.startswith("identify: choosing the weights: candidate 1 of ") for ln in lines), err
    assert sum(re.match(r"identify: twin \d+ ", ln) is not None for ln in lines) == 5
    assert sum(ln.startswith("identify: comparison: twin ") for ln in lines) == 5
    for pre in ("", "comparison: "):
        assert [ln.split(" (")[0] for ln in lines if re.match(f"identify: {pre}twin \\d", ln)] == \
            [f"identify: {pre}twin {k} of 5" for k in range(1, 6)]
    assert lines[0].startswith(f"identify: read {log}, 3001 rows (") and lines[-1].startswith("identify: done (")
    # from the command's start: the reading of the record counted (the first line's time is not reset after it)
    elapsed = [float(re.search(r"\((\d+\.\d) s\)$", ln).group(1)) for ln in lines]
    assert elapsed == sorted(elapsed)
    assert any(ln.startswith("identify: comparison: batch LS: 3001 samples") for ln in lines)
    # the method's own run once: a twin's run is not a stage of this identification
    assert sum(": 3001 samples" in ln and "batch LS" not in ln for ln in lines) == 1, err
    assert main(["identify", str(log), "-c", str(config), "--quiet"]) == 0
    quiet_out, quiet_err = capsys.readouterr()
    assert quiet_err == "" and quiet_out == out
    monkeypatch.setattr(cli, "PROGRESS_SAMPLES", 10**6)
    assert main(["identify", str(log), "-c", str(config)]) == 0
    assert capsys.readouterr().err == ""


def test_simulate_onto_a_full_disk_names_the_output_and_leaves_no_file(tmp_path, config, capsys, monkeypatch):
    import errno
    import io

    import servoid.record

    class Full(io.TextIOWrapper):
        def write(self, text):
            super().write(text[: len(text) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")      # as the kernel's: no file name

    monkeypatch.setattr(servoid.record, "open", lambda path, mode, **kw: Full(io.FileIO(path, mode), **kw),
                        raising=False)
    log = tmp_path / "log.csv"
    assert main(["simulate", str(config), "-o", str(log)]) == 2
    err = capsys.readouterr().err
    assert f"No space left on device ({log})" in err and "(output)" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]
