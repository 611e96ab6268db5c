#!/usr/bin/env python3
"""rnecli performance benchmark: one run, one machine, one table (see the README's "Benchmark").

    python bench/bench.py                 # everything (a few minutes; ~7 GB of scratch files)
    python bench/bench.py --quick         # smaller sizes, no 10-million-sample run
    python bench/bench.py --out bench/results.md

Measures, for the sample 7-DOF arm and a 32-DOF humanoid-like random tree (``bench/random_tree.py``,
written as a URDF: rnecli and Pinocchio each read it with their own parser):

1. the dynamics core alone (``inverse_dynamics``, no friction), samples/s at T = 1e3, 1e5, 1e6,
   one thread and two;
2. the same work with ``pinocchio.rnea`` in a Python loop and with ``pinocchio.rneaInParallel``
   (one thread), when Pinocchio is installed, and the ratios (the torques are cross-checked);
3. end to end ``rnecli torques`` on a 1e6-sample CSV → CSV against (a) only reading the input
   and writing the same output table with pyarrow's CSV (the fastest CSV reader/writer here) and
   (b) the job written the obvious way (pandas read → numpy.gradient → Pinocchio loop → pandas write);
   MCAP → MCAP through ``bench/bench_mcap.py`` when ``rnecli.io.mcap`` exists;
4. peak resident memory of every end-to-end run (each in its own process, from ``wait4``), and a
   10-million-sample CSV streamed through ``rnecli torques``;
5. start-up: ``rnecli --help``.

Timings are best-of-N wall-clock seconds; the load average before and after is printed because
the machines this runs on are shared.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np

from random_tree import random_tree_urdf

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

ARM = ROOT / "sample_data" / "arm7.urdf"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def machine_description() -> str:
    cpu = "unknown CPU"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import pyarrow

    versions = [f"Python {platform.python_version()}", f"numpy {np.__version__}", f"pyarrow {pyarrow.__version__}"]
    try:
        import pinocchio

        versions.append(f"pinocchio {pinocchio.__version__}")
    except ImportError:
        pass
    memory = ""
    try:
        memory = f", {os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 2**30:.0f} GiB RAM"
    except (ValueError, OSError):
        pass
    return f"{cpu}, {os.cpu_count()} cores{memory}, {platform.system()} {platform.release()}; " + ", ".join(versions)


def load() -> str:
    text = " ".join(f"{x:.2f}" for x in os.getloadavg())
    try:  # the share of time runnable tasks waited for a CPU (other tenants of a shared machine)
        some = open("/proc/pressure/cpu").readline().split()
        text += f"; CPU pressure {some[1]} {some[2]} (% of time waiting for a CPU, 10 s / 60 s)"
    except (OSError, IndexError):
        pass
    return text


def best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        started = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - started)
    return best


# A child inherits the resident size of the process that forks it into its own peak RSS (Linux
# folds the forked copy's size into ru_maxrss at exec), so every job is started by this small
# launcher (a bare interpreter, ~10 MiB), which reports the job's own wall time and peak RSS.
LAUNCHER = """
import json, os, subprocess, sys, time
started = time.perf_counter()
child = subprocess.Popen(sys.argv[1:], stdout=sys.stdout, stderr=subprocess.PIPE)
_, status, usage = os.wait4(child.pid, 0)
wall = time.perf_counter() - started
error = child.stderr.read().decode(errors="replace")
print(json.dumps({"wall": wall, "rss_kib": usage.ru_maxrss, "status": os.waitstatus_to_exitcode(status),
                  "stderr": error[-3000:]}), file=sys.stderr)
