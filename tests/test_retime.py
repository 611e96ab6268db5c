"""Retiming (rnecli.retime, `rnecli retime`, `rnecli torques --retime`).

Oracles: toppra's own constraint classes and output parameteriser (same problem, built the slow way),
finite differences of the output positions, and our N–E evaluated independently on every output sample.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.dynamics import inverse_dynamics
from rnecli.errors import EXIT_BAD_INPUT, EXIT_INFEASIBLE, InfeasibleError, InputError
from rnecli.io.csv import read_csv_trajectory
from rnecli.loaders import load_robot
from rnecli.retime import (SAFETY, chord_parameters, coulomb_torque, distinct_waypoints, joint_limits, make_grid,
                           retime, torque_coefficients)
from rnecli.trajectory import central_differences, match_joints

DATA = Path(__file__).resolve().parent.parent / "sample_data"
ROBOTS = {  # robot file, trajectory the test path is cut from (None: arm7_path.csv), an effort scale that
    # makes the torque limits bind (but still lets the robot hold itself up all along the path)
    "planar_2link": ("planar_2link.urdf", "planar_2link_trajectory.csv", 0.5),
    "arm7": ("arm7.urdf", None, 0.6),
    "gantry": ("gantry_prismatic.urdf", "gantry_trajectory.csv", 0.5),
    "torso": ("torso_two_arms.urdf", "torso_trajectory.csv", 0.1),
    "puma560_dh": ("puma560.toml", "puma560_trajectory.csv", 0.5),
    "puma560_urdf": ("puma560.urdf", "puma560_trajectory.csv", 0.5),
}
LIMIT_TOLERANCE = 1.01  # the bound: every sample within 1 % of every limit
ACCELERATION = 20.0  # rad/s², m/s²


def load_case(name):
    robot, trajectory, _ = ROBOTS[name]
    model = load_robot(DATA / robot)
    if trajectory is None:
        path = read_csv_trajectory(DATA / "arm7_path.csv", require_time=False)
        return model, match_joints(path, model.independent_names).position
    motion = match_joints(read_csv_trajectory(DATA / trajectory), model.independent_names)
    return model, motion.position[:: motion.n_samples // 15]  # ~15 waypoints along the sample motion


def constrained_torque(model, result, gravity=(0.0, 0.0, -9.81)):
    t = result.trajectory
    rigid = inverse_dynamics(model, t.position, t.velocity, t.acceleration, gravity=gravity, friction=False).tau
    return rigid + coulomb_torque(model, t.velocity)


@pytest.fixture(scope="module")
def arm7():
    return load_case("arm7")


# ----- the contract on every sample robot ------------------------------------------------------------


@pytest.mark.parametrize("tight", [False, True], ids=["own-limits", "tight-torque"])
@pytest.mark.parametrize("name", list(ROBOTS))
def test_retimed_path_keeps_geometry_respects_limits_and_is_time_optimal(name, tight):
    model, waypoints = load_case(name)
    effort_scale = ROBOTS[name][2] if tight else 1.0
    result = retime(model, waypoints, acceleration_limit=ACCELERATION, effort_scale=effort_scale)
    t = result.trajectory
    limits = result.limits

    # Geometry: the continuous trajectory passes through every waypoint at its waypoint time.
    q_at = result.profile.evaluate(result.waypoint_times)[3]
    np.testing.assert_allclose(q_at, waypoints[result.kept_waypoints], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(t.position[0], waypoints[0])
    np.testing.assert_allclose(t.position[-1], waypoints[-1], rtol=0, atol=1e-12)
    assert np.all(np.diff(result.profile.evaluate(t.time)[0]) >= 0)  # s(t) never runs backwards

    # Samples every dt from 0 to the duration; q̇ and q̈ are the true derivatives of q.
    assert t.time[0] == 0.0 and t.time[-1] == pytest.approx(result.duration, abs=0)
    assert np.allclose(np.diff(t.time)[:-1], 1e-3, rtol=0, atol=1e-12) and 0 < t.time[-1] - t.time[-2] <= 1e-3 + 1e-12
    # Central differences of q err by O(dt²·q⃛) where q is smooth, and by at most J·dt/4 across a jump J
    # of q̈ (s̈ is piecewise constant, so q̈ jumps at grid points; J ≤ 2 max|q̈|).
    fd_velocity, _ = central_differences(t.time, t.position)
    bound = 0.5 * 1e-3 * np.abs(t.acceleration).max(axis=0) + 1e-9
    assert np.all(np.abs(fd_velocity[1:-1] - t.velocity[1:-1]) <= bound)
    fd_acceleration, _ = central_differences(t.time, t.velocity)
    inner = slice(2, -2)
    assert np.median(np.abs(fd_acceleration[inner] - t.acceleration[inner])) < 1e-3 * np.abs(t.acceleration).max()

    # At rest at both ends.
    assert np.all(t.velocity[0] == 0) and np.max(np.abs(t.velocity[-1])) < 1e-9

    # Every limit within 1 % at every sample, checked with our own dynamics on the output.
    velocity = np.abs(t.velocity) / limits.velocity
    acceleration = np.abs(t.acceleration) / limits.acceleration
    torque = np.abs(constrained_torque(model, result)) / limits.torque
    assert velocity.max() <= LIMIT_TOLERANCE
    assert acceleration.max() <= LIMIT_TOLERANCE
    assert torque.max() <= LIMIT_TOLERANCE
    # In fact none is exceeded at all (toppra gets 0.2 % of room, the grid is refined until it holds).
    assert max(velocity.max(), acceleration.max(), torque.max()) <= 1.0
    full = inverse_dynamics(model, t.position, t.velocity, t.acceleration).tau  # with viscous damping
    np.testing.assert_allclose(result.effort, full, rtol=0, atol=1e-12 * np.abs(full).max())
    np.testing.assert_allclose(result.utilisation["torque_with_viscous"],
                               (np.abs(full) / limits.torque).max(axis=0), rtol=1e-12)
    # The reported utilisation is exactly that.
    np.testing.assert_allclose(result.utilisation["torque"], torque.max(axis=0), rtol=1e-12)
    np.testing.assert_allclose(result.utilisation["velocity"], velocity.max(axis=0), rtol=1e-12)
    # Time-optimal: some limit is active (≥ 99 %) somewhere.
    assert max(velocity.max(), acceleration.max(), torque.max()) >= 0.99
    if tight:
        assert torque.max() >= 0.99


def test_torque_limits_cost_time_only_when_active(arm7):
    model, waypoints = arm7
    free = retime(model, waypoints, acceleration_limit=50.0, use_torque=False)
    bound = retime(model, waypoints, acceleration_limit=50.0)
    tight = retime(model, waypoints, acceleration_limit=50.0, effort_scale=0.6)
    assert free.utilisation["torque"].max() > 1.2  # without the constraint the torques exceed the limits
    assert bound.utilisation["torque"].max() <= LIMIT_TOLERANCE
    assert free.duration < bound.duration < tight.duration


# ----- against toppra's own construction -------------------------------------------------------------


def test_torque_coefficients_equal_toppra_joint_torque_constraint(arm7):
    import toppra
    from toppra.constraint import DiscretizationType, JointTorqueConstraint

    model, waypoints = arm7
    kept, _ = distinct_waypoints(waypoints)
    knots = chord_parameters(kept)
    path = toppra.SplineInterpolator(knots, kept)
    grid = make_grid(knots, 200)
    gravity = (0.3, -0.2, -9.81)

    def inv_dyn(q, qd, qdd):  # toppra's interface: one grid point at a time, friction through fs_coef
        return inverse_dynamics(model, q[None], qd[None], qdd[None], gravity=gravity, friction=False).tau[0]
    tau_lim = np.column_stack([-model.effort_limit, model.effort_limit])
    reference = JointTorqueConstraint(inv_dyn, tau_lim, model.friction, DiscretizationType.Collocation)
    a_ref, b_ref, c_ref = reference.compute_constraint_params(path, grid)[:3]
    a, b, c = torque_coefficients(model, path(grid), path(grid, 1), path(grid, 2), gravity=gravity)
    for ours, theirs in ((a, a_ref), (b, b_ref), (c, c_ref)):
        np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12 * np.abs(theirs).max())


def test_solution_equals_toppra_with_its_own_constraints(arm7):
    """Same grid, same limits, toppra's JointVelocity/JointAcceleration/JointTorque constraints with a
    per-point inverse dynamics: the same path speeds (friction zero, where the end-point friction
    convention cannot differ)."""
    import toppra
    import toppra.algorithm as algorithm
    from toppra.constraint import (DiscretizationType, JointAccelerationConstraint, JointTorqueConstraint,
                                   JointVelocityConstraint)

    model, waypoints = arm7
    model = model.replace(friction=np.zeros(model.n_joints))
    result = retime(model, waypoints, acceleration_limit=50.0, effort_scale=0.6)
    grid = result.profile.s
    kept, _ = distinct_waypoints(waypoints)
    path = toppra.SplineInterpolator(chord_parameters(kept), kept)

    def inv_dyn(q, qd, qdd):
        return inverse_dynamics(model, q[None], qd[None], qdd[None], friction=False).tau[0]
    room = 1.0 - SAFETY  # what retime gives toppra
    v, a, tau = (room * x for x in (result.limits.velocity, result.limits.acceleration, result.limits.torque))
    constraints = [JointVelocityConstraint(v), JointAccelerationConstraint(a),
                   JointTorqueConstraint(inv_dyn, np.column_stack([-tau, tau]), np.zeros(model.dof),
                                         DiscretizationType.Interpolation)]
    instance = algorithm.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    instance.compute_parameterization(0, 0)
    # toppra's (Cython) velocity bound differs from the exact (v/|p'|)² by ~1e-7 relative; with its
    # velocity bound in place of ours the speeds agree bit for bit (acceleration and torque rows are the same).
    np.testing.assert_allclose(result.profile.sd, instance.problem_data.sd_vec, rtol=1e-6, atol=1e-12)
    exact = np.min((v / np.abs(path(grid, 1))) ** 2, axis=1)
    theirs = constraints[0].compute_constraint_params(path, grid)[-1][:, 1]
    np.testing.assert_allclose(theirs, exact, rtol=1e-6)


def test_profile_evaluation_equals_toppra_constant_acceleration_parametrizer(arm7):
    from toppra import ParametrizeConstAccel

    model, waypoints = arm7
    result = retime(model, waypoints, acceleration_limit=20.0)
    profile = result.profile
    reference = ParametrizeConstAccel(profile.path, profile.s, profile.sd)
    times = np.linspace(0, result.duration, 777)
    _, _, _, q, qd, qdd = profile.evaluate(times)
    assert reference.duration == pytest.approx(result.duration, rel=1e-14)
    np.testing.assert_allclose(q, reference(times), rtol=0, atol=1e-10)
    np.testing.assert_allclose(qd, reference(times, 1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(qdd, reference(times, 2), rtol=0, atol=1e-7)


# ----- the path, the limits, the ends -------------------------------------------------------------


def test_repeated_waypoints_are_merged(arm7):
    model, waypoints = arm7
    doubled = np.repeat(waypoints, [1, 3] + [1] * (len(waypoints) - 3) + [2], axis=0)
    once = retime(model, waypoints, acceleration_limit=10.0)
    twice = retime(model, doubled, acceleration_limit=10.0)
    assert twice.duration == once.duration
    assert len(twice.kept_waypoints) == len(waypoints)
    np.testing.assert_array_equal(twice.trajectory.position, once.trajectory.position)


def test_one_distinct_point_is_a_clear_error(arm7):
    model, waypoints = arm7
    with pytest.raises(InputError, match="only one distinct point"):
        retime(model, np.repeat(waypoints[:1], 4, axis=0), acceleration_limit=10.0, source="p.csv")


def test_missing_acceleration_limit_says_what_to_pass(arm7, tmp_path):
    model, waypoints = arm7
    with pytest.raises(InputError, match="--acceleration-limit VALUE"):
        retime(model, waypoints)
    params = tmp_path / "p.toml"
    params.write_text("[joint.arm7_joint1]\nacceleration = 3.0\n")
    partly = load_robot(DATA / "arm7.urdf", params)
    with pytest.raises(InputError, match="6 joint"):
        joint_limits(partly)
    limits = joint_limits(partly, acceleration_limit=8.0, velocity_scale=0.5, effort_scale=0.25)
    np.testing.assert_array_equal(limits.acceleration, [3.0] + [8.0] * 6)
    np.testing.assert_array_equal(limits.velocity, 0.5 * model.velocity_limit)
    np.testing.assert_array_equal(limits.torque, 0.25 * model.effort_limit)


def test_mimic_limits_constrain_the_master():
    model, _ = load_case("torso")
    limits = joint_limits(model.replace(velocity_limit=np.where(np.arange(model.n_joints) == model.n_joints - 1,
                                                                 0.05, model.velocity_limit)),
                          acceleration_limit=1.0)
    master = model.independent_names.index("right_finger_left_joint")
    assert limits.velocity[master] == 0.05


def test_start_and_end_velocity_fractions(arm7):
    model, waypoints = arm7
    result = retime(model, waypoints, acceleration_limit=20.0, start_velocity=0.5, end_velocity=0.25)
    v = result.trajectory.velocity
    limit = result.limits.velocity
    assert np.max(np.abs(v[0]) / limit) == pytest.approx(0.5, rel=1e-9)
    assert np.max(np.abs(v[-1]) / limit) == pytest.approx(0.25, rel=1e-9)
    rest = retime(model, waypoints, acceleration_limit=20.0)
    assert result.duration < rest.duration
    flying = retime(model, waypoints, acceleration_limit=20.0, start_velocity=1.0, end_velocity=1.0)
    for end in (0, -1):
        assert 0.99 < np.max(np.abs(flying.trajectory.velocity[end]) / limit) <= 1.0


def test_coarse_grid_is_refined_until_samples_respect_limits(arm7):
    model, waypoints = arm7
    result = retime(model, waypoints, acceleration_limit=20.0, effort_scale=0.6, grid_intervals=20)
    assert result.refinements >= 1
    assert result.peak_utilisation <= 1.005  # the documented fallback tolerance when refinement stalls


def test_infeasible_torque_limit_fails_cleanly(arm7):
    model, waypoints = arm7
    with pytest.raises(InfeasibleError) as caught:
        retime(model, waypoints, acceleration_limit=10.0, effort_scale=0.2)
    error = caught.value
    assert error.return_code == "FailUncontrollable" and error.constraint == "torque"
    assert "arm7_joint2" in str(error) and "FailUncontrollable" in str(error)


def test_infeasible_start_speed_names_the_constraint_and_the_ends(arm7):
    model, waypoints = arm7
    with pytest.raises(InfeasibleError) as caught:
        retime(model, waypoints, acceleration_limit=0.5, start_velocity=1.0)
    error = caught.value
    assert error.constraint == "acceleration"
    assert "--start-velocity" in str(error) and "% of that speed" in str(error)


# ----- the command line --------------------------------------------------------------------------


def run_cli(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_cli_retime_then_torques_equals_torques_retime(tmp_path):
    robot, path = DATA / "arm7.urdf", DATA / "arm7_path.csv"
    retimed, chained, separate = tmp_path / "traj.csv", tmp_path / "chained.csv", tmp_path / "separate.csv"
    common = ["--acceleration-limit", "20", "--effort-scale", "0.6", "--gravity", "0", "0.5", "-9.81"]
    first = run_cli("retime", robot, path, "-o", retimed, *common)
    assert first.exit_code == 0, first.output
    assert "duration" in first.output and "grid" in first.output and "+viscous" in first.output
    assert run_cli("torques", robot, retimed, "-o", separate, "--gravity", "0", "0.5", "-9.81").exit_code == 0
    both = run_cli("torques", robot, path, "--retime", "-o", chained, *common)
    assert both.exit_code == 0, both.output
    a, b = read_csv_trajectory(chained), read_csv_trajectory(separate)
    np.testing.assert_array_equal(a.time, b.time)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.effort, b.effort)
    assert chained.read_bytes() == separate.read_bytes()
    header = retimed.read_text().split("\n", 1)[0].split(",")
    assert header[0] == "time" and header[1] == "position/arm7_joint1" and header[-1] == "effort/arm7_joint7"
    assert (tmp_path / "traj.csv.meta.json").is_file()


def test_cli_infeasible_exits_5_and_writes_nothing(tmp_path):
    out = tmp_path / "traj.csv"
    result = run_cli("retime", DATA / "arm7.urdf", DATA / "arm7_path.csv", "-o", out, "--acceleration-limit", "10",
                     "--effort-scale", "0.2")
    assert result.exit_code == EXIT_INFEASIBLE
    assert "FailUncontrollable" in result.output and "torque" in result.output
    assert list(tmp_path.iterdir()) == []
    chained = run_cli("torques", DATA / "arm7.urdf", DATA / "arm7_path.csv", "--retime", "-o", out,
                      "--acceleration-limit", "10", "--effort-scale", "0.2")
    assert chained.exit_code == EXIT_INFEASIBLE and list(tmp_path.iterdir()) == []


def test_cli_without_acceleration_limit_is_bad_input(tmp_path):
    result = run_cli("retime", DATA / "arm7.urdf", DATA / "arm7_path.csv", "-o", tmp_path / "t.csv")
    assert result.exit_code == EXIT_BAD_INPUT
    assert "--acceleration-limit" in result.output and list(tmp_path.iterdir()) == []


def test_cli_retime_options_need_retime(tmp_path):
    result = run_cli("torques", DATA / "arm7.urdf", DATA / "arm7_trajectory.csv", "-o", tmp_path / "t.csv",
                     "--acceleration-limit", "10")
    assert result.exit_code == 2 and "--retime" in result.output


def test_cli_help_does_not_import_toppra():
    code = "import sys; from rnecli.cli import main; print('toppra' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_cli_path_time_column_is_ignored(tmp_path):
    """A teach-pendant export with a time column (here not even increasing) retimes like the bare path."""
    rows = (DATA / "arm7_path.csv").read_text().splitlines()
    timed = ["time," + rows[0]] + [f"{0.5 * ((k * 7) % 5)}," + row for k, row in enumerate(rows[1:])]
    with_time = tmp_path / "timed.csv"
    with_time.write_text("\n".join(timed) + "\n")
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    assert run_cli("retime", DATA / "arm7.urdf", DATA / "arm7_path.csv", "-o", a, "--acceleration-limit", "10",
                   "-q").exit_code == 0
    result = run_cli("retime", DATA / "arm7.urdf", with_time, "-o", b, "--acceleration-limit", "10", "-q")
    assert result.exit_code == 0, result.output
    assert a.read_bytes() == b.read_bytes()


# ----- the library's whole job: rnecli.run.run_retime ------------------------------------------


def test_library_retime_writes_the_trajectory_and_its_metadata(tmp_path):
    """``run_retime`` does what `rnecli retime` does, file to file: the same trajectory bytes and the
    same metadata sidecar (provenance from rnecli.provenance); nothing written when infeasible."""
    import json
    import os

    from rnecli.provenance import file_sha256
    from rnecli.retime import RetimeOptions
    from rnecli.run import run_retime

    robot, path = DATA / "arm7.urdf", DATA / "arm7_path.csv"
    out = tmp_path / "lib" / "traj.csv"
    out.parent.mkdir()
    done = run_retime(robot, path, out, settings=RetimeOptions(acceleration_limit=10.0))
    assert sorted(os.listdir(out.parent)) == ["traj.csv", "traj.csv.meta.json"]
    meta = json.loads((out.parent / "traj.csv.meta.json").read_text())
    assert meta == done.info
    assert list(meta) == ["tool", "version", "command", "robot", "robot_sha256", "path", "params", "gravity",
                          "friction", "duration", "grid_size", "toppra_return_code", "velocity_scale",
                          "acceleration_limit", "effort_scale", "torque_limits", "dt", "start_velocity",
                          "end_velocity",
                          # what reproduces it (issue 16): full paths and hashes, degrees, default positions, loads
                          "robot_path", "params_path", "params_sha256", "degrees", "default_position",
                          "external_wrenches", "path_path", "path_sha256"]
    assert meta["robot_sha256"] == file_sha256(robot) and meta["acceleration_limit"] == 10.0
    assert meta["duration"] == done.result.duration
    cli_out = tmp_path / "cli" / "traj.csv"
    cli_out.parent.mkdir()
    assert run_cli("retime", robot, path, "-o", cli_out, "--acceleration-limit", "10", "-q").exit_code == 0
    assert out.read_bytes() == cli_out.read_bytes()
    # the same metadata, but for what only the command line knows (issue 16): its argv and the margins
    cli_meta = json.loads((cli_out.parent / "traj.csv.meta.json").read_text())
    assert cli_meta["argv"][:2] == ["rnecli", "retime"] and cli_meta["margins"] == {"effort": 1.0, "velocity": 1.0}
    assert {k: v for k, v in cli_meta.items() if k not in ("argv", "margins")} == meta
    # The torques of the retimed trajectory are the ones the retiming reports it needs.
    chunk = done.torques()
    np.testing.assert_allclose(chunk.result.tau, done.result.effort, rtol=0, atol=1e-9)
    with pytest.raises(InfeasibleError):
        run_retime(robot, path, tmp_path / "none.csv", settings=RetimeOptions(acceleration_limit=10.0,
                                                                               effort_scale=0.2))
    assert not (tmp_path / "none.csv").exists() and not list(tmp_path.glob(".none.csv*"))


def test_cli_infeasible_with_a_recording_leaves_no_partial_recording(tmp_path):
    """The Rerun recording is started before retiming (a viewer that cannot start fails first); an
    infeasible path then leaves nothing, not even the recording's temporary file."""
    out, rrd = tmp_path / "traj.csv", tmp_path / "traj.rrd"
    result = run_cli("retime", DATA / "arm7.urdf", DATA / "arm7_path.csv", "-o", out, "--acceleration-limit", "10",
                     "--effort-scale", "0.2", "--rerun", rrd)
    assert result.exit_code == EXIT_INFEASIBLE
    assert list(tmp_path.iterdir()) == []
