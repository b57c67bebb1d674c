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

"""ROS message <-> ndarray conversions: round trips, yaw wrapping, degenerate inputs."""

import math
import struct
from typing import Any

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.time import Time as RclpyTime

from mpc_follower import conversions
from mpc_follower.conversions import (array_to_path, cmd_to_twist, cmd_to_twist_stamped,
                                      odometry_to_pose, odometry_to_twist, path_to_array,
                                      pose_to_transform, pose_twist_to_odometry,
                                      poses_to_array, quaternion_to_yaw, tangent_headings,
                                      time_msg_to_seconds, to_time_msg, twist_to_cmd,
                                      yaw_to_quaternion)

angles = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False)


def angle_diff(a: float, b: float) -> float:
    return abs(math.remainder(a - b, 2.0 * math.pi))


def quat_mul(a, b):
    """Hamilton product of (w, x, y, z) tuples (independent of the module under test)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


@settings(max_examples=200, deadline=None)
@given(angles)
def test_yaw_round_trip_wraps(yaw):
    q = yaw_to_quaternion(yaw)
    assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-12)
    back = quaternion_to_yaw(q)
    assert -math.pi <= back <= math.pi
    assert angle_diff(back, yaw) < 1e-9


def test_yaw_at_pi_boundary_and_known_values():
    assert quaternion_to_yaw(yaw_to_quaternion(0.0)) == 0.0
    assert math.isclose(quaternion_to_yaw(yaw_to_quaternion(math.pi / 2)), math.pi / 2)
    assert math.isclose(abs(quaternion_to_yaw(yaw_to_quaternion(math.pi))), math.pi)
    assert math.isclose(quaternion_to_yaw(yaw_to_quaternion(3 * math.pi / 2)), -math.pi / 2)
    # q and -q are the same rotation.
    q = yaw_to_quaternion(1.0)
    neg = Quaternion(x=-q.x, y=-q.y, z=-q.z, w=-q.w)
    assert math.isclose(quaternion_to_yaw(neg), 1.0)


def test_yaw_of_unnormalized_and_degenerate_quaternions():
    q = yaw_to_quaternion(0.7)
    scaled = Quaternion(x=0.0, y=0.0, z=3.0 * q.z, w=3.0 * q.w)
    assert math.isclose(quaternion_to_yaw(scaled), 0.7, rel_tol=1e-12)
    assert math.isnan(quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)))
    assert math.isnan(quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=math.nan, w=1.0)))
    assert math.isnan(quaternion_to_yaw(Quaternion(x=0.0, y=0.0, z=0.0, w=math.inf)))


@settings(max_examples=100, deadline=None)
@given(angles, st.floats(-1.4, 1.4), st.floats(-3.0, 3.0))
def test_yaw_of_tilted_quaternion_is_the_zyx_yaw(yaw, pitch, roll):
    qz = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    qy = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
    qx = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    w, x, y, z = quat_mul(quat_mul(qz, qy), qx)
    assert angle_diff(quaternion_to_yaw(Quaternion(x=x, y=y, z=z, w=w)), yaw) < 1e-9


def test_odometry_round_trip_with_frames_stamp_and_covariance():
    pose = np.array([1.5, -2.0, 4.0])
    twist = np.array([0.3, -0.8])
    pose_before, twist_before = pose.copy(), twist.copy()
    msg = pose_twist_to_odometry(pose, twist, 12.25, 'map', 'robot',
                                 pose_covariance=[1, 2, 3, 4, 5, 6],
                                 twist_covariance=np.arange(36.0).reshape(6, 6))
    np.testing.assert_array_equal(pose, pose_before)
    np.testing.assert_array_equal(twist, twist_before)
    assert msg.header.frame_id == 'map' and msg.child_frame_id == 'robot'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 250_000_000)
    back = odometry_to_pose(msg)
    np.testing.assert_allclose(back[:2], pose[:2])
    assert angle_diff(back[2], pose[2]) < 1e-12 and -math.pi <= back[2] <= math.pi
    assert odometry_to_twist(msg) == pytest.approx((0.3, -0.8))
    cov = np.asarray(msg.pose.covariance).reshape(6, 6)
    np.testing.assert_array_equal(cov, np.diag([1.0, 2, 3, 4, 5, 6]))
    np.testing.assert_array_equal(msg.twist.covariance, np.arange(36.0))
    default = pose_twist_to_odometry(pose, twist)
    assert default.header.frame_id == 'odom' and default.child_frame_id == 'base_link'
    assert not np.any(default.pose.covariance) and default.header.stamp == Time()
    with pytest.raises(ValueError, match='pose_covariance'):
        pose_twist_to_odometry(pose, twist, pose_covariance=[1.0, 2.0])


def test_non_finite_values_pass_through():
    msg = pose_twist_to_odometry([math.nan, 1.0, 0.5], [math.inf, math.nan])
    pose = odometry_to_pose(msg)
    assert math.isnan(pose[0]) and pose[1] == 1.0
    v, w = odometry_to_twist(msg)
    assert v == math.inf and math.isnan(w)
    v, w = twist_to_cmd(cmd_to_twist(-math.inf, math.nan))
    assert v == -math.inf and math.isnan(w)
    pts, _ = path_to_array(array_to_path([[0.0, 0.0], [math.nan, 1.0], [2.0, 2.0]]))
    assert math.isnan(pts[1, 0]) and pts[2, 0] == 2.0


def test_transform_of_pose():
    tf = pose_to_transform([1.0, 2.0, -1.0], 3.5, 'odom', 'base_link')
    assert (tf.header.frame_id, tf.child_frame_id) == ('odom', 'base_link')
    assert (tf.transform.translation.x, tf.transform.translation.y) == (1.0, 2.0)
    assert math.isclose(quaternion_to_yaw(tf.transform.rotation), -1.0)
    assert time_msg_to_seconds(tf.header.stamp) == 3.5


def test_path_round_trip_with_yaw():
    # No yaw exactly 0: an identity quaternion reads as unset (the tangent heading).
    pts = np.column_stack([np.linspace(0, 3, 7), np.linspace(0, -1, 7),
                           np.linspace(-3.0, 2.9, 7)])
    before = pts.copy()
    msg = array_to_path(pts, 'map', 2.0)
    np.testing.assert_array_equal(pts, before)
    assert msg.header.frame_id == 'map' and len(msg.poses) == 7
    assert all(ps.header.frame_id == 'map' for ps in msg.poses)
    back, frame = path_to_array(msg)
    assert frame == 'map' and back.shape == (7, 3)
    np.testing.assert_allclose(back[:, :2], pts[:, :2])
    np.testing.assert_allclose(np.cos(back[:, 2] - pts[:, 2]), 1.0, atol=1e-12)
    np.testing.assert_allclose(poses_to_array(msg.poses), back)


def test_xy_path_gets_tangent_headings():
    xy = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 1.0], [0.0, 1.0]])
    back, _ = path_to_array(array_to_path(xy))
    assert back.shape == (5, 3)  # the headings are not all zero: they are kept
    np.testing.assert_allclose(back[:, :2], xy)
    # The repeated point keeps its incoming heading, its copy takes the outgoing one.
    expected = [0.0, math.pi / 2, math.pi / 2, math.pi, math.pi]
    for got, want in zip(back[:, 2], expected):
        assert angle_diff(got, want) < 1e-12


def test_tangent_headings_degenerate_segments():
    np.testing.assert_allclose(
        tangent_headings([[0, 0], [0, 0], [1, 1], [2, 2]]), [math.pi / 4] * 4)
    np.testing.assert_array_equal(tangent_headings([[1, 1], [1, 1]]), [0.0, 0.0])
    assert tangent_headings(np.zeros((1, 2))).shape == (1,)


def make_path_msg(xy, quaternions):
    msg = Path()
    msg.header.frame_id = 'odom'
    for (x, y), q in zip(xy, quaternions):
        ps = PoseStamped()
        ps.pose.position.x, ps.pose.position.y = float(x), float(y)
        ps.pose.orientation = q
        msg.poses.append(ps)
    return msg


@pytest.mark.parametrize('quaternion', [
    Quaternion(),  # identity
    Quaternion(x=0.0, y=0.0, z=0.0, w=0.0),
    Quaternion(x=0.0, y=0.0, z=math.nan, w=1.0),
])
def test_path_without_orientations_gives_xy(quaternion):
    xy = [[0.0, 0.0], [1.0, 1.0], [2.0, 0.5]]
    back, frame = path_to_array(make_path_msg(xy, [quaternion] * 3))
    assert back.shape == (3, 2) and frame == 'odom'
    np.testing.assert_array_equal(back, xy)


def test_path_with_some_orientations_fills_unset_ones_with_the_tangent():
    xy = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]]
    quats = [Quaternion(), yaw_to_quaternion(2.0), Quaternion(x=0.0, y=0.0, z=0.0, w=0.0),
             Quaternion(x=0.0, y=0.0, z=math.nan, w=1.0)]
    back, _ = path_to_array(make_path_msg(xy, quats))
    assert back.shape == (4, 3)
    np.testing.assert_array_equal(back[:, :2], xy)
    np.testing.assert_allclose(back[:, 2], [0.0, 2.0, 0.0, 0.0], atol=1e-12)
    assert np.all(np.isfinite(back))


def test_navfn_style_path_heading_minus_x_is_not_turned_around():
    """Identity orientations except the goal's: the unset poses take the tangent (pi)."""
    xy = [[-0.5 * k, 0.0] for k in range(6)]
    quats = [Quaternion()] * 5 + [yaw_to_quaternion(math.pi)]
    back, _ = path_to_array(make_path_msg(xy, quats))
    assert back.shape == (6, 3)
    np.testing.assert_allclose(np.cos(back[:, 2]), -1.0, atol=1e-12)


