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
The controller node's parameter schema, without rclpy: what ``controller --help`` shows.

* ``NodeSettings``: the controller node's own parameters (those that are not MpcConfig
  fields), a frozen dataclass that validates itself, as MpcConfig does.
* ``controller_parameter_rows``: (name, default, meaning) per controller parameter, for
  ``--help`` (the other nodes' (name, default, description) tuples serve as they are).

Their declaration on a node (descriptors, coercion, the update rules) is ``parameters``,
which imports rclpy; this module imports only the core, so that ``--help`` answers without.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from mpc_follower.core.collision_config import CollisionConfig
from mpc_follower.core.config import MpcConfig

PATH_DURABILITIES = ('transient_local', 'volatile')
OBSERVATION_SOURCES = ('scan', 'costmap')


@dataclass(frozen=True)
class NodeSettings:
    """The controller node's own parameters (everything that is not an MpcConfig field)."""

    odom_timeout: float = 0.5
    enable_stamped_cmd_vel: bool = False
    path_durability: str = 'transient_local'
    odom_frame_id: str = ''
    robot_base_frame: str = 'base_link'
    publish_predictions: bool = True
    latency_compensation: bool = True
    max_odom_latency: float = 0.1
    transform_timeout: float = 1.0
    use_collision_detection: bool = True
    scan_timeout: float = 0.5
    speed_limit_topic: str = 'speed_limit'
    odom_topic: str = 'odom'
    # The obstacle sources (docs/obstacles.md): the laser scan, Nav2's local costmap, both.
    observation_sources: str = 'scan'
    local_costmap_topic: str = 'local_costmap/costmap'
    costmap_timeout: float = 1.0
    lethal_cost_threshold: int = 99
    allow_unknown: bool = True

    def __post_init__(self) -> None:
        for name in ('odom_timeout', 'max_odom_latency', 'transform_timeout', 'scan_timeout',
                     'costmap_timeout'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name}: must be a finite number > 0 s, got {value!r}')
        if self.path_durability not in PATH_DURABILITIES:
            raise ValueError(f'path_durability: must be one of {list(PATH_DURABILITIES)}, '
                             f'got {self.path_durability!r}')
        for name in ('speed_limit_topic', 'odom_topic', 'local_costmap_topic'):
            value = getattr(self, name)
            if not isinstance(value, str) or not value:
                raise ValueError(f'{name}: must be a topic name, got {value!r}')
        sources = self.observation_sources.split() \
            if isinstance(self.observation_sources, str) else None
        if not sources or not set(sources) <= set(OBSERVATION_SOURCES):
            raise ValueError(f"observation_sources: must name 'scan', 'costmap' or both "
                             f"('scan costmap'), got {self.observation_sources!r}")
        threshold = self.lethal_cost_threshold
        if isinstance(threshold, bool) or not isinstance(threshold, int) or \
                not 1 <= threshold <= 100:
            raise ValueError(f'lethal_cost_threshold: must be an integer in [1, 100], got '
                             f'{threshold!r}')

    def uses(self, source: str) -> bool:
        """Return whether ``source`` ('scan' or 'costmap') is in observation_sources."""
        return source in self.observation_sources.split()

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Per node parameter: name, default, description, read_only (for declaration/docs)."""
        return [
            {'name': 'odom_timeout', 'default': 0.5, 'read_only': False,
             'description': 'odometry received longer ago than this (node clock) is stale: '
                            'zero velocity until fresh odometry arrives [s], > 0'},
            {'name': 'enable_stamped_cmd_vel', 'default': False, 'read_only': True,
             'description': 'publish cmd_vel as geometry_msgs/TwistStamped instead of Twist'},
            {'name': 'path_durability', 'default': 'transient_local', 'read_only': True,
             'description': "durability of the path subscription: 'transient_local' receives "
                            'a latched path but does not match volatile publishers; '
                            "'volatile' matches every publisher but misses latched paths"},
            {'name': 'odom_frame_id', 'default': '', 'read_only': False,
             'description': 'if set, odometry in another frame is ignored; if empty, the '
                            "frame is odometry's header.frame_id. A path in another frame is "
                            'followed through TF (/tf, /tf_static)'},
            {'name': 'robot_base_frame', 'default': 'base_link', 'read_only': False,
             'description': 'the robot base frame: header.frame_id of stamped cmd_vel '
                            '(enable_stamped_cmd_vel), and the frame the scan frame is '
                            'mounted in (TF base <- scan frame)'},
            {'name': 'publish_predictions', 'default': True, 'read_only': False,
             'description': 'publish ~/predicted_path and ~/reference_path every tick'},
            {'name': 'latency_compensation', 'default': True, 'read_only': False,
             'description': 'predict the odometry pose forward to the tick time (by its '
                            'header.stamp age, when that is between 0 and max_odom_latency) '
                            'with the last command, before computing the next one'},
            {'name': 'max_odom_latency', 'default': 0.1, 'read_only': False,
             'description': 'latency compensation only for odometry stamps at most this old '
                            '(node clock); an older or future stamp is not extrapolated and '
                            'is reported as clock skew [s], > 0'},
            {'name': 'transform_timeout', 'default': 1.0, 'read_only': False,
             'description': "for a path in another frame than odometry's: a dynamic TF edge "
                            'between the two not updated for this long (node clock) is a TF '
                            'error, zero velocity until it is updated; static transforms '
                            'never go stale, future stamps are fine (Nav2 calls it '
                            'transform_tolerance) [s], > 0'},
            {'name': 'use_collision_detection', 'default': True, 'read_only': False,
             'description': "check the way ahead against the laser scan on 'scan' and limit "
                            'the speed so that the robot stops before any point (see '
                            'docs/obstacles.md); while true the robot does not move until a '
                            'first scan has come. Set it false on a robot without a laser'},
            {'name': 'scan_timeout', 'default': 0.5, 'read_only': False,
             'description': 'a scan received longer ago than this (node clock) is stale: zero '
                            'velocity until a fresh one arrives (with '
                            'use_collision_detection) [s], > 0'},
            {'name': 'speed_limit_topic', 'default': 'speed_limit', 'read_only': True,
             'description': 'the topic of nav2_msgs/SpeedLimit messages (as in Nav2 '
                            'controller_server): a cap on desired_linear_vel, in percent of '
                            'it or in m/s, 0 for none (see docs/nav2.md)'},
            {'name': 'odom_topic', 'default': 'odom', 'read_only': True,
             'description': 'the odometry topic (nav_msgs/Odometry; as in Nav2 '
                            'controller_server)'},
            {'name': 'observation_sources', 'default': 'scan', 'read_only': True,
             'description': "what the obstacle check uses: 'scan' (the laser on 'scan'), "
                            "'costmap' (Nav2's local costmap, nav_msgs/OccupancyGrid on "
                            "local_costmap_topic) or 'scan costmap' (both; the tighter "
                            'limit wins), separated by spaces as in Nav2 (see '
                            'docs/obstacles.md)'},
            {'name': 'local_costmap_topic', 'default': 'local_costmap/costmap',
             'read_only': True,
             'description': 'the topic of the costmap (nav_msgs/OccupancyGrid, reliable) when '
                            "observation_sources has 'costmap'; in any frame TF links to the "
                            "path's"},
            {'name': 'costmap_timeout', 'default': 1.0, 'read_only': False,
             'description': 'a costmap received longer ago than this (node clock) is stale: '
                            "zero velocity until a fresh one arrives (with 'costmap' in "
                            'observation_sources; Nav2 publishes the full costmap only while '
                            'its window moves unless always_send_full_costmap) [s], > 0'},
            {'name': 'lethal_cost_threshold', 'default': 99, 'read_only': False,
             'description': 'costmap cells whose value (0-100) is at or above this are '
                            "obstacles; 99 is Nav2's inscribed cost (253 published as 99), 100 "
                            'its lethal (254); 1 to 100 (the name of the parameter of Nav2 '
                            'static_layer on the same scale)'},
            {'name': 'allow_unknown', 'default': True, 'read_only': False,
             'description': 'costmap cells of unknown value (-1) are free (as in the collision '
                            'check of Nav2 RPP); false: they are obstacles'},
        ]


def _range_text(lo: Any, hi: Any) -> str:
    """Return 'lo to hi', '>= lo' or '<= hi' ('' without bounds)."""
    if lo is not None and hi is not None:
        return f'{lo:g} to {hi:g}'
    if lo is not None:
        return f'>= {lo:g}'
    return f'<= {hi:g}' if hi is not None else ''


# --------------------------------------------------------------------------- documentation


def controller_parameter_rows() -> list[tuple[str, Any, str]]:
    """Return (name, default, meaning) of every controller parameter, from the schema."""
    rows = []
    for d in MpcConfig.describe() + CollisionConfig.describe():
        text = d['description'] + (f" [{d['unit']}]" if d['unit'] else '')
        bounds = _range_text(d['min'], d['max'])
        rows.append((d['name'], d['default'], text + (f'; {bounds}' if bounds else '')))
    for d in NodeSettings.describe():
        rows.append((d['name'], d['default'], d['description']
                     + ('; read-only: set at start-up' if d['read_only'] else '')))
    return rows
