"""What the table readers (CSV, Parquet/Feather) share once a block of rows is parsed: the joints'
series of the block, checked; the time column's order across blocks; and re-cutting the blocks into
chunks of exactly ``chunk_rows`` samples. Units and frames are the trajectory's (see
:mod:`rnecli.trajectory`); ``column(name, first_row)`` is a block's parsed float64 column, and rows
are numbered as the format numbers them (its error messages name them). A floating base's
``base/<field>/<axis>`` columns and the time-varying loads' ``wrench/<link>/force|moment/x|y|z``
(docs/method.md, "A floating base") are found in a header and read from a block here too, so CSV
and Parquet/Feather files give the same trajectory bit for bit."""

from __future__ import annotations

from typing import Callable, Iterable, Iterator

import numpy as np

from ..columns import from_columns
from ..errors import InputError
from ..trajectory import BASE_FIELDS, check_finite, check_time

#: The per-joint quantities of a table's columns (``<quantity>/<joint>``), in output order.
QUANTITIES = ("position", "velocity", "acceleration", "effort")


def joint_series(column: Callable, rows: int, joints, layout, present, source, first_row: int) -> dict:
    """``{quantity: (rows, n)}`` of a block: positions, and each of velocity, acceleration and
    effort the file gives (``present``), every value checked finite."""
    series = {}
    for quantity in QUANTITIES:
        if quantity == "position" or present[quantity]:
            # (T, 0) when the file has none of the joints wanted
            values = from_columns([column(layout[quantity][joint], first_row) for joint in joints],
                                  np.empty((rows, len(joints))))
            check_finite(values, [layout[quantity][j] for j in joints], source, None, first_row=first_row)
            series[quantity] = values
    return series


def check_increasing(time: np.ndarray, last_time, source, first_row: int, column: str) -> float:
    """Check a block's times (finite, strictly increasing, and after the previous block's last
    time ``last_time``, None for the first block); returns this block's last time."""
    check_time(time, source, first_row=first_row, column=column)
    if last_time is not None and not time[0] > last_time:
        raise InputError(source, f"row {first_row}, column '{column}'", "expected strictly increasing "
                         f"time, got {float(time[0])!r} after {float(last_time)!r}")
    return time[-1]


def rechunked(blocks: Iterable[dict], chunk_rows: int) -> Iterator[dict]:
    """The blocks' series (dicts of arrays with the same first dimension) as consecutive dicts of
    exactly ``chunk_rows`` rows, the last one possibly fewer: chunk sizes do not depend on how the
    format split its rows."""
    carry = None  # rows read but not yet yielded
    for series in blocks:
        if carry is not None:
            series = {key: np.concatenate([carry[key], value]) for key, value in series.items()}
            carry = None
        available = series["time"].shape[0]
        start = 0
        while available - start >= chunk_rows:
            yield {key: value[start:start + chunk_rows] for key, value in series.items()}
            start += chunk_rows
        if start < available:
            carry = {key: value[start:] for key, value in series.items()}
    if carry is not None:
        yield carry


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


def base_and_load_series(column, rows: int, base, loads, source, first_row) -> dict:
    """This block's floating-base and load series (the orientation checked and normalised, 3.72);
    ``column(name, first_row)`` is a parsed float64 column of the block."""
    from .. import rotations

    series: dict = {}
    for field, group in base.items():
        values = from_columns([column(c, first_row) for c in group], np.empty((rows, len(group))))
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
        zero = np.zeros(rows)  # a force or moment group the file does not give
        values = from_columns([zero if name is None else column(name, first_row) for name in group],
                              np.empty((rows, 6)))
        check_finite(values, [c or "" for c in group], source, None, first_row=first_row)
        series[f"load:{link}"] = values
    return series


def base_and_load_fields(series: dict, start: int, stop: int) -> tuple[dict, dict]:
    """(Trajectory keywords, metadata) of rows ``start:stop`` of a block's series as
    :func:`base_and_load_series` made them: the ``base_*`` fields (:data:`rnecli.trajectory.BASE_FIELDS`),
    the ``loads`` {link: (T, 6)}, and the largest quaternion deviation normalised away (warned about
    after the run)."""
    def cut(name):
        values = series.get(name)
        return None if values is None else values[start:stop]
    fields: dict = {name: cut(name) for name in BASE_FIELDS}
    fields["loads"] = {key[5:]: value[start:stop] for key, value in series.items() if key.startswith("load:")}
    metadata: dict = {}
    deviation = cut("quaternion_deviation")
    if deviation is not None and deviation.size:
        metadata["quaternion_deviation"] = float(deviation.max())
    return fields, metadata
def prefetched(items: Iterable, depth: int = 1) -> Iterator:
    """``items``, iterated in a background thread up to ``depth`` items ahead of the consumer.

    Why: a reader's parsing (polars' CSV parser, Parquet decoding, the copies into (T, n) series)
    mostly runs without the GIL, so on a second core the next block is parsed while this thread
    computes the dynamics of the last one. Memory grows by ``depth`` blocks, never with the file.
    The items and any exception come in the original order: an error raised while producing item
    k+1 is raised here when item k+1 is asked for, as it would be without the thread. When the
    consumer stops early (an error downstream, ``close()``), the thread stops at its next item."""
    import queue
    import threading

    channel: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()
    done = object()

    def put(entry) -> bool:
        while not stop.is_set():
            try:
                channel.put(entry, timeout=0.05)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put((item, None)):
                    return
            put((done, None))
        except BaseException as error:  # noqa: BLE001 - handed to the consumer, raised there
            put((None, error))

    thread = threading.Thread(target=produce, name="rnecli-reader", daemon=True)
    thread.start()
    try:
        while True:
            item, error = channel.get()
            if error is not None:
                raise error
            if item is done:
                return
            yield item
    finally:
        stop.set()
