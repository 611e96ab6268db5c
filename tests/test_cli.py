"""The command line end to end, through click's CliRunner and through a real subprocess: results,
standard output, the metadata sidecar, and every bad-input case (exit status 3, one line on
stderr naming the file and the field, no output file and no leftover .partial file)."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import ROOT, SAMPLE_DATA
from rnecli.cli import main
from rnecli.dynamics import ExternalWrench
from rnecli.errors import EXIT_BAD_INPUT, EXIT_USAGE
from rnecli.io.csv import read_csv_trajectory
from rnecli.loaders import load_robot
from rnecli.pipeline import TorqueOptions, compute_torques

ARM = SAMPLE_DATA / "planar_2link.urdf"
ARM_TRAJECTORY = SAMPLE_DATA / "planar_2link_trajectory.csv"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def output_files(folder):
    return sorted(p.name for p in folder.iterdir())


# ----- success paths -------------------------------------------------------------------------------


def test_torques_to_a_file_with_metadata(tmp_path):
    output = tmp_path / "out.csv"
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", output)
    assert result.exit_code == 0, result.stderr
    assert result.stdout == ""  # progress and summaries go to stderr
    assert f"wrote {output}" in result.stderr
    model = load_robot(ARM)
    expected = compute_torques(model, read_csv_trajectory(ARM_TRAJECTORY))
    written = read_csv_trajectory(output)
    np.testing.assert_array_equal(written.effort, expected.result.tau)
    np.testing.assert_array_equal(written.velocity, expected.trajectory.velocity)
    meta = json.loads((tmp_path / "out.csv.meta.json").read_text())
    assert meta["robot"] == "planar_2link.urdf" and meta["friction"] is True
    assert output_files(tmp_path) == ["out.csv", "out.csv.meta.json"]


def test_torques_to_stdout(tmp_path):
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", "-", "--no-friction")
    assert result.exit_code == 0  # the CSV alone on stdout (any summary goes to stderr)
    path = tmp_path / "stdout.csv"
    path.write_text(result.stdout)
    written = read_csv_trajectory(path)
    expected = compute_torques(load_robot(ARM), read_csv_trajectory(ARM_TRAJECTORY), TorqueOptions(friction=False))
    np.testing.assert_array_equal(written.effort, expected.result.tau)
    assert output_files(tmp_path) == ["stdout.csv"]  # no sidecar for stdout
    assert "wrote standard output in " in result.stderr  # not "wrote -"


def test_torques_options(tmp_path):
    """--gravity, --wrench, --wrenches, --params, --derive savgol --window, --default-position,
    --degrees, --quiet all reach the computation."""
    trajectory = tmp_path / "deg.csv"
    t = np.linspace(0, 1, 60)
    q_deg = np.column_stack([np.sin(2 * t), np.cos(t)]) * 180 / np.pi
    trajectory.write_text("time,joint1,extra\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in
                                                         zip(t.tolist(), q_deg[:, 0].tolist(), q_deg[:, 1].tolist())))
    params = tmp_path / "p.toml"
    params.write_text('[joint.joint2]\ndamping = 0.0\nfriction = 0.0\n[[payload]]\nlink = "tool0"\nmass = 2.0\n')
    output = tmp_path / "out.csv"
    result = run("torques", ARM, trajectory, "-o", output, "--degrees", "--default-position", "joint2=0.3",
                 "--params", params, "--derive", "savgol", "--window", "7", "--savgol-order", "2",
                 "--gravity", "0", "0", "-9.80665", "--wrench", "tool0", "1", "2", "3", "0.1", "0.2", "0.3",
                 "--wrenches", "-q")
    assert result.exit_code == 0, result.stderr
    assert result.stderr == ""  # --quiet
    model = load_robot(ARM, params)
    from rnecli.trajectory import Trajectory
    options = TorqueOptions(gravity=(0, 0, -9.80665), derive="savgol", window=7, order=2, degrees=True,
                            wrenches=True, default_position={"joint2": 0.3},
                            external_wrenches=(ExternalWrench("tool0", np.array([1.0, 2, 3]),
                                                              np.array([0.1, 0.2, 0.3])),))
    expected = compute_torques(model, Trajectory(t, ("joint1",), q_deg[:, :1]), options)
    written = read_csv_trajectory(output)
    np.testing.assert_array_equal(written.effort, expected.result.tau)
    np.testing.assert_array_equal(written.position[:, 1], 0.3 * np.pi / 180)  # --degrees applies to it too
    header = output.read_text().splitlines()[0].split(",")
    assert "force/joint1/x" in header and "moment/joint2/z" in header
    meta = json.loads((tmp_path / "out.csv.meta.json").read_text())
    assert meta["params"] == "p.toml" and meta["derivatives"] == "savgol (window 7, order 2)"
    assert meta["external_wrenches"][0]["link"] == "tool0"


@pytest.mark.parametrize("path", sorted(SAMPLE_DATA.glob("*.urdf")) + sorted(SAMPLE_DATA.glob("*.toml")),
                         ids=lambda p: p.name)
def test_info_on_every_sample_robot(path):
    result = run("info", path)
    assert result.exit_code == 0
    model = load_robot(path)
    for name in model.joint_names:
        assert name in result.stdout
    assert f"degrees of freedom: {model.dof}" in result.stdout


def test_info_lists_model_warnings(tmp_path):
    robot = tmp_path / "w.urdf"
    robot.write_text("""<robot name="w"><link name="base"/>
