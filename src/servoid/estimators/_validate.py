"""Validation shared by the estimators' frozen configuration dataclasses (the rules: :mod:`servoid.validators`)."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from ..errors import ConfigError, did_you_mean
from ..models.stiffness import MAX_SUBSTEPS
from ..validators import is_whole, number, parameter_count, per_parameter

__all__ = ["number", "check_gains", "check_gain_keys", "GAIN_NOTES", "covariance0", "check_per_parameter", "SYMMETRY_TOLERANCE"]


def check_gains(cfg, section: str, *, nonnegative=(), positive=(), forgetting: bool = False,
                whole=("substeps",), covariance=("P0",)) -> None:
    """Validate and normalise the fields of a frozen config in place.

    ``forgetting``: ``lam`` in (0, 1] and ``T`` > 0; ``whole``: integers >= 1;
    ``covariance``: scalar, list or matrix, stored as a tuple.
    """
    def put(key, value):
        object.__setattr__(cfg, key, value)

    for k in nonnegative:
        put(k, number(section, k, getattr(cfg, k), allow_zero=True))
    for k in positive:
        put(k, number(section, k, getattr(cfg, k)))
    if forgetting:
        lam = number(section, "lam", cfg.lam)
        if lam > 1:
            raise ConfigError(f"{section}.lam", lam, "the forgetting factor must satisfy 0 < lam <= 1")
        put("lam", lam)
        put("T", number(section, "T", cfg.T))
    for k in whole:
        v = getattr(cfg, k)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1 or (k == "substeps" and v > MAX_SUBSTEPS):
            raise ConfigError(f"{section}.{k}", v, "give a whole number >= 1" if k != "substeps" else
                              f"give a whole number from 1 to {MAX_SUBSTEPS} (RK4 steps per sample)")
    for k in covariance:
        v = getattr(cfg, k)
        if isinstance(v, (list, np.ndarray)):
            put(k, tuple(np.asarray(v, dtype=float).tolist()))


#: Largest relative asymmetry ``max |P0 - P0^T| / max |P0|`` of a full ``P0`` (rounding only).
SYMMETRY_TOLERANCE = 1e-12


def covariance0(P0, p: int, key: str = "identifier.proposed.P0", names=None) -> np.ndarray:
    """``P0`` as a (p, p) SPD matrix from a scalar (``P0 I``), a diagonal list or a full symmetric matrix.

    ``key`` names the configuration key in messages, ``names`` the parameters (their number ``p`` when None); a
    wrong shape, a non-finite or non-positive-definite ``P0`` or a full matrix that is not symmetric (beyond a
    relative :data:`SYMMETRY_TOLERANCE`) is a ConfigError naming ``key``.
    """
    names = p if names is None else names
    shapes = f"give a number (P0 I), {p} diagonal values or a {p}x{p} symmetric positive-definite matrix"
    try:
        if isinstance(P0, (bool, np.bool_)):
            raise TypeError("a boolean is not a covariance")
        arr = np.array(P0, dtype=float) if not isinstance(P0, np.ndarray) else P0.astype(float)
    except (TypeError, ValueError):
        raise ConfigError(key, P0, f"{shapes}, one row and column per parameter"
                                   f"{'' if is_whole(names) else ' ' + str(list(names))}") from None
    if arr.ndim == 0:
        M = float(arr) * np.eye(p)
    elif arr.ndim == 1:
        if arr.size != p:
            raise ConfigError(key, P0, f"{parameter_count(arr.size, names)}: {shapes}")
        M = np.diag(arr)
    elif arr.ndim == 2 and arr.shape == (p, p):
        if not np.all(np.isfinite(arr)):
            raise ConfigError(key, P0, "the initial covariance must be finite")
        top = float(np.max(np.abs(arr)))
        i, j = np.unravel_index(int(np.argmax(np.abs(arr - arr.T))), arr.shape)
        if abs(arr[i, j] - arr[j, i]) > SYMMETRY_TOLERANCE * top:
            raise ConfigError(key, P0, f"a full initial covariance must be symmetric: row {i + 1}, column {j + 1} is "
                                       f"{arr[i, j]:.6g} but row {j + 1}, column {i + 1} is {arr[j, i]:.6g}; give "
                                       "the whole symmetric matrix (both triangles)")
        M = 0.5 * (arr + arr.T)
    else:
        got = "x".join(map(str, arr.shape))
        raise ConfigError(key, P0, f"a {got} table for {p} parameters"
                                   f"{'' if is_whole(names) else ' ' + str(list(names))}: {shapes}")
    if not np.all(np.isfinite(M)):
        raise ConfigError(key, P0, "the initial covariance must be finite")
    low = float(np.linalg.eigvalsh(M)[0])
    if low <= 0:
        what = "every value must be > 0" if arr.ndim < 2 else f"its smallest eigenvalue is {low:.6g}"
        raise ConfigError(key, P0, f"the initial covariance must be positive definite ({what})")
    return M


#: where a key refused in a gains table belongs instead, by table
GAIN_NOTES = {"identifier.proposed": " (the corrected source's window, N, shadow_tau, quantum and offset_tau go in "
                                     "[identifier.proposed-corrected])"}


def check_gain_keys(section: str, sec: dict, cls) -> None:
    """The keys of a gains table ``[section]`` against the fields of its method's configuration ``cls``: an unknown one
    is a :class:`~servoid.errors.ConfigError` naming it, the closest allowed key and every allowed key (and, for a
    table in :data:`GAIN_NOTES`, where the key belongs instead).

    Parameters
    ----------
    section : str
        The table's name in the configuration, e.g. ``"identifier.rls"``.
    sec : dict
        The table as given.
    cls : type
        The method's configuration dataclass.
    """
    allowed = {f.name for f in fields(cls)}
    bad = sorted(set(sec) - allowed)
    if bad:
        raise ConfigError(f"{section}.{bad[0]}", sec[bad[0]],
                          f"unknown gain{did_you_mean(bad[0], allowed)}; allowed: {sorted(allowed)}"
                          f"{GAIN_NOTES.get(section, '')}")


def check_per_parameter(section: str, sec: dict, cls, names) -> None:
    """The keys of a gains table ``[section]`` that hold one value per parameter, checked against the plant's
    parameter ``names``: ``cls.PER_PARAMETER`` maps each to ``"covariance"`` (a number, a diagonal or a full SPD
    matrix: :func:`covariance0`) or ``"vector"`` (a number or one per parameter:
    :func:`~servoid.validators.per_parameter`).  The configuration calls it for every method's table, where the
    plant and the table the user wrote are both known."""
    for key, kind in getattr(cls, "PER_PARAMETER", {}).items():
        if key not in sec:
            continue
        if kind == "covariance":
            covariance0(sec[key], len(names), f"{section}.{key}", names)
        else:
            per_parameter(f"{section}.{key}", sec[key], names)
