"""Issue 16 (items 1–5, 8, 11): what the terminal and the command line show and accept — quiet
means quiet, no colour off a terminal, warnings never on the progress line, progress with samples,
rate and time left, the summary table fitted to the terminal by display width, one vocabulary
(-j, batch output formats, retime's report), check-only runs with a verdict, --verbose,
provenance that reproduces a run, standard input, a time window, --payload and --wrench-on."""

from __future__ import annotations

import hashlib
import io
import json
import os
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli import console
from rnecli.analysis.progress import ProgressObserver, estimate_samples
from rnecli.analysis.report import display_width, fit_table
from rnecli.cli import main
from rnecli.io.csv import read_csv_chunks
from rnecli.loaders import load_robot
from rnecli.trajectory import concatenate

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "sample_data"
ARM7 = DATA / "arm7.urdf"
ARM7_CSV = DATA / "arm7_trajectory.csv"
PLANAR = DATA / "planar_2link.urdf"
PLANAR_CSV = DATA / "planar_2link_trajectory.csv"
ENV = {"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin"}


def run_cli(*args, input=None):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False, input=input)


def rnecli(*args, cwd, stdin=None, env=None):
    return subprocess.run([sys.executable, "-m", "rnecli.cli", *map(str, args)], capture_output=True, cwd=cwd,
                          stdin=stdin, env={**ENV, **(env or {})})


def screen(raw: str) -> list[str]:
    """What a terminal shows for ``raw``: '\\r' returns to the line's start and overwrites."""
    lines, current, col = [], [], 0
    for char in raw:
        if char == "\n":
            lines.append("".join(current).rstrip())
            current, col = [], 0
        elif char == "\r":
            col = 0
        else:
            if col < len(current):
                current[col] = char
            else:
                current.append(char)
            col += 1
    if current:
        lines.append("".join(current).rstrip())
    return lines


# ----- 1. quiet, colour, the one channel -----------------------------------------------------------


@pytest.fixture
def missing_mesh_urdf(tmp_path):
    """The planar arm with a visual mesh that cannot be resolved: Rerun's URDF importer logs a
    coloured 'WARN re_importer::importer_urdf' line for it."""
    text = PLANAR.read_text().replace(
        "<visual>", '<visual><geometry><mesh filename="package://nowhere/missing.stl"/></geometry></visual><visual>', 1)
    assert "missing.stl" in text
    path = tmp_path / "planar_mesh.urdf"
    path.write_text(text)
    return path


def test_quiet_is_quiet_with_rerun(tmp_path, missing_mesh_urdf):
    pytest.importorskip("rerun")
    args = ["torques", missing_mesh_urdf, PLANAR_CSV, "-o", tmp_path / "o.csv", "--rerun", tmp_path / "o.rrd"]
    quiet = rnecli(*args, "-q", cwd=tmp_path, env={"RUST_LOG": "warn"})  # -q wins over the user's RUST_LOG
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stderr == b"" and quiet.stdout == b""
    assert (tmp_path / "o.rrd").stat().st_size > 0
    loud = rnecli(*args, cwd=tmp_path)
    text = loud.stderr.decode()
    assert loud.returncode == 0
    assert "\x1b[" not in text  # stderr is a pipe: no colour codes, from rnecli or from Rerun
    assert "re_importer" not in text  # the importer's warning is said once, by rnecli, in its words
    assert "mesh file 'package://nowhere/missing.stl' not found" in text


def test_quiet_still_prints_limit_violations_and_errors(tmp_path):
    ramp = tmp_path / "fast.csv"
    t = np.linspace(0, 1, 101)
    ramp.write_text("time,joint1,joint2\n" + "".join(f"{float(a)!r},{float(50 * a)!r},0.0\n" for a in t))
    failed = rnecli("torques", PLANAR, ramp, "-o", tmp_path / "o.csv", "-q", "--fail-on-limit", cwd=tmp_path)
    assert failed.returncode == 4 and b"limit(s) exceeded" in failed.stderr and b"joint1" in failed.stderr
    bad = rnecli("torques", PLANAR, tmp_path / "nope.csv", "-o", tmp_path / "o.csv", "-q", cwd=tmp_path)
    assert bad.returncode != 0 and b"error" in bad.stderr