def test_empty_path_and_bad_shapes():
    back, frame = path_to_array(Path())
    assert back.shape == (0, 2) and frame == ''
    for bad in (np.zeros(3), np.zeros((3, 4))):
        with pytest.raises(ValueError, match='points'):
            array_to_path(bad)


def test_twist_conversions():
    t = cmd_to_twist(0.4, -1.2)
    assert isinstance(t, Twist)
    assert (t.linear.x, t.angular.z) == (0.4, -1.2)
    assert (t.linear.y, t.linear.z, t.angular.x, t.angular.y) == (0.0, 0.0, 0.0, 0.0)
    assert twist_to_cmd(t) == (0.4, -1.2)
    ts = cmd_to_twist_stamped(0.4, -1.2, RclpyTime(seconds=5, nanoseconds=7), 'base')
    assert isinstance(ts, TwistStamped) and ts.header.frame_id == 'base'
    assert (ts.header.stamp.sec, ts.header.stamp.nanosec) == (5, 7)
    assert twist_to_cmd(ts) == (0.4, -1.2)
    v, w = twist_to_cmd(ts)
    assert isinstance(v, float) and isinstance(w, float)


def test_stamps():
    assert to_time_msg(None) == Time()
    t = Time(sec=3, nanosec=9)
    copy = to_time_msg(t)
    assert copy == t and copy is not t
    assert to_time_msg(1.999999999) == Time(sec=1, nanosec=999_999_999)
    assert to_time_msg(2) == Time(sec=2, nanosec=0)
    assert time_msg_to_seconds(Time(sec=4, nanosec=500_000_000)) == 4.5
    for bad in (-1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='stamp'):
            to_time_msg(bad)


