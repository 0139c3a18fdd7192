"""The live path (``servoid live``, ``servoid replay``, ``docs/live.md``).

Everything runs on the loopback interface (127.0.0.1, ports chosen by the system), with
bounded sample counts, and every ``servoid live`` started here ends by itself (``--samples``,
``--idle-timeout``) or is stopped by the test; a process left over is killed at teardown.
"""

from __future__ import annotations

import copy
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from conftest import JIT_DISABLED, example_raw

import servoid
from servoid.cli import main
from servoid.io.config import parse_config
from servoid.live import Link, LiveSession, WireError, decode, decode_csv_line, encode_binary, encode_csv, encode_json
from servoid.live.replay import plan_replay, replay
from servoid.live.server import STATIC, STATIC_FILES, publish_message

ROOT = Path(__file__).parents[1]
#: Where the browser test keeps its screenshot (printed by the test).
ARTIFACTS = Path(os.environ.get("SERVOID_TEST_ARTIFACTS", ROOT / "test-artifacts"))
#: Seconds any one wait of these tests may take before it fails (never hangs).
WAIT = 60.0 if JIT_DISABLED else 30.0
#: Replay speed of the tests that count exactly: slow enough for the pure-Python kernels to keep up,
#: so that the loopback itself loses nothing even with a small receive buffer.
SPEED = 1.0 if JIT_DISABLED else 3.0


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    """A 3 s servo-benchmark: its config file, config, log file, log and the ``identify`` estimates."""
    import tomli_w

    d = tmp_path_factory.mktemp("live")
    raw = example_raw("servo-benchmark")
    raw["simulation"]["duration"] = 3.0
    raw["identifier"]["uncertainty"] = "none"  # the estimates are what is compared; the twins cost seconds
    path = d / "bench.toml"
    path.write_text(tomli_w.dumps(raw))
    cfg = parse_config(raw)
    log = servoid.simulate(cfg)
    log.to_csv(d / "bench.csv")
    theta = servoid.identify(log, cfg).theta
    return {"dir": d, "config_path": str(path), "config": cfg, "log_path": str(d / "bench.csv"), "log": log,
            "theta": theta}


def _columns(log, idx=None):
    idx = np.arange(len(log)) if idx is None else np.asarray(idx)
    return (idx, log.t[idx], log.position[idx], log.input[idx], log.reference[idx], log.reference_velocity[idx])


# -- the wire format ----------------------------------------------------------------------------------------------
def test_every_wire_form_carries_the_samples_exactly(bench):
    log = bench["log"]
    cols = _columns(log, np.arange(5, 12))
    for data in (encode_binary(*cols), encode_json(*cols)):
        rec = decode(data)
        assert rec["seq"].tolist() == list(range(5, 12))
        for name, col in zip(("t", "position", "input", "reference", "reference_velocity"), cols[1:]):
            np.testing.assert_array_equal(rec[name], col)
    lines = encode_csv(*cols).splitlines()
    rec = np.concatenate([decode_csv_line(line) for line in lines])
    np.testing.assert_array_equal(rec["position"], cols[2])
    one = decode(json.dumps({"seq": 3, "t": 0.5, "position": None, "input": 1, "reference": 2}).encode())
    assert one["seq"][0] == 3 and math.isnan(one["position"][0]) and one["reference_velocity"][0] == 0.0


def test_binary_records_in_network_byte_order_are_refused_as_big_endian(bench):
    """A sender in C that writes its records with htobe64 (network byte order): before, its samples were "strays"
    ("corrupted sequence numbers?") and NaN fields, the identifier never started, and nothing named the byte order.
    Now each such datagram is malformed as big-endian, naming the first record read byte-swapped; the same samples
    little-endian are read exactly, and so are a first all-zero record and a counter beyond 2^40."""
    import struct

    log = bench["log"]
    for k in (1, 7, 1500):
        row = (k, float(log.t[k]), float(log.position[k]), float(log.input[k]), float(log.reference[k]),
               float(log.reference_velocity[k]))
        with pytest.raises(WireError, match=rf"big-endian \(network\) byte order: byte-swapped they read seq {k}, "
                                            rf"t {float(log.t[k])!r}; send them little-endian"):
            decode(b"SVL1" + struct.pack(">Qddddd", *row) + struct.pack(">Qddddd", k + 1, *row[1:]))
        rec = decode(b"SVL1" + struct.pack("<Qddddd", *row))
        assert rec["seq"][0] == k and tuple(rec[0].tolist())[1:] == row[1:]
    for row in ((0, 0.0, 0.0, 0.0, 0.0, 0.0), (2 ** 40 + 3, 1766636000.125, 0.1, 0.5, 0.1, 0.0)):
        assert decode(b"SVL1" + struct.pack("<Qddddd", *row))["seq"][0] == row[0]


def test_a_json_datagram_sent_as_a_c_string_with_its_terminator_is_read():
    """A sender in C that sends its string with the NUL (strlen + 1) or its whole buffer: before, every datagram was
    malformed ("Extra data: line 1 column 72"), so nothing was identified.  Now the trailing NULs are not the JSON's;
    a NUL inside it, or a binary datagram with a byte after its records, is still malformed."""
    text = b'{"seq": 4, "t": 0.004, "position": 0.1, "input": 0.5, "reference": 0.125, "reference_velocity": 0.2}'
    expected = decode(text)
    for tail in (b"\0", b"\0" * 180):
        np.testing.assert_array_equal(decode(text + tail), expected)
    for data in (text[:20] + b"\0" + text[20:], encode_binary([1], [0.001], [0.1], [0.5], [0.125], [0.2]) + b"\0", b"\0" * 64):
        with pytest.raises(WireError):
            decode(data)


@pytest.mark.parametrize("data", [b"", b"SVL1", b"SVL1" + b"\0" * 47, b"\xff\xfe garbage", b'{"seq": 1, "t": ',
                                  b"[]", b'{"seq": -1, "t": 0, "position": 0, "input": 0, "reference": 0}',
                                  b'{"seq": 1, "t": "now", "position": 0, "input": 0, "reference": 0}',
                                  b'[{"seq": 1, "t": NaN, "position": 0, "input": 0, "reference": 0}]',
                                  b"[" * 32000 + b"]" * 32000, b'{"a":' * 10000 + b"1" + b"}" * 10000])
def test_malformed_datagrams_raise_a_wire_error(data):
    # deeply nested JSON (a RecursionError in json) too: anything decoding raises is a WireError, counted as malformed
    with pytest.raises(WireError):
        decode(data)


@pytest.mark.parametrize("row", [{"seq": 2 ** 70}, {"seq": True}, {"seq": 1.5}, {"t": 10 ** 400}, {"t": True},
                                 {"input": "1"}, {"reference": [1]}])
def test_no_field_value_escapes_as_another_error(row):
    sample = {"seq": 1, "t": 0.0, "position": 0.0, "input": 0.0, "reference": 0.0}
    sample.update(row)
    with pytest.raises(WireError):
        decode(json.dumps(sample).encode())


def test_malformed_csv_lines_raise_a_wire_error():
    for line in ("1,2,3", "x,0,0,0,0", "1,0,0,inf,0,0", "-4,0,0,0,0", f"{2 ** 64},0,0,0,0"):
        with pytest.raises(WireError):
            decode_csv_line(line)
    assert decode_csv_line("  \n") is None and decode_csv_line("# exported by the gateway") is None


def test_a_json_sample_names_a_missing_field_and_an_unknown_key():
    """Before: a missing 'input' and a misspelt 'inptu' both said "field 'input' = None ...: give a number", and a
    misspelt optional key ('reference_velocty') was taken as 0 without a word."""
    good = {"seq": 0, "t": 0.0, "position": 0.0, "input": 1.0, "reference": 0.0, "reference_velocity": 0.0}

    def reason(**change):
        row = {k: v for k, v in good.items() if k not in change or change[k] is not ...}
        row.update({k: v for k, v in change.items() if v is not ...})
        with pytest.raises(WireError) as err:
            decode(json.dumps(row).encode())
        return str(err.value)

    fields = "the fields are seq, t, position, input, reference, reference_velocity"
    assert reason(input=...).startswith("missing field 'input' in sample seq 0;") and fields in reason(input=...)
    typo = {k: v for k, v in good.items() if k != "input"} | {"inptu": 1.0}
    with pytest.raises(WireError, match=r"missing field 'input' in sample seq 0 \(unknown key 'inptu': misspelt\?\)"):
        decode(json.dumps(typo).encode())
    assert reason(reference_velocty=0.2).startswith("unknown key 'reference_velocty' in sample seq 0;")
    assert reason(input=None) == "field 'input' = None in sample seq 0: give a number"
    assert reason(seq=...).startswith("missing field 'seq' in sample 0 of the datagram;")


def test_a_datagram_with_one_bad_sample_keeps_the_good_ones_and_counts_exactly(bench, tmp_path):
    """A JSON list [seq 0 good, seq 1 without 'reference'] then seq 2..: before, the datagram was rejected whole,
    seq 0 lost and counted nowhere (first_sequence 2).  Now seq 0 is taken, seq 1 is malformed (and dropped)."""
    from servoid.live import server as srv
    from servoid.live.wire import decode_samples

    log = bench["log"]
    cols = _columns(log, np.arange(200))
    rows = json.loads(encode_json(*cols))
    del rows[1]["reference"]
    rec, reasons = decode_samples(json.dumps(rows[:3]).encode())
    assert rec["seq"].tolist() == [0, 2] and reasons == [reasons[0]] and "missing field 'reference'" in reasons[0]
    bad_t = list(cols)
    bad_t[1] = np.where(cols[0] == 4, np.nan, cols[1])              # a binary record with a NaN time
    rec, reasons = decode_samples(encode_binary(*(c[3:6] for c in bad_t)))
    assert rec["seq"].tolist() == [3, 5] and reasons == ["field 't' of sample seq 4 is nan; every field but "
                                                           "position must be finite"]
    server = srv.LiveServer(LiveSession(bench["config"], "proposed", log.sample_time), "udp://127.0.0.1:0",
                            tmp_path / "out", idle_timeout=0.5, stall=0, warn=lambda text: None)
    th, box, port = _serve(server)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        tx.sendto(json.dumps(rows[:2]).encode(), ("127.0.0.1", port))
        for lo in range(2, 200, 10):
            tx.sendto(json.dumps(rows[lo:lo + 10]).encode(), ("127.0.0.1", port))
            time.sleep(0.002)
    finally:
        tx.close()
    th.join(WAIT)
    res = box["result"]
    assert res["settings"]["first_sequence"] == 0 and res["samples"] == 200
    assert (res["received"], res["dropped"], res["malformed"]) == (199, 1, 1)


