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
The path publisher node: the path latched on ``path``, and ``map -> odom`` on ``/tf``.

What it publishes and its parameters: ``path_publisher`` (the console script's module, which
imports no rclpy; this one does).
"""

from __future__ import annotations

import math
from typing import Any, Mapping

from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mpc_follower.conversions import array_to_path, pose_to_transform
from mpc_follower.core.reference import validate_path
from mpc_follower.nodes.parameters import declare_parameters
from mpc_follower.nodes.path_publisher import (build_shape, load_path_file, PARAMETERS,
                                               planar_pose, transform_points, with_goal_yaw)
from mpc_follower.nodes.tf_listener import TF_MISSING, TF_QOS, TFMessage

PATH_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


class PathPublisherNode(Node):
    """Publish a built-in or file path, latched (transient local)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('path_publisher', **kwargs)
        p = declare_parameters(self, PARAMETERS)
        if p['empty']:
            self._publish_empty(p)
            return
        if p['file']:
            points = load_path_file(str(p['file']))
            source = f'file {p["file"]}'
        else:
            points = build_shape(str(p['shape']), str(p['shape_params']))
            source = f'shape {p["shape"]}'
            if p['shape_params']:
                source += f' {p["shape_params"]}'
        for name in ('offset_x', 'offset_y', 'offset_yaw', 'republish_period'):
            if not math.isfinite(p[name]):
                raise ValueError(f'{name}: must be finite, got {p[name]!r}')
        points = with_goal_yaw(transform_points(points, p['offset_x'], p['offset_y'],
                                                p['offset_yaw']), float(p['goal_yaw']))
        try:   # the follower's own rules: a path it would refuse is not published
            self.points = validate_path(points)
        except ValueError as exc:
            raise ValueError(f'{source}: gives no valid path: {exc}') from None
        self._frame_id = str(p['frame_id'])
        self._pub = self.create_publisher(Path, 'path', PATH_QOS)
        self.publish()
        length = float(np.sum(np.hypot(*np.diff(self.points[:, :2], axis=0).T)))
        self.get_logger().info(
            f'published {source}: {self.points.shape[0]} points, {length:.2f} m, '
            f'frame {self._frame_id}' + (' with yaw' if self.points.shape[1] == 3 else ''))
        period = float(p['republish_period'])
        self._timer = self.create_timer(period, self.publish) if period > 0.0 else None
        self._tf_pub = None
        if p['publish_map_to_odom']:
            self._start_transform(p)

    def _publish_empty(self, p: Mapping[str, Any]) -> None:
        """Publish an empty path in frame_id, latched (and republished as the path would be)."""
        period = float(p['republish_period'])
        if not math.isfinite(period):
            raise ValueError(f'republish_period: must be finite, got {period!r}')
        self.points = np.zeros((0, 2))
        self._frame_id = str(p['frame_id'])
        self._pub = self.create_publisher(Path, 'path', PATH_QOS)
        self.publish()
        self.get_logger().info(
            f'published an empty path in frame {self._frame_id}: a controller stops and '
            'forgets its path (stop this node before publishing the path again)')
        self._timer = self.create_timer(period, self.publish) if period > 0.0 else None
        self._tf_pub = None

    def _start_transform(self, p: Mapping[str, Any]) -> None:
        """Publish frame_id -> odom_frame_id at tf_rate (and the timed correction)."""
        if TFMessage is None:
            raise ValueError(f'publish_map_to_odom: {TF_MISSING}')
        self._odom_frame = str(p['odom_frame_id'])
        if not self._odom_frame or self._odom_frame == self._frame_id:
            raise ValueError(f'odom_frame_id: must be a frame other than frame_id '
                             f'{self._frame_id!r}, got {self._odom_frame!r}')
        self.map_to_odom = planar_pose(p['map_to_odom'], 'map_to_odom')
        self._correction = planar_pose(p['correction'], 'correction')
        rate = float(p['tf_rate'])
        if not (math.isfinite(rate) and rate > 0.0):
            raise ValueError(f'tf_rate: must be > 0 Hz, got {rate!r}')
        correction_time = float(p['correction_time'])
        if not math.isfinite(correction_time):
            raise ValueError(f'correction_time: must be finite, got {correction_time!r}')
        self._correct_at = (self.get_clock().now().nanoseconds + int(correction_time * 1e9)
                            if correction_time > 0.0 else None)
        self._tf_pub = self.create_publisher(TFMessage, '/tf', TF_QOS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._tf_timer = self.create_timer(1.0 / rate, self.publish_transform)
        self.get_logger().info(
            f'publishing {self._frame_id} -> {self._odom_frame} on /tf at {rate:g} Hz: '
            f'{self.map_to_odom.tolist()}')

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        for parameter in parameters:
            if parameter.name == 'map_to_odom':
                try:
                    self.map_to_odom = planar_pose(parameter.value, 'map_to_odom')
                except (TypeError, ValueError) as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
                self.get_logger().info(f'map_to_odom moved to {self.map_to_odom.tolist()}')
        return SetParametersResult(successful=True)

    def publish_transform(self) -> None:
        """Publish frame_id -> odom_frame_id stamped now (after the correction when due)."""
        now = self.get_clock().now()
        if self._correct_at is not None and now.nanoseconds >= self._correct_at:
            self._correct_at = None
            self.map_to_odom = self.map_to_odom + self._correction
            self.get_logger().info(f'correction {self._correction.tolist()}: map_to_odom '
                                   f'is now {self.map_to_odom.tolist()}')
        self._tf_pub.publish(TFMessage(transforms=[pose_to_transform(
            self.map_to_odom, now, self._frame_id, self._odom_frame)]))

    def publish(self) -> None:
        """Publish the path (stamped now)."""
        self._pub.publish(array_to_path(self.points, self._frame_id,
                                        self.get_clock().now()))
