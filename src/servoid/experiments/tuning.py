"""``servoid tune``: choose the differentiator window and the identifier's gains on twins.

1. A first estimate from the log: the off-line batch LS (``[identifier.batch-ls]``); a record on which it has not
   settled (its last step beyond :data:`UNSETTLED_PERCENT`) is refused: its twins would not be the machine.
2. Twins: the first estimate simulated in the configured loop (controller, saturation,
   velocity source, sensor resolution and noise), driven by the log's own reference (and
   its additive command), from the log's first position.  Their truth is known.
3. Candidates (``budget`` of them, a deterministic grid): differentiator window and output-error
   weights ``mu1/mu3 = m1 b0 kp``, ``mu2/mu3 = m2 (a0 + b0 kd)`` from ``theta0`` (the rule of
   ``docs/tuning.md``), ``P0`` the method's default (``1e4 diag(theta0^2)``); each identifies every
   twin from ``theta0``, in parallel on all cores.  The configuration as given is scored beside them.
4. The score of a candidate: the largest final error (%) over parameters and twins (twins
   differ in the sensor noise and their start within a quantum); the best is written as a config.
   When no candidate beats the configuration as given, that is the best, and the written
   config is the given one unchanged (the method set): tuning never hands back a configuration
   that did worse on the twins than the one it started from.

The candidates run the paper's algebraic source (``kind = "algebraic"`` with the candidate window): the
default ``kind = "auto"`` source of ``proposed`` (centred, shadow-corrected: ``proposed-corrected``) has
derived settings and is not tuned here, but it is what the configuration as given runs when it names no
source, so it competes with the candidates.

What the twins cannot know is the real plant's deviation from the model (on EMPS the
friction is asymmetric): a candidate that is best on twins is a well-founded start, not a
guarantee, and the report says so.
"""

from __future__ import annotations

import copy
import itertools
import math
from contextlib import closing
from dataclasses import dataclass

import numpy as np

from ..api import identify
from ..derivatives.config import nearest_window
from ..errors import ServoidError
from ..identification import loop_scales
from ..io.config import Config, parse_config
from ..parallel import parallel_map
from ..progress import Progress
from ..record import Log
from ..simulation.twins import simulate_twins
from ..tables import Table

__all__ = ["TuneResult", "tune", "candidate_grid"]


@dataclass
class TuneResult:
    first: np.ndarray
    best: dict
    table: Table
    raw: dict
    #: the first estimate's (the batch LS's) warnings: the twins are built from it, so what it says of the record (a
    #: residual far above its twins', a missing term, a load that changed mid-record) holds for the choice too
    first_warnings: tuple = ()

    def __repr__(self) -> str:
        # a notebook's echo (tune(...)): the choice and its score, not the written configuration and the table's rows
        b, n = self.best, len(self.first_warnings)
        choice = ("the configuration as given" if b.get("configured") else
                  f"window {b.get('window'):g} s, m1 {b.get('m1'):g}, m2 {b.get('m2'):g}")
        return (f"<TuneResult: best {choice} (worst error on twins {b.get('score', float('nan')):.3g} %) of "
                f"{len(self.table.rows)} scored; {n} warning{'' if n == 1 else 's'} of the first estimate; "
                ".table.to_text() shows it>")


def candidate_grid(budget: int, sample_time: float, method: str = "proposed"):
    """A deterministic grid of ``(window, (m1, m2))``, trimmed to ``budget`` spread-out entries.

    For ``matched`` the multipliers are the variant's ``kappa1, kappa2``.
    """
    windows = [w for w in (0.02, 0.03, 0.05, 0.1, 0.2, 0.4, 0.7) if round(w / (2 * sample_time)) >= 6]
    mults = ([(1.0, 1.0), (2.0, 2.0), (3.0, 3.0), (9.0, 5.0)] if method == "proposed"
             else [(1.0, 1.0), (1.25, 1.25), (1.5, 1.5), (2.0, 2.0)])
    grid = list(itertools.product(windows, mults))
    if budget >= len(grid):
        return grid
    idx = np.unique(np.linspace(0, len(grid) - 1, budget).round().astype(int))
    return [grid[i] for i in idx]


