"""An object's state as a flat dict of arrays and scalars, and back in place.

:func:`capture_state` walks an object (an estimator, a differentiator, an on-line identifier) and its servoid
sub-objects and collects every array and scalar attribute under a dotted name; :func:`restore_state` writes
them back in place, so arrays that compiled kernels hold keep their identity.  Configuration objects
(dataclasses) and read-only arrays (constants such as a differentiator's weights) are not state.  Used by :mod:`servoid.checkpoint` (to a file and back) and by the change
detector's re-seed (:mod:`servoid.estimators.base`, an estimator's state from before a change).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .errors import ServoidError

__all__ = ["capture_state", "restore_state"]

_SCALARS = (bool, int, float, str, np.integer, np.floating, np.bool_)


def _children(obj):
    for name, value in vars(obj).items():
        mod = type(value).__module__ or ""
        if mod.startswith("servoid.") and hasattr(value, "__dict__") and not _is_config(value):
            yield name, value


def _is_config(value) -> bool:
    return dataclasses.is_dataclass(value)


def capture_state(obj, prefix: str = "", skip: tuple = ()) -> dict:
    """Every ndarray and scalar attribute of ``obj`` and of its servoid sub-objects (but the attributes ``skip``)."""
    out = {}
    for name, value in vars(obj).items():
        if name in skip:
            continue
        key = f"{prefix}{name}"
        if isinstance(value, np.ndarray):
            if value.flags.writeable:
                out[key] = value.copy()
        elif isinstance(value, _SCALARS) and not isinstance(value, type):
            out[key] = np.asarray(value)
        elif isinstance(value, dict) and all(isinstance(v, (int, float)) for v in value.values()):
            for k, v in value.items():
                out[f"{key}{{}}{k}"] = np.asarray(v)
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            out[f"{key}[]"] = np.array(value, dtype=str)
    for name, child in _children(obj):
        if name not in skip:
            out.update(capture_state(child, f"{prefix}{name}."))
    return out


def restore_state(obj, state: dict, prefix: str = "", skip: tuple = ()) -> None:
    """Write ``state`` (from :func:`capture_state`) back into ``obj`` in place (but the attributes ``skip``)."""
    for name, value in list(vars(obj).items()):
        if name in skip:
            continue
        key = f"{prefix}{name}"
        if isinstance(value, dict):
            marks = {k[len(key) + 2:]: v for k, v in state.items() if k.startswith(key + "{}")}
            for k, v in marks.items():
                value[k] = type(value.get(k, v.item()))(v.item())
            continue
        if isinstance(value, list):
            if key + "[]" in state:
                value[:] = [str(v) for v in state[key + "[]"]]
            continue
        if key not in state:
            continue
        saved = state[key]
        if isinstance(value, np.ndarray):
            if not value.flags.writeable:
                # a read-only array is configuration (a differentiator's weights), built from the configuration the
                # checkpoint was checked against; a checkpoint written before such arrays were skipped holds a copy
                continue
            if value.shape != saved.shape:
                raise ServoidError(f"checkpoint: {key} has shape {saved.shape}, expected {value.shape}; the "
                                   "checkpoint belongs to another model")
            value[...] = saved
        else:
            setattr(obj, name, type(value)(saved.item()) if not isinstance(value, str) else str(saved))
    for name, child in _children(obj):
        if name not in skip:
            restore_state(child, state, f"{prefix}{name}.")


