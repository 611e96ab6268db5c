"""A floating base's motion and measured loads from other topics of an MCAP file, matched to the
joint samples by time stamp.

* ``nav_msgs/msg/Odometry`` (``base_topic``): the pose of ``child_frame_id`` (the base) in
  ``header.frame_id`` (the world) → ``base/position`` and ``base/orientation``; the twist, in the
  child frame as the message defines it → ``base/linear_velocity`` and ``base/angular_velocity``.
* or ``tf2_msgs/msg/TFMessage`` on ``/tf`` (and ``/tf_static``) (``base_frame``): the pose of that
  frame in ``world_frame`` (default: the topmost frame above it), the chain of transforms between
  them composed; the rates are then derived like any position series.
* ``geometry_msgs/msg/WrenchStamped`` (``wrench_topics``): ``header.frame_id`` names a link or fixed
  frame of the model. A force/torque sensor publishes the wrench the environment applies to that
  frame (the ROS convention), the opposite of rnecli's load convention (what the link exerts on its
  environment, as ``--wrench``): such a topic is negated. ``exerted_topics`` are topics that already
  publish what the link exerts (not negated).

Time stamps: ``header.stamp`` when non-zero, else the log time. Each joint sample's values are
interpolated between the two messages around its stamp (positions, velocities and wrenches
linearly; the orientation by spherical linear interpolation on the shorter arc). A joint sample
before the first or after the last message of a topic, or between two messages further apart than
``tolerance`` (s), is dropped and counted (a warning at the end of the run).

Streaming: each topic is read alongside the joint chunks, and only the messages around the current
chunk are held, so memory does not grow with the file.

ROS bags (rosbag2 folders, ``.db3``, ROS 1 ``.bag``): the same matching, on the bag's message log
(:func:`rnecli.io.rosbag.open_bag`, the :class:`McapSource` interface); ``open_log`` opens one per
topic (each is read at its own pace). A log that decodes its own messages (``message_decoder``:
rosbags' type stores, for sqlite3 bags without message definitions and ROS 1 types) does so; an
MCAP file's are decoded from its ``ros2msg`` schemas.
"""

from __future__ import annotations

from typing import Callable, Iterable, Iterator, Sequence

import numpy as np

from ...defaults import SYNC_TOLERANCE
from ...errors import InputError
from ...trajectory import Trajectory
from .records import McapSource

ODOMETRY = "nav_msgs/msg/Odometry"
WRENCH_STAMPED = "geometry_msgs/msg/WrenchStamped"


def _stamp(header, log_time: int) -> int:
    ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
    return ns if ns != 0 else int(log_time)


def _odometry(message, log_time):
    p, o = message.pose.pose.position, message.pose.pose.orientation
    v, w = message.twist.twist.linear, message.twist.twist.angular
    return (_stamp(message.header, log_time), message.child_frame_id,
            [p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z])


def _wrench(message, log_time):
    f, n = message.wrench.force, message.wrench.torque
    return _stamp(message.header, log_time), message.header.frame_id, [f.x, f.y, f.z, n.x, n.y, n.z]


def _ros2_name(name: str) -> str:
    """A message type's ROS 2 name: ROS 1 logs name them without ``msg/`` (``nav_msgs/Odometry``)."""
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


def _message_decoder(source, channel, factory):
    """bytes → message for one channel: the log's own decoder when it has one (a bag read through
    rosbags), else mcap-ros2-support's from the channel's ``ros2msg`` schema."""
    own = getattr(source, "message_decoder", None)
    if own is not None:
        return own(channel.id)
    return factory.decoder_for("cdr", source.schemas.get(channel.schema_id))


def _open_mcap(path: str):
    return lambda: McapSource(path)


