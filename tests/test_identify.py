"""rnecli identify: recovery of perturbed parameters from simulated noisy logs, payload alone,
physical consistency, the --params round trip of merged bodies, and bad input."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.dynamics import inverse_dynamics
from rnecli.loaders import load_robot, read_description
from rnecli.model import JointSpec, LinkSpec, build_model

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "sample_data" / "arm7.urdf"
RATE = 200.0  # Hz
EFFORT_NOISE = np.array([0.08, 0.08, 0.06, 0.06, 0.02, 0.02, 0.02])  # N·m, per joint
POSITION_NOISE = 2e-6  # rad
PAYLOAD = dict(mass=2.0, com=np.array([0.01, -0.02, 0.05]))


def true_description(rng, payload=True, perturb=True):
    """arm7 as it 'really' is: masses ±30 %, CoMs shifted by cm, inertias changed, friction, a payload."""
    description = read_description(ARM)
    links, joints = [], []
    for link in description.links:
        if perturb and link.mass > 0:
            scale = rng.uniform(0.7, 1.3)
            inertia = np.asarray(link.inertia if link.inertia is not None else np.zeros((3, 3)), float)
            if link.inertia_rotation is not None:
                inertia = link.inertia_rotation @ inertia @ link.inertia_rotation.T
            w, V = np.linalg.eigh(inertia)
            w = w * rng.uniform(0.8, 1.2, 3)
            w = np.minimum(w, 0.95 * (w.sum() - w))  # keep the triangle inequality
            com = np.asarray(link.com) + rng.uniform(-0.03, 0.03, 3)
            link = dataclasses.replace(link, mass=link.mass * scale, com=com, inertia=scale * (V * w) @ V.T,
                                       inertia_rotation=None)
        links.append(link)
    for joint in description.joints:
        if perturb and joint.kind != "fixed":
            joint = dataclasses.replace(joint, damping=float(rng.uniform(0.05, 0.5)),
                                        friction=float(rng.uniform(0.1, 1.0)))
        joints.append(joint)
    if payload:
        links.append(LinkSpec("payload", mass=PAYLOAD["mass"], com=PAYLOAD["com"], inertia=np.diag([4e-3, 5e-3, 3e-3])))
        joints.append(JointSpec("payload_fixed", "fixed", "arm7_tcp", "payload"))
    return dataclasses.replace(description, links=links, joints=joints)


def fourier_motion(model, rng, duration, harmonics=8, base=0.1):
    """q, q̇, q̈ (T, dof) of a random finite Fourier series per joint, inside the position limits."""
    t = np.arange(int(duration * RATE)) / RATE
    dof = model.dof
    lower, upper = model.lower[model.independent], model.upper[model.independent]
    center, half = 0.5 * (lower + upper), 0.45 * (upper - lower)
    w = 2 * np.pi * base * np.arange(1, harmonics + 1)
    a, b = rng.normal(size=(2, dof, harmonics)) / np.arange(1, harmonics + 1)
    phase = np.outer(t, w)
    s, c = np.sin(phase), np.cos(phase)
    q = s @ a.T + c @ b.T
    qd = (c * w) @ a.T - (s * w) @ b.T
    qdd = -(s * w**2) @ a.T - (c * w**2) @ b.T
    amplitude = np.abs(q).max(axis=0) / half
    q, qd, qdd = q / amplitude + center, qd / amplitude, qdd / amplitude
    return t, q, qd, qdd


def write_log(path, model, t, q, effort):
    names = model.independent_names
    header = ["time", *[f"position/{n}" for n in names], *[f"effort/{n}" for n in names]]
    np.savetxt(path, np.column_stack([t, q, effort]), delimiter=",", header=",".join(header), comments="", fmt="%.17g")


def simulate(path, true_model, rng, duration):
    t, q, qd, qdd = fourier_motion(true_model, rng, duration)
    tau = inverse_dynamics(true_model, q, qd, qdd).tau
    write_log(path, true_model, t, q + rng.normal(size=q.shape) * POSITION_NOISE,
              tau + rng.normal(size=tau.shape) * EFFORT_NOISE)
    return t, q, qd, qdd


def consistent(model, body):
    m, inertia = model.mass[body], model.inertia[body]
    w = np.linalg.eigvalsh(inertia)
    # The triangle inequality holds with equality for a flat body (a fit may reach that boundary of the
    # consistent set); eigenvalues carry rounding of ~1e-16 of their sum, so equality is judged to 1e-12.
    slack = 1e-12 * float(w.sum())
    return m > 0 and w.min() > 0 and all(w[i] + w[j] >= w[k] - slack for i, j, k in ((0, 1, 2), (0, 2, 1), (1, 2, 0)))


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    rng = np.random.default_rng(2024)
    true_model = build_model(true_description(rng))
    folder = tmp_path_factory.mktemp("identify")
    fit, held = folder / "fit.csv", folder / "held.csv"
    simulate(fit, true_model, rng, 120.0)
    simulate(held, true_model, rng, 30.0)
    return true_model, fit, held, folder


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result


def test_recovery_on_a_held_out_log(logs):
    true_model, fit, held, folder = logs
    out, report = folder / "identified.toml", folder / "report.json"
    result = run("identify", ARM, fit, "-o", out, "--validate", held, "--report", report, "--derive", "savgol")
    assert result.exit_code == 0, result.output
    data = json.loads(report.read_text())
    after = np.array([j["validate_rms_after"] for j in data["joints"]])
    before = np.array([j["validate_rms_before"] for j in data["joints"]])
    print("held-out RMS / effort noise:", np.round(after / EFFORT_NOISE, 3), "before:", np.round(before, 3))
    assert np.all(after <= 1.2 * EFFORT_NOISE)
    assert np.all(before > 2 * EFFORT_NOISE)  # the file's model is far off: the test means something
    identified = load_robot(ARM, out)
    assert all(consistent(identified, b) for b in range(identified.n_joints))
    assert data["base_parameters"] == data["structural_base_parameters"]


def test_identified_toml_round_trips_through_torques(logs, tmp_path):
    """identify → torques --params: the merged bodies read back are the identified ones, and the torques
    are those of the identified model."""
    true_model, fit, held, folder = logs
    report = tmp_path / "r.json"
    assert run("identify", ARM, fit, "-o", tmp_path / "again.toml", "--derive", "savgol", "--report", report,
               "--validate", held, "-q").exit_code == 0
    data = json.loads(report.read_text())
    model = load_robot(ARM, tmp_path / "again.toml")
    for body in data["bodies"]:
        b = model.link_names.index(body["link"])
        np.testing.assert_allclose(model.mass[b], body["mass"], rtol=1e-15)
        np.testing.assert_allclose(model.com[b], body["com"], rtol=1e-14, atol=1e-16)
        i = model.inertia[b]
        six = [i[0, 0], i[0, 1], i[0, 2], i[1, 1], i[1, 2], i[2, 2]]
        np.testing.assert_allclose(six, body["inertia"], rtol=1e-13, atol=1e-16)
    torques = tmp_path / "torques.csv"
    result = run("torques", ARM, held, "-o", torques, "--params", tmp_path / "again.toml", "--derive", "savgol", "-q")
    assert result.exit_code == 0, result.output
    header = torques.read_text().splitlines()[0].split(",")
    values = np.loadtxt(torques, delimiter=",", skiprows=1)
    columns = [header.index(f"residual/{n}") for n in model.independent_names]
    rms = np.sqrt((values[:, columns] ** 2).mean(axis=0))
    # torques' residual on the held-out log is the report's "after" figure (same model, same derivatives)
    np.testing.assert_allclose(rms, [j["validate_rms_after"] for j in data["joints"]], rtol=1e-6)


def test_merged_link_table_replaces_the_whole_body(tmp_path):
    """[link.X] merged = true: X and the links fixed below it become exactly the given body."""
    params = tmp_path / "p.toml"
    params.write_text("[link.arm7_link7]\nmerged = true\nmass = 3.25\ncom = [0.01, -0.02, 0.125]\n"
                      "inertia = [0.03, 0.001, -0.002, 0.031, 0.0005, 0.02]\n")
    model = load_robot(ARM, params)
    b = model.link_names.index("arm7_link7")
    assert model.mass[b] == 3.25
    np.testing.assert_allclose(model.com[b], [0.01, -0.02, 0.125], rtol=1e-15)
    np.testing.assert_allclose(model.inertia[b], [[0.03, 0.001, -0.002], [0.001, 0.031, 0.0005],
                                                  [-0.002, 0.0005, 0.02]], rtol=1e-13, atol=1e-17)
    plain = load_robot(ARM)
    assert plain.mass[b] != 3.25
    bad = tmp_path / "bad.toml"
    bad.write_text("[link.arm7_link7]\nmerged = true\nmass = 3.0\n")
    result = run("info", ARM, "--params", bad)
    assert result.exit_code != 0 and "required with merged = true" in result.output


def test_payload_alone_with_only(tmp_path):
    rng = np.random.default_rng(5)
    true_model = build_model(true_description(rng, payload=True, perturb=False))
    log = tmp_path / "payload.csv"
    simulate(log, true_model, rng, 60.0)
    out, report = tmp_path / "payload.toml", tmp_path / "payload.json"
    result = run("identify", ARM, log, "-o", out, "--only", "arm7_tcp", "--derive", "savgol", "--report", report)
    assert result.exit_code == 0, result.output
    data = json.loads(report.read_text())
    assert [b["link"] for b in data["bodies"]] == ["arm7_link7"]
    plain = load_robot(ARM)
    b = plain.link_names.index("arm7_link7")
    body = data["bodies"][0]
    mass = body["mass"] - plain.mass[b]
    h = body["mass"] * np.array(body["com"]) - plain.mass[b] * plain.com[b]
    frame = plain.frame("arm7_tcp")
    expected_com = frame.rotation @ PAYLOAD["com"] + frame.translation
    print("payload mass", mass, "com error (mm)", 1e3 * np.linalg.norm(h / mass - expected_com))
    assert abs(mass - PAYLOAD["mass"]) <= 0.02 * PAYLOAD["mass"]
    assert np.linalg.norm(h / mass - expected_com) <= 5e-3


def test_log_without_effort_is_refused(tmp_path):
    log = tmp_path / "no_effort.csv"
    model = load_robot(ARM)
    t, q, _, _ = fourier_motion(model, np.random.default_rng(1), 5.0)
    names = model.independent_names
    np.savetxt(log, np.column_stack([t, q]), delimiter=",", comments="", fmt="%.17g",
               header=",".join(["time", *[f"position/{n}" for n in names]]))
    result = run("identify", ARM, log, "-o", tmp_path / "x.toml")
    assert result.exit_code == 3
    assert "no_effort.csv" in result.output and "measured effort" in result.output
    assert not (tmp_path / "x.toml").exists()


def test_only_a_missing_link_is_refused(logs, tmp_path):
    _, fit, _, _ = logs
    result = run("identify", ARM, fit, "-o", tmp_path / "x.toml", "--only", "no_such_tool")
    assert result.exit_code == 3
    assert "--only no_such_tool" in result.output and "no such link" in result.output
    assert not (tmp_path / "x.toml").exists()


def test_a_joint_that_never_moves_is_named(tmp_path):
    rng = np.random.default_rng(9)
    model = load_robot(ARM)
    t, q, qd, qdd = fourier_motion(model, rng, 30.0)
    q[:, 3], qd[:, 3], qdd[:, 3] = -1.2, 0.0, 0.0  # joint 4 held still
    tau = inverse_dynamics(model, q, qd, qdd).tau
    log = tmp_path / "still.csv"
    write_log(log, model, t, q, tau + rng.normal(size=tau.shape) * EFFORT_NOISE)
    result = run("identify", ARM, log, "-o", tmp_path / "x.toml")
    assert result.exit_code == 3, result.output
    assert "rank-deficient" in result.output and "'arm7_joint4' never move" in result.output
    assert not (tmp_path / "x.toml").exists()


def test_noisy_accelerations_are_warned_about(logs, tmp_path):
    """Central differences of noisy positions: q̈'s noise swamps it, and the report says so."""
    _, fit, _, _ = logs
    result = run("identify", ARM, fit, "-o", tmp_path / "x.toml", "--derive", "central")
    assert "q̈ is noisy" in result.output


