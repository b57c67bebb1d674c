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

"""Paths read straight from CDR equal what rclpy deserializes and path_to_array makes."""

import math
import random
import struct

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from mpc_follower.conversions import path_cdr_to_array, path_points, path_to_array
from mpc_follower.pathcdr import path_array_from_cdr, path_array_to_cdr

SPECIAL_QUATERNIONS = ((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.0), (0.0, 0.0, math.nan, 1.0),
                       (0.0, 0.0, 0.0, -3.0), (math.inf, 0.0, 0.0, 1.0), (1e-10, 0, 0, 0))


def frame_name(rng: random.Random, length: int) -> str:
    return ''.join(rng.choice('abcdefghijklmnopqrstuvwxyz_/0123456789') for _ in range(length))


def random_path(rng: random.Random, count: int, pose_frames: list[str],
                special: float = 0.2) -> tuple[Path, np.ndarray]:
    """Return a Path and its (M, 7) numbers; some orientations unset or degenerate."""
    msg = Path()
    msg.header.frame_id = frame_name(rng, rng.randint(0, 40))
    msg.header.stamp.sec = rng.randint(0, 2 ** 31 - 1)
    msg.header.stamp.nanosec = rng.randint(0, 999_999_999)
    numbers = np.empty((count, 7))
    poses = []
    for i in range(count):
        ps = PoseStamped()
        ps.header.frame_id = rng.choice(pose_frames)
        ps.header.stamp.sec = rng.randint(0, 100)
        p = [rng.uniform(-1e3, 1e3) for _ in range(3)]
        if rng.random() < special:
            q = list(rng.choice(SPECIAL_QUATERNIONS))
        else:
            q = [rng.gauss(0.0, 1.0) for _ in range(4)]
        ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = p
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = q
        numbers[i] = p + q
        poses.append(ps)
    msg.poses = poses
    return msg, numbers


def check(data: bytes, msg: Path, numbers: np.ndarray) -> None:
    path = path_array_from_cdr(data)
    assert path.frame_id == msg.header.frame_id
    assert (path.stamp_sec, path.stamp_nanosec) == (msg.header.stamp.sec,
                                                    msg.header.stamp.nanosec)
    np.testing.assert_array_equal(path.poses, numbers)
    assert path.pose_frame_ids == tuple(dict.fromkeys(ps.header.frame_id for ps in msg.poses))
    expected, frame = path_to_array(deserialize_message(data, Path))
    points, cdr_frame = path_cdr_to_array(data)
    assert cdr_frame == frame
    assert points.shape == expected.shape
    # x, y exactly; yaw to an ulp (numpy's vectorized arctan2 against math.atan2).
    np.testing.assert_array_equal(points[:, :2], expected[:, :2])
    np.testing.assert_allclose(points[:, 2:], expected[:, 2:], rtol=0.0, atol=1e-15)


@pytest.mark.parametrize('seed', range(24))
def test_random_paths_equal_rclpy_deserialize_and_path_to_array(seed):
    rng = random.Random(seed)
    count = rng.choice([0, 1, 2, 3, rng.randint(4, 100), rng.randint(100, 5000)])
    case = seed % 3
    if case == 0:  # one frame for every pose: the strided fast path
        frames = [frame_name(rng, rng.randint(0, 40))]
    elif case == 1:  # same length, different names: fast path, several frame ids
        n = rng.randint(1, 40)
        frames = [frame_name(rng, n) for _ in range(3)]
    else:  # different lengths: the per-pose walk
        frames = [frame_name(rng, rng.randint(0, 40)) for _ in range(3)] + ['', 'map']
    msg, numbers = random_path(rng, count, frames)
    check(serialize_message(msg), msg, numbers)


def test_first_pose_frame_length_differing_from_the_rest_takes_the_fast_path_right():
    rng = random.Random(7)
    msg, numbers = random_path(rng, 50, ['odom'])
    msg.poses[0].header.frame_id = 'a_much_longer_frame_name'
    check(serialize_message(msg), msg, numbers)
    msg.poses[-1].header.frame_id = 'x'  # and the last one: the walk
    check(serialize_message(msg), msg, numbers)


def test_all_unset_orientations_give_xy_only_like_path_to_array():
    msg = Path()
    msg.header.frame_id = 'map'
    for x in range(5):
        ps = PoseStamped()
        ps.pose.position.x = float(x)
        ps.pose.orientation.w = 1.0
        msg.poses.append(ps)
    points, frame = path_cdr_to_array(serialize_message(msg))
    assert points.shape == (5, 2) and frame == 'map'
    np.testing.assert_array_equal(points, path_to_array(msg)[0])
    assert path_points(np.zeros((0, 2)), np.zeros((0, 4))).shape == (0, 2)