# -- the link ------------------------------------------------------------------------------------------------------
def _reference_link(arrivals, window):
    """A plain restatement of the link: sorted unique sequence numbers, the gaps inside filled."""
    seen = sorted(set(arrivals))
    return list(range(seen[0], seen[-1] + 1)), [s for s in range(seen[0], seen[-1] + 1) if s not in set(arrivals)]


@pytest.mark.parametrize("seed", range(5))
def test_the_link_delivers_every_sample_once_in_order(seed):
    rng = np.random.default_rng(seed)
    plan = plan_replay(3000, drop=0.03, duplicate=0.02, reorder=0.03, garbage=0.0, rng=rng)
    link = Link(16)
    out = []
    for s in plan.order.tolist():
        link.push(s, (s * 1e-3, float(s), 0.0, 0.0, 0.0), out)
    link.drain(out)
    order, gaps = _reference_link(plan.order.tolist(), 16)
    assert [o[0] for o in out] == order
    assert [o[0] for o in out if math.isnan(o[2])] == gaps
    assert link.dropped == len(gaps) and link.duplicates == plan.counts["duplicated"]
    assert link.reordered >= plan.counts["reordered"] > 0
    # a dropout's time, input and reference are interpolated between its neighbours
    for seq, t, x, u, r, rv, made in out:
        assert t == pytest.approx(seq * 1e-3, abs=1e-12) and made == math.isnan(x)


def test_a_sample_beyond_the_window_is_loss_and_counted_late():
    link = Link(4)
    out = []
    for s in [0, 1, 3, 4, 5, 6, 7, 2, 8]:
        link.push(s, (float(s), float(s), 0.0, 0.0, 0.0), out)
    assert [o[0] for o in out] == list(range(9))
    assert math.isnan(out[2][2]) and out[2][1] == 2.0
    assert (link.dropped, link.late, link.duplicates) == (1, 1, 0)
    with pytest.raises(ValueError, match="window"):
        Link(0)


def _push_all(link, seqs, times=None, h=1e-3):
    out = []
    for i, s in enumerate(seqs):
        t = (s if times is None else times[i]) * h
        link.push(s, (t, float(i), 0.0, 0.0, 0.0), out)
    return out


@pytest.mark.parametrize("jump", [10 ** 6, 10 ** 8, 2 ** 64 - 1 - 50])
def test_one_far_ahead_sequence_number_is_a_stray_not_a_gap(jump):
    """One sample with a corrupted sequence number far ahead: discarded (counted), never a per-sample loop over
    the gap (before: a jump of 10^6 delivered 10^6 dropouts in ~10 s, 10^8 raised MemoryError)."""
    link = Link(8, bridge=100)
    seqs = list(range(50)) + [50 + jump] + list(range(51, 100))
    t0 = time.perf_counter()
    out = _push_all(link, seqs)
    link.drain(out)
    assert time.perf_counter() - t0 < 1.0
    assert [o[0] for o in out] == list(range(100))
    assert [o[0] for o in out if o[6]] == [50] and link.strays == 1 and link.duplicates == 0
    assert any("stray" in e for e in link.events)


def test_a_stream_that_jumps_far_ahead_is_a_bounded_outage():
    """The machine kept counting (--resume after a pause): the identifier sees at most ``bridge`` dropouts, and the
    samples after the jump are processed, not discarded as duplicates."""
    link = Link(8, bridge=100, sample_time=1e-3)
    seqs = list(range(50)) + list(range(10 ** 6 + 50, 10 ** 6 + 100))
    out = _push_all(link, seqs)
    link.drain(out)
    assert [o[0] for o in out if not o[6]] == seqs
    # the identifier sees 100 dropouts; every sequence number not received is counted once, as dropped
    assert sum(o[6] for o in out) == 100 and link.dropped == 10 ** 6
    assert (link.outages, link.outage_samples, link.duplicates, link.strays) == (1, 10 ** 6, 0, 0)
    assert link.next == 10 ** 6 + 100 and "outage of 1000000 samples" in link.events[-1]
    assert link.delivered + link.dropped == seqs[-1] - seqs[0] + 1


@pytest.mark.parametrize("tail", [1, 5])
def test_a_loss_beyond_the_bridge_at_the_end_is_counted_not_a_stray(tail):
    """The receive buffer overflowed under --speed max: samples 0-123903 arrived, then only the last datagram,
    76 000 samples on.  Before: the last sample(s) were strays ("corrupted sequence numbers?") and the 76 096
    missing samples were counted nowhere (dropped 0).  A sample far ahead whose time agrees with its sequence
    number is the stream going on after a loss; one whose time is that of its place in the stream is a stray."""
    link = Link(8, bridge=100, sample_time=1e-3)
    link.cause = lambda: "the receiver fell behind: (a test)"
    last = 10 ** 5
    seqs = list(range(1000)) + list(range(last - tail + 1, last + 1))
    out = _push_all(link, seqs)
    link.drain(out)
    assert [o[0] for o in out if not o[6]] == seqs and link.strays == 0
    assert (link.outages, link.outage_samples, link.dropped) == (1, last - 1000 - tail + 1, last - 1000 - tail + 1)
    assert link.delivered + link.dropped == last + 1
    assert "the receiver fell behind: (a test)" in link.events[-1] and "kept counting" not in link.events[-1]
    # without a known cause: neither the receiver nor a corrupted number is blamed
    link = Link(8, bridge=100, sample_time=1e-3)
    link.drain(_push_all(link, seqs))
    assert "lost on the way" in link.events[-1] and link.dropped == last - 1000 - tail + 1
    # a corrupted sequence number keeps the time of its place: still a stray, with the sample time known
    link = Link(8, bridge=100, sample_time=1e-3)
    out = _push_all(link, list(range(50)) + [10 ** 6] + list(range(51, 100)), times=list(range(100)))
    link.drain(out)
    assert link.strays == 1 and link.outages == 0 and link.dropped == 1
    assert link.delivered + link.dropped == 100


def test_a_wrapped_counter_goes_on_and_a_reboot_is_never_spliced():
    # a 16-bit counter wraps; the time goes on: nothing lost, nothing fabricated
    link = Link(8, bridge=100, sample_time=1e-3)
    k = np.arange(65000, 66000)
    out = _push_all(link, (k % 65536).tolist(), times=k.tolist())
    link.drain(out)
    assert [o[0] for o in out] == (k % 65536).tolist() and link.dropped == 0 and not link.restarted
    assert "wrapped" in link.events[-1]
    # a reboot: the sequence numbers and the time restart; the old stream ends, the new one is not taken
    link = Link(8, bridge=100, sample_time=1e-3)
    out = _push_all(link, list(range(1000)) + list(range(2000)))
    link.drain(out)
    assert [o[0] for o in out] == list(range(1000)) and "restarted" in link.restarted


# -- the session (no network) ----------------------------------------------------------------------------------------
def test_a_session_without_loss_equals_identify_bitwise(bench):
    log, cfg = bench["log"], bench["config"]
    s = LiveSession(cfg, "proposed", log.sample_time, history_points=64, recent=500)
    cols = _columns(log)
    for lo in range(0, len(log), 37):
        s.feed(decode(encode_binary(*(c[lo:lo + 37] for c in cols))))
    s.drain()
    np.testing.assert_array_equal(s.theta, bench["theta"])
    assert s.samples == len(log) and s.counts()["dropped"] == 0
    # bounded: the history is decimated in place, the regression kept is the most recent 500 updates
    assert s.hist_n <= 64 and s.stride > 1 and s.hist_theta.shape == (64, 4) and s.recent_n == 500
    st = s.state()
    assert set(st) >= {"samples", "parameters", "std", "warnings", "dropped", "duplicates", "reordered", "malformed"}
    s.update_std()
    assert all(np.isfinite(s.std)) and np.all(s.std > 0)


def test_a_session_across_a_wrapped_counter_equals_identify_bitwise(bench):
    log, cfg = bench["log"], bench["config"]
    s = LiveSession(cfg, "proposed", log.sample_time)
    cols = list(_columns(log))
    cols[0] = (cols[0] + 65000) % 65536                          # a 16-bit counter that wraps mid-run
    for lo in range(0, len(log), 50):
        s.feed(decode(encode_binary(*(c[lo:lo + 50] for c in cols))))
    s.drain()
    np.testing.assert_array_equal(s.theta, bench["theta"])
    assert s.counts()["dropped"] == 0 and s.next_sequence == (65000 + len(log)) % 65536


def test_a_session_ends_the_old_stream_at_a_reboot(bench):
    """A reboot (sequence numbers and time from 0 again) mid-run: before, discarded as duplicates and then, once the
    new counter passed the old one, spliced in (b moved from 87 to 296)."""
    log, cfg = bench["log"], bench["config"]
    cols = _columns(log)
    half = len(log) // 2
    first = LiveSession(cfg, "proposed", log.sample_time)
    first.feed(decode(encode_binary(*(c[:half] for c in cols))))
    s = LiveSession(cfg, "proposed", log.sample_time)
    s.feed(decode(encode_binary(*(c[:half] for c in cols))))
    s.feed(decode(encode_binary(*(c[:] for c in cols))))         # the machine again from seq 0, t 0
    s.drain()
    np.testing.assert_array_equal(s.theta, first.theta)
    assert s.samples == half and s.link.restarted and any("restarted" in w for w in s.all_warnings())


