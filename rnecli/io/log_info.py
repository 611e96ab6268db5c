"""What a trajectory file holds, before computing anything (``rnecli info TRAJECTORY``).

:func:`describe_trajectory` returns a JSON-ready dict: the format, the time span (s) and sample
count and rate (Hz), the joints found (and, with a model, which of its joints they match), and for
message logs (MCAP, rosbag2, ROS 1) every topic with its type, encoding and message count, plus the
topics that carry a floating base's motion (odometry, poses, TF), wrenches, IMUs and a robot
description.

Cheap by design: MCAP files and bags are described from their summaries and indexes (message counts,
time range) and from the first batch of JointState messages (the joints); only tables (CSV, and any
other format the registry reads as a table) are streamed, chunk by chunk, for their exact count and
span. For a message log the samples are the JointState messages (messages split over topics, or
sharing a stamp, merge into fewer samples when read); the rate is samples over the log's span.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

from ..errors import InputError

#: Message types by what they tell rnecli (the base's motion, loads, …), for the listing.
ROLES = {
    "odometry": ("nav_msgs/msg/Odometry", "nav_msgs/Odometry"),
    "base pose": ("geometry_msgs/msg/PoseStamped", "geometry_msgs/msg/PoseWithCovarianceStamped",
                  "geometry_msgs/msg/TransformStamped", "foxglove.PoseInFrame", "foxglove.PosesInFrame"),
    "tf": ("tf2_msgs/msg/TFMessage", "tf/tfMessage", "tf2_msgs/TFMessage", "foxglove.FrameTransform",
           "foxglove.FrameTransforms"),
    "twist": ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist"),
    "wrench": ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Wrench"),
    "imu": ("sensor_msgs/msg/Imu", "sensor_msgs/Imu"),
    "robot description": ("std_msgs/msg/String",),
}
#: CSV column prefixes by role (the floating base's and the loads' columns).
COLUMN_ROLES = {"base": ("base/", "base_"), "wrench": ("wrench/", "force_sensor/")}


def _role(topic: str, type_name: str) -> str | None:
    for role, names in ROLES.items():
        if type_name in names:
            if role == "robot description" and not topic.endswith("robot_description"):
                return None
            return role
    return None


def _match(joints: Sequence[str], model_joints: Sequence[str] | None) -> dict | None:
    if model_joints is None:
        return None
    have = set(joints)
    return {"matched": [j for j in model_joints if j in have],
            "missing": [j for j in model_joints if j not in have],
            "not_in_model": [j for j in joints if j not in set(model_joints)]}


def _span(start_ns, end_ns, samples) -> dict:
    duration = None if start_ns is None or end_ns is None else (int(end_ns) - int(start_ns)) / 1e9
    rate = (samples - 1) / duration if samples and samples > 1 and duration else None
    return {"duration_s": duration, "start_time_ns": None if start_ns is None else int(start_ns),
            "end_time_ns": None if end_ns is None else int(end_ns), "rate_hz": rate}


def describe_trajectory(path, *, model_joints: Sequence[str] | None = None, joint_map=None,
                        time_unit: str | None = None) -> dict:
    """The description of trajectory ``path`` (module docstring). ``model_joints``: the robot's
    independent joints, to match against; ``joint_map``: file name → model name (``--map``);
    ``time_unit``: a CSV's time unit (``--time-unit``)."""
    from . import ROSBAG2, is_message_log, trajectory_format

    if not (Path(str(path)).is_file() or Path(str(path)).is_dir()):
        raise InputError(str(path), None, "no such file or folder")
    kind = trajectory_format(path)
    joint_map = dict(joint_map or {})
    if is_message_log(path):
        info = _describe_log(path, kind, ROSBAG2)
    else:
        info = _describe_table(path, kind, time_unit)
    info["joints"] = [joint_map.get(j, j) for j in info["joints"]]
    info["match"] = _match(info["joints"], model_joints)
    return info


def _open_log(path, kind, rosbag2):
    if kind == ".mcap":
        from .mcap import McapSource

        return McapSource(path)
    from .rosbag import open_bag

    return open_bag(path)


