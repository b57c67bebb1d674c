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
The controller's laser scan intake and its obstacle check: a speed limit for each tick.

``ScanInput`` takes ``sensor_msgs/LaserScan`` messages (``on_scan``: a malformed one is
refused with a throttled log and stops the robot until a valid one comes) and the odometry
poses (``on_odom``, a ``core.scan.PoseHistory``). At a tick, ``check`` turns the latest scan
into points: the sensor frame into the base frame with the mounting from TF (in 3-D, then on
the plane), into the odometry frame with the robot's pose at the scan's stamp (so a 0.1 s old
scan at 1 m/s is not 0.1 m off), into the path's frame (the MPC's) through TF when that is
another one. Then ``core.collision.CollisionChecker`` sweeps the footprint along the last
tick's predicted poses and the path beyond them out to the stopping distance, and returns the
speed limit (None: the way is clear) or why the robot must stop (no scan yet, a stale or
malformed scan, a scan that cannot be placed). The rules are in ``docs/obstacles.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rclpy.time import Time

from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.collision import (CollisionChecker, CollisionConfig, CollisionResult,
                                         reaction_time, ScanCoverage, stopping_distance)
from mpc_follower.core.scan import (check_scan_geometry, PoseHistory, scan_points,
                                    transform_points)
from mpc_follower.core.transforms import TransformBuffer
from mpc_follower.nodes.controller_inputs import stamp_nanoseconds
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.scan_conversions import scan_ranges

FloatArray = NDArray[np.float64]

REFUSAL_LOG_PERIOD = 1.0     # s: a refused scan or costmap is logged at most this often
DEFAULT_SCAN_PERIOD = 0.1    # s: the scan period assumed until two scans have come
HISTORY_S = 2.0              # s of odometry kept to place scans
HISTORY_TOLERANCE = 0.1      # s a scan's stamp may lie beyond the odometry history

# collision_status values (diagnostics)
DISABLED = 'disabled'        # use_collision_detection is false
CLEAR = 'clear'              # nothing on the checked way: the MPC is unchanged
LIMITED = 'limited'          # a point on the way: the speed is limited
BLOCKED = 'blocked'          # the limit is ~0: stopped
NO_SCAN = 'no_scan'          # no scan has come yet: stopped
STALE_SCAN = 'stale_scan'    # the latest scan is older than scan_timeout: stopped
INVALID_SCAN = 'invalid_scan'  # the latest scan was malformed: stopped
SCAN_ERROR = 'scan_error'    # the scan cannot be placed (TF, odometry at its stamp): stopped
# The costmap's (nodes/costmap_input.py), as the scan's.
NO_COSTMAP = 'no_costmap'
STALE_COSTMAP = 'stale_costmap'
INVALID_COSTMAP = 'invalid_costmap'
COSTMAP_ERROR = 'costmap_error'
STOPPING = (NO_SCAN, STALE_SCAN, INVALID_SCAN, SCAN_ERROR, NO_COSTMAP, STALE_COSTMAP,
            INVALID_COSTMAP, COSTMAP_ERROR)


@dataclass(frozen=True)
class Scan:
    """A scan taken in: its ranges and geometry, its frame, stamp and arrival."""

    ranges: FloatArray
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    frame_id: str
    stamp: float | None     # header.stamp (s); None when unset
    received: float         # node clock (s)


@dataclass(frozen=True)
class ScanCheck:
    """One tick's obstacle check: stop, limit or leave the MPC alone, and why."""

    status: str                         # one of the collision_status values above
    message: str = ''                   # why the robot stops ('' when it may drive)
    speed_limit: float | None = None    # the bound on |v| for compute (None: none)
    result: CollisionResult | None = None
    source: str = 'scan'                # the obstacle source checked: 'scan' or 'costmap'

    @property
    def stop(self) -> bool:
        """Whether the robot must stop without asking the follower (no usable scan)."""
        return self.status in STOPPING