<link name="a"><inertial><mass value="1"/>
<inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.5"/></inertial></link>
<link name="b"><inertial><mass value="0"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
<joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="0" velocity="1"/></joint>
<joint name="j2" type="revolute"><parent link="a"/><child link="b"/>
<limit lower="-1" upper="1" effort="1" velocity="0"/></joint>
</robot>""")
    result = run("info", robot)
    assert result.exit_code == 0
    # (a zero-length axis was a sixth warning here; it is now an error: issue 15 item 4, tests/test_hostile.py)
    assert "warnings (4):" in result.stdout
    for text in ("triangle inequality", "effort limit is 0", "velocity limit is 0",
                 "'j2': the body it moves (link 'b') has no positive mass"):
        assert text in result.stdout
    assert "warnings: none" in run("info", ARM).stdout


def test_usage_errors_exit_2(tmp_path):
    output = tmp_path / "o.csv"
    for args in (["--window", "4", "--derive", "savgol"], ["--default-position", "joint2"],
                 ["--derive", "magic"], ["--window", "15"], ["--derive", "spline", "--savgol-order", "2"]):
        result = run("torques", ARM, ARM_TRAJECTORY, "-o", output, *args)
        assert result.exit_code == EXIT_USAGE, args
    assert output_files(tmp_path) == []


# ----- bad input -----------------------------------------------------------------------------------


def bad_input_cases(tmp_path):
    """(name, argv after 'rnecli', the file the message must name, the field it must name)."""
    folder = tmp_path / "in"
    folder.mkdir()

    def file(name, text):
        path = folder / name
        path.write_text(text)
        return path

    good = ARM_TRAJECTORY.read_text().splitlines()
    header, rows = good[0], good[1:]

    def trajectory(name, lines):
        return file(name, "\n".join([header] + lines) + "\n")

    nan_row = rows[5].split(",")
    nan_row[2] = "nan"
    inf_row = rows[7].split(",")
    inf_row[1] = "inf"
    out = tmp_path / "out" / "result.csv"
    # (A floating joint from the root frees the base since issue 12; a planar joint is still rejected.)
    floating = file("floating.urdf", ARM.read_text().replace('type="revolute"', 'type="planar"', 1))
    first_joint = load_robot(ARM).joint_names[0]
    assert header == "time,position/joint1,position/joint2"
    one_joint = file("one_joint.csv", "time,position/joint1\n" + "\n".join(r.rsplit(",", 1)[0] for r in rows) + "\n")
    return out, [
        ("missing joint", ["torques", ARM, one_joint, "-o", out], "one_joint.csv", "joint 'joint2'"),
        ("unknown default joint", ["torques", ARM, ARM_TRAJECTORY, "-o", out, "--default-position", "elbow=0"],
         "--default-position", "elbow"),
        ("unknown wrench link", ["torques", ARM, ARM_TRAJECTORY, "-o", out, "--wrench", "gripper", 0, 0, 1, 0, 0, 0],
         "planar_2link.urdf", "link 'gripper'"),
        ("unknown params joint", ["torques", ARM, ARM_TRAJECTORY, "-o", out, "--params",
                                  file("p.toml", "[joint.elbow]\ndamping = 1.0\n")], "p.toml", "[joint.elbow]"),
        ("unknown payload link", ["torques", ARM, ARM_TRAJECTORY, "-o", out, "--params",
                                  file("q.toml", '[[payload]]\nlink = "hand"\nmass = 1.0\n')],
         "q.toml", "field 'link'"),
        ("nan", ["torques", ARM, trajectory("nan.csv", rows[:5] + [",".join(nan_row)] + rows[6:]), "-o", out],
         "nan.csv", "row 7, column 'position/joint2'"),
        ("inf", ["torques", ARM, trajectory("inf.csv", rows[:7] + [",".join(inf_row)] + rows[8:]), "-o", out],
         "inf.csv", "row 9, column 'position/joint1'"),
        ("time not increasing", ["torques", ARM, trajectory("time.csv", rows[:10] + [rows[9]] + rows[11:]), "-o", out],
         "time.csv", "row 12, column 'time'"),
        ("two samples", ["torques", ARM, trajectory("short.csv", rows[:2]), "-o", out],
         "short.csv", "2 samples: deriving velocities with --derive central needs at least 3"),
        ("malformed urdf", ["torques", file("bad.urdf", "<robot name='x'><link name='a'></robot>"), ARM_TRAJECTORY,
                            "-o", out], "bad.urdf", "line 1"),
        ("bad urdf value", ["torques", file("value.urdf", ARM.read_text().replace('effort="', 'effort="x', 1)),
                            ARM_TRAJECTORY, "-o", out], "value.urdf", f"joint '{first_joint}' <limit effort>"),
        ("malformed DH toml", ["torques", file("robot.toml", "[[joint]\nname = 'j1'\n"), ARM_TRAJECTORY, "-o", out],
         "robot.toml", "malformed TOML"),
        ("malformed params toml", ["torques", ARM, ARM_TRAJECTORY, "-o", out, "--params",
                                   file("params.toml", "damping = = 1\n")], "params.toml", "malformed TOML"),
        ("floating joint", ["torques", floating, ARM_TRAJECTORY, "-o", out], "floating.urdf",
         f"joint '{first_joint}': planar joints are not supported yet"),
        ("missing trajectory", ["torques", ARM, folder / "nothing.csv", "-o", out], "nothing.csv", "no such file"),
        ("info on a bad robot", ["info", floating], "floating.urdf", "not supported yet"),
    ]


def check_bad_input(name, status, stderr, out, source, field):
    lines = stderr.splitlines()
    assert status == EXIT_BAD_INPUT, (name, status, stderr)
    assert len(lines) == 1, (name, stderr)
    assert lines[0].startswith("rnecli: error: "), (name, stderr)
    assert source in lines[0] and field in lines[0], (name, lines[0])
    assert not out.exists(), name
    assert output_files(out.parent) == [], (name, output_files(out.parent))  # no .partial, no sidecar


def test_bad_input_through_cli_runner(tmp_path):
    out, cases = bad_input_cases(tmp_path)
    out.parent.mkdir()
    for name, argv, source, field in cases:
        result = CliRunner().invoke(main, [str(a) for a in argv], catch_exceptions=False)
        check_bad_input(name, result.exit_code, result.stderr, out, source, field)
        assert result.stdout == "", name


# The list of bad inputs, each also run in a real process (a process costs ~1 s of imports,
# yourdfpy → trimesh, so the rest are covered through CliRunner above).
SUBPROCESS_CASES = ("missing joint", "unknown wrench link", "nan", "time not increasing", "two samples",
                    "malformed urdf", "malformed DH toml", "floating joint")


def run_processes(jobs, env, parallel=2):
    """Run (name, argv) jobs as `python -m rnecli.cli argv`, ``parallel`` at a time; returns
    {name: (status, stdout, stderr)}."""
    results = {}
    for start in range(0, len(jobs), parallel):
        batch = [(name, subprocess.Popen([sys.executable, "-m", "rnecli.cli", *map(str, argv)], env=env,
                                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
                 for name, argv in jobs[start:start + parallel]]
        for name, p in batch:  # communicate() drains the pipes: a full pipe would block the child
            stdout, stderr = p.communicate(timeout=120)
            results[name] = (p.returncode, stdout, stderr)
    return results


def test_end_to_end_in_subprocesses(tmp_path):
    """The command in real processes: success to a file and to stdout, and the bad-input cases."""
    out, cases = bad_input_cases(tmp_path)
    out.parent.mkdir()
    cases = [c for c in cases if c[0] in SUBPROCESS_CASES]
    assert len(cases) == len(SUBPROCESS_CASES)
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    good_out = tmp_path / "good.csv"
    jobs = [("ok", ["torques", ARM, ARM_TRAJECTORY, "-o", good_out]),
            ("stdout", ["torques", ARM, ARM_TRAJECTORY, "-o", "-"])] + [(c[0], c[1]) for c in cases]
    results = run_processes(jobs, env)
    status, stdout, stderr = results["ok"]
    assert status == 0 and stdout == "" and f"wrote {good_out}" in stderr
    status, stdout, stderr = results["stdout"]
    assert status == 0
    from_stdout = np.loadtxt(io.StringIO(stdout), delimiter=",", skiprows=1)
    from_file = np.loadtxt(good_out, delimiter=",", skiprows=1)
    np.testing.assert_array_equal(from_stdout, from_file)
    for name, _argv, source, field in cases:
        status, stdout, stderr = results[name]
        check_bad_input(name, status, stderr, out, source, field)
        assert stdout == "", name


def test_mimic_joints_are_not_outputs(tmp_path):
    """Outputs list the independent joints only; the mimic joint's load is in its master's τ."""
    output = tmp_path / "torso.csv"
    result = run("torques", SAMPLE_DATA / "torso_two_arms.urdf", SAMPLE_DATA / "torso_trajectory.csv", "-o", output)
    assert result.exit_code == 0, result.stderr
    model = load_robot(SAMPLE_DATA / "torso_two_arms.urdf")
    header = output.read_text().splitlines()[0].split(",")
    assert [h.split("/", 1)[1] for h in header if h.startswith("effort/")] == list(model.independent_names)
    assert "right_finger_right_joint" not in output.read_text().splitlines()[0]


def test_info_with_params_shows_the_payload(tmp_path):
    params = tmp_path / "p.toml"
    params.write_text('[[payload]]\nlink = "tool0"\nmass = 2.5\n[joint.joint1]\ndamping = 7.25\n')
    base = load_robot(ARM)
    result = run("info", ARM, "--params", params)
    assert result.exit_code == 0
    assert f"total mass: {base.total_mass + 2.5:.6g} kg" in result.stdout
    assert "7.25" in result.stdout


def _robot_for(trajectory):
    prefix = trajectory.name.split("_trajectory")[0]
    return [p for p in sorted(SAMPLE_DATA.glob(f"{prefix}*")) if p.suffix in (".urdf", ".toml")]


@pytest.mark.parametrize("trajectory", sorted(SAMPLE_DATA.glob("*_trajectory*.csv")), ids=lambda p: p.name)
def test_every_sample_trajectory_runs(tmp_path, trajectory):
    robots = _robot_for(trajectory)
    assert robots, f"no sample robot for {trajectory.name}"
    for robot in robots:
        output = tmp_path / f"{robot.stem}.csv"
        result = run("torques", robot, trajectory, "-o", output, "-q")
        assert result.exit_code == 0, result.stderr
        written = read_csv_trajectory(output)
        assert written.joint_names == load_robot(robot).independent_names
        assert np.all(np.isfinite(written.effort))


def test_arm7_measured_effort_is_ours_plus_the_documented_noise(tmp_path):
    """End to end against Pinocchio: arm7_trajectory_full.csv's 'measured' effort was made by
    Pinocchio's RNEA on arm7.urdf, plus the URDF friction, plus N(0, 0.05²) N·m noise drawn from
    numpy's default_rng(20240501) (sample_data/README.md, scripts/make_sample_data.py). With the
    file's exact q̇, q̈, our CLI's effort minus the measured one is exactly that noise, to the
    oracle tolerance."""
    from oracle import record

    output = tmp_path / "arm7.csv"
    result = run("torques", SAMPLE_DATA / "arm7.urdf", SAMPLE_DATA / "arm7_trajectory_full.csv", "-o", output, "-q")
    assert result.exit_code == 0, result.stderr
    computed = read_csv_trajectory(output).effort
    measured = read_csv_trajectory(SAMPLE_DATA / "arm7_trajectory_full.csv").effort
    noise = np.random.default_rng(20240501).normal(0.0, 0.05, size=measured.shape)
    assert record("tau: CLI vs arm7_trajectory_full.csv (pinocchio)", computed, measured - noise) <= 1e-9


def test_torques_retime_and_batch_print_the_model_warnings(tmp_path):
    """The model's sanity warnings (as `info` lists them) go to stderr before a run, one line each
    naming the robot file; --quiet silences them; a sound model prints none."""
    robot = SAMPLE_DATA / "puma560.toml"
    warnings = load_robot(robot).warnings
    assert len(warnings) == 2  # the published PUMA 560 data: a massless link 1, an impossible inertia
    expected = [f"rnecli: warning: {robot}: {w}" for w in warnings]
    result = run("torques", robot, SAMPLE_DATA / "puma560_trajectory.csv", "-o", tmp_path / "o.csv")
    assert result.exit_code == 0
    assert [line for line in result.stderr.splitlines() if line.startswith("rnecli: warning:")] == expected
    quiet = run("torques", robot, SAMPLE_DATA / "puma560_trajectory.csv", "-o", tmp_path / "o.csv", "-q")
    assert quiet.exit_code == 0 and quiet.stderr == ""
    sound = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "a.csv")
    assert sound.exit_code == 0 and "warning" not in sound.stderr
    batch = run("batch", robot, SAMPLE_DATA / "puma560_trajectory.csv", "-d", tmp_path / "b", "-j", "1")
    assert batch.exit_code == 0
    assert [line for line in batch.stderr.splitlines() if line.startswith("rnecli: warning:")] == expected
    path = tmp_path / "path.csv"
    path.write_text("j1,j2,j3,j4,j5,j6\n0,0,0,0,0,0\n0.2,0.1,0.1,0.1,0.1,0.1\n")
    retime = run("retime", robot, path, "-o", tmp_path / "r.csv", "--acceleration-limit", "5", "--dt", "0.01")
    assert retime.exit_code == 0, retime.stderr
    assert [line for line in retime.stderr.splitlines() if line.startswith("rnecli: warning:")] == expected


@pytest.mark.parametrize("suffix", [".csv", ".mcap"])
def test_output_into_a_missing_folder_is_bad_input(tmp_path, suffix):
    """A typo in the output folder: one line naming the folder, exit 3, nothing created (was a
    traceback: the writer that failed to open was closed as if it had opened)."""
    out = tmp_path / "nofolder" / f"x{suffix}"
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", out)
    assert result.exit_code == EXIT_BAD_INPUT, result.stderr
    assert result.stderr.splitlines() == [f"rnecli: error: {out}: cannot write: folder '{out.parent}' does not exist"]
    assert output_files(tmp_path) == []


def test_stdout_closed_early_exits_141_quietly():
    """`rnecli torques ... -o - | head`: the reader stops early. Exit 141 (as a process killed by
    SIGPIPE), no traceback; it was 1, the status that means a bug."""
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    process = subprocess.Popen([sys.executable, "-m", "rnecli.cli", "torques", str(SAMPLE_DATA / "arm7.urdf"),
                                str(SAMPLE_DATA / "arm7_trajectory.csv"), "-o", "-"], env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    assert process.stdout.readline().startswith(b"time,")  # 2501 rows of output: far more than a pipe holds
    process.stdout.close()
    stderr = process.stderr.read().decode()
    assert process.wait(timeout=120) == 141, stderr
    assert stderr == ""


def test_info_tables_stay_aligned_with_long_names():
    """Joint and link names longer than a fixed column (the torso's 'right_shoulder_link ->
    right_upper_arm') used to push the rest of their row out of its columns."""
    lines = run("info", SAMPLE_DATA / "torso_two_arms.urdf").stdout.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("joint "))
    columns = [lines[header].index(t) for t in ("type", "axis", "parent -> child", "range", "effort")]
    model = load_robot(SAMPLE_DATA / "torso_two_arms.urdf")
    for i, line in enumerate(lines[header + 2:header + 2 + model.n_joints]):
        assert line.startswith(model.joint_names[i] + " ")
        assert all(line[c - 1] == " " and line[c] != " " for c in columns), line
    body = next(i for i, line in enumerate(lines) if line.startswith("body (moved by joint)"))
    ends = {len(line) for line in lines[body:body + 1 + model.n_joints]}
    assert len(ends) == 1  # the right-aligned com column ends at one place


