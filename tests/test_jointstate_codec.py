"""The vectorised JointState/WrenchStamped CDR codec against mcap-ros2-support's generic one (the oracle)."""

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from rnecli.io import jointstate as js

ENCODE = serialize_dynamic(js.JOINT_STATE, js.JOINT_STATE_MSGDEF)[js.JOINT_STATE]
DECODE = generate_dynamic(js.JOINT_STATE, js.JOINT_STATE_MSGDEF)[js.JOINT_STATE]
WRENCH_DECODE = generate_dynamic(js.WRENCH_STAMPED, js.WRENCH_STAMPED_MSGDEF)[js.WRENCH_STAMPED]
WRENCH_ENCODE = serialize_dynamic(js.WRENCH_STAMPED, js.WRENCH_STAMPED_MSGDEF)[js.WRENCH_STAMPED]


def message(rng, names, *, velocity=True, effort=True, frame_id="", stamp=None):
    sec, nanosec = stamp if stamp is not None else (int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9)))

    def values():
        return (rng.normal(size=len(names)) * 10.0 ** rng.integers(-300, 300, size=len(names))).tolist()
    return {"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame_id}, "name": list(names),
            "position": values(), "velocity": values() if velocity else [], "effort": values() if effort else []}


def pack(payloads):
    lengths = np.array([len(p) for p in payloads], np.int64)
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.int64)
    return b"".join(payloads), offsets, lengths


def as_table(decoded, n):
    """Per message: (stamp, names, position bytes, velocity bytes, effort bytes) — for exact comparison."""
    table = [None] * n
    for rows, names, position, velocity, effort in decoded.groups:
        for k, row in enumerate(rows):
            table[row] = (int(decoded.stamp_ns[row]), names,
                          *[b"" if a is None else a[k].tobytes() for a in (position, velocity, effort)])
    return table


def mixed_messages(rng, n=400):
    names7 = [f"arm7_joint{i}" for i in range(1, 8)]
    out = []
    for i in range(n):
        kind = i % 7
        if kind in (0, 1, 2):
            out.append(message(rng, names7))  # the regular layout
        elif kind == 3:
            out.append(message(rng, list(rng.permutation(names7))))  # reordered: same length, other bytes
        elif kind == 4:
            out.append(message(rng, names7[:4], velocity=False))  # split and without velocity
        elif kind == 5:
            out.append(message(rng, names7[4:], effort=False, frame_id="base" * (i % 3)))
        else:
            out.append(message(rng, [f"j{k}" * (k + 1) for k in range(int(rng.integers(0, 5)))]))
    return out


def test_vectorised_decoder_agrees_with_generic_bit_for_bit():
    rng = np.random.default_rng(1)
    payloads = [ENCODE(m) for m in mixed_messages(rng)]
    buffer, offsets, lengths = pack(payloads)
    fast = js.decode_joint_states(buffer, offsets, lengths)
    slow = js.decode_joint_states(buffer, offsets, lengths, vectorised=False)
    assert as_table(fast, len(payloads)) == as_table(slow, len(payloads))
    # ... and the regular layout (3 messages in 7) was decoded as one group, not message by message.
    assert max(len(g[0]) for g in fast.groups) == sum(1 for i in range(len(payloads)) if i % 7 < 3)


def test_decoder_matches_the_generic_objects():
    rng = np.random.default_rng(2)
    messages = mixed_messages(rng, 50)
    buffer, offsets, lengths = pack([ENCODE(m) for m in messages])
    table = as_table(js.decode_joint_states(buffer, offsets, lengths), len(messages))
    for m, (stamp, names, position, velocity, effort) in zip(messages, table):
        assert stamp == m["header"]["stamp"]["sec"] * 10**9 + m["header"]["stamp"]["nanosec"]
        assert names == tuple(m["name"])
        assert position == np.array(m["position"], float).tobytes()
        assert velocity == np.array(m["velocity"], float).tobytes()
        assert effort == np.array(m["effort"], float).tobytes()


def test_decoder_falls_back_for_many_layouts_of_one_length_and_offsets_not_back_to_back():
    rng = np.random.default_rng(3)
    # 20 distinct name lists of the same byte length: more than MAX_TEMPLATES_PER_LENGTH templates.
    messages = [message(rng, [f"{chr(97 + k % 26)}{i:02d}" for k in range(3)]) for i in range(20)]
    payloads = [ENCODE(m) for m in messages]
    assert len({len(p) for p in payloads}) == 1
    gap = b"\xff" * 5
    buffer = gap.join(payloads)
    lengths = np.array([len(p) for p in payloads])
    offsets = np.arange(len(payloads)) * (lengths[0] + len(gap))
    fast = as_table(js.decode_joint_states(buffer, offsets, lengths), 20)
    slow = as_table(js.decode_joint_states(buffer, offsets, lengths, vectorised=False), 20)
    assert fast == slow