def test_tf_message_transforms_reach_the_buffer_and_bad_ones_are_refused():
    from types import SimpleNamespace

    from geometry_msgs.msg import Pose

    from mpc_follower.conversions import add_tf_message, pose_msg_to_transform
    from mpc_follower.core.transforms import TransformBuffer

    buf = TransformBuffer()
    good = [pose_to_transform([1.0, 2.0, 0.5], 3.0, 'map', 'odom'),
            pose_to_transform([0.5, 0.0, -0.5], 3.25, 'odom', 'base_link')]
    bad = pose_to_transform([0.0, 0.0, 0.0], 3.0, 'base_link', 'laser')
    bad.transform.rotation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
    tf_msg = SimpleNamespace(transforms=good + [bad])  # tf2_msgs/TFMessage's shape
    errors = add_tf_message(buf, tf_msg)
    assert len(errors) == 1 and "'base_link' -> 'laser'" in errors[0] and 'norm' in errors[0]
    result = buf.lookup('map', 'base_link', now=3.5)
    assert result.ok, result.error
    assert result.stamp == 3.0
    x, y, yaw = result.transform.to_2d()
    assert (x, y) == pytest.approx((1.0 + 0.5 * math.cos(0.5), 2.0 + 0.5 * math.sin(0.5)))
    assert yaw == pytest.approx(0.0, abs=1e-12)
    # An odometry pose brought into map through TF: the planar composition.
    odom = pose_twist_to_odometry([2.0, 0.0, math.pi / 2], (0.0, 0.0))
    pose = pose_msg_to_transform(odom.pose.pose)
    in_map = (buf.lookup('map', 'odom').transform * pose).to_2d()
    assert in_map == pytest.approx((1.0 + 2.0 * math.cos(0.5), 2.0 + 2.0 * math.sin(0.5),
                                    0.5 + math.pi / 2))
    unset = Pose()
    unset.orientation = Quaternion(x=0.0, y=0.0, z=0.0, w=0.0)
    with pytest.raises(ValueError, match='norm'):
        pose_msg_to_transform(unset)