def tighter(checks: list[ScanCheck]) -> ScanCheck:
    """Return the check that binds: the first that stops, else the least speed limit."""
    stopping = [c for c in checks if c.stop]
    if stopping:
        return stopping[0]
    return min(checks, key=lambda c: math.inf if c.speed_limit is None else c.speed_limit)


class SensorIntake:
    """
    What the scan's and the costmap's intakes share.

    Why the latest message was refused (logged at most every ``REFUSAL_LOG_PERIOD`` s), and
    the period between the stamps of the last two.
    """

    def __init__(self, logger: Any, what: str, period: float) -> None:
        self._log = logger
        self._what = what
        self.invalid = ''          # why the latest message was refused ('' = none)
        self.period = period       # s between the last two messages' stamps
        self._last_refusal = -math.inf

    def refuse(self, why: str, t: float) -> None:
        """Refuse the latest message for ``why`` at ``t`` (s, node clock), until a good one."""
        self.invalid = why
        if t - self._last_refusal >= REFUSAL_LOG_PERIOD or t < self._last_refusal:
            self._last_refusal = t
            self._log.error(f'{why}: stopping until a valid {self._what} arrives')

    def accept(self, stamp: float | None, previous: float | None) -> None:
        """Take a good message stamped ``stamp`` after one stamped ``previous`` (s or None)."""
        if self.invalid:
            self._log.info(f'a valid {self._what} again', throttle_duration_sec=1.0)
            self.invalid = ''
        if previous is not None and stamp is not None and stamp > previous:
            self.period = stamp - previous