def test_colour_only_on_a_terminal_without_no_color(monkeypatch):
    class Tty(io.StringIO):
        def isatty(self):
            return True

    monkeypatch.delenv("NO_COLOR", raising=False)
    assert console.colour_allowed(Tty()) and not console.colour_allowed(io.StringIO())
    monkeypatch.setenv("NO_COLOR", "1")
    assert not console.colour_allowed(Tty())
    monkeypatch.setenv("NO_COLOR", "")  # no-color.org: only a non-empty value counts
    assert console.colour_allowed(Tty())


def test_warnings_never_on_the_progress_line(monkeypatch):
    stream = io.StringIO()
    monkeypatch.setattr(sys, "stderr", stream)
    console.configure(quiet=False)
    clock = iter(np.arange(0.0, 100.0, 0.5))
    bar = ProgressObserver(1000, file=stream, clock=lambda: float(next(clock)))
    bar.advance(250)
    console.warn("something odd")
    bar.advance(250)
    bar.finish()
    lines = screen(stream.getvalue())
    assert "rnecli: warning: something odd" in lines  # a line of its own, nothing of the bar on it
    # finished: the total was an estimate, what was done is 100 %
    assert lines[-1].startswith("rnecli torques") and "100%" in lines[-1] and "500/500 samples" in lines[-1]
    assert "\x1b[" not in stream.getvalue()
    console.configure(quiet=True)
    console.warn("hidden")
    console.emit("shown")  # errors and violations use emit: they print under --quiet
    console.configure(quiet=False)
    assert "hidden" not in stream.getvalue() and "shown" in stream.getvalue()


# ----- 3. progress ----------------------------------------------------------------------------------


def test_progress_line_has_samples_rate_and_time_left():
    stream = io.StringIO()
    now = [0.0]
    bar = ProgressObserver(100_000, file=stream, clock=lambda: now[0])
    now[0] = 2.0
    bar.advance(20_000)  # 20 k samples in 2 s: 10 k samples/s, 80 k left: 8 s
    text = screen(stream.getvalue())[-1]
    assert "20k/100k samples" in text.replace(" k", "k") and "20%" in text
    assert "10 k samples/s" in text and "0:08 left" in text
    bar.close()
    unknown = io.StringIO()
    now[0] = 0.0
    bar = ProgressObserver(None, file=unknown, clock=lambda: now[0])
    now[0] = 1.0
    bar.advance(500)
    assert "500 samples" in unknown.getvalue() and "500 samples/s" in unknown.getvalue()
    assert "%" not in unknown.getvalue() and "left" not in unknown.getvalue()
    bar.close()


def test_mcap_progress_estimate_from_the_summary(tmp_path):
    out = tmp_path / "o.mcap"
    assert run_cli("torques", ARM7, ARM7_CSV, "-o", out, "-q").exit_code == 0
    samples = sum(c.n_samples for c in read_csv_chunks(ARM7_CSV))
    assert estimate_samples(out, ("/rnecli/joint_states",)) == samples
    assert estimate_samples(out) == samples  # the JointState topics: the results and no others
    assert abs(estimate_samples(ARM7_CSV) - samples) <= 0.02 * samples
    # an MCAP result's metadata record holds the same provenance as a sidecar (the hash from a thread)
    from mcap.reader import make_reader

    with open(out, "rb") as handle:
        record = next(dict(m.metadata) for m in make_reader(handle).iter_metadata() if m.name == "rnecli")
    assert record["trajectory_sha256"] == hashlib.sha256(ARM7_CSV.read_bytes()).hexdigest()
    assert json.loads(record["argv"])[:2] == ["rnecli", "torques"] and record["robot_path"] == str(ARM7)