class _Topic:
    """One topic's messages as a time series, read on demand, holding only what is still needed."""

    def __init__(self, path: str, topic: str, expected: str, decode: Callable, open_log: Callable | None = None):
        self.path, self.topic = path, topic
        self.source = (open_log or _open_mcap(path))()
        channels = [c for c in self.source.channels.values() if c.topic == topic]
        if not channels:
            topics = sorted({c.topic for c in self.source.channels.values()})
            raise InputError(path, f"topic {topic}", f"no such topic (topics: {', '.join(topics) or 'none'})")
        self.decoders: dict = {}
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        for channel in channels:
            schema = self.source.schemas.get(channel.schema_id) if channel.schema_id else None
            if schema is None or _ros2_name(schema.name) != expected or channel.message_encoding != "cdr":
                name = schema.name if schema is not None else "no schema"
                raise InputError(path, f"topic {topic}", f"carries {name} ({channel.message_encoding} encoding), "
                                 f"expected {expected} (CDR)")
            self.decoders[channel.id] = _message_decoder(self.source, channel, factory)
        self.decode = decode
        self.batches = self.source.batches(list(self.decoders))
        self.times = np.zeros(0, np.int64)
        self.values = np.zeros((0, 0))
        self.frame: str | None = None  # the child frame (odometry) or header.frame_id (wrench) of the first message
        self.parent_frame: str | None = None  # odometry: header.frame_id of the first message (the world)
        self.exhausted = False

    def _pull(self) -> None:
        batch = next(self.batches, None)
        if batch is None:
            self.exhausted = True
            return
        stamps, rows = [], []
        for k in range(len(batch)):
            data = batch.buffer[batch.offsets[k]:batch.offsets[k] + batch.lengths[k]].tobytes()
            message = self.decoders[int(batch.channel_id[k])](data)
            stamp, frame, row = self.decode(message, int(batch.log_time[k]))
            if self.frame is None:
                self.frame = frame
                self.parent_frame = getattr(getattr(message, "header", None), "frame_id", None)
            elif frame != self.frame:
                raise InputError(self.path, f"topic {self.topic}", f"changes frame from '{self.frame}' to '{frame}'")
            stamps.append(stamp)
            rows.append(row)
        times = np.concatenate([self.times, np.array(stamps, np.int64)])
        values = np.concatenate([self.values.reshape(-1, len(rows[0])), np.array(rows, float)]) if rows else self.values
        order = np.argsort(times, kind="stable")  # within what is held: messages a little out of order are fine
        self.times, self.values = times[order], values[order]

    def covering(self, last: int):
        """The held messages, read on until one is at or after stamp ``last`` (or the topic ends)."""
        while not self.exhausted and (self.times.size == 0 or self.times[-1] < last):
            self._pull()
        return self.times, self.values

    def release_before(self, first: int) -> None:
        """Forget the messages that no later sample (stamp ≥ ``first``) can need."""
        keep = max(0, int(np.searchsorted(self.times, first, side="right")) - 1)
        self.times, self.values = self.times[keep:], self.values[keep:]


def _bracket(times: np.ndarray, at: np.ndarray, tolerance_ns: int):
    """For each stamp of ``at``: the index of the message at or before it, the interpolation weight
    towards the next one, and whether it is usable (inside the series, no gap beyond the tolerance)."""
    if times.size == 0:
        return np.zeros(at.size, int), np.zeros(at.size), np.zeros(at.size, bool)
    k = np.searchsorted(times, at, side="right") - 1
    inside = (k >= 0) & (at <= times[-1])
    k = np.clip(k, 0, times.size - 1)
    k1 = np.minimum(k + 1, times.size - 1)
    span = (times[k1] - times[k]).astype(float)
    exact = at == times[k]
    usable = inside & (exact | (span <= tolerance_ns))
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(exact | (span == 0), 0.0, (at - times[k]) / np.where(span == 0, 1.0, span))
    return k, u, usable


def _lerp(values, k, u):
    k1 = np.minimum(k + 1, values.shape[0] - 1)
    return values[k] + u[:, None] * (values[k1] - values[k])