class ScanInput(SensorIntake):
    """The latest laser scan, the odometry history to place it, and the obstacle check."""

    def __init__(self, config: CollisionConfig, logger: Any,
                 tf: TransformBuffer | None = None, tf_missing: str = '') -> None:
        super().__init__(logger, 'scan', DEFAULT_SCAN_PERIOD)
        self.checker = CollisionChecker(config)
        self.tf = tf
        self.tf_missing = tf_missing
        self.history = PoseHistory(HISTORY_S, HISTORY_TOLERANCE)
        self.scan: Scan | None = None
        self._points: tuple[Scan, FloatArray, ScanCoverage] | None = None  # odom-frame cache

    @property
    def config(self) -> CollisionConfig:
        """Return the robot's shape and margin in use."""
        return self.checker.config

    def set_config(self, config: CollisionConfig) -> None:
        """Check with a new shape or margin from the next tick on."""
        if config != self.checker.config:
            self.checker = CollisionChecker(config)

    # ------------------------------------------------------------------ messages

    def on_odom(self, t: float, pose: FloatArray) -> None:
        """Record odometry's pose (odometry frame) at ``t`` (s, its stamp or arrival)."""
        self.history.add(t, pose)

    def on_scan(self, msg: Any, now: Time) -> None:
        """Keep ``msg`` as the latest scan, or refuse it (malformed) and stop until a good one."""
        ranges = scan_ranges(msg)
        try:
            check_scan_geometry(len(ranges), float(msg.angle_min), float(msg.angle_increment),
                                float(msg.range_min), float(msg.range_max),
                                float(msg.angle_max))
        except ValueError as exc:
            self.refuse(f'malformed scan refused: {exc}', now.nanoseconds * 1e-9)
            return
        stamp_ns = stamp_nanoseconds(msg.header.stamp)
        stamp = None if stamp_ns is None else stamp_ns * 1e-9
        self.accept(stamp, self.scan.stamp if self.scan is not None else None)
        self.scan = Scan(ranges, float(msg.angle_min), float(msg.angle_increment),
                         float(msg.range_min), float(msg.range_max), msg.header.frame_id,
                         stamp, now.nanoseconds * 1e-9)

    # ------------------------------------------------------------------ tick

    def check(self, now_s: float, pose: FloatArray, follower: PathFollower, cfg: MpcConfig,
              settings: NodeSettings, speed: float, odom_frame: str,
              path_frame: str) -> ScanCheck:
        """
        Return this tick's check for the robot at ``pose`` (path frame) driving at ``speed``.

        ``follower.predicted`` (the last tick's plan) and ``follower.reference_ahead`` give
        the way; the scan's points come into ``path_frame`` from ``odom_frame`` through TF.
        """
        if not settings.use_collision_detection:
            return ScanCheck(DISABLED)
        scan = self.scan
        if self.invalid:
            return ScanCheck(INVALID_SCAN, self.invalid)
        if scan is None:
            return ScanCheck(NO_SCAN, 'waiting for a first scan on the scan topic (set '
                             'use_collision_detection false on a robot without a laser)')
        age = now_s - scan.received
        if not 0.0 <= age <= settings.scan_timeout:
            why = 'received after the node clock time (the clock jumped back)' if age < 0 \
                else f'{age:.2f} s old (scan_timeout {settings.scan_timeout:g} s)'
            return ScanCheck(STALE_SCAN, f'the latest scan is {why}')
        try:
            points, coverage = self._odom_points(scan, now_s, settings.robot_base_frame)
            points = self._into_path_frame(points, odom_frame, path_frame, now_s)
        except LookupError as exc:
            return ScanCheck(SCAN_ERROR, f'cannot place the scan: {exc}')
        period = min(self.period, settings.scan_timeout)
        way, ahead = way_ahead(pose, follower, cfg, speed, period, self.config)
        result = self.checker.check(
            points, way, ahead, speed=speed, max_linear_accel=cfg.max_linear_accel,
            scan_period=period, tick_period=cfg.dt,
            extra_delay=cfg.input_delay + max(cfg.time_constants), coverage=coverage)
        if result.clear:
            return ScanCheck(CLEAR, result=result)
        return ScanCheck(BLOCKED if result.blocked else LIMITED,
                         speed_limit=result.allowed_speed, result=result)

    def age(self, now_s: float) -> float | None:
        """Return how long ago the latest scan came (node clock, s; None: none yet)."""
        return None if self.scan is None else now_s - self.scan.received

    def _odom_points(self, scan: Scan, now_s: float,
                     base_frame: str) -> tuple[FloatArray, ScanCoverage]:
        """Return the scan's points in the odometry frame and its coverage (cached per scan)."""
        cached = self._points
        if cached is not None and cached[0] is scan:
            return cached[1], cached[2]
        mount = self._mounting(scan.frame_id, base_frame)
        local = scan_points(scan.ranges, scan.angle_min, scan.angle_increment,
                            scan.range_min, scan.range_max)
        in_base = local if mount is None else mount.apply_2d(local)
        sensor = (0.0, 0.0, 0.0) if mount is None else mount.to_2d()
        if not math.isfinite(sensor[2]):
            raise LookupError(f"the scan frame '{scan.frame_id}' has no heading on the plane "
                              '(its x-axis points up or down)')
        t = scan.stamp if scan.stamp is not None else now_s
        robot = self.history.at(t)
        if robot is None:
            raise LookupError(f'no odometry pose at the scan stamp {t:.3f} s (odometry kept '
                              f'covers the last {HISTORY_S:g} s, to within '
                              f'{HISTORY_TOLERANCE:g} s)')
        points = transform_points(in_base, robot)
        coverage = ScanCoverage.from_scan(scan.angle_min, scan.angle_increment,
                                          len(scan.ranges), sensor)
        self._points = (scan, points, coverage)
        return points, coverage

    def _mounting(self, scan_frame: str, base_frame: str) -> Any:
        """Return the transform base <- scan frame (None: the same frame)."""
        frame = scan_frame.lstrip('/')
        base = base_frame.lstrip('/')
        if not frame or frame == base:
            return None
        if self.tf is None:
            raise LookupError(f"the scan is in '{frame}', not the base frame '{base}', and "
                              f'there is no TF ({self.tf_missing})')
        result = self.tf.lookup(base, frame)
        if not result.ok:
            raise LookupError(f"no transform from the scan frame '{frame}' to the base frame "
                              f"'{base}' (robot_base_frame): {result.error}")
        return result.transform

    def _into_path_frame(self, points: FloatArray, odom_frame: str, path_frame: str,
                         now_s: float) -> FloatArray:
        """Return odometry-frame points in the path's frame (TF when the frames differ)."""
        path, odom = path_frame.lstrip('/'), odom_frame.lstrip('/')
        if not path or path == odom or self.tf is None or not odom:
            return points
        result = self.tf.lookup(path, odom, now=now_s)
        if not result.ok:
            raise LookupError(result.error)
        return result.transform.apply_2d(points) if len(points) else points


