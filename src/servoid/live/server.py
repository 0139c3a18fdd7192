"""``servoid live``: receive samples, identify as they arrive, serve the dashboard, publish, end cleanly.

:class:`LiveServer` runs one :class:`~servoid.live.session.LiveSession` on an asyncio loop:

* samples arrive as UDP datagrams (``udp://HOST:PORT``, :mod:`servoid.live.wire`) or as CSV
  lines on standard input (``-``, read by a thread); each datagram is decoded and processed in
  full before the next is read (no queue in between: what the process cannot keep up with
  waits in the socket's receive buffer, and beyond it is lost and counted as ``dropped``);
* a tick every 50 ms measures the sample rate, the lag and the stalls, recomputes the std
  about once a second (on a worker thread, from a copy of the recent regression), publishes the estimates (``--publish``, PlotJuggler's UDP/JSON form)
  and ends the run after ``idle_timeout`` s without data (counted from the first datagram: a
  server started before the machine waits for it);
* the dashboard (``--http``, the optional extra ``servoid[live]``: aiohttp) serves the page
  and its vendored assets from the package and ``GET /api/state`` / ``GET /api/history``;
* SIGINT or SIGTERM, ``--samples N``, the idle time-out, the end of standard input or a
  restart of the machine's stream (:mod:`servoid.live.link`) end the run: the link is drained,
  and ``DIR/checkpoint.npz`` and ``DIR/result.json`` are written atomically.  A stream whose
  time step is not the sample time (:class:`~servoid.live.session.SampleRateError`) ends it
  with that error and writes nothing.

**Lag** is how far the processing trails the machine's clock: for the last sample processed,
``(wall time now - its machine time t)`` minus the smallest such difference seen in the run
(the fastest a sample ever got through), in milliseconds.  It is meaningful for a stream sent
in real time (``replay --speed 1``); at ``--speed max`` it grows with the run.  A time jump or a
jump of the sequence numbers (:attr:`~servoid.live.session.LiveSession.clock_epoch`) starts the
smallest difference afresh.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

from ..atomic import atomic_write_json, json_text
from ..errors import ServoidError
from ..extras import require
from .link import clock_text
from .session import LiveSession, SampleRateError, compute_std
from .wire import WireError, csv_columns, decode_csv_line, decode_samples

__all__ = ["LiveServer", "parse_udp", "parse_host_port", "STATIC", "STATIC_FILES", "publish_message"]

#: The dashboard's assets, shipped in the package.
STATIC = Path(__file__).parent / "static"
STATIC_FILES = {"index.html": "text/html", "dashboard.js": "text/javascript", "dashboard.css": "text/css",
                "uPlot.iife.min.js": "text/javascript", "uPlot.min.css": "text/css", "LICENSE-uPlot.txt": "text/plain"}
#: Seconds between ticks, std updates and published datagrams.
TICK = 0.05
STD_EVERY = 1.0
PUBLISH_EVERY = 0.05
#: Receive buffer asked for the UDP socket (the kernel may grant less).
RECEIVE_BUFFER = 8 << 20
#: Seconds between two reports of a malformed datagram or line on stderr.
MALFORMED_SAY_EVERY = 10.0
#: Lag (s) beyond which the receiver is warned to be falling behind: what it cannot process waits in the receive
#: buffer, and is lost once the buffer is full (the 8 MiB buffer holds a few seconds of a stream at 1 ms per datagram).
LAG_WARN = 1.0
#: Seconds from the start without anything received (no sample, no malformed datagram) after which the run says so
#: once: --idle-timeout counts from the first datagram, so a machine sending elsewhere left "listening on" unanswered.
NO_DATA_SAY = 10.0


def udp_drops(inode: int):
    """Datagrams the system dropped at the full receive buffer of the UDP socket ``inode`` (Linux's
    ``/proc/net/udp``, its last column); None where that cannot be read."""
    try:
        with open("/proc/net/udp") as fh:
            next(fh)
            for line in fh:
                f = line.split()
                if len(f) >= 13 and f[9] == str(inode):
                    return int(f[-1])
    except (OSError, ValueError, StopIteration):
        return None
    return None


def parse_host_port(text: str, option: str, scheme: str = "", *, required: bool = False) -> tuple[str, int]:
    """``(host, port)`` of ``[scheme://]HOST:PORT`` (``required``: ``scheme://HOST:PORT``); ServoidError naming
    ``option`` and the form it takes, with an example of that form, otherwise."""
    prefix = scheme + "://" if scheme else ""
    form = f"{prefix}HOST:PORT" if required else "HOST:PORT" + (f" (or {prefix}HOST:PORT)" if scheme else "")
    example = (prefix if required else "") + "127.0.0.1:{}"
    default = 9870 if scheme == "udp" else 8080
    body = text
    if scheme and text.startswith(prefix):
        body = text[len(prefix):]
    elif "://" in text or required:
        raise ServoidError(f"{option} {text!r}: give {form}, e.g. {example.format(default)}")
    host, sep, port = body.rpartition(":")
    if host.startswith("[") or ":" in host:
        raise ServoidError(f"{option} {text!r}: IPv6 addresses are not supported; give an IPv4 address or a host "
                           f"name, e.g. {example.format(port if port.isdigit() else default)}")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ServoidError(f"{option} {text!r}: give {form} with a port 0-65535, e.g. {example.format(default)}")
    return host, int(port)


def parse_udp(text: str, option: str, *, destination: bool = False) -> tuple[str, int]:
    """``(host, port)`` of ``udp://HOST:PORT`` (``destination``: where datagrams are sent, so not port 0), the host
    resolved to its IPv4 address (:func:`resolve_ipv4`)."""
    host, port = parse_host_port(text, option, "udp", required=True)
    if destination and port == 0:
        raise ServoidError(f"{option} {text!r}: port 0 cannot be a destination (it means any free port only where "
                           "servoid live listens); give the port servoid live listens on (it prints it: "
                           "\"listening on udp://...\"), e.g. udp://127.0.0.1:9870")
    return resolve_ipv4(host, option, text), port


def resolve_ipv4(host: str, option: str, text: str) -> str:
    """``host``'s IPv4 address (itself when it is one); ServoidError naming ``option`` when it does not resolve (before,
    a name that did not resolve was "cannot bind ...: choose another port" for --listen, and "check the path and its
    permissions" for replay --to)."""
    try:
        return socket.getaddrinfo(host, None, socket.AF_INET, socket.SOCK_DGRAM)[0][4][0]
    except (socket.gaierror, UnicodeError, IndexError) as exc:
        why = getattr(exc, "strerror", None) or str(exc) or type(exc).__name__
        raise ServoidError(f"{option} {text!r}: the host {host!r} does not resolve to an IPv4 address ({why}); give an "
                           "IPv4 address, e.g. 127.0.0.1, or a host name this machine resolves") from None


#: The counts and diagnostics each published datagram carries after the parameters and their std.
PUBLISHED = ("samples", "dropped", "duplicates", "reordered", "malformed", "lag_ms", "rate_hz", "output_error_rms",
             "excitation")


def publish_message(state: dict) -> bytes:
    """One datagram for PlotJuggler's UDP server with the JSON protocol (series ``/servoid/...``).

    ``timestamp`` is the machine time of the last sample (PlotJuggler's "use field as timestamp").  Every
    datagram carries the same keys, from the first on: a value not known yet (the std before it is computed) is
    null.  The estimates and their std are objects of their own (``/servoid/estimate/a``, ``/servoid/std/a``)
    beside the link's counts (``/servoid/samples``): a parameter may be called by any identifier, and one called
    ``samples`` (or ``b_std`` beside ``b``) was overwritten when all shared one object.
    """
    body = {"estimate": dict(state["parameters"]), "std": dict(state["std"])}
    for key in PUBLISHED:
        body[key] = state.get(key)
    return json_text({"timestamp": state["t"], "servoid": body}).encode("utf-8")


class _Receiver(asyncio.DatagramProtocol):
    def __init__(self, server):
        self.server = server

    def datagram_received(self, data, addr):
        self.server.on_datagram(data)


class LiveServer:
    """Run a :class:`LiveSession` until it ends; see the module docstring.

    Parameters
    ----------
    session : LiveSession
    listen : str
        ``udp://HOST:PORT`` or ``-`` (CSV lines on standard input).
    out : path
        Folder of ``result.json`` and ``checkpoint.npz``.
    http : str, optional
        ``HOST:PORT`` of the dashboard.
    publish : str, optional
        ``udp://HOST:PORT`` to send the estimates to.
    checkpoint_every : int
        Write the checkpoint every N samples too (0: only at the end).
    idle_timeout : float
        End after this many seconds without data once data have arrived (0: never).
    stall : float
        Warn when data stop for this many seconds (0: never).
    stdin : file, optional
        Where ``-`` reads (default ``sys.stdin``).
    say : callable
        Where the addresses and the summary are printed.
    warn : callable
        Where what goes wrong during the run is reported (default: stderr), rate-limited.
    """

    def __init__(self, session: LiveSession, listen: str, out, *, http: str | None = None, publish: str | None = None,
                 checkpoint_every: int = 0, idle_timeout: float = 0.0, stall: float = 1.0, stdin=None, say=print,
                 warn=None):
        self.session = session
        self.listen = listen
        self.udp = None if listen == "-" else parse_udp(listen, "--listen")
        self.http = parse_host_port(http, "--http", "http") if http else None
        if self.http:
            # refused here, before the warm-up (tens of seconds of compilation on a fresh install), not after it
            require("aiohttp.web", "live", "servoid live --http")
        self.publish = parse_udp(publish, "--publish", destination=True) if publish else None
        self.out = Path(out)
        self.checkpoint_every = int(checkpoint_every)
        self.idle_timeout = float(idle_timeout)
        self.stall = float(stall)
        self.stdin = stdin
        self.say = say
        self.warn = warn if warn is not None else (lambda text: print(f"servoid live: {text}", file=sys.stderr,
                                                                      flush=True))
        self.reason = ""
        self.error = None
        self._epoch = session.clock_epoch
        self._malformed_said = -math.inf
        self._stall_warning = None
        self.lag = 0.0
        self.lag_max = 0.0
        self.rate = 0.0
        self._min_offset = math.inf
        self._next_checkpoint = (session.samples // self.checkpoint_every + 1) * self.checkpoint_every \
            if self.checkpoint_every else 0
        self._last_data = None
        self._stalled = False
        self._lag_warned = False
        self._inode = None                      # the UDP socket's, to read the system's drops at its buffer
        self._drops_base = session.buffer_drops  # a resumed run's earlier ones
        session.link.cause = self._loss_cause
        session.notify = self.warn

    def _read_drops(self) -> None:
        """Update the session's ``buffer_drops`` from the system's count (Linux), when it can be read."""
        if self._inode is not None:
            n = udp_drops(self._inode)
            if n is not None:
                self.session.buffer_known = True
                self.session.buffer_drops = self._drops_base + n

    def _loss_cause(self) -> str:
        """Why an outage's samples were not received, when the receiver knows it fell behind ("" otherwise)."""
        s = self.session
        self._read_drops()
        lag = f"; lag {self.lag:.3g} s" if self.lag >= 0.1 * LAG_WARN else ""
        if s.buffer_drops > self._drops_base:
            return (f"the receiver fell behind: the system dropped datagrams at the full receive buffer "
                    f"({s.buffer_drops - self._drops_base} so far in this run{lag}), not the network")
        if self.lag > LAG_WARN:
            return (f"the receiver fell behind (lag {self.lag:.3g} s, beyond {LAG_WARN:g} s): the receive buffer "
                    "overflowed?")
        return ""

    @property
    def checkpoint_path(self) -> Path:
        return self.out / "checkpoint.npz"

    @property
    def result_path(self) -> Path:
        return self.out / "result.json"

    # -- samples in ----------------------------------------------------------------------
    def on_datagram(self, data: bytes) -> None:
        if self._stop.is_set():
            return
        try:
            recs, rejected = decode_samples(data)
        except WireError as exc:
            self._malformed(str(exc), "datagram")
            return
        for reason in rejected:                 # each sample rejected counts; the datagram's good ones are taken
            self._malformed(reason, "sample")
        if recs.size:
            self._ingest(recs)

    def _malformed(self, reason: str, what: str) -> None:
        s = self.session
        s.count_malformed(1, reason)
        now = time.monotonic()
        if now - self._malformed_said >= MALFORMED_SAY_EVERY:
            self._malformed_said = now
            self.warn(f"malformed {what} ignored ({s.malformed} so far; reported at most every "
                      f"{MALFORMED_SAY_EVERY:g} s): {reason[:200]}")

    def on_lines(self, lines: list) -> None:
        if self._stop.is_set():
            return
        recs = []
        for line in lines:
            text = line.strip().lstrip("\ufeff")
            if not text or text.startswith("#"):
                continue                        # blank lines and comments
            if self._header_open:
                self._header_open = False
                if not text[:1].isdigit():
                    # the first line that does not start with a digit: a header, which names the columns
                    try:
                        self._columns = csv_columns(text)
                    except ServoidError as exc:
                        self.error = exc
                        self._end("error: " + str(exc))
                        return
                    continue
            try:
                rec = decode_csv_line(text, self._columns)
            except WireError as exc:
                self._malformed(str(exc), "line")
                continue
            if rec is not None:
                recs.append(rec)
        if recs and not self._stop.is_set():
            self._ingest(np.concatenate(recs))

    def _ingest(self, recs) -> None:
        s = self.session
        try:
            n = s.feed(recs)
        except SampleRateError as exc:
            self.error = exc
            self._end("error: " + str(exc))
            return
        now = time.monotonic()
        self._last_data = now
        if self._stalled:
            self._stalled = False
            self._stall_warning = None
            # the stream paused (no data for --stall s): its clock may have paused too, so the lag's base starts
            # afresh (before, a machine that paused for 1.5 s left lag_ms at 1.5 s and "the receiver is falling
            # behind" for the rest of the run); a receiver behind its stream never stalls (the buffer holds data)
            self._min_offset = math.inf
        if s.clock_epoch != self._epoch:
            self._epoch = s.clock_epoch
            self._min_offset = math.inf         # a time jump: the lag's base anew
        if n:
            offset = now - s.t
            self._min_offset = min(self._min_offset, offset)
            self.lag = offset - self._min_offset
            self.lag_max = max(self.lag_max, self.lag)
            if self.lag > LAG_WARN and not self._lag_warned:
                self._lag_warned = True
                text = (f"the receiver is falling behind: lag {self.lag:.2f} s (beyond {LAG_WARN:g} s) at sample "
                        f"{s.samples} (t = {clock_text(s.t, s.h)} s): the processing does not keep up with the "
                        "stream, which waits in the receive buffer and is lost once the buffer is full; send fewer "
                        "samples per second, run a cheaper method, or give servoid live a core of its own")
                s.warnings.append(text)
                del s.warnings[:-10]
                self.warn(text)
            elif self.lag < 0.5 * LAG_WARN:
                self._lag_warned = False
        if self.checkpoint_every and s.samples >= self._next_checkpoint:
            s.save(self.checkpoint_path)
            self._next_checkpoint = (s.samples // self.checkpoint_every + 1) * self.checkpoint_every
        if s.done:
            self._end("--samples reached")
        elif s.link.restarted:
            self._end("the stream restarted")

    def _end(self, reason: str) -> None:
        if not self._stop.is_set():
            self.reason = reason
            self._stop.set()

    # -- the state ---------------------------------------------------------------------------
    def state(self) -> dict:
        out = self.session.state()
        out.update(lag_ms=1e3 * self.lag, lag_max_ms=1e3 * self.lag_max, rate_hz=self.rate,
                   running=not self._stop.is_set(), ended=self.reason, sample_time=self.session.h,
                   listen=self.listen)
        return out

    async def _tick(self) -> None:
        s = self.session
        loop = asyncio.get_running_loop()
        pending = None
        start = time.monotonic()
        mark_t, mark_n = start, s.samples
        std_t = pub_t = start
        pub_n = -1
        publish_failed = False
        no_data_said = False
        sock = None
        if self.publish:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setblocking(False)
        try:
            while not self._stop.is_set():
                await asyncio.sleep(TICK)
                now = time.monotonic()
                if now - mark_t >= 1.0:
                    self.rate = (s.samples - mark_n) / (now - mark_t)
                    mark_t, mark_n = now, s.samples
                    self._read_drops()
                if now - std_t >= STD_EVERY and pending is None:
                    # the std on a worker thread (numpy releases the GIL): samples keep being processed
                    inputs = s.std_inputs()
                    if inputs is not None:
                        pending = loop.run_in_executor(None, compute_std, *inputs)
                    std_t = now
                if pending is not None and pending.done():
                    if pending.exception() is None:
                        s.apply_std(pending.result())
                    pending = None
                last = self._last_data
                quiet = now - (last if last is not None else start)
                if (not no_data_said and last is None and self._malformed_said == -math.inf
                        and quiet >= NO_DATA_SAY):
                    no_data_said = True
                    check = ("the machine sends there (its destination address and port, a firewall between), in "
                             "the wire format of docs/live.md" if self.udp else "the logger writes its CSV lines to "
                             "this pipe (logger | servoid live --listen -) and flushes them")
                    self.warn(f"nothing received on {self._where} in {NO_DATA_SAY:g} s: check that {check}; the run "
                              "waits for it (--idle-timeout counts from the first datagram; SIGINT or SIGTERM ends "
                              "the run)")
                if self.stall and last is not None and not self._stalled and quiet >= self.stall:
                    self._stalled = True
                    s.stalls += 1
                    self._stall_warning = (f"link stalled: no data for {self.stall:g} s after sample {s.samples} "
                                           f"(t = {clock_text(s.t, s.h)} s)")
                    s.warnings.append(self._stall_warning)
                    del s.warnings[:-10]
                if self.idle_timeout and last is not None and quiet >= self.idle_timeout:
                    if self._stall_warning is not None:
                        # the stall that the idle time-out ends the run on is the normal end of a stream, not a fault
                        if self._stall_warning in s.warnings:
                            s.warnings.remove(self._stall_warning)
                        s.stalls -= 1
                        self._stall_warning = None
                    self._end(f"no data for {self.idle_timeout:g} s")
                if sock is not None and now - pub_t >= PUBLISH_EVERY and s.samples != pub_n and s.samples:
                    try:
                        sock.sendto(publish_message(self.state()), self.publish)
                    except OSError as exc:
                        if not publish_failed:    # said once; the run and its result go on
                            publish_failed = True
                            self.warn(f"--publish udp://{self.publish[0]}:{self.publish[1]}: cannot send "
                                      f"({exc.strerror or exc}); the estimates are not published (the run and "
                                      "result.json are not affected); check the address")
                    pub_t, pub_n = now, s.samples
        finally:
            if sock is not None:
                sock.close()
            if pending is not None:
                await asyncio.wait([pending])  # let the worker finish; the end recomputes the std anyway

    # -- the dashboard -----------------------------------------------------------------------
    async def _start_http(self):
        web = require("aiohttp.web", "live", "servoid live --http")

        async def index(request):
            return web.Response(body=(STATIC / "index.html").read_bytes(), content_type="text/html",
                                headers=_HEADERS)

        async def static(request):
            name = request.match_info["name"]
            if name not in STATIC_FILES:
                raise web.HTTPNotFound()
            return web.Response(body=(STATIC / name).read_bytes(), content_type=STATIC_FILES[name], headers=_HEADERS)

        async def state(request):
            return web.json_response(self.state(), headers={"Cache-Control": "no-store"}, dumps=json_text)

        async def history(request):
            return web.json_response(self.session.history(), headers={"Cache-Control": "no-store"}, dumps=json_text)

        app = web.Application()
        app.router.add_get("/", index)
        app.router.add_get("/static/{name}", static)
        app.router.add_get("/api/state", state)
        app.router.add_get("/api/history", history)
        runner = web.AppRunner(app, access_log=None)
        await runner.setup()
        site = web.TCPSite(runner, self.http[0], self.http[1])
        try:
            await site.start()
        except OSError as exc:
            await runner.cleanup()
            raise ServoidError(f"--http {self.http[0]}:{self.http[1]}: cannot serve the dashboard there "
                               f"({exc.strerror or exc}); give a free port (another servoid live may hold this "
                               "one), port 0 for any free port, or an address of this machine") from None
        port = runner.addresses[0][1]
        self.say(f"dashboard at http://{self.http[0]}:{port}/")
        return runner

    # -- the run ------------------------------------------------------------------------------
    async def run(self) -> dict:
        """Receive until the end; write the checkpoint and ``result.json``; return the result."""
        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self._header_open = True
        self._columns = None                    # the CSV header's columns (None: the documented order)
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self._end, f"signal {signal.Signals(sig).name}")
            except (NotImplementedError, RuntimeError):  # pragma: no cover - not the main thread / platform
                pass
        transport = runner = None
        try:
            runner = await self._start_http() if self.http else None
            if self.udp:
                sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    try:  # beyond the system's limit when allowed to (root), else up to it
                        sock.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", socket.SO_RCVBUF),
                                        RECEIVE_BUFFER)
                    except OSError:
                        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
                    sock.bind(self.udp)
                except OSError as exc:
                    sock.close()
                    raise ServoidError(f"--listen {self.listen!r}: cannot bind ({exc.strerror or exc}); choose "
                                       "another port (port 0: any free port) or free this one, on an address of "
                                       "this machine") from None
                self._inode = os.fstat(sock.fileno()).st_ino
                self._read_drops()
                transport, _ = await loop.create_datagram_endpoint(lambda: _Receiver(self), sock=sock)
                self._where = f"udp://{self.udp[0]}:{sock.getsockname()[1]}"
                self.say(f"listening on {self._where}")
            else:
                self._where = "standard input"
                threading.Thread(target=self._read_stdin, args=(loop,), daemon=True).start()
                self.say("listening on standard input (CSV lines)")
            tick = asyncio.ensure_future(self._tick())
            await self._stop.wait()
            await tick
            if self.error is not None:
                raise self.error                # nothing written: the run must start again with other options
            # the signal handlers stay while the result is written: a signal now is one more end, not a traceback
            return self.finish()
        finally:
            if transport is not None:
                transport.close()
            if runner is not None:
                await runner.cleanup()
            for sig in (signal.SIGINT, signal.SIGTERM):
                try:
                    loop.remove_signal_handler(sig)
                except (NotImplementedError, RuntimeError):  # pragma: no cover
                    pass

    def finish(self) -> dict:
        """Drain the link, then write the checkpoint and ``result.json`` (atomically)."""
        s = self.session
        s.drain()
        self._read_drops()
        self.out.mkdir(parents=True, exist_ok=True)
        s.save(self.checkpoint_path)
        result = s.result()
        result.update(ended=self.reason, lag_max_ms=1e3 * self.lag_max)
        atomic_write_json(self.result_path, result)
        return result

    def _read_stdin(self, loop) -> None:
        stream = self.stdin if self.stdin is not None else sys.stdin
        batch = []
        last = time.monotonic()
        for line in stream:
            batch.append(line)
            now = time.monotonic()
            if len(batch) >= 512 or now - last >= 0.01:
                if not self._call(loop, self.on_lines, batch):
                    return                      # the run has ended: nothing more is read
                batch, last = [], now
        if batch:
            self._call(loop, self.on_lines, batch)
        self._call(loop, self._end, "end of standard input")

    @staticmethod
    def _call(loop, fn, *args) -> bool:
        """``fn(*args)`` on the loop; False once the loop has closed (the run ended before the input did)."""
        try:
            loop.call_soon_threadsafe(fn, *args)
        except RuntimeError:
            return False
        return True


#: Headers of the page and its assets: nothing may be loaded from anywhere but this server.
_HEADERS = {"Content-Security-Policy": "default-src 'self'; style-src 'self' 'unsafe-inline'",
            "Cache-Control": "no-cache"}
