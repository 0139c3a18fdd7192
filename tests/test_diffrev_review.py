"""Defects introduced by the 2026-12-24 fixes, found by review (diffrev)."""

import csv

import numpy as np
import pytest


def _clock_log(path, step, n=300):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "position", "reference", "input"])
        for k in range(n):
            w.writerow([k * step, 0.01 * np.sin(0.05 * k), 0.01 * np.sin(0.05 * k + 0.1), np.cos(0.05 * k)])
    return path


def test_a_fast_log_on_a_ns_clock_reads_as_it_does_in_seconds(tmp_path):
    """A 200 kHz log (a piezo stage's loop) on a ns clock, read with its right time_scale = 1e-9, was refused as
    "outside a servo log's 20 Hz - 100000 Hz; the clock looks like microseconds" while the same log in seconds
    reads; a scale 1000 times too small (1 MHz from a 1 kHz us clock) is still refused."""
    from servoid.errors import LogError
    from servoid.io.readers import LogOptions, read_log

    ns = _clock_log(tmp_path / "ns.csv", 5000)
    assert read_log(ns, LogOptions(time_scale=1e-9)).sample_time == pytest.approx(5e-6)
    s = _clock_log(tmp_path / "s.csv", 5e-6)
    assert read_log(s).sample_time == pytest.approx(5e-6)
    us = _clock_log(tmp_path / "us.csv", 1000)
    with pytest.raises(LogError, match="looks like microseconds: set time_scale = 1e-06"):
        read_log(us, LogOptions(time_scale=1e-9))


def test_a_table_reference_survives_a_reparse_of_its_raw(tmp_path, monkeypatch):
    """sweep, tune and the twins parse copies of ``config.raw`` without the config file's folder: a
    ``[reference] kind = "table"`` with its file beside the config ("ref.csv") was "no such file" in every sweep
    run from another folder.  The config's raw now holds the table's path as read; the file itself is unchanged."""
    import copy

    from servoid.control.reference import SampledReference
    from servoid.io.config import load_config, parse_config

    d = tmp_path / "cfg"
    d.mkdir()
    t = np.linspace(0.0, 1.0, 11)
    (d / "ref.csv").write_text("t,reference\n" + "".join(f"{a},{0.1 * a}\n" for a in t))
    text = ("[plant]\nparameters = [\"a\", \"b\"]\nregressor = [\"-velocity\", \"input\"]\ntheta = [1.0, 2.0]\n"
            "[controller]\nkp = 1.0\nkd = 0.1\nreference_velocity = false\n[reference]\nkind = \"table\"\nfile = \"ref.csv\"\n"
            "[simulation]\nsample_time = 0.001\n")
    (d / "c.toml").write_text(text)
    other = tmp_path / "elsewhere"
    other.mkdir()
    monkeypatch.chdir(other)
    cfg = load_config(d / "c.toml")
    again = parse_config(copy.deepcopy(cfg.raw))
    assert isinstance(again.reference, SampledReference)
    np.testing.assert_array_equal(again.reference.values, 0.1 * t)
    assert (d / "c.toml").read_text() == text
