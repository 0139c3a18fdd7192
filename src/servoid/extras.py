"""Optional dependencies ("extras"): imported on use, with one clear message when missing.

``require("dask.distributed", "dask", "--dask")`` returns the module, or raises
:class:`~servoid.errors.MissingExtraError` saying what needs it and the exact install
command (``pip install "servoid[dask]"``), never an ``ImportError`` traceback.
"""

from __future__ import annotations

import importlib

from .errors import MissingExtraError

__all__ = ["require", "EXTRAS"]

#: extra name -> the distribution it installs (as named in the message)
EXTRAS = {"dask": "Dask (dask[distributed])", "parquet": "pyarrow", "control": "python-control",
          "bench": "padasip and filterpy", "live": "aiohttp"}


def require(module: str, extra: str, purpose: str):
    """Import ``module`` or raise :class:`MissingExtraError` naming ``purpose`` and the extra to install.

    Parameters
    ----------
    module : str
        The module to import, e.g. ``"dask.distributed"``.
    extra : str
        servoid's extra that installs it (a key of :data:`EXTRAS`).
    purpose : str
        What needs it, for the message (e.g. ``"sweep --dask"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingExtraError(f"{purpose} needs {EXTRAS.get(extra, module)}, which is not installed: "
                                f"pip install \"servoid[{extra}]\"") from None