def test_info_names_the_fixed_frames_loads_can_use():
    """--wrench arm7_tcp works, so info must show that arm7_tcp exists (a merged fixed link)."""
    stdout = run("info", SAMPLE_DATA / "arm7.urdf").stdout
    assert "fixed frames (for --wrench and payloads): arm7_hand (on arm7_link7), arm7_tcp (on arm7_link7)" in stdout


def test_a_trajectory_in_degrees_read_as_radians_is_flagged(tmp_path):
    """Positions beyond a full turn on a revolute joint: most likely degrees without --degrees."""
    t = np.linspace(0, 1, 50)
    q = np.column_stack([np.degrees(0.5 * np.sin(3 * t)), 0.1 * t])  # joint1 in degrees, joint2 small
    path = tmp_path / "deg.csv"
    path.write_text("time,joint1,joint2\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in
                                                    zip(t.tolist(), q[:, 0].tolist(), q[:, 1].tolist())))
    result = run("torques", ARM, path, "-o", tmp_path / "o.csv")
    assert result.exit_code == 0
    warnings = [line for line in result.stderr.splitlines() if "warning" in line]
    assert warnings == [f"rnecli: warning: {path}: revolute joints beyond a full turn (|q| > 2π rad): "
                        f"'joint1' {np.abs(q[:, 0]).max():.4g} rad; if the file is in degrees, use --degrees"]
    for extra in (["--degrees"], ["-q"]):
        assert "warning" not in run("torques", ARM, path, "-o", tmp_path / "o.csv", *extra).stderr
    assert "warning" not in run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv").stderr


