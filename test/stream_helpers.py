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
Helpers of the tests on what a robot's stack sends (TF, replans, long paths, bad odometry).

The controller runs with ``enable_stamped_cmd_vel``, so each command carries its tick's time
(simulated time with the sim's ``/clock``): reaction bounds are asserted in that time or in
the order of events, never in wall-clock durations.
"""

from __future__ import annotations

from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
import numpy as np
from numpy.typing import ArrayLike
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mpc_follower import conversions
from mpc_follower.core import MpcConfig

WAIT = 60.0              # s: generous deadline of every wait (the machine is loaded)
FREQ = 20.0              # Hz: controller_frequency of these tests
TICK = 1.0 / FREQ
EPS = 1e-6

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMANDS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE)


def controller_params(**overrides: Any) -> dict[str, Any]:
    """Return the controller parameters of these tests: stamped commands on sim time."""
    params = {'controller_frequency': FREQ, 'desired_linear_vel': 0.4, 'max_linear_vel': 0.5,
              'enable_stamped_cmd_vel': True, 'use_sim_time': True, 'odom_timeout': 0.5,
              'use_collision_detection': False}
    params.update(overrides)
    return params


def sim_params(**overrides: Any) -> dict[str, Any]:
    """Return the sim's parameters: /clock at real time, stamped cmd_vel."""
    params = {'rate': 50.0, 'publish_clock': True, 'cmd_vel_stamped': True}
    params.update(overrides)
    return params


def stamp_s(msg: Any) -> float:
    """Return a message's header stamp in seconds."""
    return conversions.time_msg_to_seconds(msg.header.stamp)


def commands(received: Any) -> np.ndarray:
    """Return ``(K, 3)`` [stamp, v, w] of the TwistStamped commands received."""
    rows = [(stamp_s(m), m.twist.linear.x, m.twist.angular.z) for m in list(received.messages)
            if isinstance(m, TwistStamped)]
    return np.array(rows, dtype=float).reshape(-1, 3)


def is_moving(msg: Any) -> bool:
    """Return whether a command drives forward."""
    return conversions.twist_to_cmd(msg)[0] > 1e-3


def is_zero(msg: Any) -> bool:
    """Return whether a command is exactly zero."""
    v, w = conversions.twist_to_cmd(msg)
    return v == 0.0 and w == 0.0


def acceleration_violations(rows: np.ndarray, cfg: MpcConfig = MpcConfig(),
                            dt: float = TICK) -> list[str]:
    """
    Return the consecutive commands that change faster than the acceleration bounds.

    ``rows`` are [stamp, v, w] in order; two commands ``k`` ticks apart (by their stamps, at
    least one) may differ by ``k`` times ``max_*_accel * dt``.
    """
    bad = []
    for a, b in zip(rows[:-1], rows[1:]):
        ticks = max(1, int(round((b[0] - a[0]) / dt)))
        dv, dw = abs(b[1] - a[1]), abs(b[2] - a[2])
        if dv > ticks * cfg.max_linear_accel * dt + EPS or \
                dw > ticks * cfg.max_angular_accel * dt + EPS:
            bad.append(f't {a[0]:.3f} -> {b[0]:.3f} s: v {a[1]:.4f} -> {b[1]:.4f}, '
                       f'w {a[2]:.4f} -> {b[2]:.4f}')
    return bad


def diagnostics_of(msg: DiagnosticArray) -> tuple[int, str, dict[str, str]]:
    """Return (level, message, key/values) of the controller's status."""
    status = msg.status[0]
    return status.level[0], status.message, conversions.diagnostic_status_values(status)


def distance_to_polyline(point: ArrayLike, line: ArrayLike) -> float:
    """Return the distance of ``point`` (x, y) to the polyline ``line`` (M, >= 2)."""
    p = np.asarray(point, dtype=float)[:2]
    xy = np.asarray(line, dtype=float)[:, :2]
    a, b = xy[:-1], xy[1:]
    d = b - a
    length2 = np.maximum(np.einsum('ij,ij->i', d, d), 1e-18)
    t = np.clip(np.einsum('ij,ij->i', p - a, d) / length2, 0.0, 1.0)
    nearest = a + t[:, None] * d
    return float(np.min(np.hypot(*(nearest - p).T)))


def first_index(messages: Sequence[Any], start: int, predicate: Any) -> int | None:
    """Return the index of the first message from ``start`` on with ``predicate``."""
    for i in range(start, len(messages)):
        if predicate(messages[i]):
            return i
    return None


class ProbeRobot:
    """
    An in-process robot: integrates the latest stamped command, publishes ``odom`` at 50 Hz.

    ``nan`` publishes a NaN pose instead of the pose; ``silent`` publishes nothing. It runs
    on a timer of the probe (wall clock), so it steps whenever the test spins the probe.
    """

    def __init__(self, probe: Any, rate: float = 50.0) -> None:
        import time

        from nav_msgs.msg import Odometry
        from rclpy.qos import qos_profile_sensor_data

        from mpc_follower.core.model import exact_step

        self._time = time.monotonic
        self._step_pose = exact_step
        self.probe = probe
        self.pose = np.zeros(3)
        self.mode = 'ok'
        self.sent = 0                      # odometry messages published
        self.cmds = probe.subscribe(TwistStamped, 'cmd_vel', COMMANDS_QOS)
        self.odom_pub = probe.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        self._last = self._time()
        probe.node.create_timer(1.0 / rate, self._step)

    def _step(self) -> None:
        now = self._time()
        dt, self._last = min(now - self._last, 0.1), now
        twist = (0.0, 0.0)      # odometry's twist: the command applied (honest)
        if self.cmds.last is not None:
            u = np.array(conversions.twist_to_cmd(self.cmds.last))
            self.pose = self._step_pose(self.pose, u, dt)
            if np.all(np.isfinite(u)):
                twist = (float(u[0]), float(u[1]))
        if self.mode == 'silent':
            return
        pose = self.pose if self.mode == 'ok' else np.full(3, np.nan)
        self.odom_pub.publish(conversions.pose_twist_to_odometry(
            pose, twist, self.probe.node.get_clock().now()))
        self.sent += 1