def _log_topics(log) -> list[dict]:
    topics = getattr(log, "topics", None)
    if topics is not None:  # a bag
        return [{"topic": t.topic, "type": t.type, "encoding": t.encoding, "messages": t.count} for t in topics()]
    stats = log.summary.statistics if log.summary is not None else None
    out = []
    for cid, channel in sorted(log.channels.items(), key=lambda item: item[1].topic):
        schema = log.schemas.get(channel.schema_id) if channel.schema_id else None
        count = None if stats is None else int(stats.channel_message_counts.get(cid, 0))
        out.append({"topic": channel.topic, "type": schema.name if schema is not None else "",
                    "encoding": channel.message_encoding, "messages": count})
    return out


def _log_range(log):
    span = getattr(log, "time_range_ns", None)
    if span is not None or hasattr(log, "topics"):
        return span
    stats = log.summary.statistics if log.summary is not None else None
    if stats is None or not stats.message_count:
        return None
    return stats.message_start_time, stats.message_end_time


def _topic_span(log, kind, topics, fallback):
    """The log-time span of ``topics``' messages (the JointStates, not the whole log: a latched
    /robot_description at the start must not count), read from the ends through the indexes."""
    from .rosbag import mcap_topic_span

    if fallback is None:
        return None
    try:
        if kind == ".mcap":
            return mcap_topic_span([log.path], topics, fallback)
        return log.topic_span(topics, fallback)
    except Exception:  # noqa: BLE001 - an index the library cannot use: the whole log's span
        return fallback


def _describe_log(path, kind, rosbag2) -> dict:
    from .mcap import ReadStats, read_mcap_chunks, select_channels

    log = _open_log(path, kind, rosbag2)
    try:
        topics = _log_topics(log)
        joint_state_topics = []
        for topic in sorted({t["topic"] for t in topics}):
            try:
                select_channels(log, [topic])
            except InputError:
                continue
            joint_state_topics.append(topic)
        joints: list[str] = []
        refused = None
        if joint_state_topics:
            stats = ReadStats()
            try:
                # One chunk of samples decodes the first batch of messages: every joint name in it.
                first = next(iter(read_mcap_chunks(path, source=log, topics=joint_state_topics, stats=stats,
                                                   chunk_rows=1)), None)
                joints = sorted(stats.names_seen) if first is not None else []
                if first is not None:
                    joints = list(first.joint_names) + [n for n in joints if n not in first.joint_names]
            except InputError as error:
                refused = str(error)
        samples = sum(t["messages"] or 0 for t in topics if t["topic"] in joint_state_topics)
        if any(t["messages"] is None for t in topics if t["topic"] in joint_state_topics):
            samples = None
        span = _topic_span(log, kind, joint_state_topics, _log_range(log)) if joint_state_topics else _log_range(log)
        storage = {".mcap": "MCAP", ".db3": "rosbag2 (sqlite3)", ".bag": "ROS 1 bag"}.get(kind)
        if kind == rosbag2:
            files = getattr(log, "files", None)
            storage = f"rosbag2 (mcap, {len(files)} file{'s' if len(files) != 1 else ''})" if files is not None \
                else "rosbag2 (sqlite3)"
        roles: dict[str, list[str]] = {}
        for t in topics:
            role = _role(t["topic"], t["type"])
            if role is not None:
                roles.setdefault(role, []).append(t["topic"])
        info = {"path": str(path), "format": storage, "samples": samples,
                **_span(span[0] if span else None, span[1] if span else None, samples),
                "joint_state_topics": joint_state_topics, "joints": joints, "topics": topics, "roles": roles,
                "columns": None, "notes": [refused] if refused else []}
        if not joint_state_topics:
            info["notes"].append("no JointState topic (expected sensor_msgs/msg/JointState or "
                                 "foxglove.JointStates)")
        return info
    finally:
        close = getattr(log, "close", None)
        if close is not None:
            close()


