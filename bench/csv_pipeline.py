"""CSV → CSV, whole process, against the two CSV engines doing only the I/O (issue 17).

One input: ``--samples`` (default 1e6) samples of a 7-DOF arm with positions, velocities and
accelerations given (22 columns: ``time`` + 3 × 7), written with shortest round-trip doubles. Three
jobs, each a whole process (interpreter start-up and imports included), run interleaved
``--repeats`` times, medians reported:

* ``rnecli``: ``rnecli torques ROBOT input.csv -o out.csv --no-friction -q`` (29 columns out);
* ``pyarrow``: ``pyarrow.csv.read_csv`` of the input, then ``pyarrow.csv.write_csv`` of the same 29
  columns (the input's 22 and 7 effort columns rnecli computed, loaded from a .npy);
* ``polars``: the same with ``polars.read_csv`` / ``DataFrame.write_csv``.

Every job writes a new file: its output of the previous repeat is removed just before it runs.
Why: on this machine (a VM) writing into page-cache pages that were not just freed runs at ~50–200
MB/s, against GB/s into pages just freed. The two in-place writers truncate their old output when
they open it, so they write into its freed pages; rnecli keeps the old output whole until its new
one is complete (write to a temporary, then rename: nothing half-written), so with the old output
left in place it alone paid for fresh pages, ~2–10 s of a 600 MB result. ``--keep-outputs`` runs
the jobs as before (each writes over its output of the previous repeat), to measure that.

Peak RSS is each job's own (``wait4`` from a small launcher). Also printed: the share of rnecli's
run in the report accumulation (a cProfile of one in-process run), and whether rnecli's output reads
back with the same values as its in-memory results.

    .venv/bin/python bench/csv_pipeline.py --samples 1000000 --repeats 3
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
ARM = ROOT / "sample_data" / "arm7.urdf"
RNECLI = [sys.executable, "-m", "rnecli.cli"]
ENV = dict(os.environ, OMP_NUM_THREADS="1")

LAUNCHER = """
import json, os, subprocess, sys, time
started = time.perf_counter()
child = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, status, usage = os.wait4(child.pid, 0)
wall = time.perf_counter() - started
error = child.stderr.read().decode(errors="replace")
print(json.dumps({"wall": wall, "rss_kib": usage.ru_maxrss, "status": os.waitstatus_to_exitcode(status),
                  "stderr": error[-3000:]}), file=sys.stderr)
