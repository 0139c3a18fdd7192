"""Replaying the samples since a change with the re-seeded estimates (the estimation-model methods).

A re-seed (:mod:`servoid.estimators.rescale`) knows the new estimates about a second after the change.
By then the estimation system has run that second with the old estimates against the changed plant,
and restarting it at the measured state brings the derivative source's errors in.  Both move the
estimates after the release: on ``unbalanced-joint-004`` (zoo seed 5, ``proposed-corrected``) the
true values set 1.4 s late drifted to 5.5 % where set at the change they stayed within 1.7 %.

So the estimator's whole state (estimation system, shadow, delay lines, differentiator buffers) is
kept at each of the change detector's two snapshots, beside the raw samples of the last
``length`` calls.  On a re-seed the state of the snapshot the detector rolled back to is restored,
the estimates are set to the re-seeded values, and the samples since that snapshot are run again
with the estimates held: the estimation system then follows the changed plant under the new
estimates from before the change on, as it would have had they been known.

The replay runs the estimator's own update only: what a fault guard (:mod:`servoid.faults`) wrote into
the estimates after an update between the snapshot and the change's onset (a projection into bounds, a
covariance reset) is not repeated.  Those writes concern faults of the sensor, rare in that second.

Everything is arrays of fixed size (the state as one flat vector per snapshot, with the layout of
the first capture), so a checkpoint restores it like any other state.
"""

from __future__ import annotations

import numpy as np

from ..state import capture_state, restore_state

__all__ = ["ReplayBuffer"]

#: Attributes of the estimator that are not part of the state to replay from.
SKIP = ("change", "replay")


class ReplayBuffer:
    """The raw samples of the last ``length`` calls and the estimator's state at two snapshots.

    A row is ``(position, velocity, acceleration, input, reference, reference_velocity, skip)``,
    ``skip`` the fault guard's "do not update on this sample" flag of methods that have one.
    """

    COLUMNS = 7

    def __init__(self, est, length: int):
        self.length = int(length)
        self.samples = np.full((self.length, self.COLUMNS), np.nan)
        self.count = 0                                   # samples recorded since the reset
        self.snap_at = np.full(2, -1, dtype=np.int64)    # index of the last sample inside each snapshot
        # the layout of the state, fixed by the estimator's structure: [(key, shape, dtype)]
        self._layout = self._layout_of(self._capture(est))
        self.vectors = np.zeros((2, sum(int(np.prod(s)) for _, s, _ in self._layout)))

    @staticmethod
    def _capture(est) -> dict:
        return {k: v for k, v in capture_state(est, skip=SKIP).items() if v.dtype.kind in "fiub"}

    @staticmethod
    def _layout_of(state: dict) -> list:
        return [(k, v.shape, v.dtype) for k, v in state.items()]

    def reset(self) -> None:
        self.samples[:] = np.nan
        self.count = 0
        self.snap_at[:] = -1

    def record(self, row) -> None:
        self.samples[self.count % self.length] = row
        self.count += 1

    def snapshot(self, est, slot: int) -> None:
        """Keep ``est``'s state (after the sample just recorded) in ``slot``."""
        state = self._capture(est)
        if self._layout_of(state) != self._layout:
            # the state's structure changed (it does not for the estimators here): no replay from this slot
            self.snap_at[slot] = -1
            return
        self.vectors[slot] = np.concatenate([np.ravel(v).astype(float) for v in state.values()])
        self.snap_at[slot] = self.count - 1

    def available(self, slot: int) -> bool:
        """Whether ``slot`` holds a state whose later samples are all still in the buffer."""
        at = int(self.snap_at[slot])
        return at >= 0 and self.count - 1 - at <= self.length

    def restore(self, est, slot: int) -> range:
        """Put ``slot``'s state back into ``est``; returns the indices of the samples to run again."""
        state, o = {}, 0
        for key, shape, dtype in self._layout:
            n = int(np.prod(shape))
            state[key] = self.vectors[slot, o:o + n].reshape(shape).astype(dtype)
            o += n
        restore_state(est, state, skip=SKIP)
        return range(int(self.snap_at[slot]) + 1, self.count)

    def row(self, index: int) -> np.ndarray:
        return self.samples[index % self.length]
