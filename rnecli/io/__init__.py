"""Trajectory readers and result writers, chosen by file extension.

Readers yield :class:`~rnecli.trajectory.Trajectory` chunks; writers take result chunks (a mapping
of ``time`` and per-joint arrays) and write atomically (temporary name, then rename).
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

from ..errors import InputError
from ..trajectory import Trajectory

TRAJECTORY_FORMATS: tuple[str, ...] = (".csv", ".mcap")
RESULT_FORMATS: tuple[str, ...] = (".csv", ".mcap")
# Columnar (rnecli.io.parquet): the CSV's columns in Parquet or Arrow IPC (Feather v2).
COLUMNAR_FORMATS = (".parquet", ".feather", ".arrow")
TRAJECTORY_FORMATS += COLUMNAR_FORMATS
RESULT_FORMATS += COLUMNAR_FORMATS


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
    ``chunk_rows``; MCAP: ``topics``, ``time_source``, ``salvage``, ``reorder_window``, ``chunk_rows``)."""
    if not Path(str(path)).is_file():
        raise InputError(str(path), None, "no such file")
    if trajectory_format(path) == ".mcap":
        from .mcap import read_mcap_chunks
        return read_mcap_chunks(path, joint_names=joint_names, hold=hold, **options)
    if trajectory_format(path) in COLUMNAR_FORMATS:
        from .parquet import read_columnar_chunks
        return read_columnar_chunks(path, require_time=require_time, joint_names=joint_names, **options)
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
