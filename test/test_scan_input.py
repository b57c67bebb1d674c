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
The controller's scan intake in process: where a scan's points go, and when it stops.

A scan is placed with the robot's pose at its stamp (odometry history) and the sensor's
mounting from TF, so an old scan of a moving robot lands where the world is.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from rclpy.time import Time
from sensor_msgs.msg import LaserScan

from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.collision import CollisionConfig
from mpc_follower.core.paths import straight_line
from mpc_follower.core.transforms import Transform, TransformBuffer
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.scan_input import (BLOCKED, CLEAR, INVALID_SCAN, LIMITED, NO_SCAN,
                                           SCAN_ERROR, ScanInput, STALE_SCAN)


class Log:
    """Collects what the intake logs."""

    def __init__(self) -> None:
        self.lines: list[str] = []

    def __getattr__(self, level: str) -> Any:
        return lambda text, **_: self.lines.append(f'{level}: {text}')


def scan(stamp_s: float, ahead: float, frame: str = 'laser', beams: int = 271) -> LaserScan:
    """Return a 270-degree scan that sees a point ``ahead`` m along its x-axis, else nothing."""
    increment = 1.5 * math.pi / (beams - 1)
    ranges = np.full(beams, math.inf)
    ranges[beams // 2] = ahead
    msg = LaserScan()
    msg.header.stamp = Time(nanoseconds=int(round(stamp_s * 1e9))).to_msg()
    msg.header.frame_id = frame
    msg.angle_min = -increment * (len(ranges) // 2)
    msg.angle_increment = increment
    msg.angle_max = msg.angle_min + increment * (len(ranges) - 1)
    msg.range_min, msg.range_max = 0.05, 10.0
    msg.ranges = [float(r) for r in ranges]
    return msg


def intake(mount: tuple[float, float, float] | None = (0.1, 0.0, 0.0)) -> ScanInput:
    """Return an intake with the laser mounted at ``mount`` on base_link (None: no TF)."""
    tf = TransformBuffer()
    if mount is not None:
        assert not tf.add('base_link', 'laser', 0.0, Transform.from_2d(*mount), static=True)
    return ScanInput(CollisionConfig(), Log(), tf)


def drive(inputs: ScanInput, speed: float = 1.0, until: float = 1.0) -> None:
    """Feed odometry of a robot driving along +x at ``speed`` from x = 0, every 20 ms."""
    for t in np.arange(0.0, until + 1e-9, 0.02):
        inputs.on_odom(float(t), np.array([speed * t, 0.0, 0.0]))


def follower(x: float = 0.0) -> PathFollower:
    """Return a follower on a 10 m line along +x that has had a tick at x (its progress)."""
    f = PathFollower(MpcConfig())
    f.set_path(straight_line(length=10.0, points=200))
    f.compute(np.array([x, 0.0, 0.0]))
    return f


def check(inputs: ScanInput, now: float, pose: Any, f: PathFollower | None = None,
          speed: float = 0.0, **settings: Any) -> Any:
    """Run the tick's check at ``now`` for the robot at ``pose``."""
    return inputs.check(now, np.asarray(pose, dtype=float), f or follower(), MpcConfig(),
                        NodeSettings(**settings), speed, 'odom', '')


def test_an_old_scan_of_a_moving_robot_lands_where_the_world_is():
    """At 1 m/s a 0.1 s old scan is placed with the pose at its stamp, not the latest one."""
    inputs = intake()
    drive(inputs, until=1.0)
    # The laser 0.1 m ahead of base saw a wall 1.0 m ahead at t = 0.9 (robot at x = 0.9).
    inputs.on_scan(scan(0.9, 1.0), Time(nanoseconds=1_000_000_000))
    points, coverage = inputs._odom_points(inputs.scan, 1.0, 'base_link')
    np.testing.assert_allclose(points, [[2.0, 0.0]], atol=1e-9)
    assert coverage.sensor_pose == (0.1, 0.0, 0.0)


def test_a_point_ahead_limits_then_blocks_and_a_clear_way_leaves_the_mpc_alone():
    """The speed limit shrinks as the robot nears a point; clear: no limit."""
    inputs = intake()
    drive(inputs, speed=0.0)
    inputs.on_scan(scan(1.0, math.inf), Time(nanoseconds=1_000_000_000))
    clear = check(inputs, 1.0, (0.0, 0.0, 0.0), speed=0.5)
    assert clear.status == CLEAR and clear.speed_limit is None
    limits = []
    for x in (0.35, 0.45, 0.5, 0.55):
        inputs = intake()
        for t in np.arange(0.0, 1.0 + 1e-9, 0.02):
            inputs.on_odom(float(t), np.array([x, 0.0, 0.0]))
        # A point at x = 0.8 (the laser is 0.1 m ahead of base).
        inputs.on_scan(scan(1.0, 0.7 - x), Time(nanoseconds=1_000_000_000))
        result = check(inputs, 1.0, (x, 0.0, 0.0), follower(x), speed=0.5)
        limits.append((result.status, result.speed_limit))
    assert [s for s, _ in limits[:3]] == [LIMITED] * 3, limits
    assert limits[0][1] > limits[1][1] > limits[2][1] > 0.0, limits
    assert limits[3][0] == BLOCKED and limits[3][1] < 1e-6, limits   # 0.25 m: the margin


def test_without_a_usable_scan_the_robot_stops_and_says_why():
    """No scan, a stale one, a malformed one, one in a frame TF does not know."""
    inputs = intake()
    drive(inputs, speed=0.0)
    assert check(inputs, 1.0, (0.0, 0.0, 0.0)).status == NO_SCAN
    assert 'use_collision_detection false' in check(inputs, 1.0, (0.0, 0.0, 0.0)).message
    assert check(inputs, 1.0, (0.0, 0.0, 0.0), use_collision_detection=False).speed_limit \
        is None
    inputs.on_scan(scan(1.0, 5.0), Time(nanoseconds=1_000_000_000))
    assert check(inputs, 1.5, (0.0, 0.0, 0.0)).status == CLEAR
    stale = check(inputs, 1.51, (0.0, 0.0, 0.0))
    assert stale.status == STALE_SCAN and stale.stop and 'scan_timeout 0.5 s' in stale.message

    bad = scan(1.0, 5.0)
    bad.angle_increment = 0.0
    inputs.on_scan(bad, Time(nanoseconds=1_100_000_000))
    refused = check(inputs, 1.1, (0.0, 0.0, 0.0))
    assert refused.status == INVALID_SCAN and 'angle_increment must not be 0' in refused.message
    assert any('malformed scan refused' in line for line in inputs._log.lines)
    wrong_length = scan(1.0, 5.0)
    wrong_length.angle_max = 1.0
    inputs.on_scan(wrong_length, Time(nanoseconds=1_100_000_000))
    assert check(inputs, 1.1, (0.0, 0.0, 0.0)).status == INVALID_SCAN
    inputs.on_scan(scan(1.0, 5.0), Time(nanoseconds=1_100_000_000))
    assert check(inputs, 1.1, (0.0, 0.0, 0.0)).status == CLEAR

    inputs.on_scan(scan(1.0, 5.0, frame='lidar'), Time(nanoseconds=1_100_000_000))
    unknown = check(inputs, 1.1, (0.0, 0.0, 0.0))
    assert unknown.status == SCAN_ERROR and "scan frame 'lidar'" in unknown.message
    # A scan stamped before the odometry kept cannot be placed either.
    late = intake()
    for t in np.arange(3.0, 4.0 + 1e-9, 0.02):
        late.on_odom(float(t), np.zeros(3))
    late.on_scan(scan(1.0, 5.0), Time(nanoseconds=4_000_000_000))
    placed = check(late, 4.0, (0.0, 0.0, 0.0))
    assert placed.status == SCAN_ERROR and 'no odometry pose at the scan stamp' in \
        placed.message
