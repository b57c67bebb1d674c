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
The simulator's world: circle and box obstacles, a simulated laser scan, and contact checks.

Obstacles are circles (x, y, radius) and boxes (centre x, y, width along the box's own x,
height along its y, yaw). ``simulate_scan`` casts every beam analytically against every
obstacle at once and reports as drivers do under REP 117: +inf where nothing is hit within
``range_max``, -inf where the hit is closer than ``range_min``; optional Gaussian range noise
comes from a seeded numpy Generator. ``in_contact`` says whether the robot's footprint (disc
or convex polygon) at a pose overlaps any obstacle.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.footprint import convex_hull, edge_planes, polygon_distance
from mpc_follower.core.scan import transform_points

FloatArray = NDArray[np.float64]

_CIRCLE_KEYS = {'type', 'x', 'y', 'radius'}
_BOX_KEYS = {'type', 'x', 'y', 'width', 'height', 'yaw'}


@dataclass(frozen=True)
class Obstacles:
    """Circles (C, 3): x, y, radius; boxes (B, 5): centre x, y, width, height, yaw (SI)."""

    circles: FloatArray
    boxes: FloatArray

    @classmethod
    def empty(cls) -> 'Obstacles':
        """No obstacles."""
        return cls(np.zeros((0, 3)), np.zeros((0, 5)))

    def __len__(self) -> int:
        return len(self.circles) + len(self.boxes)


def parse_obstacles(spec: Any) -> Obstacles:
    """
    Build obstacles from a list of dicts (or ``{'obstacles': [...]}``, or that as JSON text).

    Each item is ``{'type': 'circle', 'x': .., 'y': .., 'radius': ..}`` or
    ``{'type': 'box', 'x': .., 'y': .., 'width': .., 'height': .., 'yaw': ..}`` (yaw optional,
    radians). Raises ``ValueError`` naming the item and the problem (unknown type or key, a
    missing or non-finite value, a size that is not > 0).
    """
    if isinstance(spec, str):
        try:
            spec = json.loads(spec) if spec.strip() else []
        except json.JSONDecodeError as exc:
            raise ValueError(f'obstacles: not valid JSON: {exc}') from None
    if isinstance(spec, Mapping):
        if set(spec) != {'obstacles'}:
            raise ValueError("obstacles: a mapping must hold just the key 'obstacles'")
        spec = spec['obstacles']
    if spec is None:
        return Obstacles.empty()
    if isinstance(spec, (str, bytes)) or not isinstance(spec, Sequence):
        raise ValueError(f'obstacles: must be a list of obstacles, got {spec!r}')
    circles, boxes = [], []
    for i, item in enumerate(spec):
        if not isinstance(item, Mapping):
            raise ValueError(f'obstacles[{i}]: must be a mapping, got {item!r}')
        kind = item.get('type')
        if kind == 'circle':
            circles.append(_values(i, item, _CIRCLE_KEYS, ('x', 'y', 'radius'), 1))
        elif kind == 'box':
            boxes.append(_values(i, item, _BOX_KEYS, ('x', 'y', 'width', 'height', 'yaw'), 2))
        else:
            raise ValueError(f"obstacles[{i}]: type must be 'circle' or 'box', got {kind!r}")
    return Obstacles(np.array(circles, dtype=float).reshape(-1, 3),
                     np.array(boxes, dtype=float).reshape(-1, 5))


def _values(i: int, item: Mapping[str, Any], allowed: set[str], names: tuple[str, ...],
            sizes: int) -> list[float]:
    """Return the item's numbers in ``names`` order; the ``sizes`` after x, y must be > 0."""
    unknown = set(item) - allowed
    if unknown:
        raise ValueError(f'obstacles[{i}]: unknown key {sorted(unknown)[0]!r} for a '
                         f'{item["type"]} (allowed: {", ".join(sorted(allowed))})')
    out = []
    for name in names:
        value = item.get(name, 0.0 if name == 'yaw' else None)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ValueError(f'obstacles[{i}]: {name} must be a finite number, got {value!r}')
        out.append(float(value))
    if any(v <= 0.0 for v in out[2:2 + sizes]):
        raise ValueError(f'obstacles[{i}]: {", ".join(names[2:2 + sizes])} must be > 0, '
                         f'got {item!r}')
    return out


