"""``rnecli info`` on trajectories and bags (issue 14, item 7), and ``--format json`` on robots."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner
from test_rosbag import BASE_NS, JOINTS, ROBOT, SAMPLES, bags  # noqa: F401 - the fixture

from rnecli.cli import main


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return result.output


@pytest.mark.parametrize("kind, storage", [("split_mcap", "rosbag2 (mcap, 3 files)"), ("sqlite3", "rosbag2 (sqlite3)"),
                                           ("db3", "rosbag2 (sqlite3)"), ("ros1", "ROS 1 bag")])
def test_info_on_a_bag(bags, kind, storage):  # noqa: F811
    document = json.loads(run("info", ROBOT, bags[kind], "--format", "json"))
    info = document["trajectory"]
    assert info["format"] == storage
    assert info["samples"] == SAMPLES and info["joint_state_topics"] == ["/joint_states"]
    assert info["joints"] == JOINTS
    assert info["match"] == {"matched": JOINTS, "missing": [], "not_in_model": []}
    topics = {t["topic"]: t for t in info["topics"]}
    assert topics["/joint_states"]["type"] == "sensor_msgs/msg/JointState"
    assert topics["/joint_states"]["messages"] == SAMPLES
    if kind != "ros1":
        assert topics["/chatter"]["messages"] == 6
    assert info["start_time_ns"] == BASE_NS + 250_000
    assert info["duration_s"] == pytest.approx((SAMPLES - 1) * 0.002)
    assert info["rate_hz"] == pytest.approx(500.0)
    assert document["robot"]["dof"] == 7
    text = run("info", ROBOT, bags[kind])
    assert "model joints matched: 7 of 7" in text and "/joint_states" in text and "<- joint states" in text


def test_info_on_a_bag_with_its_robot(bags):  # noqa: F811
    text = run("info", bags["described"])
    assert "robot description: /robot_description" in text
    # the span is the JointStates', not the log's (its latched description comes 250 µs earlier)
    assert "rate: 500 Hz" in text
    assert f"model joints matched: 7 of 7 (robot: /robot_description of {bags['described']})" in text


def test_info_on_csv_and_plain_mcap(bags, tmp_path):  # noqa: F811
    info = json.loads(run("info", bags["csv"], "--format", "json"))["trajectory"]
    assert info["format"] == "CSV" and info["samples"] == SAMPLES and info["joints"] == JOINTS
    assert info["rate_hz"] == pytest.approx(500.0) and info["match"] is None
    out = tmp_path / "result.mcap"
    CliRunner().invoke(main, ["torques", str(ROBOT), str(bags["csv"]), "-o", str(out), "-q"])
    info = json.loads(run("info", ROBOT, out, "--format", "json"))["trajectory"]
    assert info["format"] == "MCAP" and info["samples"] == SAMPLES
    assert info["joint_state_topics"] == ["/rnecli/joint_states"]
    text = run("info", ROBOT, bags["csv"], "--map", "arm7_joint1=elsewhere")
    assert "missing from the trajectory: arm7_joint1" in text and "not in the model (ignored): elsewhere" in text


def test_info_robot_json(tmp_path):
    document = json.loads(run("info", ROBOT, "--format", "json"))["robot"]
    assert document["name"] == "arm7" and document["dof"] == 7 and len(document["joints"]) == 7
    assert document["joints"][0]["name"] == JOINTS[0] and document["joints"][0]["unit"] == "rad"
    assert any(f["link"] == "arm7_tcp" for f in document["fixed_frames"])
