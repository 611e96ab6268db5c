"""The CSV reader's two parsers (polars for large files, pyarrow for small ones and for every block
polars cannot vouch for) give the same chunks bit for bit and the same message for every bad file;
and lines of any length are read or refused with their row number (issue 15 item 9)."""

from __future__ import annotations

import numpy as np
import pytest

import rnecli.io.csv as csvio
from rnecli.errors import InputError
from rnecli.io.csv import read_csv_chunks

ENGINES = ("pyarrow", "polars")


@pytest.fixture(params=ENGINES)
def engine(request, monkeypatch):
    if request.param == "polars":
        pytest.importorskip("polars")
        monkeypatch.setattr(csvio, "POLARS_FROM_BYTES", 0)  # every file, however small
    else:
        monkeypatch.setattr(csvio, "POLARS_FROM_BYTES", 1 << 62)
    return request.param


def read_all(path, **kwargs):
    """Every chunk's arrays, as bytes, or the error message."""
    try:
        chunks = list(read_csv_chunks(path, **kwargs))
    except InputError as error:
        return str(error)
    return [(c.n_samples, c.time.tobytes(), c.position.tobytes(),
             None if c.velocity is None else c.velocity.tobytes(), c.joint_names) for c in chunks]


def both(path, monkeypatch, **kwargs):
    results = []
    for threshold in (1 << 62, 0):
        monkeypatch.setattr(csvio, "POLARS_FROM_BYTES", threshold)
        results.append(read_all(path, **kwargs))
    return results


def test_polars_parses_a_plain_block():
    """Not only the fallback: a block of plain numbers is polars' own result."""
    pytest.importorskip("polars")
    parse = csvio._polars_parser(["time", "a", "note"], ["time", "a"])
    columns = parse(b"0,1.5,x\n0.5,2.5,y\n")
    assert columns is not None and columns["a"].tolist() == [1.5, 2.5] and columns["time"].tolist() == [0.0, 0.5]
    assert parse(b'0,"1.5",x\n') is None and parse(b"0,1.5,\n") is None and parse(b"0,nan,x\n") is None


def test_random_values_bit_for_bit_with_both_parsers(tmp_path, monkeypatch):
    pytest.importorskip("polars")
    rng = np.random.default_rng(3)
    T = 5000
    values = rng.normal(size=(T, 3)) * 10.0 ** rng.integers(-300, 300, size=(T, 3))
    values[0] = [5e-324, -0.0, 2.2250738585072014e-308]
    values[1] = [1.7976931348623157e308, -1.7976931348623157e308, 0.1]
    cells = values.tolist()
    t = np.cumsum(rng.uniform(1e-4, 1e-2, T)).tolist()
    lines = ["time,a,b,note,c"]
    for k in range(T):
        lines.append(f"{t[k]!r},{cells[k][0]!r},{cells[k][1]:.17e},text {k},{cells[k][2]!r}")
    path = tmp_path / "r.csv"
    path.write_text("\n".join(lines) + "\n")
    pyarrow_chunks, polars_chunks = both(path, monkeypatch, chunk_rows=777, joint_names=["a", "b", "c"])
    assert isinstance(pyarrow_chunks, list) and pyarrow_chunks == polars_chunks
    back = np.frombuffer(b"".join(c[2] for c in polars_chunks)).reshape(T, 3)
    assert np.array_equal(back[:, 0].view(np.int64), values[:, 0].view(np.int64))


