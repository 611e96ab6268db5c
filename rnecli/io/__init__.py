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


#: MCAP reader options naming other topics: a floating base's Odometry, WrenchStamped loads.
AUXILIARY_OPTIONS = ("base_topic", "wrench_topics", "exerted_topics", "base_frame", "world_frame", "tolerance")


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
        # A floating base and measured loads from other topics (rnecli.io.mcap.auxiliary), if asked.
        auxiliary = {key: options.pop(key) for key in AUXILIARY_OPTIONS if key in options}
        chunks = read_mcap_chunks(path, joint_names=joint_names, hold=hold, **options)
        if any(auxiliary.get(key) for key in AUXILIARY_OPTIONS[:4]):
            from .mcap.auxiliary import attach_topics
            return attach_topics(chunks, path, **auxiliary)
        return chunks
    options = {key: value for key, value in options.items() if key not in AUXILIARY_OPTIONS}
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
