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
Never drive into what the robot can see: a speed limit from the scan and the way ahead.

Each tick the footprint is swept along the way the robot is going: the MPC's predicted poses,
then the reference poses beyond the horizon out to the full stopping distance (braking at
``max_linear_accel`` from the speed the robot can reach by the next tick, plus the reaction
time: one scan period, one tick and an optional extra delay). ``free_distance`` is the arc
length from the robot to the first place where the footprint, inflated by
``collision_margin``, touches a scan point; the allowed speed is the largest v with
``v * t_react + v^2 / (2 a) <= free_distance``, so the robot can always come to rest before it
comes within ``collision_margin`` of a point. A way that is clear gives an unlimited speed.

Disc footprint: the distance from each point to the polyline of centers (segment distances)
is compared with ``robot_radius + collision_margin``: the swept disc is checked exactly, and
the first contact is solved on its segment, so ``free_distance`` is exact along the polyline.

Polygon footprint (convex hull of the Nav2 polygon): the way is sampled so that no footprint
point moves more than ``sample_spacing`` between samples; at each sample the points are tested
against the footprint's edges pushed out by ``collision_margin + sample_spacing / 2`` (mitred
corners). Every point of the sweep between two samples lies within half a sample spacing of
the footprint at one of them, and the mitred offset polygon contains the round-cornered one,
so the test is conservative (by at most half a sample spacing, plus the mitre at the corners);
``free_distance`` is the arc length of the last clear sample (conservative by a sample).
A pose pair with no translation but a rotation (turning in place) sweeps the footprint's
circumscribed circle, whatever the angle.

Unseen area (``coverage`` given, ``unseen_is_obstacle`` true): the part of the plane around
the robot that the scan's angular range does not cover counts as occupied: it is filled with
virtual points on a grid of ``unseen_resolution`` out to the length of the checked way plus
the footprint's radius, minus the robot's own footprint inflated by the margin (where the
robot stands is known to be free), and they are checked like scan points. The robot does not
drive or turn into what its scan cannot see; beyond ``range_max`` is not treated as unseen.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
import math
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.footprint import circumradius, ConvexPolygon, edge_planes
from mpc_follower.core.footprint import parse_footprint
from mpc_follower.core.scan import inverse_transform_points, transform_points

FloatArray = NDArray[np.float64]

HORIZON = 'horizon'
REFERENCE = 'reference'
# The allowed speed counts as zero (blocked) below this (m/s).
BLOCKED_SPEED = 1e-3
# A pose pair turns in place when it translates less than this (m) and rotates more than
# _TURN (rad).
_IN_PLACE = 1e-3
_TURN = 1e-3


def _desc(text: str, unit: str = '', lo: float | None = None, hi: float | None = None) -> dict:
    return {'description': text, 'unit': unit, 'min': lo, 'max': hi}


