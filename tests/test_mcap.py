"""MCAP in and out: files written with mcap / mcap-ros2-support, results read back with them (and Rerun)."""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from mcap.writer import Writer as McapWriter
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from rnecli.cli import main
from rnecli.io.jointstate import JOINT_STATE, JOINT_STATE_MSGDEF
from rnecli.io.mcap import read_mcap_chunks
from rnecli.pipeline import TorqueOptions
from rnecli.run import run_torques
from rnecli.trajectory import concatenate

DATA = Path(__file__).resolve().parents[1] / "sample_data"
ROBOT = DATA / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]
BASE_NS = 1_700_000_000_123_456_789
SAMPLES = 400


def sample_motion(name="arm7_trajectory.csv", samples=SAMPLES):
    table = pacsv.read_csv(DATA / name)
    columns = {c: table.column(c).to_numpy()[:samples] for c in table.column_names}
    stamps = BASE_NS + np.round(columns["time"] * 1e9).astype(np.int64)
    position = np.column_stack([columns[f"position/{j}"] for j in JOINTS])
    effort = np.column_stack([columns[f"effort/{j}"] for j in JOINTS]) if f"effort/{JOINTS[0]}" in columns else None
    return stamps, position, effort


def write_csv(path, stamps, position, effort=None):
    """The CSV equivalent of an MCAP input: time = seconds from the first stamp, as rnecli computes it."""
    time = (stamps - stamps[0]) / 1e9
    header = (["time"] + [f"position/{j}" for j in JOINTS]
              + ([f"effort/{j}" for j in JOINTS] if effort is not None else []))
    with open(path, "w") as handle:
        handle.write(",".join(header) + "\n")
        for i in range(len(time)):
            row = [time[i], *position[i]] + (list(effort[i]) if effort is not None else [])
            handle.write(",".join(repr(float(v)) for v in row) + "\n")


def stamp(ns):
    return {"sec": int(ns) // 10**9, "nanosec": int(ns) % 10**9}


def write_ros2_mcap(path, messages, *, chunk_size=8192, topic_schema=None):
    """``messages``: (topic, stamp_ns, log_ns, names, position, velocity, effort) in write order."""
    with open(path, "wb") as handle:
        writer = Ros2Writer(handle, chunk_size=chunk_size)
        schema = writer.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
        for topic, stamp_ns, log_ns, names, position, velocity, effort in messages:
            writer.write_message(topic, schema, {"header": {"stamp": stamp(stamp_ns), "frame_id": ""},
                                                 "name": list(names), "position": list(position),
                                                 "velocity": list(velocity), "effort": list(effort)},
                                 log_time=log_ns, publish_time=log_ns)
        writer.finish()


def messy_messages(stamps, position, effort=None, *, rng, topic="/joint_states"):
    """Every sample split in two messages (joints 1–4 and 5–7), names shuffled in each message,
    empty velocity; some neighbours swapped in log order; one exact duplicate."""
    out = []
    for i, ns in enumerate(stamps):
        for part in (slice(0, 4), slice(4, 7)):
            idx = np.arange(7)[part]
            idx = idx[rng.permutation(len(idx))]
            out.append((topic, ns, ns + 50_000, [JOINTS[k] for k in idx], position[i, idx], [],
                        [] if effort is None else effort[i, idx]))
    for k in range(5, len(out) - 2, 37):
        out[k], out[k + 2] = out[k + 2], out[k]
    out.insert(101, out[100])
    return out


def decoded(path):
    """{topic: [decoded messages]} and the reader's summary and metadata (CRCs checked)."""
    out = {}
    with open(path, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()], validate_crcs=True)
        for _schema, channel, message, value in reader.iter_decoded_messages(log_time_order=True):
            out.setdefault(channel.topic, []).append((message, value))
        summary = reader.get_summary()
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        header = reader.get_header()
    return out, summary, metadata, header


def csv_table(path):
    table = pacsv.read_csv(path)
    return {c: table.column(c).to_numpy() for c in table.column_names}