def test_progress_on_a_terminal_for_mcap(tmp_path):
    import pty

    bag = tmp_path / "in.mcap"
    assert run_cli("torques", ARM7, ARM7_CSV, "-o", bag, "-q").exit_code == 0
    master, slave = pty.openpty()
    process = subprocess.Popen([sys.executable, "-m", "rnecli.cli", "torques", str(ARM7), str(bag), "-o",
                                str(tmp_path / "o.csv")], stderr=slave, stdout=subprocess.PIPE, cwd=tmp_path, env=ENV)
    os.close(slave)
    seen = b""
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:
            break
        if not data:
            break
        seen += data
    os.close(master)
    assert process.wait() == 0
    text = seen.decode()
    assert "2501/2501 samples" in text.replace(" k", "k").replace("2.5k", "2501") or "2.5 k/2.5 k samples" in text
    assert "samples/s" in text and "100%" in text


# ----- 2. the table fits the terminal ---------------------------------------------------------------


def test_display_width_counts_combining_characters():
    assert display_width("peak |q̇|") == 8 and len("peak |q̇|") == 9
    assert display_width("τ") == 1 and display_width("漢字") == 4


def test_table_fits_and_aligns_by_display_width(tmp_path):
    result = rnecli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "o.csv", cwd=tmp_path, env={"COLUMNS": "80"})
    text = result.stderr.decode()
    table = [line for line in text.splitlines() if line.startswith(("joint ", "arm7_joint", "-----"))]
    assert len(table) == 9 and all(display_width(line) <= 80 for line in table)
    assert "not shown for the terminal's width" in text and "markdown shows all" in text
    # aligned by display width: the numeric columns (right-aligned) end at the same terminal column
    # in the header (with its combining dot in 'peak |q̇|'), the rule and every row
    ends = [cell_ends(line) for line in table]
    assert all(e[1:] == ends[1][1:] for e in ends), ends
    wide = rnecli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "o.csv", cwd=tmp_path)  # a pipe: the whole table
    assert "net J" in wide.stderr.decode() and "not shown" not in wide.stderr.decode()
    markdown = rnecli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "o.csv", "--table-format", "markdown",
                      cwd=tmp_path, env={"COLUMNS": "80"})
    assert "net J" in markdown.stderr.decode()


def cell_ends(line: str) -> list[int]:
    """The terminal column after each cell of a table line (cells are separated by 2+ spaces)."""
    ends, col, spaces = [], 0, 0
    for char in line:
        if char == " ":
            spaces += 1
        else:
            if spaces >= 2 and col:
                ends.append(col - spaces)
            spaces = 0
        col += display_width(char)
    ends.append(col - spaces)
    return ends


def test_table_stacks_when_very_narrow():
    header = ["joint", "peak |τ|", "at s", "RMS τ"]
    rows = [["a_very_long_joint_name", "12.5 N·m", "0.25", "3.1"]]
    lines = fit_table(header, rows, 24, None)
    assert lines[0] == "a_very_long_joint_name" and all(display_width(line) <= 24 for line in lines)
    assert any("peak |τ|" in line and "12.5 N·m" in line for line in lines)
    assert fit_table(header, rows, None) == fit_table(header, rows, 1000)


# ----- 4. one vocabulary -----------------------------------------------------------------------------


def test_jobs_everywhere_threads_hidden_alias(tmp_path):
    help_text = run_cli("torques", "--help").output
    assert "-j, --jobs" in help_text and "--threads" not in help_text
    outputs = []
    for flag in ("-j", "--jobs", "--threads"):
        out = tmp_path / f"o{flag.strip('-')}.csv"
        assert run_cli("torques", PLANAR, PLANAR_CSV, "-o", out, flag, "2", "-q").exit_code == 0
        outputs.append(out.read_bytes())
    assert outputs[0] == outputs[1] == outputs[2]
    assert "-j, --jobs" in run_cli("batch", "--help").output


def test_batch_output_format_from_the_registry(tmp_path):
    from rnecli.io import RESULT_FORMATS

    for name in [f[1:] for f in RESULT_FORMATS] + [".csv"]:
        out = tmp_path / name.strip(".")
        result = run_cli("batch", PLANAR, PLANAR_CSV, "-d", out, "--output-format", name, "-j", "1", "-q")
        assert result.exit_code == 0, result.output
        assert (out / f"planar_2link_trajectory.{name.strip('.')}").is_file()
    bad = run_cli("batch", PLANAR, PLANAR_CSV, "-d", tmp_path / "x", "--output-format", "xlsx")
    assert bad.exit_code == 2 and "xlsx" in bad.output and "csv" in bad.output