def test_negative_and_large_stamps():
    rng = np.random.default_rng(4)
    messages = [message(rng, ["a"], stamp=(s, ns)) for s, ns in ((-5, 999_999_999), (2**31 - 1, 0), (0, 1))]
    buffer, offsets, lengths = pack([ENCODE(m) for m in messages])
    decoded = js.decode_joint_states(buffer, offsets, lengths)
    expected = [-5 * 10**9 + 999_999_999, (2**31 - 1) * 10**9, 1]
    assert sorted(decoded.stamp_ns.tolist()) == sorted(expected) and decoded.stamp_ns.tolist() == expected


@pytest.mark.parametrize("velocity,effort", [(True, True), (False, True), (True, False), (False, False)])
def test_encoder_is_byte_identical_to_mcap_ros2(velocity, effort):
    rng = np.random.default_rng(5)
    names = ["shoulder", "elbow", "wrist_very_long_joint_name", "x"]
    n = 30
    stamp = rng.integers(-10**12, 2**31 * 10**9 - 1, size=n)
    q, qd, tau = (rng.normal(size=(n, 4)) for _ in range(3))
    ours = js.encode_joint_states(stamp, names, q, qd if velocity else None, tau if effort else None,
                                  frame_id="base_link")
    for i in range(n):
        sec, nanosec = divmod(int(stamp[i]), 10**9)
        reference = ENCODE({"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": "base_link"},
                            "name": names, "position": q[i].tolist(), "velocity": qd[i].tolist() if velocity else [],
                            "effort": tau[i].tolist() if effort else []})
        assert ours[i].tobytes() == reference


def test_wrench_encoder_is_byte_identical_to_mcap_ros2():
    rng = np.random.default_rng(6)
    stamp = rng.integers(0, 2**31 * 10**9 - 1, size=10)
    force, torque = rng.normal(size=(10, 3)), rng.normal(size=(10, 3))
    for frame in ("", "arm7_link3", "abc"):
        ours = js.encode_wrench_stamped(stamp, frame, force, torque)
        for i in range(10):
            sec, nanosec = divmod(int(stamp[i]), 10**9)
            reference = WRENCH_ENCODE({"header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": frame},
                                       "wrench": {"force": dict(zip("xyz", force[i].tolist())),
                                                  "torque": dict(zip("xyz", torque[i].tolist()))}})
            assert ours[i].tobytes() == reference


def test_round_trip_through_our_encoder_and_decoder():
    rng = np.random.default_rng(7)
    names = [f"j{i}" for i in range(6)]
    stamp = np.sort(rng.integers(0, 10**18, size=1000))
    q, tau = rng.normal(size=(1000, 6)), rng.normal(size=(1000, 6))
    matrix = js.encode_joint_states(stamp, names, q, None, tau)
    decoded = js.decode_joint_states(matrix.reshape(-1), np.arange(1000) * matrix.shape[1],
                                     np.full(1000, matrix.shape[1]))
    (rows, got_names, position, velocity, effort), = decoded.groups
    assert got_names == tuple(names) and velocity is None
    assert np.array_equal(rows, np.arange(1000)) and np.array_equal(decoded.stamp_ns, stamp)
    assert position.tobytes() == q.tobytes() and effort.tobytes() == tau.tobytes()


def test_undecodable_bytes_raise_value_error():
    payload = ENCODE(message(np.random.default_rng(8), ["a", "b"]))
    buffer, offsets, lengths = pack([payload[:-9]])
    with pytest.raises(ValueError, match="undecodable"):
        js.decode_joint_states(buffer, offsets, lengths)


def test_json_joint_states():
    stamp, names, q, qd, tau = js.decode_json_joint_state(
        {"header": {"stamp": {"sec": 3, "nanosec": 7}}, "name": ["a", "b"], "position": [1, 2], "velocity": [],
         "effort": [0.5, 0.25]})
    assert stamp == 3_000_000_007 and names == ("a", "b") and qd.size == 0 and tau.tolist() == [0.5, 0.25]
    stamp, names, q, qd, tau = js.decode_json_joint_state(
        {"timestamp": {"sec": 1, "nsec": 2}, "joints": [{"name": "a", "position": 1.5, "velocity": 2.0}]})
    assert stamp == 1_000_000_002 and names == ("a",) and q.tolist() == [1.5] and qd.tolist() == [2.0] and tau.size == 0
    with pytest.raises(ValueError, match="'name' and 'position'"):
        js.decode_json_joint_state({"data": 1})
