"""``servoid replay``: stream a log over UDP as a machine would, with faults injected.

Sample ``k`` of the log is sent with sequence number ``k`` at wall time
``(t_k - t_start) / speed`` after the start (``speed = inf``: as fast as the socket takes
them), ``batch`` samples to a datagram (default: one datagram per millisecond of the
machine's time, at least one sample).  The faults, drawn from one
``numpy.random.Generator`` seeded by ``seed``, act on samples before they are packed:

* ``drop``: the sample is never sent;
* ``duplicate``: it is sent twice (the copy right after it);
* ``reorder``: it is swapped with the sample 1 to 3 places later;
* ``garbage``: per datagram, a malformed datagram (random bytes, a truncated record or
  broken JSON) is sent before it.
"""

from __future__ import annotations

import math
import socket
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ServoidError
from ..record import Log
from ..validators import is_real
from .session import RATE_TOLERANCE, RATE_WARN_TOLERANCE
from .wire import MAGIC, encode_binary, encode_json, max_samples_per_datagram

__all__ = ["ReplayPlan", "plan_replay", "replay", "rate_warning", "summary", "FORMATS"]

#: The longest a replay may take (s, about 11.6 days): a slower ``--speed`` is a typo, not a demo.
MAX_SECONDS = 1e6
#: Wire forms ``replay --format`` sends.
FORMATS = ("binary", "json")


@dataclass
class ReplayPlan:
    """What will be sent: sample indices in sending order, datagram boundaries, garbage before which datagram."""

    order: np.ndarray
    cuts: np.ndarray
    garbage: np.ndarray
    counts: dict


def plan_replay(n: int, *, start: int = 0, batch: int = 1, drop: float = 0.0, duplicate: float = 0.0,
                reorder: float = 0.0, garbage: float = 0.0, rng: np.random.Generator) -> ReplayPlan:
    """The sending order of samples ``start .. n-1`` with the faults drawn from ``rng``."""
    idx = np.arange(start, n)
    # reorder: swap a sample with one 1-3 places later
    swaps = np.flatnonzero(rng.random(idx.size) < reorder)
    shift = rng.integers(1, 4, size=swaps.size)
    order = idx.copy()
    reordered = 0
    for i, s in zip(swaps.tolist(), shift.tolist()):
        j = i + s
        if j < order.size:
            order[i], order[j] = order[j], order[i]
            reordered += 1
    # drop and duplicate
    keep = rng.random(order.size) >= drop
    dup = (rng.random(order.size) < duplicate) & keep
    order = np.repeat(order, keep.astype(int) + dup.astype(int))
    cuts = np.arange(0, order.size, max(int(batch), 1))
    bad = np.flatnonzero(rng.random(cuts.size) < garbage)
    counts = {"samples": int(idx.size), "sent": int(order.size), "dropped": int(idx.size - keep.sum()),
              "duplicated": int(dup.sum()), "reordered": reordered, "garbage": int(bad.size),
              "datagrams": int(cuts.size)}
    return ReplayPlan(order, cuts, bad, counts)


def check_probability(p, name: str) -> float:
    """A probability in [0, 1), else a ServoidError naming ``name``."""
    if not is_real(p) or not 0 <= p < 1:
        raise ServoidError(f"{name} {p!r}: give a probability from 0 up to (not including) 1, e.g. 0.01")
    return float(p)


def _garbage(rng: np.random.Generator) -> bytes:
    kind = int(rng.integers(3))
    if kind == 0:
        return rng.bytes(int(rng.integers(1, 200)))
    if kind == 1:
        return MAGIC + rng.bytes(int(rng.integers(1, 47)))  # a truncated binary record
    return b'{"seq": 1, "t": ' + rng.bytes(int(rng.integers(1, 20))).hex().encode()  # broken JSON


