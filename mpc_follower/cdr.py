# Copyright 2026 mpc_follower developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Small messages straight from and to their serialized CDR bytes, with ``struct``.

rclpy turns a message into Python objects (an Odometry: a dozen of them and two numpy
covariance arrays, about 40 us here; a DiagnosticArray of 32 values: 35 objects) and
serializes them again on publishing. The controller reads odometry 50 to 100 times a second
and publishes a command every tick: it reads and writes these bytes itself. The layout is
XCDR1, plain CDR, as ``cdr_reader`` describes (and reads, for both byte orders): a 4-byte
encapsulation header, then every primitive aligned to its size from the payload's start; a
``string`` is a ``uint32`` length counting the NUL, the bytes and the NUL (4-aligned).

* ``nav_msgs/msg/Odometry`` (read, ``odometry_from_cdr``): ``std_msgs/Header`` (``int32
  sec``, ``uint32 nanosec``, ``string frame_id``), ``string child_frame_id``,
  ``PoseWithCovariance`` (8-aligned: 7 ``float64`` position x y z, orientation x y z w;
  36 covariance), ``TwistWithCovariance`` (6 ``float64`` linear x y z, angular x y z;
  36 covariance);
* ``tf2_msgs/msg/TFMessage`` (read, ``tf_message_from_cdr``): ``sequence<TransformStamped>``
  (``uint32`` count; per transform the Header, ``string child_frame_id``, 8-aligned 7
  ``float64`` translation x y z, rotation x y z w); the controller reads every ``/tf``
  message, one per odometry from a base that publishes both;
* ``geometry_msgs/msg/Twist`` and ``TwistStamped`` (written, ``twist_cdr``): 6 ``float64``,
  after the Header for the stamped one;
* ``nav_msgs/msg/Odometry`` and ``tf2_msgs/msg/TFMessage`` of one planar pose (written,
  ``planar_odometry_cdr``, ``planar_tf_cdr``: the sim publishes both at every step);
* ``diagnostic_msgs/msg/DiagnosticArray`` (written, ``diagnostic_array_cdr``): Header, then
  ``sequence<DiagnosticStatus>`` (``uint32`` count; per status ``byte level``, ``string``
  name, message, hardware_id, ``sequence<KeyValue>`` of two strings each).

What is written is read back by rclpy as the same message (padding bytes zero, where rclpy's
may hold anything; a test compares them); truncated or malformed data read is a ValueError
saying where. This module imports no ROS package.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import struct
from typing import Sequence

from mpc_follower.cdr_reader import align, CdrReader, PLAIN_CDR_ORDERS

_HEAD = {o: struct.Struct(o + 'iI') for o in PLAIN_CDR_ORDERS.values()}   # sec, nanosec
_POSE = {o: struct.Struct(o + '7d') for o in PLAIN_CDR_ORDERS.values()}
_TWIST = {o: struct.Struct(o + '6d') for o in PLAIN_CDR_ORDERS.values()}
_COVARIANCE_BYTES = 36 * 8


@dataclass(frozen=True)
class OdometryCdr:
    """An Odometry read from CDR: header, child frame, pose (x y z qx qy qz qw), twist."""

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    child_frame_id: str
    pose: tuple[float, float, float, float, float, float, float]
    twist: tuple[float, float, float, float, float, float]


def odometry_from_cdr(data: bytes | bytearray | memoryview) -> OdometryCdr:
    """Return the header, child frame, pose and twist of a serialized Odometry."""
    reader = CdrReader(data, 'nav_msgs/Odometry')
    order = reader.order
    reader.need(0, 8, 'header.stamp')
    sec, nanosec = _HEAD[order].unpack_from(reader.payload, 0)
    frame_id, pos = reader.text(8, 'header.frame_id')
    child, pos = reader.text(align(pos, 4), 'child_frame_id')
    pos = align(pos, 8)
    twist_at = pos + _POSE[order].size + _COVARIANCE_BYTES
    reader.need(pos, twist_at + _TWIST[order].size - pos, 'pose and twist')
    return OdometryCdr(sec, nanosec, frame_id, child,
                       _POSE[order].unpack_from(reader.payload, pos),
                       _TWIST[order].unpack_from(reader.payload, twist_at))


_TRANSFORM = {o: struct.Struct(o + '7d') for o in PLAIN_CDR_ORDERS.values()}   # t, q


@dataclass(frozen=True)
class TransformCdr:
    """A TransformStamped read from CDR: header, child frame, translation, rotation."""

    stamp_sec: int
    stamp_nanosec: int
    frame_id: str
    child_frame_id: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]     # x y z w