def test_a_session_counts_received_samples_against_the_limit_and_resumes_where_it_stopped(bench, tmp_path):
    log, cfg = bench["log"], bench["config"]
    cols = _columns(log)
    keep = np.ones(len(log), dtype=bool)
    keep[[100, 101, 102]] = False                                  # three samples lost
    s = LiveSession(cfg, "proposed", log.sample_time, limit=500)
    idx = np.flatnonzero(keep)
    for lo in range(0, idx.size, 64):                              # the 500th received sample mid-datagram
        s.feed(decode(encode_binary(*(c[idx[lo:lo + 64]] for c in cols))))
        if s.done:
            break
    assert s.received == 500 and s.samples == 503 and s.next_sequence == 503
    assert s.identification().settings["next_sequence"] == 503
    assert not any(w.startswith("no valid sample") for w in s.all_warnings())
    # resumed, and nothing more received: said, as for a fresh run that received nothing
    s.save(tmp_path / "ck.npz")
    again = LiveSession(cfg, "proposed", log.sample_time)
    assert again.load(tmp_path / "ck.npz") == 503
    assert again.all_warnings()[0].startswith("no valid sample received since the resume at sample 503")


def test_a_time_jump_is_warned_and_moves_no_window(bench):
    """t jumps by +1000 s (or -5 s) mid-run: before, the std's "last 20 s" and the lag were distorted silently."""
    log, cfg = bench["log"], bench["config"]

    def run(jump):
        s = LiveSession(cfg, "proposed", log.sample_time, recent=1000)
        cols = list(_columns(log))
        cols[1] = np.where(np.arange(len(log)) >= 1500, cols[1] + jump, cols[1])
        s.feed(decode(encode_binary(*cols)))
        s.drain()
        s.update_std(fresh=True)
        return s

    clean = run(0.0)
    for jump in (1000.0, -5.0):
        s = run(jump)
        np.testing.assert_array_equal(s.theta, clean.theta)
        np.testing.assert_array_equal(s.std, clean.std)
        assert s.time_jumps == 1 and any("time jump" in w for w in s.all_warnings())
    assert clean.time_jumps == 0 and not any("time jump" in w for w in clean.all_warnings())


def test_a_machine_on_a_unix_epoch_clock_is_told_its_times_to_the_sample(bench):
    """A controller that stamps its samples with the Unix time (t = 1766636000 + k h): before, every time in the
    warnings read 1.76664e+09 s (a time jump "from 1.76664e+09 s to 1.76664e+09 s", an outage "t 1.76664e+09 ->
    1.76664e+09 s"), which says nothing of when.  Now each names its sample: the printed times are the machine's within
    half a sample; a stream starting at 0 reads as before."""
    import re

    from servoid.live.link import clock_text

    log, cfg = bench["log"], bench["config"]
    h = log.sample_time
    epoch = 1766636000.0
    cols = list(_columns(log, np.r_[0:1200, 1230:1600]))       # 30 samples lost: an outage far beyond the window
    cols[0] = cols[0].copy()
    cols[0][1200:] += 2000                                      # ... the machine counted on while it sent nothing
    cols[1] = epoch + cols[1] + np.where(np.arange(cols[1].size) >= 1200, 2000 * h, 0.0)
    cols[1][1500:] += 5.0                                       # and its clock stepped by 5 s (NTP)
    s = LiveSession(cfg, "proposed", h, recent=1000)
    s.feed(decode(encode_binary(*cols)))
    s.drain()
    said = " ".join(s.all_warnings())
    jump = re.search(r"time jump: t went from (\S+) s to (\S+) s", said)
    assert jump and s.time_jumps == 1, said
    assert abs(float(jump[1]) - cols[1][1499]) < h / 2 and abs(float(jump[2]) - cols[1][1500]) < h / 2, jump[0]
    outage = re.search(r"t (\S+) -> (\S+) s", said)
    assert outage and s.link.outages == 1, said
    assert abs(float(outage[1]) - cols[1][1199]) < h / 2 and abs(float(outage[2]) - cols[1][1200]) < h / 2, outage[0]
    assert clock_text(1.234, h) == f"{1.234:.6g}" and clock_text(0.5, h) == "0.5"


def test_a_stream_at_another_rate_than_the_sample_time_is_an_error(bench):
    """A stream at 2 kHz identified with h = 1 ms: before, garbage estimates (a +1239 %) without a word."""
    from servoid.live.session import SampleRateError

    log, cfg = bench["log"], bench["config"]
    cols = list(_columns(log))
    cols[1] = cols[1] * 0.5
    s = LiveSession(cfg, "proposed", log.sample_time)
    with pytest.raises(SampleRateError, match=r"0\.0005 s .*sample time is 0\.001 s.*--sample-time 0\.0005"):
        s.feed(decode(encode_binary(*cols)))
    ok = LiveSession(cfg, "proposed", log.sample_time)
    cols[1] = cols[1] * 2.0 * 1.01                                 # 1 % off: within the tolerance
    ok.feed(decode(encode_binary(*cols)))


def test_a_stream_whose_t_does_not_advance_is_told_so_not_to_run_at_sample_time_0(bench):
    """A C sender that prints t with %g (6 digits) on the Unix-epoch clock: every t read 1.76664e+09 and the run
    stopped with "the stream's time step is 0 s (inf Hz) ...: restart with --sample-time 0", which is refused.  Now
    the error says t did not advance and how to send it; a frozen clock (t always 0) says the same."""
    from servoid.live.session import SampleRateError

    log, cfg = bench["log"], bench["config"]
    cols = list(_columns(log))
    for t in (np.array([float(f"{1766636000.0 + v:g}") for v in cols[1]]), np.zeros_like(cols[1])):
        s = LiveSession(cfg, "proposed", log.sample_time)
        with pytest.raises(SampleRateError) as err:
            s.feed(decode(encode_binary(cols[0], t, *cols[2:])))
        text = str(err.value)
        assert "t did not advance over seq 0 to 200" in text and "%.17g" in text, text
        assert "--sample-time" not in text and "inf Hz" not in text, text


def test_a_t_sent_with_too_few_digits_is_named_before_any_sample_time_fix(bench):
    """A C sender printing t with %g on a machine up for 3000 s (t to 10 ms): before, "the stream's sample interval
    is 0.001004 s ... +0.4 %: restart with --sample-time 0.001004", which would have identified at a wrong step.  Now
    the repeated t is said at once with the fix (all its digits), and a sample-time advice puts that first; a t with
    all its digits repeats nothing and is told nothing of it."""
    from servoid.live.session import SampleRateError, T_REPEATS_SAY

    log, cfg = bench["log"], bench["config"]
    cols = list(_columns(log))
    for offset in (3000.0037, 30000.0037):
        said = []
        s = LiveSession(cfg, "proposed", log.sample_time)
        s.notify = said.append
        try:
            s.feed(decode(encode_binary(cols[0], np.array([float(f"{offset + v:g}") for v in cols[1]]), *cols[2:])))
        except SampleRateError as exc:                          # 200 samples measured to 10 or 100 ms: maybe 2 % off
            said.append(str(exc))
        told = [w for w in said if w.startswith("the machine's t repeats its value")]
        assert len(told) == 1 and f"({T_REPEATS_SAY} samples so far)" in told[0] and "%.17g" in told[0], said
        fixes = [w for w in said if "--sample-time" in w]
        assert fixes and all("first send t with all its digits" in w for w in fixes), said
    clean = LiveSession(cfg, "proposed", log.sample_time)
    clean.feed(decode(encode_binary(*cols)))
    assert clean.t_repeats == 0 and not any("repeats" in w for w in clean.all_warnings())


def test_a_stream_a_little_off_the_sample_time_is_warned_and_measured(bench, tmp_path, capsys):
    """A machine whose loop runs at 985 Hz against the config's 1 kHz (1.5 % off, inside the 2 % refusal): before,
    identified with the configured step without a word (a 2-3 % bias, a tiny std).  Now warned, with the fix, and
    the interval measured is in /api/state and the result; 0.1 % off (clock jitter, a crystal) is not warned."""
    log, cfg = bench["log"], bench["config"]
    cols = list(_columns(log))

    def run(scale):
        said = []
        s = LiveSession(cfg, "proposed", log.sample_time)
        s.notify = said.append
        s.feed(decode(encode_binary(cols[0], cols[1] * scale, *cols[2:])))
        s.drain()
        return s, said

    s, said = run(1.015)
    assert len(said) == 1 and said[0] in s.all_warnings()
    assert "0.001015 s (985.222 Hz)" in said[0] and "+1.5 %" in said[0] and "--sample-time 0.001015" in said[0]
    assert s.state()["measured_sample_time"] == pytest.approx(1.015e-3, rel=1e-9)
    assert s.result()["measured_sample_time"] == pytest.approx(1.015e-3, rel=1e-9)
    s, said = run(1.001)
    assert not said and not any("sample interval" in w for w in s.all_warnings())
    assert s.state()["measured_sample_time"] == pytest.approx(1.001e-3, rel=1e-9)
    # replay of a log at another rate than the config's says so before it sends
    import tomli_w

    raw = copy.deepcopy(cfg.raw)
    raw["simulation"]["sample_time"] = 1e-4
    other = tmp_path / "10k.toml"
    other.write_text(tomli_w.dumps(raw))
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    try:
        assert main(["replay", bench["log_path"], "-c", str(other), "--to", f"udp://127.0.0.1:{rx.getsockname()[1]}",
                     "--speed", "max"]) == 0
    finally:
        rx.close()
    err = capsys.readouterr().err
    assert "the log's sample time is 0.001 s (1000 Hz)" in err and "sample_time 0.0001 s (10000 Hz)" in err
    assert "refuses the stream" in err and "--sample-time 0.001" in err


