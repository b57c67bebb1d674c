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
Every conversion between ROS messages and numpy arrays (the only module doing this).

Conventions: a pose is ``(3,)`` ``[x, y, yaw]``, a twist or command is ``(v, w)`` (forward
speed in m/s, yaw rate in rad/s), a path is ``(M, 2)`` ``[x, y]`` or ``(M, 3)``
``[x, y, yaw]``, SI units and radians throughout.

Nothing here validates values: NaN and infinities pass through unchanged in both directions
(a NaN in a message comes out as a NaN in the array, and the reverse), so that the caller
(the controller's ``compute``, the sim's command handler) decides how to treat bad input.
The one exception is a quaternion with zero or non-finite norm, which has no heading:
``quaternion_to_yaw`` returns NaN for it rather than an arbitrary angle (``path_to_array``
uses the path's tangent heading for such poses).

Stamps (``stamp`` arguments) may be a ``builtin_interfaces/Time`` message, an
``rclpy.time.Time`` (anything with ``to_msg()``), a float in seconds, or None (zero time).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Iterable, Mapping, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (PoseStamped, Quaternion, TransformStamped, Twist,
                               TwistStamped)
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.cdr import (diagnostic_array_cdr, odometry_from_cdr, tf_message_from_cdr,
                              twist_cdr)
from mpc_follower.core.transforms import Transform, TransformBuffer
from mpc_follower.pathcdr import path_array_from_cdr, path_array_to_cdr

FloatArray = NDArray[np.float64]

# Below this norm a quaternion carries no orientation (an all-zero, unset message).
_MIN_QUATERNION_NORM = 1e-9
_isfinite = math.isfinite


# --------------------------------------------------------------------------- time


def to_time_msg(stamp: Any = None) -> Time:
    """Return a ``builtin_interfaces/Time`` for a Time message, rclpy Time, seconds or None."""
    if stamp is None:
        return Time()
    if isinstance(stamp, Time):
        return Time(sec=stamp.sec, nanosec=stamp.nanosec)
    if hasattr(stamp, 'to_msg'):
        return stamp.to_msg()
    seconds = float(stamp)
    if not math.isfinite(seconds) or seconds < 0.0:
        raise ValueError(f'stamp: must be a finite time >= 0 s, got {stamp!r}')
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_msg_to_seconds(stamp: Time) -> float:
    """Return a ``builtin_interfaces/Time`` (or ``Duration``) message as float seconds."""
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


# --------------------------------------------------------------------------- orientation


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Return the unit quaternion of a rotation by ``yaw`` about +z (any angle is fine)."""
    half = 0.5 * float(yaw)
    return Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half))


def quaternion_to_yaw(q: Quaternion) -> float:
    """
    Return the yaw (Z of the ZYX Euler angles) of ``q`` in [-pi, pi].

    The formula is scale invariant, so a non-normalized quaternion gives the heading of its
    normalized version. A quaternion of zero or non-finite norm gives NaN.
    """
    return _yaw(float(q.x), float(q.y), float(q.z), float(q.w))


def _yaw(x: float, y: float, z: float, w: float) -> float:
    norm_sq = x * x + y * y + z * z + w * w
    if not math.isfinite(norm_sq) or norm_sq < _MIN_QUATERNION_NORM ** 2:
        return math.nan
    return math.atan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)


def _is_unset_orientation(q: Quaternion) -> bool:
    """Return whether ``q`` says nothing about heading: identity, all zero or non-finite."""
    values = (float(q.x), float(q.y), float(q.z), float(q.w))
    if not all(math.isfinite(v) for v in values):
        return True
    x, y, z, w = values
    if x * x + y * y + z * z + w * w < _MIN_QUATERNION_NORM ** 2:
        return True
    return x == 0.0 and y == 0.0 and z == 0.0


# --------------------------------------------------------------------------- odometry


def odometry_to_pose(msg: Odometry) -> FloatArray:
    """Return the pose of an Odometry message as ``(3,)`` ``[x, y, yaw]``."""
    p = msg.pose.pose
    return np.array([p.position.x, p.position.y, quaternion_to_yaw(p.orientation)],
                    dtype=float)


def odometry_to_twist(msg: Odometry) -> tuple[float, float]:
    """Return ``(v, w)`` of an Odometry message (its twist is in the child frame)."""
    t = msg.twist.twist
    return float(t.linear.x), float(t.angular.z)


def stamp_to_nanoseconds(sec: int, nanosec: int) -> int | None:
    """
    Return a stamp's ``sec`` and ``nanosec`` as integer nanoseconds, or None if not usable.

    None for an unset (zero) stamp, a negative ``sec`` or ``nanosec`` >= 1e9: such stamps
    say nothing about when a pose was true (``Time.from_msg`` raises on negative ones).
    """
    if sec < 0 or not 0 <= nanosec < 1_000_000_000 or (sec == 0 and nanosec == 0):
        return None
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class OdometryReading:
    """What the controller reads of an Odometry: pose ``[x, y, yaw]``, ``(v, w)``, header."""

    pose: FloatArray
    twist: tuple[float, float]
    frame_id: str
    stamp_ns: int | None       # None: unset or unusable (``stamp_to_nanoseconds``)


def odometry_reading(msg: Odometry) -> OdometryReading:
    """Return the reading of an Odometry message."""
    stamp = msg.header.stamp
    return OdometryReading(odometry_to_pose(msg), odometry_to_twist(msg), msg.header.frame_id,
                           stamp_to_nanoseconds(int(stamp.sec), int(stamp.nanosec)))


def odometry_cdr_reading(data: bytes | bytearray | memoryview) -> OdometryReading:
    """Return the reading of a serialized Odometry (``cdr``), as ``odometry_reading``."""
    odom = odometry_from_cdr(data)
    x, y, _, qx, qy, qz, qw = odom.pose
    return OdometryReading(np.array([x, y, _yaw(qx, qy, qz, qw)]),
                           (odom.twist[0], odom.twist[5]), odom.frame_id,
                           stamp_to_nanoseconds(odom.stamp_sec, odom.stamp_nanosec))


def _covariance(value: ArrayLike | None, name: str) -> FloatArray:
    """Return a 36-element row-major covariance from None, a 6-diagonal, 36 values or 6x6."""
    if value is None:
        return np.zeros(36)
    a = np.asarray(value, dtype=float)
    if a.size == 6:
        return np.diag(a.ravel()).ravel()
    if a.size == 36:
        return a.reshape(36).copy()
    raise ValueError(f'{name}: must have 6 (diagonal) or 36 values, got shape {a.shape}')


def pose_twist_to_odometry(pose: ArrayLike, twist: ArrayLike, stamp: Any = None,
                           frame_id: str = 'odom', child_frame_id: str = 'base_link',
                           pose_covariance: ArrayLike | None = None,
                           twist_covariance: ArrayLike | None = None) -> Odometry:
    """
    Return an Odometry for pose ``[x, y, yaw]`` and twist ``(v, w)`` (child frame).

    Covariances are None (zeros), the 6 diagonal entries (x, y, z, roll, pitch, yaw /
    vx, vy, vz, wx, wy, wz) or the full 6x6 row-major matrix.
    """
    p = np.asarray(pose, dtype=float).reshape(3)
    t = np.asarray(twist, dtype=float).reshape(2)
    msg = Odometry()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(p[0])
    msg.pose.pose.position.y = float(p[1])
    msg.pose.pose.orientation = yaw_to_quaternion(p[2])
    msg.pose.covariance = _covariance(pose_covariance, 'pose_covariance')
    msg.twist.twist.linear.x = float(t[0])
    msg.twist.twist.angular.z = float(t[1])
    msg.twist.covariance = _covariance(twist_covariance, 'twist_covariance')
    return msg


def pose_to_transform(pose: ArrayLike, stamp: Any = None, frame_id: str = 'odom',
                      child_frame_id: str = 'base_link') -> TransformStamped:
    """Return the TransformStamped ``frame_id -> child_frame_id`` of pose ``[x, y, yaw]``."""
    p = np.asarray(pose, dtype=float).reshape(3)
    msg = TransformStamped()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.transform.translation.x = float(p[0])
    msg.transform.translation.y = float(p[1])
    msg.transform.rotation = yaw_to_quaternion(p[2])
    return msg


# --------------------------------------------------------------------------- paths


def tangent_headings(xy: ArrayLike) -> FloatArray:
    """
    Return the heading of each point of a polyline ``(M, 2)``, from the next segment.

    The last point takes its incoming segment's heading; repeated points take the heading of
    the nearest preceding real segment (or the first real one at the start); a path with no
    length gets zeros.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    m = xy.shape[0]
    if m < 2:
        return np.zeros(m)
    d = np.diff(xy, axis=0)
    seg = np.arctan2(d[:, 1], d[:, 0])
    real = np.hypot(d[:, 0], d[:, 1]) > 0.0
    if not real.any():
        return np.zeros(m)
    # Forward fill degenerate segments from the previous real one, back fill the start.
    idx = np.where(real, np.arange(m - 1), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.argmax(real))
    seg = seg[idx]
    return np.concatenate([seg, seg[-1:]])


def path_to_array(msg: Path) -> tuple[FloatArray, str]:
    """
    Return ``(points, frame_id)`` of a Path.

    ``points`` is ``(M, 3)`` ``[x, y, yaw]`` when at least one pose carries an orientation,
    else ``(M, 2)`` ``[x, y]`` (the follower then derives headings from the tangent). A pose
    whose orientation is unset (identity, all zero or non-finite, e.g. every pose but the
    goal of a Nav2 NavFn plan) gets the tangent heading of the polyline
    (``tangent_headings``), never a yaw of 0; so a yaw of exactly 0 (the identity) reads as
    unset too, which matches it whenever the path runs along +x there. An empty path gives
    ``(0, 2)``.
    """
    poses = msg.poses
    xy = np.array([[ps.pose.position.x, ps.pose.position.y] for ps in poses],
                  dtype=float).reshape(-1, 2)
    unset = np.array([_is_unset_orientation(ps.pose.orientation) for ps in poses], dtype=bool)
    if unset.all():
        return xy, msg.header.frame_id
    yaw = np.array([math.nan if u else quaternion_to_yaw(ps.pose.orientation)
                    for ps, u in zip(poses, unset)], dtype=float)
    yaw[unset] = tangent_headings(xy)[unset]
    return np.column_stack([xy, yaw]), msg.header.frame_id


def array_to_path(points: ArrayLike, frame_id: str = 'odom', stamp: Any = None) -> Path:
    """
    Return a Path of ``(M, 2)`` ``[x, y]`` (yaw from the tangent) or ``(M, 3)`` points.

    Every pose gets the path's header (frame and stamp).
    """
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise ValueError(f'points: must have shape (M, 2) or (M, 3), got {a.shape}')
    yaw = a[:, 2] if a.shape[1] == 3 else tangent_headings(a)
    msg = Path()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    poses = []
    for (x, y), heading in zip(a[:, :2], yaw):
        ps = PoseStamped()
        ps.header = msg.header
        ps.pose.position.x = float(x)
        ps.pose.position.y = float(y)
        ps.pose.orientation = yaw_to_quaternion(heading)
        poses.append(ps)
    msg.poses = poses
    return msg


# --------------------------------------------------------------------------- commands


def twist_to_cmd(msg: Twist | TwistStamped) -> tuple[float, float]:
    """Return ``(v, w)`` = (linear.x, angular.z) of a Twist or TwistStamped."""
    t = msg.twist if isinstance(msg, TwistStamped) else msg
    return float(t.linear.x), float(t.angular.z)


def cmd_to_twist(v: float, w: float) -> Twist:
    """Return a Twist with linear.x = v and angular.z = w (everything else zero)."""
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(w)
    return msg


def cmd_to_twist_stamped(v: float, w: float, stamp: Any = None,
                         frame_id: str = 'base_link') -> TwistStamped:
    """Return a TwistStamped of ``(v, w)`` in ``frame_id``."""
    msg = TwistStamped()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.twist = cmd_to_twist(v, w)
    return msg


def cmd_to_twist_cdr(v: float, w: float, stamp_ns: int | None = None,
                     frame_id: str = 'base_link') -> bytes:
    """
    Return the serialized ``cmd_to_twist(v, w)`` (``stamp_ns`` None), else the TwistStamped.

    The stamped one is ``cmd_to_twist_stamped`` with the stamp in node-clock nanoseconds. A
    publisher sends the bytes as they are (``publish(bytes)``).
    """
    return twist_cdr(v, w, stamp_ns, frame_id)


def poses_to_array(poses: Sequence[PoseStamped]) -> FloatArray:
    """Return ``(M, 3)`` ``[x, y, yaw]`` of PoseStamped messages (e.g. a predicted plan)."""
    return np.array([[ps.pose.position.x, ps.pose.position.y,
                      quaternion_to_yaw(ps.pose.orientation)] for ps in poses],
                    dtype=float).reshape(-1, 3)


# --------------------------------------------------------------------------- diagnostics


def diagnostic_value_text(value: Any) -> str:
    """
    Return ``value`` as the text of a diagnostics KeyValue (floats with 6 significant digits).

    Booleans become 'true' / 'false', enums their value, None an empty string.
    """
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(getattr(value, 'value', value))


def _diagnostic_level(level: int) -> int:
    """Return ``level`` as an int if it is 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE)."""
    if int(level) not in (0, 1, 2, 3):
        raise ValueError(f'level: must be 0, 1, 2 or 3, got {level!r}')
    return int(level)


def diagnostic_array(level: int, name: str, message: str, values: Mapping[str, Any],
                     stamp: Any = None, hardware_id: str = '') -> DiagnosticArray:
    """
    Return a DiagnosticArray holding one DiagnosticStatus.

    ``level`` is 0 (OK), 1 (WARN), 2 (ERROR) or 3 (STALE); ``values`` become the key/value
    pairs in their order, formatted with ``diagnostic_value_text``.
    """
    status = DiagnosticStatus()
    status.level = bytes([_diagnostic_level(level)])
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=diagnostic_value_text(v))
                     for k, v in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = to_time_msg(stamp)
    msg.status = [status]
    return msg


