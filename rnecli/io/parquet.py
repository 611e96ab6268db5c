"""Parquet and Arrow IPC (Feather v2) trajectories in, results out: the CSV columns, columnar.

The same column names as CSV (:mod:`rnecli.io.csv`): input ``time`` (s), ``position/<joint>`` or a
bare ``<joint>``, optional ``velocity/…``, ``acceleration/…``, ``effort/…``, a floating base's
``base/…`` and the loads' ``wrench/<link>/…`` (any numeric type, read as float64; other columns are
not read); output ``time``, ``position/…`` … ``effort/…``,
extra series, ``force|moment/<joint>/x|y|z``, all float64, so values round-trip bit for bit (no
text in between). By extension: ``.parquet``; ``.feather`` or ``.arrow`` (Arrow IPC file format;
an IPC *stream* is read too).

Streaming: a Parquet file is read a row group's batches at a time (``iter_batches``), an IPC file
a record batch at a time (memory-mapped), and results are written one row group / record batch
per result chunk, so memory is bounded by the chunk size whatever the file's length.

Metadata: what the run used (the content of a CSV result's ``.meta.json``) is in the file
itself, as the schema's key-value metadata ``rnecli`` (JSON); no sidecar is written (a columnar
file carries its own metadata, as MCAP does): ``pyarrow.parquet.read_schema(path).metadata[b"rnecli"]``.
Units: SI, radians, as everywhere.
"""

from __future__ import annotations

import collections
import json
from pathlib import Path
from typing import Iterator

import numpy as np

from ..defaults import CHUNK_SAMPLES
from ..errors import InputError
from ..trajectory import Trajectory
from .atomic import AtomicOutput
from .csv import float64_array, float64_view, joint_layout, result_arrays, result_columns
from .table import (QUANTITIES, base_and_load_fields, base_and_load_series, check_increasing, joint_series,
                    parse_base_and_load_columns, prefetched, rechunked)

PARQUET_SUFFIXES = (".parquet",)
ARROW_SUFFIXES = (".feather", ".arrow")
COLUMNAR_SUFFIXES = PARQUET_SUFFIXES + ARROW_SUFFIXES
METADATA_KEY = b"rnecli"


def _is_parquet(path) -> bool:
    return Path(str(path)).suffix.lower() in PARQUET_SUFFIXES


class _Source:
    """An open Parquet or IPC file: its schema and its record batches of the columns asked for."""

    def __init__(self, path):
        import pyarrow as pa

        self.path = str(path)
        try:
            if _is_parquet(path):
                import pyarrow.parquet as pq

                self._parquet = pq.ParquetFile(self.path, memory_map=True)
                self.schema = self._parquet.schema_arrow
            else:
                self._parquet = None
                source = pa.memory_map(self.path, "r")
                try:
                    self._ipc = pa.ipc.open_file(source)
                except pa.ArrowInvalid:  # not the file format: maybe an IPC stream
                    source.seek(0)
                    self._ipc = pa.ipc.open_stream(source)
                self.schema = self._ipc.schema
        except (pa.ArrowInvalid, OSError) as error:
            kind = "Parquet" if _is_parquet(path) else "Arrow IPC (Feather)"
            raise InputError(self.path, None, f"not a readable {kind} file ({error})") from None

    def rows(self) -> int | None:
        """The file's row count when its footer says (Parquet, IPC file), else None (an IPC stream)."""
        if self._parquet is not None:
            return self._parquet.metadata.num_rows
        if hasattr(self._ipc, "num_record_batches"):
            return sum(self._ipc.get_batch(i).num_rows for i in range(self._ipc.num_record_batches))
        return None

    def batches(self, columns: list[str], rows: int):
        if self._parquet is not None:
            yield from self._parquet.iter_batches(batch_size=max(rows, 1), columns=columns)
            return
        reader = self._ipc
        if hasattr(reader, "num_record_batches"):
            for i in range(reader.num_record_batches):
                yield reader.get_batch(i).select(columns)
        else:
            for batch in reader:
                yield batch.select(columns)


def _float_column(batch, name: str, source: str, first_row: int) -> np.ndarray:
    """Column ``name`` as float64; a null is an error naming its row (1 = the first data row)."""
    import pyarrow as pa

    values = batch.column(name)
    if values.null_count:
        bad = int(np.flatnonzero(np.asarray(values.is_null()))[0])
        raise InputError(source, f"row {first_row + bad}, column '{name}'", "expected a finite number, got a null")
    if values.type != pa.float64():  # integers, float32/16: converted by pyarrow (as numpy would)
        # (Imported only here: pyarrow.compute makes ~300 wrappers at import, ~65 ms a run, in the
        # reader's thread and under the GIL, for the float64 columns that need no conversion.)
        import pyarrow.compute as pc

        values = pc.cast(values, pa.float64())
    # A view of the column's buffer, not to_numpy: that imports pandas when it is installed (0.5 s).
    return float64_view(values)


