"""The plant zoo: reproducible draws, stable loops, every method runs on every plant."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from servoid.api import simulate
from servoid.cli import main
from servoid.io.config import parse_config
from servoid.errors import ServoidError
from conftest import slow_without_jit
from servoid.experiments.zoo import (FAMILIES, ORACLE_EXACT, ORACLE_LS, SUCCESS_PERCENT, draw_plants, run_zoo)

NO_JIT = os.environ.get("NUMBA_DISABLE_JIT") == "1"


def test_draw_is_reproducible_and_prefix_stable():
    a = draw_plants(9, 7)
    b = draw_plants(9, 7)
    c = draw_plants(4, 7)
    assert [p.raw for p in a] == [p.raw for p in b]
    assert [p.raw for p in a[:4]] == [p.raw for p in c]          # plant i does not depend on n
    assert [p.raw for p in draw_plants(9, 8)] != [p.raw for p in a]
    assert {p.family for p in a} == set(FAMILIES) | {a[7].family, a[8].family}


def test_another_damping_range_changes_only_the_derivative_gain():
    """--damping draws the loops' damping from another range; every other draw, kp included, is the default's."""
    base = draw_plants(12, 7)
    light = draw_plants(12, 7, damping=(0.02, 0.3))
    assert all(0.02 <= p.zeta <= 0.3 for p in light) and all(0.4 <= p.zeta <= 1.0 for p in base)
    for p, q in zip(base, light):
        assert q.raw["controller"]["kd"] <= p.raw["controller"]["kd"]
        assert {k: v for k, v in p.raw.items() if k != "controller"} == {k: v for k, v in q.raw.items()
                                                                          if k != "controller"}
        assert p.raw["controller"]["kp"] == q.raw["controller"]["kp"]
    with pytest.raises(ServoidError, match="damping"):
        draw_plants(2, 7, damping=(0.5, 0.2))


def test_another_velocity_source_changes_only_the_loops_velocity():
    """--velocity-source sets what the loops' PD law reads; every draw is the default's."""
    base = draw_plants(8, 7)
    drive = draw_plants(8, 7, velocity_source="difference")
    for p, q in zip(base, drive):
        assert "velocity_source" not in p.raw["controller"]
        assert q.raw["controller"] == {**p.raw["controller"], "velocity_source": "difference"}
        assert {k: v for k, v in p.raw.items() if k != "controller"} == {k: v for k, v in q.raw.items()
                                                                          if k != "controller"}
    with pytest.raises(ServoidError, match="velocity_source = 'encoder'"):
        draw_plants(2, 7, velocity_source="encoder")


@pytest.mark.parametrize("family", sorted(FAMILIES))
def test_every_family_draws_a_valid_stable_loop(family):
    plant = draw_plants(1, 3, families=[family], duration=(2.0, 2.0))[0]
    raw = plant.raw
    fam = FAMILIES[family]
    assert raw["plant"]["regressor"] == list(fam.regressor)
    assert raw["controller"]["kp"] > 0 and raw["controller"]["kd"] >= 0
    assert 2 <= len(raw["reference"]["frequencies"]) <= 4
    assert max(raw["reference"]["frequencies"]) <= 0.5 * plant.wn + 1e-12
    theta, theta0 = np.array(raw["plant"]["theta"]), np.array(raw["identifier"]["theta0"])
    off = np.abs(theta0 / theta - 1.0)
    assert np.all(off <= 0.5 + 1e-12) and np.all(off >= 0.1 - 1e-12)
    log = simulate(parse_config(raw))
    amp = sum(raw["reference"]["amplitudes"])
    assert np.all(np.isfinite(log.position)) and np.max(np.abs(log.true_position)) < 3 * amp + 2.0


def test_gravity_offset_angle_is_drawn_as_sin_and_cos():
    for p in draw_plants(4, 11, families=["unbalanced-joint"]):
        th = dict(zip(p.raw["plant"]["parameters"], p.raw["plant"]["theta"]))
        c, phi0 = math.hypot(th["c1"], th["c2"]), math.atan2(th["c2"], th["c1"])
        assert 2.0 <= c <= 30.0 and 0.2 <= abs(phi0) <= 1.2


def test_small_zoo_runs_every_method_and_the_oracles():
    n, dur = (2, 3.0) if NO_JIT else (8, 10.0)
    res = run_zoo(plants=n, seed=5, duration=(dur, dur), cores=1)
    by = res.by_method()
    assert set(by) == set(res.methods) | {ORACLE_EXACT, ORACLE_LS}
    for method, rows in by.items():
        assert len(rows) == n
        assert not [r.raised for r in rows if r.raised], method     # no method raises on a zoo plant
    # the record holds the parameters: LS on the exact (noise-free) signals recovers them
    assert all(r.worst_percent < 1e-6 for r in by[ORACLE_LS])
    from servoid.estimators.registry import display_label

    table = res.summary()
    assert [row[0] for row in table.rows] == [display_label(m, m) for m in by]      # rls, rmc with their tags
    for method, row in zip(by, table.rows):
        rows = by[method]
        assert row[2] == pytest.approx(100.0 * sum(r.worst_percent <= SUCCESS_PERCENT for r in rows) / n)
        assert row[5] == pytest.approx(100.0 * sum(r.silent_failure for r in rows) / n)



def test_a_zoo_results_repr_is_a_notebooks_summary():
    # before: the dataclass's repr, every plant's configuration table and every row's lists (a 1-plant, 1-method
    # run_zoo(...) echoed 2646 characters; the 48-plant zoo some 10^5)
    from servoid.experiments.zoo import ZooResult, ZooRow

    rows = [ZooRow(f"p{i}", "duffing", m, 0.5, [0.5], [0.1], [True], [], raised="boom" if i == 7 and m == "rls" else "")
            for i in range(48) for m in ("proposed", "rls", ORACLE_EXACT, ORACLE_LS)]
    res = ZooResult(2, [object()] * 48, ("proposed", "rls"), rows, 130.24)
    assert repr(res) == ("<ZooResult: seed 2, 48 plants, methods proposed, rls and the oracles; 192 rows, 1 raised, "
                         "130.2 s; .summary() shows it>")
    assert repr(ZooResult(2, [object()], ("rls",), rows[:4], 1.0)).startswith("<ZooResult: seed 2, 1 plant, methods rls")

def test_zoo_command_writes_outputs_and_refuses_to_overwrite(tmp_path, capsys):
    out = tmp_path / "zoo"
    argv = ["zoo", "--plants", "2", "--duration", "2,2", "--methods", "proposed,batch-ls", "--cores", "1",
            "--out", str(out), "--quiet"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "success on attainable" in text
    rows = json.loads((out / "zoo.json").read_text())["rows"]
    assert {r["method"] for r in rows} == {"proposed", "batch-ls", ORACLE_EXACT, ORACLE_LS}
    assert (out / "zoo.png").stat().st_size > 1000
    assert main(argv) == 2
    assert "exists" in capsys.readouterr().err
    assert main(["zoo", "--methods", "nope", "--plants", "1"]) == 2


@pytest.mark.slow
def test_full_zoo_on_the_test_seed():
    res = run_zoo(plants=48, seed=2)
    assert not [r for r in res.rows if r.raised]
    assert all(r.worst_percent < 1e-6 for r in res.by_method()[ORACLE_LS])


def test_zoo_interrupted_while_writing_leaves_no_outputs_and_the_rerun_needs_no_force(tmp_path, monkeypatch, capsys):
    # Ctrl-C while zoo.png was drawn left summary.md/csv, zoo.csv/json and plants.json, and the rerun without
    # --force refused them as existing outputs
    from servoid.experiments.zoo import ZooResult

    def interrupted(self, path=None):
        raise KeyboardInterrupt

    out = tmp_path / "zoo"
    argv = ["zoo", "--plants", "1", "--duration", "2,2", "--methods", "batch-ls", "--cores", "1", "--out", str(out),
            "--quiet"]
    with monkeypatch.context() as m:
        m.setattr(ZooResult, "plot", interrupted)
        assert main(argv) == 130
    assert sorted(p.name for p in out.iterdir()) == []
    capsys.readouterr()
    assert main(argv) == 0
    assert (out / "zoo.png").is_file() and (out / "zoo.json").is_file()


def test_a_method_named_twice_runs_once(capsys):
    # --methods rls,rls ran rls twice on every plant, and the summary said "plants 2" for a 1-plant zoo
    res = run_zoo(plants=1, seed=2, duration=(2.0, 2.0), methods=("batch-ls", "batch-ls"), cores=1)
    assert res.methods == ("batch-ls",)
    assert [r[1] for r in res.summary().rows if r[0] == "batch-ls"] == [1]


@slow_without_jit
def test_the_recorded_reference_mode_identifies_without_a_reference_section():
    # a real log's reference is a column: `--reference recorded` identifies so, and the defaults read its sines
    from servoid.cli import ZOO_REFERENCE_MODES
    from servoid.experiments.zoo import REFERENCE_MODES

    assert ZOO_REFERENCE_MODES == REFERENCE_MODES
    kw = dict(plants=1, seed=7, duration=(6.0, 6.0), methods=("rls",), cores=1, families=("duffing",))
    named, recorded = run_zoo(**kw), run_zoo(reference="recorded", **kw)
    assert recorded.settings["reference"] == "recorded" and named.settings["reference"] == "named"
    a, b = (next(r for r in z.rows if r.method == "rls") for z in (named, recorded))
    # the same record, and the same defaults: the logged sines are the named ones, fitted to round-off (before,
    # without a [reference] the fixed 20 rad/s filter and prior: 0.013 % against 0.044 % on this plant)
    assert b.worst_percent == pytest.approx(a.worst_percent, rel=1e-3)
    with pytest.raises(ServoidError, match="reference 'table' is unknown"):
        run_zoo(reference="table", **kw)
