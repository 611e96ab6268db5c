"""Foxglove's own JointStates (issue 14, item 6): accelerations used, protobuf read from the schema in
the file (written here with protobuf from that same descriptor), JSON recognised by content, and
every refused topic saying why."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import SAMPLE_DATA, assert_one_line_input_error
from rnecli.dynamics import inverse_dynamics
from rnecli.io import read_trajectory_chunks
from rnecli.loaders import load_robot
from rnecli.pipeline import TorqueOptions
from rnecli.run import run_torques
from rnecli.trajectory import concatenate

ARM = SAMPLE_DATA / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]
T = 300
BASE = 1_700_000_000_000_000_000


def motion():
    t = np.arange(T) * 0.002
    phase = np.arange(7)[None, :]
    q = 0.5 * np.sin(1.3 * t[:, None] + phase)
    qd = 0.65 * np.cos(1.3 * t[:, None] + phase)
    qdd = -0.845 * np.sin(1.3 * t[:, None] + phase)
    stamps = BASE + np.round(t * 1e9).astype(np.int64)
    return stamps, q, qd, qdd


def foxglove_descriptor_set():
    """foxglove.JointStates as the Foxglove SDK's schema declares it (proto3, optional per-joint
    fields), with google/protobuf/timestamp.proto, as a serialised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, timestamp_pb2

    F = descriptor_pb2.FieldDescriptorProto
    timestamp = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(timestamp)
    joint = descriptor_pb2.FileDescriptorProto(name="foxglove/JointState.proto", package="foxglove", syntax="proto3")
    message = joint.message_type.add(name="JointState")
    message.field.add(name="name", number=1, type=F.TYPE_STRING, label=F.LABEL_OPTIONAL)
    for k, name in enumerate(("position", "velocity", "acceleration", "effort")):  # the SDK's field numbers
        message.field.add(name=name, number=2 + k, type=F.TYPE_DOUBLE, label=F.LABEL_OPTIONAL,
                          oneof_index=k, proto3_optional=True)
        message.oneof_decl.add(name=f"_{name}")
    states = descriptor_pb2.FileDescriptorProto(name="foxglove/JointStates.proto", package="foxglove",
                                                syntax="proto3", dependency=["foxglove/JointState.proto",
                                                                             "google/protobuf/timestamp.proto"])
    top = states.message_type.add(name="JointStates")
    top.field.add(name="timestamp", number=1, type=F.TYPE_MESSAGE, label=F.LABEL_OPTIONAL,
                  type_name=".google.protobuf.Timestamp")
    top.field.add(name="joints", number=2, type=F.TYPE_MESSAGE, label=F.LABEL_REPEATED,
                  type_name=".foxglove.JointState")
    # Dependencies last, on purpose: a descriptor set need not be in dependency order.
    return descriptor_pb2.FileDescriptorSet(file=[states, joint, timestamp]).SerializeToString()


def write_mcap(path, channels):
    """channels: [(topic, schema_name, schema_encoding, schema_data, message_encoding, [(stamp, bytes)])]."""
    from mcap.writer import Writer

    with open(path, "wb") as handle:
        writer = Writer(handle)
        writer.start(profile="", library="test")
        for topic, name, schema_encoding, data, encoding, messages in channels:
            schema = writer.register_schema(name, schema_encoding, data) if name is not None else 0
            channel = writer.register_channel(topic, encoding, schema)
            for k, (stamp, payload) in enumerate(messages):
                writer.add_message(channel, int(stamp), payload, int(stamp), k)
        writer.finish()


def json_messages(stamps, q, qd, qdd=None, shape="foxglove"):
    out = []
    for k, stamp in enumerate(stamps):
        sec, nsec = divmod(int(stamp), 10**9)
        if shape == "foxglove":
            joints = [{"name": n, "position": q[k, j], "velocity": qd[k, j],
                       **({"acceleration": qdd[k, j]} if qdd is not None else {})} for j, n in enumerate(JOINTS)]
            message = {"timestamp": {"sec": sec, "nsec": nsec}, "joints": joints}
        else:
            message = {"header": {"stamp": {"sec": sec, "nanosec": nsec}}, "name": JOINTS, "position": list(q[k]),
                       "velocity": list(qd[k])}
        out.append((stamp, json.dumps(message).encode()))
    return out