"""


def run_process(args, *, repeats=1):
    """Best wall time (s) and the peak RSS (MiB) of a job run in its own process."""
    import json

    best, peak = float("inf"), 0.0
    for _ in range(repeats):
        launcher = subprocess.run([sys.executable, "-S", "-c", LAUNCHER, *map(str, args)], env=ENV,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        report = json.loads(launcher.stderr.strip().splitlines()[-1])
        if report["status"] != 0:
            raise RuntimeError(f"{' '.join(map(str, args))} failed:\n{report['stderr']}")
        best = min(best, report["wall"])
        peak = max(peak, report["rss_kib"] / 1024.0)  # Linux: KiB
    return best, peak


def humanoid_tree(folder: Path) -> Path:
    """A 32-DOF humanoid-like tree (random axes, placements, inertias; a few prismatic joints), as a URDF."""
    path = folder / "tree32.urdf"
    path.write_text(random_tree_urdf(32, seed=2026, prismatic_fraction=0.1))
    return path


class Table:
    def __init__(self, title, columns):
        self.title, self.columns, self.rows = title, columns, []

    def add(self, *cells):
        self.rows.append([str(c) for c in cells])
        print("  " + " | ".join(self.rows[-1]), flush=True)

    note = ""

    def markdown(self) -> str:
        lines = [f"**{self.title}**", "", "| " + " | ".join(self.columns) + " |",
                 "|" + "|".join("---" for _ in self.columns) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in self.rows]
        return "\n".join(lines + (["", self.note] if self.note else []))


def rate(x: float) -> str:
    return f"{x / 1e6:.2f} M/s" if x >= 1e6 else f"{x / 1e3:.0f} k/s"


# ----- 1, 2: the dynamics core ---------------------------------------------------------------------


def core_section(sizes, repeats):
    from rnecli.dynamics import inverse_dynamics
    from rnecli.loaders import load_robot

    try:
        import pinocchio as pin
    except ImportError:
        pin = None
    table = Table("Dynamics core: samples/s (inverse_dynamics, no friction, wrenches off)",
                  ["robot", "T", "rnecli 1 thread", "rnecli threads=2 (2 processes)", "2-process gain", "pin.rnea loop",
                   "pin.rneaInParallel(1)", "pin 2-thread gain", "× loop", "× rneaInParallel",
                   "max rel. diff vs pin"])
    arm = load_robot(ARM)
    scratch = tempfile.TemporaryDirectory()
    tree_path = humanoid_tree(Path(scratch.name))
    tree = load_robot(tree_path)
    compile_times = {}
    from rnecli.dynamics import pool, start_workers

    pool.shutdown()
    started = time.perf_counter()  # threads=2: this process and one worker, started once per process
    start_workers(2)
    pool_start = time.perf_counter() - started
    for name, model, path in ((f"arm7 ({arm.dof} DOF)", arm, ARM), (f"tree ({tree.dof} DOF)", tree, tree_path)):
        pm = order = None
        if pin is not None:  # what a hand-written script would do: Pinocchio's own URDF parser
            pm = pin.buildModelFromUrdf(str(path))
            order = [model.independent_names.index(pm.names[j]) for j in range(1, pm.njoints)]
        rng = np.random.default_rng(0)
        started = time.perf_counter()  # the first call traces and compiles the model's kernel
        inverse_dynamics(model, *(rng.uniform(-1, 1, (4, model.dof)) for _ in range(3)), friction=False)
        compile_times[name] = time.perf_counter() - started
        for T in sizes:
            rng = np.random.default_rng(T)
            q, qd, qdd = (rng.uniform(-2.5, 2.5, (T, model.dof)) for _ in range(3))
            reps = repeats if T <= 100_000 else max(2, repeats - 1)
            args = (model, q, qd, qdd)
            jobs = {"one": lambda args=args: inverse_dynamics(*args, friction=False),
                    "two": lambda args=args: inverse_dynamics(*args, friction=False, threads=2)}
            if pm is not None:
                qp, vp, ap = (np.ascontiguousarray(x[:, order]) for x in (q, qd, qdd))
                pin_pool = pin.ModelPool(pm, 1)
                tau_pin = np.zeros((pm.nv, T), order="F")
                QVA = (qp.T, vp.T, ap.T)  # (nq, T), column-major views: no copy
                jobs["par"] = lambda p=pin_pool, x=QVA, out=tau_pin: pin.rneaInParallel(1, p, *x, out)
                pin_pool2 = pin.ModelPool(pm, 2)
                tau_pin2 = np.zeros((pm.nv, T), order="F")
                jobs["par2"] = lambda p=pin_pool2, x=QVA, out=tau_pin2: pin.rneaInParallel(2, p, *x, out)
            best = {key: float("inf") for key in jobs}
            for _ in range(reps):  # interleaved, so that a change of load hits every job alike
                for key, job in jobs.items():
                    best[key] = min(best[key], best_time(job, 1))
            one, two = best["one"], best["two"]
            cells = [name, f"{T:.0e}", rate(T / one), rate(T / two), f"{one / two:.2f}×"]
            if pm is not None:
                data = pm.createData()
                n_loop = min(T, 100_000)

                def loop(pm=pm, data=data, qp=qp, vp=vp, ap=ap, n_loop=n_loop):
                    for k in range(n_loop):
                        pin.rnea(pm, data, qp[k], vp[k], ap[k])
                t_loop = best_time(loop, 1 if T > 1000 else 3) / n_loop * T
                t_par = best["par"]
                ours = inverse_dynamics(model, q, qd, qdd, friction=False).tau[:, order]
                diff = np.abs(ours - tau_pin.T).max() / np.abs(tau_pin).max()
                cells += [rate(T / t_loop) + ("" if n_loop == T else f" (on {n_loop:.0e})"), rate(T / t_par),
                          f"{t_par / best['par2']:.2f}×", f"{t_loop / one:.1f}×", f"{t_par / one:.2f}×", f"{diff:.1e}"]
            else:
                cells += ["(no pin)"] * 6
            table.add(*cells)
    table.note = "Kernel trace + compile, once per model and process: " + ", ".join(
        f"{name} {seconds * 1000:.0f} ms" for name, seconds in compile_times.items()) + (
        f". threads=2 splits each call between this process and a worker process (shared memory); "
        f"starting the worker, once per process: {pool_start * 1000:.0f} ms.")
    scratch.cleanup()
    return table


# ----- 3, 4: end to end ----------------------------------------------------------------------------


def write_csv_trajectory(path: Path, T: int, names, block=1_000_000):
    """Smooth joint positions of ``names`` at 1 kHz (positions only: rnecli derives q̇, q̈)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    columns = ["time"] + [f"position/{n}" for n in names]
    schema = pa.schema([(c, pa.float64()) for c in columns])
    with pacsv.CSVWriter(str(path), schema, write_options=pacsv.WriteOptions(quoting_style="none",
                                                                            quoting_header="none")) as writer:
        for start in range(0, T, block):
            t = np.arange(start, min(T, start + block)) * 1e-3
            arrays = [t] + [0.8 * np.sin(2 * np.pi * (0.05 + 0.02 * k) * t + k) + 0.1 * np.sin(3.1 * (k + 1) * t)
                            for k in range(len(names))]
            writer.write_batch(pa.RecordBatch.from_arrays(arrays, schema=schema))