def cast_rays(obstacles: Obstacles, origin: ArrayLike, angles: ArrayLike) -> FloatArray:
    """Return the distance (n,) along each ray (world angles) to the first obstacle, or inf."""
    o = np.asarray(origin, dtype=float)[:2]
    a = np.asarray(angles, dtype=float).reshape(-1)
    dx, dy = np.cos(a)[:, None], np.sin(a)[:, None]
    best = np.full(len(a), np.inf)
    if len(obstacles.circles):
        c = obstacles.circles
        fx, fy = o[0] - c[:, 0], o[1] - c[:, 1]
        cc = fx * fx + fy * fy - c[:, 2] ** 2                  # < 0: the origin is inside
        b = dx * fx + dy * fy                                   # (n, C)
        disc = b * b - cc
        with np.errstate(invalid='ignore'):
            t = -b - np.sqrt(disc)
        t = np.where(cc < 0.0, 0.0, np.where((disc >= 0.0) & (t >= 0.0), t, np.inf))
        best = np.minimum(best, t.min(axis=1))
    if len(obstacles.boxes):
        bx = obstacles.boxes
        cos, sin = np.cos(bx[:, 4]), np.sin(bx[:, 4])
        rx, ry = o[0] - bx[:, 0], o[1] - bx[:, 1]
        ox, oy = cos * rx + sin * ry, -sin * rx + cos * ry     # origin in each box frame (B,)
        ux, uy = cos * dx + sin * dy, -sin * dx + cos * dy     # ray directions (n, B)
        near_x, far_x = _slab(ox, ux, 0.5 * bx[:, 2])
        near_y, far_y = _slab(oy, uy, 0.5 * bx[:, 3])
        near, far = np.maximum(near_x, near_y), np.minimum(far_x, far_y)
        t = np.where((near <= far) & (far >= 0.0), np.maximum(near, 0.0), np.inf)
        best = np.minimum(best, t.min(axis=1))
    return best


def _slab(o: FloatArray, u: FloatArray, half: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Entry and exit parameters of rays o + t u through the slab |x| <= half."""
    parallel = u == 0.0
    safe = np.where(parallel, 1.0, u)
    t1, t2 = (-half - o) / safe, (half - o) / safe
    inside = np.abs(o) <= half
    near = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
    far = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
    return near, far


def simulate_scan(obstacles: Obstacles, sensor_pose: ArrayLike, angle_min: float,
                  angle_increment: float, count: int, range_min: float, range_max: float,
                  noise_std: float = 0.0,
                  rng: np.random.Generator | int | None = None) -> FloatArray:
    """
    Return the ranges (count,) of a laser at ``sensor_pose`` (x, y, yaw in the world).

    Beam i points at ``angle_min + i * angle_increment`` in the sensor frame. With
    ``noise_std`` > 0 each hit's range gets N(0, noise_std^2) noise from ``rng`` (a Generator
    or a seed), before the range limits are applied.
    """
    if count < 0 or not (math.isfinite(noise_std) and noise_std >= 0.0):
        raise ValueError(f'simulate_scan: need count >= 0 and noise_std >= 0, got {count}, '
                         f'{noise_std!r}')
    pose = np.asarray(sensor_pose, dtype=float)
    angles = float(pose[2]) + angle_min + angle_increment * np.arange(count)
    ranges = cast_rays(obstacles, pose[:2], angles)
    if noise_std > 0.0:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        hit = np.isfinite(ranges)
        ranges[hit] += gen.normal(0.0, noise_std, int(hit.sum()))
    ranges[ranges > range_max] = np.inf
    ranges[ranges < range_min] = -np.inf
    return ranges


def in_contact(obstacles: Obstacles, pose: ArrayLike, radius: float = 0.2,
               polygon: ArrayLike | None = None) -> bool:
    """Whether the footprint (disc of ``radius``, or ``polygon`` in base) at pose overlaps."""
    p = np.asarray(pose, dtype=float)
    if polygon is None:
        if len(obstacles.circles):
            c = obstacles.circles
            if np.any(np.hypot(c[:, 0] - p[0], c[:, 1] - p[1]) < c[:, 2] + radius):
                return True
        if len(obstacles.boxes):
            return bool(np.any(_box_distance(obstacles.boxes, p[:2]) < radius))
        return False
    hull = transform_points(convex_hull(polygon), p)
    if len(obstacles.circles):
        c = obstacles.circles
        if np.any(polygon_distance(c[:, :2], hull) < c[:, 2]):
            return True
    return any(_convex_overlap(hull, box_corners(b)) for b in obstacles.boxes)


def _box_distance(boxes: FloatArray, point: FloatArray) -> FloatArray:
    """Distance (B,) from a point to each box (0 inside)."""
    cos, sin = np.cos(boxes[:, 4]), np.sin(boxes[:, 4])
    rx, ry = point[0] - boxes[:, 0], point[1] - boxes[:, 1]
    qx, qy = np.abs(cos * rx + sin * ry), np.abs(-sin * rx + cos * ry)
    return np.hypot(np.maximum(qx - 0.5 * boxes[:, 2], 0.0),
                    np.maximum(qy - 0.5 * boxes[:, 3], 0.0))


def box_corners(box: ArrayLike) -> FloatArray:
    """Return the corners (4, 2) of a box (cx, cy, width, height, yaw), counter-clockwise."""
    cx, cy, w, h, yaw = (float(v) for v in box)
    local = 0.5 * np.array([[w, h], [-w, h], [-w, -h], [w, -h]])
    return transform_points(local[[2, 3, 0, 1]], (cx, cy, yaw))


def _convex_overlap(a: FloatArray, b: FloatArray) -> bool:
    """Whether two convex CCW polygons overlap with positive depth (separating axes)."""
    for axes in (edge_planes(a)[0], edge_planes(b)[0]):
        pa, pb = a @ axes.T, b @ axes.T                         # (n, E) projections
        if np.any((pa.max(axis=0) <= pb.min(axis=0)) | (pb.max(axis=0) <= pa.min(axis=0))):
            return False
    return True