@dataclass(frozen=True)
class CollisionConfig:
    """The robot's shape and the clearance it keeps from every scan point (SI units)."""

    robot_radius: float = field(default=0.2, metadata=_desc(
        'radius of the disc footprint (used when footprint is unset)', 'm', 1e-3, 10.0))
    footprint: str = field(default='', metadata=_desc(
        "polygon footprint '[[x, y], [x, y], ...]' in the base frame (Nav2's form); "
        "overrides robot_radius when set ('' or '[]': unset)"))
    collision_margin: float = field(default=0.05, metadata=_desc(
        'clearance the robot keeps from every scan point', 'm', 0.0, 5.0))
    sample_spacing: float = field(default=0.02, metadata=_desc(
        'polygon footprint: largest motion of a footprint point between two checked poses; '
        'the polygon is inflated by half of it', 'm', 1e-3, 0.5))
    unseen_is_obstacle: bool = field(default=True, metadata=_desc(
        "the area outside the scan's angular range counts as occupied near the robot"))
    unseen_resolution: float = field(default=0.05, metadata=_desc(
        'grid spacing of the virtual points that fill the unseen area', 'm', 5e-3, 1.0))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == 'float':
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
                    math.isfinite(value)
                if not ok:
                    raise ValueError(f'{f.name}: must be a finite number, got {value!r}')
                value = float(value)
                object.__setattr__(self, f.name, value)
                lo, hi = f.metadata['min'], f.metadata['max']
                if not lo <= value <= hi:
                    raise ValueError(f'{f.name}: must be in [{lo}, {hi}], got {value!r}')
            elif f.type == 'bool' and not isinstance(value, bool):
                raise ValueError(f'{f.name}: must be true or false, got {value!r}')
            elif f.type == 'str' and not isinstance(value, str):
                raise ValueError(f'{f.name}: must be a string, got {value!r}')
        parse_footprint(self.footprint)

    @cached_property
    def polygon(self) -> FloatArray | None:
        """Convex hull (P, 2) of the footprint polygon, counter-clockwise; None for a disc."""
        return parse_footprint(self.footprint)

    @property
    def radius(self) -> float:
        """Radius of the footprint's circumscribed circle about the base origin (m)."""
        return circumradius(self.polygon, self.robot_radius)

    @property
    def inflation(self) -> float:
        """How far the checked footprint reaches beyond the robot's (m)."""
        if self.polygon is None:
            return self.collision_margin
        return self.collision_margin + 0.5 * self.sample_spacing

    def replace(self, **changes: Any) -> 'CollisionConfig':
        """Return a validated copy with ``changes`` applied."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f'{sorted(unknown)[0]}: not a CollisionConfig field')
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'CollisionConfig':
        """Build from a mapping of field names (unknown keys raise ``ValueError``)."""
        return cls().replace(**dict(values))

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Per field: name, default, type name, description, unit, min and max (for ROS)."""
        return [{'name': f.name, 'default': f.default, 'type': f.type, **f.metadata}
                for f in dataclasses.fields(CollisionConfig)]