def test_retime_report_fail_on_limit_table_format(tmp_path):
    path = DATA / "arm7_path.csv"
    report = tmp_path / "r.json"
    ok = run_cli("retime", ARM7, path, "-o", tmp_path / "t.csv", "--acceleration-limit", "10", "--report", report)
    assert ok.exit_code == 0 and "rnecli: PASSED" in ok.output
    data = json.loads(report.read_text())
    assert data["schema"] == "rnecli.report/1" and data["passed"] and data["run"]["trajectory"] == "arm7_path.csv"
    traj = concatenate(list(read_csv_chunks(tmp_path / "t.csv")))
    assert data["run"]["samples"] == traj.n_samples
    _validate(data)
    strict = run_cli("retime", ARM7, path, "-o", tmp_path / "t2.csv", "--acceleration-limit", "10",
                     "--effort-margin", "0.5", "--fail-on-limit", "--table-format", "json")
    assert strict.exit_code == 4
    assert json.loads(strict.stderr[:strict.stderr.index("\nrnecli:") + 1])["passed"] is False


def _validate(document):
    jsonschema = pytest.importorskip("jsonschema")
    from rnecli.analysis import SCHEMA_FILE

    jsonschema.validate(document, json.loads(Path(SCHEMA_FILE).read_text()))


# ----- 5. check-only runs, the verdict, --verbose ----------------------------------------------------