IO_BASELINE = textwrap.dedent('''
    import sys, time
    import numpy as np, pyarrow as pa, pyarrow.csv as pacsv
    source, like, target = sys.argv[1:4]
    output = np.load(like, mmap_mode="r")  # the output table, to write the same bytes' worth
    names = sys.argv[4].split(",")
    started = time.perf_counter()
    table = pacsv.read_csv(source)
    arrays = [table.column(0).to_numpy()] + [np.ascontiguousarray(output[:, k]) for k in range(1, output.shape[1])]
    out = pa.table(arrays, names=names)
    pacsv.write_csv(out, target, pacsv.WriteOptions(quoting_style="none", quoting_header="none"))
    print(time.perf_counter() - started)
''')

OBVIOUS_BASELINE = textwrap.dedent('''
    import sys, time
    import numpy as np, pandas as pd, pinocchio as pin
    urdf, source, target = sys.argv[1:4]
    started = time.perf_counter()
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    frame = pd.read_csv(source)
    t = frame["time"].to_numpy()
    joints = [model.names[j] for j in range(1, model.njoints)]
    q = frame[[f"position/{j}" for j in joints]].to_numpy()
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    tau = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(t))])
    out = {"time": t}
    for name, values in (("position", q), ("velocity", qd), ("acceleration", qdd), ("effort", tau)):
        for k, j in enumerate(joints):
            out[f"{name}/{j}"] = values[:, k]
    pd.DataFrame(out).to_csv(target, index=False)
    print(time.perf_counter() - started)
''')


