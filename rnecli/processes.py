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


def die_with_parent(signum: int | None = None) -> None:
    """In a worker process: have the kernel send ``signum`` (default SIGKILL) to this process when its
    parent dies, however it dies (SIGKILL included, when no cleanup of the parent runs), so that no
    worker outlives the run and keeps computing or writing (Linux ``prctl(PR_SET_PDEATHSIG)``; a
    no-op elsewhere, where the workers' pipes to the parent closing is the only signal). If the
    parent died before the call, this process exits now."""
    import os
    import signal

    if not sys.platform.startswith("linux"):
        return
    import ctypes

    PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL if signum is None else signum), 0, 0, 0)
    except (OSError, AttributeError):  # no prctl (another libc): rely on the pipes
        return
    if os.getppid() == 1:  # the parent was gone before prctl: it cannot fire any more
        os._exit(1)
