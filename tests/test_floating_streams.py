"""A floating base and measured loads through every stream (issue 12, the remaining items): the
default chunk length scaled to the run's width (memory), /tf with the base's pose in an MCAP result,
Parquet/Feather inputs with base/… and wrench/… columns, base and wrench topics from ROS bags."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rnecli.loaders import load_robot

DATA = Path(__file__).resolve().parent / "data" / "floating"
ROOT = Path(__file__).resolve().parents[1]


# ----- the default chunk length ----------------------------------------------------------------


def test_default_chunk_rows_shrink_with_the_width_of_the_run():
    from rnecli import defaults
    from rnecli.chunking import chunk_rows, row_bytes

    arm = load_robot(ROOT / "sample_data" / "arm7.urdf")
    talos = load_robot(DATA / "talos_reduced.urdf")
    floating = talos.with_floating_base()
    # The 7-joint arm keeps the old fixed default: nothing changes for it.
    assert chunk_rows(arm) == defaults.CHUNK_SAMPLES == 65536
    widths = [chunk_rows(arm), chunk_rows(talos), chunk_rows(floating), chunk_rows(floating, loads=2),
              chunk_rows(floating, wrenches=True)]
    assert widths == sorted(widths, reverse=True) and widths[0] > widths[1] and widths[2] > widths[4]
    assert row_bytes(floating) > row_bytes(talos) > row_bytes(arm)
    # The measured bound (bench/floating_base.py): a floating humanoid's chunk fits the byte budget.
    assert chunk_rows(floating) * row_bytes(floating) <= defaults.CHUNK_BYTES
    assert chunk_rows(floating) <= 16384
    for rows in widths:
        assert rows % defaults.CHUNK_MIN_SAMPLES == 0 and rows >= defaults.CHUNK_MIN_SAMPLES
    assert chunk_rows(floating, budget=1) == defaults.CHUNK_MIN_SAMPLES  # never below the minimum


def test_the_run_reads_with_the_scaled_chunk_length_unless_one_is_given(tmp_path, monkeypatch):
    import rnecli.run as run_module
    from rnecli.chunking import chunk_rows
    from rnecli.pipeline import TorqueOptions

    model = load_robot(DATA / "talos_reduced.urdf").with_floating_base()
    seen = []
    real = run_module.read_trajectory_chunks

    def spy(path, **options):
        seen.append(options.get("chunk_rows"))
        return real(path, **options)
    monkeypatch.setattr(run_module, "read_trajectory_chunks", spy)
    log = tmp_path / "walk.csv"
    write_standing_csv(log, model, 40)
    for read_options in (None, {"chunk_rows": None}, {"chunk_rows": 7}):
        run_module.run_torques(DATA / "talos_reduced.urdf", log, tmp_path / "o.csv", TorqueOptions(), model=model,
                               read_options=read_options)
    assert seen == [chunk_rows(model), chunk_rows(model), 7]


def write_standing_csv(path, model, T, *, loads=()):
    """A small floating-base log: joints, base pose (a slow turn through a quaternion sign flip), loads."""
    t = np.arange(T) / 100.0
    names = model.independent_names
    k = np.arange(1, len(names) + 1)
    columns = {"time": t}
    q = 0.3 * np.sin(np.outer(t, 0.5 + 0.1 * k) + k)
    for j, name in enumerate(names):
        columns[f"position/{name}"] = q[:, j]
    angle = 0.5 * np.sin(2 * t)
    quat = np.column_stack([0.1 * np.sin(angle / 2), np.zeros(T), np.sin(angle / 2) * 0.99, np.cos(angle / 2)])
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    quat[T // 2:] *= -1  # the same rotations, the other sign
    pos = np.column_stack([0.3 * t, 0.05 * np.sin(3 * t), 0.9 + 0.02 * np.cos(3 * t)])
    for axis, column in zip("xyz", pos.T):
        columns[f"base/position/{axis}"] = column
    for axis, column in zip("xyzw", quat.T):
        columns[f"base/orientation/{axis}"] = column
    for j, link in enumerate(loads):
        for c, name in enumerate([f"force/{a}" for a in "xyz"] + [f"moment/{a}" for a in "xyz"]):
            columns[f"wrench/{link}/{name}"] = np.sin((j + 1) * t + c) * (40.0 if c < 3 else 2.0)
    data = np.column_stack(list(columns.values()))
    path.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(x)) for x in row) for row in data) + "\n")
    return columns


# ----- /tf with a floating base --------------------------------------------------------------------


# The mcap-ros2-support reading and the composition of /tf transforms of the fixed-base /tf tests.
from test_mcap_tf import decoded  # noqa: E402
from test_mcap_tf import world_poses as composed  # noqa: E402


def cli(*args):
    from click.testing import CliRunner

    from rnecli.cli import main

    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


@pytest.mark.parametrize("robot,world,extra", [("solo12", "world", ()), ("solo12", "odom", ("--world-frame", "odom")),
                                               ("talos_reduced", "map", ("--world-frame", "map", "--chunk-size", "9"))])
def test_mcap_tf_carries_the_floating_base_pose_then_the_link_tree(tmp_path, robot, world, extra):
    from rnecli.dynamics import body_poses, expand_mimic
    from rnecli.transforms import quaternion_to_rotation

    path = DATA / f"{robot}.urdf"
    model = load_robot(path).with_floating_base()
    log = tmp_path / "walk.csv"
    columns = write_standing_csv(log, model, 60)
    out = tmp_path / "walk.mcap"
    result = cli("torques", path, log, "-o", out, "--floating-base", "-q", *extra)
    assert result.exit_code == 0, result.stderr
    messages = decoded(out, ["/tf", "/tf_static", "/robot_description", "/rnecli/base_wrench"])
    assert len(messages["/tf_static"]) == 1 and len(messages["/robot_description"]) == 1
    assert messages["/robot_description"][0][1].data == path.read_text(encoding="utf-8")
    static = messages["/tf_static"][0][1].transforms
    tf = messages["/tf"]
    time = columns["time"]
    # 100 Hz of trajectory time at 100 Hz samples: every sample gets its /tf message.
    assert [t for t, _ in tf] == [int(round(x * 1e9)) for x in time]
    q = np.column_stack([columns[f"position/{n}"] for n in model.independent_names])
    p_base = np.column_stack([columns[f"base/position/{a}"] for a in "xyz"])
    quat = np.column_stack([columns[f"base/orientation/{a}"] for a in "xyzw"])
    R_base = quaternion_to_rotation(quat)
    R_body, p_body = body_poses(model, expand_mimic(model, q))  # in the base frame
    worst = 0.0
    for k, (_, message) in enumerate(tf):
        first = message.transforms[0]  # the base's pose comes first, from the world frame
        assert (first.header.frame_id, first.child_frame_id) == (world, model.base_link)
        poses = composed(static, message.transforms, world)
        assert set(poses) == set(model.frames) | {world}  # every link reachable from the world
        R0, p0 = poses[model.base_link]
        worst = max(worst, np.abs(R0 - R_base[k]).max(), np.abs(p0 - p_base[k]).max())
        for i, link in enumerate(model.link_names):
            R, p = poses[link]
            worst = max(worst, np.abs(R - R_base[k] @ R_body[k, i]).max(),
                        np.abs(p - (R_base[k] @ p_body[k, i] + p_base[k])).max())
    assert worst < 1e-12, worst
    assert len(messages["/rnecli/base_wrench"]) == len(time)


def test_tf_world_frame_of_a_urdf_floating_joint_and_misuse(tmp_path):
    from rnecli.transforms import LinkTree, robot_description

    text = (DATA / "g1_29dof_with_hand_rev_1_0.urdf").read_text()
    text = text.replace("<!-- <link name=\"world\"></link>", "<link name=\"world\"></link>")
    text = text.replace("<child link=\"pelvis\"/>\n  </joint> -->", "<child link=\"pelvis\"/>\n  </joint>")
    g1 = tmp_path / "g1.urdf"
    g1.write_text(text)
    model = load_robot(g1)
    assert model.floating
    # The URDF's own world link is the base's parent (a viewer finds it in /robot_description).
    tree = LinkTree(model, robot_description(g1))
    assert tree.tf_tree().dynamic[0] == ("world", "pelvis")
    assert LinkTree(model, robot_description(g1), world_frame="odom").tf_tree().dynamic[0] == ("odom", "pelvis")
    arm = ROOT / "sample_data" / "arm7.urdf"
    assert LinkTree(load_robot(arm), robot_description(arm)).base_edge is None  # a fixed base: no world edge
    log = tmp_path / "walk.csv"
    solo = DATA / "solo12.urdf"
    write_standing_csv(log, load_robot(solo).with_floating_base(), 10)
    # --world-frame where it would be ignored, or naming a link: usage errors, nothing written.
    for args, expected in (((solo, log, "-o", tmp_path / "o.csv", "--floating-base", "--world-frame", "odom"),
                            "--world-frame"),
                           ((solo, log, "-o", tmp_path / "o.mcap", "--world-frame", "odom"), "floating base"),
                           ((solo, log, "-o", tmp_path / "o.mcap", "--floating-base", "--world-frame", "base_link"),
                            "link of the robot")):
        result = cli("torques", *args)
        assert result.exit_code == 2 and expected in result.stderr, result.stderr
    assert not list(tmp_path.glob("o.*"))


# ----- Parquet/Feather with base/… and wrench/… columns ----------------------------------------------


def write_table(path, columns: dict) -> None:
    """The same columns as a Parquet or Feather file (float64, bit for bit the CSV's numbers)."""
    import pyarrow as pa

    table = pa.table({name: pa.array(np.asarray(values, float)) for name, values in columns.items()})
    if path.suffix == ".parquet":
        import pyarrow.parquet as pq

        pq.write_table(table, path, row_group_size=23)  # several row groups: blocks ≠ chunks
    else:
        import pyarrow.feather as feather

        feather.write_feather(table, path, chunksize=23)


@pytest.mark.parametrize("suffix", [".parquet", ".feather"])
def test_columnar_input_with_base_and_wrench_columns_equals_the_csv(tmp_path, suffix):
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    robot = DATA / "solo12.urdf"
    model = load_robot(robot).with_floating_base()
    feet = ("FL_FOOT", "HR_FOOT")
    log = tmp_path / "walk.csv"
    columns = write_standing_csv(log, model, 150, loads=feet)
    # A base twist given for half the fields (the rest derived), and a quaternion off unit norm by 1e-4
    # (normalised with a warning, by both readers alike).
    columns["base/angular_velocity/x"] = np.sin(columns["time"])
    columns["base/angular_velocity/y"] = 0 * columns["time"]
    columns["base/angular_velocity/z"] = np.cos(columns["time"])
    columns["base/orientation/w"] = columns["base/orientation/w"] * (1 + 1e-4)
    log.write_text(",".join(columns) + "\n" + "\n".join(",".join(repr(float(x)) for x in row)
                                                         for row in np.column_stack(list(columns.values()))) + "\n")
    table = tmp_path / f"walk{suffix}"
    write_table(table, columns)
    options = TorqueOptions(wrenches=True)
    out_csv, out_table = tmp_path / "from_csv.parquet", tmp_path / "from_table.parquet"
    a = run_torques(robot, log, out_csv, options, model=model, read_options={"chunk_rows": 64})
    b = run_torques(robot, table, out_table, options, model=model, read_options={"chunk_rows": 41})
    assert a.warnings == [w.replace(str(table), str(log)) for w in b.warnings] and len(a.warnings) == 1
    import pyarrow.parquet as pq

    left, right = pq.read_table(out_csv), pq.read_table(out_table)
    assert left.column_names == right.column_names and "base/force/z" in left.column_names
    for name in left.column_names:  # bit for bit
        np.testing.assert_array_equal(right.column(name).to_numpy(), left.column(name).to_numpy(), err_msg=name)
    # The loads matter (not silently dropped): without them the base wrench differs.
    bare = {k: v for k, v in columns.items() if not k.startswith("wrench/")}
    write_table(tmp_path / f"bare{suffix}", bare)
    run_torques(robot, tmp_path / f"bare{suffix}", tmp_path / "bare.parquet", options, model=model)
    assert not np.allclose(pq.read_table(tmp_path / "bare.parquet").column("base/force/z").to_numpy(),
                           left.column("base/force/z").to_numpy())


def test_columnar_bad_base_and_wrench_columns_are_one_clear_line(tmp_path):
    from conftest import assert_one_line_input_error
    from rnecli.pipeline import TorqueOptions
    from rnecli.run import run_torques

    robot = DATA / "solo12.urdf"
    model = load_robot(robot).with_floating_base()
    columns = write_standing_csv(tmp_path / "walk.csv", model, 30, loads=("no_such_link",))
    out = tmp_path / "o.csv"

    def run(table):
        return lambda: run_torques(robot, table, out, TorqueOptions(), model=model)
    bad_link = tmp_path / "link.parquet"
    write_table(bad_link, columns)
    assert_one_line_input_error(run(bad_link), bad_link, "column 'wrench/no_such_link/force/x'")
    quaternion = dict(columns)
    quaternion["base/orientation/w"] = columns["base/orientation/w"].copy()
    quaternion["base/orientation/w"][7] = 3.0
    bad_quaternion = tmp_path / "quaternion.parquet"
    write_table(bad_quaternion, quaternion)
    assert_one_line_input_error(run(bad_quaternion), bad_quaternion, "row 8, columns 'base/orientation/x|y|z|w'")
    missing = {k: v for k, v in columns.items() if k != "base/position/y" and not k.startswith("wrench/")}
    bad_header = tmp_path / "header.feather"
    write_table(bad_header, missing)
    assert_one_line_input_error(run(bad_header), bad_header, "no 'base/position/y'")
    assert not out.exists()


# ----- base and wrench topics from ROS bags --------------------------------------------------------

FEET = ("FL_FOOT", "HR_FOOT")


def bag_events(model, seconds, t0_ns, *, tf_base=False):
    """The messages of a legged robot's log, time ordered: (stamp ns, kind, values). /joint_states at
    100 Hz, the base at 200 Hz (/odom, or /tf: odom → base_footprint → base_link), two foot sensors at
    500 Hz and 1 kHz (sensor convention)."""
    from test_floating_base import analytic_base

    from rnecli.rotations import rotate_back

    names = model.independent_names
    k = np.arange(1, len(names) + 1)
    events = []
    for rate, kind in ((100, "joints"), (200, "base"), (500, 0), (1000, 1)):
        step = 1_000_000_000 // rate
        for i in range(int(seconds * rate) + 1):
            ns = t0_ns + i * step
            t = np.array([(ns - t0_ns) / 1e9])
            if kind == "joints":
                values = 0.4 * np.sin(np.outer(t, 0.7 + 0.1 * k) + k)[0]
            elif kind == "base":
                quat, w, _, p, p_d, _ = analytic_base(t)
                values = (p[0], quat[0], rotate_back(quat, p_d)[0], w[0])
            else:
                values = np.array([np.sin((kind + 1) * t[0] + c) * s for c, s in zip(range(6), (5, 5, 30, 1, 1, 1))])
            events.append((ns, kind, values))
    events.sort(key=lambda e: (e[0], str(e[1])))
    return names, events


def write_bag(path, model, *, kind, seconds=1.0, tf_base=False, t0_ns=1_700_000_000_000_000_000):
    """A bag written by rosbags' own writer: ``kind`` "ros1", "sqlite3" or "mcap" (rosbag2)."""
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Ros2Writer
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    store = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in store.types:  # ROS 1's store lacks it: the bag carries its definition
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    T = store.types
    names, events = bag_events(model, seconds, t0_ns, tf_base=tf_base)
    seq = [0]

    def header(ns, frame=""):
        stamp = T["builtin_interfaces/msg/Time"](sec=int(ns) // 10**9, nanosec=int(ns) % 10**9)
        seq[0] += 1
        return (T["std_msgs/msg/Header"](seq=seq[0], stamp=stamp, frame_id=frame) if ros1
                else T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame))

    def vector(kind, values):
        return T[f"geometry_msgs/msg/{kind}"](*values)

    def transform(ns, parent, child, p, q):
        return T["geometry_msgs/msg/TransformStamped"](
            header=header(ns, parent), child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=vector("Vector3", p),
                                                       rotation=vector("Quaternion", q)))
    zeros = np.zeros(36)
    writer = Ros1Writer(path) if ros1 else Ros2Writer(path, version=9, storage_plugin=(
        StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3))
    topics = {"joints": ("/joint_states", "sensor_msgs/msg/JointState"),
              "base": ("/tf", "tf2_msgs/msg/TFMessage") if tf_base else ("/odom", "nav_msgs/msg/Odometry"),
              0: (f"/ft/{FEET[0]}", "geometry_msgs/msg/WrenchStamped"),
              1: (f"/ft/{FEET[1]}", "geometry_msgs/msg/WrenchStamped")}
    with writer:
        connections = {key: writer.add_connection(topic, msgtype, typestore=store)
                       for key, (topic, msgtype) in topics.items()}
        if tf_base:
            static = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=store)
            message = T["tf2_msgs/msg/TFMessage"](transforms=[transform(t0_ns, "base_footprint", "base_link",
                                                                        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))])
            writer.write(static, t0_ns, store.serialize_ros1(message, "tf2_msgs/msg/TFMessage") if ros1
                         else store.serialize_cdr(message, "tf2_msgs/msg/TFMessage"))
        for ns, key, values in events:
            if key == "joints":
                message = T["sensor_msgs/msg/JointState"](header=header(ns), name=list(names), position=values,
                                                          velocity=np.zeros(0), effort=np.zeros(0))
            elif key == "base" and tf_base:
                p, quat, _, _ = values
                message = T["tf2_msgs/msg/TFMessage"](transforms=[transform(ns, "odom", "base_footprint", p, quat)])
            elif key == "base":
                p, quat, v, w = values
                message = T["nav_msgs/msg/Odometry"](
                    header=header(ns, "odom"), child_frame_id="base_link",
                    pose=T["geometry_msgs/msg/PoseWithCovariance"](
                        pose=T["geometry_msgs/msg/Pose"](position=vector("Point", p),
                                                         orientation=vector("Quaternion", quat)), covariance=zeros),
                    twist=T["geometry_msgs/msg/TwistWithCovariance"](
                        twist=T["geometry_msgs/msg/Twist"](linear=vector("Vector3", v), angular=vector("Vector3", w)),
                        covariance=zeros))
            else:
                message = T["geometry_msgs/msg/WrenchStamped"](
                    header=header(ns, FEET[key]), wrench=T["geometry_msgs/msg/Wrench"](
                        force=vector("Vector3", values[:3]), torque=vector("Vector3", values[3:])))
            msgtype = topics[key][1]
            data = store.serialize_ros1(message, msgtype) if ros1 else store.serialize_cdr(message, msgtype)
            writer.write(connections[key], ns, data)
    return path


