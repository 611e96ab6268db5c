"""Parquet → Parquet against CSV → CSV, end to end, in one run (issue 14, item 5).

Writes the same 7-joint trajectory of sample_data/arm7.urdf (1 kHz, positions only, so the
derivatives are estimated as a logged trajectory's would be) as CSV and as Parquet, then times
``rnecli torques arm7.urdf in.<ext> -o out.<ext> -q`` in fresh processes (imports included),
interleaved CSV / Parquet repeat by repeat (the machine's noise hits both alike), with each run's
peak RSS (os.wait4). Prints per-format medians, the ratio, and checks that the two outputs hold
the same float64 values bit for bit.

A third job, interleaved with them, is the floor of any Parquet → Parquet run here: pyarrow alone
reading ``in.parquet`` and writing 29 float64 columns of the same length (time and the 7 positions
four times over: the values do not change the cost of plain, uncompressed pages), in row groups,
uncompressed, no dictionary, statistics for ``time`` only, as rnecli writes them; no dynamics, no
checks, no metadata, no click. Usage::

    python bench/parquet.py                       # 1,000,000 samples, 3 repeats
    python bench/parquet.py --samples 2000000 --wrenches --repeats 1
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROBOT = ROOT / "sample_data" / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]


def build_inputs(folder: Path, samples: int) -> tuple[Path, Path]:
    """in.csv and in.parquet with the same values (written in blocks: bounded memory here too)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    csv_path, parquet_path = folder / "in.csv", folder / "in.parquet"
    schema = pa.schema([("time", pa.float64())] + [(f"position/{j}", pa.float64()) for j in JOINTS])
    block = 250_000
    with pacsv.CSVWriter(str(csv_path), schema) as csv_writer, pq.ParquetWriter(str(parquet_path), schema) as pw:
        for start in range(0, samples, block):
            t = (start + np.arange(min(block, samples - start))) / 1000.0
            q = 0.8 * np.sin(0.5 * t[:, None] + np.arange(7)[None, :])
            batch = pa.RecordBatch.from_arrays([pa.array(t)] + [pa.array(q[:, k]) for k in range(7)], schema=schema)
            csv_writer.write_batch(batch)
            pw.write_batch(batch, row_group_size=65536)
    return csv_path, parquet_path


PYARROW_JOB = """
import sys
import pyarrow as pa, pyarrow.parquet as pq
source, target = sys.argv[1:3]
schema = None
for batch in pq.ParquetFile(source, memory_map=True).iter_batches(batch_size=131072):
    time, positions = batch.column(0), [batch.column(k) for k in range(1, batch.num_columns)]
    columns = [time] + positions * 4  # 29 columns: time and 4 x 7, the size of rnecli's result
    if schema is None:
        schema = pa.schema([("time", pa.float64())] + [(f"c{k}", pa.float64()) for k in range(len(columns) - 1)])
        writer = pq.ParquetWriter(target, schema, compression="none", use_dictionary=False,
                                  write_statistics=["time"])
    writer.write_batch(pa.RecordBatch.from_arrays(columns, schema=schema), row_group_size=batch.num_rows)
writer.close()
"""


def timed(command: list[str]) -> tuple[float, float]:
    """(wall s, peak RSS MB) of one run of ``command``."""
    started = time.perf_counter()
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(process.pid, 0)
    elapsed = time.perf_counter() - started
    process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"failed: {' '.join(command)}\n{process.stderr.read().decode() if process.stderr else ''}")
    return elapsed, usage.ru_maxrss / 1024.0  # KiB on Linux


def same_values(csv_out: Path, parquet_out: Path) -> bool:
    import pyarrow as pa
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    names = pq.read_schema(parquet_out).names
    a = pacsv.read_csv(csv_out, convert_options=pacsv.ConvertOptions(column_types={n: pa.float64() for n in names}))
    b = pq.read_table(parquet_out)
    return all(np.array_equal(np.asarray(a.column(n)).view(np.int64), np.asarray(b.column(n)).view(np.int64))
               for n in names)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--wrenches", action="store_true", help="also write the joint reaction wrenches")
    args = parser.parse_args()
    rnecli = str(Path(sys.executable).parent / "rnecli")
    with tempfile.TemporaryDirectory() as folder_name:
        folder = Path(folder_name)
        csv_in, parquet_in = build_inputs(folder, args.samples)
        print(f"{args.samples} samples: in.csv {csv_in.stat().st_size / 1e6:.0f} MB, in.parquet "
              f"{parquet_in.stat().st_size / 1e6:.0f} MB")
        extra = ["--wrenches"] if args.wrenches else []
        jobs = {kind: [rnecli, "torques", str(ROBOT), str(source), "-o", str(folder / f"out.{kind}"), "-q", *extra]
                for kind, source in (("csv", csv_in), ("parquet", parquet_in))}
        timed(jobs["parquet"])  # warm: the model cache
        jobs["pyarrow"] = [sys.executable, "-c", PYARROW_JOB, str(parquet_in), str(folder / "floor.parquet")]
        outputs = {"csv": folder / "out.csv", "parquet": folder / "out.parquet", "pyarrow": folder / "floor.parquet"}
        runs: dict[str, list] = {kind: [] for kind in jobs}
        for _ in range(args.repeats):
            for kind, command in jobs.items():
                # A fresh output for every job (removed just before it runs): writing into page-cache
                # pages just freed is far faster on this VM than into new ones (bench/csv_pipeline.py).
                outputs[kind].unlink(missing_ok=True)
                runs[kind].append(timed(command))
        labels = {"csv": "rnecli CSV → CSV", "parquet": "rnecli Parquet → Parquet", "pyarrow": "pyarrow alone (floor)"}
        for kind, values in runs.items():
            times, rss = zip(*values)
            print(f"{labels[kind]:26s} median {statistics.median(times):6.2f} s (runs: "
                  f"{', '.join(f'{t:.2f}' for t in times)}), peak RSS {max(rss):.0f} MB, output "
                  f"{outputs[kind].stat().st_size / 1e6:.0f} MB")
        median = {kind: statistics.median(t for t, _ in values) for kind, values in runs.items()}
        print(f"Parquet → Parquet is {median['csv'] / median['parquet']:.2f}× faster than CSV → CSV (target ≥ 5×: "
              f"≤ {median['csv'] / 5:.2f} s); pyarrow alone reading and writing the same files takes "
              f"{median['pyarrow'] / median['parquet']:.2f}× rnecli's Parquet run; same values bit for bit: "
              f"{same_values(folder / 'out.csv', folder / 'out.parquet')}")


if __name__ == "__main__":
    main()