def test_a_session_warns_like_identify_on_its_std(bench):
    """Warnings (a) and (e) of servoid.assessment on the live std: an interval wider than the tolerance and an
    estimate still moving, each when it holds and not otherwise."""
    import dataclasses

    log = bench["log"]
    cols = _columns(log)

    def run(tolerance):
        raw = copy.deepcopy(bench["config"].raw)
        raw["identifier"]["tolerance"] = tolerance
        s = LiveSession(parse_config(raw), "proposed", log.sample_time, history_points=64, recent=2000)
        s.feed(decode(encode_binary(*cols)))
        s.drain()
        s.update_std(fresh=True)
        return s

    tight = run(1e-6)
    # the drift's span starts at the first update (after the differentiator's warm-up), as identify's does
    assert log.t[0] < tight.first_update_t < log.t[-1]
    words = " ".join(tight.all_warnings())
    assert "is wider than the tolerance" in words
    assert all(name in words for name in tight.names)
    loose = run(1e6)
    assert not any("interval is wider" in w or "still moving" in w for w in loose.all_warnings())
    # a history that moved by far more than its std over the last 20 % of the stream
    s = run(1.0)
    s.hist_theta[: s.hist_n] *= np.linspace(0.5, 1.0, s.hist_n)[:, None]
    s.std[:] = 1e-6 * np.abs(s.theta)
    moving = [w for w in s.all_warnings() if "still moving" in w]
    assert len(moving) == len(s.names)
    assert dataclasses.is_dataclass(s.identification()) and s.identification().warnings == s.all_warnings()


def test_the_live_excitation_warning_names_the_parameters_not_identified(bench):
    """Before: "excitation too weak over the last 5 s (...)" without a name, where identify's says "there the data
    do not identify beta, g"; now the same diagnostics' words (servoid.diagnostics.Excitation.message)."""
    from servoid.live.session import compute_std

    s = LiveSession(bench["config"], "proposed", 1e-3)
    rng = np.random.default_rng(3)
    phi = rng.standard_normal((6000, 4))
    phi[:, 3] = phi[:, 1] + 1e-5 * rng.standard_normal(6000)      # beta's regressor a copy of b's
    tk = np.arange(6000) * 1e-3
    s.apply_std(compute_std(phi, phi.sum(axis=1), tk, np.ones(4), 0.0, 1e-3, s.names))
    words = [w for w in s.all_warnings() if "excitation" in w]
    assert len(words) == 1 and "there the data do not identify b, beta" in words[0], words
    assert words[0].startswith("over the last 5 s of the stream: excitation too poor")
    phi[:, 3] = rng.standard_normal(6000)
    s.apply_std(compute_std(phi, phi.sum(axis=1), tk, np.ones(4), 0.0, 1e-3, s.names))
    assert not any("excitation" in w for w in s.all_warnings())


def test_a_session_survives_every_fault_and_counts_it(bench):
    log, cfg = bench["log"], bench["config"]
    rng = np.random.default_rng(7)
    plan = plan_replay(len(log), batch=4, drop=0.02, duplicate=0.02, reorder=0.02, garbage=0.05, rng=rng)
    s = LiveSession(cfg, "proposed", log.sample_time)
    cols = _columns(log)
    bad = set(plan.garbage.tolist())
    for c, lo in enumerate(plan.cuts.tolist()):
        if c in bad:
            try:
                decode(rng.bytes(30))
            except WireError:
                s.count_malformed()
        k = plan.order[lo:lo + 4]
        s.feed(decode(encode_binary(*(col[k] for col in cols))))
    s.drain()
    _, gaps = _reference_link(plan.order.tolist(), 64)
    c = s.counts()
    assert c["dropped"] == len(gaps) > 0 and c["duplicates"] == plan.counts["duplicated"] > 0
    assert c["malformed"] == plan.counts["garbage"] > 0 and c["reordered"] > 0
    assert s.guard.counts["dropouts"] == len(gaps) and not s.guard.stopped
    # the dropouts are bridged: the estimates stay within a few percent of the clean run's
    np.testing.assert_allclose(s.theta, bench["theta"], rtol=0.05)
    assert any(w.startswith("link: dropped") for w in s.all_warnings())


# -- the command line over the loopback ------------------------------------------------------------------------------
class Live:
    """A ``servoid live`` process: its addresses, output and a bounded wait for its end."""

    def __init__(self, args, out, stdin=None):
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.out = Path(out)
        self.proc = subprocess.Popen([sys.executable, "-m", "servoid.cli", "live", *args, "--out", str(out)],
                                     stdin=stdin, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env=env)
        self.lines = []
        self.udp = self.http = None
        # a thread reads the output, so that no wait here can block on a pipe
        self.reader = threading.Thread(target=lambda: self.lines.extend(iter(self.proc.stdout.readline, "")),
                                       daemon=True)
        self.reader.start()
        deadline = time.monotonic() + WAIT
        while time.monotonic() < deadline and self.proc.poll() is None:
            lines = list(self.lines)
            if any(line.startswith("listening on") for line in lines):
                break
            time.sleep(0.05)
        for line in list(self.lines):
            if line.startswith("dashboard at http://"):
                self.http = line.split()[-1].rstrip("/")
            if line.startswith("listening on udp://"):
                host, port = line.split("udp://")[1].strip().rsplit(":", 1)
                self.udp = (host, int(port))
        if not any(line.startswith("listening on") for line in self.lines):
            self.proc.kill()
            self.reader.join(WAIT)
            raise AssertionError("servoid live did not start: " + "".join(self.lines))

    def wait(self, timeout=WAIT, code=0) -> str:
        self.proc.wait(timeout=timeout)
        self.reader.join(timeout)
        text = "".join(self.lines)
        assert self.proc.returncode == code, text
        return text

    def result(self) -> dict:
        return json.loads((self.out / "result.json").read_text())

    def kill(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(WAIT)


@pytest.fixture
def live_processes():
    started = []
    yield started
    for p in started:
        p.kill()


def _start(live_processes, args, out, **kw):
    p = Live(args, out, **kw)
    live_processes.append(p)
    return p


def test_clean_replay_equals_identify_bitwise(bench, tmp_path, live_processes):
    n = len(bench["log"])
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # a PlotJuggler stand-in for --publish
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(WAIT)
    try:
        live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--samples",
                                       str(n), "--idle-timeout", "20", "--publish",
                                       f"udp://127.0.0.1:{rx.getsockname()[1]}"], tmp_path / "out")
        assert main(["replay", bench["log_path"], "-c", bench["config_path"], "--to",
                     f"udp://127.0.0.1:{live.udp[1]}", "--speed", str(SPEED)]) == 0
        published = json.loads(rx.recv(65536))
        text = live.wait()
    finally:
        rx.close()
    assert isinstance(published["timestamp"], float)
    assert {"estimate", "std", "samples", "dropped"} <= set(published["servoid"])
    assert set(published["servoid"]["estimate"]) == {"a", "b", "c", "beta"}
    res = live.result()
    assert "--samples reached" in text and res["ended"] == "--samples reached"
    np.testing.assert_array_equal([res["parameters"][k] for k in bench["config"].plant.parameters], bench["theta"])
    assert {k: res[k] for k in ("samples", "dropped", "duplicates", "reordered", "malformed")} == \
        {"samples": n, "dropped": 0, "duplicates": 0, "reordered": 0, "malformed": 0}
    # the schema of identify --json
    assert {"method", "label", "parameters", "theta0", "settings", "warnings", "model", "config",
            "servoid_version", "true", "error_percent", "std"} <= set(res)
    assert (tmp_path / "out" / "checkpoint.npz").exists() and not list((tmp_path / "out").glob(".*.tmp"))


def test_lossy_replay_counts_every_fault_and_survives(bench, tmp_path, live_processes):
    live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--idle-timeout", "3",
                                   "--stall", "0.5"], tmp_path / "out")
    counts = replay(bench["log"], bench["log"].reference_velocity, live.udp, speed=SPEED, drop=0.02, duplicate=0.01,
                    reorder=0.01, garbage=0.01, seed=4)
    live.wait()
    res = live.result()
    plan = plan_replay(len(bench["log"]), batch=int(SPEED), drop=0.02, duplicate=0.01, reorder=0.01, garbage=0.01,
                       rng=np.random.default_rng(4))
    _, gaps = _reference_link(plan.order.tolist(), 64)
    assert res["dropped"] == len(gaps) > 0 and res["duplicates"] == counts["duplicated"] > 0
    assert res["malformed"] == counts["garbage"] > 0 and res["reordered"] > 0
    assert res["settings"]["faults"]["dropouts"] == len(gaps)
    # the quiet that the idle time-out ends the run on is the stream's normal end, not a stall
    assert res["stalls"] == 0 and not any("stalled" in w for w in res["warnings"])
    theta = np.array([res["parameters"][k] for k in bench["config"].plant.parameters])
    np.testing.assert_allclose(theta, bench["theta"], rtol=0.05)


def _serve(server):
    """Run a :class:`LiveServer` on a thread of its own; returns (the thread, a dict that gets "result", its port)."""
    import asyncio

    box = {}
    lines = []
    server.say = lines.append

    def run():
        box["result"] = asyncio.run(server.run())

    th = threading.Thread(target=run, daemon=True)
    th.start()
    deadline = time.monotonic() + WAIT
    while not any(line.startswith("listening on udp://") for line in lines) and time.monotonic() < deadline:
        time.sleep(0.02)
    port = int([line for line in lines if line.startswith("listening on udp://")][0].rsplit(":", 1)[1])
    return th, box, port


