"""MCAP results for viewers (issue 14, item 3): /tf, /tf_static, /robot_description, --start-time.

Read back with readers rnecli did not write (the mcap reader with mcap-ros2-support's decoder, and
rosbags): the /tf transforms, composed from the base, give every link's world pose as Pinocchio's
own URDF parser computes it (an independent forward kinematics), and as rnecli's body_poses does."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import SAMPLE_DATA
from rnecli.cli import main
from rnecli.dynamics import body_poses, expand_mimic
from rnecli.loaders import load_robot
from rnecli.transforms import quaternion_to_rotation, rotation_to_quaternion

TORSO = SAMPLE_DATA / "torso_two_arms.urdf"  # fixed links mid-chain, a mimic finger, continuous and prismatic
ARM = SAMPLE_DATA / "arm7.urdf"


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
    return result


def decoded(path, topics):
    """{topic: [(log_time, message)]} through the mcap reader and mcap-ros2-support's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict = {t: [] for t in topics}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, value in reader.iter_decoded_messages(topics=list(topics)):
            out[channel.topic].append((message.log_time, value))
    return out


def world_poses(static, dynamic_message, base):
    """Each link's world pose (R, p), composing the parent→child transforms from ``base``."""
    edges = {}
    for t in list(static) + list(dynamic_message):
        tr, rot = t.transform.translation, t.transform.rotation
        edges[t.child_frame_id] = (t.header.frame_id, quaternion_to_rotation([rot.x, rot.y, rot.z, rot.w]),
                                   np.array([tr.x, tr.y, tr.z]))
    poses = {base: (np.eye(3), np.zeros(3))}

    def pose(link):
        if link not in poses:
            parent, R, p = edges[link]
            Rp, pp = pose(parent)
            poses[link] = (Rp @ R, Rp @ p + pp)
        return poses[link]
    for link in edges:
        pose(link)
    return poses


def pinocchio_link_poses(model, q_row):
    """Every link's world pose by Pinocchio's own URDF parser and forward kinematics."""
    pin = pytest.importorskip("pinocchio")
    pm = pin.buildModelFromUrdf(str(TORSO))
    data = pm.createData()
    q_full = expand_mimic(model, q_row[None])[0]
    config = np.zeros(pm.nq)
    for name, value in zip(model.joint_names, q_full):
        joint = pm.joints[pm.getJointId(name)]
        if joint.nq == 2:
            config[joint.idx_q:joint.idx_q + 2] = np.cos(value), np.sin(value)
        else:
            config[joint.idx_q] = value
    pin.framesForwardKinematics(pm, data, config)
    out = {}
    for link in model.frames:
        frame = data.oMf[pm.getFrameId(link, pin.BODY)]
        out[link] = (np.array(frame.rotation), np.array(frame.translation))
    return out


