"""Validation shared by the estimators' frozen configuration dataclasses (the rules: :mod:`servoid.validators`)."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..validators import number

__all__ = ["number", "check_gains"]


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
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{section}.{k}", v, "give a whole number >= 1")
    for k in covariance:
        v = getattr(cfg, k)
        if isinstance(v, (list, np.ndarray)):
            put(k, tuple(np.asarray(v, dtype=float).tolist()))