def test_an_overflowing_receive_buffer_is_counted_exactly_and_blamed_on_the_receiver(bench, tmp_path, monkeypatch):
    """The receiver falls behind (a receive buffer of a few kB, --speed max): every sequence number not received is
    counted once (received + dropped = last - first + 1, the outages' samples among the dropped), the last sample is
    no stray, and the warnings say the system dropped datagrams at the full buffer.  Before: 76 096 samples lost
    beyond the bridge at the end of a 20 kHz replay were counted nowhere and the last one was called a stray."""
    from servoid.live import server as srv

    monkeypatch.setattr(srv, "RECEIVE_BUFFER", 4096)
    log = bench["log"]
    session = LiveSession(bench["config"], "proposed", log.sample_time)
    server = srv.LiveServer(session, "udp://127.0.0.1:0", tmp_path / "out", idle_timeout=1.0, stall=0,
                            warn=lambda text: None)
    th, box, port = _serve(server)
    replay(log, log.reference_velocity, ("127.0.0.1", port), speed=math.inf, batch=64, stop_after=len(log) - 1)
    time.sleep(0.5)                                                # the buffer drained: the last sample arrives
    replay(log, log.reference_velocity, ("127.0.0.1", port), speed=math.inf, start=len(log) - 1)
    th.join(WAIT)
    res = box["result"]
    first, nxt = res["settings"]["first_sequence"], res["settings"]["next_sequence"]
    assert res["received"] + res["dropped"] == nxt - first and nxt == len(log)
    assert res["strays"] == 0 and res["outage_samples"] <= res["dropped"]
    if Path("/proc/net/udp").exists():
        assert res["buffer_drops"] > 0 and res["dropped"] > 0
        assert any(w.startswith("the receiver fell behind: the system dropped") for w in res["warnings"])
        assert not any("corrupted" in w for w in res["warnings"])


def test_a_machine_that_sends_nothing_is_said_once_and_the_run_goes_on(bench, tmp_path, monkeypatch):
    """A joint's controller sending to another port: "listening on udp://..." and then nothing, for ever (the idle
    time-out counts from the first datagram).  Now, after NO_DATA_SAY s without a datagram, the address it listens on
    is said once, and the run goes on: a sample that arrives later is identified and the idle time-out ends it.  A
    stream that starts in time is not told so."""
    import asyncio

    from servoid.live import server as srv

    monkeypatch.setattr(srv, "NO_DATA_SAY", 0.3)
    log = bench["log"]
    for delay in (0.8, 0.0):
        said = []
        server = srv.LiveServer(LiveSession(bench["config"], "proposed", log.sample_time), "udp://127.0.0.1:0",
                                tmp_path / f"out{delay}", idle_timeout=0.3, stall=0, warn=said.append)
        th, box, port = _serve(server)
        time.sleep(delay)
        replay(log, log.reference_velocity, ("127.0.0.1", port), speed=math.inf, batch=50, stop_after=100)
        th.join(WAIT)
        told = [w for w in said if w.startswith("nothing received on")]
        if delay:
            assert len(told) == 1 and f"udp://127.0.0.1:{port} in 0.3 s" in told[0], said
        else:
            assert not told, said
        assert box["result"]["received"] == 100 and box["result"]["ended"] == "no data for 0.3 s"
    # a logger piping CSV lines that has written nothing yet: told of its pipe, not of ports and firewalls
    read, write = os.pipe()
    with open(read) as stdin, open(write, "w") as logger:
        said = []
        server = srv.LiveServer(LiveSession(bench["config"], "proposed", log.sample_time), "-", tmp_path / "stdin",
                                idle_timeout=0.3, stall=0, stdin=stdin, warn=said.append, say=lambda text: None)
        th = threading.Thread(target=lambda: asyncio.run(server.run()), daemon=True)
        th.start()
        time.sleep(0.8)
        logger.write(encode_csv(*_columns(log, np.arange(100))))
        logger.flush()
        th.join(WAIT)
    told = [w for w in said if w.startswith("nothing received on standard input")]
    assert len(told) == 1 and "this pipe" in told[0] and "port" not in told[0], said


def test_a_growing_lag_is_warned(bench, tmp_path, monkeypatch):
    """A stream the processing trails by more than the bound: warned at once (before: a lag of 2.4 s at 30 kHz and of
    6 s at 50 kHz said nothing until the samples were lost)."""
    import asyncio

    from servoid.live import server as srv

    monkeypatch.setattr(srv, "LAG_WARN", 0.2)
    log = bench["log"]
    said = []
    server = srv.LiveServer(LiveSession(bench["config"], "proposed", log.sample_time), "udp://127.0.0.1:0",
                            tmp_path / "out", warn=said.append)
    server._stop = asyncio.Event()
    cols = _columns(log)
    server._ingest(decode(encode_binary(*(c[:10] for c in cols))))
    time.sleep(0.3)                                                # the machine's 10 ms took 300 ms to arrive
    server._ingest(decode(encode_binary(*(c[10:20] for c in cols))))
    assert server.lag > 0.2 and len(said) == 1 and said[0].startswith("the receiver is falling behind: lag")
    assert said[0] in server.session.all_warnings()
    server._ingest(decode(encode_binary(*(c[20:30] for c in cols))))
    assert len(said) == 1                                          # once while it stays behind


def test_resume_after_sigterm_equals_an_uninterrupted_run(bench, tmp_path, live_processes):
    log, n = bench["log"], len(bench["log"])
    out = tmp_path / "out"
    args = ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--idle-timeout", "20",
            "--checkpoint-every", "500"]
    first = _start(live_processes, args, out)
    replay(log, log.reference_velocity, first.udp, speed=1e9, batch=50, stop_after=n // 2)
    deadline = time.monotonic() + WAIT
    while not (out / "checkpoint.npz").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    first.proc.send_signal(signal.SIGTERM)
    assert "signal SIGTERM" in first.wait()
    part = first.result()
    k = part["settings"]["next_sequence"]
    assert 0 < part["samples"] == k <= n // 2 and part["ended"] == "signal SIGTERM"
    second = _start(live_processes, args + ["--resume", "--samples", str(n)], out)
    replay(log, log.reference_velocity, second.udp, speed=SPEED, start=k)
    text = second.wait()
    assert f"resumed from {out / 'checkpoint.npz'} at sample {k}" in text
    res = second.result()
    np.testing.assert_array_equal([res["parameters"][p] for p in bench["config"].plant.parameters], bench["theta"])
    assert res["samples"] == n and res["settings"]["resumed_at"] == k and res["dropped"] == 0


def test_samples_then_resume_from_next_sequence_equals_an_uninterrupted_run(bench, tmp_path, live_processes):
    """--samples N ending mid-datagram: next_sequence is the first sample not processed (before: the datagram's end,
    48 samples further, which --resume then skipped silently)."""
    log, n = bench["log"], len(bench["log"])
    out = tmp_path / "out"
    k = 1000                                                       # not a multiple of the 64 samples per datagram
    args = ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--idle-timeout", "20"]
    first = _start(live_processes, args + ["--samples", str(k)], out)
    replay(log, log.reference_velocity, first.udp, speed=SPEED, batch=64)
    assert "--samples reached" in first.wait()
    part = first.result()
    assert part["samples"] == k and part["settings"]["next_sequence"] == k
    second = _start(live_processes, args + ["--resume", "--samples", str(n)], out)
    replay(log, log.reference_velocity, second.udp, speed=SPEED, batch=64, start=part["settings"]["next_sequence"])
    second.wait()
    res = second.result()
    np.testing.assert_array_equal([res["parameters"][p] for p in bench["config"].plant.parameters], bench["theta"])
    assert res["samples"] == n and res["dropped"] == 0 and res["duplicates"] == 0
    assert any(w.startswith(f"resumed at sample {k}") for w in res["warnings"])


def _stdin_run(bench, tmp_path, text, *extra, code=0):
    """``servoid live --listen -`` on ``text``: (its output, result.json or None)."""
    proc = subprocess.run([sys.executable, "-m", "servoid.cli", "live", "-c", bench["config_path"], "--listen", "-",
                           "--out", str(tmp_path / "out"), *extra], input=text, capture_output=True, text=True,
                          timeout=WAIT, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    assert proc.returncode == code, proc.stdout + proc.stderr
    path = tmp_path / "out" / "result.json"
    return proc.stdout + proc.stderr, (json.loads(path.read_text()) if path.exists() else None)


def test_csv_comments_and_a_quoted_header_are_skipped(bench, tmp_path):
    log = bench["log"]
    text = ("# exported by the gateway\n\n" + '"seq","t","position","input","reference","reference_velocity"\n'
            + encode_csv(*_columns(log, np.arange(1000))) + "# a comment mid-stream\nnot a sample\n")
    # 1000 samples: 300 ended within the proposed method's start-up ("the identifier never started", status 2)
    _, res = _stdin_run(bench, tmp_path, text)
    assert res["samples"] == 1000 and res["malformed"] == 1
    # the reason of a malformed line is kept (bounded) and said
    assert any("'not a sample'" in w for w in res["warnings"])


def test_a_csv_header_names_the_columns_in_any_order(bench, tmp_path):
    """A header with reference before input: before, ignored and the columns read by position (b -100 %).  Now the
    columns are read by the header's names (the run equals identify to the last bit), and a header with a name
    that is not a field is refused with the names, writing nothing."""
    log = bench["log"]
    idx, t, x, u, r, rv = _columns(log)
    text = "seq,T,position,reference,input,reference_velocity\n" + "".join(
        f"{k},{a!r},{b!r},{d!r},{c!r},{e!r}\n" for k, a, b, c, d, e in zip(idx.tolist(), t.tolist(), x.tolist(),
                                                                         u.tolist(), r.tolist(), rv.tolist()))
    _, res = _stdin_run(bench, tmp_path, text)
    np.testing.assert_array_equal([res["parameters"][p] for p in bench["config"].plant.parameters], bench["theta"])
    assert res["samples"] == len(log) and res["malformed"] == 0
    # reference_velocity may be left out, in any order too
    rec = decode_csv_line("0.5,7,0.25,1,2", ("t", "seq", "position", "input", "reference"))
    assert (rec["seq"][0], rec["t"][0], rec["input"][0], rec["reference_velocity"][0]) == (7, 0.5, 1.0, 0.0)
    out, res = _stdin_run(bench, tmp_path / "b", "seq,time,pos,u,ref\n" + encode_csv(*_columns(log, np.arange(50))),
                          code=2)
    assert res is None and "unknown column 'time'" in out
    assert "the columns are named seq, t, position, input, reference[, reference_velocity], in any order" in out


def test_a_reboot_on_standard_input_ends_the_run_with_the_old_stream(bench, tmp_path):
    log = bench["log"]
    text = encode_csv(*_columns(log, np.arange(1500))) + encode_csv(*_columns(log, np.arange(500)))
    out, res = _stdin_run(bench, tmp_path, text)
    assert "ended: the stream restarted" in out and res["samples"] == 1500
    assert any(w.startswith("the stream restarted: seq 1499 -> 0") for w in res["warnings"])


def test_a_stream_at_another_rate_stops_with_the_fix_and_writes_nothing(bench, tmp_path):
    log = bench["log"]
    cols = list(_columns(log, np.arange(400)))
    cols[1] = cols[1] / 20                                         # 20 kHz against 1 kHz
    out, res = _stdin_run(bench, tmp_path, encode_csv(*cols), code=2)
    assert "sample time is 0.001 s" in out and "--sample-time 5e-05" in out and res is None
    # taken at --sample-time 5e-05; 400 samples (20 ms) end within the method's start-up: said, status 2
    out, res = _stdin_run(bench, tmp_path, encode_csv(*cols), "--sample-time", "5e-05", code=2)
    assert res["samples"] == 400 and "the identifier never started" in out


def test_a_stall_mid_stream_is_warned_the_idle_end_is_not(bench, tmp_path, live_processes):
    log = bench["log"]
    live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--idle-timeout",
                                   "1.5", "--stall", "0.3"], tmp_path / "out")
    replay(log, log.reference_velocity, live.udp, speed=1e9, batch=50, stop_after=1000)
    time.sleep(0.8)
    replay(log, log.reference_velocity, live.udp, speed=1e9, batch=50, start=1000, stop_after=1000)
    live.wait()
    res = live.result()
    assert res["stalls"] == 1 and sum("stalled" in w for w in res["warnings"]) == 1 and res["samples"] == 2000