CASES = {
    "ok": "time,a,b\n0,1,2\n0.5,3,4\n",
    "crlf": "time,a,b\r\n0,1,2\r\n0.5,3,4\r\n",
    "no final newline": "time,a,b\n0,1,2\n0.5,3,4",
    "blank line": "time,a,b\n0,1,2\n\n0.5,3,4\n",
    "trailing blank lines": "time,a,b\n0,1,2\n0.5,3,4\n\n\n",
    "empty cell": "time,a,b\n0,1,2\n0.5,,4\n",
    "empty last cell": "time,a,note\n0,1,x\n0.5,3,\n",
    "nan": "time,a,b\n0,1,2\n0.5,nan,4\n",
    "inf": "time,a,b\n0,1,2\n0.5,inf,4\n",
    "text": "time,a,b\n0,1,2\n0.5,abc,4\n",
    "trailing space": "time,a,b\n0,1,2\n0.5,3 ,4\n",
    "short row": "time,a,b\n0,1,2\n0.5,3\n",
    "long row": "time,a,b\n0,1,2\n0.5,3,4,5\n",
    "quoted": 'time,a,b\n0,"1",2\n0.5,3,4\n',
    "quoted empty": 'time,a,b\n0,"",2\n0.5,3,4\n',
    "hex": "time,a,b\n0,0x10,2\n0.5,3,4\n",
    "decreasing time": "time,a,b\n0,1,2\n0,3,4\n",
    "text in an unused column": "time,a,note\n0,1,hello world\n0.5,3,x;y\n",
    "whitespace line": "time,a,b\n0,1,2\n   \n0.5,3,4\n",
    "bom": "\ufefftime,a,b\n0,1,2\n0.5,3,4\n",
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_both_parsers_agree_on_every_file(case, tmp_path, monkeypatch):
    pytest.importorskip("polars")
    path = tmp_path / "t.csv"
    path.write_bytes(CASES[case].encode("utf-8"))
    pyarrow_result, polars_result = both(path, monkeypatch, joint_names=["a", "b"])
    assert pyarrow_result == polars_result


def test_a_30_mb_line_in_an_unused_column_is_read(tmp_path, engine):
    path = tmp_path / "long.csv"
    with open(path, "w") as handle:
        handle.write("time,a,note\n0,1,short\n")
        handle.write("0.5,2," + "7" * (30 << 20) + "\n")
        handle.write("1,3,short\n")
    chunks = list(read_csv_chunks(path, chunk_rows=2, joint_names=["a"]))
    assert np.array_equal(np.concatenate([c.position[:, 0] for c in chunks]), [1.0, 2.0, 3.0])


def test_a_30_mb_number_is_refused_with_its_row(tmp_path, engine):
    path = tmp_path / "long.csv"
    with open(path, "w") as handle:
        handle.write("time,a\n0,1\n0.5,2\n")
        handle.write("1," + "9" * (30 << 20) + "\n")
        handle.write("1.5,3\n")
    with pytest.raises(InputError, match=r"row 4, column 'a': expected a finite number"):
        list(read_csv_chunks(path))


def test_a_long_bad_line_is_refused_with_its_row_not_a_csv_module_error(tmp_path, engine):
    """The slow path that finds the bad cell reads fields far over Python's csv limit (128 KiB)."""
    path = tmp_path / "long.csv"
    with open(path, "w") as handle:
        handle.write("time,a,note\n0,1,x\n")
        handle.write("0.5,2," + "x" * (1 << 20) + ",extra\n")  # a long line with a field too many
    with pytest.raises(InputError, match=r"row 3: expected 3 fields, found 4"):
        list(read_csv_chunks(path, joint_names=["a"]))


def test_a_line_longer_than_the_block_does_not_straddle(tmp_path, engine):
    """Lines a few times the parse block (chunk_rows sets it) are read whole."""
    path = tmp_path / "wide.csv"
    names = [f"j{k}" for k in range(400)]
    rows = [",".join(["time", *names])]
    for i in range(30):
        rows.append(",".join([repr(i * 0.01)] + [repr(float(i * 1000 + k) + 0.5) for k in range(400)]))
    path.write_text("\n".join(rows) + "\n")
    chunks = list(read_csv_chunks(path, chunk_rows=1))  # block: 64 KiB; a line: ~3 KiB
    position = np.concatenate([c.position for c in chunks])
    assert position.shape == (30, 400) and position[29, 399] == 29399.5
    tiny = tmp_path / "tiny-block.csv"
    tiny.write_text("time,a,note\n0,1,x\n0.5,2," + "y" * (200 << 10) + "\n1,3,z\n")
    chunks = list(read_csv_chunks(tiny, chunk_rows=1, joint_names=["a"]))
    assert [c.position[0, 0] for c in chunks] == [1.0, 2.0, 3.0]