def test_clean_accelerations_give_no_warning(logs, tmp_path):
    _, fit, _, _ = logs
    result = run("identify", ARM, fit, "-o", tmp_path / "x.toml", "--derive", "savgol")
    assert result.exit_code == 0 and "q̈ is noisy" not in result.output


def test_offsets_are_identified(tmp_path):
    rng = np.random.default_rng(12)
    model = load_robot(ARM)
    t, q, qd, qdd = fourier_motion(model, rng, 40.0)
    offsets = np.array([0.3, -0.2, 0.1, 0.0, 0.05, -0.05, 0.02])
    tau = inverse_dynamics(model, q, qd, qdd).tau + offsets
    log = tmp_path / "offsets.csv"
    write_log(log, model, t, q, tau + rng.normal(size=tau.shape) * EFFORT_NOISE)
    report = tmp_path / "r.json"
    result = run("identify", ARM, log, "-o", tmp_path / "x.toml", "--offsets", "--derive", "savgol", "--report",
                 report, "-q")
    assert result.exit_code == 0, result.output
    found = np.array(list(json.loads(report.read_text())["offsets"].values()))
    np.testing.assert_allclose(found, offsets, atol=0.02)
    assert "# offset of arm7_joint1" in (tmp_path / "x.toml").read_text()