def test_signal_during_the_warm_up_ends_cleanly(bench, tmp_path):
    """Ctrl-C while the kernels load: before, a KeyboardInterrupt traceback from numba and nothing written."""
    proc = subprocess.Popen([sys.executable, "-m", "servoid.cli", "live", "-c", bench["config_path"], "--listen",
                             "udp://127.0.0.1:0", "--out", str(tmp_path / "out")], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    try:
        line = proc.stdout.readline()
        assert line.startswith("warming up"), line
        proc.send_signal(signal.SIGINT)
        text, _ = proc.communicate(timeout=WAIT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(WAIT)
    assert "Traceback" not in text and "ended: signal SIGINT" in text and proc.returncode == 2, text
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert res["ended"] == "signal SIGINT" and (tmp_path / "out" / "checkpoint.npz").exists()


def test_a_port_in_use_and_an_unreachable_publish_are_said(bench, tmp_path, live_processes):
    pytest.importorskip("aiohttp", reason="the dashboard needs the extra servoid[live] (aiohttp)")
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen()
    try:
        port = busy.getsockname()[1]
        proc = subprocess.run([sys.executable, "-m", "servoid.cli", "live", "-c", bench["config_path"], "--listen",
                               "udp://127.0.0.1:0", "--http", f"127.0.0.1:{port}", "--out", str(tmp_path / "a")],
                              capture_output=True, text=True, timeout=WAIT)
    finally:
        busy.close()
    assert proc.returncode == 2 and f"--http 127.0.0.1:{port}" in proc.stderr and "free port" in proc.stderr
    assert "check the path" not in proc.stderr
    # --publish to where nothing can be sent (a broadcast address without SO_BROADCAST; port 0 is refused at the
    # start, test_live2_review.py): said once, the run goes on
    live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--samples", "600",
                                   "--publish", "udp://255.255.255.255:9", "--idle-timeout", "20"], tmp_path / "b")
    replay(bench["log"], bench["log"].reference_velocity, live.udp, speed=1e9, batch=50, stop_after=600)
    text = live.wait()
    assert text.count("--publish udp://255.255.255.255:9: cannot send") == 1 and live.result()["samples"] == 600


