"""A link that loses things: sequence numbers in, an unbroken sequence of samples out.

:class:`Link` puts samples back in the order of their sequence numbers:

* a **duplicate** (a sequence number already delivered or waiting) is discarded and counted;
* a sample that arrives after a later one, but while the gap it fills is still open, is put
  in its place (**reordered**, counted): a gap stays open until samples ``window`` past it
  have arrived;
* a gap that stays open longer is given up: each missing sample is delivered as a
  **dropout** (position NaN; time, input, reference and reference velocity interpolated
  linearly between its neighbours) and counted as ``dropped``.  The fault guard
  (:mod:`servoid.faults`) then bridges or skips it as it does a NaN in a log.  A sample that
  arrives after its gap was given up is discarded and counted as ``late`` (it is already
  among the dropped).

Without loss a sample is delivered the moment it arrives (no added delay); a gap delays the
samples after it by at most ``window`` samples.
"""

from __future__ import annotations

import math
from collections import deque

__all__ = ["Link", "DEFAULT_WINDOW"]

#: Samples past a gap after which the gap is given up as loss.
DEFAULT_WINDOW = 64


class Link:
    """Reorder, de-duplicate and gap-fill a stream of ``(seq, t, position, input, reference, reference_velocity)``.

    Parameters
    ----------
    window : int
        Samples past a gap before the gap counts as loss (``>= 1``).
    next_seq : int
        The sequence number expected first; ``-1``: the first sample received.
    """

    def __init__(self, window: int = DEFAULT_WINDOW, next_seq: int = -1):
        if isinstance(window, bool) or not isinstance(window, int) or window < 1:
            raise ValueError(f"window = {window!r}: give a whole number of samples >= 1")
        self.window = window
        self.next = int(next_seq)
        self.top = self.next - 1
        self.pending = {}
        self.last = None
        self._given_up = deque(maxlen=4 * window)
        self.received = 0
        self.delivered = 0
        self.duplicates = 0
        self.reordered = 0
        self.dropped = 0
        self.late = 0

    def counts(self) -> dict:
        """The link's counters."""
        return {"received": self.received, "delivered": self.delivered, "dropped": self.dropped,
                "duplicates": self.duplicates, "reordered": self.reordered, "late": self.late}

    def push(self, seq: int, sample: tuple, out: list) -> None:
        """Take one sample (``sample = (t, position, input, reference, reference_velocity)``); append what is ready to ``out``.

        ``out`` receives ``(seq, t, position, input, reference, reference_velocity)`` tuples in
        sequence order, dropouts (position NaN) included.
        """
        self.received += 1
        if self.next < 0:
            self.next = seq
            self.top = seq - 1
        if seq == self.next and not self.pending:
            # the common case: in order, nothing waiting
            self.next = seq + 1
            if seq > self.top:
                self.top = seq
            self.last = (seq,) + sample
            self.delivered += 1
            out.append(self.last)
            return
        if seq < self.next:
            if seq in self._given_up:
                self.late += 1
            else:
                self.duplicates += 1
            return
        if seq in self.pending:
            self.duplicates += 1
            return
        if seq < self.top:
            self.reordered += 1
        else:
            self.top = seq
        self.pending[seq] = sample
        self._release(out)

    def _release(self, out: list, *, drain: bool = False) -> None:
        while True:
            sample = self.pending.pop(self.next, None)
            if sample is not None:
                self.last = (self.next,) + sample
                self.delivered += 1
                out.append(self.last)
                self.next += 1
                continue
            if self.pending and (drain or self.top - self.next >= self.window):
                self._fill_gap(out)
                continue
            return

    def _fill_gap(self, out: list) -> None:
        """Deliver every missing sample up to the next one waiting as a dropout."""
        nxt = min(self.pending)
        after = self.pending[nxt]
        before = self.last if self.last is not None else (nxt,) + after
        span = nxt - before[0]
        for seq in range(self.next, nxt):
            f = (seq - before[0]) / span if span else 0.0
            # linear interpolation of every field between the neighbours; the position is unknown
            t, u, r, rv = (b + f * (a - b) for b, a in zip((before[1], before[3], before[4], before[5]),
                                                              (after[0], after[2], after[3], after[4])))
            self._given_up.append(seq)
            self.dropped += 1
            out.append((seq, t, math.nan, u, r, rv))
        self.next = nxt

    def drain(self, out: list) -> None:
        """At the end of the stream: deliver everything waiting, its gaps as dropouts."""
        self._release(out, drain=True)