def diagnostic_array_bytes(level: int, name: str, message: str, values: Mapping[str, Any],
                           stamp_ns: int = 0, hardware_id: str = '') -> bytes:
    """Return the serialized ``diagnostic_array`` (stamp in ns), with no message objects."""
    return diagnostic_array_cdr(_diagnostic_level(level), name, message,
                                [(str(k), diagnostic_value_text(v)) for k, v in values.items()],
                                stamp_ns, hardware_id)


def diagnostic_status_values(status: DiagnosticStatus) -> dict[str, str]:
    """Return the key/value pairs of a DiagnosticStatus as a dict (last key wins)."""
    return {kv.key: kv.value for kv in status.values}


# --------------------------------------------------------------------------- paths, vectorized


def path_points(xy: ArrayLike, quaternions: ArrayLike) -> FloatArray:
    """
    Return the follower's points of poses ``xy`` ``(M, 2)`` and orientations ``(M, 4)``.

    ``quaternions`` are ``[x, y, z, w]``. The same answer as ``path_to_array`` for the
    same poses (yaw to an ulp: numpy's arctan2), with no Python loop: ``(M, 2)`` when every
    orientation is unset (identity, all zero or non-finite), else ``(M, 3)`` with the
    tangent heading for the unset ones.
    """
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    q = np.asarray(quaternions, dtype=float).reshape(-1, 4)
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    norm_sq = x * x + y * y + z * z + w * w
    with np.errstate(invalid='ignore', over='ignore'):
        unset = (~np.isfinite(q).all(axis=1) | (norm_sq < _MIN_QUATERNION_NORM ** 2)
                 | ((x == 0.0) & (y == 0.0) & (z == 0.0)))
        if unset.all():
            return xy
        yaw = np.arctan2(2.0 * (w * z + x * y), w * w + x * x - y * y - z * z)
    yaw[unset] = tangent_headings(xy)[unset]
    return np.column_stack([xy, yaw])