@pytest.fixture(scope="module")
def torso_output(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tf")
    output = folder / "torso.mcap"
    result = run("torques", TORSO, SAMPLE_DATA / "torso_trajectory.csv", "-o", output, "-q", "--wrenches",
                 "--chunk-size", "97")
    assert result.exit_code == 0, result.output
    return output


def test_tf_equals_pinocchio_forward_kinematics(torso_output):
    import csv

    model = load_robot(TORSO)
    messages = decoded(torso_output, ["/tf", "/tf_static", "/robot_description"])
    assert len(messages["/tf_static"]) == 1 and len(messages["/robot_description"]) == 1
    assert messages["/robot_description"][0][1].data == TORSO.read_text(encoding="utf-8")
    static = messages["/tf_static"][0][1].transforms
    with open(SAMPLE_DATA / "torso_trajectory.csv") as handle:
        rows = list(csv.DictReader(handle))
    time = np.array([float(r["time"]) for r in rows])
    q = np.array([[float(r[f"position/{n}"]) for n in model.independent_names] for r in rows])
    # 100 Hz: one /tf per 10 ms slot of trajectory time, at the slot's first sample.
    slots = np.floor(time * 100 + 1e-9).astype(int)
    expected_rows = np.flatnonzero(np.concatenate([[True], slots[1:] != slots[:-1]]))
    tf = messages["/tf"]
    assert [t for t, _ in tf] == [int(round(time[k] * 1e9)) for k in expected_rows]
    R_world, p_world = body_poses(model, expand_mimic(model, q[expected_rows]))
    worst_fk = worst_pin = 0.0
    for m, k in enumerate(expected_rows):
        message = tf[m][1]
        assert {t.header.stamp.sec * 10**9 + t.header.stamp.nanosec for t in message.transforms} == {tf[m][0]}
        poses = world_poses(static, message.transforms, model.base_link)
        assert set(poses) == set(model.frames)  # every link of the URDF is reachable
        for i, link in enumerate(model.link_names):  # rnecli's own forward kinematics
            R, p = poses[link]
            worst_fk = max(worst_fk, np.abs(R - R_world[m, i]).max(), np.abs(p - p_world[m, i]).max())
        if m % 10 == 0:  # Pinocchio, independent, every link (fixed ones too)
            reference = pinocchio_link_poses(model, q[k])
            for link, (R, p) in poses.items():
                worst_pin = max(worst_pin, np.abs(R - reference[link][0]).max(), np.abs(p - reference[link][1]).max())
    assert worst_fk < 1e-12 and worst_pin < 1e-12, (worst_fk, worst_pin)
    # The URDF's own tree: the elbow hangs from its (fixed) housing link, not from the upper arm body.
    parents = {t.child_frame_id: t.header.frame_id for t in tf[0][1].transforms}
    parents.update({t.child_frame_id: t.header.frame_id for t in static})
    assert parents["right_forearm"] == "right_elbow_housing"
    assert parents["right_elbow_housing"] == "right_upper_arm"


def test_rosbags_reads_tf_static_and_description_latched(torso_output):
    from rosbags.highlevel import AnyReader
    from rosbags.interfaces import QosDurability

    with AnyReader([Path(torso_output)]) as reader:
        connections = {c.topic: c for c in reader.connections}
        assert connections["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
        assert connections["/robot_description"].msgtype == "std_msgs/msg/String"
        for topic in ("/tf_static", "/robot_description"):
            qos = connections[topic].ext.offered_qos_profiles
            assert [q.durability for q in qos] == [QosDurability.TRANSIENT_LOCAL]
        assert [q.durability for q in connections["/tf"].ext.offered_qos_profiles] == [QosDurability.VOLATILE]
        texts = [reader.deserialize(raw, c.msgtype).data
                 for c, _, raw in reader.messages(connections=[connections["/robot_description"]])]
        assert texts == [TORSO.read_text(encoding="utf-8")]
        first = next(reader.messages(connections=[connections["/tf"]]))
        message = reader.deserialize(first[2], first[0].msgtype)
        ours = decoded(torso_output, ["/tf"])["/tf"][0][1]
        for a, b in zip(message.transforms, ours.transforms):
            assert (a.header.frame_id, a.child_frame_id) == (b.header.frame_id, b.child_frame_id)
            assert a.transform.rotation.w == b.transform.rotation.w
            assert a.transform.translation.x == b.transform.translation.x
        # The wrench frame ids name links that the tree holds.
        wrench = connections["/rnecli/wrench/right_elbow"]
        raw = next(reader.messages(connections=[wrench]))[2]
        assert reader.deserialize(raw, wrench.msgtype).header.frame_id == "right_forearm"
        # The messages come in log time order across topics (one stream for a viewer).
        times = [t for _, t, _ in reader.messages()]
        assert times == sorted(times)


def test_chunking_does_not_change_the_tf(tmp_path, torso_output):
    output = tmp_path / "whole.mcap"
    assert run("torques", TORSO, SAMPLE_DATA / "torso_trajectory.csv", "-o", output, "-q", "--wrenches").exit_code == 0
    a, b = decoded(torso_output, ["/tf"])["/tf"], decoded(output, ["/tf"])["/tf"]
    assert [t for t, _ in a] == [t for t, _ in b] and [str(m) for _, m in a] == [str(m) for _, m in b]


def test_no_tf_dh_robots_json_and_start_time(tmp_path):
    from mcap.reader import make_reader

    def topics(path):
        with open(path, "rb") as handle:
            summary = make_reader(handle).get_summary()
        return {c.topic for c in summary.channels.values()}, summary

    out = tmp_path / "a.mcap"
    assert run("torques", ARM, SAMPLE_DATA / "arm7_trajectory.csv", "-o", out, "-q", "--no-tf").exit_code == 0
    assert not topics(out)[0] & {"/tf", "/tf_static", "/robot_description"}
    dh = SAMPLE_DATA / "puma560.toml"
    assert run("torques", dh, SAMPLE_DATA / "puma560_trajectory.csv", "-o", out, "-q").exit_code == 0
    assert "/tf" not in topics(out)[0]
    assert run("torques", dh, SAMPLE_DATA / "puma560_trajectory.csv", "-o", out, "-q", "--tf",
               "--tf-max-rate", "10").exit_code == 0
    found, summary = topics(out)
    assert "/tf" in found and "/robot_description" not in found
    duration = summary.statistics.message_end_time - summary.statistics.message_start_time
    tf_id = next(c.id for c in summary.channels.values() if c.topic == "/tf")
    assert summary.statistics.channel_message_counts[tf_id] == int(duration / 1e8 + 1e-6) + 1
    # JSON: the same transforms, as JSON messages.
    assert run("torques", ARM, SAMPLE_DATA / "arm7_trajectory.csv", "-o", out, "-q", "--format", "json",
               "--start-time", "2026-12-16T09:00:00.000000001Z").exit_code == 0
    import json

    from mcap.reader import make_reader as reader_of
    with open(out, "rb") as handle:
        reader = reader_of(handle)
        first = {}
        for _, channel, message in reader.iter_messages():
            first.setdefault(channel.topic, message)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    start = 1797411600 * 10**9 + 1
    assert first["/rnecli/joint_states"].log_time == start == first["/tf"].log_time
    assert json.loads(first["/robot_description"].data)["data"] == ARM.read_text(encoding="utf-8")
    assert json.loads(first["/tf"].data)["transforms"][0]["child_frame_id"] == "arm7_link1"
    assert metadata["rnecli"]["start_time_ns"] == str(start)
    assert "2026-12-16T09:00:00.000000001Z" in metadata["rnecli"]["log_time_origin"]


@pytest.mark.parametrize("text, expected", [("1765875600.25", 1765875600_250000000), ("0", 0),
                                            ("2026-12-16T09:00:00Z", 1797411600 * 10**9),
                                            ("2026-12-16 10:00:00+01:00", 1797411600 * 10**9),
                                            ("2026-12-16T09:00:00.5", 1797411600_500000000)])
def test_start_time_forms(text, expected):
    from rnecli.cli.options import parse_start_time

    assert parse_start_time(text) == expected


def test_start_time_and_tf_misuse_are_usage_errors(tmp_path):
    csv_out = tmp_path / "a.csv"
    for extra in (["--start-time", "0"], ["--no-tf"], ["--tf-max-rate", "5"]):
        result = run("torques", ARM, SAMPLE_DATA / "arm7_trajectory.csv", "-o", csv_out, *extra)
        assert result.exit_code == 2 and ".mcap output" in result.output
    result = run("torques", ARM, SAMPLE_DATA / "arm7_trajectory.csv", "-o", tmp_path / "a.mcap", "--start-time", "soon")
    assert result.exit_code == 2 and "ISO 8601" in result.output


def test_quaternions_of_every_kind_of_rotation():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(20000, 3, 3))
    Q, _ = np.linalg.qr(A)
    Q *= np.sign(np.linalg.det(Q))[:, None, None]
    near_half_turns = [np.diag(d) for d in ([1, -1, -1], [-1, 1, -1], [-1, -1, 1])]
    R = np.concatenate([Q, np.eye(3)[None], np.stack(near_half_turns)])
    q = rotation_to_quaternion(R)
    assert np.abs(np.linalg.norm(q, axis=1) - 1).max() < 1e-15 * 4 and np.all(q[:, 3] >= 0)
    assert np.abs(quaternion_to_rotation(q) - R).max() < 1e-14


def test_batch_mcap_results_carry_the_robot_unless_no_tf(tmp_path):
    from mcap.reader import make_reader

    folder = tmp_path / "logs"
    folder.mkdir()
    (folder / "a.csv").write_bytes((SAMPLE_DATA / "arm7_trajectory.csv").read_bytes())

    def counts(results):
        with open(results / "a.mcap", "rb") as handle:
            summary = make_reader(handle).get_summary()
        return {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}

    assert run("batch", ARM, folder, "-d", tmp_path / "r1", "--output-format", "mcap", "-j", "1", "-q",
               "--tf-max-rate", "10").exit_code == 0
    assert counts(tmp_path / "r1")["/tf"] == 51  # 5 s at 10 Hz, both ends
    assert run("batch", ARM, folder, "-d", tmp_path / "r2", "--output-format", "mcap", "-j", "1", "-q",
               "--no-tf").exit_code == 0
    assert set(counts(tmp_path / "r2")) == {"/rnecli/joint_states"}
    result = run("batch", ARM, folder, "-d", tmp_path / "r3", "--no-tf", "-q")
    assert result.exit_code == 2 and "applies to MCAP results" in result.output


def test_copy_input_leaves_out_the_inputs_own_robot_topics(tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer

    from rnecli.io.jointstate import JOINT_STATE, JOINT_STATE_MSGDEF, encode_joint_states
    from rnecli.io.tf import STRING, STRING_MSGDEF, encode_string

    joints = [f"arm7_joint{i}" for i in range(1, 8)]
    stamps = 1_700_000_000_000_000_000 + np.arange(200) * 2_000_000
    q = 0.3 * np.sin(np.arange(200)[:, None] * 0.01 + np.arange(7)[None, :])
    path = tmp_path / "in.mcap"
    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="ros2", library="test")
        js = writer.register_channel("/joint_states", "cdr", writer.register_schema(JOINT_STATE, "ros2msg",
                                                                                    JOINT_STATE_MSGDEF.encode()))
        text = writer.register_schema(STRING, "ros2msg", STRING_MSGDEF.encode())
        description = writer.register_channel("/robot_description", "cdr", text)
        chatter = writer.register_channel("/chatter", "cdr", text)
        writer.add_message(description, int(stamps[0]), encode_string("<robot name='old'/>"), int(stamps[0]))
        for k, payload in enumerate(encode_joint_states(stamps, joints, q)):
            writer.add_message(js, int(stamps[k]), payload.tobytes(), int(stamps[k]), k)
            writer.add_message(chatter, int(stamps[k]), encode_string("hi"), int(stamps[k]), k)
        writer.finish()
    out = tmp_path / "out.mcap"
    assert run("torques", ARM, path, "-o", out, "-q", "--copy-input").exit_code == 0
    messages = decoded(out, ["/robot_description", "/chatter", "/joint_states"])
    assert [m.data for _, m in messages["/robot_description"]] == [ARM.read_text(encoding="utf-8")]
    assert len(messages["/chatter"]) == 200 and len(messages["/joint_states"]) == 200
    with open(out, "rb") as handle:
        summary = make_reader(handle).get_summary()
    assert sorted(c.topic for c in summary.channels.values()).count("/robot_description") == 1
