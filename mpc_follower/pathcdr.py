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
``nav_msgs/msg/Path`` straight from (and to) its serialized CDR bytes, with numpy.

What a ``raw=True`` subscription delivers is the message as DDS carries it (XCDR1, "plain
CDR"): a 4-byte encapsulation header (``00 01``: little endian, ``00 00``: big endian, then
two option bytes), then the payload, every primitive aligned to its size relative to the
payload's start:

* ``std_msgs/Header``: ``int32 sec``, ``uint32 nanosec``, ``string frame_id`` (``uint32``
  length counting the NUL, the bytes, the NUL);
* ``sequence<PoseStamped>``: ``uint32`` count, then per pose its Header (as above, 4-aligned)
  and its Pose: 7 ``float64`` (position x y z, orientation x y z w), 8-aligned.

When every pose's frame_id has the same length the poses after the first sit at a constant
stride: that is checked by reading every pose's length field through one strided view, and
the doubles are then read through one strided ``(M, 7)`` view, with no Python loop over the
poses (a 100,000-pose path in a few milliseconds instead of rclpy's ~1.6 s of Python
objects). Otherwise a loop over the poses finds their offsets (about a microsecond a pose)
and one gather reads the doubles. The header, the counts and the strings are read by
``cdr_reader.CdrReader`` (as odometry's): malformed or truncated data is a ValueError saying
where.

This module imports no ROS package (``conversions.path_cdr_to_array`` turns the result into
the follower's points like ``path_to_array``).
"""

from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.cdr_reader import align, CdrReader

FloatArray = NDArray[np.float64]

_POSE_BYTES = 7 * 8
# The smallest PoseStamped: 12 header bytes (empty string, length 0) and 56 pose bytes.
_MIN_POSE_BYTES = 12 + _POSE_BYTES


@dataclass(frozen=True)
class PathCdr:
    """
    A Path read from CDR: header, ``poses`` ``(M, 7)`` ``[x y z qx qy qz qw]``.

    ``pose_frame_ids`` are the distinct frame_ids of the poses' own headers in order of
    first appearance (``('',)`` when the poses leave them empty; ``()`` for no poses).
    """

    frame_id: str
    stamp_sec: int
    stamp_nanosec: int
    poses: FloatArray
    pose_frame_ids: tuple[str, ...]

    @property
    def stamp_s(self) -> float:
        """Return the header stamp in seconds."""
        return float(self.stamp_sec) + 1e-9 * float(self.stamp_nanosec)


def _distinct(reader: CdrReader, frames: Sequence[bytes]) -> tuple[str, ...]:
    return tuple(reader.decode(f, 'a pose frame_id') for f in dict.fromkeys(frames))


def _pose_header(reader: CdrReader, start: int, index: int) -> tuple[bytes, int]:
    """Return the frame_id of pose ``index`` at ``start`` and the offset of its doubles."""
    frame, end = reader.string(start + 8, f'pose {index} frame_id')
    return frame, align(end, 8)


def path_array_from_cdr(data: bytes | bytearray | memoryview) -> PathCdr:
    """
    Return the header and poses of a serialized ``nav_msgs/msg/Path`` (XCDR1, LE or BE).

    ``data`` is what ``rclpy.serialization.serialize_message`` returns and what a
    ``raw=True`` subscription delivers. A ValueError says what is wrong with bad data
    (unknown encapsulation, truncation, a pose count larger than the data).
    """
    reader = CdrReader(data, 'nav_msgs/Path')
    order, payload = reader.order, reader.payload
    sec = reader.int32(0, 'header stamp sec')
    nanosec = reader.uint32(4, 'header stamp nanosec')
    frame_id, pos = reader.text(8, 'header frame_id')
    pos = align(pos, 4)
    count = reader.uint32(pos, 'pose count')
    pos += 4
    if count * _MIN_POSE_BYTES > reader.size - pos:
        raise ValueError(f'nav_msgs/Path CDR truncated: {count} poses need at least '
                         f'{count * _MIN_POSE_BYTES} bytes, {reader.size - pos} left')
    if count == 0:
        return PathCdr(frame_id, sec, nanosec, np.zeros((0, 7)), ())
    doubles_dtype = np.dtype(order + 'f8')
    poses = np.empty((count, 7))
    frame0, d0 = _pose_header(reader, pos, 0)
    reader.need(d0, _POSE_BYTES, 'pose 0')
    poses[0] = np.frombuffer(payload, doubles_dtype, 7, d0)
    if count == 1:
        return PathCdr(frame_id, sec, nanosec, poses, _distinct(reader, [frame0]))
    start1 = d0 + _POSE_BYTES
    frame1, d1 = _pose_header(reader, start1, 1)
    stride = d1 + _POSE_BYTES - start1
    end = start1 + (count - 1) * stride
    uniform = end <= reader.size
    if uniform:
        lengths = np.ndarray((count - 1,), np.dtype(order + 'u4'), payload, start1 + 8,
                             (stride,))
        uniform = bool((lengths == lengths[0]).all())
    if uniform:
        # One strided view over the doubles of poses 1..M-1, and one over their frame_ids.
        poses[1:] = np.ndarray((count - 1, 7), doubles_dtype, payload, d1, (stride, 8))
        n = len(frame1)
        names = np.ndarray((count - 1, n), np.uint8, payload, start1 + 12, (stride, 1))
        if n == 0 or (names == names[0]).all():
            frames = [frame0, frame1]
        else:
            rows = np.ascontiguousarray(names).view(np.dtype((np.void, n))).ravel()
            _, first = np.unique(rows, return_index=True)
            frames = [frame0] + [bytes(rows[i]) for i in np.sort(first)]
        return PathCdr(frame_id, sec, nanosec, poses, _distinct(reader, frames))
    # Frame ids of different lengths: find each pose's offsets, then one gather.
    offsets = np.empty(count, dtype=np.int64)
    offsets[0] = d0
    frames = [frame0]
    start = start1
    for i in range(1, count):
        frame, d = _pose_header(reader, start, i)
        frames.append(frame)
        offsets[i] = d
        start = d + _POSE_BYTES
    reader.need(offsets[-1], _POSE_BYTES, f'pose {count - 1}')
    words = np.frombuffer(payload, doubles_dtype, reader.size // 8)
    poses[:] = words[(offsets // 8)[:, None] + np.arange(7)]
    return PathCdr(frame_id, sec, nanosec, poses, _distinct(reader, frames))


def path_array_to_cdr(poses: ArrayLike, frame_id: str = '', stamp_sec: int = 0,
                      stamp_nanosec: int = 0, pose_frame_id: str | None = None,
                      big_endian: bool = False) -> bytes:
    """
    Return the XCDR1 bytes of a ``nav_msgs/msg/Path`` of ``poses`` ``(M, 7)``.

    Every pose gets the stamp and ``pose_frame_id`` (the path's ``frame_id`` when None) in
    its header. What ``rclpy`` publishes for the same message (padding bytes zero), built
    with numpy; a publisher can send it as is (``publish(bytes)``).
    """
    p = np.asarray(poses, dtype=float)
    if p.ndim != 2 or p.shape[1] != 7:
        raise ValueError(f'poses: must have shape (M, 7), got {p.shape}')
    order = '>' if big_endian else '<'
    name = frame_id.encode('utf-8') + b'\0'
    pose_name = (frame_id if pose_frame_id is None else pose_frame_id).encode('utf-8') + b'\0'
    head = struct.pack(order + 'iII', stamp_sec, stamp_nanosec, len(name)) + name
    head += b'\0' * (align(len(head), 4) - len(head))
    head += struct.pack(order + 'I', p.shape[0])
    # Every pose after the first starts 8-aligned; the first one where the header ends.
    out = bytearray(head)
    pose_head = struct.pack(order + 'iII', stamp_sec, stamp_nanosec, len(pose_name)) + pose_name
    if p.shape[0]:
        first = bytearray(pose_head)
        first += b'\0' * (align(len(head) + len(first), 8) - len(head) - len(first))
        out += first + p[0].astype(order + 'f8').tobytes()
    if p.shape[0] > 1:
        lead = pose_head + b'\0' * (align(len(pose_head), 8) - len(pose_head))
        rows = np.empty((p.shape[0] - 1, len(lead) + _POSE_BYTES), dtype=np.uint8)
        rows[:, :len(lead)] = np.frombuffer(lead, np.uint8)
        rows[:, len(lead):] = p[1:].astype(order + 'f8').view(np.uint8)
        out += rows.tobytes()
    return bytes([0, 0 if big_endian else 1, 0, 0]) + bytes(out)