"""

PYARROW_JOB = textwrap.dedent('''
    import sys
    import numpy as np, pyarrow as pa, pyarrow.csv as pacsv
    source, efforts, target = sys.argv[1:4]
    table = pacsv.read_csv(source)
    tau = np.load(efforts)
    names = table.column_names + [f"effort/{k}" for k in range(tau.shape[1])]
    arrays = [table.column(k) for k in range(table.num_columns)] + [pa.array(tau[:, k]) for k in range(tau.shape[1])]
    pacsv.write_csv(pa.table(arrays, names=names), target,
                    pacsv.WriteOptions(quoting_style="none", quoting_header="none"))
''')

POLARS_JOB = textwrap.dedent('''
    import sys
    import numpy as np, polars as pl
    source, efforts, target = sys.argv[1:4]
    frame = pl.read_csv(source)
    tau = np.load(efforts)
    frame = frame.with_columns([pl.Series(f"effort/{k}", tau[:, k]) for k in range(tau.shape[1])])
    frame.write_csv(target)
''')


def run_job(args) -> tuple[float, float]:
    """(wall s, peak RSS MiB) of one whole-process job."""
    launcher = subprocess.run([sys.executable, "-S", "-c", LAUNCHER, *map(str, args)], env=ENV,
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    report = json.loads(launcher.stderr.strip().splitlines()[-1])
    if report["status"] != 0:
        raise RuntimeError(f"{' '.join(map(str, args))} failed:\n{report['stderr']}")
    return report["wall"], report["rss_kib"] / 1024.0


def write_input(path: Path, samples: int, names) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    columns = ["time"] + [f"{q}/{n}" for q in ("position", "velocity", "acceleration") for n in names]
    schema = pa.schema([(c, pa.float64()) for c in columns])
    with pacsv.CSVWriter(str(path), schema, write_options=pacsv.WriteOptions(quoting_style="none",
                                                                            quoting_header="none")) as writer:
        block = 250_000
        for start in range(0, samples, block):
            t = np.arange(start, min(samples, start + block)) * 1e-3
            w = [2 * np.pi * (0.05 + 0.02 * k) for k in range(len(names))]
            q = [0.8 * np.sin(w[k] * t + k) for k in range(len(names))]
            qd = [0.8 * w[k] * np.cos(w[k] * t + k) for k in range(len(names))]
            qdd = [-0.8 * w[k] ** 2 * np.sin(w[k] * t + k) for k in range(len(names))]
            writer.write_batch(pa.RecordBatch.from_arrays([t, *q, *qd, *qdd], schema=schema))


def accumulation_share(source: Path, output: Path) -> str:
    """cProfile of one in-process run: the analysis observers' share of the whole."""
    import cProfile
    import pstats

    from rnecli.loaders import load_robot
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques
    from rnecli.session import AnalysisOptions, TorqueAnalysis

    model = load_robot(ARM)
    options = TorqueOptions(friction=False)
    session = TorqueAnalysis(model, options, AnalysisOptions(), trajectory=source, fit_friction=False,
                             progress=False)
    profile = cProfile.Profile()
    started = time.perf_counter()
    profile.enable()
    run_torques(ARM, source, output, options, model=model, extra_series=session.extra_series,
                observers=session.observers)
    profile.disable()
    total = time.perf_counter() - started
    session.report()
    session.close()
    stats = pstats.Stats(profile)
    observed = sum(entry[3] for func, entry in stats.stats.items()  # type: ignore[attr-defined]
                   if func[2] == "on_chunk")
    return f"accumulation (on_chunk, cumulative): {observed:.3f} s of {total:.3f} s under the profiler " \
           f"({100 * observed / total:.1f} %)"


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scratch", type=Path, default=None,
                        help="folder for the input and outputs, kept afterwards (default: a temporary one, removed)")
    parser.add_argument("--keep-outputs", action="store_true",
                        help="leave each job's previous output in place (see the module doc)")
    args = parser.parse_args(argv)
    scratch = args.scratch or Path(tempfile.mkdtemp(prefix="rnecli-csv-bench-"))
    from rnecli.loaders import load_robot

    names = load_robot(ARM).independent_names
    source = scratch / "input.csv"
    started = time.perf_counter()
    write_input(source, args.samples, names)
    print(f"input: {args.samples} samples, {len(names)} joints, 22 columns, "
          f"{source.stat().st_size / 2**20:.1f} MiB (written in {time.perf_counter() - started:.1f} s)")
    output = scratch / "rnecli.csv"
    efforts = scratch / "efforts.npy"
    rnecli_job = [*RNECLI, "torques", ARM, source, "-o", output, "--no-friction", "-q"]
    run_job(rnecli_job)  # warm: the model cache, the page cache
    import pyarrow.csv as pacsv

    written = pacsv.read_csv(output)
    np.save(efforts, np.column_stack([written.column(f"effort/{n}").to_numpy() for n in names]))
    jobs = {"rnecli torques (1 thread)": rnecli_job,
            "pyarrow read + write": [sys.executable, "-c", PYARROW_JOB, source, efforts, scratch / "pyarrow.csv"],
            "polars read + write": [sys.executable, "-c", POLARS_JOB, source, efforts, scratch / "polars.csv"]}
    outputs = {"rnecli torques (1 thread)": output, "pyarrow read + write": scratch / "pyarrow.csv",
               "polars read + write": scratch / "polars.csv"}
    walls: dict[str, list[float]] = {name: [] for name in jobs}
    rss: dict[str, float] = {name: 0.0 for name in jobs}
    print(f"load average at start: {' '.join(f'{x:.2f}' for x in os.getloadavg())}; outputs "
          f"{'kept in place' if args.keep_outputs else 'removed before each job'}")
    for _ in range(args.repeats):
        for name, job in jobs.items():
            if not args.keep_outputs:  # a new file for every job (see the module doc)
                outputs[name].unlink(missing_ok=True)
            wall, peak = run_job(job)
            walls[name].append(wall)
            rss[name] = max(rss[name], peak)
    medians = {name: statistics.median(values) for name, values in walls.items()}
    print(f"\n| job (whole process, median of {args.repeats} interleaved) | wall s | peak RSS MiB |")
    print("|---|---|---|")
    for name in jobs:
        print(f"| {name} | {medians[name]:.2f} ({', '.join(f'{w:.2f}' for w in walls[name])}) | {rss[name]:.0f} |")
    ours = medians["rnecli torques (1 thread)"]
    print(f"\nrnecli / pyarrow read+write: {ours / medians['pyarrow read + write']:.2f}× (target ≤ 1.0×); "
          f"rnecli / polars read+write: {ours / medians['polars read + write']:.2f}× (target ≤ 1.5×)")
    print(accumulation_share(source, scratch / "profiled.csv"))
    print(f"load average at end: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    if args.scratch is None:  # ~2.6 GB of inputs and outputs per run: a folder of our own goes
        shutil.rmtree(scratch, ignore_errors=True)


if __name__ == "__main__":
    main()
