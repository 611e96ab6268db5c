"""CSV text of float64 columns, by polars' writer, byte-identical to rnecli's reference format.

The reference format (:func:`rnecli.io.csv.float_column`): pyarrow's shortest round-trip text of a
double, with ``.0`` after the numbers it writes like integers (``0.0``, ``-0.0``, ``2.0``; issue 14).
Formatting doubles is most of a CSV → CSV run, and polars' writer does it about four times faster
than pyarrow's (and on all cores). Both write the same shortest digits (each the shortest string
that reads back to the same double, the nearest one when several are shortest); they differ only in
*where* they switch to exponent notation. Let ``e`` be the decimal exponent of the shortest text
(``d.ddd × 10^e``):

* pyarrow writes ``e ∈ [-6, 9]`` in positional notation (``0.000001``, ``123456789.5``), others with
  an exponent (``1e-7``, ``5e+10``); polars ``e ∈ [-5, 15]`` (``1e-6``, ``50000000000.0``);
* both write ``.0`` after an integral positional number (the reference adds it to pyarrow's);
* non-finite values: pyarrow ``nan``/``inf``, polars ``NaN``/``inf``.

So the two texts are the same except for ``e = -6``, ``e ∈ [10, 15]`` and non-finite values. The cells
that can be there are found from the doubles' binary exponents alone (a superset: the bands
``[2^-21, 2^-15)`` ⊇ ``[9e-7, 2e-5)`` and ``[2^33, 2^55)`` ⊇ ``[9e9, 2e16)``, with margins for a
shortest text that rounds up to the next power of ten, plus exponent 0x7ff), and only those are
formatted the reference way, by pyarrow, and put in: few of them (the usual case) in place of NaN
markers in polars' float text, many (a column of tiny values) into their columns cast to text. A cell
re-formatted needlessly is still the reference text, so the result is the reference text for every
double, whatever the chunk length or thread count.

Trust, then verify: before polars formats anything in a process, :func:`polars_formatter` formats a
probe of tricky doubles (every decimal exponent of a double, 1 to 17 digits, signed zeros,
subnormals, integral values) both ways and uses polars only if every cell agrees, so a polars release
that moved its thresholds falls back to pyarrow instead of changing a byte of output.
"""

from __future__ import annotations

import sys
import threading
from typing import Callable, Sequence

import numpy as np

#: Binary exponents (biased, 0 … 2047) of the doubles whose polars text may differ from the
#: reference, as [start, stop) bands: 2^-21 ≤ |x| < 2^-15 and 2^33 ≤ |x| < 2^55; and NaN/±inf
#: (the all-ones exponent).
_BANDS = ((1023 - 21, 1023 - 15), (1023 + 33, 1023 + 55))
_NOT_FINITE = 2047
_SUSPECT_EXPONENTS = np.zeros(2048, dtype=bool)
for _start, _stop in _BANDS:
    _SUSPECT_EXPONENTS[_start:_stop] = True
_SUSPECT_EXPONENTS[_NOT_FINITE] = True
#: The same on a double's top 16 bits without the sign (11 exponent bits, 4 mantissa bits): each
#: band as (start, length) for one wrapping uint16 comparison, and the all-ones exponent's start.
_TOP16_BANDS = tuple((np.uint16(start << 4), np.uint16((stop - start) << 4)) for start, stop in _BANDS)
_TOP16_NOT_FINITE = np.uint16(_NOT_FINITE << 4)

_lock = threading.Lock()
_formatter: Callable | None | bool = False  # False: not looked for yet; None: polars absent or disagrees