@pytest.fixture(scope="module")
def messy(tmp_path_factory):
    folder = tmp_path_factory.mktemp("messy")
    stamps, position, _ = sample_motion()
    write_ros2_mcap(folder / "in.mcap", messy_messages(stamps, position, rng=np.random.default_rng(0)))
    write_csv(folder / "in.csv", stamps, position)
    run_torques(ROBOT, folder / "in.csv", folder / "from_csv.csv")  # the reference the MCAP runs must equal
    return folder, stamps, position


def test_round_trip_matches_csv_to_the_last_bit(messy):
    folder, stamps, _ = messy
    from_csv = run_torques(ROBOT, folder / "in.csv", folder / "from_csv.csv")
    from_mcap = run_torques(ROBOT, folder / "in.mcap", folder / "from_mcap.csv")
    assert from_mcap.samples == from_csv.samples == SAMPLES
    # Same positions, same times (s from the first stamp), same torques: the very same bytes.
    assert (folder / "from_mcap.csv").read_bytes() == (folder / "from_csv.csv").read_bytes()
    assert any("1 exact duplicate" in w for w in from_mcap.warnings)

    run_torques(ROBOT, folder / "in.mcap", folder / "out.mcap")
    topics, summary, metadata, header = decoded(folder / "out.mcap")
    reference = csv_table(folder / "from_csv.csv")
    messages = topics["/rnecli/joint_states"]
    assert header.profile == "ros2" and len(messages) == SAMPLES
    assert [m.log_time for m, _ in messages] == stamps.tolist()  # nanoseconds preserved
    assert [v.header.stamp.sec * 10**9 + v.header.stamp.nanosec for _, v in messages] == stamps.tolist()
    assert all(list(v.name) == JOINTS for _, v in messages)
    for quantity in ("position", "velocity", "effort"):
        got = np.array([getattr(v, quantity) for _, v in messages])
        expected = np.column_stack([reference[f"{quantity}/{j}"] for j in JOINTS])
        assert np.array_equal(got, expected), quantity
    assert "/rnecli/measured_effort" not in topics
    info = metadata["rnecli"]
    assert info["robot"] == "arm7.urdf" and len(info["robot_sha256"]) == 64
    assert json.loads(info["gravity"]) == [0.0, 0.0, -9.81] and info["friction"] == "true"
    assert info["derivatives"] == "central" and info["version"]
    assert all(c.compression == "zstd" for c in summary.chunk_indexes)
    yaml = pytest.importorskip("yaml")  # the ros2 profile's required QoS metadata parses as rosbag2 reads it
    for channel in summary.channels.values():
        (profile,) = yaml.safe_load(channel.metadata["offered_qos_profiles"])
        assert profile["reliability"] == 1 and profile["deadline"] == {"sec": 9223372036, "nsec": 854775807}