def _slerp(quaternions, k, u):
    """Spherical linear interpolation between messages k and k + 1, on the shorter arc (q ≡ −q)."""
    k1 = np.minimum(k + 1, quaternions.shape[0] - 1)
    a, b = quaternions[k], quaternions[k1].copy()
    dot = np.einsum("ti,ti->t", a, b)
    b[dot < 0] *= -1.0
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-9
    sin = np.where(small, 1.0, np.sin(theta))
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / sin)
    wb = np.where(small, u, np.sin(u * theta) / sin)
    out = wa[:, None] * a + wb[:, None] * b
    out[u == 0.0] = a[u == 0.0]  # a sample on a message's stamp takes that message exactly
    from ...rotations import normalised

    return normalised(out)[0]  # as the CSV reader normalises a logged quaternion: the same numbers


TF_MESSAGE = "tf2_msgs/msg/TFMessage"


class _TfTree:
    """The transforms of ``/tf`` (and ``/tf_static``, constant) as one time series per edge
    (child frame → its parent), read on demand like :class:`_Topic`; the base's pose in the world is
    the chain of edges from ``base_frame`` up to ``world_frame`` (default: the topmost frame above it),
    composed."""

    def __init__(self, path: str, base_frame: str, world_frame: str | None, open_log: Callable | None = None):
        self.path, self.base_frame, self.world_frame = path, base_frame, world_frame
        self.topic = "/tf"
        self.source = (open_log or _open_mcap(path))()
        from mcap_ros2.decoder import DecoderFactory

        factory = DecoderFactory()
        self.decoders: dict = {}
        self.static: set = set()
        for channel in self.source.channels.values():
            if channel.topic not in ("/tf", "/tf_static"):
                continue
            schema = self.source.schemas.get(channel.schema_id) if channel.schema_id else None
            if schema is None or _ros2_name(schema.name) != TF_MESSAGE or channel.message_encoding != "cdr":
                raise InputError(path, f"topic {channel.topic}", f"expected {TF_MESSAGE} (CDR)")
            self.decoders[channel.id] = _message_decoder(self.source, channel, factory)
            if channel.topic == "/tf_static":
                self.static.add(channel.id)
        if not self.decoders:
            raise InputError(path, "--base-frame", "the file has no /tf topic")
        self.batches = self.source.batches(list(self.decoders))
        self.parent: dict[str, str] = {}
        self.edges: dict[str, list] = {}  # child → [times (N,), values (N, 7): translation, quaternion]
        self.constant: set = set()  # edges from /tf_static
        self.exhausted = False
        self.found_world: str | None = None

    def _pull(self) -> None:
        batch = next(self.batches, None)
        if batch is None:
            self.exhausted = True
            return
        new: dict[str, tuple[list, list]] = {}
        for k in range(len(batch)):
            data = batch.buffer[batch.offsets[k]:batch.offsets[k] + batch.lengths[k]].tobytes()
            channel = int(batch.channel_id[k])
            for transform in self.decoders[channel](data).transforms:
                child, parent = transform.child_frame_id, transform.header.frame_id
                if self.parent.setdefault(child, parent) != parent:
                    raise InputError(self.path, f"topic /tf, frame '{child}'", f"has two parents "
                                     f"('{self.parent[child]}' and '{parent}'): not a tree")
                if channel in self.static:
                    self.constant.add(child)
                t, r = transform.transform.translation, transform.transform.rotation
                times, rows = new.setdefault(child, ([], []))
                times.append(_stamp(transform.header, int(batch.log_time[k])))
                rows.append([t.x, t.y, t.z, r.x, r.y, r.z, r.w])
        for child, (times, rows) in new.items():
            old_times, old_values = self.edges.get(child, (np.zeros(0, np.int64), np.zeros((0, 7))))
            all_times = np.concatenate([old_times, np.array(times, np.int64)])
            order = np.argsort(all_times, kind="stable")
            self.edges[child] = [all_times[order], np.concatenate([old_values, np.array(rows, float)])[order]]

    def chain(self) -> list[str] | None:
        """The children of the edges from the base up to the world frame (without one: as far up as
        the transforms read so far go), or None while there is none."""
        out: list[str] = []
        frame = self.base_frame
        while frame != self.world_frame and frame in self.parent:
            out.append(frame)
            frame = self.parent[frame]
            if len(out) > len(self.parent):
                raise InputError(self.path, "topic /tf", "the transforms form a cycle")
        if not out or (self.world_frame is not None and frame != self.world_frame):
            return None
        return out

    def covering(self, last: int) -> list[str]:
        """The chain, with the transforms read on until every moving edge of it has one at or after ``last``."""
        while True:
            chain = self.chain()
            if chain is not None and all(c in self.constant or self.edges[c][0][-1] >= last for c in chain):
                return chain
            if self.exhausted:
                if chain is None:
                    want = f"'{self.world_frame}'" if self.world_frame else "a parent frame"
                    raise InputError(self.path, f"--base-frame {self.base_frame}",
                                     f"no chain of /tf transforms from {want} to it (frames: "
                                     f"{', '.join(sorted(set(self.parent) | set(self.parent.values()))) or 'none'})")
                return chain
            self._pull()

    def pose(self, at: np.ndarray, tolerance_ns: int):
        """The base's world position (T, 3), orientation (T, 4) and which samples are usable."""
        from ...rotations import multiply, rotate

        chain = self.covering(int(at[-1]))
        self.found_world = self.parent[chain[-1]]  # the frame the pose is in (named in an MCAP result's /tf)
        position, orientation = np.zeros((at.size, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (at.size, 1))
        usable = np.ones(at.size, bool)
        for child in chain:  # base first: pose_in_parent ∘ (what is composed so far)
            times, values = self.edges[child]
            if child in self.constant:
                k, u, ok = np.full(at.size, times.size - 1), np.zeros(at.size), np.ones(at.size, bool)
            else:
                k, u, ok = _bracket(times, at, tolerance_ns)
            usable &= ok
            t, q = _lerp(values[:, 0:3], k, u), _slerp(values[:, 3:7], k, u)
            position = t + rotate(q, position)
            orientation = multiply(q, orientation)
        return position, orientation, usable

    def release_before(self, first: int) -> None:
        for child, (times, values) in self.edges.items():
            if child in self.constant:
                continue
            keep = max(0, int(np.searchsorted(times, first, side="right")) - 1)
            self.edges[child] = [times[keep:], values[keep:]]


class AuxiliaryStats:
    """Joint samples dropped because a topic had no message close enough around them."""

    def __init__(self) -> None:
        self.dropped: dict[str, int] = {}

    def warnings(self) -> list[str]:
        return [f"dropped {count} joint sample(s) outside or in a gap (> tolerance) of topic {topic}"
                for topic, count in self.dropped.items() if count]


def attach_topics(chunks: Iterable[Trajectory], path, *, base_topic: str | None = None,
                  wrench_topics: Sequence[str] = (), exerted_topics: Sequence[str] = (),
                  tolerance: float = SYNC_TOLERANCE, stats: AuxiliaryStats | None = None,
                  base_frame: str | None = None, world_frame: str | None = None,
                  open_log: Callable | None = None) -> Iterator[Trajectory]:
    """The joint chunks of an MCAP file (or a bag: ``open_log()`` opens its message log, once per
    topic) with the base motion of ``base_topic`` (Odometry) and the loads of the WrenchStamped
    ``wrench_topics`` (negated: sensor convention) and ``exerted_topics`` (as they are) interpolated
    at their stamps (``time_ns``); see the module docstring."""
    path = str(path)
    stats = stats if stats is not None else AuxiliaryStats()
    tolerance_ns = int(round(tolerance * 1e9))
    base = _Topic(path, base_topic, ODOMETRY, _odometry, open_log) if base_topic else None
    tf = _TfTree(path, base_frame, world_frame, open_log) if base_frame and not base_topic else None
    loads = [(_Topic(path, topic, WRENCH_STAMPED, _wrench, open_log), -1.0) for topic in wrench_topics]
    loads += [(_Topic(path, topic, WRENCH_STAMPED, _wrench, open_log), 1.0) for topic in exerted_topics]
    topics = ([base] if base is not None else []) + [t for t, _ in loads]
    for chunk in chunks:
        if chunk.time_ns is None or chunk.n_samples == 0:
            yield chunk
            continue
        at = chunk.time_ns
        keep = np.ones(at.size, bool)
        brackets = []
        for topic in topics:
            times, values = topic.covering(int(at[-1]))
            if times.size == 0 and topic.exhausted:
                raise InputError(path, f"topic {topic.topic}", "no messages")
            k, u, usable = _bracket(times, at, tolerance_ns)
            stats.dropped[topic.topic] = stats.dropped.get(topic.topic, 0) + int(np.count_nonzero(keep & ~usable))
            keep &= usable
            brackets.append((times, values, k, u))
        changes: dict = {}
        if tf is not None:  # the base pose from /tf: its rates are derived (--derive)
            position, orientation, usable = tf.pose(at, tolerance_ns)
            stats.dropped["/tf"] = stats.dropped.get("/tf", 0) + int(np.count_nonzero(keep & ~usable))
            keep &= usable
            changes = {"base_position": position, "base_orientation": orientation}
            tf.release_before(int(at[-1]))
        if base is not None:
            times, values, k, u = brackets[0]
            if times.size:
                from ...rotations import UNIT_ERROR

                deviation = np.abs(np.linalg.norm(values[:, 3:7], axis=1) - 1.0)
                worst = int(np.argmax(deviation))
                if deviation[worst] > UNIT_ERROR:
                    raise InputError(path, f"topic {base_topic}, stamp {times[worst]} ns",
                                     f"expected a unit quaternion, got norm {1.0 + float(deviation[worst]):.6g}")
                changes["quaternion_deviation"] = float(deviation.max())
                changes.update({"base_position": _lerp(values[:, 0:3], k, u),
                           "base_orientation": _slerp(values[:, 3:7], k, u),
                           "base_linear_velocity": _lerp(values[:, 7:10], k, u),
                           "base_angular_velocity": _lerp(values[:, 10:13], k, u)})
        chunk_loads = dict(chunk.loads)
        sources = dict(chunk.metadata.get("load_sources", {}))
        for (topic, sign), (times, values, k, u) in zip(loads, brackets[1 if base is not None else 0:]):
            if not times.size:
                continue
            frame = topic.frame or ""
            value = sign * _lerp(values, k, u)
            chunk_loads[frame] = chunk_loads[frame] + value if frame in chunk_loads else value
            sources[frame] = f"topic {topic.topic} (header.frame_id '{frame}')"
        metadata = dict(chunk.metadata, load_sources=sources, auxiliary_stats=stats)
        # The world frame of the base's pose (odometry's header.frame_id, or the top of the /tf chain):
        # an MCAP result's /tf names it as the base's parent unless --world-frame says otherwise.
        world = tf.found_world if tf is not None else (base.parent_frame if base is not None else None)
        if world:
            metadata["world_frame"] = world
        if "quaternion_deviation" in changes:  # |‖q‖ − 1| normalised away: warned about after the run
            metadata["quaternion_deviation"] = changes.pop("quaternion_deviation")
        out = chunk.replace(loads=chunk_loads, metadata=metadata, **changes)
        for topic in topics:
            topic.release_before(int(at[-1]))
        if not keep.all():
            index = np.flatnonzero(keep)
            out = _take(out, index)
        if out.n_samples:
            yield out


def _take(chunk: Trajectory, index: np.ndarray) -> Trajectory:
    """The samples ``index`` of every series of a chunk."""
    from ...trajectory import BASE_FIELDS

    def pick(a):
        return None if a is None else a[index]
    return chunk.replace(time=chunk.time[index], position=chunk.position[index], velocity=pick(chunk.velocity),
                         acceleration=pick(chunk.acceleration), effort=pick(chunk.effort),
                         time_ns=pick(chunk.time_ns), **{name: pick(getattr(chunk, name)) for name in BASE_FIELDS},
                         loads={link: values[index] for link, values in chunk.loads.items()})