@dataclass(frozen=True)
class ScanCoverage:
    """The bearings a scan sees: [angle_min, angle_max] (rad) from its sensor's pose in base."""

    angle_min: float
    angle_max: float
    sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        values = (self.angle_min, self.angle_max, *self.sensor_pose)
        if len(self.sensor_pose) != 3 or not all(math.isfinite(v) for v in values):
            raise ValueError(f'coverage: angles and sensor pose (x, y, yaw) must be finite, '
                             f'got {self!r}')
        if self.angle_max < self.angle_min:
            raise ValueError(f'coverage: angle_max ({self.angle_max}) < angle_min '
                             f'({self.angle_min})')
        object.__setattr__(self, 'sensor_pose', tuple(float(v) for v in self.sensor_pose))

    @classmethod
    def from_scan(cls, angle_min: float, angle_increment: float, count: int,
                  sensor_pose: ArrayLike = (0.0, 0.0, 0.0)) -> 'ScanCoverage':
        """Coverage of ``count`` beams; each beam covers half an increment on either side."""
        last = angle_min + angle_increment * max(count - 1, 0)
        half = 0.5 * abs(angle_increment)
        return cls(min(angle_min, last) - half, max(angle_min, last) + half,
                   tuple(float(v) for v in np.asarray(sensor_pose, dtype=float)[:3]))

    @property
    def full(self) -> bool:
        """Whether the scan sees all around."""
        return self.angle_max - self.angle_min >= 2.0 * math.pi - 1e-9

    def seen(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each base-frame point (K, 2) lies within the covered bearings."""
        q = inverse_transform_points(points, self.sensor_pose)
        if self.full:
            return np.ones(len(q), dtype=bool)
        rel = (np.arctan2(q[:, 1], q[:, 0]) - self.angle_min) % (2.0 * math.pi)
        return rel <= self.angle_max - self.angle_min


@dataclass(frozen=True)
class CollisionResult:
    """One tick's collision check along the way ahead."""

    allowed_speed: float        # largest |v| that can stop before the margin (m/s; inf: clear)
    blocked: bool               # allowed_speed ~ 0 (below BLOCKED_SPEED)
    free_distance: float        # arc length to the first contact (m; inf: none found)
    clearance: float            # distance from the footprint now to the nearest scan point (m)
    index: int                  # pose (in the source array) ending the first contact's step
    source: str                 # HORIZON, REFERENCE (beyond the horizon) or '' (clear)
    unseen: bool                # the first contact is with the unseen area, not a scan point
    point: tuple[float, float] | None   # the point touched first (odometry frame)
    stopping_distance: float    # from the current speed, with the reaction time (m)
    checked_distance: float     # arc length of the way that was checked (m)

    @property
    def clear(self) -> bool:
        """Whether no point touches the inflated footprint along the checked way."""
        return math.isinf(self.free_distance)


def reaction_time(scan_period: float, tick_period: float, extra_delay: float = 0.0) -> float:
    """Return the time from an obstacle appearing to the robot braking (s)."""
    values = (scan_period, tick_period, extra_delay)
    if not all(math.isfinite(v) and v >= 0.0 for v in values):
        raise ValueError(f'reaction time: periods and delay must be finite and >= 0, got '
                         f'{values}')
    return float(sum(values))


def stopping_distance(speed: float, reaction: float, accel: float) -> float:
    """Return the distance covered at ``speed`` during ``reaction``, then braking at accel."""
    v = abs(speed)
    return v * reaction + v * v / (2.0 * accel)


def allowed_speed(free_distance: float, reaction: float, accel: float) -> float:
    """Return the largest v >= 0 with ``v * reaction + v^2 / (2 accel) <= free_distance``."""
    if math.isinf(free_distance):
        return math.inf
    s = max(float(free_distance), 0.0)
    # The root of v^2 / (2 a) + v t - s = 0 in the form without cancellation.
    denom = reaction + math.sqrt(reaction * reaction + 2.0 * s / accel)
    return 2.0 * s / denom if denom > 0.0 else 0.0


class CollisionChecker:
    """Checks the way ahead against scan points (keeps the unseen-area grid between ticks)."""

    def __init__(self, config: CollisionConfig | None = None) -> None:
        """Check with ``config`` (the defaults: a 0.2 m disc, 0.05 m margin)."""
        self.config = config or CollisionConfig()
        polygon = self.config.polygon
        self._polygon = None if polygon is None else ConvexPolygon(polygon)
        self._grid_key: tuple | None = None
        self._grid = np.zeros((0, 2))
        self._grid_norm = np.zeros(0)

    def check(self, points: ArrayLike, predicted: ArrayLike, reference: ArrayLike | None = None,
              *, speed: float, max_linear_accel: float, scan_period: float,
              tick_period: float, extra_delay: float = 0.0,
              coverage: ScanCoverage | None = None) -> CollisionResult:
        """
        Check the way ahead and return the speed limit.

        ``points`` (K, 2): finite scan points in the odometry frame. ``predicted`` (N+1, 3):
        the MPC's predicted poses, the first one the robot's pose now (a single pose when
        there is no prediction). ``reference`` (M, 3): the path ahead of the robot in the
        order of travel, from about the robot's projection on it; the poses beyond the
        horizon's arc length continue the way out to the stopping distance. ``speed``: the
        robot's current v (m/s, its sign does not matter: the way follows the poses, which
        go backwards when reversing). ``coverage``: what the scan sees (see ScanCoverage);
        None checks the scan points only.
        """
        if not (math.isfinite(max_linear_accel) and max_linear_accel > 0.0):
            raise ValueError(f'max_linear_accel: must be > 0, got {max_linear_accel!r}')
        if not math.isfinite(speed):
            raise ValueError(f'speed: must be finite, got {speed!r}')
        cfg = self.config
        t_react = reaction_time(scan_period, tick_period, extra_delay)
        reach = abs(speed) + max_linear_accel * tick_period
        length = stopping_distance(reach, t_react, max_linear_accel)
        poses, s_way, source_index, n_pred = _way(predicted, reference, length)
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        clearance = self._clearance(pts, poses[0])
        s_free, step, hit = self._contact(poses, s_way, pts)
        point = pts[hit] if hit >= 0 else None
        unseen = False
        if coverage is not None and cfg.unseen_is_obstacle and not coverage.full:
            grid = self._unseen(poses[0], coverage, s_way[-1] + cfg.radius + cfg.inflation)
            s_u, step_u, hit_u = self._contact(poses, s_way, grid)
            # The grid stands for the unseen area to within a cell: one cell nearer.
            s_u = max(s_u - cfg.unseen_resolution, 0.0)
            if s_u < s_free:
                s_free, step, point, unseen = s_u, step_u, grid[hit_u], True
        stop = stopping_distance(speed, t_react, max_linear_accel)
        if point is None:
            return CollisionResult(math.inf, False, math.inf, clearance, -1, '', False, None,
                                   stop, float(s_way[-1]))
        v = allowed_speed(s_free, t_react, max_linear_accel)
        source = HORIZON if step < n_pred else REFERENCE
        return CollisionResult(v, v < BLOCKED_SPEED, s_free, clearance,
                               int(source_index[step]), source,
                               unseen, (float(point[0]), float(point[1])),
                               stop, float(s_way[-1]))

    def _contact(self, poses: FloatArray, s_way: FloatArray,
                 pts: FloatArray) -> tuple[float, int, int]:
        """Return (free distance, way pose ending that step, point index) or (inf, -1, -1)."""
        if not len(pts):
            return math.inf, -1, -1
        if self.config.polygon is None:
            return _disc_contact(poses[:, :2], s_way, pts,
                                 self.config.robot_radius + self.config.collision_margin)
        return self._polygon_contact(poses, s_way, pts)

    def _clearance(self, points: FloatArray, pose: FloatArray) -> float:
        if not len(points):
            return math.inf
        polygon = self._polygon
        if polygon is None:
            d = np.hypot(points[:, 0] - pose[0], points[:, 1] - pose[1]).min()
            return max(float(d) - self.config.robot_radius, 0.0)
        # Only points within (nearest centre distance + circumradius) can be the nearest.
        centre = np.hypot(points[:, 0] - pose[0], points[:, 1] - pose[1])
        local = inverse_transform_points(points[np.argmin(centre)], pose)
        bound = float(polygon.distance(local)[0]) + self.config.radius
        near = inverse_transform_points(points[centre <= bound], pose)
        return float(polygon.distance(near).min())

    def _unseen(self, pose: FloatArray, coverage: ScanCoverage, radius: float) -> FloatArray:
        """Return the virtual points of the unseen area within ``radius`` of the robot (odom)."""
        cfg = self.config
        extent = max(1.0, math.ceil(radius))
        key = (coverage, extent)
        if self._grid_key != key or self._grid_key is None:
            h = cfg.unseen_resolution
            ticks = np.arange(-extent, extent + 0.5 * h, h)
            gx, gy = np.meshgrid(ticks, ticks)
            grid = np.column_stack([gx.ravel(), gy.ravel()])
            grid = grid[np.hypot(grid[:, 0], grid[:, 1]) <= extent]
            grid = grid[~coverage.seen(grid)]
            # Where the robot stands (inflated by the margin) is known to be free.
            if cfg.polygon is None:
                own = np.hypot(grid[:, 0], grid[:, 1]) <= \
                    cfg.robot_radius + cfg.collision_margin + 1e-6
            else:
                normals, offsets = edge_planes(cfg.polygon)
                own = np.all(grid @ normals.T <= offsets + cfg.inflation + 1e-6, axis=1)
            self._grid = grid[~own]
            self._grid_norm = np.hypot(self._grid[:, 0], self._grid[:, 1])
            self._grid_key = key
        return transform_points(self._grid[self._grid_norm <= radius], pose)

    def _polygon_contact(self, poses: FloatArray, s_way: FloatArray,
                         pts: FloatArray) -> tuple[float, int, int]:
        cfg = self.config
        rho, infl = cfg.radius, cfg.inflation
        # Candidates: the points the circumscribed circle touches along the way (exact).
        q = _disc_candidates(poses[:, :2], pts, rho + cfg.collision_margin + cfg.sample_spacing)
        if not len(q):
            return math.inf, -1, -1
        xy, yaw, s, step, circle = _samples(poses, s_way, rho, cfg.sample_spacing)
        normals, offsets = self._polygon.normals, self._polygon.offsets
        c, sn = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        mx = c * normals[:, 0] - sn * normals[:, 1]          # (S, E) world-frame normals
        my = sn * normals[:, 0] + c * normals[:, 1]
        h = mx * xy[:, :1] + my * xy[:, 1:] + (offsets + infl)
        pq = pts[q]
        vals = np.stack([mx.ravel(), my.ravel()], axis=1) @ pq.T
        inside = np.all((vals <= h.reshape(-1, 1)).reshape(len(yaw), -1, len(q)), axis=1)
        rows = np.flatnonzero(~np.isnan(circle))
        if len(rows):
            r = rho + cfg.collision_margin + circle[rows]
            dx = pq[:, 0] - xy[rows, :1]
            dy = pq[:, 1] - xy[rows, 1:]
            inside[rows] = dx * dx + dy * dy < (r * r)[:, None]
        rows_hit = inside.any(axis=1)
        if not rows_hit.any():
            return math.inf, -1, -1
        k = int(np.argmax(rows_hit))
        hit = int(q[int(np.argmax(inside[k]))])
        return (float(s[k - 1]) if k > 0 else 0.0), int(step[k]), hit


def _way(predicted: ArrayLike, reference: ArrayLike | None,
         length: float) -> tuple[FloatArray, FloatArray, NDArray[np.int_], int]:
    """
    Return the way: poses (S+1, 3), their arc lengths, each pose's index in its source array.

    The last value is how many of the poses are predicted ones (the rest are reference poses).
    """
    pred = np.asarray(predicted, dtype=float).reshape(-1, 3)
    if not len(pred) or not np.all(np.isfinite(pred)):
        raise ValueError('predicted: need at least the robot pose (x, y, yaw), all finite')
    s_pred = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(pred[:, :2], axis=0).T))))
    index = np.arange(len(pred))
    if reference is None or s_pred[-1] >= length:
        return pred, s_pred, index, len(pred)
    full = np.asarray(reference, dtype=float).reshape(-1, 3)
    # Only as much of the path as the way needs (a path may hold 100,000 poses).
    n = 64
    while True:
        ref = full[:n]
        if not len(ref) or not np.all(np.isfinite(ref)):
            return pred, s_pred, index, len(pred)
        s_ref = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(ref[:, :2], axis=0).T))))
        if n >= len(full) or s_ref[-1] > s_pred[-1] + length:
            break
        n *= 4
    j0 = int(np.searchsorted(s_ref, s_pred[-1], side='right'))
    if j0 >= len(ref):
        return pred, s_pred, index, len(pred)
    gap = math.hypot(ref[j0, 0] - pred[-1, 0], ref[j0, 1] - pred[-1, 1])
    s_tail = s_pred[-1] + gap + (s_ref[j0:] - s_ref[j0])
    j1 = min(int(np.searchsorted(s_tail, length, side='left')) + 1, len(s_tail))
    return (np.concatenate([pred, ref[j0:j0 + j1]]), np.concatenate([s_pred, s_tail[:j1]]),
            np.concatenate([index, np.arange(j0, j0 + j1)]), len(pred))


