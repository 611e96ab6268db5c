"""What the table readers (CSV, Parquet/Feather) share once a block of rows is parsed: the joints'
series of the block, checked; the time column's order across blocks; and re-cutting the blocks into
chunks of exactly ``chunk_rows`` samples. Units and frames are the trajectory's (see
:mod:`rnecli.trajectory`); ``column(name, first_row)`` is a block's parsed float64 column, and rows
are numbered as the format numbers them (its error messages name them)."""

from __future__ import annotations

from typing import Callable, Iterable, Iterator

import numpy as np

from ..errors import InputError
from ..trajectory import check_finite, check_time

#: The per-joint quantities of a table's columns (``<quantity>/<joint>``), in output order.
QUANTITIES = ("position", "velocity", "acceleration", "effort")


def joint_series(column: Callable, rows: int, joints, layout, present, source, first_row: int) -> dict:
    """``{quantity: (rows, n)}`` of a block: positions, and each of velocity, acceleration and
    effort the file gives (``present``), every value checked finite."""
    series = {}
    for quantity in QUANTITIES:
        if quantity == "position" or present[quantity]:
            values = np.empty((rows, len(joints)))  # (T, 0) when the file has none of the joints wanted
            for k, joint in enumerate(joints):
                values[:, k] = column(layout[quantity][joint], first_row)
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