@pytest.mark.parametrize("option", [["--format", "json"], ["--output-topic", "/x"], ["--absolute-time"],
                                    ["--time-source", "log"], ["--salvage"], ["--reorder-window", "2"]])
def test_mcap_options_on_a_csv_run_are_usage_errors(tmp_path, option):
    """They were silently ignored on CSV → CSV, so a user believed e.g. --absolute-time had worked."""
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", *option)
    assert result.exit_code == EXIT_USAGE
    assert f"Invalid value for {option[0]}: only applies to" in result.stderr
    assert output_files(tmp_path) == []


@pytest.mark.parametrize("case", ["-o = trajectory", "--report = trajectory", "--report = -o", "--rerun = -o",
                                  "-o = robot", "retime -o = path"])
def test_an_output_that_would_overwrite_an_input_or_output_is_refused(tmp_path, case):
    """`--report motion.csv` (meant: motion.json) replaced the trajectory with a JSON report."""
    trajectory = tmp_path / "motion.csv"
    trajectory.write_bytes(ARM_TRAJECTORY.read_bytes())
    robot = tmp_path / "robot.urdf"
    robot.write_bytes(ARM.read_bytes())
    out = tmp_path / "out.csv"
    argv, option, clobbered = {
        "-o = trajectory": (["torques", robot, trajectory, "-o", trajectory], "-o", trajectory),
        "--report = trajectory": (["torques", robot, trajectory, "-o", out, "--report", trajectory], "--report",
                                  trajectory),
        "--report = -o": (["torques", robot, trajectory, "-o", out, "--report", tmp_path / "." / "out.csv"],
                          "--report", None),
        "--rerun = -o": (["torques", robot, trajectory, "-o", out, "--rerun", out], "--rerun", None),
        "-o = robot": (["torques", robot, trajectory, "-o", robot], "-o", robot),
        "retime -o = path": (["retime", robot, trajectory, "-o", trajectory, "--acceleration-limit", "5"], "-o",
                             trajectory),
    }[case]
    before = {p: p.read_bytes() for p in (trajectory, robot)}
    result = run(*argv)
    assert result.exit_code == EXIT_USAGE, result.stderr
    assert f"Invalid value for {option}: " in result.stderr and "would be overwritten" in result.stderr
    assert {p: p.read_bytes() for p in (trajectory, robot)} == before
    assert output_files(tmp_path) == ["motion.csv", "robot.urdf"]


