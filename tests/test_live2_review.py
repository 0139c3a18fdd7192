"""A commissioning engineer's review of ``servoid live`` / ``servoid replay`` on plants of their own (live2).

The plant is not one of the examples: a belt-driven linear axis in metres, a 0.5 ms controller, Coulomb friction,
identified with rls.  Everything runs on 127.0.0.1 or standard input, bounded (``--samples``, ``--idle-timeout``,
the end of the input, ``timeout=``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import JIT_DISABLED

import servoid
from servoid.cli import main
from servoid.io.config import parse_config
from servoid.live import LiveSession, decode, encode_binary, encode_csv

WAIT = 120.0 if JIT_DISABLED else 60.0

BELT = {
    "plant": {"parameters": ["a", "fc", "b"], "regressor": ["-velocity", "-tanh(200*velocity)", "input"],
              "theta": [12.0, 0.8, 4.0], "initial_state": [0.0, 0.0]},
    "controller": {"kp": 40.0, "kd": 3.0, "reference_velocity": True},
    "reference": {"kind": "sines", "amplitudes": [0.1, 0.05], "frequencies": [2.0, 5.0], "offset": 0.2},
    "sensor": {"resolution": 1e-5, "seed": 3},
    "simulation": {"duration": 2.0, "sample_time": 0.0005},
    "identifier": {"method": "rls", "theta0": [6.0, 0.4, 2.0], "uncertainty": "none"},
}


@pytest.fixture(scope="module")
def belt(tmp_path_factory):
    import tomli_w

    d = tmp_path_factory.mktemp("live2")
    path = d / "belt.toml"
    path.write_text(tomli_w.dumps(BELT))
    cfg = parse_config(BELT)
    log = servoid.simulate(cfg)
    log.to_csv(d / "belt.csv")
    return {"dir": d, "config_path": str(path), "config": cfg, "log": log, "log_path": str(d / "belt.csv")}


def _columns(log, idx=None):
    idx = np.arange(len(log)) if idx is None else np.asarray(idx)
    return (idx, log.t[idx], log.position[idx], log.input[idx], log.reference[idx], log.reference_velocity[idx])


def _head(log, n):
    """The first ``n`` samples of ``log`` as a log."""
    return servoid.Log(t=log.t[:n], position=log.position[:n], reference=log.reference[:n],
                       reference_velocity=log.reference_velocity[:n], input=log.input[:n])


def _stdin_run(config_path, out, text, *extra):
    proc = subprocess.run([sys.executable, "-m", "servoid.cli", "live", "-c", str(config_path), "--listen", "-",
                           "--out", str(out), *extra], input=text, capture_output=True, text=True, timeout=WAIT,
                          env=dict(os.environ, PYTHONUNBUFFERED="1"))
    path = out / "result.json"
    return proc.returncode, proc.stdout + proc.stderr, (json.loads(path.read_text()) if path.exists() else None)


# -- a stream shorter than the method's start-up ---------------------------------------------------------------
def test_a_stream_shorter_than_the_start_up_says_the_identifier_never_started(belt, tmp_path):
    """rls on the belt axis makes its first update after about 1840 samples (0.92 s, its state-variable filter's
    start-up).  A stream of 1500 samples: before, result.json held theta0 as the estimates (-50 % off) without
    one warning, exit status 0, where ``servoid identify`` refuses the same record ("the identifier never
    started").  Now the result says so and the command exits with status 2 (the result is still written)."""
    log, cfg = belt["log"], belt["config"]
    s = LiveSession(cfg, "rls", log.sample_time)
    s.feed(decode(encode_binary(*_columns(log, np.arange(1500)))))
    s.drain()
    assert not s.started
    np.testing.assert_array_equal(s.theta, cfg.identifier.theta0)
    assert any(w.startswith("the identifier never started: no update in the 1500 samples") for w in
               s.identification().warnings)
    # during the run (the dashboard) it is starting, not "never started"
    assert not any("never started" in w for w in s.all_warnings())
    with pytest.raises(servoid.ServoidError, match="never started"):
        servoid.identify(_head(log, 1500), cfg)
    code, out, res = _stdin_run(belt["config_path"], tmp_path / "a", encode_csv(*_columns(log, np.arange(1500))))
    assert code == 2 and "servoid: error: the identifier never started" in out and res is not None
    assert any("never started" in w for w in res["warnings"])
    # a stream long enough starts, says nothing of the kind and exits 0
    s = LiveSession(cfg, "rls", log.sample_time)
    s.feed(decode(encode_binary(*_columns(log))))
    assert s.started and not any("never started" in w for w in s.identification().warnings)


# -- the sample time: where it came from, a clock in other units ------------------------------------------------
def test_a_wrong_rate_names_where_the_sample_time_came_from_and_a_fix_that_works(belt):
    """A config with ``[log] sample_time = 0.0005`` and a 1 kHz stream: before, the error said "the config's
    [simulation] sample_time" and "restart with --sample-time 0.001", which OnlineIdentifier then refuses (a
    --sample-time other than [log] sample_time).  Now it names [log] sample_time and says to set it."""
    from servoid.live.session import SampleRateError

    log = belt["log"]
    raw = dict(BELT, log={"sample_time": 0.0005})
    cfg = parse_config(raw)
    cols = list(_columns(log, np.arange(400)))
    cols[1] = cols[1] * 2.0                                    # 1 kHz
    s = LiveSession(cfg, "rls", 0.0005)
    with pytest.raises(SampleRateError) as exc:
        s.feed(decode(encode_binary(*cols)))
    text = str(exc.value)
    assert "0.0005 s (2000 Hz, [log] sample_time)" in text and "set [log] sample_time = 0.001" in text
    assert "--sample-time" not in text and "[simulation]" not in text
    # given on the command line, the command line's option is named
    s = LiveSession(belt["config"], "rls", 0.0005, origin="--sample-time")
    with pytest.raises(SampleRateError, match=r"2000 Hz, --sample-time\).*restart with --sample-time 0\.001"):
        s.feed(decode(encode_binary(*cols)))


def test_a_clock_in_milliseconds_is_refused_not_taken_as_a_time_jump_at_every_sample(belt, tmp_path):
    """The machine sends t in ms (0, 0.5, 1, ... at 2 kHz).  Before: every sample a "time jump" (24 000 of them),
    the rate check never reached (each jump restarted it), the run identified at the configured step and exited 0
    with the estimates of whatever it was.  Now it stops at the fifth sample, naming milliseconds, writing nothing;
    one corrupted time stamp (two jumps in a row, out and back) is still only warned."""
    from servoid.live.session import SampleRateError

    log, cfg = belt["log"], belt["config"]
    cols = list(_columns(log))
    cols[1] = cols[1] * 1e3
    s = LiveSession(cfg, "rls", log.sample_time)
    with pytest.raises(SampleRateError, match=r"t looks like milliseconds; send t in seconds"):
        s.feed(decode(encode_binary(*cols)))
    assert s.samples < 10
    code, out, res = _stdin_run(belt["config_path"], tmp_path / "ms", encode_csv(*cols))
    assert code == 2 and "looks like milliseconds" in out and res is None
    # one sample's t corrupted: two jumps in a row, warned, the run goes on
    cols = list(_columns(log))
    cols[1] = cols[1].copy()
    cols[1][300] += 50.0
    s = LiveSession(cfg, "rls", log.sample_time)
    s.feed(decode(encode_binary(*cols)))
    assert s.samples == len(log) and s.time_jumps == 2


# -- addresses ------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("argv, words, not_words", [
    # a host name that does not resolve: before "cannot bind (Name or service not known); choose another port"
    (["live", "-c", "CONFIG", "--listen", "udp://nosuch.invalid:9870"],
     ["--listen 'udp://nosuch.invalid:9870'", "does not resolve to an IPv4 address", "e.g. 127.0.0.1"], ["port"]),
    # before: accepted, then "cannot send (Invalid argument)" at the first datagram
    (["live", "-c", "CONFIG", "--listen", "-", "--publish", "udp://127.0.0.1:0"],
     ["--publish", "port 0 cannot be a destination"], []),
    (["live", "-c", "CONFIG", "--listen", "-", "--publish", "udp://nosuch.invalid:9870"],
     ["--publish", "does not resolve"], []),
    # before: "Name or service not known (output); check the path and its permissions, and the free disk space"
    (["replay", "LOG", "-c", "CONFIG", "--to", "udp://nosuch.invalid:9870"], ["--to", "does not resolve"],
     ["check the path"]),
    # before: "Permission denied (output); check the path and its permissions, and the free disk space"
    (["replay", "LOG", "-c", "CONFIG", "--to", "udp://255.255.255.255:9870", "--speed", "max"],
     ["--to udp://255.255.255.255:9870: cannot send (Permission denied) after 0 samples", "broadcast"],
     ["check the path"]),
])
def test_an_address_that_cannot_work_names_the_option(argv, words, not_words, belt, tmp_path, capsys, monkeypatch):
    import io

    monkeypatch.setattr(sys, "stdin", io.StringIO(""))         # --listen - ends at once where it is not refused
    argv = [{"LOG": belt["log_path"], "CONFIG": belt["config_path"]}.get(a, a) for a in argv]
    argv += ["--out", str(tmp_path / "out")] if argv[0] == "live" else []
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words) and not any(w in err for w in not_words), err
    assert not (tmp_path / "out").exists()         # refused before the run: nothing written