def path_goal_yaw(points: ArrayLike) -> float | None:
    """
    Return the goal heading of a path's follower points (``path_points``), or None: none.

    The goal heading is the last pose's orientation, unless every pose has the identity
    (unset) orientation: the points are then ``(M, 2)`` and there is none. A last pose with
    an unset orientation among set ones has the tangent heading (as ``path_to_array``).
    """
    a = np.asarray(points, dtype=float)
    if a.ndim != 2 or a.shape[0] == 0 or a.shape[1] != 3:
        return None
    yaw = float(a[-1, 2])
    return yaw if math.isfinite(yaw) else None


def path_cdr_to_array(data: bytes | bytearray | memoryview) -> tuple[FloatArray, str]:
    """
    Return ``(points, frame_id)`` of a serialized Path, as ``path_to_array`` of its message.

    ``data`` is the CDR of a ``raw=True`` subscription (``pathcdr.path_array_from_cdr``
    reads it with numpy); a ValueError says what is wrong with malformed data.
    """
    path = path_array_from_cdr(data)
    return path_points(path.poses[:, :2], path.poses[:, 3:]), path.frame_id


def array_to_path_cdr(points: ArrayLike, frame_id: str = 'odom',
                      stamp_ns: int = 0) -> bytes:
    """
    Return the serialized Path of ``(M, 3)`` ``[x, y, yaw]`` points, as ``array_to_path``.

    What ``deserialize_message`` reads from it is ``array_to_path(points, frame_id, stamp)``
    (every pose gets the path's header; padding bytes are zero), built with numpy: a
    publisher sends it as it is (``publish(bytes)``), with no Python object per pose.
    """
    a = np.asarray(points, dtype=float).reshape(-1, 3)
    poses = np.zeros((a.shape[0], 7))
    poses[:, :2] = a[:, :2]
    half = 0.5 * a[:, 2]
    poses[:, 5] = np.sin(half)
    poses[:, 6] = np.cos(half)
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return path_array_to_cdr(poses, frame_id, sec, nanosec)