def _describe_table(path, kind, time_unit) -> dict:
    import numpy as np

    from . import read_trajectory_chunks

    options = {"time_unit": time_unit} if time_unit else {}
    samples, first_time, last_time, median_dt, joints, dialect = 0, None, None, None, [], None
    warnings: list[str] = []
    for chunk in read_trajectory_chunks(path, **options):
        if first_time is None:
            first_time = float(chunk.time[0])
            joints = list(chunk.metadata.get("file_joints", chunk.joint_names))
            dialect = chunk.metadata.get("csv_dialect")
            if chunk.n_samples > 1:
                median_dt = float(np.median(np.diff(chunk.time)))
            stats = chunk.metadata.get("read_stats")
            warnings = stats.warnings() if stats is not None else []
        samples += chunk.n_samples
        last_time = float(chunk.time[-1])
    duration = None if first_time is None or last_time is None else last_time - first_time
    rate = (samples - 1) / duration if samples > 1 and duration else None
    columns = list(dialect.original) if dialect is not None else None
    roles: dict[str, list[str]] = {}
    for column in columns or ():
        for role, prefixes in COLUMN_ROLES.items():
            if column.startswith(prefixes):
                roles.setdefault(role, []).append(column)
    return {"path": str(path), "format": kind.lstrip(".").upper(), "samples": samples, "duration_s": duration,
            "start_time_s": first_time, "end_time_s": last_time, "rate_hz": rate,
            "median_dt_s": median_dt, "joint_state_topics": None, "joints": joints, "topics": None, "roles": roles,
            "columns": columns, "notes": [*(dialect.notes if dialect is not None else ()), *warnings]}


def format_description(info: dict, robot_label: str | None = None) -> list[str]:
    """``describe_trajectory``'s dict as text lines, like ``ros2 bag info``."""
    def number(value, unit, digits=6):
        return "-" if value is None or (isinstance(value, float) and not math.isfinite(value)) \
            else f"{value:.{digits}g} {unit}".rstrip()

    lines = [f"trajectory: {info['path']}  ({info['format']})"]
    start = info.get("start_time_ns")
    when = ""
    if start is not None:
        import datetime

        moment = datetime.datetime.fromtimestamp(start // 1_000_000_000, tz=datetime.timezone.utc)
        when = f"  (starts {moment.strftime('%Y-%m-%dT%H:%M:%S')}.{start % 1_000_000_000:09d}Z)"
    lines.append(f"duration: {number(info['duration_s'], 's')}{when}")
    what = "" if info.get("joint_state_topics") is None else " JointState messages"
    lines.append(f"samples: {info['samples'] if info['samples'] is not None else '-'}{what}  rate: "
                 f"{number(info['rate_hz'], 'Hz', 5)}")
    lines.append(f"joints ({len(info['joints'])}): {', '.join(info['joints']) or 'none'}")
    match = info.get("match")
    if match is not None:
        total = len(match["matched"]) + len(match["missing"])
        lines.append(f"model joints matched: {len(match['matched'])} of {total}"
                     + (f" (robot: {robot_label})" if robot_label else ""))
        if match["missing"]:
            lines.append(f"  missing from the trajectory: {', '.join(match['missing'])} (--map FILE_NAME=MODEL_NAME, "
                         "or --default-position JOINT=VALUE)")
        if match["not_in_model"]:
            lines.append(f"  not in the model (ignored): {', '.join(match['not_in_model'])}")
    if info.get("topics") is not None:
        topics = info["topics"]
        lines.append(f"topics ({len(topics)}):")
        width = max((len(t["topic"]) for t in topics), default=0)
        type_width = max((len(t["type"]) for t in topics), default=0)
        for t in topics:
            mark = "  <- joint states" if t["topic"] in (info.get("joint_state_topics") or ()) else ""
            count = "-" if t["messages"] is None else str(t["messages"])
            lines.append(f"  {t['topic']:<{width}}  {t['type']:<{type_width}}  {t['encoding']:<5}  {count:>8}{mark}")
    for role, names in info.get("roles", {}).items():
        lines.append(f"{role}: {', '.join(names)}")
    for note in info.get("notes", ()):
        lines.append(f"note: {note}")
    return lines
