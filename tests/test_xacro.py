"""Robot descriptions as ROS ships them (issue 14, item 2): ``.xacro`` with arguments, ``$(find pkg)``
and ``package://`` through --package-path / ROS_PACKAGE_PATH / AMENT_PREFIX_PATH.

The reference for a .xacro is its expansion by the xacro package's own command-line tool."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.errors import EXIT_BAD_INPUT, InputError
from rnecli.loaders import load_robot
from rnecli.loaders.packages import find_package, resolve_uri

pytest.importorskip("xacro")

DATA = Path(__file__).resolve().parents[1] / "sample_data"
TRAJECTORY = DATA / "planar_2link_trajectory.csv"

MACROS = """<?xml version="1.0"?>
<robot xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:macro name="cylinder_link" params="name mass length radius">
    <link name="${name}">
      <visual><geometry><mesh filename="package://arm_description/meshes/${name}.stl"/></geometry></visual>
      <inertial>
        <origin xyz="${length / 2} 0 0" rpy="0 0 0"/>
        <mass value="${mass}"/>
        <inertia ixx="${mass * radius**2 / 2}" ixy="0" ixz="0" iyy="${mass * (3 * radius**2 + length**2) / 12}"
                 iyz="0" izz="${mass * (3 * radius**2 + length**2) / 12}"/>
      </inertial>
    </link>
  </xacro:macro>
</robot>
"""

ROBOT = """<?xml version="1.0"?>
<robot name="xarm" xmlns:xacro="http://www.ros.org/wiki/xacro">
  <xacro:arg name="prefix" default=""/>
  <xacro:arg name="length" default="1.0"/>
  <xacro:arg name="payload" default="0.0"/>
  <xacro:property name="L" value="$(arg length)"/>
  <xacro:include filename="$(find arm_description)/urdf/macros.xacro"/>
  <link name="$(arg prefix)base_link"/>
  <xacro:cylinder_link name="$(arg prefix)link1" mass="2.0" length="${L}" radius="0.03"/>
  <xacro:cylinder_link name="$(arg prefix)link2" mass="${1.5 + $(arg payload)}" length="0.8" radius="0.025"/>
  <joint name="$(arg prefix)joint1" type="revolute">
    <parent link="$(arg prefix)base_link"/><child link="$(arg prefix)link1"/>
    <axis xyz="0 1 0"/><limit effort="80" velocity="3" lower="-3.1" upper="3.1"/>
    <dynamics damping="0.1" friction="0.2"/>
  </joint>
  <joint name="$(arg prefix)joint2" type="revolute">
    <parent link="$(arg prefix)link1"/><child link="$(arg prefix)link2"/>
    <origin xyz="${L} 0 0"/><axis xyz="0 1 0"/><limit effort="40" velocity="3"/>
  </joint>
