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
Laser scans into points of the odometry frame: scan conversion, 2-D frames, a pose history.

A scan (ranges, angle_min, angle_increment, range_min, range_max, as in sensor_msgs/LaserScan)
becomes points in the sensor frame; ``transform_points`` takes them to the base frame with the
sensor's mounting pose (x, y, yaw) and on to the odometry frame with the robot's pose at the
scan's stamp, which ``PoseHistory`` interpolates from the odometry received so far.
"""

from __future__ import annotations

import bisect
from collections import deque
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def scan_points(ranges: ArrayLike, angle_min: float, angle_increment: float,
                range_min: float, range_max: float,
                angle_max: float | None = None) -> FloatArray:
    """
    Return the scan's valid returns as points (K, 2) in the sensor frame (m).

    Beam i points at ``angle_min + i * angle_increment``. Ranges below ``range_min``, above
    ``range_max`` or not finite (REP 117: +inf no return, -inf too close, NaN invalid) are
    left out. With ``angle_max``, the number of beams must match it to within one beam.
    Raises ``ValueError`` for a malformed scan: ranges not 1-D, a zero or non-finite
    angle_increment, non-finite angles, or range limits that are not 0 <= min < max.
    """
    r = np.asarray(ranges, dtype=float)
    if r.ndim != 1:
        raise ValueError(f'scan: ranges must be a 1-D sequence, got shape {r.shape}')
    check_scan_geometry(len(r), angle_min, angle_increment, range_min, range_max, angle_max)
    angles = angle_min + angle_increment * np.arange(len(r))
    with np.errstate(invalid='ignore'):
        keep = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    r, angles = r[keep], angles[keep]
    return np.column_stack([r * np.cos(angles), r * np.sin(angles)])


def check_scan_geometry(count: int, angle_min: float, angle_increment: float,
                        range_min: float, range_max: float,
                        angle_max: float | None = None) -> None:
    """Raise ``ValueError`` naming what is wrong with a scan's angles or range limits."""
    for name, value in (('angle_min', angle_min), ('angle_increment', angle_increment),
                        ('range_min', range_min), ('range_max', range_max)):
        if not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ValueError(f'scan: {name} must be finite, got {value!r}')
    if angle_increment == 0.0:
        raise ValueError('scan: angle_increment must not be 0')
    if not 0.0 <= range_min < range_max:
        raise ValueError(f'scan: range limits must satisfy 0 <= range_min < range_max, got '
                         f'range_min={range_min!r}, range_max={range_max!r}')
    if count > 1 and abs(angle_increment) * (count - 1) > 2.0 * math.pi + 1e-3:
        raise ValueError(f'scan: {count} beams of {angle_increment!r} rad span more than a '
                         'full turn')
    if angle_max is not None:
        if not isinstance(angle_max, (int, float)) or not math.isfinite(angle_max):
            raise ValueError(f'scan: angle_max must be finite, got {angle_max!r}')
        expected = (angle_max - angle_min) / angle_increment + 1.0
        if count and abs(count - expected) > 1.0 + 1e-6:
            raise ValueError(f'scan: {count} ranges, but angle_min, angle_max and '
                             f'angle_increment give {expected:.1f} beams')


def transform_points(points: ArrayLike, pose: ArrayLike) -> FloatArray:
    """Map points (K, 2) from a frame to its parent, the frame's pose (x, y, yaw) in it."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float)[:3])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1]])


def inverse_transform_points(points: ArrayLike, pose: ArrayLike) -> FloatArray:
    """Map points (K, 2) from a parent frame into the frame whose pose (x, y, yaw) is given."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float)[:3])
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = p[:, 0] - x, p[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def compose(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Return the pose a * b: pose b (x, y, yaw) given in frame a, expressed in a's parent."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    xy = transform_points(b[:2], a)[0]
    return np.array([xy[0], xy[1], _wrap(float(a[2]) + float(b[2]))])


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class PoseHistory:
    """
    Recent robot poses (x, y, yaw) by time, to look up the pose at a scan's stamp.

    ``at(t)`` interpolates position linearly and yaw along the wrapped (shortest) difference.
    Past the newest pose by up to ``tolerance`` it extrapolates with the last two poses'
    velocity; before the oldest by up to ``tolerance`` it returns the oldest pose; farther out
    it returns None. Poses older than ``max_age`` behind the newest are dropped. A time before
    the newest one (a clock jump back: a restarted simulation, a looped bag) starts a new
    history; the same time again replaces the newest pose.
    """

    def __init__(self, max_age: float = 2.0, tolerance: float = 0.1,
                 max_size: int = 10000) -> None:
        """Keep ``max_age`` seconds (at most ``max_size`` poses); ``tolerance`` in seconds."""
        if not (math.isfinite(max_age) and max_age > 0.0):
            raise ValueError(f'max_age: must be > 0, got {max_age!r}')
        if not (math.isfinite(tolerance) and tolerance >= 0.0):
            raise ValueError(f'tolerance: must be >= 0, got {tolerance!r}')
        self.max_age = float(max_age)
        self.tolerance = float(tolerance)
        self._t: deque[float] = deque(maxlen=max_size)
        self._poses: deque[tuple[float, float, float]] = deque(maxlen=max_size)

    def __len__(self) -> int:
        return len(self._t)

    def clear(self) -> None:
        """Forget every pose."""
        self._t.clear()
        self._poses.clear()

    def add(self, t: float, pose: ArrayLike) -> None:
        """Record the pose (x, y, yaw) at time t (s); ``ValueError`` if not finite."""
        p = np.asarray(pose, dtype=float).reshape(-1)
        if not math.isfinite(t) or p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValueError(f'pose history: need a finite time and pose (x, y, yaw), got '
                             f't={t!r}, pose={pose!r}')
        entry = (float(p[0]), float(p[1]), float(p[2]))
        if self._t and t < self._t[-1]:
            self.clear()
        elif self._t and t == self._t[-1]:
            self._poses[-1] = entry
            return
        self._t.append(float(t))
        self._poses.append(entry)
        while self._t[-1] - self._t[0] > self.max_age:
            self._t.popleft()
            self._poses.popleft()

    def at(self, t: float) -> FloatArray | None:
        """Return the pose (3,) at time t, or None if t is too far outside the history."""
        if not self._t or not math.isfinite(t):
            return None
        times = self._t
        if t <= times[0]:
            return np.array(self._poses[0]) if times[0] - t <= self.tolerance else None
        if t >= times[-1]:
            if t - times[-1] > self.tolerance:
                return None
            if len(times) < 2:
                return np.array(self._poses[-1])
            return _lerp(self._poses[-2], self._poses[-1],
                         (t - times[-2]) / (times[-1] - times[-2]))
        i = bisect.bisect_left(times, t)
        return _lerp(self._poses[i - 1], self._poses[i],
                     (t - times[i - 1]) / (times[i] - times[i - 1]))


def _lerp(a: tuple[float, float, float], b: tuple[float, float, float],
          f: float) -> FloatArray:
    dyaw = _wrap(b[2] - a[2])
    return np.array([a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]),
                     _wrap(a[2] + f * dyaw)])
