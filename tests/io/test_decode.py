"""Bulk decoders (fast path and per-message path) against rosbags' serializers."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from ftlog.io.batch import Batch
from ftlog.io.decode import decode_batch, decode_string

TS = get_typestore(Stores.ROS2_HUMBLE)
TS1 = get_typestore(Stores.ROS1_NOETIC)  # its Header has ROS 1's seq
T = TS.types
Time, Header = T["builtin_interfaces/msg/Time"], T["std_msgs/msg/Header"]
Vector3, Wrench = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Wrench"]
WrenchStamped, JointState = T["geometry_msgs/msg/WrenchStamped"], T["sensor_msgs/msg/JointState"]
String = T["std_msgs/msg/String"]
Header1 = TS1.types["std_msgs/msg/Header"]
Time1 = TS1.types["builtin_interfaces/msg/Time"]


def _hdr(sec: int, nsec: int, frame: str, enc: str, seq: int = 0) -> object:
    if enc == "ros1":
        return Header1(seq, Time1(sec, nsec), frame)
    return Header(Time(sec, nsec), frame)


text = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12
)
floats = st.floats(allow_nan=False, width=64)
encodings = st.sampled_from(["cdr-le", "cdr-be", "ros1"])


def _ser(msg: object, typename: str, enc: str) -> bytes:
    if enc == "ros1":
        return bytes(TS1.serialize_ros1(msg, typename))
    return bytes(TS.serialize_cdr(msg, typename, little_endian=enc == "cdr-le"))


def _rows(d, k: int, array: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    return d.values[int(d.layout_id[k])][array][k]


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 2**31 - 1),
            st.integers(0, 999_999_999),
            st.sampled_from(["ft", "", "ünï", "frame_with_a_long_name"]),
            st.lists(floats, min_size=6, max_size=6),
        ),
        min_size=1,
        max_size=40,
    ),
    encodings,
    st.integers(1, 8),
)
def test_wrench_equals_rosbags(msgs, enc: str, repeat: int) -> None:  # type: ignore[no-untyped-def]
    msgs = msgs * repeat  # repeated lengths: the vectorized group path is exercised
    ws = TS1.types["geometry_msgs/msg/WrenchStamped"] if enc == "ros1" else WrenchStamped
    payloads = [
        _ser(
            ws(_hdr(s, n, f, enc, k), Wrench(Vector3(*v[:3]), Vector3(*v[3:]))),
            WrenchStamped.__msgtype__,
            enc,
        )
        for k, (s, n, f, v) in enumerate(msgs)
    ]
    d = decode_batch(
        Batch.from_payloads(payloads, [0] * len(payloads)),
        "wrench",
        "ros1" if enc == "ros1" else "cdr",
    )
    assert d.ok.all()
    for k, (s, n, f, v) in enumerate(msgs):
        assert d.stamp_ns[k] == s * 1_000_000_000 + n
        np.testing.assert_array_equal(_rows(d, k, 0), v)
        assert d.layouts[int(d.layout_id[k])].frame_id == f
        ref = (TS1.deserialize_ros1 if enc == "ros1" else TS.deserialize_cdr)(
            payloads[k], WrenchStamped.__msgtype__
        )
        assert ref.wrench.torque.z == v[5]


@settings(max_examples=40, deadline=None)
@given(st.data(), encodings, st.integers(1, 6))
def test_joint_state_equals_rosbags(data: st.DataObject, enc: str, repeat: int) -> None:
    msgs = []
    for _ in range(data.draw(st.integers(1, 6))):
        nn = data.draw(st.integers(0, 4))
        names = data.draw(st.lists(text, min_size=nn, max_size=nn))
        sizes = [data.draw(st.sampled_from([0, nn, nn + 1])) for _ in range(3)]  # mismatched too
        arrays = [np.array(data.draw(st.lists(floats, min_size=k, max_size=k))) for k in sizes]
        msgs.append(
            (
                data.draw(st.integers(0, 2**31 - 1)),
                data.draw(st.text(max_size=5).filter(lambda x: "\x00" not in x)),
                names,
                arrays,
            )
        )
    msgs = msgs * repeat
    js = TS1.types["sensor_msgs/msg/JointState"] if enc == "ros1" else JointState
    payloads = [
        _ser(js(_hdr(s, 7, f, enc, k), names, *arrs), JointState.__msgtype__, enc)
        for k, (s, f, names, arrs) in enumerate(msgs)
    ]
    d = decode_batch(
        Batch.from_payloads(payloads, [0] * len(payloads)),
        "joints",
        "ros1" if enc == "ros1" else "cdr",
    )
    assert d.ok.all()
    for k, (s, _f, names, arrs) in enumerate(msgs):
        lay = d.layouts[int(d.layout_id[k])]
        assert d.stamp_ns[k] == s * 1_000_000_000 + 7
        assert list(lay.names) == names
        for a in range(3):
            np.testing.assert_array_equal(_rows(d, k, a), arrs[a])


def test_garbage_is_skipped_not_raised() -> None:
    good = _ser(
        WrenchStamped(Header(Time(1, 2), "ft"), Wrench(Vector3(1, 2, 3), Vector3(4, 5, 6))),
        WrenchStamped.__msgtype__,
        "cdr-le",
    )
    bad = [
        b"",
        b"\x00\x01\x00\x00",
        good[:-3],
        b"\x07\x07" + good[2:],
        good[:12] + b"\xff" * 4 + good[16:],
    ]
    d = decode_batch(Batch.from_payloads([good, *bad], [0] * 6), "wrench", "cdr")
    assert d.ok.tolist() == [True] + [False] * len(bad)


def test_group_with_one_odd_message_uses_the_slow_path_for_it() -> None:
    def msg(frame: str, x: float) -> bytes:
        return _ser(
            WrenchStamped(Header(Time(1, 2), frame), Wrench(Vector3(x, 0, 0), Vector3(0, 0, 0))),
            WrenchStamped.__msgtype__,
            "cdr-le",
        )

    payloads = [msg("ab", float(i)) for i in range(10)] + [msg("cd", 99.0)]  # same length
    d = decode_batch(Batch.from_payloads(payloads, [0] * 11), "wrench", "cdr")
    assert d.ok.all()
    assert {lay.frame_id for lay in d.layouts} == {"ab", "cd"}
    assert _rows(d, 10, 0)[0] == 99.0


def test_string() -> None:
    assert (
        decode_string(_ser(String("<robot/>"), String.__msgtype__, "cdr-le"), "cdr") == "<robot/>"
    )
    s1 = TS1.types["std_msgs/msg/String"]("<robot/>")
    assert decode_string(_ser(s1, String.__msgtype__, "ros1"), "ros1") == "<robot/>"