def suspect_cells(values: np.ndarray) -> np.ndarray:
    """Where polars' text of a float64 column may differ from the reference text (a superset)."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    if sys.byteorder != "little":
        return _SUSPECT_EXPONENTS[(values.view(np.uint64) >> np.uint64(52)) & np.uint64(0x7FF)]
    # The top 16 bits of each double (a strided view) compared with the bands directly: a lookup in
    # a 65 536-entry table, as before, cast every index to int64 and gathered (1.6× as long here).
    # Unsigned differences wrap, so `top - start < length` tests start ≤ top < start + length.
    top = values.view(np.uint16)[3::4] & np.uint16(0x7FFF)
    suspect = top >= _TOP16_NOT_FINITE
    for start, length in _TOP16_BANDS:
        suspect |= (top - start) < length
    return suspect


#: Above this share of a chunk's cells suspect, the chunk's columns with suspect cells are cast to
#: text whole instead (a column of tiny values makes every cell suspect; see ``text``).
DENSE_SHARE = 1 / 64


def polars_formatter(reference: Callable) -> Callable | None:
    """A function ``arrays -> [bytes, ...]`` writing float64 columns as CSV rows (no header), the
    text in pieces to be written in order, in the
    reference format with polars' writer, or None when polars is not installed or its text of the
    probe differs from the reference anywhere (see the module doc). Decided once per process.
    ``reference``: float64 array -> pyarrow string array of the reference text (the writer's own
    format, passed in: this module is below :mod:`rnecli.io.csv`)."""
    global _formatter
    with _lock:
        if _formatter is False:
            _formatter = _make_formatter(reference)
        return _formatter  # type: ignore[return-value]


def _make_formatter(reference: Callable) -> Callable | None:
    try:
        import polars as pl
    except ImportError:
        return None

    def by_columns(arrays: Sequence[np.ndarray], suspects: Sequence[np.ndarray]) -> list[bytes]:
        """Every column by polars, a column with suspect cells as text with those cells replaced."""
        columns = []
        for k, (values, suspect) in enumerate(zip(arrays, suspects)):
            series = pl.Series(f"c{k}", values)
            cells = np.flatnonzero(suspect)
            if cells.size:  # those cells as the reference writes them, the others as polars does
                series = series.cast(pl.String).scatter(cells, pl.from_arrow(reference(values[cells])))
            columns.append(series)
        return _polars_csv(pl.DataFrame(columns))

    def text(arrays: Sequence[np.ndarray]) -> list:
        arrays = [np.ascontiguousarray(values, dtype=np.float64) for values in arrays]
        suspects = [suspect_cells(values) for values in arrays]
        count = sum(int(np.count_nonzero(suspect)) for suspect in suspects)
        if count == 0:
            return _polars_csv(pl.DataFrame([pl.Series(f"c{k}", v) for k, v in enumerate(arrays)]))
        if count > DENSE_SHARE * sum(values.shape[0] for values in arrays):
            return by_columns(arrays, suspects)
        # Few suspect cells (a typical log has a few in most columns, near zero crossings): polars
        # writes the whole chunk as floats with each suspect cell made NaN, and the cells' reference
        # texts then take the place of the "NaN"s, in row-major order. No other cell can write "NaN":
        # every NaN is suspect, and the text of a number has no N in it. Why not ``by_columns``:
        # formatting every value of a column twice (as text, then written) nearly doubled the
        # formatting of such a chunk.
        rows, columns, texts = [], [], []
        marked = []
        for k, (values, suspect) in enumerate(zip(arrays, suspects)):
            cells = np.flatnonzero(suspect)
            if cells.size:
                rows.append(cells)
                columns.append(np.full(cells.size, k))
                texts += reference(values[cells]).to_pylist()
                values = values.copy()
                values[cells] = np.nan
            marked.append(pl.Series(f"c{k}", values))
        order = np.lexsort((np.concatenate(columns), np.concatenate(rows)))  # by row, then column
        replacements = [texts[k].encode() for k in order.tolist()]
        # The text in place, as slices of polars' pieces: joining or splitting the ~9 MB of a chunk
        # copies it into fresh memory, which cost more than the rest of this here.
        pieces: list = []
        found = 0
        for piece in _polars_csv(pl.DataFrame(marked)):
            view, start = memoryview(piece), 0
            while found < count:
                at = piece.find(b"N", start)  # one byte: memchr, ~10× faster than finding "NaN"
                if at < 0 or piece[at:at + 3] != b"NaN":
                    break
                pieces += (view[start:at], replacements[found])
                found, start = found + 1, at + 3
            pieces.append(view[start:])
        if found != count:  # a "NaN" across two pieces: never guessed at, done the other way
            return by_columns(arrays, suspects)
        return pieces

    def _polars_csv(frame) -> list[bytes]:
        sink = _Pieces()
        frame.write_csv(sink, include_header=False, quote_style="never", line_terminator="\n")
        return sink.pieces

    try:
        probe = _probe_values()
        cells = reference(probe).to_pylist()
        agrees = b"".join(text([probe])) == "".join(f"{cell}\n" for cell in cells).encode()
        # The cells outside the suspect bands formatted by polars alone: the module doc's claim
        # that the texts differ only in those bands, checked on this polars.
        plain = ~suspect_cells(probe)
        own = pl.Series("p", probe[plain]).cast(pl.String).to_list()
        agrees = agrees and own == [c for c, keep in zip(cells, plain) if keep]
    except Exception:  # noqa: BLE001 - a polars that cannot do this is a polars not used
        return None
    return text if agrees else None


class _Pieces:
    """A file for polars' writer that keeps what it writes, the ``bytes`` pieces (~600 kB each) it
    makes anyway. Why not ``io.BytesIO``: its buffer grows by copying (about twice the text's size
    copied again, and as much memory at the end), and the text is copied once more into the file."""

    def __init__(self) -> None:
        self.pieces: list[bytes] = []

    def write(self, data: bytes) -> int:
        self.pieces.append(data)
        return len(data)

    def flush(self) -> None:
        pass


def _probe_values() -> np.ndarray:
    """Doubles at every decimal exponent a double has, with 1, 2, 9, 15, 16 and 17 significant
    digits, either sign; powers of ten and their neighbours; zeros, subnormals, the extremes,
    integral values."""
    values = [0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308,
              -1.7976931348623157e308, 2.0 ** 53, 2.0 ** 53 + 2, 0.1, 0.5, 1 / 3]
    for exponent in range(-323, 309):
        for digits in ("1", "12", "123456789", "123456789012345", "1234567890123457", "12345678901234567",
                       "99999999999999999", "9"):
            text = f"{digits[0]}.{digits[1:] or '0'}e{exponent}"
            values.append(float(text))
    values += [float(k) for k in range(-20, 21)] + [123456.0, 1e15 + 1, 4503599627370497.0]
    array = np.array(values, dtype=np.float64)
    with np.errstate(over="ignore"):  # the largest double's neighbour is inf: dropped below
        neighbours = np.concatenate([np.nextafter(array, np.inf), np.nextafter(array, -np.inf)])
    array = np.concatenate([array, -array, neighbours])
    return array[np.isfinite(array)]
