"""CSV trajectories in, CSV results out (pyarrow's CSV engine: several times faster than numpy's).

Input columns: ``time`` (s); positions as ``position/<joint>`` or a bare ``<joint>``; optional
``velocity/<joint>``, ``acceleration/<joint>``, ``effort/<joint>``. Any other column is ignored.

Output columns: ``time``, then ``position/…``, ``velocity/…``, ``acceleration/…``, ``effort/…``
per joint in model order, then any extra per-joint series (``<quantity>/<joint>``) and, with
wrenches, ``force/<joint>/x|y|z`` and ``moment/<joint>/x|y|z``. Doubles are written in their shortest
round-trip form, so reading the file back gives the same float64 values bit for bit.
"""

from __future__ import annotations

import csv as pycsv
import os
from typing import IO, TYPE_CHECKING, Iterator

import numpy as np

from ..columns import to_columns
from ..defaults import CHUNK_SAMPLES
from ..errors import InputError
from ..trajectory import BASE_FIELDS, Trajectory
from .atomic import AtomicOutput
# The floating base's and the loads' columns are parsed by io/table.py for every table format (names
# kept importable from here).
from .table import (BASE_COLUMNS, QUANTITIES, base_and_load_series, check_increasing, joint_series,  # noqa: F401
                    parse_base_and_load_columns, prefetched, rechunked)

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor



def parse_header(columns, source, *, require_time=True):
    """Map CSV header names to (quantity, joint). Returns (time column or None, {quantity: {joint: column}})."""
    time_column = None
    layout: dict[str, dict[str, str]] = {q: {} for q in QUANTITIES}
    seen = set()
    for name in columns:
        if name in seen:
            raise InputError(source, f"header, column '{name}'", "appears twice")
        seen.add(name)
        if name == "time":
            time_column = name
            continue
        if "/" in name:
            quantity, joint = name.split("/", 1)
            if quantity not in QUANTITIES or not joint or "/" in joint:
                continue  # not ours (e.g. an earlier run's force/<joint>/x): ignored
        else:
            quantity, joint = "position", name
        if joint in layout[quantity]:
            raise InputError(source, f"header, column '{name}'",
                             f"gives the {quantity} of joint '{joint}' a second time")
        layout[quantity][joint] = name
    if require_time and time_column is None:
        raise InputError(source, "header", f"expected a 'time' column (seconds); found {_header_preview(columns)}")
    if not require_time:
        time_column = None  # positions only (a path of waypoints): any time column is ignored, unchecked
    if not layout["position"]:
        raise InputError(source, "header", "expected position columns ('position/<joint>' or '<joint>')")
    return time_column, layout


def _header_preview(columns, shown=5) -> str:
    """What the header holds, for an error message: the first columns, and a hint when the file
    is evidently not comma-separated (one column holding ';' or tabs)."""
    names = ", ".join(repr(c) for c in list(columns)[:shown])
    more = f" and {len(columns) - shown} more" if len(columns) > shown else ""
    text = f"{names}{more}" if columns else "no columns"
    if len(columns) == 1 and any(sep in columns[0] for sep in (";", "\t")):
        text += " (one column: the file must be comma-separated)"
    return text


def _first_bad_cell(path, column_names, first_data_line=2, dialect=None):
    """Slow path, on error only: the first (row, column, text) that is not a finite float.
    ``dialect``: the file's :class:`~rnecli.io.csv_dialects.CsvDialect` (its names, its units row)."""
    import sys

    try:  # a field may be as long as a line (the module's default limit, 128 KiB, raised _csv.Error)
        pycsv.field_size_limit(sys.maxsize)
    except OverflowError:
        pycsv.field_size_limit(2**31 - 1)
    with open(path, newline="", encoding="utf-8-sig") as handle:
        reader = pycsv.reader(handle)
        header = [h.strip() for h in next(reader)]
        shown = list(header)  # the file's own names, in the message
        if dialect is not None:
            header = list(dialect.columns)
            for _ in range(dialect.skip_lines):
                next(reader, None)
            first_data_line += dialect.skip_lines
        wanted = [header.index(c) for c in column_names if c in header]
        for row_number, row in enumerate(reader, start=first_data_line):
            if len(row) != len(header):
                return row_number, None, f"expected {len(header)} fields, found {len(row)}"
            for k in wanted:
                try:
                    float(row[k])
                except ValueError:
                    return row_number, shown[k], f"expected a number, got {row[k]!r}"
    return None


