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
The simulator's world, for the ``sim`` node: obstacles, a simulated laser scan, contacts.

``SimWorld`` holds the obstacles (``obstacles``, a YAML/JSON list, plus ``obstacles_file``;
both can be set at run time: a new value is validated as a whole and refused with the
reason if bad) and, at each simulator step, from the robot's true pose:

* publishes the obstacles on ``~/obstacles`` (visualization_msgs/MarkerArray in the odometry
  frame, transient local) at start and whenever they change;
* ray-casts a sensor_msgs/LaserScan on ``scan_topic`` (sensor-data QoS) on the step that
  falls on each scan period (``scan_rate`` Hz of simulated time), stamped with that step's
  time; the laser's mounting pose goes once, latched, on ``/tf_static``, as
  robot_state_publisher would. Without tf2_msgs (no ``/tf_static``, so no subscriber could
  place a scan in its own frame) the scan is cast from the base frame's origin and
  published in ``base_frame_id`` (``laser_pose`` and ``scan_frame_id`` unused, logged);
* checks for a contact (``core.raycast.in_contact`` of the disc of ``robot_radius`` or the
  ``footprint`` polygon): a throttled error log naming the obstacle and the pose, a count
  of contacts (each start of one), and the status ``unicycle_sim: contact`` on
  ``/diagnostics`` (ERROR while in contact, else OK; keys contact, contacts, min_clearance
  in m, obstacles) every ``DIAGNOSTICS_PERIOD`` s of simulated time and on every change.
  The diagnostics are published from the first obstacle on (a run without obstacles has
  nothing to report, and the controller's diagnostics stay the only ones on the topic).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Mapping

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray
import yaml

from mpc_follower.conversions import diagnostic_array, pose_to_transform
from mpc_follower.core.clearance import describe_obstacle, obstacle_clearances
from mpc_follower.core.footprint import describe_footprint, parse_footprint
from mpc_follower.core.raycast import in_contact, Obstacles, parse_obstacles, simulate_scan
from mpc_follower.core.scan import check_scan_geometry, compose
from mpc_follower.scan_conversions import obstacles_to_markers, ranges_to_scan

try:  # tf2_msgs comes with a ROS install, not with the PyPI wheels.
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None

DIAGNOSTICS_NAME = 'unicycle_sim: contact'
DIAGNOSTICS_PERIOD = 1.0      # s of simulated time between two diagnostics (and on change)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def load_obstacles(text: str, file_name: str) -> Obstacles:
    """
    Return the obstacles of a YAML/JSON text plus those of a YAML file ('' = none).

    Raises ``ValueError`` naming the parameter and the problem.
    """
    parts = []
    for name, source in (('obstacles_file', file_name), ('obstacles', text)):
        if not source.strip():
            continue
        if name == 'obstacles_file':
            try:
                source = Path(source).read_text(encoding='utf-8')
            except OSError as exc:
                raise ValueError(f'obstacles_file: cannot read {file_name!r}: '
                                 f'{exc.strerror or exc}') from None
        try:
            spec = yaml.safe_load(source)
        except yaml.YAMLError as exc:
            raise ValueError(f'{name}: not valid YAML: {exc}') from None
        try:
            parts.append(parse_obstacles(spec))
        except ValueError as exc:
            raise ValueError(f'{name}: {exc}') from None
    if not parts:
        return Obstacles.empty()
    return Obstacles(np.vstack([o.circles for o in parts]), np.vstack([o.boxes for o in parts]))


def _positive(p: Mapping[str, Any], name: str) -> float:
    value = float(p[name])
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name}: must be > 0, got {value!r}')
    return value