def _prefilter(centers: FloatArray, pts: FloatArray, reach: float) -> NDArray[np.int_]:
    """Return the indices of the points in the centers' bounding box grown by ``reach``."""
    lo = centers.min(axis=0) - reach
    hi = centers.max(axis=0) + reach
    x, y = pts[:, 0], pts[:, 1]
    return np.flatnonzero((x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1]))


def _segment_terms(centers: FloatArray, q: FloatArray) -> tuple[FloatArray, ...]:
    """Offsets (S, P) of points q from each segment start, w.d, |d|^2 and squared distances."""
    if len(centers) == 1:
        centers = np.concatenate([centers, centers])
    a = centers[:-1]
    d = centers[1:] - a
    len2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]
    # Segments shorter than 1e-12 m count as points (1 / len2 would overflow).
    inv = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 1e-24)
    wx = q[:, 0] - a[:, :1]                                 # (S, P)
    wy = q[:, 1] - a[:, 1:]
    wd = wx * d[:, :1] + wy * d[:, 1:]
    t = np.clip(wd * inv[:, None], 0.0, 1.0)
    ex = wx - t * d[:, :1]
    ey = wy - t * d[:, 1:]
    return wx, wy, wd, len2, ex * ex + ey * ey


def _disc_candidates(centers: FloatArray, pts: FloatArray, reach: float) -> NDArray[np.int_]:
    """Return the indices of the points within ``reach`` of the polyline of centers."""
    q = _prefilter(centers, pts, reach)
    if not len(q):
        return q
    d2 = _segment_terms(centers, pts[q])[-1]
    return q[np.any(d2 < reach * reach, axis=0)]