def read_header(path) -> list[str]:
    source = str(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:  # a BOM (Excel) is not part of "time"
            header = next(pycsv.reader(handle), None)
    except OSError as error:
        raise InputError(source, None, f"cannot read: {error.strerror}") from None
    except UnicodeDecodeError:
        raise InputError(source, None, "not a text CSV file") from None
    if not header:
        raise InputError(source, None, "empty file (expected a header row)")
    return [h.strip() for h in header]


def _batch_column(batch, name: str, source, first_row: int) -> np.ndarray:
    """Column ``name`` of a parsed record batch as float64; an empty cell is an error naming its row."""
    values = batch.column(name)
    if values.null_count:
        bad = next(k for k, valid in enumerate(values.is_valid().to_pylist()) if not valid)
        raise InputError(source, f"row {first_row + bad}, column '{name}'",
                         "expected a finite number, got an empty or NaN cell")
    import pyarrow as pa  # (imported already by the reader that parsed the batch)

    if pa.types.is_int64(values.type):  # integer nanosecond stamps (see read_csv_chunks): exact, as int64
        return np.frombuffer(values.buffers()[1], dtype=np.int64, count=len(values), offset=8 * values.offset)
    return float64_view(values)


def float64_view(values) -> np.ndarray:
    """A pyarrow float64 array without nulls as a read-only numpy view of its data buffer. (Why not
    ``to_numpy``: pyarrow then imports pandas when it is installed, ~0.5 s of a small run.)"""
    return np.frombuffer(values.buffers()[1], dtype=np.float64, count=len(values), offset=8 * values.offset)


def float64_array(values: np.ndarray):
    """A contiguous float64 numpy array as a pyarrow array, zero-copy (``pa.array`` would import pandas)."""
    import pyarrow as pa

    return pa.Array.from_buffers(pa.float64(), values.shape[0], [None, pa.py_buffer(values)])


def joint_layout(header, source, *, require_time=True, joint_names=None):
    """A table's joint columns (:func:`parse_header`), kept to ``joint_names`` when given:
    ``(time column, layout, every joint of the file, the joints used, present)`` with ``present``
    {quantity: given for every joint used} for the derivatives. A derivative given for some joints
    only is an error naming the first joint without it (shared by the CSV and Parquet readers)."""
    time_column, layout = parse_header(header, source, require_time=require_time)
    file_joints = tuple(layout["position"])
    if joint_names is not None:
        wanted = set(joint_names)
        layout = {q: {j: c for j, c in columns.items() if j in wanted} for q, columns in layout.items()}
    joints = tuple(layout["position"])
    present = {q: all(j in layout[q] for j in joints) and bool(layout[q]) for q in QUANTITIES[1:]}
    for quantity in QUANTITIES[1:]:
        if layout[quantity] and not present[quantity]:
            missing = [j for j in joints if j not in layout[quantity]]
            raise InputError(source, "header", f"has {quantity} columns but none for joint '{missing[0]}' "
                             f"(give {quantity}/<joint> for every joint, or for none)")
    return time_column, layout, file_joints, joints, present


def read_csv_chunks(path, *, chunk_rows: int = CHUNK_SAMPLES, require_time: bool = True,
                    joint_names=None, time_unit: str | None = None) -> Iterator[Trajectory]:
    """Yield the trajectory in a CSV file as consecutive :class:`Trajectory` chunks.

    Every chunk has ``chunk_rows`` samples, the last one possibly fewer. Memory is bounded by the
    chunk size (and pyarrow's parse block), not by the file's length.
    Checks as it goes: every used value finite, time strictly increasing (across chunks too).
    With ``require_time=False`` (waypoints, e.g. a path to retime) any time column is ignored and
    ``time`` is the row index.
    ``joint_names``: the joints wanted (e.g. the model's); columns of other joints are neither
    parsed nor checked, so a file may carry any extra column (text included). Every joint of the
    file is listed in ``metadata["file_joints"]`` of each chunk.
    Other tools' headers (PlotJuggler's, a ``Time`` column, a units row, time in ms/µs/ns with
    ``time_unit``) are read through :func:`rnecli.io.csv_dialects.interpret_csv`; what it made of
    the header is ``metadata["csv_dialect"]``.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    source = str(path)
    from .csv_dialects import interpret_csv

    # Other tools' exports: their header mapped onto rnecli's names once, before any number is parsed.
    dialect = interpret_csv(path, read_header(path), time_unit=time_unit, require_time=require_time)
    header = list(dialect.columns)
    time_column, layout, file_joints, joints, present = joint_layout(header, source, require_time=require_time,
                                                                     joint_names=joint_names)
    used = ([time_column] if time_column else []) + [c for q in QUANTITIES for c in layout[q].values()]
    base, loads = parse_base_and_load_columns(header, source)
    used += [c for group in base.values() for c in group] + [c for g in loads.values() for c in g if c]
    column_types = {c: pa.float64() for c in used}
    # Nanosecond stamps are parsed as int64: float64 keeps only 256 ns of an epoch stamp, too coarse for
    # the derivatives of a kHz log. time is then seconds since the first sample, time_ns the stamps.
    integer_ns = bool(time_column) and dialect.time_unit == "ns" and dialect.integer_time
    if integer_ns:
        column_types[time_column] = pa.int64()
    convert = pacsv.ConvertOptions(column_types=column_types, include_columns=used,
                                   strings_can_be_null=False, quoted_strings_can_be_null=False)
    block_size = min(max(1 << 16, chunk_rows * 20 * len(used)), 1 << 26)  # bytes: about a chunk
    parse = pacsv.ParseOptions(newlines_in_values=False)
    # Under an address-space limit, one parsing thread: pyarrow's threaded parser holds several
    # sub-blocks at once, and it aborts the process when one of their buffers cannot be allocated
    # (an ARROW_CHECK in its CSV block parser: no error to report), so the less at once the better.
    from ..resources import address_space_headroom

    threads = address_space_headroom() is None
    options = pacsv.ReadOptions(column_names=header, use_threads=threads, block_size=block_size + 1)

    # polars parses every used column as float64: not for integer nanosecond stamps (kept int64, exact).
    engine = _polars_parser(header, used) if _use_polars(path) and not integer_ns else None

    def blocks():
        """The file's data rows, one block of whole lines (about ``block_size`` bytes) at a time.
        (pyarrow's own streaming reader reads ahead without bound when the consumer is slower than
        the disk: its memory grew with the file's length.) A line longer than a block is read whole,
        however long: memory then grows to that line's length, never beyond."""
        with open(path, "rb") as handle:
            for _ in range(1 + dialect.skip_lines):
                handle.readline()  # the header, parsed above (and a units row under it)
            leftover = b""
            while True:
                data = handle.read(block_size)
                long_line = False
                if data:
                    cut = data.rfind(b"\n") + 1
                    if cut == 0:  # a line longer than a block: gather its parts (no quadratic copying)
                        parts = [leftover, data]
                        while cut == 0 and data:
                            data = handle.read(block_size)
                            parts.append(data)
                            cut = data.rfind(b"\n") + 1
                        data = b"".join(parts)
                        cut = data.rfind(b"\n") + 1 or len(data)
                        long_line = True
                        block, leftover = data[:cut], data[cut:]
                    else:  # one copy of the block (a concatenation, then a slice, were two)
                        block, leftover = b"".join((leftover, memoryview(data)[:cut])), data[cut:]
                elif leftover.strip():
                    block, leftover = leftover, b""
                else:
                    return
                yield block, long_line

    def parsed():
        """(rows, column) per parsed unit of a block; ``column(name, first_row)`` is a float64 array
        (an empty cell is an error naming its row)."""
        for block, long_line in blocks():
            columns = engine(block) if engine is not None else None
            if columns is not None:
                yield len(columns[used[0]]), lambda name, first_row, columns=columns: columns[name]
                continue
            # pyarrow: the reference behaviour, and every message about a bad cell.
            read_options = options
            if long_line:  # a line longer than pyarrow's block would "straddle" two: make the block hold it
                read_options = pacsv.ReadOptions(column_names=header, use_threads=threads, block_size=len(block) + 1)
            try:
                table = pacsv.read_csv(pa.py_buffer(block), read_options=read_options, parse_options=parse,
                                       convert_options=convert)
            except (pa.ArrowInvalid, pa.ArrowKeyError) as error:
                raise _conversion_error(path, used, error, dialect) from None
            for batch in table.to_batches():
                yield batch.num_rows, lambda name, first_row, batch=batch: _batch_column(batch, name, source, first_row)

    def blocks_series():
        """Each parsed block's series (time, the joints' quantities, base and loads), checked."""
        first_row = 2 + dialect.skip_lines  # the first data row's line number (the header is line 1)
        time_origin = None  # integer_ns: the first stamp
        last_time = None
        for rows, column in parsed():
            if rows == 0:
                continue
            if time_column:
                time = column(time_column, first_row)
                if integer_ns:
                    stamps = time.astype(np.int64)
                    time_origin = int(stamps[0]) if time_origin is None else time_origin
                    time = (stamps - time_origin) / 1e9
                elif dialect.time_scale != 1.0:
                    time = time * dialect.time_scale  # --time-unit ms|us|ns: seconds from here on
                else:
                    time = time.copy()  # a writable array of its own
                last_time = check_increasing(time, last_time, source, first_row, time_column)
            else:
                time = np.arange(first_row - 2, first_row - 2 + rows, dtype=float)
            series = {"time": time}
            if integer_ns:
                series["time_ns"] = stamps
            series.update(joint_series(column, rows, joints, layout, present, source, first_row))
            if base or loads:
                series.update(base_and_load_series(column, rows, base, loads, source, first_row))
            first_row += rows
            yield series

    # A file of several blocks is parsed a chunk ahead, on a thread of its own (see prefetched), and
    # cut into chunks there too: the concatenation of a block's rest with the next block is a copy
    # of every column, which on the consuming thread waited on the dynamics (py-spy of a 1e6-sample run).
    series_chunks = rechunked(blocks_series(), chunk_rows)
    if _file_size(path) > 2 * block_size:
        series_chunks = prefetched(series_chunks)
    for series in series_chunks:
        yield _trajectory_chunk(series, 0, series["time"].shape[0], joints, source, file_joints, dialect)


def _file_size(path) -> int:
    import os

    try:
        return os.path.getsize(path)
    except OSError:
        return 0


#: Files at least this large are parsed with polars when it is installed (several times faster than
#: pyarrow's CSV parser on numeric blocks); smaller ones with pyarrow alone, which a run imports
#: anyway for writing, so a small run does not pay for importing both.
POLARS_FROM_BYTES = 16 << 20


def _use_polars(path) -> bool:
    import os

    from ..resources import polars_fits

    if _POLARS_INHERITED:
        return False
    try:
        return os.path.getsize(path) >= POLARS_FROM_BYTES and polars_fits()  # (a tight `ulimit -v`: pyarrow)
    except OSError:
        return False


def _polars_parser(header, used):
    """A block parser with polars, or None when polars is not installed. It returns {column: float64
    array} only where its result is certain to be pyarrow's: the block has no quote character, every
    used cell parsed to a finite number, and every row has the header's field count (its last field
    is read too, and must be non-empty). Anything else returns None and the block goes to pyarrow,
    so a bad file gets exactly the same message either way. (Both parse decimal text to the
    correctly rounded double: the values are the same bits.)"""
    try:
        import polars as pl
    except ImportError:
        return None
    indices = sorted({header.index(c) for c in used} | {len(header) - 1})
    names = [header[k] for k in indices]
    last = header[-1]
    types = {name: (pl.Float64 if name in used else pl.String) for name in names}

    def parse(block: bytes):
        if b'"' in block:
            return None
        try:
            frame = pl.read_csv(block, has_header=False, new_columns=list(header), columns=indices,
                                schema_overrides=types)
        except Exception:  # noqa: BLE001 — whatever polars refuses, pyarrow reports precisely
            return None
        if frame.width != len(names) or any(count for count in frame.null_count().row(0)):
            return None
        if last not in used and frame[last].str.len_bytes().min() == 0:
            return None
        columns = {}
        for name in used:
            values = frame[name].to_numpy()
            if values.dtype != np.float64 or not np.isfinite(values).all():
                return None
            columns[name] = values
        return columns

    return parse


def _trajectory_chunk(series, start, stop, joints, source, file_joints, dialect=None) -> Trajectory:
    def cut(name):
        values = series.get(name)
        return None if values is None else values[start:stop]
    metadata: dict = {"file_joints": file_joints}
    deviation = cut("quaternion_deviation")
    if deviation is not None and deviation.size:
        metadata["quaternion_deviation"] = float(deviation.max())  # |‖q‖ − 1| normalised away: warned about
    return Trajectory(time=cut("time"), joint_names=joints, position=cut("position"), velocity=cut("velocity"),
                      acceleration=cut("acceleration"), effort=cut("effort"), time_ns=cut("time_ns"), source=source,
                      metadata={**metadata, "csv_dialect": dialect}, **{name: cut(name) for name in BASE_FIELDS},
                      loads={key[5:]: value[start:stop] for key, value in series.items() if key.startswith("load:")})


def _conversion_error(path, used, error, dialect=None) -> InputError:
    found = _first_bad_cell(path, used, dialect=dialect)
    if found is not None:
        row, column, message = found
        return InputError(str(path), f"row {row}" + (f", column '{column}'" if column else ""), message)
    return InputError(str(path), None, f"unreadable CSV ({error})")


def read_csv_trajectory(path, *, require_time: bool = True) -> Trajectory:
    """The whole CSV trajectory at once."""
    from ..trajectory import concatenate

    chunks = list(read_csv_chunks(path, require_time=require_time))
    if not chunks:
        raise InputError(str(path), None, "no data rows (expected at least one sample after the header)")
    return concatenate(chunks)


#: The fewest threads formatting CSV output (``--threads N`` asks for N).
FORMAT_THREADS = 2


def result_columns(joint_names, *, quantities, extra=(), wrenches=False, scalars=()) -> list[str]:
    """The output header: ``time``, per-joint quantities, extras, wrench components, then ``scalars``
    (single columns, e.g. a floating base's ``base/force/x``)."""
    columns = ["time"]
    for quantity in tuple(quantities) + tuple(extra):
        columns += [f"{quantity}/{j}" for j in joint_names]
    if wrenches:
        for kind in ("force", "moment"):
            columns += [f"{kind}/{j}/{axis}" for j in joint_names for axis in "xyz"]
    return columns + list(scalars)


class CsvResultWriter:
    """Write result chunks to a CSV file atomically (``-`` for standard output).

    Each chunk is a mapping of ``time`` (T,) and per-joint arrays (T, n) keyed by quantity, plus
    ``force``/``moment`` (T, n, 3) when wrenches are written, and a (T,) array per ``scalars`` column.
    """

    def __init__(self, path, joint_names, *, quantities=("position", "velocity", "acceleration", "effort"),
                 extra=(), wrenches=False, absolute_time=False, threads: int = 1, scalars=()):
        self.path = path
        self.absolute_time = absolute_time  # write time_ns / 1e9 (e.g. epoch seconds from MCAP) when chunks have it
        self.joint_names = tuple(joint_names)
        self.quantities = tuple(quantities)
        self.extra = tuple(extra)
        self.wrenches = wrenches
        self.scalars = tuple(scalars)
        self.columns = result_columns(self.joint_names, quantities=self.quantities, extra=self.extra,
                                      wrenches=wrenches, scalars=self.scalars)
        # At least two formatting threads: formatting doubles is the largest part of a CSV run, and
        # pyarrow formats without the GIL, so a second thread uses the second core while the main
        # one reads and computes (the output is the same for any number of threads).
        self.threads = max(FORMAT_THREADS, int(threads))
        self._output = AtomicOutput(path)
        self._handle: IO[bytes] | None = None  # from __enter__
        self._pool: ThreadPoolExecutor | None = None  # the formatting threads, from __enter__
        self.rows = 0

    def __enter__(self):
        import collections
        from concurrent.futures import ThreadPoolExecutor

        # float_column's compute functions are imported here, in the main thread, before any
        # formatting thread: their first import in a thread late in a run, under a memory limit
        # (`ulimit -v`), aborted the process (std::bad_alloc) instead of raising MemoryError (status 7).
        _compute_functions()
        import pyarrow.csv as pacsv

        header = header_line(self.columns)  # a bad name fails before the output is opened
        self._options = pacsv.WriteOptions(include_header=False, quoting_style="none", batch_size=8192)
        self._handle = self._output.__enter__()
        self._handle.write(header)
        # Formatting doubles is most of a CSV job's time; pyarrow does it without the GIL, so
        # ``threads`` background threads format chunks into text while the caller reads and
        # computes the next ones; the texts are written in order. At most ``threads`` + 1 chunks are
        # in flight, so memory stays bounded whatever the file's length.
        self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="rnecli-csv-writer")
        # Chunks for polars' writer (large ones) go to one thread of their own: polars formats a chunk
        # on every core by itself, so a second chunk formatted beside it gained no time, and each
        # thread's own malloc arena kept a chunk's columns (~+100 MB peak RSS at 1e6 samples).
        self._polars_pool = ThreadPoolExecutor(1, thread_name_prefix="rnecli-csv-polars")
        # The texts are written to the file by one more thread, in order: a write of tens of MB
        # (copying into the page cache, or waiting for a pipe's reader) holds no GIL, and the main
        # thread reads and computes meanwhile instead of waiting for it (~15 % of a CSV run).
        self._writer = ThreadPoolExecutor(1, thread_name_prefix="rnecli-csv-file")
        self._failed = False  # a chunk failed to format or write: the later ones are not written
        self._pending = collections.deque()
        return self

    def _format(self, chunk):
        """One chunk as CSV text: shortest round-trip doubles, with ``.0`` on those that would
        otherwise look like integers (see :func:`float_column`). In a formatting thread: the
        column copies, too, run beside the caller's computing (the chunk's arrays are only read)."""
        import pyarrow as pa
        import pyarrow.csv as pacsv

        polars_text = _polars_writer(len(self.columns) * len(chunk["time"]))
        if polars_text is not None:  # the same bytes, ~4× faster (see rnecli.io.csv_text)
            return polars_text(self._columns(chunk))
        arrays = self._columns(chunk)
        batch = pa.RecordBatch.from_arrays([float_column(a) for a in arrays], names=self.columns)
        sink = pa.BufferOutputStream()
        pacsv.write_csv(batch, sink, self._options)
        return sink.getvalue()

    def write(self, chunk) -> None:
        if self._pool is None:
            raise RuntimeError("CsvResultWriter.write() outside its with block")
        polars = _polars_wanted(len(self.columns) * len(chunk["time"]))
        formatted = (self._polars_pool if polars else self._pool).submit(self._format, chunk)
        self._pending.append(self._writer.submit(self._write_text, formatted))
        # polars: one chunk in its hands while the one before is written is as fast (it uses every
        # core), and holds a chunk's columns and text (~60–100 MB) less.
        while len(self._pending) > (1 if polars else self.threads):
            self._write_oldest()
        self.rows += len(chunk["time"])

    def _columns(self, chunk) -> list:
        """The chunk's output columns, each a contiguous float64 array."""
        arrays = result_arrays(chunk, self.quantities + self.extra, wrenches=self.wrenches, scalars=self.scalars,
                               absolute_time=self.absolute_time)
        if len(arrays) != len(self.columns):
            raise ValueError(f"CsvResultWriter: {len(arrays)} columns for a header of {len(self.columns)}")
        return arrays

    def _write_text(self, formatted) -> None:
        """In the file thread: the chunk's text, once formatted, to the file (chunks in order: one thread)."""
        if self._failed:
            return  # an earlier chunk failed: nothing after it is written (its error is raised in write/exit)
        try:
            text = formatted.result()
            assert self._handle is not None  # set by __enter__, like the pending texts
            for piece in (text if isinstance(text, list) else (text,)):  # polars' text comes in pieces
                self._handle.write(piece)
        except BaseException:
            self._failed = True
            raise

    def _write_oldest(self) -> None:
        self._pending.popleft().result()  # re-raises a formatting or writing error in the caller's thread

    def __exit__(self, exc_type, exc, tb):
        try:
            try:
                while exc_type is None and self._pending:
                    self._write_oldest()
            except BaseException as error:
                exc_type, exc, tb = type(error), error, error.__traceback__
                raise
            finally:
                if self._pool is not None:
                    self._failed = True  # (on error) the file thread writes nothing more
                    for future in self._pending:
                        future.cancel()
                    self._writer.shutdown(wait=True)
                    self._pool.shutdown(wait=True)
                    self._polars_pool.shutdown(wait=True)
        finally:
            self._output.__exit__(exc_type, exc, tb)
        return False


def result_arrays(chunk, quantities, *, wrenches=False, scalars=(), absolute_time=False) -> list:
    """A result chunk's columns in :func:`result_columns`' order, each a contiguous float64 array:
    time (``time_ns`` / 1e9 with ``absolute_time`` when the chunk has it), each (T, n) quantity's
    joints, the wrench components (joint-major, x y z) and the ``scalars`` columns. One transposing
    copy per quantity makes every column contiguous, so a writer hands each to pyarrow without a
    copy (shared by the CSV and the Parquet/Feather writers)."""
    time = chunk["time"]
    if absolute_time and chunk.get("time_ns") is not None:
        time = np.asarray(chunk["time_ns"]) / 1e9
    arrays = [np.ascontiguousarray(time, dtype=float)]
    for quantity in quantities:
        arrays += list(to_columns(chunk[quantity]))
    if wrenches:
        for kind in ("force", "moment"):
            values = np.asarray(chunk[kind], dtype=float)
            arrays += list(to_columns(values.reshape(values.shape[0], -1)))
    arrays += [np.ascontiguousarray(chunk[name], dtype=float) for name in scalars]
    return arrays


def float_column(values: np.ndarray):
    """A float64 column as pyarrow will write it: its shortest round-trip text, and ``.0`` after
    the numbers pyarrow writes like integers (``0``, ``-0``, ``2``; not ``1e+16``, which has its
    exponent). Why: readers that guess a column's type from its first rows (polars: 100 rows,
    DuckDB: 20 480) take a column of ``0`` for integers and then fail on, or silently round, the
    later values; every cell of a float column must look like a float. Columns without an integral
    value stay plain doubles (pyarrow formats them directly); the others become text, formatted
    by the same cast that pyarrow's CSV writer applies, so every other number is unchanged."""
    import pyarrow as pa

    array = float64_array(np.ascontiguousarray(values, dtype=np.float64))
    with np.errstate(invalid="ignore"):
        if not np.any(np.trunc(values) == values):  # nan and ±inf compare false or are skipped below
            return array
    # (No pyarrow scalar here, such as a ".0" argument: making one imports pandas.)
    call, cast_options, replace_options = _compute_functions()
    text = call("cast", [array], cast_options(pa.string()))
    return call("replace_substring_regex", [text], replace_options(r"^(-?[0-9]+)$", r"\1.0"))


def reference_text(values: np.ndarray):
    """The CSV text of each double of a float64 array as :class:`CsvResultWriter` writes it with
    pyarrow (:func:`float_column`), as a pyarrow string array."""
    import pyarrow as pa

    column = float_column(values)
    if column.type != pa.string():  # no integral value: pyarrow's own text, which its writer casts to
        call, cast_options, _ = _compute_functions()
        column = call("cast", [column], cast_options(pa.string()))
    return column


#: A result chunk of at least this many cells (rows × columns) is formatted by polars' writer
#: (:mod:`rnecli.io.csv_text`: the same bytes) when polars is installed: above it, polars' ~4× faster
#: formatting pays for its import (~0.15 s) within the chunk. When polars is imported already (the
#: reader parses files ≥ POLARS_FROM_BYTES with it), chunks of a 64th of that go to it too.
POLARS_WRITE_FROM_CELLS = 1 << 19


def _polars_writer(cells: int):
    """polars' formatter for a chunk of ``cells`` cells, or None for pyarrow's (small chunks, so a
    small run does not import polars; polars not installed or not agreeing with the reference)."""
    if not _polars_wanted(cells):
        return None
    from .csv_text import polars_formatter

    return polars_formatter(reference_text)


def _polars_wanted(cells: int) -> bool:
    """Whether a chunk of ``cells`` cells is for polars (see POLARS_WRITE_FROM_CELLS), without importing it."""
    import sys

    from ..resources import polars_fits

    if _POLARS_INHERITED:
        return False
    wanted = cells >= POLARS_WRITE_FROM_CELLS or ("polars" in sys.modules and cells >= POLARS_WRITE_FROM_CELLS // 64)
    return wanted and polars_fits()  # under a tight `ulimit -v`, pyarrow (the same bytes)


#: True in a process forked from one that had imported polars: polars' thread pool (native threads,
#: which ``threading.active_count()`` does not see, so a "single-threaded" parent may be forked) is not
#: safe after a fork: its locks may be copied held and the child hang at its first polars call. Such a
#: child reads and writes CSV with pyarrow alone (the same values and bytes, slower).
_POLARS_INHERITED = False


def _forked_child() -> None:
    import sys

    global _POLARS_INHERITED
    _POLARS_INHERITED = _POLARS_INHERITED or "polars" in sys.modules


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forked_child)


def _compute_functions():
    """pyarrow's ``call_function``, ``CastOptions`` and ``ReplaceSubstringOptions``. Why not
    ``import pyarrow.compute``: that module makes a Python wrapper for each of its ~300 functions
    at import, ~65 ms of every small run (issue 17's start-up budget); these three are the same
    objects, defined in its compiled core ``pyarrow._compute`` (``pyarrow.compute`` re-exports them),
    which imports in ~10 ms. The public module is the fallback should a pyarrow release move them."""
    try:
        from pyarrow._compute import CastOptions, ReplaceSubstringOptions, call_function
    except ImportError:  # pragma: no cover - a pyarrow that no longer has the compiled module's names
        from pyarrow.compute import CastOptions, ReplaceSubstringOptions, call_function
    return call_function, CastOptions, ReplaceSubstringOptions


def header_line(columns) -> bytes:
    """The CSV header, names unquoted (as pyarrow's ``quoting_header="none"`` writes it, without
    pyarrow: its ``write_csv`` of an empty table imports pandas). A name holding a comma, a quote
    or a line break cannot be written unquoted: that is bad input naming the column."""
    for name in columns:
        if any(c in name for c in ',"\r\n'):
            raise InputError(None, f"output column '{name}'", "a name with a comma, a quote or a line break "
                             "cannot be a CSV header")
    return (",".join(columns) + "\n").encode()