</robot>
"""


@pytest.fixture()
def workspace(tmp_path):
    package = tmp_path / "ws" / "src" / "arm_description"
    (package / "urdf").mkdir(parents=True)
    (package / "meshes").mkdir()
    (package / "meshes" / "link1.stl").write_text("solid link1\nendsolid link1\n")
    (package / "urdf" / "macros.xacro").write_text(MACROS)
    robot = package / "urdf" / "xarm.urdf.xacro"
    robot.write_text(ROBOT)
    return tmp_path / "ws" / "src", robot


def xacro_cli(robot, args, out, ws):
    """The xacro package's own command-line expansion. ament_index_python is not installed, so its
    $(find) is given the package's folder the plain way (an install prefix's share/<pkg>)."""
    import os

    script = ("import sys, os, xacro, xacro.substitution_args as s\n"
              "s._eval_find = lambda pkg: os.path.join(os.environ['XACRO_TEST_SRC'], pkg)\n"
              "sys.argv = ['xacro'] + sys.argv[1:]\n"
              "xacro.main()\n")
    subprocess.run([sys.executable, "-c", script, str(robot), *args, "-o", str(out)], check=True,
                   env=dict(os.environ, XACRO_TEST_SRC=str(ws)))
    return out


def assert_same_model(a, b):
    assert a.joint_names == b.joint_names and a.link_names == b.link_names
    for field in ("mass", "com", "inertia", "joint_translation", "joint_rotation", "axis", "damping", "friction",
                  "effort_limit", "velocity_limit", "lower", "upper"):
        if hasattr(a, field):
            np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)


def test_xacro_with_arguments_is_the_model_of_its_expansion(workspace, tmp_path):
    ws, robot = workspace
    args = {"prefix": "left_", "length": "1.2", "payload": "0.5"}
    expanded = xacro_cli(robot, [f"{k}:={v}" for k, v in args.items()], tmp_path / "expanded.urdf", ws)
    ours = load_robot(robot, xacro_args=args, package_paths=[str(ws)])
    reference = load_robot(expanded)
    assert ours.joint_names == ("left_joint1", "left_joint2")
    assert_same_model(ours, reference)
    assert ours.mass[1] == pytest.approx(2.0)  # 1.5 + payload 0.5: the argument reached the model


def test_torques_of_a_xacro_equal_its_expansions(workspace, tmp_path):
    ws, robot = workspace
    expanded = xacro_cli(robot, [], tmp_path / "expanded.urdf", ws)
    reference = tmp_path / "reference.csv"
    assert CliRunner().invoke(main, ["torques", str(expanded), str(TRAJECTORY), "-o", str(reference),
                                     "-q"]).exit_code == 0
    out = tmp_path / "ours.csv"
    result = CliRunner().invoke(main, ["torques", str(robot), str(TRAJECTORY), "-o", str(out),
                                       "--package-path", str(ws), "--xacro-arg", "length:=1.0"])
    assert result.exit_code == 0, result.output
    assert f"robot: {robot} (expanded by xacro with length:=1.0)" in result.output
    assert out.read_bytes() == reference.read_bytes()


def test_find_through_the_environment(workspace, monkeypatch):
    ws, robot = workspace
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(ws))
    assert load_robot(robot).joint_names == ("joint1", "joint2")
    monkeypatch.delenv("ROS_PACKAGE_PATH")
    prefix = ws.parent / "prefix"
    (prefix / "share").mkdir(parents=True)
    (prefix / "share" / "arm_description").symlink_to(ws / "arm_description")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert find_package("arm_description") == prefix / "share" / "arm_description"
    assert resolve_uri("package://arm_description/meshes/link1.stl", None).is_file()


def test_unknown_package_and_missing_argument_are_clear(workspace, monkeypatch, tmp_path):
    ws, robot = workspace
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with pytest.raises(InputError, match=r"package 'arm_description' not found .*--package-path DIR"):
        load_robot(robot)
    needs = tmp_path / "needs.urdf.xacro"
    needs.write_text('<robot name="r" xmlns:xacro="http://www.ros.org/wiki/xacro"><link name="$(arg base)"/></robot>')
    result = CliRunner().invoke(main, ["info", str(needs)])
    assert result.exit_code == EXIT_BAD_INPUT
    assert "undefined argument 'base': give it with --xacro-arg base:=VALUE" in result.output
    result = CliRunner().invoke(main, ["torques", str(DATA / "planar_2link.urdf"), str(TRAJECTORY), "-o",
                                       str(tmp_path / "x.csv"), "--xacro-arg", "a:=1"])
    assert result.exit_code == 2 and "needs a .xacro ROBOT" in result.output


def test_missing_mesh_warning_names_where_it_looked(workspace, monkeypatch):
    from rnecli.recording import missing_meshes

    ws, robot = workspace
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    monkeypatch.delenv("AMENT_PREFIX_PATH", raising=False)
    with load_xacro_file(robot, ws) as urdf:
        warnings = missing_meshes(urdf, package_paths=[str(ws)])
    # link1's mesh exists in the package, link2's does not
    assert len(warnings) == 1 and "package://arm_description/meshes/link2.stl" in warnings[0]
    assert f"--package-path {ws}" in warnings[0] and "ROS_PACKAGE_PATH (unset)" in warnings[0]


def load_xacro_file(robot, ws):
    from rnecli.loaders.xacro import xacro_robot

    robot_file = xacro_robot(robot, {}, [str(ws)])

    class Opened:
        def __enter__(self):
            return robot_file.path

        def __exit__(self, *exc):
            robot_file.close()
    return Opened()
