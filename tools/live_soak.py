"""Peak memory of a live session over a long stream (no network): ``python tools/live_soak.py --samples N``.

The servo benchmark's log is streamed again and again (sequence numbers continuing) through
the wire format's decoder into a :class:`servoid.live.LiveSession`, in datagrams of
``--batch`` samples, with the std recomputed every ``--std-every`` samples as the server does
about once a second.  Prints the peak resident memory (``ru_maxrss``) and the rate at every
power of ten of samples, so that growth would show.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

import servoid
from servoid.live import LiveSession, decode, encode_binary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000_000, help="samples to stream (default 1e7)")
    ap.add_argument("--batch", type=int, default=100, help="samples per datagram (default 100)")
    ap.add_argument("--std-every", type=int, default=20_000, help="recompute the std every N samples (default 20000)")
    ap.add_argument("--example", default="servo-benchmark", help="the example whose log is streamed")
    args = ap.parse_args(argv)
    cfg = servoid.load_config(servoid.example_path(args.example))
    log = servoid.simulate(cfg)
    n = len(log)
    rv = log.reference_velocity_or_zeros(cfg.controller.reference_velocity)
    session = LiveSession(cfg, cfg.identifier.method, log.sample_time)
    t0 = time.perf_counter()
    mark = 100_000
    sent = 0
    while sent < args.samples:
        k = np.arange(sent, min(sent + args.batch, args.samples))
        i = k % n
        session.feed(decode(encode_binary(k, k * log.sample_time, log.position[i], log.input[i], log.reference[i],
                                          rv[i])))
        sent = int(k[-1]) + 1
        if sent % args.std_every < args.batch:
            session.update_std()
        if sent >= mark or sent == args.samples:
            dt = time.perf_counter() - t0
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
            print(f"{sent:>10d} samples  {dt:8.1f} s  {sent / dt:8.0f} samples/s  peak RSS {rss:7.1f} MiB  "
                  f"history {session.hist_n} points (stride {session.stride})", flush=True)
            mark *= 10
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