def test_a_host_name_is_resolved_once(belt):
    from servoid.live.server import parse_udp

    assert parse_udp("udp://localhost:9870", "--to", destination=True) == ("127.0.0.1", 9870)


@pytest.mark.parametrize("speed", ["1e-300"])   # 1e-9 too, but the old code slept for it (the test would hang)
def test_a_replay_speed_near_zero_is_refused_not_a_traceback_or_a_replay_of_centuries(speed, belt, capsys):
    """Before: --speed 1e-300 sent one datagram, then OverflowError (timestamp out of range) as a traceback, exit
    status 1; --speed 1e-9 would have slept for 63 years.  Now refused at once, naming --speed and the duration."""
    assert main(["replay", belt["log_path"], "-c", belt["config_path"], "--to", "udp://127.0.0.1:9", "--speed",
                 speed]) == 2
    err = capsys.readouterr().err
    assert f"--speed {float(speed)!r}: the replay of 2 s of the log would take" in err and "'max'" in err, err


# -- the lag after a pause of the machine ---------------------------------------------------------------------------
def test_a_machine_that_pauses_is_not_a_receiver_falling_behind(belt, tmp_path):
    """The machine sends 0.2 s of samples at half speed, pauses 1.2 s (its clock with it: t goes on from where it
    stopped), then sends again.  Before: the lag's base stayed the first part's, so the lag became 1.2 s at once,
    "the receiver is falling behind: lag 1.2 s" was warned and lag_max_ms was 1200 ms, of a receiver that was idle.
    Now the stall is warned and the lag starts afresh after it."""
    import threading
    import time

    from servoid.live.replay import replay
    from servoid.live.server import LiveServer

    log, cfg = belt["log"], belt["config"]
    said, lines, box = [], [], {}
    server = LiveServer(LiveSession(cfg, "rls", log.sample_time), "udp://127.0.0.1:0", tmp_path / "out",
                        idle_timeout=3.0, stall=0.3, say=lines.append, warn=said.append)
    import asyncio

    th = threading.Thread(target=lambda: box.update(result=asyncio.run(server.run())), daemon=True)
    th.start()
    deadline = time.monotonic() + WAIT
    while not any(x.startswith("listening on udp://") for x in lines) and time.monotonic() < deadline:
        time.sleep(0.02)
    port = int([x for x in lines if x.startswith("listening on udp://")][0].rsplit(":", 1)[1])
    speed = 0.5
    replay(log, log.reference_velocity, ("127.0.0.1", port), speed=speed, stop_after=400)
    time.sleep(1.2)
    replay(log, log.reference_velocity, ("127.0.0.1", port), speed=speed, start=400, stop_after=400)
    th.join(WAIT)
    res = box["result"]
    assert res["samples"] == 800 and res["stalls"] == 1, res
    assert res["lag_max_ms"] < 800.0, res["lag_max_ms"]
    assert not any("falling behind" in w for w in said + res["warnings"])


