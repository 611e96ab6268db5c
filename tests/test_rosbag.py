"""ROS bags as trajectories (issue 14, item 1) and a bag's /robot_description as the robot (item 2).

Every bag here is written by rosbags' own writers (rosbag2 MCAP and sqlite3 storage, ROS 1), from
the same motion as a CSV file; rnecli's results from each must be byte for byte the CSV's.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pyarrow.csv as pacsv
import pytest
from click.testing import CliRunner

from rnecli.cli import main
from rnecli.errors import EXIT_BAD_INPUT
from rnecli.io import read_trajectory_chunks
from rnecli.trajectory import concatenate

rosbags = pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Ros1Writer  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Ros2Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "sample_data"
ROBOT = DATA / "arm7.urdf"
JOINTS = [f"arm7_joint{i}" for i in range(1, 8)]
BASE_NS = 1_700_000_000_123_456_789
SAMPLES = 300
JOINT_STATE = "sensor_msgs/msg/JointState"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def motion():
    table = pacsv.read_csv(DATA / "arm7_trajectory.csv")
    columns = {c: table.column(c).to_numpy()[:SAMPLES] for c in table.column_names}
    stamps = BASE_NS + np.round(columns["time"] * 1e9).astype(np.int64)
    position = np.column_stack([columns[f"position/{j}"] for j in JOINTS])
    velocity = np.gradient(position, axis=0) * 100.0  # any values: they are given, not derived
    return stamps, position, velocity


def write_csv(path, stamps, position, velocity):
    time = (stamps - stamps[0]) / 1e9  # as rnecli computes a log's time: seconds from the first stamp
    header = ["time"] + [f"position/{j}" for j in JOINTS] + [f"velocity/{j}" for j in JOINTS]
    with open(path, "w") as handle:
        handle.write(",".join(header) + "\n")
        for i in range(len(time)):
            handle.write(",".join(repr(float(v)) for v in [time[i], *position[i], *velocity[i]]) + "\n")


def _messages(store, stamps, position, velocity, *, ros1=False):
    types = store.types
    Header, Time = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"]
    State = types[JOINT_STATE]
    for i, ns in enumerate(stamps):
        stamp = Time(sec=int(ns) // 10**9, nanosec=int(ns) % 10**9)
        header = Header(seq=i, stamp=stamp, frame_id="") if ros1 else Header(stamp=stamp, frame_id="")
        yield int(ns) + 250_000, State(header=header, name=list(JOINTS), position=position[i], velocity=velocity[i],
                                        effort=np.zeros(0))


def _string(store, text):
    return store.types["std_msgs/msg/String"](data=text)


def write_rosbag2(folder, stamps, position, velocity, *, storage, robot_text=None):
    store = get_typestore(Stores.ROS2_HUMBLE)
    with Ros2Writer(folder, version=9, storage_plugin=storage) as writer:
        if robot_text is not None:
            from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

            never = QosTime(0, 0)
            latched = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL, never,
                          never, QosLiveliness.AUTOMATIC, never, False)
            described = writer.add_connection("/robot_description", "std_msgs/msg/String", typestore=store,
                                              offered_qos_profiles=[latched])
            writer.write(described, int(stamps[0]), store.serialize_cdr(_string(store, robot_text),
                                                                         "std_msgs/msg/String"))
        connection = writer.add_connection("/joint_states", JOINT_STATE, typestore=store)
        other = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=store)
        for k, (log, message) in enumerate(_messages(store, stamps, position, velocity)):
            writer.write(connection, log, store.serialize_cdr(message, JOINT_STATE))
            if k % 50 == 0:
                writer.write(other, log, store.serialize_cdr(_string(store, "hello"), "std_msgs/msg/String"))
    return folder


def write_split_mcap_bag(folder, stamps, position, velocity, parts=3):
    """A rosbag2 folder split into ``parts`` .mcap files, as `ros2 bag record --max-bag-size` leaves
    it: each part written by rosbags, then gathered under one metadata.yaml listing them in order."""
    from ruamel.yaml import YAML

    folder.mkdir()
    edges = np.linspace(0, len(stamps), parts + 1).astype(int)
    files, infos = [], []
    yaml = YAML(typ="safe")
    for k in range(parts):
        part = folder.parent / f"{folder.name}_part{k}"
        sl = slice(edges[k], edges[k + 1])
        write_rosbag2(part, stamps[sl], position[sl], velocity[sl], storage=StoragePlugin.MCAP)
        name = f"{folder.name}_{k}.mcap"
        shutil.move(str(next(part.glob("*.mcap"))), folder / name)
        info = yaml.load((part / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        shutil.rmtree(part)
        files.append(name)
        infos.append(info)
    merged = infos[0]
    merged["relative_file_paths"] = files
    merged["files"] = [dict(i["files"][0], path=n) for i, n in zip(infos, files)]
    merged["message_count"] = sum(i["message_count"] for i in infos)
    yaml.default_flow_style = False
    with open(folder / "metadata.yaml", "w") as handle:
        yaml.dump({"rosbag2_bagfile_information": merged}, handle)
    return folder


def write_ros1_bag(path, stamps, position, velocity):
    store = get_typestore(Stores.ROS1_NOETIC)
    with Ros1Writer(path) as writer:
        connection = writer.add_connection("/joint_states", JOINT_STATE, typestore=store)
        for log, message in _messages(store, stamps, position, velocity, ros1=True):
            writer.write(connection, log, store.serialize_ros1(message, JOINT_STATE))
    return path


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    folder = tmp_path_factory.mktemp("bags")
    stamps, position, velocity = motion()
    write_csv(folder / "motion.csv", stamps, position, velocity)
    out = {"csv": folder / "motion.csv",
           "split_mcap": write_split_mcap_bag(folder / "split", stamps, position, velocity),
           "sqlite3": write_rosbag2(folder / "sqlite", stamps, position, velocity, storage=StoragePlugin.SQLITE3),
           "ros1": write_ros1_bag(folder / "motion.bag", stamps, position, velocity),
           "described": write_rosbag2(folder / "described", stamps, position, velocity, storage=StoragePlugin.MCAP,
                                      robot_text=ROBOT.read_text())}
    out["db3"] = next(out["sqlite"].glob("*.db3")) if "sqlite" in out else next(out["sqlite3"].glob("*.db3"))
    out["metadata"] = out["split_mcap"] / "metadata.yaml"
    return out


def test_split_mcap_bag_is_three_files(bags):
    assert len(list(bags["split_mcap"].glob("*.mcap"))) == 3


@pytest.mark.parametrize("kind", ["split_mcap", "metadata", "sqlite3", "db3", "ros1"])
def test_bag_gives_the_csv_result_byte_for_byte(bags, kind, tmp_path):
    reference = tmp_path / "from_csv.csv"
    assert run("torques", ROBOT, bags["csv"], "-o", reference, "-q", "--wrenches").exit_code == 0
    out = tmp_path / "from_bag.csv"
    result = run("torques", ROBOT, bags[kind], "-o", out, "-q", "--wrenches")
    assert result.exit_code == 0, result.output
    assert out.read_bytes() == reference.read_bytes()


def test_bag_reader_gives_the_messages_values(bags):
    stamps, position, velocity = motion()
    for kind in ("split_mcap", "sqlite3", "ros1"):
        t = concatenate(list(read_trajectory_chunks(bags[kind], joint_names=JOINTS, chunk_rows=64)))
        assert np.array_equal(t.time_ns, stamps)
        assert np.array_equal(t.position, position) and np.array_equal(t.velocity, velocity)


def test_bag_options_apply(bags, tmp_path):
    out = tmp_path / "log_time.csv"
    result = run("torques", ROBOT, bags["sqlite3"], "-o", out, "-q", "--time-source", "log", "--topic",
                 "/joint_states", "--absolute-time")
    assert result.exit_code == 0, result.output
    time = pacsv.read_csv(out).column("time").to_numpy()
    assert time[0] == (BASE_NS + 250_000) / 1e9


def test_robot_from_the_bags_robot_description(bags, tmp_path):
    reference = tmp_path / "with_robot.csv"
    assert run("torques", ROBOT, bags["described"], "-o", reference, "-q").exit_code == 0
    out = tmp_path / "without_robot.csv"
    result = CliRunner().invoke(main, ["torques", str(bags["described"]), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert f"robot: /robot_description of {bags['described']}" in result.output
    assert out.read_bytes() == reference.read_bytes()
    # ROBOT given as the bag itself: the same
    again = tmp_path / "bag_as_robot.csv"
    assert run("torques", bags["described"], bags["described"], "-o", again, "-q").exit_code == 0
    assert again.read_bytes() == reference.read_bytes()


def test_bag_without_robot_description_needs_a_robot(bags, tmp_path):
    result = run("torques", bags["sqlite3"], "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT
    assert "no /robot_description topic" in result.output and "give the robot file" in result.output


def test_refused_bags_say_what_was_found(tmp_path, bags):
    empty = tmp_path / "not_a_bag"
    empty.mkdir()
    result = run("torques", ROBOT, empty, "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "without metadata.yaml" in result.output

    partial = tmp_path / "partial"
    shutil.copytree(bags["split_mcap"], partial)
    next(partial.glob("*_1.mcap")).unlink()
    result = run("torques", ROBOT, partial, "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "not in the folder" in result.output and "_1.mcap" in result.output

    result = run("torques", ROBOT, bags["sqlite3"], "-o", tmp_path / "x.csv", "--topic", "/chatter")
    assert result.exit_code == EXIT_BAD_INPUT and "std_msgs/msg/String" in result.output

    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"not a bag at all")
    result = run("torques", ROBOT, garbage, "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "cannot read it as a ROS 1 bag" in result.output
    assert not (tmp_path / "x.csv").exists()


def test_ros1_irregular_messages_convert_like_rosbags(tmp_path):
    """Joints split over two messages per stamp (different layouts in one batch), a frame id, effort
    in some messages only: the batched ROS 1 → CDR conversion reads what rosbags' deserialiser does."""
    store = get_typestore(Stores.ROS1_NOETIC)
    types = store.types
    Header, Time, State = types["std_msgs/msg/Header"], types["builtin_interfaces/msg/Time"], types[JOINT_STATE]
    stamps, position, velocity = motion()
    path = tmp_path / "split.bag"
    with Ros1Writer(path) as writer:
        connection = writer.add_connection("/joint_states", JOINT_STATE, typestore=store)
        for i, ns in enumerate(stamps):
            header = Header(seq=i, stamp=Time(sec=int(ns) // 10**9, nanosec=int(ns) % 10**9), frame_id="arm" * (i % 2))
            for part in (slice(0, 3), slice(3, 7)):
                effort = position[i, part] * 2 if i % 3 == 0 else np.zeros(0)
                message = State(header=header, name=JOINTS[part], position=position[i, part],
                                velocity=velocity[i, part], effort=effort)
                writer.write(connection, int(ns) + part.start, store.serialize_ros1(message, JOINT_STATE))
    t = concatenate(list(read_trajectory_chunks(path, joint_names=JOINTS)))
    assert np.array_equal(t.time_ns, stamps)
    assert np.array_equal(t.position, position) and np.array_equal(t.velocity, velocity)


def test_batch_takes_bags_as_inputs(bags, tmp_path):
    """A folder of bags: each rosbag2 folder is one input (not its split files), .db3 and .bag files too;
    each result is the one `rnecli torques` writes."""
    logs = tmp_path / "logs"
    logs.mkdir()
    shutil.copytree(bags["split_mcap"], logs / "split")
    shutil.copy(bags["ros1"], logs / "motion.bag")
    shutil.copy(bags["db3"], logs / "lone.db3")
    out = tmp_path / "results"
    result = run("batch", ROBOT, logs, "-d", out, "-j", "1", "-q", "--topic", "/joint_states")
    assert result.exit_code == 0, result.output
    reference = tmp_path / "reference.csv"
    assert run("torques", ROBOT, bags["csv"], "-o", reference, "-q").exit_code == 0
    names = sorted(p.name for p in out.glob("*.csv"))
    assert names == ["lone.csv", "motion.csv", "split.csv"]
    for name in names:
        assert (out / name).read_bytes() == reference.read_bytes(), name


def test_refused_rosbag2_metadata(tmp_path, bags):
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")

    def variant(name, change):
        folder = tmp_path / name
        shutil.copytree(bags["split_mcap"], folder)
        data = yaml.load((folder / "metadata.yaml").read_text())
        change(data["rosbag2_bagfile_information"])
        with open(folder / "metadata.yaml", "w") as handle:
            yaml.dump(data, handle)
        result = run("torques", ROBOT, folder, "-o", tmp_path / f"{name}.csv")
        assert result.exit_code == EXIT_BAD_INPUT and "\n" not in result.output.strip()
        assert not (tmp_path / f"{name}.csv").exists()
        return result.output

    assert "compressed file by file (file, zstd); decompress it first" in variant(
        "compressed", lambda i: i.update(compression_mode="file", compression_format="zstd"))
    assert "storage 'rocksdb' is not supported (expected mcap or sqlite3)" in variant(
        "rocks", lambda i: i.update(storage_identifier="rocksdb"))
    assert "lists no storage files" in variant("empty", lambda i: i.update(relative_file_paths=[]))
    (tmp_path / "notyaml").mkdir()
    (tmp_path / "notyaml" / "metadata.yaml").write_text("rosbag2_bagfile_information: [unclosed\n")
    result = run("torques", ROBOT, tmp_path / "notyaml", "-o", tmp_path / "x.csv")
    assert result.exit_code == EXIT_BAD_INPUT and "malformed YAML" in result.output
