"""Rerun recordings (``--rerun FILE.rrd``), read back with rerun-sdk's own reader.

Oracles: the CSV output of the same run (the scalar series must equal it bit for bit: Rerun
stores scalars as float64), our forward kinematics (``body_poses``) for the poses that rerun's
URDF support computes from the logged joint transforms, and a closed-form DH product for the PUMA.
Rerun stores transforms as float32 (2⁻²⁴ ≈ 6e-8 relative): composing ≤ 10 of them with lengths
≤ 1 m gives errors of a few 1e-7, so poses are compared with an absolute tolerance of 2e-6.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest
from click.testing import CliRunner

pytest.importorskip("rerun")

from rnecli.cli import main  # noqa: E402
from rnecli.dynamics import body_poses, expand_mimic, inverse_dynamics  # noqa: E402
from rnecli.loaders import load_robot  # noqa: E402

SAMPLES = Path(__file__).resolve().parent.parent / "sample_data"
POSE_TOL = 2e-6  # m and (rotation matrix entries): float32 storage, see the module docstring


# ----- reading a recording -----------------------------------------------------------------------

def read_recording(path):
    """{entity path: {"static": bool, "time": (N,) s or None, column name: list of values}}, chunks of
    one entity concatenated in time order, using rerun's own .rrd reader."""
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for chunk in RrdReader(str(path)).stream().to_chunks():
        batch = chunk.to_record_batch()
        columns = {name: batch.column(name).to_pylist() for name in batch.schema.names
                   if name not in ("rerun.controls.RowId", "time")}
        entry = out.setdefault(chunk.entity_path, {"static": chunk.is_static, "time": None})
        if "time" in batch.schema.names:
            seconds = batch.column("time").cast("int64").to_numpy() * 1e-9  # Duration(ns)
            entry["time"] = seconds if entry["time"] is None else np.concatenate([entry["time"], seconds])
        for name, values in columns.items():
            entry.setdefault(name, []).extend(values)
    for entry in out.values():
        if entry["time"] is not None and entry["time"].size > 1:
            order = np.argsort(entry["time"], kind="stable")
            entry["time"] = entry["time"][order]
            for name, values in list(entry.items()):
                if name not in ("static", "time") and len(values) == order.size:
                    entry[name] = [values[k] for k in order]
    return out


def scalars(entry) -> np.ndarray:
    return np.array([v[0] for v in entry["Scalars:scalars"]], dtype=float)


def quat_matrix(xyzw):
    x, y, z, w = xyzw
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _row_transform(entry, k):
    translation = np.array(entry["Transform3D:translation"][k][0], dtype=float)
    if entry.get("Transform3D:quaternion") and entry["Transform3D:quaternion"][k]:
        rotation = quat_matrix(np.array(entry["Transform3D:quaternion"][k][0], dtype=float))
    else:
        # Rerun stores mat3x3 column-major.
        rotation = np.array(entry["Transform3D:mat3x3"][k][0], dtype=float).reshape(3, 3).T
    return entry["Transform3D:parent_frame"][k][0], entry["Transform3D:child_frame"][k][0], rotation, translation


def frame_edges_at(recording, t):
    """child frame → (parent frame, R, p) from every static transform, then the latest temporal
    transform at time ``t`` (temporal ones override static ones of the same child frame)."""
    edges = {}
    for entry in recording.values():
        if "Transform3D:child_frame" in entry and entry["static"]:
            for k in range(len(entry["Transform3D:child_frame"])):
                parent, child, R, p = _row_transform(entry, k)
                edges[child] = (parent, R, p)
    for entry in recording.values():
        if "Transform3D:child_frame" in entry and not entry["static"]:
            k = int(np.searchsorted(entry["time"], t + 1e-12, side="right")) - 1
            assert k >= 0
            parent, child, R, p = _row_transform(entry, k)
            edges[child] = (parent, R, p)
    return edges


