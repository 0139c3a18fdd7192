"""A link that loses things: sequence numbers in, an unbroken sequence of samples out.

:class:`Link` puts samples back in the order of their sequence numbers:

* a **duplicate** (a sequence number already delivered or waiting) is discarded and counted;
* a sample that arrives after a later one, but while the gap it fills is still open, is put
  in its place (**reordered**, counted): a gap stays open until samples ``window`` past it
  have arrived;
* a gap that stays open longer is given up: each missing sample is delivered as a
  **dropout** (position NaN; time, reference and reference velocity interpolated linearly between
  its neighbours, the input held from the last sample, as a log's reader fills a missing row) and counted as ``dropped``.  The fault guard
  (:mod:`servoid.faults`) then bridges or skips it as it does a NaN in a log.  A sample that
  arrives after its gap was given up is discarded and counted as ``late`` (it is already
  among the dropped).

A gap is bounded: the link fills at most ``bridge`` missing samples (the fault handling's span,
``[faults] max_gap`` plus the differentiator's memory plus the window, chosen by
:class:`~servoid.live.session.LiveSession`).  A sample further from the stream than that (more
than ``bridge`` ahead, or more than ``4 window`` behind) is **far**: it is held aside, at most
``window`` of them, and

* if an in-stream sample is delivered before ``window`` far ones have arrived, the far ones
  were **strays** (a corrupted sequence number): discarded and counted;
* once ``window`` far samples that follow each other have arrived, or at once for a sample ahead
  whose time agrees with its sequence number (``t`` moved on by about ``h`` per sequence number
  since the last sample delivered, :func:`on_clock`: a corrupted sequence number keeps the time of
  its place in the stream), the stream has jumped and the link says so (:attr:`events`):

  - ahead, or behind with the time going on (the machine kept counting while nobody received,
    ``--resume`` after a pause; a 16- or 32-bit counter that wrapped): an **outage**: the
    identifier sees a bounded outage of at most ``bridge`` dropouts (the fault guard holds the
    position and skips the updates as for any long dropout), and the link continues from the
    new sequence numbers; the gap is counted in ``outage_samples`` (and in ``dropped``), never looped over;
    why nothing was received is said by :attr:`Link.cause` when it knows (the receiver fell
    behind), else as loss on the way or a machine that kept counting;
  - behind with the time gone back too (the machine rebooted): a **restart**; :attr:`restarted`
    says what happened and the link takes nothing more (the session ends the identification of
    the old stream; a new stream is never spliced into the old one).

Without loss a sample is delivered the moment it arrives (no added delay); a gap delays the
samples after it by at most ``window`` samples.

The samples delivered are ``(seq, t, position, input, reference, reference_velocity, made)``,
``made`` true for a dropout the link made (a gap), false for a sample received.

Every sequence number from the first delivered to the last is counted once: ``delivered`` (received) or
``dropped`` (a gap given up, or an outage's samples, of which ``outage_samples``), so that
``delivered + dropped = last - first + 1`` (across a wrapped counter, the gap sized by the time).
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["Link", "DEFAULT_WINDOW", "DEFAULT_BRIDGE", "MAX_WINDOW_SECONDS", "on_clock", "clock_text"]


def clock_text(t: float, h: float) -> str:
    """The machine time ``t`` in a message, with the digits that tell samples ``h`` apart (at least 6 significant):
    a machine on a Unix-epoch clock reads 1766636014.123 where ``%.6g`` gave 1.76664e+09 for every event of a run."""
    digits = 6
    if h > 0 and math.isfinite(t) and t != 0:
        digits = max(6, min(17, math.ceil(math.log10(abs(t) / h)) + 2))
    return f"{t:.{digits}g}"

#: Samples past a gap after which the gap is given up as loss.
DEFAULT_WINDOW = 64
#: The longest the window may hold the samples after a gap, in seconds of the stream (``servoid live --window``):
#: while a gap is open nothing after it is identified, and the samples wait in memory.
MAX_WINDOW_SECONDS = 10.0
#: The longest gap filled with dropouts when no bridge is given (the session derives its own).
DEFAULT_BRIDGE = 1000
#: At most this many of the link's events (outages, strays, restarts) are kept for the warnings.
EVENTS_KEPT = 10
#: The relative difference of the clock's pace from ``h`` that a sample far ahead may show and still be on the
#: stream's clock (:func:`on_clock`), beyond the jump tolerance of ``max(0.1 s, 100 h)``.
CLOCK_TOLERANCE = 0.02


def on_clock(seq: int, t: float, last_seq: int, last_t: float, h: float) -> bool:
    """Whether a sample ``seq`` at ``t`` is where the stream's clock puts it, ``seq - last_seq`` samples of ``h``
    after ``(last_seq, last_t)``: within ``max(0.1 s, 100 h)`` plus :data:`CLOCK_TOLERANCE` of the span.

    A sample far ahead on the clock is the stream going on after a loss (the receiver fell behind, a link down,
    a pause); a corrupted sequence number is not (its ``t`` is that of its place in the stream).
    """
    if not h > 0:
        return False
    span = (seq - last_seq) * h
    return abs((t - last_t) - span) <= max(0.1, 100.0 * h) + CLOCK_TOLERANCE * abs(span)


class Link:
    """Reorder, de-duplicate and gap-fill a stream of ``(seq, t, position, input, reference, reference_velocity)``.

    Parameters
    ----------
    window : int
        Samples past a gap before the gap counts as loss (``>= 1``); also the number of far samples
        that make a jump of the stream.
    next_seq : int
        The sequence number expected first; ``-1``: the first sample received.
    bridge : int
        The longest gap filled with dropouts (``>= 1``); a longer one is an outage (see the module).
    sample_time : float
        The machine's sample time, to tell a wrapped counter (time goes on) from a reboot (time
        restarts), to size a wrap's gap and to take a sample far ahead on the clock as a jump at once;
        0: unknown (a jump behind is then a restart).

    Attributes
    ----------
    cause : callable or None
        Called without arguments when an outage ahead is found; returns why nothing was received
        (e.g. "the receiver fell behind: ...") or "" when it does not know.  The server sets it.
    """

    def __init__(self, window: int = DEFAULT_WINDOW, next_seq: int = -1, *, bridge: int = DEFAULT_BRIDGE,
                 sample_time: float = 0.0):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window = {window!r}: give a whole number of samples >= 1")
        if isinstance(bridge, bool) or not isinstance(bridge, int) or bridge < 1:
            raise ValueError(f"bridge = {bridge!r}: give a whole number of samples >= 1")
        self.window = window
        self.bridge = bridge
        self.h = float(sample_time)
        self.next = int(next_seq)
        self.top = self.next - 1
        self.pending = {}
        self.last = None
        self._given_up = deque(maxlen=4 * window)
        self._far = {}
        self.received = 0
        self.delivered = 0
        self.duplicates = 0
        self.reordered = 0
        self.dropped = 0
        self.late = 0
        self.strays = 0
        self.outages = 0
        self.outage_samples = 0
        self.restarted = ""
        self.events = []
        self.cause = None

    def counts(self) -> dict:
        """The link's counters."""
        return {"received": self.received, "delivered": self.delivered, "dropped": self.dropped,
                "duplicates": self.duplicates, "reordered": self.reordered, "late": self.late,
                "strays": self.strays, "outages": self.outages, "outage_samples": self.outage_samples}

    def push(self, seq: int, sample: tuple, out: list) -> None:
        """Take one sample (``sample = (t, position, input, reference, reference_velocity)``); append what is ready to ``out``.

        ``out`` receives ``(seq, t, position, input, reference, reference_velocity, made)`` tuples in
        sequence order, dropouts (position NaN) included.
        """
        self.received += 1
        if self.restarted:
            return
        if self.next < 0:
            self.next = seq
            self.top = seq - 1
        if seq == self.next and not self.pending:
            # the common case: in order, nothing waiting
            if self._far:
                self._strays()
            self.next = seq + 1
            if seq > self.top:
                self.top = seq
            self.last = (seq,) + sample
            self.delivered += 1
            out.append(self.last + (False,))
            return
        if seq < self.next:
            if seq >= self.next - 4 * self.window:
                if seq in self._given_up:
                    self.late += 1
                else:
                    self.duplicates += 1
                return
            self._hold_far(seq, sample, out)
            return
        if seq - self.next > self.bridge:
            self._hold_far(seq, sample, out)
            return
        if seq in self.pending:
            self.duplicates += 1
            return
        if seq < self.top:
            self.reordered += 1
        else:
            self.top = seq
        self.pending[seq] = sample
        if self._far:
            self._strays()
        self._release(out)

    # -- far samples: strays or a jump of the stream ----------------------------------------------------------
    def _event(self, text: str) -> None:
        self.events.append(text)
        del self.events[:-EVENTS_KEPT]

    def _strays(self) -> None:
        n = len(self._far)
        self.strays += n
        seqs = sorted(self._far)
        self._event(f"link: {n} stray sample(s) discarded (seq {seqs[0]}{'...' if n > 1 else ''}, far from the "
                    f"stream at seq {self.next}, not followed by {self.window} more): corrupted sequence numbers?")
        self._far.clear()

    def _hold_far(self, seq: int, sample: tuple, out: list) -> None:
        far = self._far
        if far and (abs(seq - max(far)) > self.window or seq in far):
            if seq in far:
                self.duplicates += 1
                return
            self._strays()          # not one stream with the ones held: they were strays
        far[seq] = sample
        last = self.last
        if len(far) >= self.window or (seq > self.next and last is not None
                                       and on_clock(seq, sample[0], last[0], last[1], self.h)):
            self._jump(out)

    def _jump(self, out: list) -> None:
        """``window`` far samples that follow each other: the stream went on elsewhere."""
        far, self._far = self._far, {}
        first = min(far)
        t_new = far[first][0]
        # what the old stream still holds, its gaps as dropouts (bounded: pending lies within the bridge)
        self._release(out, drain=True)
        last = self.last
        t_old = last[1] if last is not None else math.nan
        if first > self.next:
            missing = first - self.next
            why = self.cause() if self.cause is not None else ""
            kind = why or ("nothing was received for it: lost on the way (a link down), or the machine kept "
                           "counting while it sent nothing (a pause, --resume)")
        elif t_new >= t_old:
            missing = max(int(round((t_new - t_old) / self.h)) - 1, 0) if self.h > 0 else 0
            kind = "the sequence numbers went back while the time went on (a wrapped counter?)"
        else:
            self.restarted = (f"the stream restarted: seq {self.next - 1} -> {first} and t {clock_text(t_old, self.h)} "
                              f"-> {clock_text(t_new, self.h)} s (a reboot of the machine?); the identification of "
                              "the stream before it ends here (a new stream is not spliced into it): start a new run "
                              "for the new one")
            self._event("link: " + self.restarted)
            self.pending.clear()
            return
        made = min(missing, self.bridge)
        when = f"seq {self.next} -> {first}, t {clock_text(t_old, self.h)} -> {clock_text(t_new, self.h)} s" \
            if last is not None else f"seq {self.next} expected, {first} received, t {clock_text(t_new, self.h)} s"
        if missing:
            self.outages += 1
            self.outage_samples += missing
            self.dropped += missing
            self._event(f"link: outage of {missing} samples ({when}): {kind}; "
                        + (f"longer than the {self.bridge} the fault handling bridges, so the identifier saw {made} "
                           "dropouts" if made < missing else f"the identifier saw {made} dropouts")
                        + f" and goes on from seq {first}")
        else:
            self._event(f"link: {kind} ({when}, no sample missing): the identification goes on from seq {first}")
        if made:
            after = (self.next + made,) + far[first]
            self._dropouts(out, last if last is not None else (self.next - 1,) + far[first], after, self.next,
                           self.next + made, count=False)
        self.next = first
        self.top = first - 1
        for seq in sorted(far):
            self.push_back(seq, far[seq], out)

    def push_back(self, seq: int, sample: tuple, out: list) -> None:
        """A held sample re-entering the stream (not counted as received again)."""
        self.received -= 1
        self.push(seq, sample, out)

    # -- gaps ----------------------------------------------------------------------------------------------------
    def _release(self, out: list, *, drain: bool = False) -> None:
        while True:
            sample = self.pending.pop(self.next, None)
            if sample is not None:
                self.last = (self.next,) + sample
                self.delivered += 1
                out.append(self.last + (False,))
                self.next += 1
                continue
            if self.pending and (drain or self.top - self.next >= self.window):
                self._fill_gap(out)
                continue
            return

    def _fill_gap(self, out: list) -> None:
        """Deliver every missing sample up to the next one waiting as a dropout (at most ``bridge`` of them)."""
        nxt = min(self.pending)
        after = (nxt,) + self.pending[nxt]
        before = self.last if self.last is not None else after
        self._dropouts(out, before, after, self.next, nxt)
        self.next = nxt

    def _dropouts(self, out: list, before: tuple, after: tuple, lo: int, hi: int, *, count: bool = True) -> None:
        """Dropouts ``lo .. hi - 1``, filled between ``before`` and ``after`` as a log's reader fills a missing row
        (counted as ``dropped`` unless ``count`` is false: an outage counts its samples itself)."""
        span = after[0] - before[0]
        step = (after[1] - before[1]) / span if span else 0.0
        dt = after[1] - before[1]
        for seq in range(lo, hi):
            # as a log's reader fills a row missing from its time column (servoid.record.Log._fill_dropouts): the
            # times evenly spread, the reference and its velocity interpolated at them (np.interp's arithmetic), the
            # command held from the last sample; the position is unknown
            t = before[1] + step * (seq - before[0])
            r, rv = ((b + (a - b) / dt * (t - before[1])) if dt else b
                     for b, a in ((before[4], after[4]), (before[5], after[5])))
            u = before[3]
            self._given_up.append(seq)
            self.dropped += count
            out.append((seq, t, math.nan, u, r, rv, True))

    def drain(self, out: list) -> None:
        """At the end of the stream: deliver everything waiting, its gaps as dropouts; far samples are strays."""
        if self._far:
            self._strays()
        if not self.restarted:
            self._release(out, drain=True)