@pytest.mark.parametrize("option", [["--acceleration-limit", "-1"], ["--dt", "0"], ["--start-velocity", "2"],
                                    ["--end-velocity", "-0.5"], ["--velocity-scale", "0"], ["--effort-scale", "-1"]])
def test_retime_option_out_of_range_is_a_usage_error(tmp_path, option):
    """A bad number on the command line is status 2 (as --threads 0 is), not 3 (bad input file)."""
    argv = ["--acceleration-limit", "10", *option] if option[0] != "--acceleration-limit" else option
    result = run("retime", ARM, ARM_TRAJECTORY, "-o", tmp_path / "o.csv", *argv)
    assert result.exit_code == EXIT_USAGE and f"Invalid value for '{option[0]}'" in result.stderr
    assert output_files(tmp_path) == []


@pytest.mark.parametrize("output", ["-", "out.csv"])
def test_ctrl_c_says_what_was_left(tmp_path, monkeypatch, output):
    """Ctrl-C: exit 130, no file left; with -o - the CSV already piped out cannot be taken back,
    so the message says it is incomplete instead of claiming no partial output was kept."""
    import rnecli.run

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(rnecli.run, "run_torques", interrupted)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["torques", str(ARM), str(ARM_TRAJECTORY), "-o", output])
    assert result.exit_code == 130
    expected = ("rnecli: interrupted; the CSV on standard output is incomplete (no partial output file was kept)"
                if output == "-" else "rnecli: interrupted; no partial output was kept")
    assert result.stderr.splitlines() == [expected]
    assert output_files(tmp_path) == []