def world_pose(edges, frame, root):
    R, p = np.eye(3), np.zeros(3)
    seen = 0
    while frame != root:
        parent, R_edge, p_edge = edges[frame]
        R, p = R_edge @ R, R_edge @ p + p_edge
        frame = parent
        seen += 1
        assert seen < 100, "transform cycle"
    return R, p


def check_poses(recording, model, q, t):
    """Every body's world pose from the recording's transforms equals our FK of q at time t."""
    edges = frame_edges_at(recording, t)
    R_fk, p_fk = body_poses(model, expand_mimic(model, q[None, :]))
    for i, link in enumerate(model.link_names):
        R, p = world_pose(edges, link, model.base_link)
        np.testing.assert_allclose(p, p_fk[0, i], rtol=0, atol=POSE_TOL, err_msg=link)
        np.testing.assert_allclose(R, R_fk[0, i], rtol=0, atol=POSE_TOL, err_msg=link)
    for name, frame in model.frames.items():
        if frame.body < 0:
            continue
        R, p = world_pose(edges, name, model.base_link)
        Rb, pb = R_fk[0, frame.body], p_fk[0, frame.body]
        np.testing.assert_allclose(p, Rb @ frame.translation + pb, rtol=0, atol=POSE_TOL, err_msg=name)
        np.testing.assert_allclose(R, Rb @ frame.rotation, rtol=0, atol=POSE_TOL, err_msg=name)


def read_csv(path):
    table = pacsv.read_csv(path)
    return {name: table.column(name).to_numpy() for name in table.column_names}