def test_foxglove_json_accelerations_are_used(tmp_path):
    stamps, q, qd, qdd = motion()
    path = tmp_path / "fox.mcap"
    write_mcap(path, [("/joints", "foxglove.JointStates", "jsonschema", b"{}", "json",
                       json_messages(stamps, q, qd, qdd))])
    whole = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS)))
    assert np.array_equal(whole.acceleration, qdd) and np.array_equal(whole.velocity, qd)
    summary = run_torques(ARM, path, tmp_path / "out.csv")
    assert summary.info.derivatives == "given in the input"
    expected = inverse_dynamics(load_robot(ARM), q, qd, qdd).tau
    import pyarrow.csv as pacsv
    table = pacsv.read_csv(tmp_path / "out.csv")
    got = np.column_stack([table[f"effort/{n}"].to_numpy() for n in JOINTS])
    assert np.array_equal(got, expected)
    assert np.array_equal(np.column_stack([table[f"acceleration/{n}"].to_numpy() for n in JOINTS]), qdd)


def test_protobuf_joint_states_give_the_json_results(tmp_path):
    pytest.importorskip("google.protobuf")
    from rnecli.io.protobuf import message_class

    stamps, q, qd, qdd = motion()
    data = foxglove_descriptor_set()
    cls = message_class("foxglove.JointStates", data)
    payloads = []
    for k, stamp in enumerate(stamps):
        message = cls()
        message.timestamp.seconds, message.timestamp.nanos = divmod(int(stamp), 10**9)
        for j, name in enumerate(JOINTS):
            joint = message.joints.add()
            joint.name, joint.position, joint.velocity, joint.acceleration = name, q[k, j], qd[k, j], qdd[k, j]
        payloads.append((stamp, message.SerializeToString()))
    proto_path, json_path = tmp_path / "proto.mcap", tmp_path / "json.mcap"
    write_mcap(proto_path, [("/joint_states", "foxglove.JointStates", "protobuf", data, "protobuf", payloads)])
    write_mcap(json_path, [("/joint_states", "foxglove.JointStates", "jsonschema", b"{}", "json",
                            json_messages(stamps, q, qd, qdd))])
    run_torques(ARM, proto_path, tmp_path / "proto.csv", TorqueOptions(wrenches=True))
    run_torques(ARM, json_path, tmp_path / "json.csv", TorqueOptions(wrenches=True))
    assert (tmp_path / "proto.csv").read_bytes() == (tmp_path / "json.csv").read_bytes()
    whole = concatenate(list(read_trajectory_chunks(proto_path, joint_names=JOINTS)))
    assert np.array_equal(whole.acceleration, qdd) and np.array_equal(whole.time_ns, stamps)
    # Without accelerations in the messages (proto3 optional, unset): derived, as before.
    bare = []
    for stamp, payload in payloads:
        message = cls.FromString(payload)
        for joint in message.joints:
            joint.ClearField("acceleration")
        bare.append((stamp, message.SerializeToString()))
    # The schema's name must name a message of the set: "my.Arm" does not.
    write_mcap(proto_path, [("/joint_states", "my.Arm", "protobuf", data, "protobuf", bare)])
    assert_one_line_input_error(lambda: list(read_trajectory_chunks(proto_path, joint_names=JOINTS)),
                                str(proto_path), "does not define message 'my.Arm'")
    write_mcap(proto_path, [("/joint_states", "foxglove.JointStates", "protobuf", data, "protobuf", bare)])
    assert concatenate(list(read_trajectory_chunks(proto_path, joint_names=JOINTS))).acceleration is None


def test_json_joint_states_recognised_by_content(tmp_path):
    stamps, q, qd, _ = motion()
    plain = json_messages(stamps, q, qd, shape="ros")
    reference = None
    for k, (name, encoding, data) in enumerate([("acme/ArmFeedback", "jsonschema", json.dumps(
            {"type": "object", "properties": {"name": {}, "position": {}, "velocity": {}}}).encode()),
            ("acme/ArmFeedback", "jsonschema", b"{}"), (None, None, None)]):
        path = tmp_path / f"c{k}.mcap"
        write_mcap(path, [("/arm", name, encoding, data, "json", plain),
                          ("/log", "acme/Log", "jsonschema", b'{"properties": {"text": {}}}', "json",
                           [(stamps[0], b'{"text": "hi"}')])])
        whole = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS)))
        assert np.array_equal(whole.position, q)
        reference = whole if reference is None else reference
        assert np.array_equal(whole.velocity, reference.velocity)


