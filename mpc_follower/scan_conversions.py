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
Messages of the simulator's world <-> ndarrays: laser scans and obstacle markers.

* ``ranges_to_scan`` / ``scan_to_points``: sensor_msgs/LaserScan from simulated ranges, and
  a scan's valid returns as points of its frame (``core.scan.scan_points``); ``scan_ranges``:
  its ranges as an array.
* ``obstacles_to_markers`` / ``markers_to_obstacles``: the obstacles as a
  visualization_msgs/MarkerArray (a DELETEALL marker, then a CYLINDER per circle and a CUBE
  per box: each array is the whole set) and back.
* ``transform_to_pose``: a TransformStamped's planar pose (x, y, yaw).
"""

from __future__ import annotations

from array import array
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from mpc_follower.conversions import quaternion_to_yaw, to_time_msg, yaw_to_quaternion
from mpc_follower.core.raycast import Obstacles
from mpc_follower.core.scan import scan_points

FloatArray = NDArray[np.float64]

MARKER_NAMESPACE = 'obstacles'
MARKER_HEIGHT = 0.5                          # m: how tall the obstacles are drawn
MARKER_COLOUR = (0.55, 0.35, 0.2, 0.8)       # r, g, b, a


def ranges_to_scan(ranges: ArrayLike, stamp: Any, frame_id: str, angle_min: float,
                   angle_increment: float, range_min: float, range_max: float,
                   scan_time: float = 0.0) -> LaserScan:
    """Return the LaserScan of ``ranges`` (m; REP 117 infinities kept), beams from angle_min."""
    r = np.asarray(ranges, dtype=np.float32).reshape(-1)
    msg = LaserScan()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.angle_min = float(angle_min)
    msg.angle_increment = float(angle_increment)
    msg.angle_max = float(angle_min + angle_increment * max(len(r) - 1, 0))
    msg.time_increment = 0.0
    msg.scan_time = float(scan_time)
    msg.range_min = float(range_min)
    msg.range_max = float(range_max)
    ranges = array('f')
    ranges.frombytes(r.tobytes())
    msg.ranges = ranges
    return msg


def scan_ranges(msg: LaserScan) -> FloatArray:
    """Return a scan's ranges as a float array (m), one per beam, without a float per beam."""
    try:
        return np.frombuffer(msg.ranges, dtype=np.float32).astype(float)
    except (TypeError, ValueError):   # a list (a message built in Python)
        return np.asarray(msg.ranges, dtype=float).reshape(-1)


def scan_to_points(msg: LaserScan) -> FloatArray:
    """Return a scan's valid returns as points (K, 2) of its frame (m); ValueError if bad."""
    return scan_points(np.asarray(msg.ranges, dtype=float), msg.angle_min,
                       msg.angle_increment, msg.range_min, msg.range_max, msg.angle_max)


def _marker(kind: int, index: int, x: float, y: float, yaw: float, sx: float, sy: float,
            stamp: Any, frame_id: str) -> Marker:
    m = Marker()
    m.header.stamp = to_time_msg(stamp)
    m.header.frame_id = frame_id
    m.ns = MARKER_NAMESPACE
    m.id = index
    m.type = kind
    m.action = Marker.ADD
    m.pose.position.x, m.pose.position.y = float(x), float(y)
    m.pose.position.z = 0.5 * MARKER_HEIGHT
    m.pose.orientation = yaw_to_quaternion(yaw)
    m.scale.x, m.scale.y, m.scale.z = float(sx), float(sy), MARKER_HEIGHT
    m.color.r, m.color.g, m.color.b, m.color.a = MARKER_COLOUR
    return m


def obstacles_to_markers(obstacles: Obstacles, stamp: Any = None,
                         frame_id: str = 'odom') -> MarkerArray:
    """Return the obstacles as a MarkerArray: DELETEALL, then one marker each (ids in order)."""
    clear = Marker()
    clear.header.stamp = to_time_msg(stamp)
    clear.header.frame_id = frame_id
    clear.ns = MARKER_NAMESPACE
    clear.action = Marker.DELETEALL
    markers = [clear]
    for i, (x, y, r) in enumerate(obstacles.circles):
        markers.append(_marker(Marker.CYLINDER, i, x, y, 0.0, 2.0 * r, 2.0 * r, stamp,
                               frame_id))
    offset = len(obstacles.circles)
    for k, (x, y, w, h, yaw) in enumerate(obstacles.boxes):
        markers.append(_marker(Marker.CUBE, offset + k, x, y, yaw, w, h, stamp, frame_id))
    return MarkerArray(markers=markers)


def markers_to_obstacles(markers: Sequence[Marker]) -> Obstacles:
    """
    Return the obstacles of a MarkerArray's markers (the whole set, as the sim publishes it).

    CYLINDER markers are circles (radius: half of scale.x), CUBE markers boxes (scale.x by
    scale.y, yaw of the orientation); other types and actions other than ADD are left out.
    """
    circles, boxes = [], []
    for m in markers:
        if m.action != Marker.ADD:
            continue
        x, y = m.pose.position.x, m.pose.position.y
        if m.type == Marker.CYLINDER:
            circles.append((x, y, 0.5 * m.scale.x))
        elif m.type == Marker.CUBE:
            boxes.append((x, y, m.scale.x, m.scale.y, quaternion_to_yaw(m.pose.orientation)))
    return Obstacles(np.array(circles, dtype=float).reshape(-1, 3),
                     np.array(boxes, dtype=float).reshape(-1, 5))


def transform_to_pose(msg: Any) -> FloatArray:
    """Return the planar pose (x, y, yaw) of a geometry_msgs/TransformStamped."""
    t = msg.transform
    return np.array([t.translation.x, t.translation.y, quaternion_to_yaw(t.rotation)])