def test_default_position_for_a_joint_in_the_file_wins_with_a_warning(tmp_path):
    """The option is explicit: it holds the joint even when the file has it (as MCAP input does), and says so."""
    import pyarrow.csv as pacsv

    out = tmp_path / "held.csv"
    result = subprocess.run([sys.executable, "-m", "rnecli.cli", "torques", str(ARM), str(ARM_TRAJECTORY),
                             "-o", str(out), "--default-position", "joint2=0.25", "--table-format", "json"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "rnecli: warning: --default-position joint2: the trajectory has joint 'joint2' too" in result.stderr
    table = pacsv.read_csv(out)
    assert set(table.column("position/joint2").to_pylist()) == {0.25}
    assert set(table.column("velocity/joint2").to_pylist()) == {0.0}


# ----- the option declarations (rnecli/cli/options.py) -----------------------------------------------


def test_every_option_is_declared_once():
    """Each option name appears in exactly one ``click.option(...)`` of rnecli/cli/, and every
    command's options are among those declarations (a command shows an option's one declaration,
    with its own help text where it words it differently)."""
    import re

    declared = []
    for path in sorted((ROOT / "rnecli" / "cli").glob("*.py")):
        for match in re.finditer(r'click\.option\(((?:\s*"[^"]*",)+)', path.read_text()):
            declared += [name.split("/")[0] for name in re.findall(r'"([^"]*)"', match.group(1))
                         if name.startswith("--")]
    assert declared and sorted({n for n in declared if declared.count(n) > 1}) == []
    used = {opt for command in main.commands.values() for p in command.params for opt in p.opts
            if opt.startswith("--") and opt != "--help"}
    assert used <= set(declared), sorted(used - set(declared))
    assert {"--params", "--topic", "--fail-on-limit", "--output", "--quiet", "--output-topic"} <= used


def test_option_defaults_are_the_option_groups_defaults():
    """What a command parses when nothing is given is the default of the group field it fills
    (both from rnecli.defaults), so ``--help`` and a typed object built in code cannot disagree."""
    from rnecli import defaults
    from rnecli.cli import options

    groups = [options.TorqueModel, options.McapInput, options.McapOutput, options.RetimeLimits, options.Rerun,
              options.Analysis, options.Performance]
    field_defaults = {name: getattr(g, name) for g in groups for name in g.FIELDS if name != "changed"}
    checked = 0
    for name, command in main.commands.items():
        ctx = command.make_context(name, [], resilient_parsing=True)
        for param in command.params:
            if param.name in field_defaults:
                assert ctx.params[param.name] == field_defaults[param.name], (name, param.name)
                checked += 1
    assert checked > 60
    assert options.McapOutput().output_topic == defaults.OUTPUT_TOPIC
    assert options.TorqueModel().gravity == defaults.GRAVITY


def test_option_groups_behave_as_frozen_records():
    """An option group (a plain class, not a dataclass: see OptionGroup) is made from keywords with
    its defaults for the rest, refuses unknown keywords and assignment, compares and hashes by value,
    and ``replace`` makes a changed copy; a group declared without a default is refused at once."""
    from rnecli.cli import options

    group = options.McapInput(topics=("/a",), salvage=True)
    assert group.FIELDS == ("topics", "time_source", "salvage", "reorder_window", "absolute_time", "changed")
    assert group.time_source == options.McapInput.time_source and group.changed == ()
    assert group == options.McapInput(topics=("/a",), salvage=True) != options.McapInput()
    assert hash(group) == hash(options.McapInput(topics=("/a",), salvage=True))
    assert group != options.McapOutput() and group.replace(salvage=False) == options.McapInput(topics=("/a",))
    assert group.salvage is True  # replace made a copy
    assert repr(options.Window()) == "Window(start=None, end=None, every=1, changed=())"
    with pytest.raises(AttributeError):
        group.salvage = False  # type: ignore[misc]
    with pytest.raises(AttributeError):
        del group.salvage
    with pytest.raises(TypeError, match="unexpected keyword argument 'salvge'"):
        options.McapInput(salvge=True)
    with pytest.raises(TypeError, match="needs a default"):
        type("Broken", (options.OptionGroup,), {"__annotations__": {"x": "int", "changed": "tuple"}, "changed": ()})
    every = [g for g in vars(options).values()
             if isinstance(g, type) and issubclass(g, options.OptionGroup) and g is not options.OptionGroup]
    assert len(every) == 15 and all(g.FIELDS[-1] == "changed" for g in every)


def test_option_groups_are_typed_objects_with_the_changed_options():
    """``from_params`` builds a group's frozen object; ``changed`` lists the options given on the
    command line (click's get_parameter_source) with a value other than their default."""
    import click

    from rnecli.cli.options import McapInput, McapOutput, mcap_options

    seen = {}

    @click.command()
    @mcap_options()
    @click.pass_context
    def probe(ctx, **_):
        seen["in"], seen["out"] = McapInput.from_params(ctx), McapOutput.from_params(ctx)

    result = CliRunner().invoke(probe, ["--time-source", "auto", "--topic", "/a", "--salvage", "--format", "cdr"])
    assert result.exit_code == 0, result.output
    assert seen["in"] == McapInput(topics=("/a",), salvage=True, changed=("topics", "salvage"))
    assert seen["out"] == McapOutput()  # --format cdr: given, but its default
    assert seen["in"].reader_options(changed_only=True) == {"topics": ("/a",), "salvage": True}


@pytest.mark.parametrize("option", [["--time-source", "auto"], ["--reorder-window", "1"], ["--format", "cdr"],
                                    ["--output-topic", "/rnecli/joint_states"], ["--window", "11"],
                                    ["--savgol-order", "3"], ["--dt", "0.001"], ["--torque-limits"],
                                    ["--velocity-scale", "1.0"]])
def test_an_option_given_with_its_default_value_changes_nothing(tmp_path, option):
    """On a CSV → CSV run without --retime or --derive savgol these options do not apply; given
    with their default value they change nothing, so they are accepted and the result is the same
    (as before the options were declared in groups; any other value is a usage error)."""
    reference, out = tmp_path / "reference.csv", tmp_path / "out.csv"
    assert run("torques", ARM, ARM_TRAJECTORY, "-o", reference, "-q").exit_code == 0
    result = run("torques", ARM, ARM_TRAJECTORY, "-o", out, "-q", *option)
    assert result.exit_code == 0, result.stderr
    assert out.read_bytes() == reference.read_bytes()
    # the same metadata but for the command line, which it records (issue 16)
    ours, theirs = (json.loads((tmp_path / name).read_text()) for name in ("out.csv.meta.json",
                                                                          "reference.csv.meta.json"))
    assert ours.pop("argv")[-len(option):] == option and theirs.pop("argv")[-1] == "-q"
    assert ours == theirs