def run_cli(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return result


def verify_with_rerun_cli(path):
    from rnecli.recording import viewer_executable
    exe = viewer_executable()
    if exe is None:
        pytest.skip("no rerun executable")
    done = subprocess.run([exe, "rrd", "verify", str(path)], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


# ----- the tests --------------------------------------------------------------------------------

def test_arm7_recording_matches_csv_and_forward_kinematics(tmp_path):
    out, rrd = tmp_path / "arm7.csv", tmp_path / "arm7.rrd"
    result = run_cli("torques", SAMPLES / "arm7.urdf", SAMPLES / "arm7_trajectory_full.csv", "-o", out,
                     "--wrenches", "--rerun", rrd, "--rerun-wrenches")
    assert result.exit_code == 0, result.output
    assert f"wrote {rrd}" in result.stderr and "open it with: rerun" in result.stderr
    verify_with_rerun_cli(rrd)
    assert not [p for p in os.listdir(tmp_path) if p.endswith(".partial")]
    model = load_robot(SAMPLES / "arm7.urdf")
    csv = read_csv(out)
    rec = read_recording(rrd)
    T = csv["time"].size
    assert T == 2501
    given = read_csv(SAMPLES / "arm7_trajectory_full.csv")  # its effort columns are measured efforts
    for quantity in ("position", "velocity", "acceleration", "effort", "measured_effort"):
        for joint in model.independent_names:
            entry = rec[f"/{quantity}/{joint}"]
            assert entry["time"].size == T
            np.testing.assert_allclose(entry["time"], csv["time"], rtol=0, atol=5e-10)
            expected = given[f"effort/{joint}"] if quantity == "measured_effort" else csv[f"{quantity}/{joint}"]
            np.testing.assert_array_equal(scalars(entry), expected)
            assert rec[f"/{quantity}/{joint}"]["static"] is False
    for quantity, qualifier in (("position", ""), ("effort", " computed"), ("measured_effort", " measured")):
        names = [n[0] for e, v in rec.items() if e.startswith(f"/{quantity}/") for n in v.get("SeriesLines:names", [])
                 if n]
        assert sorted(names) == sorted(j + qualifier for j in model.independent_names)
    for k, joint in enumerate(model.independent_names):
        measured, computed = given[f"effort/{joint}"], csv[f"effort/{joint}"]
        np.testing.assert_array_equal(scalars(rec[f"/residual/{joint}"]), measured - computed)
        if f"residual/{joint}" in csv:  # the analysis feature writes residual columns too
            np.testing.assert_array_equal(scalars(rec[f"/residual/{joint}"]), csv[f"residual/{joint}"])
        qd = csv[f"velocity/{joint}"]
        i = model.independent[k]
        np.testing.assert_array_equal(scalars(rec[f"/friction/{joint}"]),
                                      model.damping[i] * qd + model.friction[i] * np.sign(qd))
        upper, lower = rec[f"/effort_limit/{joint}/upper"], rec[f"/effort_limit/{joint}/lower"]
        assert set(scalars(upper)) == {model.effort_limit[i]} and set(scalars(lower)) == {-model.effort_limit[i]}
        assert upper["time"][0] == 0.0 and upper["time"][-1] == pytest.approx(5.0, abs=1e-9)
    # Geometry: the URDF's visuals, loaded by rerun, and one pose per 1/100 s.
    assert any(e.startswith("/arm7/visual_geometries/arm7_link3/") for e in rec)
    for joint in model.joint_names:
        assert rec[f"/transforms/{joint}"]["time"].size == 501
    # Poses at a chosen time (a geometry sample: every 5th of the 500 Hz log).
    k = 1235
    t = csv["time"][k]
    q = np.array([csv[f"position/{j}"][k] for j in model.independent_names])
    check_poses(rec, model, q, t)
    # Reaction force arrows = the CSV's joint forces × the scale named in the summary.
    blueprints = __import__("rerun.chunk", fromlist=["RrdReader"]).RrdReader(str(rrd)).blueprints()
    assert len(blueprints) == 1  # the default layout travels with the file
    summary = rec["/summary"]["TextDocument:text"][0][0]
    for word in ("arm7.urdf", "gravity: (0, 0, -9.81)", "friction: on", "derivatives: given in the input",
                 "arm7_joint2", "501 poses"):
        assert word in summary
    scale = 0.5 / (model.total_mass * 9.81)
    arrows = rec["/wrenches/arm7_joint2/force"]
    g = int(np.searchsorted(arrows["time"], t - 1e-9))
    force = np.array([csv[f"force/arm7_joint2/{c}"][k] for c in "xyz"])
    np.testing.assert_allclose(np.array(arrows["Arrows3D:vectors"][g][0]), force * scale, rtol=1e-6, atol=1e-9)


def test_mimic_tree_with_decimation_and_lower_rate(tmp_path):
    """The torso's mimic finger moves with its master; --rerun-decimate / --rerun-max-rate counts;
    wrench arrows computed by the recorder itself (no --wrenches) equal inverse dynamics."""
    out, rrd = tmp_path / "torso.csv", tmp_path / "torso.rrd"
    result = run_cli("torques", SAMPLES / "torso_two_arms.urdf", SAMPLES / "torso_trajectory.csv", "-o", out,
                     "--rerun", rrd, "--rerun-decimate", 4, "--rerun-max-rate", 25, "--rerun-wrenches", "-q")
    assert result.exit_code == 0, result.output
    model = load_robot(SAMPLES / "torso_two_arms.urdf")
    assert np.any(model.mimic_master >= 0)
    csv = read_csv(out)
    rec = read_recording(rrd)
    T = csv["time"].size  # 1001 samples over 4 s
    joint = model.independent_names[0]
    np.testing.assert_allclose(rec[f"/effort/{joint}"]["time"], csv["time"][::4], rtol=0, atol=5e-10)
    np.testing.assert_array_equal(scalars(rec[f"/effort/{joint}"]), csv[f"effort/{joint}"][::4])
    assert rec[f"/position/{joint}"]["time"].size == len(range(0, T, 4))
    assert "/measured_effort/" + joint not in rec and "/residual/" + joint not in rec
    mimic = model.joint_names[int(np.flatnonzero(model.mimic_master >= 0)[0])]
    geometry_time = rec[f"/transforms/{mimic}"]["time"]
    assert geometry_time.size == 101  # 4 s at 25 Hz, both ends
    np.testing.assert_allclose(geometry_time, np.arange(101) * 0.04, rtol=0, atol=1e-9)
    k = int(np.flatnonzero(np.isclose(csv["time"], 2.44))[0])
    q = np.array([csv[f"position/{j}"][k] for j in model.independent_names])
    check_poses(rec, model, q, csv["time"][k])
    # Recorder-computed reaction forces.
    qs = np.array([[csv[f"{n}/{j}"][k] for j in model.independent_names]
                   for n in ("position", "velocity", "acceleration")])
    forces = inverse_dynamics(model, qs[0:1], qs[1:2], qs[2:3], wrenches=True).joint_force[0]
    scale = 0.5 / (model.total_mass * 9.81)
    for m, name in enumerate(model.independent_names):
        entry = rec[f"/wrenches/{name}/force"]
        g = int(np.searchsorted(entry["time"], csv["time"][k] - 1e-9))
        np.testing.assert_allclose(np.array(entry["Arrows3D:vectors"][g][0]), forces[m] * scale,
                                   rtol=1e-6, atol=1e-9)


def _dh_product(rows, q):
    """Closed-form standard DH chain, written from the convention in puma560.toml's header."""
    T = np.eye(4)
    for row, qi in zip(rows, q):
        theta = qi + row.get("offset", 0.0)
        ct, st = math.cos(theta), math.sin(theta)
        ca, sa = math.cos(row.get("alpha", 0.0)), math.sin(row.get("alpha", 0.0))
        a, d = row.get("a", 0.0), row.get("d", 0.0)
        T = T @ np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                          [0, sa, ca, d], [0, 0, 0, 1.0]])
    return T