def end_to_end_section(T, scratch: Path, repeats, with_10m: bool):
    import pyarrow.csv as pacsv

    from rnecli.loaders import load_robot

    arm = load_robot(ARM)
    names = arm.independent_names
    table = Table(f"End to end, {T:.0e} samples of {len(names)} joints (wall s, peak RSS MiB)",
                  ["job", "wall s", "peak RSS MiB", "vs rnecli (1 thread)"])
    source = scratch / "arm7_input.csv"
    write_csv_trajectory(source, T, names)
    output = scratch / "arm7_torques.csv"
    cli = [sys.executable, "-m", "rnecli.cli", "torques", str(ARM), str(source), "-o", str(output), "-q"]
    ours, ours_rss = run_process(cli, repeats=repeats)
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    in_process = best_time(lambda: run_torques(ARM, source, output, TorqueOptions(), model=arm), repeats)
    ours2, ours2_rss = run_process(cli + ["--threads", "2"], repeats=repeats)
    # The output table, for the I/O-only baseline to write the same content.
    written = pacsv.read_csv(output)
    like = scratch / "output_table.npy"
    np.save(like, np.column_stack([c.to_numpy() for c in written.columns]))
    script = scratch / "io_baseline.py"
    script.write_text(IO_BASELINE)
    io_best, io_rss = float("inf"), 0.0
    for _ in range(repeats):
        child = subprocess.run([sys.executable, str(script), str(source), str(like), str(scratch / "io_copy.csv"),
                                ",".join(written.column_names)], env=ENV, capture_output=True, text=True, check=True)
        io_best = min(io_best, float(child.stdout.strip()))
    _, io_rss = run_process([sys.executable, str(script), str(source), str(like), str(scratch / "io_copy.csv"),
                             ",".join(written.column_names)])
    table.add("rnecli torques CSV → CSV, whole process (1 thread)", f"{ours:.2f}", f"{ours_rss:.0f}", "1.00")
    table.add("rnecli run_torques CSV → CSV, in-process (imports and model loaded)", f"{in_process:.2f}", "",
              f"{in_process / ours:.2f}")
    table.add("rnecli torques CSV → CSV, whole process (--threads 2)", f"{ours2:.2f}", f"{ours2_rss:.0f}",
              f"{ours2 / ours:.2f}")
    table.add("read input + write the same output table, pyarrow CSV (timed inside the process)",
              f"{io_best:.2f}", f"{io_rss:.0f}", f"{io_best / ours:.2f}")
    try:
        import pandas  # noqa: F401
        import pinocchio  # noqa: F401
        script = scratch / "obvious_baseline.py"
        script.write_text(OBVIOUS_BASELINE)
        child = subprocess.run([sys.executable, str(script), str(ARM), str(source), str(scratch / "obvious.csv")],
                               env=ENV, capture_output=True, text=True, check=True)
        _, obvious_rss = run_process([sys.executable, str(script), str(ARM), str(source),
                                      str(scratch / "obvious.csv")]) if repeats > 1 else (None, float("nan"))
        obvious = float(child.stdout.strip())
        table.add("obvious script: pandas read → np.gradient → pin.rnea loop → pandas write (timed inside)",
                  f"{obvious:.2f}", f"{obvious_rss:.0f}", f"{obvious / ours:.2f}")
    except ImportError:
        table.add("obvious script (pandas + Pinocchio)", "not installed", "", "")
    ratios = {"csv_vs_io": ours / io_best, "csv2_vs_io": ours2 / io_best, "csv_in_process_vs_io": in_process / io_best}
    for path in (output, scratch / "io_copy.csv", scratch / "obvious.csv", like):
        Path(path).unlink(missing_ok=True)
    if with_10m:
        big = scratch / "arm7_10M.csv"
        write_csv_trajectory(big, 10_000_000, names)
        wall, rss = run_process([sys.executable, "-m", "rnecli.cli", "torques", str(ARM), str(big), "-o", "-", "-q"])
        table.add(f"rnecli torques, 1e7 samples ({big.stat().st_size / 2**30:.1f} GiB CSV) → CSV on stdout",
                  f"{wall:.1f}", f"{rss:.0f}", "")
        big.unlink()
    source.unlink()
    return table, ratios