def read_columnar_chunks(path, *, chunk_rows: int = CHUNK_SAMPLES, require_time: bool = True,
                         joint_names=None, **_ignored) -> Iterator[Trajectory]:
    """Yield the trajectory in a Parquet/Feather file as :class:`Trajectory` chunks of exactly
    ``chunk_rows`` samples (the last one fewer), with the CSV reader's checks: every used value
    finite, time strictly increasing across the file. ``require_time=False``: a path of waypoints
    (any time column ignored, ``time`` = row index). ``joint_names``: the joints wanted (other
    joints' columns are not read). Rows are numbered from 1, the first data row."""
    import pyarrow as pa

    source = _Source(path)
    name = source.path
    header = list(source.schema.names)
    time_column, layout, file_joints, joints, present = joint_layout(header, name, require_time=require_time,
                                                                     joint_names=joint_names)
    used = ([time_column] if time_column else []) + [layout[q][j] for q in QUANTITIES
                                                     if q == "position" or present[q] for j in joints]
    # A floating base's and the loads' columns: the CSV reader's parsing (io/table.py), the same checks.
    base, loads = parse_base_and_load_columns(header, name)
    used += [c for group in base.values() for c in group] + [c for g in loads.values() for c in g if c]
    for column in used:
        kind = source.schema.field(column).type
        if not (pa.types.is_floating(kind) or pa.types.is_integer(kind)):
            raise InputError(name, f"column '{column}'", f"expected numbers (float or integer), found type {kind}")
    def blocks_series():
        first_row, last_time = 1, None  # rows numbered from 1, the first data row
        for batch in source.batches(used, chunk_rows):
            rows = batch.num_rows
            if rows == 0:
                continue

            def column(key, first, batch=batch):
                return _float_column(batch, key, name, first)
            if time_column:
                time = column(time_column, first_row)
                last_time = check_increasing(time, last_time, name, first_row, time_column)
            else:
                time = np.arange(first_row - 1, first_row - 1 + rows, dtype=float)
            series = {"time": time, **joint_series(column, rows, joints, layout, present, name, first_row)}
            if base or loads:
                series.update(base_and_load_series(column, rows, base, loads, name, first_row))
            yield series
            first_row += rows

    # More than one chunk's worth: decoded and cut into chunks a chunk ahead, on a thread of its own
    # (see prefetched; the CSV reader's note on why the cutting is there too).
    rows = source.rows()
    series_chunks = rechunked(blocks_series(), chunk_rows)
    if rows is None or rows > chunk_rows:
        series_chunks = prefetched(series_chunks)
    for series in series_chunks:
        yield _chunk(series, 0, len(series["time"]), joints, name, file_joints)


def _chunk(series, start, stop, joints, source, file_joints) -> Trajectory:
    def cut(key):
        values = series.get(key)
        return None if values is None else values[start:stop]
    fields, metadata = base_and_load_fields(series, start, stop)  # a floating base's and the loads' series
    return Trajectory(time=cut("time"), joint_names=joints, position=cut("position"), velocity=cut("velocity"),
                      acceleration=cut("acceleration"), effort=cut("effort"), source=source,
                      metadata={"file_joints": file_joints, **metadata}, **fields)


def read_metadata(path) -> dict | None:
    """The ``rnecli`` metadata a result file carries (None when it has none)."""
    metadata = _Source(path).schema.metadata or {}
    return json.loads(metadata[METADATA_KEY]) if METADATA_KEY in metadata else None


