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
Drive a short excitation run for ``identify`` (node ``excite``, console script ``excite``).

It drives the plan of ``core.excitation.excitation_plan``: forward steps 0 -> v/2 -> v -> 0,
the same backwards (the robot comes back), a staircase of small speeds forward and back (3 to
30 % of ``max_linear_vel``: they reveal a deadband), then turns in place +w/2, +w, 0, -w,
-w/2 and the same small staircase turning, with rests between, ``step_duration`` s a step
(half that a small one). The top speed is lowered so that one pass stays within half of
``area_radius``.

Topics: publishes ``cmd_vel`` (geometry_msgs/Twist; TwistStamped with
``enable_stamped_cmd_vel``) at ``rate`` Hz; subscribes ``odom`` (nav_msgs/Odometry) and,
when a scanner publishes it, ``scan`` (sensor_msgs/LaserScan, best effort).

Safety: it does not move before odometry came. It stops (zero command, exit 0) on SIGINT /
SIGTERM, when odometry is older than ``odom_timeout`` s (the run is aborted, logged as an
error), and at the end of the plan. Every tick it predicts the pose one stopping distance
ahead with the new command (``stop_latency`` s of travel, plus braking at
``max_linear_accel`` when set); if that pose leaves the circle of ``area_radius`` around the
start pose, the segment is skipped: a zero command for the rest of it, and the plan goes on
with the next segment, which is checked the same way (the backward steps come back towards
the start). A scan point within ``min_clearance`` plus the stopping distance ahead (within
+-``scan_half_angle`` of the direction of driving, scanner assumed aligned with the base)
skips the segment the same way. This is a simple check: a later issue adds a full collision
check in core.

Another publisher on ``cmd_vel`` (a controller left running, a teleop): before it drives,
excite looks up the topic's publishers (``get_publishers_info_by_topic``) and refuses to start
while any other than itself is there, naming it (an error every 2 s; it starts once that
publisher is gone). One that appears during the run stops it (zero command, the run is
aborted). Two senders would make the run tell nothing about the base.

Timing: the plan runs on the steady clock, or with ``use_sim_time`` on the simulated one (in a
simulator the steps last their durations of simulated time, whatever its speed; each command
is stamped with the tick's time, so a ``sim`` in ``lockstep`` at ``1 / rate`` holds its clock
for each one and the run goes as fast as the machine). The age of the odometry is always
measured on the steady clock (a stalled /clock cannot hide stale odometry). When it ends, it
prints how to record and identify: run ``recorder`` alongside, then ``identify BAG``.