@pytest.mark.parametrize('big_endian', [False, True])
def test_path_array_to_cdr_is_what_rclpy_reads(big_endian):
    rng = np.random.default_rng(3)
    for count in (0, 1, 2, 17):
        poses = rng.normal(size=(count, 7))
        data = path_array_to_cdr(poses, 'map', 12, 34, pose_frame_id='odom',
                                 big_endian=big_endian)
        assert data[:2] == (b'\0\0' if big_endian else b'\0\1')
        msg = deserialize_message(data, Path)  # rclpy honours the encapsulation's order
        assert msg.header.frame_id == 'map' and msg.header.stamp.sec == 12
        assert [ps.header.frame_id for ps in msg.poses] == ['odom'] * count
        got = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z,
                         ps.pose.orientation.x, ps.pose.orientation.y,
                         ps.pose.orientation.z, ps.pose.orientation.w]
                        for ps in msg.poses]).reshape(-1, 7)
        np.testing.assert_array_equal(got, poses)
        check(data, msg, poses)
        if not big_endian:
            # Byte for byte what rclpy serializes, but for rclpy's uninitialized padding.
            assert len(serialize_message(msg)) == len(data)


def test_big_endian_mixed_frames_takes_the_walk():
    rng = random.Random(11)
    msg, numbers = random_path(rng, 30, ['a', 'bbb', ''])
    le = serialize_message(msg)
    be = swap_to_big_endian(le, msg)
    check(be, msg, numbers)


def swap_to_big_endian(data: bytes, msg: Path) -> bytes:
    """Return ``data`` with every primitive byte-swapped (offsets from the message)."""
    out = bytearray(data)
    out[1] = 0
    payload = 4

    def swap(pos, size):
        out[payload + pos:payload + pos + size] = out[payload + pos:payload + pos + size][::-1]

    def header(pos, frame):
        swap(pos, 4)
        swap(pos + 4, 4)
        swap(pos + 8, 4)
        return pos + 12 + len(frame.encode()) + 1

    pos = header(0, msg.header.frame_id)
    pos = (pos + 3) & ~3
    swap(pos, 4)
    pos += 4
    for ps in msg.poses:
        pos = (header(pos, ps.header.frame_id) + 7) & ~7
        for k in range(7):
            swap(pos + 8 * k, 8)
        pos += 56
    return bytes(out)


def test_truncated_and_malformed_data_are_clear_value_errors():
    rng = random.Random(5)
    for frames in (['map'], ['a', 'bb']):
        msg, _ = random_path(rng, 6, frames)
        data = serialize_message(msg)
        for cut in range(len(data)):
            with pytest.raises(ValueError, match='truncated'):
                path_array_from_cdr(data[:cut])
    with pytest.raises(ValueError, match=r'0x0007 \(CDR2_LE\) is not supported'):
        path_array_from_cdr(b'\0\x07\0\0' + data[4:])
    # A pose count larger than the data can hold is refused before any allocation.
    huge = bytearray(serialize_message(Path()))
    huge[-4:] = struct.pack('<I', 2 ** 32 - 1)
    with pytest.raises(ValueError, match='4294967295 poses need'):
        path_array_from_cdr(bytes(huge))
    bad = bytearray(serialize_message(Path(header=msg.header)))
    bad[16] = 0xff  # a byte of the header's frame_id
    with pytest.raises(ValueError, match='not UTF-8'):
        path_array_from_cdr(bytes(bad))


def test_a_view_of_a_larger_buffer_and_bytearrays_work():
    rng = random.Random(2)
    msg, numbers = random_path(rng, 40, ['map'])
    data = serialize_message(msg)
    framed = memoryview(b'xxxx' + data + b'yyyy')[4:-4]
    np.testing.assert_array_equal(path_array_from_cdr(framed).poses, numbers)
    np.testing.assert_array_equal(path_array_from_cdr(bytearray(data)).poses, numbers)


def test_intake_benchmark_in_process_rows_agree_with_today():
    from mpc_follower.tools.intake_benchmark import in_process

    rows = in_process([300], repeats=1)  # asserts raw and rclpy intake give the same points
    assert [r['stage'] for r in rows] == ['serialize', 'deserialize', 'path_to_array',
                                          'cdr parse', 'cdr points']
    assert all(r['poses'] == 300 and r['median_ms'] > 0.0 for r in rows)