def test_refused_topics_each_say_why(tmp_path):
    pytest.importorskip("google.protobuf")
    from rnecli.io.jointstate import WRENCH_STAMPED, WRENCH_STAMPED_MSGDEF

    from google.protobuf import descriptor_pb2, timestamp_pb2
    timestamp = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(timestamp)
    stamps = [BASE]
    path = tmp_path / "none.mcap"
    write_mcap(path, [
        ("/wrench", WRENCH_STAMPED, "ros2msg", WRENCH_STAMPED_MSGDEF.encode(), "cdr", [(BASE, b"\0\1\0\0")]),
        ("/log", "acme/Log", "jsonschema", b'{"properties": {"text": {}}}', "json", [(BASE, b"{}")]),
        ("/notes", None, None, None, "json", [(s, b'{"text": "x"}') for s in stamps]),
        ("/clock", "google.protobuf.Timestamp", "protobuf",
         descriptor_pb2.FileDescriptorSet(file=[timestamp]).SerializeToString(), "protobuf", [(BASE, b"")]),
        ("/old", "std_msgs/String", "ros1msg", b"string data", "ros1", [(BASE, b"\0\0\0\0")]),
    ])
    expected = ["/wrench (geometry_msgs/msg/WrenchStamped, cdr encoding: schema geometry_msgs/msg/WrenchStamped is "
                "not sensor_msgs/msg/JointState)",
                "/log (acme/Log, json encoding: its JSON schema has neither 'name' and 'position' arrays nor 'joints')",
                "/notes (no schema, json encoding: its messages have neither",
                "/clock (google.protobuf.Timestamp, protobuf encoding: message google.protobuf.Timestamp has no "
                "repeated message field 'joints' (nor repeated 'name' and 'position'))",
                "/old (std_msgs/String, ros1 encoding: ros1 encoding (rnecli reads cdr, json and protobuf))"]
    from rnecli.errors import InputError

    with pytest.raises(InputError) as info:
        list(read_trajectory_chunks(path, joint_names=JOINTS))
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path}: no JointState topic")
    for part in expected:
        assert part in message, (part, message)
    assert_one_line_input_error(lambda: list(read_trajectory_chunks(path, joint_names=JOINTS, topics=["/clock"])),
                                str(path), "has no repeated message field 'joints'")


def test_array_shaped_protobuf_joint_state(tmp_path):
    """A protobuf message shaped as sensor_msgs/JointState (repeated name, position, velocity), any
    name: read by content, the same samples as the JSON JointState."""
    pytest.importorskip("google.protobuf")
    from google.protobuf import descriptor_pb2, timestamp_pb2

    from rnecli.io.protobuf import message_class

    F = descriptor_pb2.FieldDescriptorProto
    timestamp = descriptor_pb2.FileDescriptorProto()
    timestamp_pb2.DESCRIPTOR.CopyToProto(timestamp)
    proto = descriptor_pb2.FileDescriptorProto(name="acme/Arm.proto", package="acme", syntax="proto3",
                                               dependency=["google/protobuf/timestamp.proto"])
    message = proto.message_type.add(name="ArmState")
    message.field.add(name="timestamp", number=1, type=F.TYPE_MESSAGE, label=F.LABEL_OPTIONAL,
                      type_name=".google.protobuf.Timestamp")
    message.field.add(name="name", number=2, type=F.TYPE_STRING, label=F.LABEL_REPEATED)
    for k, name in enumerate(("position", "velocity", "effort")):
        message.field.add(name=name, number=3 + k, type=F.TYPE_DOUBLE, label=F.LABEL_REPEATED)
    data = descriptor_pb2.FileDescriptorSet(file=[timestamp, proto]).SerializeToString()
    cls = message_class("acme.ArmState", data)
    stamps, q, qd, _ = motion()
    payloads = []
    for k, stamp in enumerate(stamps):
        m = cls()
        m.timestamp.seconds, m.timestamp.nanos = divmod(int(stamp), 10**9)
        m.name.extend(JOINTS)
        m.position.extend(q[k])
        m.velocity.extend(qd[k])
        payloads.append((stamp, m.SerializeToString()))
    path = tmp_path / "arm.mcap"
    write_mcap(path, [("/arm", "acme.ArmState", "protobuf", data, "protobuf", payloads)])
    whole = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS)))
    assert np.array_equal(whole.position, q) and np.array_equal(whole.velocity, qd)
    assert whole.effort is None and whole.acceleration is None and np.array_equal(whole.time_ns, stamps)
