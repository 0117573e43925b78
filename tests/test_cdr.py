"""The CDR decoders, batch and per message, against rosbags' serializer (the reference)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from ftlog.io.cdr import decode_joint_state, decode_wrench, decode_wrench_batch

TS = get_typestore(Stores.ROS2_HUMBLE)
Time = TS.types["builtin_interfaces/msg/Time"]
Header = TS.types["std_msgs/msg/Header"]
Vector3 = TS.types["geometry_msgs/msg/Vector3"]
Wrench = TS.types["geometry_msgs/msg/Wrench"]
WrenchStamped = TS.types["geometry_msgs/msg/WrenchStamped"]
JointState = TS.types["sensor_msgs/msg/JointState"]

frame_ids = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=40
)
floats = st.floats(allow_nan=False, width=64)


def _wrench(sec: int, nsec: int, frame: str, v: list[float]) -> object:
    return WrenchStamped(Header(Time(sec, nsec), frame), Wrench(Vector3(*v[:3]), Vector3(*v[3:])))


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 2**31 - 1),
            st.integers(0, 999_999_999),
            frame_ids,
            st.lists(floats, min_size=6, max_size=6),
            st.booleans(),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_wrench_batch_equals_rosbags(msgs: list[tuple[int, int, str, list[float], bool]]) -> None:
    payloads = [
        bytes(TS.serialize_cdr(_wrench(s, n, f, v), WrenchStamped.__msgtype__, little_endian=le))
        for s, n, f, v, le in msgs
    ]
    stamp, wrench, frames, ok = decode_wrench_batch(payloads)
    assert ok.all()
    for k, (s, n, f, v, _) in enumerate(msgs):
        assert stamp[k] == s * 1_000_000_000 + n
        np.testing.assert_array_equal(wrench[k], v)
        assert f in frames
        assert decode_wrench(payloads[k])[1] == f


def test_wrench_batch_rejects_garbage_without_raising() -> None:
    good = bytes(
        TS.serialize_cdr(_wrench(1, 2, "ft", [1, 2, 3, 4, 5, 6]), WrenchStamped.__msgtype__)
    )
    bad = [
        b"",
        b"\x00\x01\x00\x00",
        good[:-3],
        b"\x07\x07" + good[2:],
        good[:12] + b"\xff" * 4 + good[16:],
    ]
    _stamp, wrench, _frames, ok = decode_wrench_batch([good, *bad])
    assert ok.tolist() == [True] + [False] * len(bad)
    np.testing.assert_array_equal(wrench[0], [1, 2, 3, 4, 5, 6])


@settings(max_examples=60, deadline=None)
@given(
    st.integers(0, 5),
    st.integers(0, 5),
    st.integers(0, 5),
    st.integers(0, 5),
    frame_ids,
    st.booleans(),
    st.data(),
)
def test_joint_state_equals_rosbags(
    nn: int, npos: int, nvel: int, neff: int, frame: str, le: bool, data: st.DataObject
) -> None:
    names = data.draw(st.lists(frame_ids, min_size=nn, max_size=nn))
    arrs = [
        np.array(data.draw(st.lists(floats, min_size=k, max_size=k)), dtype=np.float64)
        for k in (npos, nvel, neff)
    ]
    msg = JointState(Header(Time(5, 6), frame), names, *arrs)
    raw = bytes(TS.serialize_cdr(msg, JointState.__msgtype__, little_endian=le))
    t, got_names, pos, vel, eff = decode_joint_state(raw)
    assert t == 5_000_000_006
    assert list(got_names) == names
    for got, want in zip((pos, vel, eff), arrs, strict=True):
        np.testing.assert_array_equal(got, want)