def _random_odometry(rng: np.random.Generator, i: int) -> Odometry:
    msg = Odometry()
    msg.header.frame_id = 'odom'[:i % 5] + 'é' * (i % 3)
    msg.child_frame_id = 'base_link'[:i % 10]
    msg.header.stamp.sec = int(rng.integers(-3, 2_000_000_000)) if i % 4 else 0
    msg.header.stamp.nanosec = int(rng.integers(0, 1_000_000_000)) if i % 4 else 0
    p = msg.pose.pose
    p.position.x, p.position.y, p.position.z = (float(v) for v in rng.normal(size=3) * 100)
    q = rng.normal(size=4) * (0.0 if i % 7 == 3 else 1.0)
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = (float(v) for v in q)
    if i % 11 == 5:
        p.position.x = math.nan
    msg.pose.covariance = rng.normal(size=36)
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z = (float(v) for v in rng.normal(size=3))
    t.angular.x, t.angular.y, t.angular.z = (float(v) for v in rng.normal(size=3))
    msg.twist.covariance = rng.normal(size=36)
    return msg


def _same_reading(a: conversions.OdometryReading, b: conversions.OdometryReading) -> None:
    np.testing.assert_array_equal(a.pose, b.pose)     # NaN where the other has NaN
    assert a.twist == b.twist and a.frame_id == b.frame_id and a.stamp_ns == b.stamp_ns


def test_odometry_from_cdr_reads_what_rclpy_reads():
    """The raw reading equals the typed one: frames of every alignment, bad stamps, NaN."""
    rng = np.random.default_rng(7)
    for i in range(200):
        msg = _random_odometry(rng, i)
        _same_reading(conversions.odometry_cdr_reading(serialize_message(msg)),
                      conversions.odometry_reading(msg))


def test_odometry_from_cdr_big_endian_and_malformed_data():
    """Big-endian CDR reads the same; truncation and other encodings are a ValueError."""
    rng = np.random.default_rng(3)
    msg = _random_odometry(rng, 6)
    data = serialize_message(msg)
    header = struct.pack('>iI', msg.header.stamp.sec, msg.header.stamp.nanosec)
    frame = msg.header.frame_id.encode() + b'\0'
    child = msg.child_frame_id.encode() + b'\0'
    body = header + struct.pack('>I', len(frame)) + frame
    body += b'\0' * (-len(body) % 4) + struct.pack('>I', len(child)) + child
    body += b'\0' * (-len(body) % 8)
    p, t = msg.pose.pose, msg.twist.twist
    body += struct.pack('>43d', p.position.x, p.position.y, p.position.z, p.orientation.x,
                        p.orientation.y, p.orientation.z, p.orientation.w,
                        *msg.pose.covariance)
    body += struct.pack('>42d', t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y,
                        t.angular.z, *msg.twist.covariance)
    big = b'\x00\x00\x00\x00' + body
    assert len(big) == len(data)
    _same_reading(conversions.odometry_cdr_reading(big), conversions.odometry_reading(msg))
    for cut in range(len(data) - 36 * 8):   # every cut before the twist's end
        with pytest.raises(ValueError, match='Odometry CDR'):
            conversions.odometry_cdr_reading(data[:cut])
    with pytest.raises(ValueError, match='not plain CDR'):
        conversions.odometry_cdr_reading(b'\x00\x07\x00\x00' + data[4:])


def test_commands_and_diagnostics_written_as_rclpy_serializes_them():
    """The struct-written Twist, TwistStamped and DiagnosticArray: rclpy reads the message."""
    def same(data: bytes, expected: Any) -> None:
        assert len(data) == len(serialize_message(expected))   # padding bytes may differ
        assert deserialize_message(data, type(expected)) == expected

    for v, w in ((0.0, 0.0), (0.3, -1.25), (-0.5, 1e-9)):
        same(conversions.cmd_to_twist_cdr(v, w), cmd_to_twist(v, w))
        for stamp_ns, frame in ((0, ''), (1_797_000_000_123_456_789, 'base_link'),
                                (5, 'base_footprint_é')):
            same(conversions.cmd_to_twist_cdr(v, w, stamp_ns, frame),
                 cmd_to_twist_stamped(v, w, RclpyTime(nanoseconds=stamp_ns), frame))
    values = {'status': 'ok', 'solve_time': 1.5e-4, 'v': 0.3, 'unseen': False, 'n': 7,
              'empty': '', 'frame': 'odom', 'text é': 'a b c', 'none': None}
    for level, message, stamp_ns in ((0, 'following the path', 1_797_000_000_000_000_001),
                                     (2, '', 0), (1, 'blocked: 0.123 m', 42)):
        for vals in (values, {}):
            same(conversions.diagnostic_array_bytes(level, 'mpc_follower: path follower',
                                                    message, vals, stamp_ns, 'hw'),
                 conversions.diagnostic_array(level, 'mpc_follower: path follower', message,
                                              vals, RclpyTime(nanoseconds=stamp_ns), 'hw'))
    with pytest.raises(ValueError, match='level'):
        conversions.diagnostic_array_bytes(4, 'x', '', {})