class SimWorld:
    """Obstacles, scan and contact of the sim node (see the module docstring)."""

    def __init__(self, node: Node, p: Mapping[str, Any], seed: int,
                 stamp: Callable[[], Any]) -> None:
        """Validate the world's parameters ``p`` (ValueError), create its publishers."""
        self._node = node
        self._stamp = stamp
        self._odom_frame = str(p['odom_frame_id'])
        self._radius = _positive(p, 'robot_radius')
        try:
            self._polygon = parse_footprint(p['footprint'])
        except ValueError as exc:
            raise ValueError(f'footprint: {exc}') from None
        self._text, self._file = str(p['obstacles']), str(p['obstacles_file'])
        self.obstacles = load_obstacles(self._text, self._file)
        self._scan_period_ns = int(round(1e9 / _positive(p, 'scan_rate')))
        beams = int(p['scan_beams'])
        if beams < 2:
            raise ValueError(f'scan_beams: must be >= 2, got {beams}')
        a0, a1 = float(p['scan_angle_min']), float(p['scan_angle_max'])
        if not a1 > a0:
            raise ValueError(f'scan_angle_max: must be > scan_angle_min, got {a1!r} <= {a0!r}')
        self._scan = {'angle_min': a0, 'angle_increment': (a1 - a0) / (beams - 1),
                      'count': beams, 'range_min': float(p['scan_range_min']),
                      'range_max': float(p['scan_range_max'])}
        check_scan_geometry(beams, a0, self._scan['angle_increment'],
                            self._scan['range_min'], self._scan['range_max'], a1)
        self._noise = float(p['scan_noise_std'])
        if not math.isfinite(self._noise) or self._noise < 0.0:
            raise ValueError(f'scan_noise_std: must be >= 0, got {self._noise!r}')
        laser = np.asarray(p['laser_pose'], dtype=float).reshape(-1)
        if laser.shape != (3,) or not np.all(np.isfinite(laser)):
            raise ValueError(f'laser_pose: must be 3 finite numbers [x, y, yaw], got '
                             f'{list(p["laser_pose"])!r}')
        self._laser = laser
        # The scan noise has its own stream of the seed: odometry noise stays as it was.
        self._rng = np.random.default_rng([seed, 1] if seed >= 0 else None)
        self._scan_frame = str(p['scan_frame_id'])
        self._base_frame = str(p['base_frame_id'])
        if p['publish_scan'] and TFMessage is None and (
                self._scan_frame.lstrip('/') != self._base_frame.lstrip('/') or np.any(laser)):
            node.get_logger().info(
                f'tf2_msgs is not installed (no /tf_static for the laser mounting): the scan '
                f"is cast from the origin of '{self._base_frame}' and published in that frame "
                f"(laser_pose {laser.tolist()} and scan_frame_id '{self._scan_frame}' unused)")
            self._scan_frame, self._laser = self._base_frame, np.zeros(3)
        self._scan_time = self._scan_period_ns * 1e-9
        self._scan_k = -1
        self._diag_k = -1
        self.contact = False
        self.contacts = 0
        self.min_clearance = math.inf
        self._near = ''

        self._scan_pub = node.create_publisher(
            LaserScan, str(p['scan_topic']), qos_profile_sensor_data) \
            if p['publish_scan'] else None
        self._marker_pub = node.create_publisher(MarkerArray, '~/obstacles', LATCHED)
        self._diag_pub = None
        self._tf_static = None
        if p['publish_scan'] and TFMessage is not None:
            self._tf_static = node.create_publisher(TFMessage, '/tf_static', LATCHED)
        node.add_on_set_parameters_callback(self._on_set_parameters)

    def summary(self) -> str:
        """Return a line about the world (for the start-up log)."""
        scan = (f"scan {self._scan['count']} beams at {1e9 / self._scan_period_ns:g} Hz "
                f'on {self._scan_pub.topic_name}' if self._scan_pub is not None else 'no scan')
        return (f'{self._describe_obstacles()}, {scan}, contact footprint '
                f'{describe_footprint(self._polygon, self._radius)}')

    def _describe_obstacles(self) -> str:
        o = self.obstacles
        return f'{len(o)} obstacles ({len(o.circles)} circles, {len(o.boxes)} boxes)'

    def start(self, stamp: Any) -> None:
        """Publish the laser's static transform and the obstacles (at start-up)."""
        if self._tf_static is not None:
            self._tf_static.publish(TFMessage(transforms=[pose_to_transform(
                self._laser, stamp, self._base_frame, self._scan_frame)]))
        self._publish_obstacles(stamp)

    def _publish_obstacles(self, stamp: Any) -> None:
        self._marker_pub.publish(obstacles_to_markers(self.obstacles, stamp, self._odom_frame))
        if len(self.obstacles) and self._diag_pub is None:
            self._diag_pub = self._node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def _on_set_parameters(self, parameters: list[Any]) -> SetParametersResult:
        """Validate and apply new ``obstacles`` / ``obstacles_file`` (others pass)."""
        text, file_name = self._text, self._file
        for param in parameters:
            if param.name == 'obstacles':
                text = str(param.value)
            elif param.name == 'obstacles_file':
                file_name = str(param.value)
        if (text, file_name) == (self._text, self._file):
            return SetParametersResult(successful=True)
        try:
            obstacles = load_obstacles(text, file_name)
        except ValueError as exc:
            self._node.get_logger().warning(f'refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        self._text, self._file, self.obstacles = text, file_name, obstacles
        self._node.get_logger().info(f'obstacles changed: {self._describe_obstacles()}')
        self._publish_obstacles(self._stamp())
        return SetParametersResult(successful=True)

    def step(self, step_ns: int, stamp: Any, pose: Any) -> None:
        """After a simulator step at ``step_ns`` (sim time) with true ``pose``: check, scan."""
        self._check_contact(step_ns, stamp, pose)
        k = step_ns // self._scan_period_ns
        if self._scan_pub is not None and k > self._scan_k:
            self._scan_k = k
            ranges = simulate_scan(self.obstacles, compose(pose, self._laser),
                                   noise_std=self._noise, rng=self._rng, **self._scan)
            self._scan_pub.publish(ranges_to_scan(
                ranges, stamp, self._scan_frame, self._scan['angle_min'],
                self._scan['angle_increment'], self._scan['range_min'],
                self._scan['range_max'], self._scan_time))

    def _check_contact(self, step_ns: int, stamp: Any, pose: Any) -> None:
        if not len(self.obstacles):
            changed = self.contact
            self.contact, self.min_clearance = False, math.inf
        else:
            contact = in_contact(self.obstacles, pose, self._radius, self._polygon)
            clearances = obstacle_clearances(self.obstacles, pose, self._radius, self._polygon)
            nearest = int(np.argmin(clearances))
            self.min_clearance = float(clearances[nearest])
            changed = contact != self.contact
            self.contact = contact
            self._near = describe_obstacle(self.obstacles, nearest)
            if contact:
                if changed:
                    self.contacts += 1
                x, y, yaw = (float(v) for v in pose)
                self._node.get_logger().error(
                    f'contact with {self._near} at pose ({x:.3f}, {y:.3f}, {yaw:.3f}), '
                    f'{step_ns * 1e-9:.3f} s of sim time (contact {self.contacts})',
                    throttle_duration_sec=1.0)
            elif changed:
                self._node.get_logger().info(
                    f'contact ended at {step_ns * 1e-9:.3f} s of sim time')
        k = int(step_ns // int(DIAGNOSTICS_PERIOD * 1e9))
        if self._diag_pub is not None and (changed or k > self._diag_k):
            self._diag_k = k
            self._diag_pub.publish(self.diagnostics(stamp))

    def diagnostics(self, stamp: Any) -> DiagnosticArray:
        """Return the contact status as a DiagnosticArray."""
        if self.contact:
            level, message = 2, f'in contact with {self._near}'
        else:
            level, message = 0, 'no contact' if len(self.obstacles) else 'no obstacles'
        return diagnostic_array(level, DIAGNOSTICS_NAME, message, {
            'contact': self.contact, 'contacts': self.contacts,
            'min_clearance': self.min_clearance, 'obstacles': len(self.obstacles)},
            stamp, hardware_id='unicycle_sim')