Its parameters, ``--help`` and ``main`` (no rclpy): the console script's module ``excite``.
"""

from __future__ import annotations

import math
import time
from typing import Any, Optional

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import LaserScan

from mpc_follower.conversions import cmd_to_twist, cmd_to_twist_stamped, odometry_to_pose
from mpc_follower.core.excitation import (blocked_by_scan, excitation_plan, leaves_area,
                                          plan_command, plan_duration, plan_segment,
                                          stopping_distance)
from mpc_follower.nodes.excite import HINT, PARAMETERS
from mpc_follower.nodes.parameters import float_overrides

STOP_TICKS = 5          # zero commands sent before the node ends on its own
CMD_DEPTH = 1000        # the cmd_vel publisher's history (see the publisher)


# What rmw reports for an endpoint whose node's name has not been discovered yet (DDS finds
# the endpoint before the node's name, which comes on ROS's own discovery topic).
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


def _node_name(namespace: str, name: str) -> str:
    """Return a publisher's node's full name, or say that it is not known yet."""
    if name == _UNKNOWN_NODE:
        return 'a node not discovered yet'
    return f'{namespace.rstrip("/")}/{name}'


class ExciteNode(Node):
    """ROS adapter of the excitation plan: odom (and scan) in, cmd_vel out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('excite', **kwargs)
        float_overrides(self, {name: default for name, default, _ in PARAMETERS})
        for name, default, text in PARAMETERS:
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        for name in ('rate', 'odom_timeout'):
            if not math.isfinite(p[name]) or p[name] <= 0.0:
                raise ValueError(f'{name}: must be finite and > 0, got {p[name]!r}')
        for name in ('max_linear_accel', 'max_angular_accel', 'min_clearance',
                     'stop_latency', 'scan_half_angle'):
            if not math.isfinite(p[name]) or p[name] < 0.0:
                raise ValueError(f'{name}: must be finite and >= 0, got {p[name]!r}')
        self._linear_accel: Optional[float] = p['max_linear_accel'] or None
        self._angular_accel: Optional[float] = p['max_angular_accel'] or None
        self._plan = excitation_plan(p['max_linear_vel'], p['max_angular_vel'],
                                     p['step_duration'], p['rest_duration'],
                                     p['area_radius'], self._linear_accel)
        self._p = p
        self._dt = 1.0 / p['rate']
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        # The plan's clock: simulated with use_sim_time (its timer waits for /clock).
        self._plan_clock = self.get_clock() if self.get_parameter('use_sim_time').value \
            else self._steady
        self._stamped = bool(p['enable_stamped_cmd_vel'])
        # Every command is the experiment's input: 1,000 deep (the whole plan at 20 Hz), so
        # that a recorder slow to acknowledge still gets each one (a subscriber keeps only as
        # many as its own depth). At 10, a recorder beside two CPU hogs lost enough of a
        # lockstep run's commands that identify could not tell the linear axis.
        self._cmd_pub = self.create_publisher(
            TwistStamped if self._stamped else Twist, 'cmd_vel', CMD_DEPTH)
        self.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.create_subscription(LaserScan, 'scan', self._on_scan, qos_profile_sensor_data)
        self._pose = None
        self._odom_time: Optional[float] = None   # steady s
        self._scan: Optional[LaserScan] = None
        self._start_pose = None
        self._start_time: Optional[float] = None   # s on the plan's clock
        self._segment: Optional[int] = None
        self._skipped: set[int] = set()
        self._cmd = (0.0, 0.0)
        self._stop_ticks: Optional[int] = None
        self.outcome: Optional[str] = None
        self.create_timer(self._dt, self._on_timer, clock=self._plan_clock)
        self.get_logger().info(
            f'excitation plan: {len(self._plan)} segments, {plan_duration(self._plan):.1f} s, '
            f'area radius {p["area_radius"]:g} m; waiting for odometry on '
            f'{self.resolve_topic_name("odom")}\n{HINT}')

    def _now(self) -> float:
        """Return the steady time (s): the odometry's age is measured on it."""
        return time.monotonic()

    def _plan_now(self) -> float:
        """Return the time of the plan's clock (s): steady, or simulated with use_sim_time."""
        return self._plan_clock.now().nanoseconds * 1e-9

    def _on_odom(self, msg: Odometry) -> None:
        pose = odometry_to_pose(msg)
        if all(math.isfinite(c) for c in pose):
            self._pose = pose
            self._odom_time = self._now()
        else:
            self.get_logger().warning('ignoring odometry with a non-finite pose',
                                      throttle_duration_sec=1.0)

    def _on_scan(self, msg: LaserScan) -> None:
        self._scan = msg

    def other_publishers(self) -> list[str]:
        """Return the nodes (full names) other than this one publishing on cmd_vel."""
        topic = self.resolve_topic_name('cmd_vel')
        mine = (self.get_name(), self.get_namespace())
        return sorted({_node_name(info.node_namespace, info.node_name)
                       for info in self.get_publishers_info_by_topic(topic)
                       if (info.node_name, info.node_namespace) != mine})

    def wait_for_acked(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s until every subscriber acknowledged what was published."""
        return self._cmd_pub.wait_for_all_acked(Duration(seconds=timeout))

    def publish(self, v: float, w: float) -> None:
        """Publish one command (stamped with the node's clock: simulated with use_sim_time)."""
        self._cmd = (v, w)
        if self._stamped:
            self._cmd_pub.publish(cmd_to_twist_stamped(
                v, w, self.get_clock().now(), self._p['cmd_frame_id']))
        else:
            self._cmd_pub.publish(cmd_to_twist(v, w))

    def stop(self, outcome: str) -> None:
        """Send zero commands for a few ticks, then end (``outcome`` is what happened)."""
        if self.outcome is None:
            self.outcome = outcome
        self._stop_ticks = STOP_TICKS
        self.publish(0.0, 0.0)

    def _blocked(self, v: float) -> bool:
        scan = self._scan
        if scan is None:
            return False
        clearance = self._p['min_clearance'] + stopping_distance(
            v, self._p['stop_latency'], self._linear_accel)
        return blocked_by_scan(scan.ranges, scan.angle_min, scan.angle_increment,
                               scan.range_min, scan.range_max, v, clearance,
                               self._p['scan_half_angle'])

    def _on_timer(self) -> None:
        if self._stop_ticks is not None:
            self.publish(0.0, 0.0)
            self._stop_ticks -= 1
            if self._stop_ticks <= 0:
                self.get_logger().info(f'excite ended ({self.outcome}): zero command sent\n'
                                       f'{HINT}')
                self.context.try_shutdown()
            return
        now = self._now()
        others = self.other_publishers()
        if others and self._start_time is None:
            self.get_logger().error(
                f'another publisher on {self.resolve_topic_name("cmd_vel")}: '
                f'{", ".join(others)}; not driving while it is there (stop it: a controller '
                'left running?)', throttle_duration_sec=2.0)
            return
        if others:
            self.get_logger().error(
                f'another publisher on {self.resolve_topic_name("cmd_vel")} appeared: '
                f'{", ".join(others)}; stopping, the run is aborted')
            self.stop('another publisher')
            return
        if self._start_time is None:
            if self._odom_time is None or now - self._odom_time > self._p['odom_timeout']:
                self.get_logger().info('waiting for odometry before moving',
                                       throttle_duration_sec=2.0)
                return
            self._start_time, self._start_pose = self._plan_now(), self._pose
            self.get_logger().info(f'odometry came: starting at pose ({self._pose[0]:.3f}, '
                                   f'{self._pose[1]:.3f}, {self._pose[2]:.3f})')
        if now - self._odom_time > self._p['odom_timeout']:
            self.get_logger().error(
                f'no odometry for {now - self._odom_time:.2f} s (> odom_timeout '
                f'{self._p["odom_timeout"]:g} s): stopping, the run is aborted')
            self.stop('stale odometry')
            return
        t = self._plan_now() - self._start_time
        index = plan_segment(self._plan, t)
        if index is None:
            self.get_logger().info('plan done')
            self.stop('plan done')
            return
        if index != self._segment:
            self._segment = index
            seg = self._plan[index]
            self.get_logger().info(f'segment {index + 1}/{len(self._plan)}: {seg.label} for '
                                   f'{seg.duration:g} s')
        if index in self._skipped:
            v, w = plan_command([], t, self._cmd, self._dt, self._linear_accel,
                                self._angular_accel)
        else:
            v, w = plan_command(self._plan, t, self._cmd, self._dt, self._linear_accel,
                                self._angular_accel)
            why = None
            if leaves_area(self._pose, self._start_pose, v, w, self._p['area_radius'],
                           self._p['stop_latency'], self._linear_accel):
                why = f'would leave the area of radius {self._p["area_radius"]:g} m'
            elif self._blocked(v):
                why = 'a scan point is within the clearance ahead'
            if why is not None:
                self.get_logger().warning(
                    f'segment {index + 1} ({self._plan[index].label}) {why}: stopping, '
                    'skipping the rest of the segment')
                self._skipped.add(index)
                v, w = 0.0, 0.0
        self.publish(v, w)