# --------------------------------------------------------------------------- TF


def transform_msg_to_transform(msg: Any) -> Transform:
    """
    Return the ``core.transforms.Transform`` of a ``geometry_msgs/Transform``.

    Values that ``Transform`` takes (a finite translation, a quaternion of finite norm of
    at least its minimum) are normalized the way its constructor does, without its array
    round trips; any other is left to the constructor, which raises the ValueError.
    """
    return _transform(_xyz(msg.translation), _xyzw(msg.rotation))


def _xyz(v: Any) -> tuple[float, float, float]:
    return float(v.x), float(v.y), float(v.z)


def _xyzw(q: Any) -> tuple[float, float, float, float]:
    return float(q.x), float(q.y), float(q.z), float(q.w)


def _transform(t: Sequence[float], r: Sequence[float]) -> Transform:
    """Return the ``Transform`` of a translation (x y z) and a rotation (x y z w)."""
    tx, ty, tz = t
    x, y, z, w = r
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if _isfinite(tx + ty + tz) and _isfinite(norm) and norm >= _MIN_QUATERNION_NORM:
        return Transform._of((tx, ty, tz), (x, y, z, w))   # what the constructor gives
    return Transform(np.array([tx, ty, tz]), np.array([x, y, z, w]))


def pose_msg_to_transform(msg: Any) -> Transform:
    """Return the ``Transform`` of a ``geometry_msgs/Pose`` (e.g. an Odometry's pose)."""
    p, r = msg.position, msg.orientation
    return Transform(np.array([p.x, p.y, p.z], dtype=float),
                     np.array([r.x, r.y, r.z, r.w], dtype=float))