class ColumnarResultWriter:
    """Write result chunks to a Parquet or Feather file atomically (same interface as
    ``CsvResultWriter``): the CSV's columns, float64, one row group / record batch per chunk,
    the run's ``metadata`` as the schema's ``rnecli`` key-value metadata (JSON).
    ``absolute_time``: ``time`` = the chunks' ``time_ns`` / 10⁹ when they have it (MCAP input)."""

    def __init__(self, path, joint_names, *, quantities=("position", "velocity", "acceleration", "effort"),
                 extra=(), wrenches=False, metadata=None, absolute_time: bool = False, compression: str | None = None,
                 scalars=(), **_ignored):
        if str(path) == "-":
            raise InputError("-", None, "Parquet/Feather output cannot go to standard output (give a file name)")
        self.path = path
        self.joint_names = tuple(joint_names)
        self.quantities = tuple(quantities)
        self.extra = tuple(extra)
        self.wrenches = wrenches
        self.metadata = dict(metadata or {})
        self.absolute_time = absolute_time
        self.parquet = _is_parquet(path)
        # Uncompressed by default, both formats: measured float64 results compress by ~2 % (snappy:
        # 228 MB against 232 MB for a 1e6-sample result) while compressing took 20-80 % longer to
        # write and to read back; an uncompressed Feather file is also memory-mapped by its readers
        # without a copy. (``compression`` "snappy", "lz4", "zstd" … still chooses one.)
        self.compression = compression or "none"
        # Single columns after the per-joint ones, as in CSV: a floating base's base/force/x …, --centroidal's.
        self.scalars = tuple(scalars)
        self.columns = result_columns(self.joint_names, quantities=self.quantities, extra=self.extra,
                                      wrenches=wrenches, scalars=self.scalars)
        self._output = AtomicOutput(path)
        self._writer = None
        self._thread = None  # the writing thread (see write)
        self._pending: collections.deque = collections.deque()
        self.rows = 0

    def __enter__(self):
        import pyarrow as pa

        handle = self._output.__enter__()
        metadata = {METADATA_KEY: json.dumps(self.metadata).encode()} if self.metadata else None
        self._schema = pa.schema([(c, pa.float64()) for c in self.columns], metadata=metadata)
        try:
            if self.parquet:
                import pyarrow.parquet as pq

                # No dictionary encoding: measured float columns almost never repeat, and trying it
                # first made writing ~6× slower (pyarrow's default) for a larger file. Min/max
                # statistics for ``time`` only: a reader skips row groups by time (DuckDB, polars,
                # pyarrow filters), while the other columns' statistics were 60 % of the writer's own
                # time (0.24 of 0.39 s for a 1e6-sample result) and serve no such query.
                statistics = ["time"] if "time" in self.columns else False
                self._writer = pq.ParquetWriter(handle, self._schema, compression=self.compression,
                                                use_dictionary=False, write_statistics=statistics)
            else:
                options = pa.ipc.IpcWriteOptions(compression=None if self.compression == "none" else self.compression)
                self._writer = pa.ipc.new_file(handle, self._schema, options=options)
        except BaseException as error:
            self._output.__exit__(type(error), error, error.__traceback__)
            raise
        return self

    def write(self, chunk) -> None:
        assert self._writer is not None, "ColumnarResultWriter: use it in a with block"
        # Building the columns (one transposing copy per quantity), encoding and writing the row
        # group hold no GIL: a thread of its own does them, in order, while the caller computes the
        # next chunk (whose arrays are new: this chunk's are only read); at most two chunks wait.
        if self._thread is None:
            from concurrent.futures import ThreadPoolExecutor

            self._thread = ThreadPoolExecutor(1, thread_name_prefix="rnecli-columnar-writer")
        self._pending.append(self._thread.submit(self._write_chunk, chunk))
        while len(self._pending) > 2:
            self._pending.popleft().result()  # re-raises a writing error in the caller's thread
        self.rows += len(chunk["time"])

    def _write_chunk(self, chunk) -> None:
        import pyarrow as pa

        # Each column contiguous, handed to pyarrow without a copy (float64_array; pa.array would
        # copy a strided column, and import pandas).
        arrays = result_arrays(chunk, self.quantities + self.extra, wrenches=self.wrenches, scalars=self.scalars,
                               absolute_time=self.absolute_time)
        batch = pa.RecordBatch.from_arrays([float64_array(a) for a in arrays], schema=self._schema)
        assert self._writer is not None, "ColumnarResultWriter: use it in a with block"
        if self.parquet:
            self._writer.write_batch(batch, row_group_size=max(batch.num_rows, 1))
        else:
            self._writer.write_batch(batch)

    def __exit__(self, exc_type, exc, tb):
        try:
            try:
                while exc_type is None and self._pending:
                    self._pending.popleft().result()
            finally:
                for future in self._pending:
                    future.cancel()
                if self._thread is not None:
                    self._thread.shutdown(wait=True)
            if self._writer is not None:
                self._writer.close()
        except BaseException as error:
            self._output.__exit__(type(error), error, error.__traceback__)
            raise
        self._output.__exit__(exc_type, exc, tb)
        return False