def _random_tf_message(rng: np.random.Generator, i: int) -> Any:
    tf2_msgs = pytest.importorskip('tf2_msgs.msg')
    msg = tf2_msgs.TFMessage()
    for k in range(i % 4):
        ts = pose_to_transform([float(v) for v in rng.normal(size=3)], 1.0 + i + 0.1 * k,
                               'f' * (1 + (i + k) % 6) + 'é' * (k % 2), f'c{i}_{k}' + 'x' * k)
        ts.header.stamp.sec = int(rng.integers(0, 2_000_000_000))
        ts.header.stamp.nanosec = int(rng.integers(0, 1_000_000_000))
        t, q = ts.transform.translation, ts.transform.rotation
        t.x, t.y, t.z = (float(v) for v in rng.normal(size=3) * 10)
        q.x, q.y, q.z, q.w = (float(v) for v in rng.normal(size=4) * (0.0 if k == 2 else 1.0))
        msg.transforms.append(ts)
    return msg


def _edges(buffer: Any) -> dict:
    """Return every edge a buffer holds: child -> (parent, stamps, transforms as matrices)."""
    return {child: (edge.parent, list(edge.stamps), [t.matrix().tolist() for t in edge.transforms])
            for child, edge in buffer._edges.items()}


def test_tf_message_from_cdr_reads_what_rclpy_reads():
    """The controller's raw /tf reading adds what the typed one adds, refusals too."""
    from mpc_follower.conversions import add_tf_cdr, add_tf_message
    from mpc_follower.core.transforms import TransformBuffer

    rng = np.random.default_rng(11)
    for i in range(60):
        msg = _random_tf_message(rng, i)
        typed, raw = TransformBuffer(), TransformBuffer()
        errors = add_tf_message(typed, msg)
        assert add_tf_cdr(raw, serialize_message(msg)) == errors
        assert _edges(raw) == _edges(typed)
        data = serialize_message(msg)
        for cut in range(4, len(data) - 1, 7):   # truncated: a ValueError saying so
            with pytest.raises(ValueError, match='TFMessage CDR truncated'):
                add_tf_cdr(TransformBuffer(), data[:cut] if msg.transforms else b'')
            if not msg.transforms:
                break


def test_the_sims_odometry_and_tf_bytes_are_rclpys_messages():
    """What the sim writes (``cdr``) reads back as the messages conversions makes."""
    from mpc_follower.cdr import planar_odometry_cdr, planar_tf_cdr
    tf2_msgs = pytest.importorskip('tf2_msgs.msg')

    rng = np.random.default_rng(5)
    for i in range(40):
        pose = [float(v) for v in rng.normal(size=3) * 10]
        twist = [float(v) for v in rng.normal(size=2)]
        stamp_ns = int(rng.integers(0, 2_000_000_000_000_000_000))
        frame, child = 'odom'[:i % 5] + 'é' * (i % 2), 'base_link'[:i % 10]
        pose_cov = rng.normal(size=36)
        twist_cov = rng.normal(size=36)
        stamp = RclpyTime(nanoseconds=stamp_ns)
        expected = pose_twist_to_odometry(pose, twist, stamp, frame, child, pose_cov, twist_cov)
        data = planar_odometry_cdr(pose, twist, stamp_ns, frame, child, tuple(pose_cov),
                                   tuple(twist_cov))
        assert deserialize_message(data, Odometry) == expected
        assert len(data) == len(serialize_message(expected))
        tf_expected = tf2_msgs.TFMessage(transforms=[pose_to_transform(pose, stamp, frame,
                                                                       child)])
        tf_data = planar_tf_cdr(pose, stamp_ns, frame, child)
        assert deserialize_message(tf_data, tf2_msgs.TFMessage) == tf_expected
        assert len(tf_data) == len(serialize_message(tf_expected))