def way_ahead(pose: FloatArray, follower: PathFollower, cfg: MpcConfig, speed: float,
              period: float, config: CollisionConfig) -> tuple[FloatArray, FloatArray | None]:
    """
    Return the way to check (the predicted poses from the robot on) and the path beyond.

    The path is taken out to the stopping distance (from ``speed``, with the reaction time of
    an obstacle source of ``period``) past the plan's end; None when there is none. Without a
    plan (the first tick, or stopped) a unicycle sets off along its heading.
    """
    t_react = reaction_time(period, cfg.dt, cfg.input_delay + max(cfg.time_constants))
    reach = abs(speed) + cfg.max_linear_accel * cfg.dt
    stop = stopping_distance(reach, t_react, cfg.max_linear_accel)
    way = _predicted_way(pose, follower.predicted)
    arc = float(np.hypot(*np.diff(way[:, :2], axis=0).T).sum()) if len(way) > 1 else 0.0
    ahead = _from_nearest(pose, follower.reference_ahead(arc + stop + config.radius))
    if len(way) == 1:
        way, ahead = _heading_way(way[0], ahead, stop + config.inflation), ahead[:0]
    return way, ahead if len(ahead) else None


def _from_nearest(pose: FloatArray, poses: FloatArray) -> FloatArray:
    """Return ``poses`` (K, 3) from the one nearest the robot's position on (all if K = 0)."""
    if not len(poses):
        return poses
    p = np.asarray(pose, dtype=float).reshape(3)
    return poses[int(np.argmin(np.hypot(poses[:, 0] - p[0], poses[:, 1] - p[1]))):]


def _heading_way(pose: FloatArray, ahead: FloatArray, length: float) -> FloatArray:
    """
    Return the way (2, 3) of a robot without a plan: ``length`` m straight along its heading.

    Backwards when the path ahead goes backwards (a reversing section); a unicycle's first
    motion is along its heading, whatever the path does further on (the next tick checks
    the plan). Turning in place sweeps a disc's own circle.
    """
    c, s = math.cos(float(pose[2])), math.sin(float(pose[2]))
    sign = 1.0
    if len(ahead) > 1:
        step = ahead[-1, :2] - ahead[0, :2]
        sign = -1.0 if step[0] * c + step[1] * s < 0.0 else 1.0
    end = pose + np.array([sign * length * c, sign * length * s, 0.0])
    return np.stack([pose, end])


def _predicted_way(pose: FloatArray, predicted: FloatArray) -> FloatArray:
    """
    Return the way the robot is going: its pose now, then the last tick's plan ahead of it.

    The plan's poses up to the one nearest the robot are behind it (a tick has passed) and
    are left out; no plan (stopped): the pose alone, the path continues the way.
    """
    pose = np.asarray(pose, dtype=float).reshape(1, 3)
    plan = np.asarray(predicted, dtype=float).reshape(-1, 3)
    if not len(plan) or not np.all(np.isfinite(plan)):
        return pose
    return np.concatenate([pose, _from_nearest(pose, plan)[1:]])
