"""rnecli excite's optional constraints and its condition-number figure: torque limits through rnecli's
own dynamics (a --params payload included) and a floor plane for every moving link origin, checked on the
written trajectory with rnecli's torques and forward kinematics; infeasible start poses refused with one
line and nothing written; the optimised condition number against the median of random series scaled to
the same limits, on the sample 7-DOF arm and on a 6-DOF UR5 (example-robot-data)."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.dynamics import body_poses, inverse_dynamics
from rnecli.excite import ExciteOptions, check_limits, excite
from rnecli.loaders import load_robot

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "sample_data" / "arm7.urdf"
UR5 = ROOT / "tests" / "data" / "identify" / "ur5_robot.urdf"
PAYLOAD = """[link.arm7_tcp]
mass = 3.0
com = [0.0, 0.0, 0.08]
inertia = [0.01, 0.0, 0.0, 0.01, 0.0, 0.01]
"""


def read_trajectory(path: Path, names):
    with open(path) as handle:
        rows = list(csv.DictReader(handle))
    get = lambda q: np.array([[float(r[f"{q}/{n}"]) for n in names] for r in rows])  # noqa: E731
    return get("position"), get("velocity"), get("acceleration")


def link_heights(model, q):
    """z (T, k) of every link origin that moves, by rnecli's forward kinematics."""
    R, p = body_poses(model, q)
    frames = [f for f in model.frames.values() if f.body >= 0]
    return np.stack([p[:, f.body, 2] + R[:, f.body, 2, :] @ f.translation for f in frames], axis=1)


def test_torque_limits_and_floor_hold_at_every_written_sample(tmp_path):
    params = tmp_path / "payload.toml"
    params.write_text(PAYLOAD)
    out = tmp_path / "excitation.csv"
    result = CliRunner().invoke(main, ["excite", str(ARM), "-o", str(out), "--harmonics", "3", "--period", "4",
                                       "--rate", "50", "--acceleration-limit", "6", "--torque-scale", "0.8",
                                       "--floor-height", "0.1", "--clearance", "0.05", "--params", str(params),
                                       "--budget", "3"])
    assert result.exit_code == 0, result.output
    assert "condition number" in result.output
    model = load_robot(ARM, params)  # the payload is part of the dynamics the limits are checked with
    q, qd, qdd = read_trajectory(out, model.independent_names)
    tau = inverse_dynamics(model, q, qd, qdd).tau
    effort = model.effort_limit[model.independent]
    assert np.all(np.abs(tau) <= 0.8 * effort)
    assert np.all(link_heights(model, q) >= 0.15)
    # the torque limit is what bites here: the amplitude was cut for it, close to the limit
    assert np.max(np.abs(tau) / (0.8 * effort)) > 0.9
    # the same trajectory without the payload would not have been cut as much: the payload counted
    bare = load_robot(ARM)
    assert np.max(np.abs(inverse_dynamics(bare, q, qd, qdd).tau) / (0.8 * effort)) < np.max(
        np.abs(tau) / (0.8 * effort))


def test_floor_alone_bites():
    model = load_robot(ARM)
    low = link_heights(model, np.zeros((1, model.dof)) + 0.5 * (model.lower + model.upper)[model.independent])
    floor = float(low.min()) - 0.2  # 20 cm below the lowest link at the pose: a large motion reaches it
    options = ExciteOptions(harmonics=3, period=4.0, rate=50.0, acceleration_limit=8.0, floor_height=floor,
                            budget=2.0)
    result = excite(model, options)
    assert check_limits(model, result, options) == []
    z = link_heights(model, result.position)
    assert np.all(z >= floor)


@pytest.mark.parametrize("extra, flag", [(["--torque-scale", "0.01"], "--torque-scale"),
                                         (["--floor-height", "5"], "--floor-height")])
def test_a_start_pose_that_violates_a_constraint_is_refused(tmp_path, extra, flag):
    out = tmp_path / "x.csv"
    result = CliRunner().invoke(main, ["excite", str(ARM), "-o", str(out), "--acceleration-limit", "3",
                                       "--budget", "1", *extra])
    assert result.exit_code == 3, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and "infeasible" in lines[0] and "start pose" in lines[0], result.output
    assert not out.exists()


def test_clearance_without_a_floor_is_a_usage_error(tmp_path):
    result = CliRunner().invoke(main, ["excite", str(ARM), "-o", str(tmp_path / "x.csv"), "--acceleration-limit",
                                       "3", "--clearance", "0.1"])
    assert result.exit_code == 2 and "--floor-height" in result.output


@pytest.mark.parametrize("robot, factor", [(ARM, 2.5), (UR5, 2.5)])
def test_condition_number_beats_the_median_random_series(robot, factor):
    """Measured (budget 8 s, rate 50 Hz, 2 cores shared by six processes): arm7 6.54 against 25.1 (3.8×), UR5
    6.29 against 20.0 (3.2×); at 100 Hz with --budget 30: 6.37 against 26.1 (4.1×), 6.67 against 20.9 (3.1×)."""
    model = load_robot(robot)
    options = ExciteOptions(harmonics=5, period=10.0, rate=50.0, acceleration_limit=5.0, budget=8.0)
    result = excite(model, options)
    assert check_limits(model, result, options) == []
    print(robot.name, "condition number", result.condition_number, "random median", result.random_condition_number,
          "draws", np.round(result.random_condition_numbers, 1))
    assert len(result.random_condition_numbers) == 9
    assert result.condition_number * factor < result.random_condition_number
