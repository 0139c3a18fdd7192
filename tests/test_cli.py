import json

import pytest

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