def _snap(window: float, h: float) -> float:
    """:func:`nearest_window` to 12 significant digits: the tuned file reads ``window = 0.696``, not
    ``0.6960000000000001`` (``2 * 0.004 * 87``); the identifier accepts either."""
    return float(f"{nearest_window(window, h):.12g}")


def _twins(log: Log, config: Config, theta: np.ndarray, n: int) -> list[Log]:
    return simulate_twins(log, config, theta, n, infer_sensor=False)


def _score(args):
    raw, twins, truth, method = args
    raw = copy.deepcopy(raw)
    # a candidate is scored by its estimates alone: no twins of the twins, no comparison batch LS
    raw.setdefault("identifier", {})["uncertainty"] = "none"
    cfg = parse_config(raw)
    worst = 0.0
    for tw in twins:
        try:
            res = identify(tw, cfg, method)
        except ServoidError:
            return math.inf
        err = np.max(np.abs(100.0 * (res.theta - truth) / truth))
        if res.warnings and any("diverged" in w for w in res.warnings) or not np.isfinite(err):
            return math.inf
        worst = max(worst, float(err))
    return worst


def tune(log: Log, config: Config, *, budget: int = 24, twins: int = 2, method: str = "proposed",
         cores: int | None = None, progress=None) -> TuneResult:
    """Score ``budget`` candidates on ``twins`` simulated twins of ``log``; ``progress`` is a stream
    (e.g. ``sys.stderr``) for progress lines, or None."""
    if method not in ("proposed", "matched"):
        raise ServoidError(f"--method {method!r}: tune chooses the gains of 'proposed' or 'matched'")
    for name, v in (("budget", budget), ("twins", twins)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ServoidError(f"--{name} {v!r}: give a whole number >= 1")
    h = log.sample_time
    if log.dropouts:
        # named here: the batch LS's own message offers "an on-line method", which tune cannot take
        raise ServoidError(f"tune: the log has {log.dropouts} dropped position samples, {log.dropout_times()}; tune "
                           "fits the batch LS on the whole record to build its twins and needs a complete record: "
                           "repair them, or tune on a complete stretch of the record")
    first_res = identify(log, config, "batch-ls")
    first = first_res.theta
    if not np.all(np.isfinite(first)):
        raise ServoidError("tune: the first estimate (batch LS) is not finite; check the log and the model")
    unsettled = _unsettled(first_res)
    if unsettled:
        # a step response, a 1 s record: the twins were a plant of the batch LS's unsettled estimate (mgl = -4188 for
        # a true 9), and the "best" candidate chosen on them replaced the user's configuration
        raise ServoidError(f"tune: the log cannot support tuning: the first estimate (the batch LS the twins are built "
                           f"from) {unsettled}: its estimates are uncertain by more than {UNSETTLED_PERCENT:g} %, so "
                           "twins built from it are not the machine and a choice made on "
                           "them cannot be trusted; use a longer or richer record (a reference with more amplitudes "
                           "and frequencies), and check the model's terms and the [controller] against the log "
                           "(servoid identify LOG -c CONFIG --method batch-ls shows what the batch LS says of it)")
    scales = loop_scales(config)
    if scales is None:
        raise ServoidError("tune: the regressor needs a term linear in 'input' for the weight rule")
    b0, a0 = scales
    kp, kd = config.controller.kp, config.controller.kd
    tw = _twins(log, config, first, twins)
    given = copy.deepcopy(config.raw)
    given.setdefault("identifier", {})["method"] = method
    cands = [{"window": None, "m1": None, "m2": None, "configured": True, "raw": given}]
    for window, (m1, m2) in candidate_grid(budget, h, method):
        raw = copy.deepcopy(config.raw)
        raw.setdefault("identifier", {})["method"] = method
        raw["identifier"].setdefault("differentiator", {}).update(kind="algebraic", window=_snap(window, h))
        if method == "proposed":
            raw["identifier"]["proposed"] = {"mu1": m1 * b0 * kp, "mu2": m2 * (a0 + b0 * kd), "mu3": 1.0,
                                             "lam": 0.9999, "T": 0.1}
        else:
            raw["identifier"]["matched"] = {"kappa1": m1, "kappa2": m2, "lam": 0.9999, "T": 0.1}
        cands.append({"window": _snap(window, h), "m1": m1, "m2": m2, "configured": False, "raw": raw})
    if len(cands) == 1:
        raise ServoidError(f"tune: no candidate window fits the sample time {h:g} s (half a window must span 6 "
                           f"samples: windows from {12 * h:g} s)")
    # scored without the [faults] guards (a twin has no faults); the written config keeps them
    jobs = [(_without_faults(c["raw"]), tw, first, method) for c in cands]
    scores = []
    with closing(parallel_map(_score, jobs, cores=cores)) as results, \
            Progress(len(jobs), "tune", unit="candidates", stream=progress) as bar:
        for s in results:
            scores.append(s)
            bar.advance()
    if not np.isfinite(min(scores)):
        raise ServoidError("tune: every candidate diverged or failed on the twins; check the first estimate "
                           f"{first} and the controller, or give theta0 closer to it")
    # a stable sort, the configuration as given first: a tie keeps what the user has
    order = np.argsort(scores, kind="stable")
    rows = [(["as configured", "-", "-"] if c["configured"] else [c["window"], c["m1"], c["m2"]]) + [scores[i]]
            for i, c in ((i, cands[i]) for i in order)]
    best = dict(cands[int(order[0])], score=scores[int(order[0])], given=scores[0])
    table = Table("tune", f"servoid tune: {len(cands) - 1} candidates and the configuration as given on {twins} "
                  f"twin(s), method {method}",
                  ["window (s)", "m1", "m2", "worst final error on twins (%)"], rows,
                  note=("mu1/mu3 = m1 b0 kp, mu2/mu3 = m2 (a0 + b0 kd) from theta0" if method == "proposed" else
                        # the matched variant's multipliers are its kappa1, kappa2: the proposed method's formula
                        # was printed for them too
                        "m1, m2 = [identifier.matched] kappa1, kappa2")
                       + ", P0 the method's default; twins: "
                       "the batch-LS estimate "
                       f"{ {k: round(float(v), 6) for k, v in zip(config.plant.parameters, first)} } in the configured "
                       "loop driven by "
                       "the log's reference. Twins do not contain the real plant's model error. The candidates run "
                       "the paper's algebraic source (kind = 'algebraic'); 'as configured' is the configuration as "
                       "given, on its own derivative source (the default one where it names none), written back "
                       "unchanged when no candidate beats it.")
    return TuneResult(first, best, table, best["raw"], tuple(first_res.warnings))


#: ``tune`` refuses a record whose first estimate's last step (by which the model-corrected batch LS's estimates are
#: uncertain) exceeds this many percent, or is not finite: twins of it are not the machine.  On 24 zoo plants (seed 2)
#: the largest was 0.54 %; a 1 s record of the servo benchmark 4.8 %, a joint held at a set point not finite.
UNSETTLED_PERCENT = 1.0


def _unsettled(first_res) -> str | None:
    """Why the model-corrected batch LS's estimate cannot build twins of the machine, or None: its iteration's last
    step (:func:`servoid.identification._batch_corrected`) beyond :data:`UNSETTLED_PERCENT`, or not finite.  None
    where the plain batch LS stands in (no iteration ran)."""
    note = first_res.settings.get("corrected") or {}
    if note.get("start") is None or "last_step_percent" not in note:
        return None
    step = note["last_step_percent"]            # None: not finite
    if step is not None and step <= UNSETTLED_PERCENT:
        return None
    return (f"had not settled after {note.get('iterations')} iterations (last step "
            f"{'not finite' if step is None else f'{step:.3g} %'})")


def _without_faults(raw: dict) -> dict:
    out = copy.deepcopy(raw)
    out.pop("faults", None)
    return out
