"""ROS message types and codecs shared by the bag reader and writer.

- :func:`typestore` — the ROS 2 (Humble) type store with the Livox driver
  messages (``livox_ros_driver`` and ``livox_ros_driver2`` ``CustomMsg``)
  registered, since bags without embedded definitions need them.
- Livox ``CustomMsg`` encode/decode straight from/to the serialised bytes
  (CDR for ROS 2, ROS 1 serialisation): a scan is one structured
  ``np.frombuffer`` instead of 24k Python point objects.
"""

from __future__ import annotations

import struct
from functools import lru_cache
from typing import Any

import numpy as np

__all__ = ["LIVOX_TYPES", "LivoxScan", "decode_livox", "encode_livox_cdr", "typestore"]

LIVOX_POINT_MSG = """\
uint32 offset_time      # offset time relative to the base time (ns)
float32 x               # X axis, unit:m
float32 y               # Y axis, unit:m
float32 z               # Z axis, unit:m
uint8 reflectivity      # reflectivity, 0~255
uint8 tag               # livox tag
uint8 line              # laser number in lidar
"""

LIVOX_CUSTOM_MSG = """\
std_msgs/Header header  # ROS standard message header
uint64 timebase         # The time of first point (ns)
uint32 point_num        # Total number of pointclouds
uint8  lidar_id         # Lidar device id number
uint8[3]  rsvd          # Reserved use
CustomPoint[] points    # Pointcloud data
"""

#: The Livox CustomMsg types (ROS 2 names) this module reads.
LIVOX_TYPES = ("livox_ros_driver/msg/CustomMsg", "livox_ros_driver2/msg/CustomMsg")

# One point as serialised: CDR aligns each element's uint32 to 4 bytes (stride 20);
# ROS 1 packs it (stride 19).
_POINT_FIELDS = {"names": ["offset_time", "x", "y", "z", "reflectivity", "tag", "line"],
                 "formats": ["<u4", "<f4", "<f4", "<f4", "u1", "u1", "u1"],
                 "offsets": [0, 4, 8, 12, 16, 17, 18]}
_POINT_CDR = np.dtype({**_POINT_FIELDS, "itemsize": 20})
_POINT_ROS1 = np.dtype({**_POINT_FIELDS, "itemsize": 19})


@lru_cache(maxsize=1)
def typestore() -> Any:
    """The ROS 2 Humble type store plus both Livox driver message packages."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types: dict = {}
    for package in ("livox_ros_driver", "livox_ros_driver2"):
        types.update(get_types_from_msg(LIVOX_POINT_MSG, f"{package}/msg/CustomPoint"))
        types.update(get_types_from_msg(LIVOX_CUSTOM_MSG, f"{package}/msg/CustomMsg"))
    store.register(types)
    return store


class LivoxScan:
    """A decoded Livox CustomMsg: header stamp (ns), timebase (ns) and the (N,) point records."""

    __slots__ = ("stamp_ns", "timebase", "points")

    def __init__(self, stamp_ns: int, timebase: int, points: np.ndarray):
        self.stamp_ns = stamp_ns
        self.timebase = timebase
        self.points = points


def _align(pos: int, n: int) -> int:
    return (pos + n - 1) // n * n


def decode_livox(raw: bytes | memoryview, ros2: bool) -> LivoxScan:
    """Decode a serialised Livox CustomMsg (either driver version; same layout).

    Raises
    ------
    ValueError
        When the bytes do not hold a consistent message (truncated, wrong type).
    """
    buf = memoryview(raw)
    if ros2:
        # CDR: 4-byte encapsulation header; alignment counts from after it.
        if len(buf) < 4 or buf[1] != 1:
            raise ValueError("not a little-endian CDR message")
        body = buf[4:]
        sec, nsec, nlen = struct.unpack_from("<iII", body, 0)
        pos = 12 + nlen
        pos = _align(pos, 8)
        timebase, point_num = struct.unpack_from("<QI", body, pos)
        pos += 12 + 1 + 3  # timebase, point_num, lidar_id, rsvd[3]
        pos = _align(pos, 4)
        (count,) = struct.unpack_from("<I", body, pos)
        pos += 4
        dtype, size = _POINT_CDR, (20 * count - 1 if count else 0)
    else:
        body = buf
        _seq, sec, nsec, nlen = struct.unpack_from("<IIII", body, 0)
        pos = 16 + nlen
        timebase, point_num = struct.unpack_from("<QI", body, pos)
        pos += 12 + 1 + 3
        (count,) = struct.unpack_from("<I", body, pos)
        pos += 4
        dtype, size = _POINT_ROS1, 19 * count
    if pos + size > len(body) or len(body) - (pos + size) > 1:
        raise ValueError(f"Livox message of {len(body)} bytes cannot hold {count} points")
    if count:
        # np.frombuffer needs count*itemsize bytes: the CDR stream's last element has no tail padding.
        chunk = bytes(body[pos:pos + size]) + (b"\0" if ros2 else b"")
        points = np.frombuffer(chunk, dtype=dtype, count=count)
    else:
        points = np.zeros(0, dtype=dtype)
    return LivoxScan(stamp_ns=int(sec) * 1_000_000_000 + int(nsec), timebase=int(timebase), points=points)


def encode_livox_cdr(stamp_ns: int, frame_id: str, timebase: int, offset_time: np.ndarray, xyz: np.ndarray,
                     reflectivity: np.ndarray, tag: np.ndarray | None = None, line: np.ndarray | None = None) -> bytes:
    """Serialise a Livox CustomMsg as CDR (what ``typestore().serialize_cdr`` would produce)."""
    n = len(xyz)
    name = frame_id.encode() + b"\0"
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    head = struct.pack("<iII", sec, nsec, len(name)) + name
    head += b"\0" * (_align(len(head), 8) - len(head))
    head += struct.pack("<QIB3s", int(timebase), n, 0, b"\0\0\0")
    head += b"\0" * (_align(len(head), 4) - len(head))
    head += struct.pack("<I", n)
    points = np.zeros(n, dtype=_POINT_CDR)
    points["offset_time"] = offset_time
    points["x"], points["y"], points["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    points["reflectivity"] = reflectivity
    if tag is not None:
        points["tag"] = tag
    if line is not None:
        points["line"] = line
    data = points.tobytes()
    return b"\x00\x01\x00\x00" + head + (data[:-1] if n else b"")
