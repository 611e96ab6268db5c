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
from typing import IO, TYPE_CHECKING, Iterator

import numpy as np

from ..defaults import CHUNK_SAMPLES
from ..errors import InputError
from ..trajectory import BASE_FIELDS, Trajectory, check_finite, check_time
from .atomic import AtomicOutput

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor

QUANTITIES = ("position", "velocity", "acceleration", "effort")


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


#: A floating base's input columns: ``base/<field>/<axis>`` (docs/method.md, "A floating base").
BASE_COLUMNS = {"position": "xyz", "orientation": "xyzw", "linear_velocity": "xyz", "angular_velocity": "xyz",
                "linear_acceleration": "xyz", "angular_acceleration": "xyz"}


def parse_base_and_load_columns(columns, source):
    """The floating base's and the time-varying loads' columns of a header.

    Returns ``(base, loads)``: ``base`` {field: [column per axis]} for each complete ``base/<field>/…``
    group (see :data:`BASE_COLUMNS`); ``loads`` {link: [6 columns or None]}: ``wrench/<link>/force/x|y|z``
    then ``wrench/<link>/moment/x|y|z`` (a missing force or moment group is zero). A group with some of
    its axes only is an error naming the first one missing."""
    names = set(columns)
    base: dict[str, list[str]] = {}
    for field, axes in BASE_COLUMNS.items():
        group = [f"base/{field}/{axis}" for axis in axes]
        found = [c for c in group if c in names]
        if found and len(found) < len(group):
            missing = next(c for c in group if c not in names)
            raise InputError(source, "header", f"has '{found[0]}' but no '{missing}' (give every axis of "
                             f"base/{field}, or none)")
        if found:
            base[field] = group
    if base and not ("position" in base and "orientation" in base):
        what = "base/position/x|y|z" if "position" not in base else "base/orientation/x|y|z|w"
        raise InputError(source, "header", f"has base/ columns but not {what} (a floating base needs its pose)")
    loads: dict[str, list] = {}
    for name in columns:
        parts = name.split("/")
        if len(parts) < 4 or parts[0] != "wrench" or parts[-2] not in ("force", "moment"):
            continue
        link = "/".join(parts[1:-2])
        if link in loads:
            continue
        entry: list = []
        for kind in ("force", "moment"):
            group = [f"wrench/{link}/{kind}/{axis}" for axis in "xyz"]
            found = [c for c in group if c in names]
            if found and len(found) < 3:
                missing = next(c for c in group if c not in names)
                raise InputError(source, "header", f"has '{found[0]}' but no '{missing}' (give x, y and z)")
            entry += group if found else [None] * 3
        loads[link] = entry
    return base, loads


def _base_and_load_series(batch, base, loads, source, first_row) -> dict:
    """This batch's floating-base and load series (the orientation checked and normalised, 3.62)."""
    from .. import rotations

    series: dict = {}
    rows = batch.num_rows
    for field, group in base.items():
        values = np.column_stack([_batch_column(batch, c, source, first_row) for c in group])
        check_finite(values, group, source, None, first_row=first_row)
        if field == "orientation":
            values, deviation = rotations.normalised(values)
            worst = int(np.argmax(deviation))
            if deviation[worst] > rotations.UNIT_ERROR:
                raise InputError(source, f"row {first_row + worst}, columns 'base/orientation/x|y|z|w'",
                                 f"expected a unit quaternion, got norm {1.0 + float(deviation[worst]):.6g} "
                                 f"(beyond 1 ± {rotations.UNIT_ERROR:g})")
            series["quaternion_deviation"] = np.full(rows, float(deviation[worst]))
        series[f"base_{field}"] = values
    for link, group in loads.items():
        values = np.zeros((rows, 6))
        for k, column in enumerate(group):
            if column is not None:
                values[:, k] = _batch_column(batch, column, source, first_row)
        check_finite(values, [c or "" for c in group], source, None, first_row=first_row)
        series[f"load:{link}"] = values
    return series


def _header_preview(columns, shown=5) -> str:
    """What the header holds, for an error message: the first columns, and a hint when the file
    is evidently not comma-separated (one column holding ';' or tabs)."""
    names = ", ".join(repr(c) for c in list(columns)[:shown])
    more = f" and {len(columns) - shown} more" if len(columns) > shown else ""
    text = f"{names}{more}" if columns else "no columns"
    if len(columns) == 1 and any(sep in columns[0] for sep in (";", "\t")):
        text += " (one column: the file must be comma-separated)"
    return text