def test_dh_robot_gets_generated_geometry(tmp_path):
    import tomllib
    out, rrd = tmp_path / "puma.csv", tmp_path / "puma.rrd"
    result = run_cli("torques", SAMPLES / "puma560.toml", SAMPLES / "puma560_trajectory.csv", "-o", out,
                     "--rerun", rrd, "-q")
    assert result.exit_code == 0, result.output
    verify_with_rerun_cli(rrd)
    model = load_robot(SAMPLES / "puma560.toml")
    csv = read_csv(out)
    rec = read_recording(rrd)
    assert any(e.startswith(f"/{model.name}/links/") and "LineStrips3D:strips" in v for e, v in rec.items())
    k = 775  # t = 3.1 s: a geometry sample (100 Hz of a 250 Hz log)
    q = np.array([csv[f"position/{j}"][k] for j in model.independent_names])
    check_poses(rec, model, q, csv["time"][k])
    # Independent oracle: the DH product of the TOML's own rows.
    rows = tomllib.loads((SAMPLES / "puma560.toml").read_text())["joint"]
    R, p = world_pose(frame_edges_at(rec, csv["time"][k]), f"link{len(rows)}", model.base_link)
    T = _dh_product(rows, q)
    np.testing.assert_allclose(p, T[:3, 3], rtol=0, atol=POSE_TOL)
    np.testing.assert_allclose(R, T[:3, :3], rtol=0, atol=POSE_TOL)


def _planar_variant(tmp_path, edit):
    text = (SAMPLES / "planar_2link.urdf").read_text()
    changed = edit(text)
    assert changed != text
    path = tmp_path / "variant.urdf"
    path.write_text(changed)
    return path


def test_missing_mesh_warns_and_run_succeeds(tmp_path):
    robot = _planar_variant(tmp_path, lambda s: s.replace(
        "<geometry><cylinder radius=\"0.03\" length=\"1.0\"/></geometry>",
        "<geometry><mesh filename=\"meshes/link1.stl\"/></geometry>", 1))
    out, rrd = tmp_path / "out.csv", tmp_path / "out.rrd"
    result = run_cli("torques", robot, SAMPLES / "planar_2link_trajectory.csv", "-o", out, "--rerun", rrd)
    assert result.exit_code == 0, result.output
    assert "link 'link1': mesh file 'meshes/link1.stl' not found" in result.stderr
    assert out.is_file()
    verify_with_rerun_cli(rrd)
    rec = read_recording(rrd)
    model = load_robot(robot)
    assert all(f"/transforms/{j}" in rec for j in model.joint_names)
    assert any(e.startswith("/planar_2link/visual_geometries/link2/") for e in rec)  # the others still drawn


