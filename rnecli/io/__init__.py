"""Trajectory readers and result writers, chosen by file extension.

Readers yield :class:`~rnecli.trajectory.Trajectory` chunks; writers take result chunks (a mapping
of ``time`` and per-joint arrays) and write atomically (temporary name, then rename).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..trajectory import Trajectory

TRAJECTORY_FORMATS = (".csv", ".mcap")
RESULT_FORMATS = (".csv", ".mcap")


def trajectory_format(path) -> str:
    suffix = Path(str(path)).suffix.lower()
    if suffix not in TRAJECTORY_FORMATS:
        raise InputError(str(path), None, f"unknown trajectory file type '{suffix}' "
                         f"(expected {', '.join(TRAJECTORY_FORMATS)})")
    return suffix


def result_format(path) -> str:
    if str(path) == "-":
        return ".csv"
    suffix = Path(str(path)).suffix.lower()
    if suffix not in RESULT_FORMATS:
        raise InputError(str(path), None, f"unknown output file type '{suffix}' "
                         f"(expected {', '.join(RESULT_FORMATS)}, or - for CSV on standard output)")
    return suffix


def read_trajectory_chunks(path, *, require_time: bool = True, joint_names=None, hold=(), **options
                           ) -> Iterator[Trajectory]:
    """The trajectory in ``path`` as consecutive chunks (format by extension).

    ``joint_names``: the joints wanted, e.g. the model's (CSV: other joints' columns are skipped
    unread; MCAP: matched by name in every message); ``hold``: those held at a default position
    (for per-message formats; CSV needs no hint); ``options`` go to the format's reader (CSV:
    ``chunk_rows``; MCAP: ``topics``, ``time_source``, ``salvage``, ``reorder_window``, ``chunk_rows``).

    ``path`` may be ``-`` (standard input, CSV) or a stream that is no regular file (a FIFO,
    ``/dev/stdin``): see :func:`is_stream`."""
    if is_stream(path):
        return _read_stream(path, require_time=require_time, joint_names=joint_names, hold=hold, **options)
    if not Path(str(path)).is_file():
        raise InputError(str(path), None, "no such file")
    if trajectory_format(path) == ".mcap":
        from .mcap import read_mcap_chunks
        return read_mcap_chunks(path, joint_names=joint_names, hold=hold, **options)
    from .csv import read_csv_chunks
    return read_csv_chunks(path, require_time=require_time, joint_names=joint_names, **options)


def open_result_writer(path, joint_names, *, quantities, extra=(), wrenches=False, metadata=None, **format_options):
    """A context-managed writer for result chunks (format by extension, ``-`` = CSV to stdout).

    ``metadata``: the run's :class:`~rnecli.run.RunInfo` as a dict; ``format_options`` go to the
    format's own writer."""
    if result_format(path) == ".mcap":
        from .mcap import McapResultWriter
        return McapResultWriter(path, joint_names, quantities=quantities, extra=extra, wrenches=wrenches,
                                metadata=metadata, **format_options)
    import inspect

    from .csv import CsvResultWriter
    # Options meant for other formats (MCAP's topics, frames...) are not the CSV writer's: pass on
    # only those it takes (absolute_time, ...).
    accepted = inspect.signature(CsvResultWriter).parameters
    return CsvResultWriter(path, joint_names, quantities=quantities, extra=extra, wrenches=wrenches,
                           **{k: v for k, v in format_options.items() if k in accepted})


def is_stream(path) -> bool:
    """``-`` (standard input) or an existing path that is neither a regular file nor a folder: a
    FIFO, ``/dev/stdin``, a character device."""
    if str(path) == "-":
        return True
    p = Path(str(path))
    return p.exists() and not p.is_file() and not p.is_dir()


def stream_name(path) -> str:
    return "standard input" if str(path) == "-" else str(path)


def _read_stream(path, **options) -> Iterator[Trajectory]:
    """A trajectory from a stream, copied to a temporary file first (in 1 MiB blocks: memory stays
    bounded) because the readers read a file more than once (an MCAP's index at its end; a CSV's
    header, then its rows, and on a bad cell the row it is on). ``-``: CSV; a named stream's format
    is its extension, CSV without one. Errors name the stream, not the copy."""
    import os
    import shutil
    import sys
    import tempfile

    name = stream_name(path)
    suffix = ".mcap" if str(path).lower().endswith(".mcap") else ".csv"
    handle, copy = tempfile.mkstemp(prefix="rnecli-stdin-", suffix=suffix)
    try:
        with os.fdopen(handle, "wb") as out:
            if str(path) == "-":
                shutil.copyfileobj(sys.stdin.buffer, out, 1 << 20)
            else:
                with open(str(path), "rb") as source:
                    shutil.copyfileobj(source, out, 1 << 20)
    except OSError as error:
        os.unlink(copy)
        raise InputError(name, None, f"cannot read: {error.strerror}") from None
    except BaseException:
        os.unlink(copy)
        raise

    def chunks():
        try:
            for chunk in read_trajectory_chunks(copy, **options):
                yield chunk.replace(source=name) if chunk.source == copy else chunk
        except InputError as error:
            if error.source == copy:
                raise InputError(name, error.location, error.message) from None
            raise
        finally:
            os.unlink(copy)
    return chunks()
