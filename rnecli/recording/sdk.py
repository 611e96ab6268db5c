"""What the parts of a recording share about rerun-sdk: the release they are written against, the one
timeline (trajectory time, s, logged as ns durations) and rerun's error messages in one line.

rerun-sdk itself is imported only when a recorder is made (it is heavy); the module object is handed
to the parts that log (``rr`` arguments).
"""

from __future__ import annotations

import numpy as np

#: rerun-sdk's API changes between releases; this package is written against the one below and later.
MIN_RERUN_VERSION = "0.32"

TIMELINE = "time"


def time_index(rr, seconds) -> list:
    """The ``indexes`` of ``send_columns`` for samples at ``seconds`` (s) on :data:`TIMELINE`."""
    # Rounded to the nearest ns here: rerun would truncate float seconds (2.002 s → 2.001999999 s).
    ns = np.rint(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)
    return [rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))]


def first_line(error) -> str:
    """An error's message cut to its first line (rerun's can run to a backtrace), or its type's name."""
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__