def test_check_only_run_writes_nothing(tmp_path):
    before = set(tmp_path.iterdir())
    result = rnecli("torques", ARM7, ARM7_CSV, "--fail-on-limit", cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert set(tmp_path.iterdir()) == before and result.stdout == b""
    assert result.stderr.decode().rstrip().splitlines()[-1] == "rnecli: PASSED: no limit exceeded"
    strict = rnecli("torques", ARM7, ARM7_CSV, "--fail-on-limit", "--effort-margin", "0.5", cwd=tmp_path)
    assert strict.returncode == 4 and set(tmp_path.iterdir()) == before
    assert "rnecli: FAILED: 1 limit(s) exceeded (arm7_joint2 effort); exit status 4" in strict.stderr.decode()
    report = rnecli("torques", ARM7, ARM7_CSV, "--report", "-", cwd=tmp_path)
    assert report.returncode == 0 and json.loads(report.stdout)["run"]["output"] == ""
    neither = rnecli("torques", ARM7, ARM7_CSV, cwd=tmp_path)
    assert neither.returncode == 2 and b"--output" in neither.stderr


def test_verbose_names_used_and_ignored_columns(tmp_path):
    chunk = concatenate(list(read_csv_chunks(PLANAR_CSV)))
    path = tmp_path / "extra.csv"
    with open(path, "w") as handle:
        handle.write("time,joint1,joint2,gripper,Comment,Temperature\n")
        for k in range(chunk.n_samples):
            handle.write(f"{float(chunk.time[k])!r},{float(chunk.position[k, 0])!r},{float(chunk.position[k, 1])!r},0.01,ok,31.5\n")
    result = run_cli("torques", PLANAR, path, "-o", tmp_path / "o.csv", "-v")
    assert result.exit_code == 0
    err = result.stderr
    assert "rnecli: columns used (3): time, joint1, joint2" in err
    assert "rnecli: columns ignored (3): gripper, Comment, Temperature" in err
    assert "model joints matched (2): joint1, joint2" in err
    assert "that the model does not have (ignored): Comment, Temperature, gripper" in err
    assert "columns used" not in run_cli("torques", PLANAR, path, "-o", tmp_path / "o.csv").stderr


# ----- 8. provenance ---------------------------------------------------------------------------------


def test_sidecar_reproduces_the_run(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text('[joint.joint1]\ndamping = 0.3\n')
    out = tmp_path / "o.csv"
    result = rnecli("torques", PLANAR, PLANAR_CSV, "-o", out, "--params", params, "--degrees",
                    "--effort-margin", "0.8", "--velocity-margin", "0.9", "--report", tmp_path / "r.json",
                    cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    meta = json.loads((tmp_path / "o.csv.meta.json").read_text())
    sha = lambda p: hashlib.sha256(Path(p).read_bytes()).hexdigest()  # noqa: E731
    assert meta["robot_path"] == str(PLANAR) and meta["robot_sha256"] == sha(PLANAR)
    assert meta["trajectory_path"] == str(PLANAR_CSV) and meta["trajectory_sha256"] == sha(PLANAR_CSV)
    assert meta["params_path"] == str(params) and meta["params_sha256"] == sha(params)
    assert meta["degrees"] is True and meta["default_position"] == {}
    assert meta["margins"] == {"effort": 0.8, "velocity": 0.9}
    assert meta["argv"][0] == "rnecli" and meta["argv"][1:4] == ["torques", str(PLANAR), str(PLANAR_CSV)]
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["provenance"] == meta
    _validate(report)
    # From the sidecar alone: the same command line gives the same bytes.
    first = out.read_bytes()
    out.unlink()
    again = subprocess.run([sys.executable, "-m", "rnecli.cli", *meta["argv"][1:]], capture_output=True,
                           cwd=tmp_path, env=ENV)
    assert again.returncode == 0 and out.read_bytes() == first


# ----- 11. small things ------------------------------------------------------------------------------


def test_trajectory_on_standard_input_and_a_fifo(tmp_path):
    reference = tmp_path / "ref.csv"
    assert run_cli("torques", PLANAR, PLANAR_CSV, "-o", reference, "-q").exit_code == 0
    with open(PLANAR_CSV, "rb") as handle:
        piped = rnecli("torques", PLANAR, "-", "-o", tmp_path / "stdin.csv", "-q", cwd=tmp_path, stdin=handle)
    assert piped.returncode == 0, piped.stderr
    assert (tmp_path / "stdin.csv").read_bytes() == reference.read_bytes()
    meta = json.loads((tmp_path / "stdin.csv.meta.json").read_text())
    assert meta["trajectory_path"] == "-" and meta["trajectory_sha256"] is None
    fifo = tmp_path / "motion.fifo"
    os.mkfifo(fifo)
    writer = threading.Thread(target=lambda: fifo.write_bytes(PLANAR_CSV.read_bytes()))
    writer.start()
    result = run_cli("torques", PLANAR, fifo, "-o", tmp_path / "fifo.csv", "-q")
    writer.join()
    assert result.exit_code == 0, result.output
    assert (tmp_path / "fifo.csv").read_bytes() == reference.read_bytes()
    bad = run_cli("torques", PLANAR, "-", "-o", tmp_path / "bad.csv", input="time,joint1,joint2\n0,1,x\n")
    assert bad.exit_code == 3 and "standard input" in bad.stderr and "row 2" in bad.stderr
    assert not (tmp_path / "bad.csv").exists()


def test_time_window_and_decimation(tmp_path):
    chunk = concatenate(list(read_csv_chunks(ARM7_CSV)))
    keep = np.flatnonzero((chunk.time >= 1.0) & (chunk.time <= 2.5))[::7]
    cut = tmp_path / "cut.csv"
    names = chunk.joint_names
    with open(cut, "w") as handle:
        handle.write("time," + ",".join(f"position/{n}" for n in names) + "\n")
        for k in keep:
            handle.write(",".join(repr(float(v)) for v in (chunk.time[k], *chunk.position[k])) + "\n")
    assert run_cli("torques", ARM7, cut, "-o", tmp_path / "a.csv", "-q").exit_code == 0
    # chunk size 100: the window and the decimation are exact across chunk edges
    result = run_cli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "b.csv", "-q", "--start", "1", "--end", "2.5",
                     "--every", "7", "--chunk-size", "100")
    assert result.exit_code == 0
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    empty = run_cli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "c.csv", "--start", "100")
    assert empty.exit_code == 3 and "no sample" in empty.stderr and not (tmp_path / "c.csv").exists()
    backwards = run_cli("torques", ARM7, ARM7_CSV, "-o", tmp_path / "c.csv", "--start", "2", "--end", "1")
    assert backwards.exit_code == 2


def _states(model, T=40, seed=2):
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.01
    q, qd, qdd = (rng.uniform(-1, 1, size=(T, model.dof)) for _ in range(3))
    return t, q, qd, qdd


def _write_states(path, names, t, q, qd, qdd):
    columns = ["time"] + [f"{k}/{n}" for k in ("position", "velocity", "acceleration") for n in names]
    with open(path, "w") as handle:
        handle.write(",".join(columns) + "\n")
        for i in range(len(t)):
            handle.write(",".join(repr(float(v)) for v in (t[i], *q[i], *qd[i], *qdd[i])) + "\n")


def _efforts(path, names):
    table = np.genfromtxt(path, delimiter=",", names=True, deletechars="")
    return np.column_stack([table[f"effort/{n}"] for n in names])


def test_wrench_on_is_pinocchio_fext(tmp_path):
    pin = pytest.importorskip("pinocchio")
    from oracle import pin_configuration, pin_velocity_index

    model = load_robot(ARM7)
    names = model.independent_names
    t, q, qd, qdd = _states(model)
    states = tmp_path / "s.csv"
    _write_states(states, names, t, q, qd, qdd)
    force, moment = np.array([3.0, -20.0, 7.5]), np.array([0.4, 1.2, -2.0])
    values = [*map(str, force), *map(str, moment)]
    out = tmp_path / "on.csv"
    assert run_cli("torques", ARM7, states, "-o", out, "--no-friction", "--wrench-on", "arm7_tcp", *values,
                   "-q").exit_code == 0
    ours = _efforts(out, names)
    pm = pin.buildModelFromUrdf(str(ARM7))
    data = pm.createData()
    frame = pm.frames[pm.getFrameId("arm7_tcp")]
    index = pin_velocity_index(pm, names)
    reference = np.empty_like(ours)
    for k in range(len(t)):
        fext = pin.StdVec_Force()
        for _ in range(pm.njoints):
            fext.append(pin.Force.Zero())
        fext[frame.parentJoint] = frame.placement.act(pin.Force(force, moment))  # applied TO the link
        v, a = np.zeros(pm.nv), np.zeros(pm.nv)
        v[index], a[index] = qd[k], qdd[k]
        reference[k] = pin.rnea(pm, data, pin_configuration(pm, names, q[k]), v, a, fext)[index]
    np.testing.assert_allclose(ours, reference, rtol=1e-9, atol=1e-9 * np.abs(reference).max())
    negated = tmp_path / "neg.csv"
    assert run_cli("torques", ARM7, states, "-o", negated, "--no-friction", "--wrench", "arm7_tcp",
                   *[repr(float(-v)) for v in (*force, *moment)], "-q").exit_code == 0
    np.testing.assert_array_equal(_efforts(negated, names), ours)


def test_payload_is_a_point_mass_on_the_link(tmp_path):
    pin = pytest.importorskip("pinocchio")
    from oracle import pin_configuration, pin_velocity_index

    model = load_robot(ARM7)
    names = model.independent_names
    t, q, qd, qdd = _states(model, seed=4)
    states = tmp_path / "s.csv"
    _write_states(states, names, t, q, qd, qdd)
    mass, com = 1.7, np.array([0.02, -0.01, 0.08])
    at = tmp_path / "at.csv"
    assert run_cli("torques", ARM7, states, "-o", at, "--no-friction", "--payload-at", "arm7_tcp", mass,
                   *com, "-q").exit_code == 0
    params = tmp_path / "p.toml"
    params.write_text(f'[[payload]]\nlink = "arm7_tcp"\nmass = {mass!r}\noffset = [{", ".join(repr(float(c)) for c in com)}]\n')
    via_params = tmp_path / "params.csv"
    assert run_cli("torques", ARM7, states, "-o", via_params, "--no-friction", "--params", params,
                   "-q").exit_code == 0
    np.testing.assert_array_equal(_efforts(at, names), _efforts(via_params, names))
    # Pinocchio: the same point mass appended to the tool frame's parent joint
    pm = pin.buildModelFromUrdf(str(ARM7))
    frame = pm.frames[pm.getFrameId("arm7_tcp")]
    pm.appendBodyToJoint(frame.parentJoint, pin.Inertia(mass, frame.placement.act(com), np.zeros((3, 3))),
                         pin.SE3.Identity())
    data = pm.createData()
    index = pin_velocity_index(pm, names)
    reference = np.empty((len(t), len(names)))
    for k in range(len(t)):
        v, a = np.zeros(pm.nv), np.zeros(pm.nv)
        v[index], a[index] = qd[k], qdd[k]
        reference[k] = pin.rnea(pm, data, pin_configuration(pm, names, q[k]), v, a)[index]
    ours = _efforts(at, names)
    np.testing.assert_allclose(ours, reference, rtol=1e-9, atol=1e-9 * np.abs(reference).max())
    origin = tmp_path / "origin.csv"
    assert run_cli("torques", ARM7, states, "-o", origin, "--no-friction", "--payload", "arm7_tcp", mass,
                   "-q").exit_code == 0
    zero = tmp_path / "zero.csv"
    assert run_cli("torques", ARM7, states, "-o", zero, "--no-friction", "--payload-at", "arm7_tcp", mass, 0, 0, 0,
                   "-q").exit_code == 0
    np.testing.assert_array_equal(_efforts(origin, names), _efforts(zero, names))
    unknown = run_cli("torques", ARM7, states, "-o", tmp_path / "u.csv", "--payload", "nope", 1)
    assert unknown.exit_code == 3 and "--payload" in unknown.stderr and "nope" in unknown.stderr


def test_shell_completion_is_documented():
    readme = (REPO / "README.md").read_text()
    assert "_RNECLI_COMPLETE=bash_source rnecli" in readme
    script = subprocess.run([sys.executable, "-c", "from rnecli.cli import main; main(prog_name='rnecli')"], capture_output=True,
                            text=True, env={**ENV, "_RNECLI_COMPLETE": "bash_source"}, check=False)
    assert "_rnecli_completion" in script.stdout or "complete" in script.stdout


def _pty_run(args, cwd):
    import pty

    master, slave = pty.openpty()
    process = subprocess.Popen([sys.executable, "-m", "rnecli.cli", *map(str, args)], stderr=slave,
                               stdout=subprocess.PIPE, cwd=cwd, env=ENV)
    os.close(slave)
    seen = b""
    while True:
        try:
            data = os.read(master, 65536)
        except OSError:
            break
        if not data:
            break
        seen += data
    os.close(master)
    return process.wait(), seen.decode()


def test_batch_progress_counts_samples_within_files(tmp_path):
    """Local worker processes add every chunk's samples to a shared counter: the progress line
    shows samples done of the estimated total, and their rate, while files are still running."""
    inputs = []
    for k in range(2):
        path = tmp_path / f"run{k}.csv"
        path.write_bytes(ARM7_CSV.read_bytes())
        inputs.append(path)
    status, text = _pty_run(["batch", ARM7, *inputs, "-d", tmp_path / "out", "-j", "2", "--no-friction"], tmp_path)
    assert status == 0, text
    lines = screen(text)
    progress = [line for line in lines if line.startswith("rnecli batch: 2/2 files")]
    import re

    assert progress and re.search(r", 5(\.\d+)? k/5(\.\d+)? k samples, [\d.]+( k| M)? samples/s", progress[-1])


def test_batch_progress_line_with_a_sample_counter():
    import time

    from rnecli import batch

    class Tty(io.StringIO):
        def isatty(self):
            return True

    counter = batch.sample_counter()
    stream = Tty()
    progress = batch.Progress(2, stream=stream, samples=counter, total_samples=4000, interval=0.01)
    with counter.get_lock():
        counter.value += 1500  # a file half done: no file finished yet
    time.sleep(0.2)
    progress.close()
    assert "rnecli batch: 0/2 files, 1.5 k/4 k samples" in stream.getvalue() and "s left" in stream.getvalue()
