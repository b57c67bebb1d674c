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
How far the robot's footprint is from each obstacle of the simulator's world (m).

``obstacle_clearances`` gives, for one pose, the distance from the footprint (a disc of
``radius`` about the base origin, or a convex polygon in the base frame) to every obstacle
(circles first, then boxes, in ``Obstacles`` order); ``disc_clearance`` the distance from a
disc footprint to the nearest obstacle for many poses at once (the analysis of a run).
Distances are 0 where the footprint overlaps an obstacle (``raycast.in_contact`` says
whether it does), and infinite without obstacles. ``describe_obstacle`` names one for logs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.footprint import convex_hull, polygon_distance
from mpc_follower.core.raycast import box_corners, in_contact, Obstacles
from mpc_follower.core.scan import transform_points

FloatArray = NDArray[np.float64]


def _box_distances(boxes: FloatArray, xy: FloatArray) -> FloatArray:
    """Distance (K, B) from points (K, 2) to boxes (B, 5) (0 inside)."""
    cos, sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    rx, ry = xy[:, :1] - boxes[:, 0], xy[:, 1:] - boxes[:, 1]
    qx, qy = np.abs(cos * rx + sin * ry), np.abs(-sin * rx + cos * ry)
    return np.hypot(np.maximum(qx - 0.5 * boxes[:, 2], 0.0),
                    np.maximum(qy - 0.5 * boxes[:, 3], 0.0))


def disc_clearances(obstacles: Obstacles, xy: ArrayLike, radius: float) -> FloatArray:
    """Return the distance (K, N) from a disc of ``radius`` at each point to each obstacle."""
    p = np.asarray(xy, dtype=float).reshape(-1, 2)
    c = obstacles.circles
    to_circles = np.hypot(p[:, :1] - c[:, 0], p[:, 1:] - c[:, 1]) - c[:, 2]
    to_boxes = _box_distances(obstacles.boxes, p)
    return np.maximum(np.hstack([to_circles, to_boxes]) - radius, 0.0)


def disc_clearance(obstacles: Obstacles, xy: ArrayLike, radius: float) -> FloatArray:
    """Return the distance (K,) from a disc of ``radius`` at each point to the nearest one."""
    d = disc_clearances(obstacles, xy, radius)
    return d.min(axis=1) if d.shape[1] else np.full(d.shape[0], np.inf)


def _polygon_gap(a: FloatArray, b: FloatArray) -> float:
    """Distance between two disjoint convex CCW polygons (0 if they touch)."""
    # The nearest pair of points of disjoint convex polygons has a vertex of one of them.
    return float(min(polygon_distance(a, b).min(), polygon_distance(b, a).min()))


def obstacle_clearances(obstacles: Obstacles, pose: ArrayLike, radius: float = 0.2,
                        polygon: ArrayLike | None = None) -> FloatArray:
    """
    Return the distance (N,) from the footprint at ``pose`` to each obstacle (0 overlapping).

    The footprint is the disc of ``radius`` or, if given, the convex hull of ``polygon``
    (P, 2) in the base frame; the obstacles are in ``Obstacles`` order (circles, then boxes).
    """
    p = np.asarray(pose, dtype=float).reshape(3)
    if polygon is None:
        return disc_clearances(obstacles, p[:2], radius)[0]
    hull = transform_points(convex_hull(polygon), p)
    circles = [max(float(polygon_distance(c[:2], hull)[0]) - c[2], 0.0)
               for c in obstacles.circles]
    boxes = [0.0 if in_contact(Obstacles(np.zeros((0, 3)), b[None]), p, polygon=polygon)
             else _polygon_gap(hull, box_corners(b)) for b in obstacles.boxes]
    return np.array(circles + boxes, dtype=float)


def describe_obstacle(obstacles: Obstacles, index: int) -> str:
    """Return 'circle 0 at (1, 2), radius 0.3 m' or 'box 1 at (..), 1 x 0.5 m, yaw 0 rad'."""
    if index < len(obstacles.circles):
        x, y, r = obstacles.circles[index]
        return f'circle {index} at ({x:g}, {y:g}), radius {r:g} m'
    k = index - len(obstacles.circles)
    x, y, w, h, yaw = obstacles.boxes[k]
    return f'box {k} at ({x:g}, {y:g}), {w:g} x {h:g} m, yaw {yaw:g} rad'
