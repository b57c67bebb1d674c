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
Never drive into what the robot can see: a speed limit from the obstacles and the way ahead.

Each tick the footprint is swept along the way the robot is going: the MPC's predicted poses,
then the reference poses beyond the horizon out to the full stopping distance (braking at
``max_linear_accel`` from the speed the robot can reach by the next tick, plus the reaction
time: one scan period, one tick and an optional extra delay). ``free_distance`` is the arc
length from the robot to the first place where the footprint, inflated by
``collision_margin``, touches an obstacle point; the allowed speed is the largest v with
``v * t_react + v^2 / (2 a) <= free_distance``, so the robot can always come to rest before it
comes within ``collision_margin`` of a point. A way that is clear gives an unlimited speed.

The obstacle points come from sources (``obstacles``: the scan's points, the unseen area, any
``ObstacleSource``); the sweep's geometry, disc and polygon, is ``sweep``'s; the footprint and
the scan's coverage are configured in ``collision_config`` (both re-exported here).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision_config import CollisionConfig, ScanCoverage
from mpc_follower.core.obstacles import ObstacleSource, ScanPoints, UnseenArea
from mpc_follower.core.sweep import build_way, disc_contact, PolygonSweep, Way

__all__ = ['allowed_speed', 'BLOCKED_SPEED', 'CollisionChecker', 'CollisionConfig',
           'CollisionResult', 'HORIZON', 'reaction_time', 'REFERENCE', 'ScanCoverage',
           'stopping_distance']

FloatArray = NDArray[np.float64]

HORIZON = 'horizon'
REFERENCE = 'reference'
# The allowed speed counts as zero (blocked) below this (m/s).
BLOCKED_SPEED = 1e-3