def test_random_trees_with_mimic_and_prismatic_joints_are_identified():
    """The library on trees the sample robots do not cover: mimic joints (their friction reaching the
    master), prismatic joints, fixed links merged; the fit reaches the noise and every body is consistent."""
    from oracle import random_description

    from rnecli.identify import IdentifyOptions, accumulate, identify, parameter_layout
    from rnecli.pipeline import TorqueOptions, torque_chunks
    from rnecli.trajectory import Trajectory

    rng = np.random.default_rng(21)
    description = random_description(rng, n_moving=5, n_fixed=2, mimic=True)
    for joint in description.joints:
        if joint.kind != "fixed":
            joint.lower, joint.upper = -1.0, 1.0
    model = build_model(description)
    T = 6000
    t = np.arange(T) * 0.01
    w = 2 * np.pi * 0.05 * np.arange(1, 7)
    a, b = rng.normal(size=(2, model.dof, w.size)) * 0.15
    s, c = np.sin(np.outer(t, w)), np.cos(np.outer(t, w))
    q, qd, qdd = s @ a.T + c @ b.T, (c * w) @ a.T - (s * w) @ b.T, -(s * w**2) @ a.T - (c * w**2) @ b.T
    tau = inverse_dynamics(model, q, qd, qdd).tau
    noise = 0.01
    log = Trajectory(t, model.independent_names, q, qd, qdd, effort=tau + rng.normal(size=tau.shape) * noise)
    options, settings = TorqueOptions(), IdentifyOptions()
    layout = parameter_layout(model, settings, "random")
    fit = accumulate(model, layout, torque_chunks(model, [log], options), options)
    result = identify(model, fit, layout, settings, options.gravity)
    after = np.array([j.rms_after for j in result.joints])
    assert np.all(after <= 1.1 * noise)
    assert all(consistent(result.model, body) for body in result.bodies)
    assert len(result.base) == result.structural_rank < int(result.free.sum())


def test_fix_holds_a_body_and_no_inertia_fits_friction_only(logs, tmp_path):
    _, fit, _, _ = logs
    report = tmp_path / "fix.json"
    result = run("identify", ARM, fit, "-o", tmp_path / "fix.toml", "--fix", "arm7_link1", "--derive", "savgol",
                 "--report", report, "-q")
    assert result.exit_code == 0, result.output
    links = [b["link"] for b in json.loads(report.read_text())["bodies"]]
    assert "arm7_link1" not in links and len(links) == 6
    result = run("identify", ARM, fit, "-o", tmp_path / "friction.toml", "--no-inertia", "--derive", "savgol", "-q")
    assert result.exit_code == 0, result.output
    text = (tmp_path / "friction.toml").read_text()
    assert "[link." not in text and text.count("damping = ") == 7