def write_equivalent_mcap(path, model, *, seconds=1.0, tf_base=False, t0_ns=1_700_000_000_000_000_000):
    """The same messages as :func:`write_bag`, as an MCAP file by mcap-ros2-support's writer."""
    from mcap_ros2.writer import Writer
    from test_floating_base import _ODOMETRY_MSGDEF, _TF_MSGDEF

    from rnecli.io.jointstate import JOINT_STATE_MSGDEF, WRENCH_STAMPED_MSGDEF

    names, events = bag_events(model, seconds, t0_ns, tf_base=tf_base)

    def header(ns, frame=""):
        return {"stamp": {"sec": int(ns // 10**9), "nanosec": int(ns % 10**9)}, "frame_id": frame}

    def transform(ns, parent, child, p, q):
        return {"header": header(ns, parent), "child_frame_id": child,
                "transform": {"translation": dict(zip("xyz", p)), "rotation": dict(zip("xyzw", q))}}
    with open(path, "wb") as handle:
        writer = Writer(handle)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_MSGDEF)
        od = writer.register_msgdef("nav_msgs/msg/Odometry", _ODOMETRY_MSGDEF)
        tf = writer.register_msgdef("tf2_msgs/msg/TFMessage", _TF_MSGDEF)
        ws = writer.register_msgdef("geometry_msgs/msg/WrenchStamped", WRENCH_STAMPED_MSGDEF)
        if tf_base:
            writer.write_message("/tf_static", tf, {"transforms": [transform(t0_ns, "base_footprint", "base_link",
                                                                             (0, 0, 0), (0, 0, 0, 1))]},
                                 log_time=t0_ns, publish_time=t0_ns)
        for ns, key, values in events:
            if key == "joints":
                writer.write_message("/joint_states", js, {"header": header(ns), "name": list(names),
                                                           "position": list(values), "velocity": [], "effort": []},
                                     log_time=ns, publish_time=ns)
            elif key == "base" and tf_base:
                p, quat, _, _ = values
                writer.write_message("/tf", tf, {"transforms": [transform(ns, "odom", "base_footprint", p, quat)]},
                                     log_time=ns, publish_time=ns)
            elif key == "base":
                p, quat, v, w = values
                writer.write_message("/odom", od, {
                    "header": header(ns, "odom"), "child_frame_id": "base_link",
                    "pose": {"pose": {"position": dict(zip("xyz", p)), "orientation": dict(zip("xyzw", quat))},
                             "covariance": [0.0] * 36},
                    "twist": {"twist": {"linear": dict(zip("xyz", v)), "angular": dict(zip("xyz", w))},
                              "covariance": [0.0] * 36}}, log_time=ns, publish_time=ns)
            else:
                writer.write_message(f"/ft/{FEET[key]}", ws, {"header": header(ns, FEET[key]), "wrench": {
                    "force": dict(zip("xyz", values[:3])), "torque": dict(zip("xyz", values[3:]))}},
                    log_time=ns, publish_time=ns)
        writer.finish()
    return path


@pytest.mark.parametrize("tf_base", [False, True], ids=["odom", "tf"])
@pytest.mark.parametrize("kind", ["ros1", "sqlite3", "mcap"])
def test_bags_base_and_wrench_topics_equal_the_mcap(tmp_path, kind, tf_base):
    pytest.importorskip("rosbags")
    robot = DATA / "solo12.urdf"
    model = load_robot(robot).with_floating_base()
    bag = write_bag(tmp_path / ("walk.bag" if kind == "ros1" else "walk"), model, kind=kind, tf_base=tf_base)
    mcap = write_equivalent_mcap(tmp_path / "walk.mcap", model, tf_base=tf_base)
    base = ["--base-frame", "base_link", "--world-frame", "odom"] if tf_base else ["--base-topic", "/odom"]
    args = ["--floating-base", *base, "--wrench-topic", f"/ft/{FEET[0]}", "--wrench-topic-exerted",
            f"/ft/{FEET[1]}", "-q", "--topic", "/joint_states"]
    outputs = {}
    for name, source in (("mcap", mcap), ("bag", bag)):
        out = tmp_path / f"{name}.csv"
        result = cli("torques", robot, source, "-o", out, *args)
        assert result.exit_code == 0, result.stderr
        outputs[name] = out.read_text()
    assert outputs["bag"] == outputs["mcap"]  # the same numbers, through the same matching code
    # An MCAP result of the bag: /tf names the input's world frame (odometry's header.frame_id, or the
    # top of the /tf chain: odom) as the base's parent; its pose is the base's.
    result = cli("torques", robot, bag, "-o", tmp_path / "bag.mcap", *[a for a in args if a != "odom"
                                                                      and a != "--world-frame"])
    assert result.exit_code == 0, result.stderr
    first = decoded(tmp_path / "bag.mcap", ["/tf"])["/tf"][0][1].transforms[0]
    assert (first.header.frame_id, first.child_frame_id) == ("odom", "base_link")
    header = outputs["bag"].splitlines()[0].split(",")
    assert "base/force/z" in header and len(outputs["bag"].splitlines()) == 1 + 101  # header, 0 … 1 s at 100 Hz


def test_bag_wrench_topic_errors_are_one_clear_line(tmp_path):
    pytest.importorskip("rosbags")
    robot = DATA / "solo12.urdf"
    model = load_robot(robot).with_floating_base()
    bag = write_bag(tmp_path / "walk.bag", model, kind="ros1", seconds=0.2)
    out = tmp_path / "o.csv"
    for args, expected in ((["--base-topic", "/nope"], "topic /nope: no such topic"),
                           (["--base-topic", "/odom", "--wrench-topic", "/joint_states"],
                            "topic /joint_states: carries sensor_msgs/msg/JointState")):
        result = cli("torques", robot, bag, "-o", out, "--floating-base", *args)
        assert result.exit_code == 3 and expected in result.stderr and len(result.stderr.strip().splitlines()) == 1, \
            result.stderr
    assert not out.exists()