def test_an_earlier_run_names_resume_first(bench, tmp_path, capsys):
    (tmp_path / "checkpoint.npz").write_bytes(b"")
    assert main(["live", "-c", bench["config_path"], "--listen", "-", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and err.index("--resume") < err.index("--force"), err


def _checkpointed(bench, tmp_path, n):
    """``(out, session)``: a session that has processed the log's first ``n`` samples, checkpointed in ``out``."""
    out = tmp_path / "out"
    out.mkdir()
    s = LiveSession(bench["config"], "proposed", bench["log"].sample_time)
    s.feed(decode(encode_binary(*_columns(bench["log"], np.arange(n)))))
    s.save(out / "checkpoint.npz")
    return out, s


def test_a_refused_resume_names_the_way_to_start_afresh_that_is_accepted(bench, tmp_path, capsys):
    """--out holds a run of the joint's first config; --resume with the config changed (kp) or another --method was
    refused with "start afresh without --resume", and that was refused in turn ("... exists: pass --resume ..., --force
    ..."), sending the engineer round in a circle.  Now the refusal names --force (or another --out)."""
    import tomli_w

    out, s = _checkpointed(bench, tmp_path, 500)
    (out / "result.json").write_text(json.dumps(s.result()))
    raw = copy.deepcopy(bench["config"].raw)
    raw["controller"]["kp"] = 1.5 * raw["controller"]["kp"]
    other = tmp_path / "kp.toml"
    other.write_text(tomli_w.dumps(raw))
    base = ["live", "--listen", "-", "--out", str(out)]
    for argv in ([*base, "-c", str(other), "--resume"], [*base, "-c", bench["config_path"], "--method", "rls",
                                                          "--resume"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "--force in place of --resume" in err and "another --out" in err, err
        assert "start afresh without --resume" not in err, err
    assert "resume with --method proposed" in err, err
    # what the old message advised is refused: without --resume, --out's earlier run needs --force
    assert main([*base, "-c", str(other)]) == 2
    assert "--force" in capsys.readouterr().err


def test_a_resume_whose_samples_limit_is_already_reached_is_refused(bench, tmp_path, capsys):
    """--resume --samples 300 on a checkpoint of 500 received samples: before, the run waited for the machine and ended
    at its first datagram with nothing processed.  Now it is refused at once, naming the count and the fix."""
    out, _ = _checkpointed(bench, tmp_path, 500)
    for n in (300, 500):
        argv = ["live", "-c", bench["config_path"], "--listen", "-", "--out", str(out), "--resume", "--samples", str(n)]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"--samples {n}: the checkpoint" in err and "received 500 samples already" in err, err
        assert "give more than 500, or 0 for no limit" in err, err


def test_csv_on_standard_input_equals_identify(bench, tmp_path, live_processes):
    log = bench["log"]
    text = "seq,t,position,input,reference,reference_velocity\n" + encode_csv(*_columns(log))
    lines = text.splitlines(keepends=True)
    lines.insert(100, "this line is not a sample\n")
    src = tmp_path / "in.csv"
    src.write_text("".join(lines))
    with open(src) as fh:
        live = _start(live_processes, ["-c", bench["config_path"], "--listen", "-"], tmp_path / "out", stdin=fh)
        assert "end of standard input" in live.wait()
    res = live.result()
    np.testing.assert_array_equal([res["parameters"][p] for p in bench["config"].plant.parameters], bench["theta"])
    assert res["malformed"] == 1 and res["samples"] == len(log)


def test_publish_message_is_plotjuggler_json():
    """Every datagram carries the same keys from the first on, null where not known yet (before: a key appeared
    only once its value was known, the std about a second into the run)."""
    from servoid.live.server import PUBLISHED

    state = {"t": 1.0, "parameters": {"a": 1.0}, "std": {"a": None}, "samples": 3, "lag_ms": 0.5}
    body = json.loads(publish_message(state))["servoid"]
    assert json.loads(publish_message(state))["timestamp"] == 1.0
    assert list(body) == ["estimate", "std", *PUBLISHED]
    assert (body["estimate"], body["std"], body["samples"]) == ({"a": 1.0}, {"a": None}, 3)
    later = dict(state, std={"a": 0.1}, dropped=2, rate_hz=1000.0, excitation=0.3, output_error_rms=0.01)
    assert list(json.loads(publish_message(later))["servoid"]) == list(body)


def test_published_parameters_named_like_a_count_or_a_std_keep_their_values():
    """A parameter called "samples" was overwritten by the count of samples, and one called "b_std" by the std of
    "b", in the one object every value shared; each now keeps its own series."""
    state = {"t": 1.0, "parameters": {"samples": 0.5, "b": 2.0, "b_std": 3.0},
             "std": {"samples": 0.01, "b": 0.02, "b_std": 0.03}, "samples": 1000}
    body = json.loads(publish_message(state))["servoid"]
    assert body["estimate"] == state["parameters"] and body["std"] == state["std"] and body["samples"] == 1000


@pytest.mark.parametrize("argv, words", [
    (["live", "-c", "servo-benchmark", "--listen", "tcp://127.0.0.1:1"], ["--listen", "udp://HOST:PORT"]),
    (["live", "-c", "servo-benchmark", "--listen", "udp://127.0.0.1:99999"], ["--listen", "port 0-65535"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--http", "nohost"], ["--http", "HOST:PORT"]),
    # the example shows the form the option takes; --http takes HOST:PORT and http://HOST:PORT, as its --help says
    (["live", "-c", "servo-benchmark", "--listen", "udp://127.0.0.1"], ["--listen", "e.g. udp://127.0.0.1:9870"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--publish", "udp://127.0.0.1:x"],
     ["--publish", "give udp://HOST:PORT with a port 0-65535, e.g. udp://127.0.0.1:9870"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--http", "127.0.0.1"],
     ["--http", "give HOST:PORT (or http://HOST:PORT) with a port 0-65535, e.g. 127.0.0.1:8080"]),
    (["replay", "LOG", "-c", "servo-benchmark", "--to", "udp://127.0.0.1:0"], ["--to", "port 0 cannot be a destination",
                                                                             "e.g. udp://127.0.0.1:9870"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--resume"], ["--resume", "does not exist"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--window", "0"], ["--window", "at least 1"]),
    (["live", "-c", "servo-benchmark", "--listen", "udp://[::1]:9870"], ["--listen", "IPv6", "127.0.0.1"]),
    (["live", "-c", "servo-benchmark", "--listen", "-", "--publish", "udp://[::1]:9870"], ["--publish", "IPv6"]),
    (["replay", "LOG", "-c", "servo-benchmark", "--to", "udp://127.0.0.1:9", "--speed", "fast"], ["--speed", "max"]),
    (["replay", "LOG", "-c", "servo-benchmark", "--to", "udp://127.0.0.1:9", "--drop", "1.5"], ["--drop", "probability"]),
])
def test_bad_arguments_name_the_option_the_value_and_the_fix(argv, words, bench, tmp_path, capsys):
    argv = [bench["log_path"] if a == "LOG" else a for a in argv] + (["--out", str(tmp_path)] if argv[0] == "live" else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert all(w in err for w in words), err


# -- the dashboard -----------------------------------------------------------------------------------------------------
def test_the_dashboard_ships_its_assets_and_loads_nothing_from_outside():
    for name in STATIC_FILES:
        assert (STATIC / name).is_file(), name
    page = (STATIC / "index.html").read_text() + (STATIC / "dashboard.js").read_text()
    assert "http://" not in page and "https://" not in page.replace('href="/static/LICENSE', "")
    assert "MIT" in (STATIC / "LICENSE-uPlot.txt").read_text()


def _get(url):
    with urllib.request.urlopen(url, timeout=WAIT) as r:
        return r.headers, r.read()


def _chromium():
    return shutil.which("chromium") or shutil.which("chromium-browser")


def _browse(url, *flags):
    """Headless Chromium (its own new profile, no network but this server) on ``url`` with ``flags``."""
    profile = tempfile.mkdtemp(prefix="servoid-chromium-")
    try:
        cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
               "--disable-background-networking", "--disable-component-update", "--disable-sync",
               f"--user-data-dir={profile}", "--virtual-time-budget=3000", "--window-size=1280,1100", *flags, url]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=WAIT).stdout
    finally:
        shutil.rmtree(profile, ignore_errors=True)


def _shown(dom):
    """``{id: data-value}`` of every value the page shows."""
    import re

    return dict(re.findall(r'id="v-([\w-]+)" data-value="([^"]*)"', dom))


def test_api_state_and_the_page(bench, tmp_path, live_processes):
    pytest.importorskip("aiohttp", reason="the dashboard needs the extra servoid[live] (aiohttp)")
    live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--http",
                                   "127.0.0.1:0", "--idle-timeout", "1"], tmp_path / "out")
    headers, body = _get(live.http + "/api/state")
    state = json.loads(body)
    assert {"samples", "parameters", "std", "warnings", "lag_ms", "dropped", "duplicates", "reordered",
            "malformed"} <= set(state) and state["samples"] == 0
    headers, body = _get(live.http + "/")
    assert "default-src 'self'" in headers["Content-Security-Policy"] and b"/static/uPlot.iife.min.js" in body
    for name in STATIC_FILES:
        assert _get(f"{live.http}/static/{name}")[1] == (STATIC / name).read_bytes()
    with pytest.raises(urllib.error.HTTPError):
        _get(live.http + "/static/../session.py")
    live.proc.send_signal(signal.SIGTERM)  # no data came: the idle time-out has not started
    # nothing received: said on stderr and in result.json, and the exit status is an error's (2)
    text = live.wait(code=2)
    assert "signal SIGTERM" in text and "servoid: error: no valid sample received" in text
    res = live.result()
    assert res["samples"] == 0 and res["warnings"][0].startswith("no valid sample received")


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed (Debian: apt-get install chromium; "
                                                 ".ci/run installs it)")
def test_a_real_browser_shows_what_api_state_says(bench, tmp_path, live_processes):
    pytest.importorskip("aiohttp", reason="the dashboard needs the extra servoid[live] (aiohttp)")
    log = bench["log"]
    live = _start(live_processes, ["-c", bench["config_path"], "--listen", "udp://127.0.0.1:0", "--http", "127.0.0.1:0",
                                   "--idle-timeout", "30", "--stall", "0"], tmp_path / "out")
    n = len(log)
    loaded = threading.Event()

    def machine():
        # the first half, then (once the browser has loaded the page mid-stream) the rest
        replay(log, log.reference_velocity, live.udp, speed=2.0, stop_after=n // 2)
        loaded.wait(WAIT)
        replay(log, log.reference_velocity, live.udp, speed=2.0, start=n // 2)

    sender = threading.Thread(target=machine)
    sender.start()
    try:
        deadline = time.monotonic() + WAIT
        while json.loads(_get(live.http + "/api/state")[1])["samples"] == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        during = _shown(_browse(live.http + "/", "--dump-dom"))
    finally:
        loaded.set()
        sender.join(WAIT)
    # loaded while the replay streamed: some samples shown, not all
    assert 0 < int(during["samples"]) <= n // 2 and during["method"] == "proposed"
    # the stream has ended: what the page shows must be what /api/state says, value for value
    deadline = time.monotonic() + WAIT
    settled = ("samples", "parameters", "std", "output_error_rms", "excitation")
    before = {}
    while time.monotonic() < deadline:
        # settled: every sample processed and the std recomputed after the last (about once a second)
        state = json.loads(_get(live.http + "/api/state")[1])
        if state["samples"] == n and {k: state[k] for k in settled} == before:
            break
        before = {k: state[k] for k in settled}
        time.sleep(1.2)
    shown = _shown(_browse(live.http + "/", "--dump-dom"))
    assert {k: v for k, v in json.loads(_get(live.http + "/api/state")[1]).items() if k in settled} == before
    for name in bench["config"].plant.parameters:
        assert float(shown[f"parameters-{name}"]) == state["parameters"][name]
        assert float(shown[f"true-{name}"]) == state["true"][name]
        s = shown[f"std2-{name}"]
        assert (s == "null" and state["std"][name] is None) or float(s) == state["std"][name]
    for key in ("samples", "dropped", "duplicates", "reordered", "malformed", "late", "stalls", "output_error_rms",
                "excitation"):
        assert (shown[key] == "null" and state[key] is None) or float(shown[key]) == state[key], key
    assert shown["method"] == state["method"]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    shot = ARTIFACTS / "live-dashboard.png"
    shot.unlink(missing_ok=True)
    _browse(live.http + "/", f"--screenshot={shot}")
    print(f"dashboard screenshot: {shot}")
    assert shot.is_file() and shot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    live.proc.send_signal(signal.SIGINT)
    assert "signal SIGINT" in live.wait()


def test_an_error_that_jumps_without_change_detection_is_warned(bench):
    """A review's belt axis whose mass doubled mid-stream (detection off): the output error went 500 times up and
    live said nothing.  The session now warns when the newest tenth of its history is ERROR_JUMP times the level
    before, naming [identifier.change]; not on the same stream without the jump, nor with detection on."""
    from servoid.live.session import ERROR_JUMP

    log = bench["log"]
    s = LiveSession(bench["config"], "proposed", log.sample_time, history_points=64, recent=2000)
    s.feed(decode(encode_binary(*_columns(log))))
    s.drain()
    assert s.hist_n >= 20 and not any("times its level before" in w for w in s.all_warnings())
    n = s.hist_n
    s.hist_error[n - max(3, n // 10):n] = 2.0 * ERROR_JUMP * np.nanmedian(s.hist_error[n // 5:n])
    jump = [w for w in s.all_warnings() if "times its level before" in w]
    assert len(jump) == 1 and "[identifier.change]" in jump[0], s.all_warnings()
    raw = copy.deepcopy(bench["config"].raw)
    raw["identifier"]["change"] = {"enabled": True}
    watched = LiveSession(parse_config(raw), "proposed", log.sample_time, history_points=64, recent=2000)
    watched.feed(decode(encode_binary(*_columns(log))))
    watched.drain()
    k = watched.hist_n
    watched.hist_error[k - max(3, k // 10):k] *= 1e3
    assert not any("times its level before" in w for w in watched.all_warnings())


def test_a_gap_in_the_stream_is_filled_as_identify_fills_the_log_without_those_rows(bench, tmp_path):
    """30 samples lost on the way: live interpolated the input across the gap where the log's reader holds the command
    (``servoid.record.HELD_COLUMNS``), so the two ended apart; now the link fills a gap as the reader does, and the live
    result equals ``identify`` on the log with those rows deleted, to the last bit."""
    from servoid.record import Log

    log, cfg = bench["log"], bench["config"]
    keep = np.r_[0:1200, 1230:len(log)]
    gapped = Log(t=log.t[keep], position=log.position[keep], input=log.input[keep], reference=log.reference[keep],
                 reference_velocity=log.reference_velocity[keep], nan_columns=("position",))
    expected = servoid.identify(gapped, cfg).theta
    _, res = _stdin_run(bench, tmp_path, encode_csv(*_columns(log, keep)))
    assert res["dropped"] == 30
    np.testing.assert_array_equal([res["parameters"][p] for p in cfg.plant.parameters], expected)


def test_a_signal_during_the_warm_up_is_held_until_the_step_returns():
    """A SIGINT raised from the handler inside numba's dispatcher (the warm-up loads the kernels) came out once as a
    SystemError; inside ``deferred()`` it is held, the step finishes, and it ends the run on leaving."""
    from servoid.cli import _signals_end_the_run, _Stopped

    with _signals_end_the_run() as signals:
        with pytest.raises(_Stopped, match="SIGINT"):
            with signals.deferred():
                os.kill(os.getpid(), signal.SIGINT)
                time.sleep(0.05)            # the handler has run: nothing was raised here
                assert signals.pending()
                done = True
        assert done


def _page_server(state, history, answers=None):
    """A plain HTTP server on 127.0.0.1 (a free port) that serves the dashboard's page and assets and the given
    ``/api/state`` and ``/api/history``: the page's drawing checked on chosen data, without a run.  With ``answers``
    only the first that many ``/api/state`` requests are answered, the rest get 503 (a server that has gone)."""
    import http.server

    asked = []

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            name = self.path.split("?")[0]
            if name == "/api/state":
                asked.append(name)
                if answers is not None and len(asked) > answers:
                    self.send_error(503)
                    return
            if name == "/":
                body, kind = (STATIC / "index.html").read_bytes(), "text/html"
            elif name.startswith("/static/") and name[8:] in STATIC_FILES:
                body, kind = (STATIC / name[8:]).read_bytes(), STATIC_FILES[name[8:]]
            elif name in ("/api/state", "/api/history"):
                body, kind = json.dumps(state if name == "/api/state" else history).encode(), "application/json"
            else:
                self.send_error(404)
                return
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _a_joints_state_and_history(t0):
    """``(state, history)`` of a joint's run, its clock starting at ``t0``: 200 history points 50 ms apart; ``visc``
    settles at 1.2 with a std of 0.01 after a std of 30 over its first second, ``grav`` the same times 30."""
    n = 200
    t = [t0 + 0.05 * k for k in range(n)]
    p = [0.6 + 2.0 * math.exp(-k / 10) * math.sin(k) if k < 40 else 1.2 + 1e-4 * math.sin(k) for k in range(n)]
    s = [None] * 10 + [30.0] * 20 + [0.01] * (n - 30)
    names = ("visc", "grav")
    state = {"running": True, "ended": "", "method": "proposed", "samples": 10000, "t": t[-1], "rate_hz": 1000.0,
             "lag_ms": 0.5, "dropped": 0, "duplicates": 0, "reordered": 0, "malformed": 0, "late": 0, "stalls": 0,
             "output_error_rms": 0.1, "excitation": 0.05, "warnings": [], "true": None, "sample_time": 0.001,
             "parameters": {m: p[-1] for m in names}, "std": {m: s[-1] for m in names}}
    history = {"t": t, "parameters": {"visc": p, "grav": [30 * v for v in p]},
               "std": {"visc": s, "grav": [None if v is None else 30 * v for v in s]},
               "output_error_rms": [0.1] * n, "stride": 1}
    return state, history


def _page_on(state, history, answers=None):
    """The page's DOM, loaded by a real browser, on the given ``/api/state`` and ``/api/history``."""
    server = _page_server(state, history, answers)
    try:
        return _browse(f"http://127.0.0.1:{server.server_address[1]}/", "--dump-dom")
    finally:
        server.shutdown()
        server.server_close()


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed (Debian: apt-get install chromium; "
                                                 ".ci/run installs it)")
def test_an_estimate_chart_is_scaled_to_the_estimate_not_to_the_start_up_band():
    """A joint's viscous term, 1.2 settled with a std of 0.01, had a std of 30 over its first second (the data did
    not identify it yet): the chart was scaled to that band, -60 to 60, and the estimate and its settled band were a
    flat line at 0.  Now the y range is the estimate's history and its latest band; the start-up band is clipped."""
    import re

    names = ("visc", "grav")
    state, history = _a_joints_state_and_history(0.0)
    dom = _page_on(state, history)
    _check_time_axis(dom, state, history, 0.0)
    for name, scale in zip(names, (1.0, 30.0)):
        found = re.search(rf'id="chart-{name}" data-ymin="([^"]+)" data-ymax="([^"]+)"', dom)
        assert found, dom[:2000]
        ymin, ymax = float(found[1]), float(found[2])
        values = history["parameters"][name]
        last_band = (values[-1] - 2 * 0.01 * scale, values[-1] + 2 * 0.01 * scale)
        # every estimate and the latest band are in view, and the start-up band (+/-60 x scale) is not the scale
        assert ymin <= min(values + [last_band[0]]) and ymax >= max(values + [last_band[1]])
        assert ymax - ymin < 1.2 * (max(values) - min(values)), (name, ymin, ymax)


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed (Debian: apt-get install chromium; "
                                                 ".ci/run installs it)")
def test_the_page_says_the_run_ended_when_its_server_closes_after_the_end():
    """servoid live closes its dashboard when the run ends: the page had shown "ended: --samples reached", then read
    "no connection" at its next poll, as if the run had failed.  Now a page that saw the end keeps it and says the
    server has closed; one that loses a running server says when it last heard from it and that the values are from
    then."""
    import re

    state, history = _a_joints_state_and_history(0.0)
    ended = dict(state, running=False, ended="--samples reached")
    status = re.compile(r'id="status" class="([^"]*)">([^<]*)<')
    found = status.search(_page_on(ended, history, answers=1))
    assert found and found[1] == "status ended", found
    assert found[2].startswith("ended: --samples reached (the server has closed"), found[2]
    found = status.search(_page_on(state, history, answers=1))
    assert found and found[2].startswith("no connection since ") and "the values shown are from that time" in found[2]
    # values stay as last seen
    assert _shown(_page_on(state, history, answers=1))["samples"] == "10000"
    found = status.search(_page_on(state, history, answers=0))
    assert found and found[2].startswith("no connection: is servoid live running"), found[2]


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed (Debian: apt-get install chromium; "
                                                 ".ci/run installs it)")
def test_parameters_named_error_or_constructor_get_charts_of_their_own():
    """A parameter may be called by any identifier: one called "error" took the output error's chart (drawn over
    with the rms, the output error had none), and one called "constructor" found the charts object's own member and
    got no chart at all.  Each now has its chart, scaled to its own estimate, beside the output error's."""
    import re

    state, history = _a_joints_state_and_history(0.0)
    rename = {"visc": "error", "grav": "constructor"}
    for key in ("parameters", "std"):
        state[key] = {rename[k]: v for k, v in state[key].items()}
        history[key] = {rename[k]: v for k, v in history[key].items()}
    dom = _page_on(state, history)
    for name in rename.values():
        found = re.search(rf'id="chart-{name}" data-ymin="([^"]+)" data-ymax="([^"]+)"', dom)
        assert found, (name, dom[:3000])
        values = history["parameters"][name]
        assert float(found[1]) <= min(values) and float(found[2]) >= max(values)
    assert 'id="chart-output-error"' in dom and dom.count('class="uplot') == 3


@pytest.mark.skipif(_chromium() is None, reason="headless Chromium is not installed (Debian: apt-get install chromium; "
                                                 ".ci/run installs it)")
def test_a_machine_on_the_unix_epoch_clock_gets_a_readable_time_axis_and_t():
    """A controller that stamps its samples with the Unix time: before, the header read "t 1.76664e+9 s" for the whole
    run and the charts' tick labels (1,766,636,001.5 ...) ran into each other.  Now t is shown to the sample and the
    charts run from the first point, the origin said above them (a stream whose clock starts at 0 is drawn as it is:
    the test above)."""
    state, history = _a_joints_state_and_history(1766636000.0)
    _check_time_axis(_page_on(state, history), state, history, 1766636000.0)


def _check_time_axis(dom, state, history, origin):
    """The page's t is the state's to the sample, and its charts run from ``history["t"][0] - origin``."""
    import re

    shown = re.search(r'id="v-t" data-value="([^"]+)">([^<]+)<', dom)
    assert shown and float(shown[1]) == state["t"] and abs(float(shown[2]) - state["t"]) < 0.0005, shown
    told = re.search(r'id="time-origin" data-value="([^"]*)">([^<]*)<', dom)
    assert told and float(told[1]) == origin, told
    assert ("s since t = 1766636000 s" in told[2]) == bool(origin), told[2]
    span = history["t"][-1] - history["t"][0]
    for name in history["parameters"]:
        x = re.search(rf'id="chart-{name}"[^>]*data-xmin="([^"]+)" data-xmax="([^"]+)"', dom)
        assert x, dom[:2000]
        start = history["t"][0] - origin
        assert float(x[1]) == start and float(x[2]) == pytest.approx(start + span, abs=1e-6), (origin, x.groups())


def test_a_session_gives_the_physical_parameters_their_std(bench):
    """With ``[physical]`` the live result reported the physical values bare ("no std") beside the model parameters'
    std; now their delta-method std, as identify's without a covariance."""
    log = bench["log"]
    raw = copy.deepcopy(bench["config"].raw)
    raw["physical"] = {"gain": 2.0, "inertia": "J", "names": {"a": "Fv", "c": "mgl", "beta": "offset"}}
    cfg = parse_config(raw)
    s = LiveSession(cfg, "proposed", log.sample_time, history_points=64, recent=2000)
    s.feed(decode(encode_binary(*_columns(log))))
    s.drain()
    res = s.identification()
    assert res.std is not None and set(res.physical) == {"J", "Fv", "mgl", "offset"}
    want = cfg.physical.to_physical_std(res.theta, res.std, cfg.plant.parameters, cfg.plant.phi)
    assert res.physical_std == want and all(math.isfinite(v) and v > 0 for v in want.values())
    assert "no std" not in res.table() and "(std " in res.table()


def test_the_warm_up_runs_the_estimators_first_updates(monkeypatch):
    # rls waits out its state-variable filter before its first update (1.4 s on the servo benchmark): the warm-up of
    # the derivative source's memory stopped before it, and the update's kernel compiled on the link's 1382nd sample
    from servoid.live import session as live_session

    cfg = servoid.load_config(servoid.example_path("servo-benchmark"))
    updated = []

    def spied(*args, **kw):
        guard = servoid.guarded_identifier(*args, **kw)
        est = guard.online.estimator
        step = est.update

        def spy(*sample):
            out = step(*sample)
            updated.append(not math.isnan(est.error))
            return out

        est.update = spy
        return guard

    monkeypatch.setattr(live_session, "guarded_identifier", spied)
    live_session.warm_up(cfg, "rls", 0.001)
    assert sum(updated) >= 50
