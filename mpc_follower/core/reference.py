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
The reference: a path preprocessed once, and the horizon window sampled from it each tick.

``PathReference`` resamples the path by arc length, derives headings from its tangent (the
reference headings of docs/method.md's first statement are all zeros), finds cusps
(direction changes) when reversing is allowed, and plans a speed profile: the desired
speed, limited by curvature (so that ``v * curvature`` stays within ``max_angular_vel`` and
``v**2 * curvature`` within ``max_lateral_accel``), ramped down to zero at the path's end
and at cusps with ``max_linear_decel`` (up from them with ``max_linear_accel``). A window
can also be made drivable from a given current speed: from rest, it speeds up within the
same planning acceleration. Its path data are fixed when it is made (a small cache of
per-horizon constants aside): per-tick queries (``project``, ``window``) take the
follower's progress as arguments and cost the same for a path of 1,000 or 100,000 points.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.model import wrap_angle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

# Share of the angular-velocity bound the reference may use, leaving the rest for feedback.
_ANGULAR_MARGIN = 0.8
# Share of the acceleration bound used to plan the reference slow-downs.
_ACCEL_MARGIN = 0.8
# Arc length behind the last progress searched for the nearest point (m).
_SEARCH_BACK = 0.25
# Dense search windows are searched coarse-then-fine over about this many vertices.
_COARSE = 128
# A robot with no progress yet starts at the earliest pass this close to the nearest (m).
_START_MARGIN = 0.5
# Coordinates beyond this (m) are refused: far past any map, and squares would overflow.
MAX_COORDINATE = 1e9
# At most this many resampled points (the resolution coarsens for longer paths).
_MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Projection:
    """The robot's nearest point on the path."""

    s: float                 # arc length of the nearest point (m)
    distance: float          # unsigned distance to it (m)
    cross_track: float       # signed lateral error, positive left of the path (m)
    point: FloatArray        # (2,) the nearest point
    segment: int | None = None   # index of the path segment it is on (a hint for ``window``)


@dataclass(frozen=True)
class ReferenceWindow:
    """One tick's reference over the horizon."""

    s: FloatArray            # (N+1,) arc length of each reference state
    x_ref: FloatArray        # (N+1, 3) reference states; yaw unwrapped, aligned to the robot
    u_ref: FloatArray        # (N, 2) reference inputs [v_ref, w_ref]


def validate_path(path: ArrayLike) -> FloatArray:
    """Return the path as a float (M, 2) or (M, 3) array, or raise ``ValueError``."""
    try:
        arr = np.array(path, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('path: must be a numeric array of shape (M, 2) or (M, 3)') from None
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f'path: must have shape (M, 2) or (M, 3), got {arr.shape}')
    if not np.all(np.isfinite(arr)):
        raise ValueError('path: contains non-finite values')
    if np.any(np.abs(arr[:, :2]) > MAX_COORDINATE):
        raise ValueError(f'path: coordinates beyond {MAX_COORDINATE:g} m')
    if arr.shape[0] < 2:
        raise ValueError(f'path: needs at least two distinct points, got {arr.shape[0]} point(s)')
    step = np.hypot(*np.diff(arr[:, :2], axis=0).T)
    if not np.any(step > 1e-9):
        raise ValueError('path: needs at least two distinct points, all points coincide')
    return arr


class PathReference:
    """A path prepared for the follower: resampled, with headings, curvature and speeds."""

    def __init__(self, path: ArrayLike, cfg: MpcConfig) -> None:
        arr = validate_path(path)
        xy = arr[:, :2]
        keep = np.concatenate(([True], np.hypot(*np.diff(xy, axis=0).T) > 1e-9))
        xy = xy[keep]
        given_yaw = arr[keep, 2] if arr.shape[1] == 3 else None
        seg = np.diff(xy, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        s_orig = np.concatenate(([0.0], np.cumsum(seg_len)))
        seg_dir = _segment_directions(seg, given_yaw, cfg.allow_reversing)
        cusp_s = s_orig[1:-1][seg_dir[1:] != seg_dir[:-1]]

        length = float(s_orig[-1])
        if not np.isfinite(length):
            raise ValueError('path: coordinates too large (its length overflows)')
        # Resample at path_resolution, coarser only for a path over 1e6 resolutions long.
        resolution = max(cfg.path_resolution, length / _MAX_POINTS)
        n_grid = int(np.floor(length / resolution)) + 1
        grid = np.concatenate((np.arange(n_grid) * resolution, cusp_s, [length]))
        s = np.unique(grid)
        s = s[np.concatenate(([True], np.diff(s) > 1e-9))]
        s[-1] = length
        pts = np.column_stack([np.interp(s, s_orig, xy[:, 0]), np.interp(s, s_orig, xy[:, 1])])
        # Each resampled segment takes the direction of the original segment at its middle.
        mid = 0.5 * (s[1:] + s[:-1])
        gseg_dir = seg_dir[np.clip(np.searchsorted(s_orig, mid) - 1, 0, len(seg_dir) - 1)]
        gseg = np.diff(pts, axis=0)
        tangent = np.arctan2(gseg[:, 1], gseg[:, 0])
        seg_heading = np.unwrap(tangent + np.where(gseg_dir < 0, np.pi, 0.0))
        # Vertex headings: mean of the adjacent segments' (continuous across cusps by design).
        heading = np.empty(len(s))
        heading[0] = seg_heading[0]
        heading[-1] = seg_heading[-1]
        heading[1:-1] = 0.5 * (seg_heading[1:] + seg_heading[:-1])

        window = max(4.0 * resolution, 0.1)
        curvature = (np.interp(s + 0.5 * window, s, heading)
                     - np.interp(s - 0.5 * window, s, heading)) / window
        # The window is clipped at the path's ends: rescale there by the real span.
        span = np.minimum(s + 0.5 * window, length) - np.maximum(s - 0.5 * window, 0.0)
        curvature *= window / np.maximum(span, 1e-9)

        abs_k = np.abs(curvature)
        with np.errstate(divide='ignore', over='ignore'):
            v = np.minimum.reduce([
                np.full(len(s), cfg.desired_linear_vel),
                np.where(abs_k > 0, _ANGULAR_MARGIN * cfg.max_angular_vel / abs_k, np.inf),
                np.where(abs_k > 0, np.sqrt(cfg.max_lateral_accel / abs_k), np.inf),
            ])
        if cfg.max_wheel_speed > 0.0:
            # |v| + |v * k| * b / 2 <= W along the reference.
            v = np.minimum(v, cfg.max_wheel_speed / (1.0 + abs_k * cfg.wheel_separation / 2.0))
        stops = np.isin(s, cusp_s) | (s >= length)
        v[stops] = 0.0
        v = _limit_acceleration(s, v, _ACCEL_MARGIN * cfg.max_linear_accel,
                                _ACCEL_MARGIN * cfg.linear_decel)

        self._cfg = cfg
        self.resolution = resolution                # arc-length spacing of the points (m)
        self.raw = arr
        self.s = s
        self.points = pts
        self.heading = heading
        self.curvature = curvature
        self.speed = v                              # planned |v| along the path
        self.segment_direction = gseg_dir           # +1 forward, -1 backwards, per segment
        self.length = length
        self.cusps = np.sort(cusp_s)
        # Section bounds in arc length: the robot stops and changes direction between them.
        self.sections = np.concatenate(([0.0], self.cusps, [length]))
        # Travel time along the path at the planned speed, floored so the window always moves.
        v_floor = np.maximum(0.5 * (v[1:] + v[:-1]), cfg.min_approach_linear_velocity)
        self.time = np.concatenate(([0.0], np.cumsum(np.diff(s) / v_floor)))
        self._seg_len_sq = np.maximum(np.einsum('ij,ij->i', gseg, gseg), 1e-18)
        # Segment starts and directions by component, for the progress search.
        self._col_x, self._col_y = pts[:-1, 0].copy(), pts[:-1, 1].copy()
        self._col_dx, self._col_dy = gseg[:, 0].copy(), gseg[:, 1].copy()
        self._reversing = bool(np.any(gseg_dir < 0))
        # Per segment: (x, y, heading, speed, curvature) at its start, then their increments
        # along it (one gather interpolates all five).
        values = np.column_stack([pts, heading, v, curvature])
        self._table = np.hstack([values[:-1], np.diff(values, axis=0)])
        self._ds = np.diff(s)
        self._inv_ds = 1.0 / self._ds
        self._time_rate = np.diff(self.time) * self._inv_ds
        self._last_segment = len(s) - 2
        self._accel = _ACCEL_MARGIN * cfg.max_linear_accel
        # (horizon, dt, k dt, ramp), replaced whole (one assignment: safe across threads).
        self._steps_cache: tuple[int, float, FloatArray, FloatArray] = (
            -1, 0.0, np.zeros(0), np.zeros(0))
        self._grid = _TimeGrid.build(self, cfg.horizon, cfg.dt)

    @property
    def end_point(self) -> FloatArray:
        """Return the last point of the path."""
        return self.points[-1].copy()

    def section_of(self, s: float) -> int:
        """Index of the section containing arc length ``s`` (sections split at cusps)."""
        i = int(np.searchsorted(self.sections, s, side='right')) - 1
        return min(max(i, 0), len(self.sections) - 2)

    def _index(self, s: float) -> int:
        """Index of the segment containing arc length ``s`` (clamped to the path)."""
        return min(max(int(self.s.searchsorted(s, 'right')) - 1, 0), self._last_segment)

    def project(self, xy: ArrayLike, s_from: float | None = None,
                section: int | None = None, ahead: float = np.inf) -> Projection:
        """
        Nearest point of the path to ``xy``.

        With ``s_from`` the search is local: from ``s_from - 0.25 m`` to ``s_from + ahead``
        (so a self-crossing path cannot make progress jump at the crossing); without it the
        whole path (or ``section``) is searched. ``section`` restricts the search to that
        section, between cusps.
        """
        px, py = (float(c) for c in np.asarray(xy, dtype=float).reshape(-1)[:2])
        return self.project_xy(px, py, s_from, section, ahead)

    def project_xy(self, px: float, py: float, s_from: float | None = None,
                   section: int | None = None, ahead: float = np.inf) -> Projection:
        """Return ``project((px, py), s_from, section, ahead)`` (the per-tick form)."""
        lo_s, hi_s = 0.0, self.length
        if section is not None:
            lo_s, hi_s = float(self.sections[section]), float(self.sections[section + 1])
        if s_from is not None:
            lo_s = max(lo_s, s_from - _SEARCH_BACK)
            hi_s = min(hi_s, s_from + ahead)
        i0, i1 = (min(max(int(i) - 1, 0), self._last_segment)
                  for i in self.s.searchsorted((lo_s, hi_s), 'right'))
        i1 = max(i1, i0) + 1
        if i1 - i0 > 2 * _COARSE:
            # A dense path: the nearest of ~_COARSE evenly spaced vertices first, then the
            # segments around it, so a query costs the same for any number of points.
            stride = -(-(i1 - i0) // _COARSE)
            rx = px - self._col_x[i0:i1:stride]
            ry = py - self._col_y[i0:i1:stride]
            rx *= rx
            ry *= ry
            rx += ry
            j = i0 + stride * int(rx.argmin())
            i0, i1 = max(i0, j - stride), min(i1, j + stride + 1)
        return self._nearest(px, py, i0, i1)

    def project_start(self, xy: ArrayLike, section: int = 0) -> Projection:
        """
        Nearest point of ``section`` to ``xy`` for a robot that has made no progress yet.

        Where the path passes near the robot more than once (a closed loop's start and end, a
        figure-eight's crossing), the earliest pass within 0.5 m of the nearest distance is
        taken, so that a robot near a closed path's closing edge, or with a little odometry
        noise at a crossing, does not start mid-path or at its goal.
        """
        p = np.asarray(xy, dtype=float).reshape(-1)[:2]
        lo_s, hi_s = self.sections[section], self.sections[section + 1]
        i0, i1 = self._index(lo_s), self._index(hi_s) + 1
        t, dist_sq = self._segment_distances(float(p[0]), float(p[1]), i0, i1)
        dist = np.sqrt(dist_sq)
        first = i0 + int(np.argmax(dist <= dist.min() + _START_MARGIN))
        s_first = float(self.s[first] + t[first - i0] * np.sqrt(self._seg_len_sq[first]))
        # Then the nearest point of that pass (locally, forward of its first candidate: as far
        # as a straight pass could run within the margin).
        reach = 2.0 * np.sqrt((dist.min() + _START_MARGIN) ** 2 - dist.min() ** 2)
        return self.project(p, s_first + _SEARCH_BACK, section, reach + _SEARCH_BACK)

    def _segment_distances(self, px: float, py: float, i0: int,
                           i1: int) -> tuple[FloatArray, FloatArray]:
        """
        Return, for segments i0..i1-1, where their point nearest to (px, py) is, and its distance.

        That is its fraction t along the segment (0..1) and the squared distance; computed by
        components (cheaper than on (M, 2) arrays for the short windows of the search).
        """
        rx = px - self._col_x[i0:i1]
        ry = py - self._col_y[i0:i1]
        dx, dy = self._col_dx[i0:i1], self._col_dy[i0:i1]
        t = rx * dx
        t += ry * dy
        t /= self._seg_len_sq[i0:i1]
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
        rx -= t * dx
        ry -= t * dy
        rx *= rx
        ry *= ry
        rx += ry
        return t, rx

    def _nearest(self, px: float, py: float, i0: int, i1: int) -> Projection:
        t, dist_sq = self._segment_distances(px, py, i0, i1)
        k = int(dist_sq.argmin())
        j = i0 + k
        tk = float(t[k])
        ax, ay = float(self._col_x[j]), float(self._col_y[j])
        dx, dy = float(self._col_dx[j]), float(self._col_dy[j])
        seg_len = math.sqrt(float(self._seg_len_sq[j]))
        return Projection(s=float(self.s[j]) + tk * seg_len,
                          distance=math.sqrt(float(dist_sq[k])),
                          cross_track=(dx * (py - ay) - dy * (px - ax)) / seg_len,
                          point=np.array([ax + tk * dx, ay + tk * dy]), segment=j)

    def window(self, s0: float, horizon: int, dt: float, yaw: float,
               speed: float | None = None, segment: int | None = None,
               limit: float | None = None) -> ReferenceWindow:
        """
        Sample the reference for k = 0..N from arc length ``s0`` at the planned speed.

        The states are one step ``dt`` apart in time; the headings are shifted by a multiple
        of 2 pi so that the first is within pi of the robot's ``yaw``. With ``speed`` (a
        current speed: ``PathFollower`` passes the reference's own), the reference is also one
        that can be driven from there: its
        speed over step k is at most ``speed + a (k + 1) dt`` (``a``, the planning share of
        ``max_linear_accel``), so a robot at rest is not handed a reference that left at
        cruise speed (which it could only chase, and which takes the QP hundreds of
        iterations to settle). Where the cap does not bind this is the planned window.
        ``segment``: the index of the segment holding ``s0``, when known (``Projection``).
        ``limit``: a speed limit (m/s) for this window: its speed is capped at it too, and it
        advances at the capped speed (0: the reference stands at ``s0``).
        """
        s0 = min(max(s0, 0.0), self.length)
        i = self._index(s0) if segment is None else segment
        t0 = float(self.time[i]) + (s0 - float(self.s[i])) * float(self._time_rate[i])
        k_dt, ramp = self._steps(horizon, dt)
        grid = self._grid
        use_grid = grid is not None and grid.serves(t0, horizon, dt)
        if use_grid:
            rows = grid.sample(t0, horizon)
            planned = rows[:-1, 3]
        else:
            s_k = np.interp(t0 + k_dt, self.time, self.s)
            idx, rows = self._rows(s_k)
            planned = rows[:-1, 3]
        if speed is not None and horizon > 0:
            cap = ramp + abs(speed)
            capped = planned.max() > cap[0] and (planned > cap).any()
        else:
            cap, capped = None, False
        if limit is not None and horizon > 0:
            cap = np.full(horizon, max(float(limit), 0.0)) if cap is None else \
                np.minimum(cap, max(float(limit), 0.0))
            # (The travel-time map advances at least at the floor: capped below it, too.)
            capped = bool((np.maximum(planned, self._cfg.min_approach_linear_velocity)
                           > cap).any())
        if not capped:
            if use_grid:
                return self._finish(rows, rows[:, 4], rows[:-1, 5:7], yaw)
            row = rows
        else:
            # Advance from s0 at the capped speed (floored as the travel-time map is), the
            # profile looked up where the reference is: a fixed point, iterated from the
            # profile of the uncapped window. Step k depends only on the steps before it, so
            # each pass settles at least one more: N + 1 passes settle any window, and most
            # settle in two (this branch runs only while speeding up after a stop).
            floor = self._cfg.min_approach_linear_velocity
            s_k = np.empty(horizon + 1)
            s_k[0] = s0
            previous = None
            for _ in range(horizon + 1):
                step = np.minimum(np.maximum(planned, floor), cap)
                np.add.accumulate(step * dt, out=s_k[1:])
                s_k[1:] += s0
                np.minimum(s_k, self.length, out=s_k)
                idx, row = self._rows(s_k)
                planned = row[:-1, 3]
                if previous is not None and np.abs(s_k - previous).max() <= 1e-9:
                    break
                previous = s_k.copy()
            np.minimum(planned, cap, out=planned)
        u_ref = np.empty((horizon, 2))
        if self._reversing:
            np.multiply(self.segment_direction[idx[:-1]], planned, out=u_ref[:, 0])
        else:
            u_ref[:, 0] = planned
        np.multiply(row[:-1, 4], planned, out=u_ref[:, 1])
        return self._finish(row, s_k, u_ref, yaw)

    def _finish(self, rows: FloatArray, s_k: FloatArray, u_ref: FloatArray,
                yaw: float) -> ReferenceWindow:
        """Align the headings to ``yaw``, stop the reference at the end, wrap it up."""
        h = rows[:, 2]
        h0 = float(h[0])
        h += yaw + wrap_angle(h0 - yaw) - h0
        if len(s_k) > 1 and s_k[-2] >= self.length:
            u_ref[s_k[:-1] >= self.length] = 0.0
        return ReferenceWindow(s=s_k, x_ref=rows[:, :3], u_ref=u_ref)

    def _steps(self, horizon: int, dt: float) -> tuple[FloatArray, FloatArray]:
        """Return k dt (k = 0..N) and the speed-up ramp a (k + 1) dt (k = 0..N-1), cached."""
        cache = self._steps_cache
        if cache[0] != horizon or cache[1] != dt:
            cache = (horizon, dt, dt * np.arange(horizon + 1),
                     self._accel * dt * np.arange(1, horizon + 1))
            self._steps_cache = cache
        return cache[2], cache[3]

    def _rows(self, s_k: FloatArray) -> tuple[IntArray, FloatArray]:
        """Segment index and interpolated (x, y, heading, speed, curvature) at each ``s_k``."""
        idx = self.s.searchsorted(s_k, 'right')
        idx -= 1                                  # >= 0: s_k >= 0 = s[0]
        np.minimum(idx, self._last_segment, out=idx)
        frac = (s_k - self.s[idx]) * self._inv_ds[idx]
        both = self._table[idx]                   # values at the segment start | increments
        row = both[:, 5:]
        row *= frac[:, None]
        row += both[:, :5]
        return idx, row


class _TimeGrid:
    """
    The planned reference sampled in time, for the configured horizon and step.

    Rows (x, y, heading, |v|, s, v_ref, w_ref) at t = j dt / sub, j = 0..J, so that a window
    is two strided slices and one interpolation: no search, no gather. ``sub`` samples per
    step, at least 4 and enough that consecutive samples are no farther apart than the
    path's own resolution, keep the linear interpolation as close to the path as its points.
    Windows that reach the path's end (within one sample of it) are not served: the exact
    search handles them. A path that would need more than ``MAX_ROWS`` samples gets no grid.
    """

    SUB = 4
    MAX_ROWS = 200_000

    def __init__(self, table: FloatArray, horizon: int, dt: float, sub: int,
                 t_end: float) -> None:
        self._table = table
        self._diff = np.diff(table, axis=0)
        self._horizon, self._dt, self._sub = horizon, dt, sub
        self._rate = sub / dt
        # The last start time whose window stays clear of the end's sample.
        self._t_last = t_end - horizon * dt - 2.0 * dt / sub

    @classmethod
    def build(cls, ref: 'PathReference', horizon: int, dt: float) -> '_TimeGrid | None':
        """Sample ``ref`` in time (None when that would take too many samples)."""
        t_end = float(ref.time[-1])
        fastest = float(np.max(ref.speed, initial=0.0))
        sub = max(cls.SUB, int(np.ceil(fastest * dt / ref.resolution)))
        n_path = int(np.ceil(t_end * sub / dt)) + 1
        if n_path > cls.MAX_ROWS:
            return None
        t = (dt / sub) * np.arange(n_path)
        s_j = np.interp(t, ref.time, ref.s)
        idx, row = ref._rows(s_j)
        speed = row[:, 3]
        table = np.empty((n_path, 7))
        table[:, :4] = row[:, :4]
        table[:, 4] = s_j
        table[:, 5] = ref.segment_direction[idx] * speed
        table[:, 6] = row[:, 4] * speed
        return cls(table, horizon, dt, sub, t_end)

    def serves(self, t0: float, horizon: int, dt: float) -> bool:
        """Whether this grid gives the window of ``horizon`` steps of ``dt`` from ``t0``."""
        return horizon == self._horizon and dt == self._dt and 0.0 <= t0 <= self._t_last

    def sample(self, t0: float, horizon: int) -> FloatArray:
        """Return the rows at t0 + k dt, k = 0..N (a new array)."""
        g = t0 * self._rate
        j = int(g)
        stop = j + self._sub * horizon + 1
        rows = self._diff[j:stop:self._sub] * (g - j)
        rows += self._table[j:stop:self._sub]
        return rows


def _segment_directions(seg: FloatArray, given_yaw: FloatArray | None,
                        allow_reversing: bool) -> FloatArray:
    """+1 where a segment is driven forwards, -1 where backwards."""
    n = len(seg)
    if not allow_reversing:
        return np.ones(n)
    tangent = np.arctan2(seg[:, 1], seg[:, 0])
    if given_yaw is not None:
        # The path says where the robot faces: backwards where it faces against the tangent.
        yaw = given_yaw[:-1] + 0.5 * wrap_angle(given_yaw[1:] - given_yaw[:-1])
        return np.where(np.cos(tangent - yaw) < 0.0, -1.0, 1.0)
    # No orientation: the first section is forwards, each cusp (a turn of more than 90 degrees
    # between consecutive segments) flips the direction.
    flips = np.einsum('ij,ij->i', seg[1:], seg[:-1]) < 0.0
    return np.concatenate(([1.0], np.where(np.cumsum(flips) % 2 == 1, -1.0, 1.0)))


def _limit_acceleration(s: FloatArray, v: FloatArray, accel: float, decel: float
                        ) -> FloatArray:
    """
    Limit a speed profile so that it speeds up at most at ``accel``, brakes at ``decel``.

    The backward pass (slow down in time for the stops ahead, at ``decel``), v_i^2 <= v_j^2 +
    2 d (s_j - s_i) for j >= i, and the forward pass (speed up from the stops, at ``accel``),
    are each one cumulative minimum.
    """
    two_a = 2.0 * accel
    two_d = 2.0 * decel
    v2 = v * v
    back = np.minimum.accumulate((v2 + two_d * s)[::-1])[::-1] - two_d * s
    # The forward pass starts after the first point: the robot may already be moving there.
    fwd = np.full(len(v), np.inf)
    fwd[1:] = np.minimum.accumulate((v2 - two_a * s)[1:]) + two_a * s[1:]
    return np.sqrt(np.maximum(np.minimum.reduce([v2, back, fwd]), 0.0))
