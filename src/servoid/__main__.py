"""``python -m servoid``: the command line, as the ``servoid`` script runs it (:func:`servoid.cli.main`)."""

import sys

from .cli import main

if __name__ == "__main__":  # pragma: no cover - exercised through a subprocess in tests/test_cli_review.py
    sys.exit(main())