@dataclass(frozen=True)
class CollisionResult:
    """One tick's collision check along the way ahead."""

    allowed_speed: float        # largest |v| that can stop before the margin (m/s; inf: clear)
    blocked: bool               # allowed_speed ~ 0 (below BLOCKED_SPEED)
    free_distance: float        # arc length to the first contact (m; inf: none found)
    clearance: float            # from the footprint now to the nearest obstacle point (m)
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
    ok = math.isfinite(scan_period) and math.isfinite(tick_period) and \
        math.isfinite(extra_delay) and scan_period >= 0.0 and tick_period >= 0.0 and \
        extra_delay >= 0.0
    if not ok:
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
    """Checks the way ahead against obstacle points (keeps the unseen-area grid between ticks)."""

    def __init__(self, config: CollisionConfig | None = None) -> None:
        """Check with ``config`` (the defaults: a 0.2 m disc, 0.05 m margin)."""
        self.config = config or CollisionConfig()
        self._sweep = None if self.config.polygon is None else PolygonSweep(self.config)
        self._unseen = UnseenArea(self.config)

    def check(self, points: ArrayLike, predicted: ArrayLike, reference: ArrayLike | None = None,
              *, speed: float, max_linear_accel: float, scan_period: float,
              tick_period: float, extra_delay: float = 0.0,
              coverage: ScanCoverage | None = None) -> CollisionResult:
        """
        Check the way ahead against a scan and return the speed limit.

        ``points`` (K, 2): finite scan points in the odometry frame. ``coverage``: what the
        scan sees (see ScanCoverage); None checks the scan points only. The rest as
        ``check_sources``, of which this is the scan's case: its points, then (with
        ``unseen_is_obstacle`` and a coverage short of all around) the unseen area.
        """
        sources: list[ObstacleSource] = [ScanPoints(points)]
        if coverage is not None and self.config.unseen_is_obstacle and not coverage.full:
            sources.append(self._unseen.of(coverage))
        return self.check_sources(sources, predicted, reference, speed=speed,
                                  max_linear_accel=max_linear_accel, scan_period=scan_period,
                                  tick_period=tick_period, extra_delay=extra_delay)

    def check_sources(self, sources: Sequence[ObstacleSource], predicted: ArrayLike,
                      reference: ArrayLike | None = None, *, speed: float,
                      max_linear_accel: float, scan_period: float, tick_period: float,
                      extra_delay: float = 0.0) -> CollisionResult:
        """
        Check the way ahead against every source's points and return the speed limit.

        ``predicted`` (N+1, 3): the MPC's predicted poses, the first one the robot's pose now
        (a single pose when there is no prediction). ``reference`` (M, 3): the path ahead of
        the robot in the order of travel, from about the robot's projection on it; the poses
        beyond the horizon's arc length continue the way out to the stopping distance.
        ``speed``: the robot's current v (m/s, its sign does not matter: the way follows the
        poses, which go backwards when reversing). ``scan_period``: the obstacle data's
        period (s), part of the reaction time. The first contact over all sources counts
        (of equal ones, the earlier source's); the clearance is over the sources that are
        not unseen area.
        """
        if not (math.isfinite(max_linear_accel) and max_linear_accel > 0.0):
            raise ValueError(f'max_linear_accel: must be > 0, got {max_linear_accel!r}')
        if not math.isfinite(speed):
            raise ValueError(f'speed: must be finite, got {speed!r}')
        cfg = self.config
        t_react = reaction_time(scan_period, tick_period, extra_delay)
        reach = abs(speed) + max_linear_accel * tick_period
        length = stopping_distance(reach, t_react, max_linear_accel)
        poses, s_way, n_pred, j0 = build_way(predicted, reference, length)
        # The geometry is worked out about the robot's position (small coordinates).
        origin = poses[0, :2]
        yaw0 = float(poses[0, 2])
        way = Way(poses.T[:2] - origin[:, None], poses[:, 2], s_way)
        radius = float(s_way[-1]) + cfg.radius + cfg.inflation
        clearance = math.inf
        s_free, step, first, hit = math.inf, -1, None, -1
        for source in sources:
            obs = source.about(origin, yaw0, radius)
            if not obs.unseen:
                clearance = min(clearance, self._clearance(obs.q, obs.p2, yaw0))
            s, step_s, hit_s = self._contact(way, obs.q, obs.p2)
            if obs.cell > 0.0:
                s = max(s - obs.cell, 0.0)      # the points stand for an area: a cell nearer
            if hit_s >= 0 and (first is None or s < s_free):
                s_free, step, first, hit = s, step_s, obs, hit_s
        stop = stopping_distance(speed, t_react, max_linear_accel)
        if first is None:
            return CollisionResult(math.inf, False, math.inf, clearance, -1, '', False, None,
                                   stop, float(s_way[-1]))
        v = allowed_speed(s_free, t_react, max_linear_accel)
        source = HORIZON if step < n_pred else REFERENCE
        index = step if step < n_pred else j0 + step - n_pred
        return CollisionResult(v, v < BLOCKED_SPEED, s_free, clearance, index, source,
                               first.unseen, first.point(hit, origin), stop,
                               float(s_way[-1]))

    def _contact(self, way: Way, q: FloatArray, p2: FloatArray) -> tuple[float, int, int]:
        """Return (free distance, way pose ending that step, point index) or (inf, -1, -1)."""
        if not q.shape[1]:
            return math.inf, -1, -1
        if self._sweep is None:
            return disc_contact(way, q, p2,
                                self.config.robot_radius + self.config.collision_margin)
        return self._sweep.contact(way, q, p2)

    def _clearance(self, q: FloatArray, p2: FloatArray, yaw: float) -> float:
        """Distance from the footprint to the nearest point (q (2, K) about the robot, |q|^2)."""
        if not len(p2):
            return math.inf
        if self._sweep is None:
            return max(math.sqrt(float(p2.min())) - self.config.robot_radius, 0.0)
        polygon = self._sweep.polygon
        # A lower bound of each point's distance: the largest of its distances beyond the
        # edges' lines and its centre distance less the circumradius; only the points whose
        # bound is at most the distance of the point with the least bound can be the nearest.
        c, s = math.cos(yaw), math.sin(yaw)
        local = q.T.copy() @ np.array([[c, -s], [s, c]])    # the base frame
        low = (local @ polygon.normals.T - polygon.offsets).max(axis=1)
        np.maximum(low, np.sqrt(p2) - self.config.radius, out=low)
        bound = float(polygon.distance(local[int(low.argmin())])[0])
        return float(polygon.distance(local[low <= bound + 1e-9]).min())
