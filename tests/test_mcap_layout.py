"""The CDR result writer lays its records out one MCAP chunk at a time (issue 17): whatever the
chunk size, and however the /tf samples fall against the chunk boundaries (mid-row cuts, /tf
records first or last in a chunk, irregular decimation, /tf on every sample), the file holds the
same messages in the same order, and they decode (with mcap-ros2-support, not rnecli) to the values
written."""

from __future__ import annotations

import numpy as np
import pytest

from rnecli.io.mcap.results import McapResultWriter
from rnecli.io.tf import TfTree

JOINTS = ("j1", "j2", "j3")
FRAMES = (("base", "l1"), ("l1", "l2"), ("l2", "l3"))


def chunk_of(n: int, start: int, rows: np.ndarray, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    time_ns = 1_700_000_000_000_000_000 + (start + np.arange(n, dtype=np.int64)) * 1_000_003
    values = rng.normal(size=(len(rows), len(FRAMES), 7))
    return {"time_ns": time_ns, "position": rng.normal(size=(n, 3)), "velocity": rng.normal(size=(n, 3)),
            "acceleration": rng.normal(size=(n, 3)), "effort": rng.normal(size=(n, 3)),
            "measured_effort": rng.normal(size=(n, 3)), "force": rng.normal(size=(n, 3, 3)),
            "moment": rng.normal(size=(n, 3, 3)), "tf": (rows, values)}


def chunks():
    """Three input chunks: irregular /tf rows (first and last samples included), none, every sample."""
    return [chunk_of(200, 0, np.array([0, 1, 2, 7, 19, 20, 50, 51, 52, 53, 150, 199]), 1),
            chunk_of(37, 200, np.empty(0, np.int64), 2),
            chunk_of(60, 237, np.arange(60), 3)]


def write(path, chunk_bytes: int):
    tree = TfTree(dynamic=FRAMES, static=(("l3", "tool", np.array([0, 0, 0.1, 0, 0, 0, 1.0])),),
                  robot_description="<robot name='r'/>")
    with McapResultWriter(path, JOINTS, wrenches=True, frames={j: f"l{k + 1}" for k, j in enumerate(JOINTS)},
                          chunk_bytes=chunk_bytes, tf=tree) as writer:
        for chunk in chunks():
            writer.write(chunk)


def messages(path):
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        reader = make_reader(handle)
        out = [(c.topic, m.sequence, m.log_time, m.publish_time, bytes(m.data)) for _, c, m in reader.iter_messages()]
        chunk_count = reader.get_summary().statistics.chunk_count
    return out, chunk_count


@pytest.mark.parametrize("chunk_bytes", [97, 1500, 4096, 65_536])
def test_chunk_size_changes_no_message(tmp_path, chunk_bytes):
    write(tmp_path / "whole.mcap", 1 << 30)
    write(tmp_path / "cut.mcap", chunk_bytes)
    whole, whole_chunks = messages(tmp_path / "whole.mcap")
    cut, cut_chunks = messages(tmp_path / "cut.mcap")
    assert cut_chunks > whole_chunks  # the small size did cut the records into more chunks
    assert cut == whole


def test_records_are_sample_major_with_tf_after_their_sample(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    write(tmp_path / "out.mcap", 1500)
    data = chunks()
    time_ns = np.concatenate([c["time_ns"] for c in data])
    effort = np.concatenate([c["effort"] for c in data])
    force = np.concatenate([c["force"] for c in data])
    tf_rows = np.concatenate([c["tf"][0] + s for c, s in zip(data, (0, 200, 237))])
    tf_values = np.concatenate([c["tf"][1] for c in data])
    per_sample = ["/rnecli/joint_states", "/rnecli/measured_effort"] + [f"/rnecli/wrench/{j}" for j in JOINTS]
    expected = []
    for i in range(len(time_ns)):
        expected += [(t, int(time_ns[i])) for t in per_sample]
        if i in set(tf_rows.tolist()):
            expected.append(("/tf", int(time_ns[i])))
    with open(tmp_path / "out.mcap", "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        got = [(c.topic, m.log_time, m.sequence, v) for _, c, m, v in reader.iter_decoded_messages()]
    latched = [g for g in got if g[0] in ("/tf_static", "/robot_description")]
    assert len(latched) == 2
    got = [g for g in got if g[0] not in ("/tf_static", "/robot_description")]
    assert [(t, s) for t, s, _, _ in got] == expected
    efforts = [v for t, _, _, v in got if t == "/rnecli/joint_states"]
    np.testing.assert_array_equal(np.array([e.effort for e in efforts]), effort)
    assert [s for t, _, s, _ in got if t == "/rnecli/joint_states"] == list(range(len(time_ns)))
    wrench = [v for t, _, _, v in got if t == "/rnecli/wrench/j2"]
    np.testing.assert_array_equal(np.array([[w.wrench.force.x, w.wrench.force.y, w.wrench.force.z] for w in wrench]),
                                  force[:, 1])
    tfs = [(s, v) for t, _, s, v in got if t == "/tf"]
    assert [s for s, _ in tfs] == list(range(len(tf_rows)))
    for k, (_, message) in enumerate(tfs):
        for e, transform in enumerate(message.transforms):
            assert (transform.header.frame_id, transform.child_frame_id) == FRAMES[e]
            stamp = transform.header.stamp.sec * 10**9 + transform.header.stamp.nanosec
            assert stamp == time_ns[tf_rows[k]]
            tr, rot = transform.transform.translation, transform.transform.rotation
            assert [tr.x, tr.y, tr.z, rot.x, rot.y, rot.z, rot.w] == tf_values[k, e].tolist()
