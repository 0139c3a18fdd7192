"""The live path: identify beside a running machine (``servoid live``, ``servoid replay``, ``docs/live.md``).

* :mod:`~servoid.live.wire`: the datagram and line formats;
* :mod:`~servoid.live.link`: order, duplicates and gaps of a lossy link;
* :mod:`~servoid.live.session`: the identifier behind the link, with bounded diagnostics;
* :mod:`~servoid.live.server`: the receiver, the dashboard, publishing, the end of a run;
* :mod:`~servoid.live.replay`: a log streamed as a machine would, with faults injected.

The live path sits at the top of the layers, beside the command line: nothing below imports it.
"""

from .link import Link
from .replay import plan_replay, replay
from .server import LiveServer
from .session import LiveSession
from .wire import WireError, decode, decode_csv_line, encode_binary, encode_csv, encode_json

__all__ = ["Link", "LiveSession", "LiveServer", "WireError", "decode", "decode_csv_line", "encode_binary",
           "encode_csv", "encode_json", "plan_replay", "replay"]