def test_chunked_reading_is_independent_of_chunk_size(messy):
    folder, _, _ = messy
    whole = concatenate(list(read_mcap_chunks(folder / "in.mcap", joint_names=JOINTS, chunk_samples=10**9)))
    parts = list(read_mcap_chunks(folder / "in.mcap", joint_names=JOINTS, chunk_samples=7, reorder_window=0.01))
    assert len(parts) == -(-SAMPLES // 7) and {p.n_samples for p in parts[:-1]} == {7}
    joined = concatenate(parts)
    assert np.array_equal(joined.time_ns, whole.time_ns) and np.array_equal(joined.position, whole.position)
    assert joined.velocity is None and joined.time[0] == 0.0


def test_output_with_measured_effort_wrenches_and_custom_topic(tmp_path):
    stamps, position, effort = sample_motion("arm7_trajectory_full.csv", 200)
    messages = [("/js", ns, ns, JOINTS, position[i], [], effort[i]) for i, ns in enumerate(stamps)]
    write_ros2_mcap(tmp_path / "in.mcap", messages)
    run_torques(ROBOT, tmp_path / "in.mcap", tmp_path / "out.mcap", writer_options={"output_topic": "/tau"},
                options=TorqueOptions(wrenches=True))
    topics, summary, _, _ = decoded(tmp_path / "out.mcap")
    measured = np.array([v.effort for _, v in topics["/rnecli/measured_effort"]])
    assert np.array_equal(measured, effort)  # unchanged
    assert len(topics["/tau"]) == 200
    from rnecli.loaders import load_robot
    model = load_robot(ROBOT)
    for joint in JOINTS:
        wrenches = topics[f"/rnecli/wrench/{joint}"]
        assert len(wrenches) == 200
        assert {v.header.frame_id for _, v in wrenches} == {model.link_names[model.joint_names.index(joint)]}
    # The same wrenches as the CSV output's force/moment columns, bit for bit.
    run_torques(ROBOT, tmp_path / "in.mcap", tmp_path / "out.csv",
                options=TorqueOptions(wrenches=True))
    table = csv_table(tmp_path / "out.csv")
    for joint in JOINTS:
        values = [v.wrench for _, v in topics[f"/rnecli/wrench/{joint}"]]
        for kind, field in (("force", "force"), ("moment", "torque")):
            got = np.array([[getattr(getattr(w, field), a) for a in "xyz"] for w in values])
            assert np.array_equal(got, np.column_stack([table[f"{kind}/{joint}/{a}"] for a in "xyz"]))
    # Issue 14: a URDF robot's output also has /tf (at most 100 per s), /tf_static and /robot_description.
    viewer = {c.id for c in summary.channels.values() if c.topic in ("/tf", "/tf_static", "/robot_description")}
    assert len(viewer) == 3
    counts = summary.statistics.channel_message_counts
    assert summary.statistics.message_count - sum(counts[i] for i in viewer) == 200 * (2 + 7)


def test_json_input_schemaless_and_foxglove_give_the_same_torques(tmp_path):
    stamps, position, _ = sample_motion(samples=120)
    variants = {}
    for kind in ("ros2", "json", "foxglove"):
        path = tmp_path / f"{kind}.mcap"
        if kind == "ros2":
            write_ros2_mcap(path, [("/j", ns, ns, JOINTS, position[i], [], []) for i, ns in enumerate(stamps)])
        else:
            with open(path, "wb") as handle:
                writer = McapWriter(handle)
                writer.start()
                schema = (writer.register_schema("foxglove.JointStates", "jsonschema", b"{}")
                          if kind == "foxglove" else 0)
                channel = writer.register_channel("/j", "json", schema)
                for i, ns in enumerate(stamps):
                    if kind == "json":
                        body = {"header": {"stamp": stamp(ns)}, "name": JOINTS[::-1],
                                "position": position[i, ::-1].tolist(), "velocity": [], "effort": []}
                    else:
                        body = {"timestamp": {"sec": int(ns) // 10**9, "nsec": int(ns) % 10**9},
                                "joints": [{"name": j, "position": float(position[i, k])}
                                           for k, j in enumerate(JOINTS)]}
                    writer.add_message(channel, ns, json.dumps(body).encode(), ns)
                writer.finish()
        variants[kind] = run_torques(ROBOT, path, tmp_path / f"{kind}.csv")
        assert variants[kind].samples == 120
    reference = (tmp_path / "ros2.csv").read_bytes()
    assert (tmp_path / "json.csv").read_bytes() == reference
    assert (tmp_path / "foxglove.csv").read_bytes() == reference


def test_json_output_format(tmp_path, messy):
    folder, stamps, _ = messy
    run_torques(ROBOT, folder / "in.mcap", tmp_path / "out.mcap", writer_options={"format": "json"})
    reference = csv_table(folder / "from_csv.csv")
    with open(tmp_path / "out.mcap", "rb") as handle:
        reader = make_reader(handle, validate_crcs=True)
        summary = reader.get_summary()
        schema = next(iter(summary.schemas.values()))
        assert schema.encoding == "jsonschema" and schema.name == JOINT_STATE
        messages = [json.loads(m.data) for _, c, m in reader.iter_messages(topics=["/rnecli/joint_states"])]
    assert len(messages) == SAMPLES
    assert [m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"] for m in messages] == stamps.tolist()
    assert np.array_equal(np.array([m["effort"] for m in messages]),
                          np.column_stack([reference[f"effort/{j}"] for j in JOINTS]))
    # ... and our JSON output reads back in as a JointState input.
    again = concatenate(list(read_mcap_chunks(tmp_path / "out.mcap", joint_names=JOINTS)))
    assert again.n_samples == SAMPLES and again.velocity is not None


def _rerun_cli():
    """The `rerun` executable rerun-sdk installs beside this Python (or on PATH)."""
    import sys
    beside = Path(sys.executable).parent / "rerun"
    return str(beside) if beside.exists() else shutil.which("rerun")


@pytest.mark.skipif(_rerun_cli() is None, reason="rerun-sdk's rerun CLI is not installed")
def test_rerun_accepts_the_output(tmp_path, messy):
    folder, _, _ = messy
    run_torques(ROBOT, folder / "in.mcap", tmp_path / "out.mcap", writer_options={"copy_input": folder / "in.mcap"})
    rerun = _rerun_cli()
    result = subprocess.run([rerun, "mcap", "info", str(tmp_path / "out.mcap")], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert "/rnecli/joint_states" in result.stdout and "/joint_states" in result.stdout


def test_copy_input_makes_one_self_contained_file(tmp_path, messy):
    folder, _, _ = messy
    run_torques(ROBOT, folder / "in.mcap", tmp_path / "out.mcap", writer_options={"copy_input": folder / "in.mcap"})
    topics, _, _, _ = decoded(tmp_path / "out.mcap")
    original, _, _, _ = decoded(folder / "in.mcap")
    assert [m.data for m, _ in topics["/joint_states"]] == [m.data for m, _ in original["/joint_states"]]
    assert len(topics["/rnecli/joint_states"]) == SAMPLES


def test_out_of_order_beyond_the_window_is_an_error(tmp_path):
    stamps, position, _ = sample_motion(samples=50)
    messages = [("/j", ns, ns, JOINTS, position[i], [], []) for i, ns in enumerate(stamps)]
    messages.append(messages.pop(3))  # 47 samples (94 ms) late
    write_ros2_mcap(tmp_path / "late.mcap", messages)
    with pytest.raises(Exception, match="out of order by more than the reorder window"):
        list(read_mcap_chunks(tmp_path / "late.mcap", joint_names=JOINTS, reorder_window=0.05))
    fine = concatenate(list(read_mcap_chunks(tmp_path / "late.mcap", joint_names=JOINTS)))  # 1 s window
    assert np.array_equal(fine.time_ns, stamps)
    runner = CliRunner()
    narrow = runner.invoke(main, ["torques", str(ROBOT), str(tmp_path / "late.mcap"), "-o", str(tmp_path / "o.csv"),
                                  "--reorder-window", "0.05"])
    assert narrow.exit_code == 3 and "widen --reorder-window" in narrow.output
    assert runner.invoke(main, ["torques", str(ROBOT), str(tmp_path / "late.mcap"), "-o", str(tmp_path / "o.csv"),
                                "-q"]).exit_code == 0


def test_time_sources(tmp_path):
    stamps, position, _ = sample_motion(samples=20)
    logs = stamps + 777
    messages = [("/j", 0 if i % 2 else ns, logs[i], JOINTS, position[i], [], []) for i, ns in enumerate(stamps)]
    write_ros2_mcap(tmp_path / "t.mcap", messages)
    auto = concatenate(list(read_mcap_chunks(tmp_path / "t.mcap", joint_names=JOINTS)))
    assert np.array_equal(auto.time_ns, np.where(np.arange(20) % 2, logs, stamps))
    log = concatenate(list(read_mcap_chunks(tmp_path / "t.mcap", joint_names=JOINTS, time_source="log")))
    assert np.array_equal(log.time_ns, logs) and np.array_equal(log.time, (logs - logs[0]) / 1e9)
    with pytest.raises(Exception, match="header.stamp is zero"):
        list(read_mcap_chunks(tmp_path / "t.mcap", joint_names=JOINTS, time_source="header"))


def test_joints_split_over_two_topics(tmp_path, messy):
    folder, stamps, position = messy
    messages = []
    for i, ns in enumerate(stamps):
        messages.append(("/left", ns, ns, JOINTS[:3], position[i, :3], [], []))
        messages.append(("/right", ns, ns + 10, JOINTS[3:], position[i, 3:], [], []))
    write_ros2_mcap(tmp_path / "two.mcap", messages)
    with pytest.raises(Exception, match="several JointState topics: /left, /right"):
        run_torques(ROBOT, tmp_path / "two.mcap", tmp_path / "x.csv")
    run_torques(ROBOT, tmp_path / "two.mcap", tmp_path / "two.csv", read_options={"topics": ("/left", "/right")})
    assert (tmp_path / "two.csv").read_bytes() == (folder / "from_csv.csv").read_bytes()
    with pytest.raises(Exception, match=r"joint\(s\) arm7_joint4, arm7_joint5, arm7_joint6, arm7_joint7 never appear"):
        run_torques(ROBOT, tmp_path / "two.mcap", tmp_path / "y.csv", read_options={"topics": ("/left",)})
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "y.csv").exists()


def _truncated(tmp_path, messy):
    folder, _, _ = messy
    data = (folder / "in.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:int(len(data) * 0.6)])
    return tmp_path / "cut.mcap"


def test_truncated_file_and_salvage(tmp_path, messy):
    folder, stamps, _ = messy
    cut = _truncated(tmp_path, messy)
    with pytest.raises(Exception, match="truncated or damaged MCAP.*--salvage"):
        run_torques(ROBOT, cut, tmp_path / "out.csv")
    assert not (tmp_path / "out.csv").exists()
    summary = run_torques(ROBOT, cut, tmp_path / "out.csv", read_options={"salvage": True})
    assert 0.3 * SAMPLES < summary.samples < 0.7 * SAMPLES
    assert any("salvage" in w for w in summary.warnings)
    # The salvaged samples are the first ones of the file, with the same torques (except at the
    # cut, where the one-sided difference differs).
    got, full = csv_table(tmp_path / "out.csv"), csv_table(folder / "from_csv.csv")
    n = summary.samples
    assert np.array_equal(got["time"], full["time"][:n])
    assert np.array_equal(got["effort/arm7_joint2"][:n - 2], full["effort/arm7_joint2"][:n - 2])


def _write_other(path, *, joint_names=JOINTS, extra_topic=True, joint_topic=True):
    with open(path, "wb") as handle:
        writer = Ros2Writer(handle)
        if extra_topic:
            schema = writer.register_msgdef("std_msgs/msg/String", "string data")
            writer.write_message("/chatter", schema, {"data": "hello"}, log_time=1)
        if joint_topic:
            schema = writer.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
            for i in range(5):
                writer.write_message("/joint_states", schema, {"header": {"stamp": stamp(10**9 + i), "frame_id": ""},
                                                               "name": list(joint_names),
                                                               "position": [0.1] * len(joint_names),
                                                               "velocity": [], "effort": []}, log_time=10 + i)
        writer.finish()


@pytest.mark.parametrize("case, pattern", [
    ("not_mcap", "not an MCAP file"),
    ("no_joint_topic", r"no JointState topic \(.*topics: /chatter \(std_msgs/msg/String"),
    ("unknown_joints", r"none of the model's joints appear in its messages \(found joints: wheel_left, wheel_right"),
    ("wrong_schema", "topic /chatter: carries std_msgs/msg/String, cdr encoding, expected sensor_msgs/msg/JointState"),
    ("missing_topic", r"--topic /nope: no such topic \(topics: /chatter, /joint_states\)"),
    ("empty_file", "not an MCAP file"),
])
def test_bad_input_is_one_clear_line_and_exit_status_3(tmp_path, case, pattern):
    path = tmp_path / "bad.mcap"
    args = []
    if case == "not_mcap":
        path.write_text("time,a\n0,1\n")
    elif case == "empty_file":
        path.write_bytes(b"")
    elif case == "no_joint_topic":
        _write_other(path, joint_topic=False)
    elif case == "unknown_joints":
        _write_other(path, joint_names=["wheel_left", "wheel_right"], extra_topic=False)
    elif case == "wrong_schema":
        _write_other(path)
        args = ["--topic", "/chatter"]
    elif case == "missing_topic":
        _write_other(path)
        args = ["--topic", "/nope"]
    out = tmp_path / "out.mcap"
    result = CliRunner().invoke(main, ["torques", str(ROBOT), str(path), "-o", str(out), *args])
    assert result.exit_code == 3, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith(f"rnecli: error: {path}"), result.output
    import re
    assert re.search(pattern, lines[0]), lines[0]
    assert list(tmp_path.iterdir()) == [path]  # no output, no temporary file left


def test_cli_absolute_time_and_options(tmp_path, messy):
    folder, stamps, _ = messy
    runner = CliRunner()
    result = runner.invoke(main, ["torques", str(ROBOT), str(folder / "in.mcap"), "-o", str(tmp_path / "abs.csv"),
                                  "--absolute-time"])
    assert result.exit_code == 0, result.output
    assert "warning: dropped 1 exact duplicate" in result.output
    assert np.array_equal(csv_table(tmp_path / "abs.csv")["time"], stamps / 1e9)
    result = runner.invoke(main, ["torques", str(ROBOT), str(folder / "in.csv"), "-o", str(tmp_path / "x.csv"),
                                  "--copy-input"])
    assert result.exit_code == 2 and "--copy-input" in result.output
    result = runner.invoke(main, ["torques", str(ROBOT), str(folder / "in.mcap"), "-o", str(tmp_path / "o.mcap"),
                                  "--output-topic", "/effort", "--copy-input", "--format", "cdr", "-q"])
    assert result.exit_code == 0, result.output
    topics, _, _, _ = decoded(tmp_path / "o.mcap")
    assert set(topics) == {"/effort", "/joint_states", "/tf", "/tf_static", "/robot_description"}  # issue 14: + the robot


@pytest.mark.parametrize("layout", ["lz4", "uncompressed", "no_index", "no_chunks"])
def test_other_file_layouts_read_the_same(tmp_path, messy, layout):
    """lz4 and uncompressed chunks, files without a summary (linear reading), unchunked messages."""
    from mcap.writer import CompressionType, IndexType

    folder, _, _ = messy
    options = {"lz4": dict(compression=CompressionType.LZ4),
               "uncompressed": dict(compression=CompressionType.NONE),
               "no_index": dict(index_types=IndexType.NONE, repeat_channels=False, repeat_schemas=False,
                                use_statistics=False, use_summary_offsets=False),
               "no_chunks": dict(use_chunking=False, index_types=IndexType.NONE)}[layout]
    path = tmp_path / f"{layout}.mcap"
    with open(folder / "in.mcap", "rb") as source, open(path, "wb") as handle:
        reader = make_reader(source)
        writer = McapWriter(handle, chunk_size=4096, **options)
        writer.start(profile="ros2")
        ids = {}
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic not in ids:
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data)
                ids[channel.topic] = writer.register_channel(channel.topic, channel.message_encoding, schema_id)
            writer.add_message(ids[channel.topic], message.log_time, message.data, message.publish_time)
        writer.finish()
    run_torques(ROBOT, path, tmp_path / "out.csv")
    assert (tmp_path / "out.csv").read_bytes() == (folder / "from_csv.csv").read_bytes()


def test_damaged_chunk_in_a_complete_file(tmp_path, messy):
    folder, _, _ = messy
    data = bytearray((folder / "in.mcap").read_bytes())
    with open(folder / "in.mcap", "rb") as handle:
        chunks = sorted(make_reader(handle).get_summary().chunk_indexes, key=lambda c: c.message_start_time)
    middle = chunks[len(chunks) // 2]
    at = middle.chunk_start_offset + middle.chunk_length - 200  # inside its compressed records
    data[at:at + 8] = bytes(8)
    (tmp_path / "bad.mcap").write_bytes(bytes(data))
    with pytest.raises(Exception, match=f"damaged chunk at byte {middle.chunk_start_offset}.*--salvage"):
        run_torques(ROBOT, tmp_path / "bad.mcap", tmp_path / "out.csv")
    summary = run_torques(ROBOT, tmp_path / "bad.mcap", tmp_path / "out.csv", read_options={"salvage": True})
    assert 0 < summary.samples < SAMPLES and any("damaged chunk" in w for w in summary.warnings)


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_salvage_reads_into_a_cut_off_chunk(tmp_path, compression):
    """One big chunk (several compression blocks), cut in the middle: the messages whole in the
    blocks before the cut are kept."""
    from mcap.writer import CompressionType

    stamps, position, _ = sample_motion(samples=2500)
    with open(tmp_path / "one.mcap", "wb") as handle:
        writer = Ros2Writer(handle, chunk_size=1 << 30, compression=getattr(CompressionType, compression.upper()))
        schema = writer.register_msgdef(JOINT_STATE, JOINT_STATE_MSGDEF)
        for i, ns in enumerate(stamps):
            writer.write_message("/j", schema, {"header": {"stamp": stamp(ns), "frame_id": ""}, "name": JOINTS,
                                                "position": list(position[i]), "velocity": [], "effort": []},
                                 log_time=int(ns))
        writer.finish()
    run_torques(ROBOT, tmp_path / "one.mcap", tmp_path / "full.csv")
    data = (tmp_path / "one.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[:len(data) // 2])
    summary = run_torques(ROBOT, tmp_path / "cut.mcap", tmp_path / "out.csv", read_options={"salvage": True})
    assert 0.1 * 2500 < summary.samples < 0.9 * 2500, summary.samples
    got, full = csv_table(tmp_path / "out.csv"), csv_table(tmp_path / "full.csv")
    n = summary.samples
    assert np.array_equal(got["time"], full["time"][:n])
    assert np.array_equal(got["effort/arm7_joint4"][:n - 2], full["effort/arm7_joint4"][:n - 2])


def test_own_output_from_a_csv_reads_back_without_a_zero_stamp_warning(tmp_path):
    """A CSV run starting at t = 0 written as MCAP has a first stamp (and log time) of 0; reading it
    back is not a 'zero header.stamp' fallback (the warning counted it, though nothing changed).
    A zero stamp with a different log time still is."""
    runner = CliRunner()
    bag = tmp_path / "bag.mcap"
    made = runner.invoke(main, ["torques", str(ROBOT), str(DATA / "arm7_trajectory.csv"), "-o", str(bag)])
    assert made.exit_code == 0
    again = runner.invoke(main, ["torques", str(ROBOT), str(bag), "-o", str(tmp_path / "again.csv")])
    assert again.exit_code == 0 and "warning" not in again.stderr, again.stderr
    stamps, position, _ = sample_motion(samples=20)
    messages = [("/j", 0 if i % 2 else ns, ns + 777, JOINTS, position[i], [], []) for i, ns in enumerate(stamps)]
    write_ros2_mcap(tmp_path / "t.mcap", messages)
    result = runner.invoke(main, ["torques", str(ROBOT), str(tmp_path / "t.mcap"), "-o", str(tmp_path / "t.csv")])
    assert "rnecli: warning: 10 message(s) had a zero header.stamp: used their log time" in result.stderr