def add_tf_message(buffer: TransformBuffer, msg: Any, static: bool = False) -> list[str]:
    """
    Add every transform of a ``tf2_msgs/TFMessage`` to ``buffer``; return the refusals.

    ``msg`` is anything with ``transforms``, a sequence of TransformStamped (tf2_msgs is
    not imported here: it comes with a ROS install, not with the PyPI wheels).

    A transform with a quaternion of zero or non-finite norm or a non-finite translation is
    refused (its sentence names the edge), like the edges ``TransformBuffer.add`` refuses;
    the others are added.
    """
    return _add_transforms(buffer, (
        (ts.header.frame_id, ts.child_frame_id, time_msg_to_seconds(ts.header.stamp),
         _xyz(ts.transform.translation), _xyzw(ts.transform.rotation))
        for ts in msg.transforms), static)


def add_tf_cdr(buffer: TransformBuffer, data: bytes | bytearray | memoryview,
               static: bool = False) -> list[str]:
    """
    Add every transform of a serialized ``tf2_msgs/TFMessage`` (``cdr``) to ``buffer``.

    As ``add_tf_message``, without making the message's Python objects (a ValueError for
    data that is not a TFMessage in plain CDR).
    """
    return _add_transforms(buffer, (
        (ts.frame_id, ts.child_frame_id,
         float(ts.stamp_sec) + 1e-9 * float(ts.stamp_nanosec), ts.translation, ts.rotation)
        for ts in tf_message_from_cdr(data)), static)


def _add_transforms(buffer: TransformBuffer,
                    transforms: Iterable[tuple[str, str, float, Sequence[float],
                                               Sequence[float]]],
                    static: bool) -> list[str]:
    """Add (parent, child, stamp s, translation, rotation) edges; return the refusals."""
    errors = []
    for parent, child, stamp, translation, rotation in transforms:
        try:
            transform = _transform(translation, rotation)
        except ValueError as exc:
            errors.append(f'transform {parent!r} -> {child!r}: {exc}')
            continue
        error = buffer.add(parent, child, stamp, transform, static)
        if error:
            errors.append(error)
    return errors
