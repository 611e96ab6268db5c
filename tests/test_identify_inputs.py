"""rnecli identify's inputs beyond a CSV with effort: known constant loads (--wrench, subtracted, not
identified), MCAP logs read with the torques command's reader options (--topic), and the --rerun
recording (measured, model-before and model-after torques per joint)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.dynamics import ExternalWrench, inverse_dynamics
from rnecli.loaders import load_robot

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "sample_data" / "arm7.urdf"
RATE = 200.0
NOISE = 0.02  # N·m
PAYLOAD = """[link.arm7_tcp]
mass = 1.5
com = [0.01, -0.02, 0.05]
inertia = [0.004, 0.0, 0.0, 0.005, 0.0, 0.003]
"""


def motion(model, rng, duration=30.0, harmonics=6, base=0.1):
    t = np.arange(int(duration * RATE)) / RATE
    lower, upper = model.lower[model.independent], model.upper[model.independent]
    center, half = 0.5 * (lower + upper), 0.4 * (upper - lower)
    w = 2 * np.pi * base * np.arange(1, harmonics + 1)
    a, b = rng.normal(size=(2, model.dof, harmonics)) / np.arange(1, harmonics + 1)
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
    q, qd, qdd = s @ a.T + c @ b.T, (c * w) @ a.T - (s * w) @ b.T, -(s * w**2) @ a.T - (c * w**2) @ b.T
    k = np.abs(q).max(axis=0) / half
    return t, q / k + center, qd / k, qdd / k


def write_csv(path, names, t, q, qd, qdd, effort):
    columns = {"time": t}
    for quantity, values in (("position", q), ("velocity", qd), ("acceleration", qdd), ("effort", effort)):
        columns.update({f"{quantity}/{n}": values[:, j] for j, n in enumerate(names)})
    np.savetxt(path, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns),
               comments="", fmt="%.17g")


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_a_known_constant_load_is_subtracted(tmp_path):
    model = load_robot(ARM)
    rng = np.random.default_rng(5)
    t, q, qd, qdd = motion(model, rng)
    load = ExternalWrench("arm7_tcp", np.array([5.0, -3.0, 20.0]), np.array([0.5, 0.2, -0.4]))
    tau = inverse_dynamics(model, q, qd, qdd, external_wrenches=[load]).tau + rng.normal(size=q.shape) * NOISE
    log = tmp_path / "log.csv"
    write_csv(log, model.independent_names, t, q, qd, qdd, tau)
    wrench = ["--wrench", "arm7_tcp", "5", "-3", "20", "0.5", "0.2", "-0.4"]
    out, report = tmp_path / "id.toml", tmp_path / "id.json"
    result = run("identify", ARM, log, "-o", out, "--report", report, "-q", *wrench)
    assert result.exit_code == 0, result.output
    data = json.loads(report.read_text())
    before = np.array([j["rms_before"] for j in data["joints"]])
    after = np.array([j["rms_after"] for j in data["joints"]])
    # the log is the file's robot under that load: its model (with the load) fits to the noise already,
    # and the identified one too; the tool's body is not taken for the load
    assert np.all(before <= 1.2 * NOISE) and np.all(after <= 1.2 * NOISE)
    # "before" comes from the normal equations (no second dynamics pass): it is the file model's residual
    clean = inverse_dynamics(model, q, qd, qdd, external_wrenches=[load]).tau
    np.testing.assert_allclose(before, np.sqrt(np.mean((tau - clean) ** 2, axis=0)), rtol=1e-6)
    identified = load_robot(ARM, out)
    tcp = model.frames["arm7_tcp"].body
    assert abs(identified.mass[tcp] - model.mass[tcp]) < 0.05 * model.mass[tcp]
    # without --wrench the same log is explained by a different (wrong) tool body: the load matters
    result = run("identify", ARM, log, "-o", tmp_path / "wrong.toml", "--report", tmp_path / "wrong.json", "-q")
    assert result.exit_code == 0, result.output
    wrong = load_robot(ARM, tmp_path / "wrong.toml")
    assert abs(wrong.mass[tcp] - model.mass[tcp]) > 0.2 * model.mass[tcp]


def test_mcap_log_with_topic(tmp_path):
    """A log recorded as MCAP JointState (here: rnecli torques of the arm with a payload writes the
    efforts the payload needs), read with --topic as the torques command reads it."""
    model = load_robot(ARM)
    rng = np.random.default_rng(8)
    t, q, qd, qdd = motion(model, rng, duration=20.0)
    trajectory = tmp_path / "motion.csv"
    write_csv(trajectory, model.independent_names, t, q, qd, qdd, np.zeros_like(q))
    params = tmp_path / "payload.toml"
    params.write_text(PAYLOAD)
    log = tmp_path / "log.mcap"
    result = run("torques", ARM, trajectory, "-o", log, "--params", params, "--output-topic", "/arm/joint_states",
                 "-q")
    assert result.exit_code == 0, result.output
    out = tmp_path / "payload_id.toml"
    result = run("identify", ARM, log, "-o", out, "--only", "arm7_tcp", "--topic", "/arm/joint_states", "-q")
    assert result.exit_code == 0, result.output
    identified = load_robot(ARM, out)
    truth = load_robot(ARM, params)
    tcp = model.frames["arm7_tcp"].body
    assert abs(identified.mass[tcp] - truth.mass[tcp]) <= 0.02 * truth.mass[tcp]
    assert np.abs(identified.com[tcp] - truth.com[tcp]).max() <= 0.005
    # a topic the log does not have: the reader's own clear error, as for torques
    result = run("identify", ARM, log, "-o", tmp_path / "x.toml", "--only", "arm7_tcp", "--topic", "/nope", "-q")
    assert result.exit_code == 3 and "/nope" in result.output
    assert not (tmp_path / "x.toml").exists()


def test_mcap_option_on_csv_logs_is_a_usage_error(tmp_path):
    model = load_robot(ARM)
    t, q, qd, qdd = motion(model, np.random.default_rng(1), duration=2.0)
    log = tmp_path / "log.csv"
    write_csv(log, model.independent_names, t, q, qd, qdd, q)
    result = run("identify", ARM, log, "-o", tmp_path / "x.toml", "--topic", "/joint_states")
    assert result.exit_code == 2 and "--topic" in result.output


def test_rerun_recording_has_measured_before_and_after(tmp_path):
    pytest.importorskip("rerun")
    model = load_robot(ARM)
    rng = np.random.default_rng(9)
    t, q, qd, qdd = motion(model, rng, duration=10.0)
    truth = load_robot(ARM, _payload(tmp_path))
    tau = inverse_dynamics(truth, q, qd, qdd).tau + rng.normal(size=q.shape) * NOISE
    log = tmp_path / "log.csv"
    write_csv(log, model.independent_names, t, q, qd, qdd, tau)
    recording = tmp_path / "identify.rrd"
    result = run("identify", ARM, log, "-o", tmp_path / "id.toml", "--only", "arm7_tcp", "--rerun", recording, "-q")
    assert result.exit_code == 0, result.output
    assert recording.is_file() and recording.stat().st_size > 0
    from rerun.chunk import RrdReader

    series: dict[str, list] = {}
    for chunk in RrdReader(str(recording)).stream().to_chunks():
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if name.endswith("Scalars:scalars"):
                series.setdefault(chunk.entity_path, []).extend(v[0] for v in batch.column(name).to_pylist())
    joint = model.independent_names[1]
    for name in ("measured_effort", "effort_before", "effort_after", "residual_before", "residual_after"):
        assert len(series[f"/{name}/{joint}"]) == t.size, name
    np.testing.assert_allclose(series[f"/measured_effort/{joint}"], tau[:, 1], rtol=1e-6, atol=1e-6)
    before = np.sqrt(np.mean(np.square(series[f"/residual_before/{joint}"])))
    after = np.sqrt(np.mean(np.square(series[f"/residual_after/{joint}"])))
    assert after <= 1.3 * NOISE < before  # the payload, missing before, found after


def _payload(tmp_path):
    params = tmp_path / "truth.toml"
    params.write_text(PAYLOAD)
    return params
