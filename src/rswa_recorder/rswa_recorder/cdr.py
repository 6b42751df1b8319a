"""CDR decoding of the few robot message types a topic env reads, straight from the recorded bytes.

rclpy's deserialize_message builds a full message object (about 30 us for a JointState); a robot's
bag holds millions of them. These decoders read only the fields the topic env uses, into plain
objects with the same attribute names, so the same code (rswa_core.acting.topic_spec) reads both. A type
without a decoder here goes through rclpy.
"""

from __future__ import annotations

import struct
from types import SimpleNamespace

import numpy as np

_U32 = struct.Struct("<I")


class _Reader:
    """Little-endian CDR (the encapsulation rosbag2 records), aligned from after the 4-byte header."""

    def __init__(self, data: bytes):
        if data[1] != 1:
            raise ValueError("not little-endian CDR")
        self.data, self.pos = data, 4

    def align(self, n: int) -> None:
        self.pos += -(self.pos - 4) % n

    def u32(self) -> int:
        self.align(4)
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def string(self) -> str:
        n = self.u32()
        text = self.data[self.pos:self.pos + n - 1].decode()  # the length counts the terminating NUL
        self.pos += n
        return text

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.u32())]

    def array(self, dtype: str, size: int) -> np.ndarray:
        n = self.u32()
        if n:
            self.align(size)
        values = np.frombuffer(self.data, dtype, n, self.pos)
        self.pos += n * size
        return values

    def doubles(self) -> np.ndarray:
        return self.array("<f8", 8)

    def header(self) -> SimpleNamespace:
        self.align(4)
        sec, nanosec = struct.unpack_from("<iI", self.data, self.pos)
        self.pos += 8
        self.string()  # frame_id
        return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec))


def _joint_state(r: _Reader):
    header = r.header()
    name = r.strings()
    return SimpleNamespace(header=header, name=name, position=r.doubles(), velocity=r.doubles(), effort=r.doubles())


def _multi_array(dtype: str, size: int):
    def decode(r: _Reader):
        for _ in range(r.u32()):  # layout.dim: label, size, stride
            r.string()
            r.pos += 8
        r.u32()  # layout.data_offset
        return SimpleNamespace(data=r.array(dtype, size))
    return decode


def _joint_trajectory(r: _Reader):
    r.header()
    joint_names = r.strings()
    points = []
    for _ in range(r.u32()):
        positions, velocities, accelerations, effort = r.doubles(), r.doubles(), r.doubles(), r.doubles()
        r.align(4)
        r.pos += 8  # time_from_start
        points.append(SimpleNamespace(positions=positions, velocities=velocities, accelerations=accelerations,
                                      effort=effort))
    return SimpleNamespace(joint_names=joint_names, points=points)


def _float64(r: _Reader):
    r.align(8)
    return SimpleNamespace(data=struct.unpack_from("<d", r.data, r.pos)[0])


def _bool(r: _Reader):
    return SimpleNamespace(data=bool(r.data[r.pos]))


DECODERS = {
    "sensor_msgs/msg/JointState": _joint_state,
    "std_msgs/msg/Float64MultiArray": _multi_array("<f8", 8),
    "std_msgs/msg/Float32MultiArray": _multi_array("<f4", 4),
    "trajectory_msgs/msg/JointTrajectory": _joint_trajectory,
    "std_msgs/msg/Float64": _float64,
    "std_msgs/msg/Bool": _bool,
}


def decoder(msgtype: str, cls):
    """bytes -> message for this type: a decoder above, else rclpy's (cls: the installed class)."""
    from rclpy.serialization import deserialize_message

    fast = DECODERS.get(msgtype)

    def decode(data: bytes):
        try:
            return fast(_Reader(data)) if fast is not None else deserialize_message(data, cls)
        except ValueError:
            raise
        except Exception as e:  # bytes shorter than their lengths say, or not this type
            raise ValueError(f"not a valid {msgtype} ({type(e).__name__})") from None

    return decode
