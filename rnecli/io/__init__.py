"""Trajectory readers and result writers, chosen by file extension.

Readers yield :class:`~rnecli.trajectory.Trajectory` chunks; writers take result chunks (a mapping
of ``time`` and per-joint arrays) and write atomically (temporary name, then rename).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..trajectory import Trajectory

TRAJECTORY_FORMATS: tuple[str, ...] = (".csv", ".mcap", ".db3", ".bag")
RESULT_FORMATS: tuple[str, ...] = (".csv", ".mcap")
# Columnar (rnecli.io.parquet): the CSV's columns in Parquet or Arrow IPC (Feather v2).
COLUMNAR_FORMATS = (".parquet", ".feather", ".arrow")
TRAJECTORY_FORMATS += COLUMNAR_FORMATS
RESULT_FORMATS += COLUMNAR_FORMATS
#: What :func:`trajectory_format` calls a rosbag2 folder (or its metadata.yaml).
ROSBAG2 = "rosbag2"
#: Trajectory formats that are logs of messages (topics, stamps): the MCAP reader's options apply.
MESSAGE_LOG_FORMATS = (".mcap", ".db3", ".bag", ROSBAG2)


def trajectory_format(path) -> str:
    """The trajectory format of ``path``: its extension (:data:`TRAJECTORY_FORMATS`), or
    :data:`ROSBAG2` for a rosbag2 folder or its ``metadata.yaml``."""
    p = Path(str(path))
    if p.is_dir() or p.name == "metadata.yaml":
        from .rosbag import bag_kind, open_bag

        if bag_kind(p) is None:
            open_bag(p)  # raises the error that says what was found and what to do
        return ROSBAG2
    suffix = p.suffix.lower()
    if suffix not in TRAJECTORY_FORMATS:
        raise InputError(str(path), None, f"unknown trajectory file type '{suffix}' "
                         f"(expected {', '.join(TRAJECTORY_FORMATS)}, or a rosbag2 folder)")
    return suffix


def is_message_log(path) -> bool:
    """Whether ``path`` names a log of messages (MCAP, a bag) rather than a table (CSV), by its name
    and, for a folder, by its ``metadata.yaml``; no file is read."""
    p = Path(str(path))
    if p.is_dir() or p.name == "metadata.yaml":
        return True
    return p.suffix.lower() in MESSAGE_LOG_FORMATS


def result_format(path) -> str:
    if str(path) == "-":
        return ".csv"
    suffix = Path(str(path)).suffix.lower()
    if suffix not in RESULT_FORMATS:
        raise InputError(str(path), None, f"unknown output file type '{suffix}' "
                         f"(expected {', '.join(RESULT_FORMATS)}, or - for CSV on standard output)")
    return suffix


#: MCAP reader options naming other topics: a floating base's Odometry, WrenchStamped loads.
AUXILIARY_OPTIONS = ("base_topic", "wrench_topics", "exerted_topics", "base_frame", "world_frame", "tolerance")


def read_trajectory_chunks(path, *, require_time: bool = True, joint_names=None, hold=(), **options
                           ) -> Iterator[Trajectory]:
    """The trajectory in ``path`` as consecutive chunks (format by extension).

    ``joint_names``: the joints wanted, e.g. the model's (CSV: other joints' columns are skipped
    unread; MCAP: matched by name in every message); ``hold``: those held at a default position
    (for per-message formats; CSV needs no hint); ``options`` go to the format's reader (CSV:
    ``chunk_rows``, ``time_unit``; MCAP and bags: ``topics``, ``time_source``, ``salvage``,
    ``reorder_window``, ``chunk_rows``). ``joint_map`` (any format): the file's joint name → the
    model's, for files whose names differ (``--map``); chunks carry the model's names.

    ``path`` may be ``-`` (standard input, CSV) or a stream that is no regular file (a FIFO,
    ``/dev/stdin``): see :func:`is_stream`."""
    if is_stream(path):
        return _read_stream(path, require_time=require_time, joint_names=joint_names, hold=hold, **options)
    joint_map = dict(options.pop("joint_map", None) or {})
    p = Path(str(path))
    if not (p.is_file() or p.is_dir()):
        raise InputError(str(path), None, "no such file")
    if joint_map:
        # Ask the reader for the file's names; rename its chunks to the model's.
        inverse = {model: name for name, model in joint_map.items()}
        file_names = None if joint_names is None else [inverse.get(n, n) for n in joint_names]
        chunks = read_trajectory_chunks(path, require_time=require_time, joint_names=file_names,
                                        hold=tuple(inverse.get(n, n) for n in hold), **options)
        return _renamed(chunks, joint_map)
    kind = trajectory_format(path)
    if kind in (".db3", ".bag", ROSBAG2):
        from .rosbag import read_bag_chunks

        auxiliary = {key: options.pop(key) for key in AUXILIARY_OPTIONS if key in options}
        chunks = read_bag_chunks(path, joint_names=joint_names, hold=hold, **options)
        if any(auxiliary.get(key) for key in AUXILIARY_OPTIONS[:4]):
            # The base and load topics as from MCAP (rnecli.io.mcap.auxiliary), on the bag's message log.
            from .mcap.auxiliary import attach_topics
            from .rosbag import open_bag

            return attach_topics(chunks, path, open_log=lambda: open_bag(path, salvage=bool(options.get("salvage"))),
                                 **auxiliary)
        return chunks
    if kind == ".mcap":
        from .mcap import read_mcap_chunks
        # A floating base and measured loads from other topics (rnecli.io.mcap.auxiliary), if asked.
        auxiliary = {key: options.pop(key) for key in AUXILIARY_OPTIONS if key in options}
        chunks = read_mcap_chunks(path, joint_names=joint_names, hold=hold, **options)
        if any(auxiliary.get(key) for key in AUXILIARY_OPTIONS[:4]):
            from .mcap.auxiliary import attach_topics
            return attach_topics(chunks, path, **auxiliary)
        return chunks
    options = {key: value for key, value in options.items() if key not in AUXILIARY_OPTIONS}
    if trajectory_format(path) in COLUMNAR_FORMATS:
        from .parquet import read_columnar_chunks
        return read_columnar_chunks(path, require_time=require_time, joint_names=joint_names, **options)
    from .csv import read_csv_chunks
    return _time_step_checked(read_csv_chunks(path, require_time=require_time, joint_names=joint_names,
                                              **options), require_time)


def _renamed(chunks, joint_map) -> Iterator[Trajectory]:
    """``chunks`` with their joints renamed by ``joint_map`` (file name → model name)."""
    for chunk in chunks:
        names = tuple(joint_map.get(n, n) for n in chunk.joint_names)
        if len(set(names)) != len(names):
            twice = next(n for n in names if names.count(n) > 1)
            raise InputError(chunk.source, "--map", f"two of the file's joints would both be '{twice}' "
                             f"({', '.join(o for o, n in zip(chunk.joint_names, names) if n == twice)})")
        yield chunk.replace(joint_names=names)


class CsvReadNotes:
    """What a CSV reader noticed about a file (reported as warnings at the end of a run, as the
    MCAP reader's :class:`~rnecli.io.mcap.ReadStats` are)."""

    def __init__(self, notes=()):
        self.notes = list(notes)

    def warnings(self) -> list[str]:
        return list(self.notes)


def _median(values) -> float:
    """``np.median`` of a 1-D float array (NaN if it holds one), computed the same way (the middle
    value, or the mean of the two middle ones, of a partition) without it: ``np.median``'s first
    call imports ``numpy.ma``, ~10 ms of every CSV run."""
    import numpy as np

    a = np.asarray(values, dtype=float).ravel()
    n = len(a)
    if n == 0 or np.isnan(a).any():
        return float("nan")
    k = n // 2
    if n % 2:
        return float(np.partition(a, k)[k])
    part = np.partition(a, [k - 1, k])
    return float((part[k - 1] + part[k]) / 2)


def _time_step_checked(chunks, require_time: bool) -> Iterator[Trajectory]:
    """CSV chunks, the first one's median time step checked for a time column that is evidently not
    in seconds (ms, µs, ns without --time-unit): a warning in ``metadata["read_stats"]``."""
    import numpy as np

    from .csv_dialects import time_step_warning

    first = True
    for chunk in chunks:
        if first:
            first = False
            notes = CsvReadNotes()
            dialect = chunk.metadata.get("csv_dialect")
            if dialect is not None:
                notes.notes += [n for n in dialect.notes if n.startswith("--time-unit")]
            if require_time and chunk.n_samples > 1:
                warning = time_step_warning(_median(np.diff(chunk.time)), dialect)
                if warning:
                    notes.notes.append(f"{chunk.source}: {warning}")
            chunk.metadata["read_stats"] = notes  # the metadata dict is shared by every chunk of the file
        yield chunk


def open_result_writer(path, joint_names, *, quantities, extra=(), wrenches=False, metadata=None, **format_options):
    """A context-managed writer for result chunks (format by extension, ``-`` = CSV to stdout).

    ``metadata``: the run's :class:`~rnecli.run.RunInfo` as a dict; ``format_options`` go to the
    format's own writer."""
    if result_format(path) == ".mcap":
        from .mcap import McapResultWriter
        return McapResultWriter(path, joint_names, quantities=quantities, extra=extra, wrenches=wrenches,
                                metadata=metadata, **format_options)
    import inspect

    if result_format(path) in COLUMNAR_FORMATS:
        from .parquet import ColumnarResultWriter
        accepted = inspect.signature(ColumnarResultWriter).parameters
        return ColumnarResultWriter(path, joint_names, quantities=quantities, extra=extra, wrenches=wrenches,
                                    metadata=metadata, **{k: v for k, v in format_options.items() if k in accepted})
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