def _disc_contact(centers: FloatArray, s_way: FloatArray, pts: FloatArray,
                  reach: float) -> tuple[float, int, int]:
    """
    First contact of a disc of radius ``reach`` swept along the polyline ``centers``.

    Returns (arc length, index of the pose ending the step, index of the point), or
    (inf, -1, -1). The contact is solved exactly on its segment.
    """
    q = _prefilter(centers, pts, reach)
    if not len(q):
        return math.inf, -1, -1
    if len(centers) == 1:
        s_way = np.concatenate([s_way, s_way])
    wx, wy, wd, len2, d2 = _segment_terms(centers, pts[q])
    r2 = reach * reach
    hit = d2 < r2
    cols = np.flatnonzero(hit.any(axis=0))
    if not len(cols):
        return math.inf, -1, -1
    seg = np.argmax(hit[:, cols], axis=0)
    w2 = wx[seg, cols] ** 2 + wy[seg, cols] ** 2
    wds = wd[seg, cols]
    root = np.sqrt(np.maximum(wds * wds - len2[seg] * (w2 - r2), 0.0))
    # Entry parameter on the segment: the smaller root of |w - t d| = reach (0 if inside).
    denom = wds + root
    t_in = np.divide(w2 - r2, denom, out=np.zeros_like(w2), where=denom > 0.0)
    t_in = np.where(w2 < r2, 0.0, np.clip(t_in, 0.0, 1.0))
    s = s_way[seg] + t_in * (s_way[seg + 1] - s_way[seg])
    k = int(np.argmin(s))
    step = int(seg[k]) + (0 if w2[k] < r2 else 1)
    return float(s[k]), step, int(q[cols[k]])