def mcap_section(scratch: Path, messages: int):
    """MCAP → MCAP is measured by bench/bench_mcap.py (with the MCAP codec); its report is included."""
    script = ROOT / "bench" / "bench_mcap.py"
    if not (ROOT / "rnecli" / "io" / "mcap.py").exists() or not script.exists():
        return "MCAP → MCAP: not measured (rnecli.io.mcap or bench/bench_mcap.py is not in this tree)."
    child = subprocess.run([sys.executable, str(script), "--messages", str(messages), "--repeats", "1",
                            "--folder", str(scratch)], env=ENV, capture_output=True, text=True, cwd=scratch)
    if child.returncode != 0:
        return f"MCAP → MCAP: bench/bench_mcap.py failed:\n\n```\n{child.stderr[-2000:]}\n```"
    return f"**MCAP → MCAP** (`bench/bench_mcap.py --messages {messages}`)\n\n```text\n{child.stdout.strip()}\n```"


def startup_section(repeats):
    wall, rss = run_process([sys.executable, "-m", "rnecli.cli", "--help"], repeats=max(5, repeats))
    return f"Start-up: `rnecli --help` {wall * 1000:.0f} ms (best of {max(5, repeats)}), peak RSS {rss:.0f} MiB."


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="T up to 1e5 in the core, 1e5 end to end, no 1e7 run")
    parser.add_argument("--skip-10m", action="store_true", help="skip the 10-million-sample memory run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scratch", type=Path, default=None, help="folder for the generated files")
    parser.add_argument("--out", type=Path, default=None, help="also write the report (markdown) here")
    args = parser.parse_args(argv)
    sizes = (1_000, 100_000) if args.quick else (1_000, 100_000, 1_000_000)
    e2e_T = 100_000 if args.quick else 1_000_000
    report = [f"Machine: {machine_description()}  ", f"Load average at start: {load()}"]
    print("\n".join(report), flush=True)
    print("core:", flush=True)
    core = core_section(sizes, args.repeats)
    with tempfile.TemporaryDirectory(dir=args.scratch) as scratch:
        print("end to end:", flush=True)
        e2e, ratios = end_to_end_section(e2e_T, Path(scratch), args.repeats,
                                         with_10m=not (args.quick or args.skip_10m))
        print("mcap:", flush=True)
        mcap = mcap_section(Path(scratch), e2e_T)
    startup = startup_section(args.repeats)
    report += ["", core.markdown(), "", e2e.markdown(), "",
               f"CSV → CSV against only reading and writing the same data: {ratios['csv_vs_io']:.2f}× "
               f"(whole process, 1 thread), {ratios['csv2_vs_io']:.2f}× (--threads 2), "
               f"{ratios['csv_in_process_vs_io']:.2f}× (in-process, as the baseline is timed).", "", mcap, "", startup,
               "", f"Load average at end: {load()}"]
    text = "\n".join(report) + "\n"
    print("\n" + text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