def replay(log: Log, reference_velocity: np.ndarray, to: tuple[str, int], *, speed: float = 1.0, drop: float = 0.0,
           duplicate: float = 0.0, reorder: float = 0.0, garbage: float = 0.0, seed: int = 0, start: int = 0,
           batch: int | None = None, fmt: str = "binary", stop_after: int | None = None) -> dict:
    """Send ``log`` to ``to`` (loopback or the machine's network); returns the counts and the achieved rate.

    ``stop_after``: send only the first that many samples of the plan (tests).
    """
    for name, p in (("--drop", drop), ("--duplicate", duplicate), ("--reorder", reorder), ("--garbage", garbage)):
        check_probability(p, name)
    if not (speed > 0):
        raise ServoidError(f"--speed {speed!r}: give a number > 0 or 'max'")
    if fmt not in FORMATS:
        raise ServoidError(f"--format {fmt!r}: use one of {list(FORMATS)}")
    n = len(log)
    if not 0 <= start < n:
        raise ServoidError(f"--start {start}: the log has samples 0 to {n - 1}")
    h = log.sample_time
    seconds = (float(log.t[-1]) - float(log.t[start])) / speed
    if not seconds <= MAX_SECONDS:
        # before: --speed 1e-300 ended in an OverflowError traceback (time.sleep), 1e-9 in a replay of centuries
        raise ServoidError(f"--speed {speed!r}: the replay of {float(log.t[-1]) - float(log.t[start]):.6g} s of the "
                           f"log would take {seconds:.3g} s (more than {MAX_SECONDS:g} s); give a larger factor of "
                           "real time (e.g. 0.1, 1, 10) or 'max'")
    if batch is None:
        batch = 64 if math.isinf(speed) else max(1, int(round(1e-3 * speed / h)))
    limit = max_samples_per_datagram() if fmt == "binary" else 500
    if not 1 <= batch <= limit:
        raise ServoidError(f"--batch {batch}: give 1 to {limit} samples per datagram")
    rng = np.random.default_rng(seed)
    plan = plan_replay(n, start=start, batch=batch, drop=drop, duplicate=duplicate, reorder=reorder,
                       garbage=garbage, rng=rng)
    order = plan.order if stop_after is None else plan.order[:stop_after]
    t, x, u, r = log.t, log.position, log.input, log.reference
    rv = reference_velocity
    encode = encode_binary if fmt == "binary" else encode_json
    bad = set(plan.garbage.tolist())
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = 0
    t0 = time.perf_counter()
    try:
        for c, lo in enumerate(plan.cuts.tolist()):
            if lo >= order.size:
                break
            k = order[lo:lo + batch]
            if not math.isinf(speed):
                due = (t[k[-1]] - t[start]) / speed
                wait = due - (time.perf_counter() - t0)
                if wait > 0:
                    time.sleep(wait)
            data = encode(k, t[k], x[k], u[k], r[k], rv[k])
            try:
                if c in bad:
                    sock.sendto(_garbage(rng), to)
                while True:
                    try:
                        sock.sendto(data, to)
                        break
                    except BlockingIOError:  # pragma: no cover - the local buffer is full: wait a little
                        time.sleep(1e-4)
            except OSError as exc:
                # before: "Permission denied (output); check the path and its permissions, and the free disk space"
                raise ServoidError(f"--to udp://{to[0]}:{to[1]}: cannot send ({exc.strerror or exc}) after {sent} "
                                   "samples; give the address servoid live listens on (a broadcast address is "
                                   "refused, the network must be reachable)") from None
            sent += k.size
    finally:
        sock.close()
    seconds = time.perf_counter() - t0
    out = dict(plan.counts)
    out.update(sent=sent, seconds=seconds, rate_hz=sent / seconds if seconds > 0 else math.inf,
               next_sequence=int(order.max()) + 1 if order.size else start)
    return out


def rate_warning(log_h: float, config_h: float, section: str = "[simulation]") -> str:
    """What to say when the log's sample time is not the configuration's (beyond the 0.2 % that ``servoid live``
    warns at, :data:`~servoid.live.session.RATE_WARN_TOLERANCE`); "" when they agree."""
    if not (log_h > 0 and config_h > 0) or abs(log_h / config_h - 1.0) <= RATE_WARN_TOLERANCE:
        return ""
    off = log_h / config_h - 1.0
    then = "refuses the stream" if abs(off) > RATE_TOLERANCE else "warns and identifies with biased estimates"
    return (f"the log's sample time is {log_h:.6g} s ({1 / log_h:.6g} Hz), {100 * off:+.3g} % from the config's "
            f"{section} sample_time {config_h:g} s ({1 / config_h:g} Hz): a servoid live run with this config "
            f"{then}; start it with --sample-time {log_h:.6g} (and a config tuned for that rate), or replay with "
            "the log's own config")


def summary(counts: dict) -> str:
    """One line for the command line."""
    return (f"sent {counts['sent']} samples in {counts['datagrams']} datagrams in {counts['seconds']:.3f} s "
            f"({counts['rate_hz']:.0f} samples/s); injected: dropped {counts['dropped']}, duplicated "
            f"{counts['duplicated']}, reordered {counts['reordered']}, garbage {counts['garbage']}")


