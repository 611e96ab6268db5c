"""Starting worker processes safely (batch workers, the N–E kernel's workers)."""

from __future__ import annotations

import sys


def start_method() -> str | None:
    """How to start workers: ``fork`` (fast, and the workers share what is already loaded) when this
    process runs a single thread; otherwise ``forkserver``, since forking a multi-threaded process
    can deadlock the child (a lock held by another thread is copied held). Platforms without fork
    get their default (spawn): ``None``."""
    import multiprocessing
    import threading

    methods = multiprocessing.get_all_start_methods()
    if "fork" in methods and threading.active_count() == 1 and sys.platform.startswith("linux"):
        return "fork"
    if "forkserver" in methods:
        return "forkserver"
    return None