def _first_bad_cell(path, column_names, first_data_line=2):
    """Slow path, on error only: the first (row, column, text) that is not a finite float."""
    with open(path, newline="", encoding="utf-8-sig") as handle:
        reader = pycsv.reader(handle)
        header = [h.strip() for h in next(reader)]
        wanted = [header.index(c) for c in column_names if c in header]
        for row_number, row in enumerate(reader, start=first_data_line):
            if len(row) != len(header):
                return row_number, None, f"expected {len(header)} fields, found {len(row)}"
            for k in wanted:
                try:
                    float(row[k])
                except ValueError:
                    return row_number, header[k], f"expected a number, got {row[k]!r}"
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
        bad = int(np.flatnonzero(np.asarray(values.is_null()))[0])
        raise InputError(source, f"row {first_row + bad}, column '{name}'",
                         "expected a finite number, got an empty or NaN cell")
    return values.to_numpy(zero_copy_only=False)


def read_csv_chunks(path, *, chunk_rows: int = CHUNK_SAMPLES, require_time: bool = True,
                    joint_names=None) -> Iterator[Trajectory]:
    """Yield the trajectory in a CSV file as consecutive :class:`Trajectory` chunks.

    Every chunk has ``chunk_rows`` samples, the last one possibly fewer. Memory is bounded by the
    chunk size (and pyarrow's parse block), not by the file's length.
    Checks as it goes: every used value finite, time strictly increasing (across chunks too).
    With ``require_time=False`` (waypoints, e.g. a path to retime) any time column is ignored and
    ``time`` is the row index.
    ``joint_names``: the joints wanted (e.g. the model's); columns of other joints are neither
    parsed nor checked, so a file may carry any extra column (text included). Every joint of the
    file is listed in ``metadata["file_joints"]`` of each chunk.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    source = str(path)
    header = read_header(path)
    time_column, layout = parse_header(header, source, require_time=require_time)
    file_joints = tuple(layout["position"])
    if joint_names is not None:
        wanted = set(joint_names)
        layout = {q: {j: c for j, c in columns.items() if j in wanted} for q, columns in layout.items()}
    joints = tuple(layout["position"])
    used = ([time_column] if time_column else []) + [c for q in QUANTITIES for c in layout[q].values()]
    base, loads = parse_base_and_load_columns(header, source)
    used += [c for group in base.values() for c in group] + [c for g in loads.values() for c in g if c]
    present = {q: all(j in layout[q] for j in joints) and bool(layout[q]) for q in QUANTITIES[1:]}
    for quantity in QUANTITIES[1:]:
        if layout[quantity] and not present[quantity]:
            missing = [j for j in joints if j not in layout[quantity]]
            raise InputError(source, "header", f"has {quantity} columns but none for joint '{missing[0]}' "
                             f"(give {quantity}/<joint> for every joint, or for none)")
    convert = pacsv.ConvertOptions(column_types={c: pa.float64() for c in used}, include_columns=used,
                                   strings_can_be_null=False, quoted_strings_can_be_null=False)
    block_size = min(max(1 << 16, chunk_rows * 20 * len(used)), 1 << 26)  # bytes: about a chunk
    parse = pacsv.ParseOptions(newlines_in_values=False)
    options = pacsv.ReadOptions(column_names=header, use_threads=True, block_size=block_size + 1)

    def batches():
        """The file's data rows as record batches, parsed one block of lines at a time. (pyarrow's
        own streaming reader reads ahead without bound when the consumer is slower than the disk:
        its memory grew with the file's length.)"""
        with open(path, "rb") as handle:
            handle.readline()  # the header, parsed above
            leftover = b""
            while True:
                data = handle.read(block_size)
                if data:
                    data = leftover + data
                    cut = data.rfind(b"\n") + 1
                    if cut == 0:  # one very long line: read on
                        leftover = data
                        continue
                    block, leftover = data[:cut], data[cut:]
                elif leftover.strip():
                    block, leftover = leftover, b""
                else:
                    return
                try:
                    table = pacsv.read_csv(pa.py_buffer(block), read_options=options, parse_options=parse,
                                           convert_options=convert)
                except (pa.ArrowInvalid, pa.ArrowKeyError) as error:
                    raise _conversion_error(path, used, error) from None
                yield from table.to_batches()

    first_row = 2  # the first data row's line number (the header is line 1)
    last_time = None
    carry = None  # rows read but not yet yielded: chunks are exactly ``chunk_rows`` long (the last may be shorter)
    for batch in batches():
        rows = batch.num_rows
        if rows == 0:
            continue
        if time_column:
            time = _batch_column(batch, time_column, source, first_row)
            check_time(time, source, first_row=first_row, column=time_column)
            if last_time is not None and not time[0] > last_time:
                raise InputError(source, f"row {first_row}, column '{time_column}'", "expected strictly increasing "
                                 f"time, got {float(time[0])!r} after {float(last_time)!r}")
            last_time = time[-1]
        else:
            time = np.arange(first_row - 2, first_row - 2 + rows, dtype=float)
        series = {"time": time}
        for quantity in QUANTITIES:
            if quantity == "position" or present[quantity]:
                values = np.empty((rows, len(joints)))  # (T, 0) when the file has none of the joints wanted
                for k, joint in enumerate(joints):
                    values[:, k] = _batch_column(batch, layout[quantity][joint], source, first_row)
                check_finite(values, [layout[quantity][j] for j in joints], source, None, first_row=first_row)
                series[quantity] = values
        if base or loads:
            series.update(_base_and_load_series(batch, base, loads, source, first_row))
        first_row += rows
        if carry is not None:
            series = {key: np.concatenate([carry[key], value]) for key, value in series.items()}
            carry = None
        available = series["time"].shape[0]
        start = 0
        while available - start >= chunk_rows:
            yield _trajectory_chunk(series, start, start + chunk_rows, joints, source, file_joints)
            start += chunk_rows
        if start < available:
            carry = {key: value[start:] for key, value in series.items()}
    if carry is not None:
        yield _trajectory_chunk(carry, 0, carry["time"].shape[0], joints, source, file_joints)