def _samples(poses: FloatArray, s_way: FloatArray, rho: float, spacing: float
             ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.int_], FloatArray]:
    """
    Sample the way so that no footprint point moves more than ``spacing`` between samples.

    Returns positions (S, 2), yaws (S,), arc lengths (S,), the way pose ending each sample's
    step (S,), and per sample the circle slack (m): NaN for a polygon sample, else the end of
    a turn in place, whose check is the circumscribed circle grown by the step's translation.
    """
    dp = np.diff(poses[:, :2], axis=0)
    dyaw = (np.diff(poses[:, 2]) + math.pi) % (2.0 * math.pi) - math.pi
    trans = s_way[1:] - s_way[:-1]
    turn = (trans < _IN_PLACE) & (np.abs(dyaw) > _TURN)
    n = np.where(turn, 1, np.maximum(1, np.ceil((trans + rho * np.abs(dyaw)) / spacing)))
    n = n.astype(int)
    step = np.repeat(np.arange(len(dp)), n)
    f = (np.arange(len(step)) - np.repeat(np.cumsum(n) - n, n) + 1.0) / n[step]
    xy = np.concatenate([poses[:1, :2], poses[step, :2] + f[:, None] * dp[step]])
    yaw = np.concatenate([poses[:1, 2], poses[step, 2] + f * dyaw[step]])
    s = np.concatenate([s_way[:1], s_way[step] + f * trans[step]])
    circle = np.concatenate([[np.nan], np.where(turn[step], trans[step], np.nan)])
    return xy, yaw, s, np.concatenate([[0], step + 1]), circle