def test_urdf_rejected_by_rerun_falls_back_to_generated_geometry(tmp_path):
    # URDF requires all six inertia attributes; rnecli's reader takes the missing ones as 0, rerun's refuses.
    robot = _planar_variant(tmp_path, lambda s: s.replace('ixy="0.0" ixz="0.0"', "", 1))
    load_robot(robot)  # rnecli accepts it
    out, rrd = tmp_path / "out.csv", tmp_path / "out.rrd"
    result = run_cli("torques", robot, SAMPLES / "planar_2link_trajectory.csv", "-o", out, "--rerun", rrd)
    assert result.exit_code == 0, result.output
    assert "rerun cannot load this URDF" in result.stderr and "missing field `ixy`" in result.stderr
    assert out.is_file() and read_csv(out)["time"].size > 0
    verify_with_rerun_cli(rrd)
    rec = read_recording(rrd)
    model = load_robot(robot)
    assert any(e.startswith(f"/{model.name}/links/") for e in rec)
    k = 400
    csv = read_csv(out)
    q = np.array([csv[f"position/{j}"][k] for j in model.independent_names])
    check_poses(rec, model, q, csv["time"][k])


def test_failed_run_leaves_no_recording(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("time,position/no_such_joint\n0,0\n0.1,0\n0.2,0\n")
    rrd = tmp_path / "out.rrd"
    result = run_cli("torques", SAMPLES / "planar_2link.urdf", bad, "-o", tmp_path / "out.csv", "--rerun", rrd)
    assert result.exit_code == 3, result.output
    assert sorted(os.listdir(tmp_path)) == ["bad.csv"]


def test_spawn_without_display_says_so(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    out = tmp_path / "out.csv"
    result = run_cli("torques", SAMPLES / "planar_2link.urdf", SAMPLES / "planar_2link_trajectory.csv",
                     "-o", out, "--spawn")
    assert result.exit_code == 2
    assert "cannot start the Rerun viewer" in result.stderr and "--rerun FILE.rrd" in result.stderr
    assert not out.exists()


def test_rerun_wrenches_needs_a_recording(tmp_path):
    result = run_cli("torques", SAMPLES / "planar_2link.urdf", SAMPLES / "planar_2link_trajectory.csv",
                     "-o", tmp_path / "o.csv", "--rerun-wrenches")
    assert result.exit_code == 2 and "--rerun-wrenches" in result.stderr


def test_rerun_is_imported_only_for_a_recording():
    code = ("import sys, rnecli.cli, rnecli.run, rnecli.recording; "
            "print(any(m == 'rerun' or m.startswith('rerun.') for m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parent.parent)})
    assert done.stdout.strip() == "False", done.stderr


def test_record_one_in_memory_result(tmp_path):
    """``RerunRecorder.record``: for commands (retime) that compute one result in memory."""
    from rnecli.pipeline import TorqueOptions, compute_torques
    from rnecli.recording import RerunRecorder
    from rnecli.trajectory import Trajectory

    model = load_robot(SAMPLES / "planar_2link.urdf")
    t = np.linspace(0.0, 1.0, 51)
    q = np.column_stack([np.sin(t), 0.5 * t**2])
    chunk = compute_torques(model, Trajectory(t, model.independent_names, q), TorqueOptions())
    rrd = tmp_path / "one.rrd"
    with RerunRecorder(model, SAMPLES / "planar_2link.urdf", path=rrd, max_rate=10) as recorder:
        recorder.record(chunk, trajectory_name="retimed path", derivatives="from the retimed spline")
    rec = read_recording(rrd)
    joint = model.independent_names[1]
    np.testing.assert_array_equal(scalars(rec[f"/effort/{joint}"]), chunk.result.tau[:, 1])
    assert rec[f"/transforms/{joint}"]["time"].size == 11
    summary = rec["/summary"]["TextDocument:text"][0][0]
    assert "retimed path" in summary and "from the retimed spline" in summary
    assert sorted(os.listdir(tmp_path)) == ["one.rrd"]


def test_recording_file_gets_a_new_files_permissions(tmp_path):
    """The .rrd goes through io.atomic.AtomicPath: written under a temporary name (0o600 while it is
    written), then renamed into place with the permissions any new file gets (0o666 less the umask)."""
    from rnecli.io.atomic import AtomicPath

    old = os.umask(0o027)
    try:
        rrd = tmp_path / "perm.rrd"
        result = run_cli("torques", SAMPLES / "planar_2link.urdf", SAMPLES / "planar_2link_trajectory.csv",
                         "-o", tmp_path / "out.csv", "--rerun", rrd, "-q")
        assert result.exit_code == 0, result.stderr
        assert rrd.stat().st_mode & 0o777 == 0o640
        with AtomicPath(tmp_path / "kept.bin") as temporary:
            assert temporary.path.parent == tmp_path and temporary.path.name.endswith(".partial")
            temporary.path.write_bytes(b"x")
        kept = tmp_path / "kept.bin"
        assert kept.read_bytes() == b"x" and kept.stat().st_mode & 0o777 == 0o640
        with pytest.raises(RuntimeError):
            with AtomicPath(tmp_path / "lost.bin") as temporary:
                temporary.path.write_bytes(b"x")
                raise RuntimeError("the writer failed")
        discarded = AtomicPath(tmp_path / "never.bin")
        discarded.discard()
        discarded.commit()  # the first of commit/discard wins
    finally:
        os.umask(old)
    assert sorted(os.listdir(tmp_path)) == ["kept.bin", "out.csv", "out.csv.meta.json", "perm.rrd"]


def test_spawn_viewer_that_exits_at_once(tmp_path, monkeypatch):
    """A display is set but the viewer dies on start (e.g. no X server there): a clear message before
    any work, nothing written."""
    import rerun

    import rnecli.recording.viewer as viewer

    monkeypatch.setenv("DISPLAY", ":99")
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.setattr(rerun, "spawn", lambda **kwargs: None)
    monkeypatch.setattr(viewer, "port_open", lambda port: False)
    out = tmp_path / "out.csv"
    result = run_cli("torques", SAMPLES / "planar_2link.urdf", SAMPLES / "planar_2link_trajectory.csv",
                     "-o", out, "--spawn", "--rerun", tmp_path / "also.rrd")
    assert result.exit_code == 2
    assert "exited before accepting connections" in result.stderr
    assert sorted(os.listdir(tmp_path)) == []


def test_retime_command_records_the_retimed_trajectory(tmp_path):
    """``rnecli retime --rerun``: the recording holds the retimed samples and the torques they need."""
    out, rrd = tmp_path / "retimed.csv", tmp_path / "retimed.rrd"
    result = run_cli("retime", SAMPLES / "arm7.urdf", SAMPLES / "arm7_path.csv", "-o", out,
                     "--acceleration-limit", 10, "--rerun", rrd, "-q")
    assert result.exit_code == 0, result.output
    table = read_csv(out)
    rec = read_recording(rrd)
    joint = "arm7_joint3"
    np.testing.assert_array_equal(scalars(rec[f"/position/{joint}"]), table[f"position/{joint}"])
    np.testing.assert_allclose(rec[f"/position/{joint}"]["time"], table["time"], rtol=0, atol=1e-9)
    assert "retimed (toppra)" in rec["/summary"]["TextDocument:text"][0][0]
    assert sorted(os.listdir(tmp_path)) == sorted(["retimed.csv", "retimed.csv.meta.json", "retimed.rrd"])