def tf_message_from_cdr(data: bytes | bytearray | memoryview) -> list[TransformCdr]:
    """Return the transforms of a serialized ``tf2_msgs/TFMessage``, in order."""
    reader = CdrReader(data, 'tf2_msgs/TFMessage')
    order = reader.order
    head, values = _HEAD[order], _TRANSFORM[order]
    count = reader.uint32(0, 'transforms length')
    out = []
    pos = 4
    for k in range(count):
        reader.need(pos, 8, f'transforms[{k}].header.stamp')
        sec, nanosec = head.unpack_from(reader.payload, pos)
        frame_id, pos = reader.text(pos + 8, f'transforms[{k}].header.frame_id')
        child, pos = reader.text(align(pos, 4), f'transforms[{k}].child_frame_id')
        pos = align(pos, 8)
        reader.need(pos, values.size, f'transforms[{k}].transform')
        v = values.unpack_from(reader.payload, pos)
        out.append(TransformCdr(sec, nanosec, frame_id, child, v[:3], v[3:]))
        pos = align(pos + values.size, 4)
    return out


# --------------------------------------------------------------------------- writing

_LE_HEADER = b'\x00\x01\x00\x00'    # plain CDR, little endian
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_SIX = struct.Struct('<6d')


def _put_string(out: bytearray, text: str) -> None:
    """Append a CDR string (4-aligned length, bytes, NUL) to the payload ``out``."""
    data = text.encode('utf-8') + b'\0'
    out += bytes(-len(out) % 4)
    out += _U32.pack(len(data))
    out += data


def _header(stamp_ns: int, frame_id: str) -> bytearray:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    out = bytearray(_STAMP.pack(sec, nanosec))
    _put_string(out, frame_id)
    return out


def twist_cdr(v: float, w: float, stamp_ns: int | None = None, frame_id: str = '') -> bytes:
    """
    Return a serialized Twist of linear.x = v, angular.z = w (everything else zero).

    With ``stamp_ns`` (node clock, ns) a TwistStamped in ``frame_id``.
    """
    if stamp_ns is None:
        return _LE_HEADER + _SIX.pack(float(v), 0.0, 0.0, 0.0, 0.0, float(w))
    out = _header(stamp_ns, frame_id)
    out += bytes(-len(out) % 8)
    out += _SIX.pack(float(v), 0.0, 0.0, 0.0, 0.0, float(w))
    return _LE_HEADER + bytes(out)


def diagnostic_array_cdr(level: int, name: str, message: str,
                         values: Sequence[tuple[str, str]], stamp_ns: int = 0,
                         hardware_id: str = '') -> bytes:
    """Return a serialized DiagnosticArray of one status with the key/value texts given."""
    out = _header(stamp_ns, '')
    out += bytes(-len(out) % 4)
    out += _U32.pack(1)
    out.append(int(level))
    for text in (name, message, hardware_id):
        _put_string(out, text)
    out += bytes(-len(out) % 4)
    out += _U32.pack(len(values))
    for key, value in values:
        _put_string(out, key)
        _put_string(out, value)
    return _LE_HEADER + bytes(out)


_SEVEN = struct.Struct('<7d')
_COVARIANCE = struct.Struct('<36d')


def _planar_pose(x: float, y: float, yaw: float) -> bytes:
    """Return position (x, y, 0) and orientation (the yaw's quaternion) as 7 float64."""
    half = 0.5 * float(yaw)
    return _SEVEN.pack(float(x), float(y), 0.0, 0.0, 0.0, math.sin(half), math.cos(half))


def planar_odometry_cdr(pose: Sequence[float], twist: Sequence[float], stamp_ns: int,
                        frame_id: str, child_frame_id: str,
                        pose_covariance: Sequence[float],
                        twist_covariance: Sequence[float]) -> bytes:
    """
    Return a serialized Odometry of pose ``[x, y, yaw]`` and twist ``(v, w)``.

    As ``conversions.pose_twist_to_odometry`` makes it (z, roll and pitch zero; the yaw's
    quaternion), with the 36 row-major values of each covariance.
    """
    out = _header(stamp_ns, frame_id)
    _put_string(out, child_frame_id)
    out += bytes(-len(out) % 8)
    out += _planar_pose(pose[0], pose[1], pose[2])
    out += _COVARIANCE.pack(*pose_covariance)
    out += _SIX.pack(float(twist[0]), 0.0, 0.0, 0.0, 0.0, float(twist[1]))
    out += _COVARIANCE.pack(*twist_covariance)
    return _LE_HEADER + bytes(out)


def planar_tf_cdr(pose: Sequence[float], stamp_ns: int, frame_id: str,
                  child_frame_id: str) -> bytes:
    """Return a serialized TFMessage of one transform ``frame_id -> child_frame_id``."""
    out = bytearray(_U32.pack(1))
    out += _header(stamp_ns, frame_id)
    _put_string(out, child_frame_id)
    out += bytes(-len(out) % 8)
    out += _planar_pose(pose[0], pose[1], pose[2])
    return _LE_HEADER + bytes(out)