def test_an_off_line_method_names_where_it_was_given(belt, tmp_path, capsys):
    """``servoid live --method batch-ls``: before, "config: identifier.method = 'batch-ls'", a key the config did not
    hold.  Now the option is named, or the config's key with --method as the fix; nothing is written."""
    assert main(["live", "-c", belt["config_path"], "--method", "batch-ls", "--listen", "-", "--out",
                 str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--method batch-ls: servoid live runs an on-line method, one of proposed, rls" in err and "config" not in err
    import tomli_w

    path = tmp_path / "b.toml"
    path.write_text(tomli_w.dumps(dict(BELT, identifier=dict(BELT["identifier"], method="batch-ls"))))
    assert main(["live", "-c", str(path), "--listen", "-", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert "the config's [identifier] method = 'batch-ls'" in err and "give one with --method" in err
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


# -- a machine that sends counts -------------------------------------------------------------------------------------
def test_a_machine_that_sends_raw_counts_is_named_with_the_factor(belt):
    """A drive sends its encoder counts (4096 a turn) where the config is in radians, as its logs are read with a
    [log] position_scale.  Before: identified as radians without a word but "interval wider than the tolerance"
    (servoid identify names raw counts on the same record).  Now the first 2000 positions are checked against the
    sensor's grid and the warning gives the factor; a stream in the config's units says nothing."""
    log = belt["log"]
    cfg = parse_config(dict(BELT, sensor={"encoder_ppr": 4096}))
    step = 2 * np.pi / 4096
    said = []
    s = LiveSession(cfg, "rls", log.sample_time)
    s.notify = said.append
    idx, t, x, u, r, rv = _columns(log)
    counts = np.rint(x / step)
    s.feed(decode(encode_binary(idx, t, counts, u, r / step, rv / step)))
    text = [w for w in s.all_warnings() if w.startswith("over the first 2000 samples of the stream: sensor:")]
    assert len(text) == 1 and "raw encoder counts" in text[0], s.all_warnings()
    assert f"multiply them by {step!r} (2*pi/4096" in text[0] and text[0] in said
    # the controller check reads the same samples: the law in counts is not the drive's (its fit names the unit)
    assert any("does not follow the configured [controller]" in w for w in said)
    clean = LiveSession(cfg, "rls", log.sample_time)
    clean.feed(decode(encode_binary(idx, t, counts * step, u, r, rv)))
    assert clean.grid_n == 2000 and not any("sensor" in w for w in clean.all_warnings())


def test_a_resume_at_another_sample_time_names_the_sample_times(belt, tmp_path):
    """A run checkpointed at 0.5 ms, resumed with --sample-time 0.000501: before, "written with other settings of
    the estimator (stage.Ad, stage.Bz, ...) ... servoid 0.1.0 derived them differently", which blamed a version.
    Now the two sample times and the fix are named (the same sample time resumes as before)."""
    log, cfg = belt["log"], belt["config"]
    s = LiveSession(cfg, "rls", log.sample_time)
    s.feed(decode(encode_binary(*_columns(log, np.arange(500)))))
    s.save(tmp_path / "checkpoint.npz")
    other = LiveSession(cfg, "rls", 0.000501, origin="--sample-time")
    with pytest.raises(servoid.ServoidError, match=r"written by a run at the sample time 0\.0005 s, and this run's is "
                                                   r"0\.000501 s \(--sample-time\).*--sample-time 0\.0005"):
        other.load(tmp_path / "checkpoint.npz")
    same = LiveSession(cfg, "rls", log.sample_time)
    assert same.load(tmp_path / "checkpoint.npz") == 500


# -- CSV on standard input: an empty position cell ----------------------------------------------------------------
def test_an_empty_position_cell_is_a_lost_position_not_a_malformed_line(belt, tmp_path):
    """A gateway writes the machine's own lost positions as empty cells, as its logs do (read with [log] on_nan =
    "skip").  Before: each such line was malformed ("could not convert string to float: ''", no field named), its
    time, input and reference thrown away, and the result differed from identify on the same log (2.8e-9).  Now the
    position is NaN, the run equals identify to the last bit, and a bad cell names its field."""
    from servoid.live import WireError, decode_csv_line

    log = belt["log"]
    lost = np.arange(1000, 1005)
    text = encode_csv(*_columns(log)).splitlines(keepends=True)
    for k in lost:
        p = text[k].split(",")
        p[2] = ""
        text[k] = ",".join(p)
    x = log.position.copy()
    x[lost] = np.nan
    cfg = parse_config(dict(BELT, log={"on_nan": "skip"}))
    gappy = servoid.Log(t=log.t, position=x, reference=log.reference, reference_velocity=log.reference_velocity,
                        input=log.input, nan_columns=("position",))
    theta = servoid.identify(gappy, cfg).theta
    s = LiveSession(cfg, "rls", log.sample_time)
    s.feed(np.concatenate([decode_csv_line(line) for line in text]))
    s.drain()
    np.testing.assert_array_equal(s.theta, theta)
    assert s.malformed == 0 and s.link.dropped == 0 and s.guard.counts["dropouts"] == 5
    with pytest.raises(WireError, match=r"field 'input' = '': give a number"):
        decode_csv_line("1,0.1,0.2,,3")


def test_wrong_gains_are_warned_as_identify_warns_them(belt):
    """The config's kp is 30 where the drive runs 40.  Before: the live run said nothing of it (identify warns "the
    logged input does not follow the configured [controller] ... fits kp = 40"; the proposed method on a review's
    joint was 15 % off with kp 2.5 for 3).  Now the first 2000 samples are checked as identify checks a log, and the
    warning is said at once; the right gains say nothing."""
    log = belt["log"]
    cfg = parse_config(dict(BELT, controller=dict(BELT["controller"], kp=30.0)))
    said = []
    s = LiveSession(cfg, "rls", log.sample_time)
    s.notify = said.append
    s.feed(decode(encode_binary(*_columns(log))))
    text = [w for w in s.all_warnings() if "[controller]" in w]
    assert len(text) == 1 and text[0].startswith("over the first 2000 samples of the stream: the input") and said == text
    assert "fits kp = 40" in text[0], text[0]
    ok = LiveSession(belt["config"], "rls", log.sample_time)
    ok.feed(decode(encode_binary(*_columns(log))))
    assert ok.grid_n == 2000 and not any("over the first" in w for w in ok.all_warnings())


def test_a_window_that_would_hold_the_stream_for_minutes_is_refused(belt, tmp_path, capsys, monkeypatch):
    """--window 10000000 at 2 kHz: before, one lost sample held every later one until the end of the stream (100 of
    24 000 samples identified while it ran, the rest waiting in memory).  Now refused, naming the hold in seconds."""
    import io

    monkeypatch.setattr(sys, "stdin", io.StringIO(""))
    assert main(["live", "-c", belt["config_path"], "--listen", "-", "--window", "10000000", "--out",
                 str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err
    assert "--window 10000000: a gap would hold the samples after it for 5000 s" in err and "at most 20000" in err
    assert not (tmp_path / "a").exists()
