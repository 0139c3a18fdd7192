"""Resumable state: an on-line identifier's full state to a file and back.

:func:`capture_state` walks an object (an estimator, a differentiator, an
:class:`~servoid.identification.OnlineIdentifier`) and its servoid sub-objects and
collects every array and scalar attribute under a dotted name; :func:`restore_state`
writes them back in place.  Configuration objects are not state: they are rebuilt from the
configuration, and a checkpoint records a fingerprint of it so that resuming with another
configuration is refused.  Files are ``.npz``, written atomically.  Resuming a record from a
checkpoint gives results bit-identical to the uninterrupted run (``tests/test_checkpoint.py``).
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import numpy as np

from ._version import __version__
from .atomic import json_text
from .errors import ServoidError
from .estimators.corrected_kernels import CC_HAS_INITIAL, CC_SIZE, CS_SIZE, CS_STARTED
from .io.atomic import atomic_write_bytes
from .state import capture_state, restore_state

__all__ = ["capture_state", "restore_state", "save_checkpoint", "load_checkpoint", "checkpoint_weights",
           "checkpoint_weights_samples", "checkpoint_sample_time", "config_fingerprint", "migrate_state", "RENAMED_ATTRIBUTES",
           "RecordDigest"]

#: Attributes renamed since checkpoints were first written: old name -> new name.  A checkpoint of an
#: older servoid stores ``estimator.ws`` where the estimator now has ``estimator.state``; it still loads.
RENAMED_ATTRIBUTES = {"ws": "state", "cmem": "controller_memory", "dbuf": "delay_line", "_pcfg": "_settings",
                      "_h": "_half"}


def migrate_state(state: dict) -> dict:
    """``state`` with the keys of :data:`RENAMED_ATTRIBUTES` under their current names, and older forms of
    a state brought to the current one (the change detector's pending roll-back, below)."""
    out = {}
    for key, value in state.items():
        head, _, last = key.rpartition(".")
        if last in RENAMED_ATTRIBUTES:
            new = (head + "." if head else "") + RENAMED_ATTRIBUTES[last]
            if new not in state:
                key = new
        out[key] = value
    for key in [k for k in out if k.rpartition(".")[2] in ("cstate", "_csettings")]:
        # proposed-corrected before the shadow was measured like the plant (commit d43ceda and earlier): a
        # 4-entry cstate and a 7-entry csettings; padded with zeros (no grid offset, no rounding, quantum = 0)
        # the run resumes exactly as it was written
        value = np.asarray(out[key])
        size, old = (CS_SIZE, 4) if key.endswith("cstate") else (CC_SIZE, 7)
        if value.ndim != 1 or value.size == size:
            continue
        if value.size != old:
            raise ServoidError(f"checkpoint: {key} has {value.size} entries, written by a development version of "
                               f"proposed-corrected between releases (expected {old} or {size}); start afresh "
                               "without --resume")
        if any(k.endswith("replay.vectors") for k in out):
            raise ServoidError(f"checkpoint: {key} is proposed-corrected's layout before the shadow was measured "
                               "like the plant, and the change detector's replay buffer holds it flattened (it "
                               "cannot be migrated); start afresh without --resume")
        out[key] = np.concatenate([value, np.zeros(size - value.size, dtype=value.dtype)])
    for key in [k for k in out if k.rpartition(".")[2] == "plant_fir"]:
        # proposed-corrected before one differentiator read the plant-shadow difference (commit 7784c03 and
        # earlier): two rings, the plant's positions and the shadow's measured ones, written in step (one slot
        # pointer); the differentiator is linear, so the new ring is their difference, as it would have been written
        head = key[: -len("plant_fir")]
        if head + "diff_fir" in out:
            continue
        missing = [head + k for k in ("shadow_fir", "plant_count") if head + k not in out]
        if missing:
            raise ServoidError(f"checkpoint: {key} is proposed-corrected's two-ring layout, but {missing[0]} is "
                               "missing (the file is incomplete); start afresh without --resume")
        if any(k.endswith("replay.vectors") for k in out):
            raise ServoidError(f"checkpoint: {head}plant_fir and {head}shadow_fir are proposed-corrected's layout "
                               "before one differentiator read the plant-shadow difference, and the change "
                               "detector's replay buffer holds it flattened (it cannot be migrated); start afresh "
                               "without --resume")
        out[head + "diff_fir"] = np.asarray(out.pop(key)) - np.asarray(out.pop(head + "shadow_fir"))
        out[head + "diff_count"] = out.pop(head + "plant_count")
        out.pop(head + "shadow_count", None)
    for key in [k for k in out if k.rpartition(".")[2] == "diff_fir"]:
        # the ring of y - q_s before it was doubled (commit 799594b and earlier, and the two rings above): each slot
        # written once, 2 D + 1 of them (odd); the doubled ring (even) holds every sample at slot and slot + L, so
        # it is the old ring twice
        ring = np.asarray(out[key])
        if ring.ndim != 1 or ring.size % 2 == 0:
            continue
        if any(k.endswith("replay.vectors") for k in out):
            raise ServoidError(f"checkpoint: {key} is proposed-corrected's single ring, before it was doubled, and "
                               "the change detector's replay buffer holds it flattened (it cannot be migrated); "
                               "start afresh without --resume")
        out[key] = np.concatenate([ring, ring])
    for key in [k for k in out if k.rpartition(".")[2] == "sbuf"]:
        # the shadow's buffer before it kept w1 (commit 96c7b75 and earlier): (w2, w2') per slot.  w1 is read only
        # once, when the estimation system starts from a user's initial state; a checkpoint after the start, or of
        # a run without one, resumes exactly with the column unknown (NaN); one before such a start cannot
        buf = np.asarray(out[key])
        if buf.ndim != 2 or buf.shape[1] != 2:
            continue
        head = key[: -len("sbuf")]
        cstate = np.asarray(out.get(head + "cstate", ()))
        settings = np.asarray(out.get(head + "_csettings", ()))
        waiting = cstate.size <= CS_STARTED or cstate[CS_STARTED] == 0.0
        given = settings.size <= CC_HAS_INITIAL or settings[CC_HAS_INITIAL] != 0.0
        if (waiting and given) or any(k.endswith("replay.vectors") for k in out):
            raise ServoidError(f"checkpoint: {key} is proposed-corrected's shadow buffer before it kept the shadow's "
                               "position, written before the estimation system started from a user's initial "
                               "state or with the change "
                               "detector's replay buffer (which holds it flattened); it cannot be completed; start "
                               "afresh without --resume")
        out[key] = np.concatenate([buf, np.full((buf.shape[0], 1), np.nan)], axis=1)
    for key in [k for k in out if k.endswith("change.pending")]:
        # checkpoints written before the re-seed (servoid 0.1.0 to commit a87f377) kept "a roll-back is waiting"
        # as pending >= 0 (idle: -1); the detector now has a phase
        phase = key[: -len("pending")] + "phase"
        if phase not in out:
            pending = int(out[key])
            out[phase] = np.asarray(1 if pending >= 0 else 0)       # WAIT or IDLE
            out[key] = np.asarray(max(pending, 0))
    return out


class RecordDigest:
    """Running SHA-256 digests of a record's columns over its first samples: a checkpoint of a record keeps the
    digests of the samples it has seen, so that it resumes only on the same record (or that record with samples
    appended), not on another log of the same configuration, which it continued without a word (a review,
    2026-12-24: 32 % off).  ``columns`` maps a name to its array; NaN is hashed as one NaN whatever its bits."""

    def __init__(self, columns: dict):
        self._cols = {k: np.asarray(v, dtype=np.float64) for k, v in columns.items()}
        self._hash = {k: hashlib.sha256() for k in self._cols}
        self.done = 0

    def digest(self, k: int) -> dict:
        """The columns' digests over samples ``0 .. k - 1`` (``k`` at least the last one asked for)."""
        for name, col in self._cols.items():
            part = col[self.done:k]
            self._hash[name].update(np.ascontiguousarray(np.where(np.isnan(part), np.nan, part)).tobytes())
        self.done = max(self.done, int(k))
        return {name: h.hexdigest()[:16] for name, h in self._hash.items()}


#: ``[identifier]`` keys that only judge the finished estimates (the assessment's warnings), never the state a
#: checkpoint holds: a run resumed with another value is the uninterrupted run with that value.
ASSESSMENT_ONLY_KEYS = ("tolerance",)


def _hash(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _state_raw(raw: dict) -> dict:
    """``raw`` without :data:`ASSESSMENT_ONLY_KEYS` (a checkpoint refused for ``[identifier] tolerance`` alone
    named a configuration that its state does not depend on)."""
    ident = raw.get("identifier")
    if isinstance(ident, dict) and any(k in ident for k in ASSESSMENT_ONLY_KEYS):
        raw = {**raw, "identifier": {k: v for k, v in ident.items() if k not in ASSESSMENT_ONLY_KEYS}}
    return raw


def config_fingerprint(config) -> str:
    return _hash(_state_raw(config.raw))


def _data_fingerprint(config, *, legacy: bool = False) -> str:
    """:func:`config_fingerprint` without ``[log] path``, where the log is (a checkpoint that holds its record's
    digests knows the record by its samples: a log moved or renamed resumes, another one is refused by them);
    ``legacy``: with :data:`ASSESSMENT_ONLY_KEYS`, as checkpoints before 2026-12-25 were written."""
    raw = dict(config.raw if legacy else _state_raw(config.raw))
    if isinstance(raw.get("log"), dict):
        raw["log"] = {k: v for k, v in raw["log"].items() if k != "path"}
    return _hash(raw)


def _same_config(meta: dict, config) -> bool:
    """The checkpoint's configuration is ``config`` (its fingerprint now, or as a checkpoint written before
    :data:`ASSESSMENT_ONLY_KEYS` were left out recorded it)."""
    return meta.get("config") in (config_fingerprint(config), _hash(config.raw))


def _section_fingerprints(config) -> dict:
    """A fingerprint per section of the configuration, to name the sections a refused checkpoint differs in."""
    return {str(k): _hash(v) for k, v in _state_raw(config.raw).items()}


def _runs_as(obj) -> str:
    """The ``method`` of the estimator inside ``obj`` (a session, a fault guard, an on-line identifier or the
    estimator itself) and the kind of the derivative source it reads: what actually runs, e.g.
    ``proposed-corrected`` for ``proposed`` with the auto source, ``rls/observer`` for rls on a friction model
    (its friction on the model observer's velocity; ``rls/jacobi`` on a centred Jacobi velocity, the default
    before the observer)."""
    seen = 0
    while obj is not None and seen < 8:
        if hasattr(obj, "theta0") and hasattr(obj, "method"):
            src = getattr(obj, "source_config", None)
            kind = "observer" if getattr(obj, "observer", None) is not None else getattr(src, "kind", "")
            return f"{obj.method}/{kind}" if kind and kind not in ("auto", "algebraic") else str(obj.method)
        obj = next((getattr(obj, a) for a in ("guard", "online", "estimator") if getattr(obj, a, None) is not None),
                   None)
        seen += 1
    return ""


#: State entries that the configuration fixes (the filter's discretisation and start-up, the forgetting rate, the
#: prior and the initial estimates): a checkpoint whose values differ was written by a version of servoid that
#: derived them differently (e.g. rls's state-variable filter, placed by the reference since), and resuming it
#: would mix the two.
SETTING_KEYS = ("stage.Ad", "stage.Bf", "stage.Bz", "stage.warmup", "info.rate", "info.X0", "theta0")


def _changed_settings(fresh: dict, old: dict, extra: tuple = ()) -> list:
    """The entries of :data:`SETTING_KEYS` (and the estimator's own ``extra``, its ``checkpoint_settings``) whose
    checkpointed value differs from the freshly built estimator's."""
    out = []
    own = tuple("." + e for e in extra)
    for k, v in fresh.items():
        if (k.endswith(SETTING_KEYS) or k in extra or (own and k.endswith(own))) and k in old:
            a, b = np.asarray(v), np.asarray(old[k])
            if a.shape != b.shape or not np.array_equal(a, b):
                out.append(k)
    return out


def _checkpoint_settings(obj) -> tuple:
    """The ``checkpoint_settings`` of the estimator inside ``obj`` (an estimator, an on-line identifier, a fault
    guard or a live session: the resume paths pass all of them), ``()`` where it names none."""
    seen = 0
    while obj is not None and seen < 8:
        own = getattr(obj, "checkpoint_settings", None)
        if own is not None:
            return tuple(own)
        obj = next((getattr(obj, a) for a in ("guard", "online", "estimator") if getattr(obj, a, None) is not None),
                   None)
        seen += 1
    return ()


def _older(method: str, config) -> str:
    """What a checkpoint written before ``runs_as`` was recorded ran: the method on the configured source."""
    kind = getattr(getattr(getattr(config, "identifier", None), "differentiator", None), "kind", "")
    return f"{method}/{kind}" if kind and kind not in ("auto", "algebraic") else method


def save_checkpoint(path, obj, *, sample: int, config=None, method: str = "", record: dict | None = None,
                    weights_samples: int | None = None, sample_time: float | None = None) -> None:
    """Write ``obj``'s state, the next sample index, the config fingerprint and the estimator that runs,
    atomically; ``record``, the :class:`RecordDigest` of the samples before ``sample``, where there is a record;
    ``weights_samples``, the length of the record the run's weights were chosen on (the record it started on);
    ``sample_time``, the sample time the run's estimator was built for (its record's mean step)."""
    state = capture_state(obj)
    meta = {"sample": int(sample), "servoid_version": __version__, "method": method, "runs_as": _runs_as(obj),
            "config": config_fingerprint(config) if config is not None else "",
            "sections": _section_fingerprints(config) if config is not None else {},
            # the weights the run was given (chosen on the whole record by identify: a resumed run keeps them)
            "weights": _weights(config, method)}
    if record is not None:
        meta["record"] = dict(record)
        if config is not None:
            meta["config_data"] = _data_fingerprint(config)
    if weights_samples is not None:
        meta["weights_samples"] = int(weights_samples)
    if sample_time is not None:
        meta["sample_time"] = float(sample_time)
    buf = io.BytesIO()
    np.savez(buf, __meta__=np.asarray(json_text(meta)), **{f"s:{k}": v for k, v in state.items()})
    atomic_write_bytes(path, buf.getvalue())


def _weights(config, method: str) -> dict:
    gains = getattr(getattr(config, "identifier", None), "gains", None) or {}
    return {k: float(v) for k, v in gains.get(method, {}).items() if k in ("mu1", "mu2", "mu3")}


def _meta_value(path, key: str, kind):
    """``kind(meta[key])`` of a checkpoint's metadata, None where it does not say (written before it did, or
    unreadable: :func:`load_checkpoint` says what is wrong with the file)."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            v = json.loads(str(z["__meta__"])).get(key)
        return None if v is None else kind(v)
    except Exception:  # noqa: BLE001 - load_checkpoint says what is wrong with the file
        return None


def checkpoint_sample_time(path) -> float | None:
    """The sample time a checkpoint's estimator was built for, None where the checkpoint does not say."""
    return _meta_value(path, "sample_time", float)


def checkpoint_weights_samples(path) -> int | None:
    """The length of the record a checkpoint's run chose its weights on (the record it started on: a resumed run keeps
    them), None where the checkpoint does not say (written before it did, or unreadable)."""
    return _meta_value(path, "weights_samples", int)


def checkpoint_weights(path) -> dict:
    """The output-error weights a checkpoint's run was given (``{}``: none, or a checkpoint older than them), for
    a resumed :func:`servoid.identify_streaming` to keep the weights chosen on the record it started."""
    try:
        with np.load(Path(path), allow_pickle=False) as z:
            return dict(json.loads(str(z["__meta__"])).get("weights") or {})
    except Exception:  # noqa: BLE001 - load_checkpoint says what is wrong with the file
        return {}


#: Where each object that checkpoints keeps its estimator's estimates (the state key), with what the object is, for a
#: checkpoint loaded into another kind of object: ``restore_state`` skips keys the object lacks (attributes a newer
#: servoid added), so a guarded identifier's checkpoint loaded into a bare identifier restored nothing, and said so
#: nowhere.  Longest keys first: a live session also holds its guard's keys under ``guard.``.
_LAYOUTS = (("guard.online.estimator.theta", "a servoid live session (its --out folder's checkpoint)"),
            ("online.estimator.theta", "a guarded identifier (servoid.guarded_identifier, servoid identify "
                                       "--checkpoint)"),
            ("estimator.theta", "a servoid.OnlineIdentifier"),
            ("theta", "an on-line estimator"))


def _layout(state: dict) -> str:
    """What kind of object ``state`` (of :func:`capture_state`) was captured from (:data:`_LAYOUTS`), "" unknown."""
    return next((what for key, what in _LAYOUTS if key in state), "")


def load_checkpoint(path, obj, *, config=None, method: str = "", record=None) -> int:
    """Restore ``obj`` from ``path``; returns the index of the next sample to process.

    ``record(sample)``: this record's :meth:`RecordDigest.digest` over its first ``sample`` samples (None where it is
    shorter); a checkpoint that holds the digests of its record is refused on a record whose first samples differ.
    """
    p = Path(path)
    if not p.is_file():
        raise ServoidError(f"checkpoint {str(p)!r} does not exist")
    import zipfile

    try:
        with np.load(p, allow_pickle=False) as z:
            meta = json.loads(str(z["__meta__"]))
            state = {k[2:]: z[k] for k in z.files if k.startswith("s:")}
        int(meta["sample"])
    except (ValueError, KeyError, OSError, TypeError, zipfile.BadZipFile) as exc:
        # numpy reads a file that is not an archive as a pickle and advises loading it "unsafely"
        why = "it is not an .npz archive" if "pickle" in str(exc) else str(exc)
        raise ServoidError(f"checkpoint {str(p)!r} is not a servoid checkpoint: {why}; give the .npz that "
                           "--checkpoint wrote") from None
    # the same configuration; or, for a checkpoint that knows its record's samples, the same but for where the log is
    moved = (record is not None and isinstance(meta.get("record"), dict) and config is not None
             and meta.get("config_data") in (_data_fingerprint(config), _data_fingerprint(config, legacy=True)))
    if config is not None and not _same_config(meta, config) and not moved:
        old, now = meta.get("sections") or {}, _section_fingerprints(config)
        differ = sorted(k for k in set(old) | set(now) if old.get(k) != now.get(k)) if old else []
        where = f" (the [{'], ['.join(differ)}] section(s) differ)" if differ else ""
        raise ServoidError(f"checkpoint {str(p)!r} was written with another configuration{where}; resume with the "
                           "same config file (and method) or start afresh without --resume")
    if method and meta.get("method") and meta["method"] != method:
        raise ServoidError(f"checkpoint {str(p)!r} is of method {meta['method']!r}, not {method!r}; resume with "
                           f"--method {meta['method']} (or the config that ran it), or start afresh without --resume")
    saved = meta.get("record")
    mine = record(int(meta["sample"])) if record is not None and isinstance(saved, dict) else None
    differ = [k for k, v in (saved or {}).items() if mine is not None and k in mine and mine[k] != v]
    if differ:
        raise ServoidError(f"checkpoint {str(p)!r} was written on another record: this log's first {int(meta['sample'])} "
                           f"samples differ from the ones the checkpoint has seen in {', '.join(differ)}; resume on "
                           "the log it was written on (or that log with samples appended), or start afresh without "
                           "--resume")
    runs = _runs_as(obj)
    # a checkpoint older than the "auto" derivative source ran the method as its name says, on the configured source
    was = meta.get("runs_as") or (_older(meta.get("method"), config) if meta.get("method") else runs)
    if runs and was != runs:
        raise ServoidError(f"checkpoint {str(p)!r} was written by the estimator {was!r}, but this configuration runs "
                           f"{runs!r} (with the derivative source 'auto', 'proposed' runs as 'proposed-corrected', "
                           f"and rls and kalman on a friction model evaluate the friction at a model observer's "
                           f"velocity, before at a centred Jacobi velocity): a run cannot move between estimators; "
                           f"finish it with the servoid commit that wrote it, or start afresh without --resume")
    state = migrate_state(state)
    fresh = capture_state(obj)
    was, now = _layout(state), _layout(fresh)
    if was and now and was != now:
        raise ServoidError(f"checkpoint {str(p)!r} holds the state of {was}, and it is loaded into {now}: nothing "
                           f"of it would be restored; load it into {was.split(' (')[0]} built from the same "
                           "configuration, or save the checkpoint from the kind of object you restore")
    extra = _checkpoint_settings(obj)
    changed = _changed_settings(fresh, state, extra)
    # the estimator's sample time (an estimator's own "h"; a guard and a live session also hold theirs as "h"): where
    # it differs, every setting derived from it differed, and the message blamed another servoid's derivation
    step = next((k for k in fresh if (k == "h" and was == _LAYOUTS[-1][1]) or k.endswith("estimator.h")), None)
    if changed and step in state and float(state[step]) != float(fresh[step]):
        h_was, h_now = float(state[step]), float(fresh[step])
        raise ServoidError(f"checkpoint {str(p)!r} was written by an identifier of sample time {h_was:.12g} s, and it "
                           f"is loaded into one of {h_now:.12g} s; build it with sample_time = {h_was:.12g} to go on, "
                           "or start afresh for a stream at another rate")
    if changed:
        raise ServoidError(f"checkpoint {str(p)!r} was written with other settings of the estimator than this "
                           f"configuration gives now ({', '.join(changed)} differ; servoid "
                           f"{meta.get('servoid_version', '?')} derived them differently, e.g. rls's and kalman's "
                           f"state-variable filter, now placed by the reference, or proposed-filtered's weights and "
                           f"filter, now placed by the loop): finish the run with the version that wrote it, name "
                           f"the settings in the configuration (e.g. r1 and r2, mu1, mu2 and mu3, kalman's R), or "
                           f"start afresh "
                           f"without --resume")
    restore_state(obj, state)
    return int(meta["sample"])
