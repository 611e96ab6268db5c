"""What this process may still reserve under an address-space limit (``ulimit -v``, ``RLIMIT_AS``).

Some libraries rnecli uses do not survive a failed reservation: OpenBLAS prints its own message
and exits with status 1 when it cannot map its work buffer (at its first matrix product), polars
aborts the process when its library cannot be mapped, pyarrow's C++ can abort on ``bad_alloc``.
None of that is an error rnecli can catch and report as one line with status 7. So under a limit
rnecli looks first: it refuses a run that cannot even load its libraries, and does without polars
(whose results and bytes it does not depend on) when the limit leaves too little for it.

The figures are address space (``VmSize``), not memory used, measured on Linux x86-64 with
Python 3.11, numpy 2.4, pyarrow 26 and polars 2.2: numpy maps ~85 MiB, pyarrow ~165 MiB, OpenBLAS's buffer
32 MiB, polars ~375 MiB.

Also here, the process's other memory settings: glibc's reuse of freed chunk memory
(:func:`keep_freed_memory`) and the garbage collector's pause during start-up
(:func:`pause_garbage_collection`).
"""

from __future__ import annotations

import os

#: Address space a computing run needs after start-up: numpy, pyarrow, OpenBLAS's buffer, a margin.
START_NEED = 330 << 20
#: Address space polars needs: its library alone maps ~375 MiB, and its threads and the parsing of a
#: block more (a run left with ~100 MiB after importing it hung in polars' ``read_csv``, seen under
#: ``ulimit -v 500000``), with a margin.
POLARS_NEED = 800 << 20


def fit_to_address_space_limit() -> None:
    """Under an address-space limit, reserve less of it, before any library that reserves it is
    loaded (the console command calls this first). Each is a reservation of address space, not of
    memory, that the limit counts all the same: pyarrow's default allocator (mimalloc) reserves
    1 GiB at its first allocation, and glibc gives each thread that allocates a malloc arena of
    64 MiB. A README run reserved 1.8 GB (``VmPeak``) for ~100 MB used; 0.76 GB with pyarrow on the
    system allocator (which the console command now always chooses), 0.59 GB with two arenas at most
    as well. Without a limit nothing changes."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return
    if soft == resource.RLIM_INFINITY:
        return
    _mallopt(-8, 2)  # M_ARENA_MAX (glibc's malloc.h): two arenas at most


#: glibc's largest mmap threshold on 64-bit systems (DEFAULT_MMAP_THRESHOLD_MAX): allocations below it
#: come from the heap, whose freed memory is then reused.
MMAP_THRESHOLD = 32 << 20
#: Free memory at the top of a glibc heap kept rather than given back to the system.
TRIM_THRESHOLD = 1 << 30


def keep_freed_memory() -> None:
    """For a run of many chunks: let glibc reuse the memory of the chunk arrays freed before instead of
    giving it back and mapping fresh pages for the next chunk. Each chunk allocates the same arrays
    anew (a few MiB each, above glibc's default mmap threshold); on this kind of virtual machine a first
    touch of fresh memory is slow (the host backs it on demand), and it was 0.3–1.2 s of system time of
    a 1e6-sample Parquet run. With both thresholds raised, 0.44 s median against 0.75 s, and the run
    0.89× as long (medians of 9 interleaved runs; peak RSS 318 against 305 MB). Not under an
    address-space limit (memory kept is address space kept), nor on a C library other than glibc."""
    if address_space_headroom() is not None:
        return
    _mallopt(-3, MMAP_THRESHOLD)  # M_MMAP_THRESHOLD (malloc.h); fixing it also stops its drift
    _mallopt(-1, TRIM_THRESHOLD)  # M_TRIM_THRESHOLD


def _mallopt(option: int, value: int) -> None:
    """glibc's ``mallopt(option, value)``; nothing on another C library (its own allocator's rules apply)."""
    try:
        import ctypes

        ctypes.CDLL(None).mallopt(option, value)
    except (OSError, AttributeError):
        pass


_COLLECTOR_PAUSED = False


def pause_garbage_collection() -> None:
    """Start-up without Python's cyclic garbage collector (the console command calls this first;
    :func:`resume_garbage_collection` ends it). Why: importing numpy, pyarrow, click and rnecli
    makes ~10⁵ long-lived objects (functions, classes, module dictionaries), none of them garbage,
    which the collector's passes scanned again and again: 11–16 ms of the README run (gc.callbacks),
    3 % of it (farm-bench, 41 interleaved pairs). Reference counting frees everything else as usual.
    A collector that is off already (the user's choice) stays as it is."""
    import gc

    global _COLLECTOR_PAUSED
    if gc.isenabled():
        gc.disable()
        _COLLECTOR_PAUSED = True


def resume_garbage_collection() -> None:
    """End :func:`pause_garbage_collection`'s pause (nothing if there was none: a library caller's
    collector is never touched): the objects made so far are frozen out of later passes (they
    live as long as the process) and collection resumes, so a long run frees its cyclic garbage
    as before. Called once the start-up is over: when a command other than ``torques`` is chosen,
    after ``torques``' first chunk (its imports are then done), and before ``torques --retime``
    time-parameterises its path (long work of its own, before any chunk)."""
    import gc

    global _COLLECTOR_PAUSED
    if _COLLECTOR_PAUSED:
        _COLLECTOR_PAUSED = False
        gc.freeze()
        gc.enable()


if hasattr(os, "register_at_fork"):
    # A worker forked during the pause (the dynamics' -j workers, batch's) collects from its start.
    os.register_at_fork(after_in_child=resume_garbage_collection)


def address_space_headroom() -> int | None:
    """Bytes this process may still map under its address-space limit (soft ``RLIMIT_AS`` minus
    ``VmSize``), or None without a limit, or where that cannot be read (not Linux)."""
    try:
        import resource

        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft == resource.RLIM_INFINITY:
            return None
        with open("/proc/self/status", "rb") as status:
            for line in status:
                if line.startswith(b"VmSize:"):
                    return soft - int(line.split()[1]) * 1024
    except (ImportError, OSError, ValueError, IndexError):
        pass
    return None


def polars_fits() -> bool:
    """Whether polars may be imported here: no address-space limit, or room for it under the limit
    (True when polars is imported already)."""
    import sys

    if "polars" in sys.modules:
        return True
    headroom = address_space_headroom()
    return headroom is None or headroom >= POLARS_NEED


#: Address space the Rerun SDK reserves once recording (its import ~1.4 GiB, a recording streaming
#: to a file ~1.3 GiB more: its threads' arenas), with a margin. It aborts the process when it
#: cannot have it (Rust's allocation failure), so a run with a recording checks first.
RERUN_NEED = 2900 << 20


def require_room(need: int, what: str, path) -> None:
    """Raise :class:`~rnecli.errors.OutputError` for ``path`` (status 7, one line) when an address-space
    limit leaves less than ``need`` bytes for ``what`` (a library that would abort the process)."""
    headroom = address_space_headroom()
    if headroom is not None and headroom < need:
        from .errors import OutputError

        raise OutputError(path, f"out of memory: the address-space limit (`ulimit -v`) leaves {max(headroom, 0) >> 20} "
                                f"MiB, and {what} reserves about {need >> 20} MiB")
