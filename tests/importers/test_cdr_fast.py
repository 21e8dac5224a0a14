"""The direct JointState CDR decoder gives exactly what rosbags gives, or declines."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from rina_logs.importers.cdr_fast import JOINT_STATE, JointStateDecoder

STORE = get_typestore(Stores.ROS2_HUMBLE)
T = STORE.types


def _raw(frame: str, names: list[str], pos: np.ndarray, vel: np.ndarray, eff: np.ndarray) -> bytes:
    hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=1_700_000_123, nanosec=456_789),
                                   frame_id=frame)  # fmt: skip
    msg = T[JOINT_STATE](header=hdr, name=names, position=pos, velocity=vel, effort=eff)
    return bytes(STORE.serialize_cdr(msg, JOINT_STATE))


@pytest.mark.parametrize("seed", range(6))
def test_matches_rosbags(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dec = JointStateDecoder()
    for _ in range(3):  # the second and third reuse the cached names
        n = int(rng.integers(0, 14))
        names = ["j" * int(rng.integers(1, 9)) + str(i) for i in range(n)]
        sizes = [n if rng.random() < 0.7 else 0 for _ in range(3)]
        arrays = [rng.normal(size=k) for k in sizes]
        raw = _raw("f" * int(rng.integers(0, 6)), names, *arrays)
        ref = STORE.deserialize_cdr(raw, JOINT_STATE)
        got = dec(raw)
        assert got is not None
        assert (got.header.stamp.sec, got.header.stamp.nanosec, got.header.frame_id) == (
            ref.header.stamp.sec, ref.header.stamp.nanosec, ref.header.frame_id)  # fmt: skip
        assert got.name == ref.name
        for a, b in ((got.position, ref.position), (got.velocity, ref.velocity), (got.effort, ref.effort)):
            np.testing.assert_array_equal(a, b)


def test_declines_what_it_does_not_expect() -> None:
    raw = _raw("base", ["a", "b"], np.ones(2), np.ones(2), np.ones(2))
    dec = JointStateDecoder()
    assert dec(b"\x00\x00" + raw[2:]) is None  # big-endian encapsulation: rosbags decodes it
    assert dec(raw[:-5]) is None  # truncated
    assert dec(raw + b"\x00" * 8) is None  # trailing bytes rosbags would refuse too