def _trajectory_chunk(series, start, stop, joints, source, file_joints) -> Trajectory:
    def cut(name):
        values = series.get(name)
        return None if values is None else values[start:stop]
    metadata: dict = {"file_joints": file_joints}
    deviation = cut("quaternion_deviation")
    if deviation is not None and deviation.size:
        metadata["quaternion_deviation"] = float(deviation.max())  # |‖q‖ − 1| normalised away: warned about
    return Trajectory(time=cut("time"), joint_names=joints, position=cut("position"), velocity=cut("velocity"),
                      acceleration=cut("acceleration"), effort=cut("effort"), source=source,
                      metadata=metadata, **{name: cut(name) for name in BASE_FIELDS},
                      loads={key[5:]: value[start:stop] for key, value in series.items() if key.startswith("load:")})


def _conversion_error(path, used, error) -> InputError:
    found = _first_bad_cell(path, used)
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
        self.threads = max(1, int(threads))
        self._output = AtomicOutput(path)
        self._handle: IO[bytes] | None = None  # from __enter__
        self._pool: ThreadPoolExecutor | None = None  # the formatting threads, from __enter__
        self.rows = 0

    def __enter__(self):
        import collections
        from concurrent.futures import ThreadPoolExecutor

        import pyarrow as pa
        import pyarrow.csv as pacsv

        self._handle = self._output.__enter__()
        self._schema = pa.schema([(c, pa.float64()) for c in self.columns])
        self._options = pacsv.WriteOptions(include_header=False, quoting_style="none", batch_size=8192)
        header = pa.BufferOutputStream()
        pacsv.write_csv(self._schema.empty_table(), header, pacsv.WriteOptions(
            include_header=True, quoting_style="none", quoting_header="none"))
        self._handle.write(header.getvalue())
        # Formatting doubles is most of a CSV job's time; pyarrow does it without the GIL, so
        # ``threads`` background threads format chunks into text while the caller reads and
        # computes the next ones; the texts are written in order. At most ``threads`` + 1 chunks are
        # in flight, so memory stays bounded whatever the file's length.
        self._pool = ThreadPoolExecutor(self.threads, thread_name_prefix="rnecli-csv-writer")
        self._pending = collections.deque()
        return self

    def _format(self, batch):
        import pyarrow as pa
        import pyarrow.csv as pacsv

        sink = pa.BufferOutputStream()
        pacsv.write_csv(batch, sink, self._options)
        return sink.getvalue()

    def write(self, chunk) -> None:
        import pyarrow as pa

        time = chunk["time"]
        if self.absolute_time and chunk.get("time_ns") is not None:
            time = np.asarray(chunk["time_ns"]) / 1e9
        arrays = [np.ascontiguousarray(time, dtype=float)]
        for quantity in self.quantities + self.extra:
            values = chunk[quantity]
            arrays += [np.ascontiguousarray(values[:, j]) for j in range(values.shape[1])]
        if self.wrenches:
            for kind in ("force", "moment"):
                values = chunk[kind]
                arrays += [np.ascontiguousarray(values[:, j, k]) for j in range(values.shape[1]) for k in range(3)]
        arrays += [np.ascontiguousarray(chunk[name], dtype=float) for name in self.scalars]
        batch = pa.RecordBatch.from_arrays(arrays, schema=self._schema)
        if self._pool is None:
            raise RuntimeError("CsvResultWriter.write() outside its with block")
        self._pending.append(self._pool.submit(self._format, batch))
        while len(self._pending) > self.threads:
            self._write_oldest()
        self.rows += arrays[0].shape[0]

    def _write_oldest(self) -> None:
        text = self._pending.popleft().result()  # re-raises a formatting error in the caller's thread
        assert self._handle is not None  # set by __enter__, like the pending texts
        self._handle.write(text)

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
                    for future in self._pending:
                        future.cancel()
                    self._pool.shutdown(wait=True)
        finally:
            self._output.__exit__(exc_type, exc, tb)
        return False
