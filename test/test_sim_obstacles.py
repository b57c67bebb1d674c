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
The sim's world: obstacles, the simulated scan, contacts, and what a recorder keeps of them.

In process: the footprint's clearance to circles and boxes, the obstacles' YAML, the markers
round trip. Over DDS: the ``sim`` node with obstacles publishes scans that see them (from the
laser's mounting pose, on the scan period of sim time), latched markers and the laser's
static transform, moves them when ``obstacles`` is set (and refuses a bad value), and
reports a contact in /diagnostics and its log; the recorder's default topics keep the scan
and the markers, which rosbags' AnyReader reads back.
"""

from __future__ import annotations

import json
import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from sensor_msgs.msg import LaserScan
from test_params import set_parameters
from visualization_msgs.msg import Marker, MarkerArray

from mpc_follower.conversions import (cmd_to_twist, diagnostic_status_values,
                                      odometry_to_pose, time_msg_to_seconds)
from mpc_follower.core.clearance import (describe_obstacle, disc_clearance,
                                         obstacle_clearances)
from mpc_follower.core.raycast import in_contact, parse_obstacles
from mpc_follower.nodes.sim_world import DIAGNOSTICS_NAME, LATCHED, load_obstacles
from mpc_follower.scan_conversions import (markers_to_obstacles, obstacles_to_markers,
                                           scan_to_points)

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None

WAIT = 30.0
CIRCLE = {'type': 'circle', 'x': 1.0, 'y': 0.0, 'radius': 0.3}
BOX = {'type': 'box', 'x': 0.0, 'y': 2.0, 'width': 1.0, 'height': 0.4, 'yaw': 0.0}

# --------------------------------------------------------------------------- in process


def test_disc_clearance_to_circles_and_boxes():
    obstacles = parse_obstacles([CIRCLE, BOX])
    xy = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 1.0], [0.0, 2.0], [3.0, 2.0]])
    d = disc_clearance(obstacles, xy, 0.2)
    # (0,0): circle 1 - 0.3 - 0.2 = 0.5, box 2 - 0.2 - 0.2 = 1.6; (0.5,0) touches the circle
    # (0.5 - 0.3 = 0.2 = the radius); (0,1): box 1 - 0.2 - 0.2; inside the box: 0; (3,2): box
    # 3 - 0.5 - 0.2 = 2.3 against the circle hypot(2, 2) - 0.5.
    np.testing.assert_allclose(d, [0.5, 0.0, 0.6, 0.0, min(2.3, math.hypot(2, 2) - 0.5)],
                               atol=1e-12)
    per_obstacle = obstacle_clearances(obstacles, (0.0, 0.0, 0.0), 0.2)
    np.testing.assert_allclose(per_obstacle, [0.5, 1.6], atol=1e-12)
    assert np.all(np.isinf(disc_clearance(parse_obstacles([]), xy, 0.2)))
    assert describe_obstacle(obstacles, 1) == 'box 0 at (0, 2), 1 x 0.4 m, yaw 0 rad'


def test_polygon_clearance_agrees_with_contact():
    square = np.array([[0.2, 0.2], [-0.2, 0.2], [-0.2, -0.2], [0.2, -0.2]])
    obstacles = parse_obstacles([CIRCLE, BOX])
    # Facing the circle: the front edge at x = 0.2 is 0.5 from it; the box 1.6 above the top.
    np.testing.assert_allclose(obstacle_clearances(obstacles, (0, 0, 0), polygon=square),
                               [0.5, 1.6], atol=1e-12)
    # Turned 45 deg below the box: a corner at 0.2 sqrt(2) up, the box's edge at y = 1.8.
    np.testing.assert_allclose(
        obstacle_clearances(obstacles, (0, 1.0, math.pi / 4), polygon=square)[1],
        0.8 - 0.2 * math.sqrt(2), atol=1e-12)
    for pose in ((0.55, 0.0, 0.3), (0.0, 1.65, 0.2), (0.0, 1.5, 0.0)):
        contact = in_contact(obstacles, pose, polygon=square)
        clear = obstacle_clearances(obstacles, pose, polygon=square)
        assert contact == bool(np.any(clear == 0.0)), (pose, clear)
    assert in_contact(obstacles, (0.55, 0.0, 0.3), polygon=square)
    assert not in_contact(obstacles, (0.0, 1.5, 0.0), polygon=square)


def test_obstacles_from_yaml_json_and_file(tmp_path):
    file = tmp_path / 'world.yaml'
    file.write_text('obstacles:\n  - {type: box, x: 0, y: 2, width: 1, height: 0.4}\n')
    both = load_obstacles(json.dumps([CIRCLE]), str(file))
    np.testing.assert_array_equal(both.circles, [[1.0, 0.0, 0.3]])
    np.testing.assert_array_equal(both.boxes, [[0.0, 2.0, 1.0, 0.4, 0.0]])
    yaml_text = '- type: circle\n  x: 1\n  y: 0\n  radius: 0.3\n'
    np.testing.assert_array_equal(load_obstacles(yaml_text, '').circles, [[1.0, 0.0, 0.3]])
    assert len(load_obstacles('', '')) == 0
    for text, name, why in (('[{type: circle, x: 1, y: 0}]', 'obstacles', 'radius'),
                            ('[{type: cone}]', 'obstacles', 'type'),
                            ('[{', 'obstacles', 'YAML')):
        with pytest.raises(ValueError, match=f'{name}: .*{why}'):
            load_obstacles(text, '')
    with pytest.raises(ValueError, match='obstacles_file: cannot read'):
        load_obstacles('', str(tmp_path / 'missing.yaml'))


def test_markers_round_trip():
    obstacles = parse_obstacles([CIRCLE, {**BOX, 'yaw': 0.4}])
    msg = obstacles_to_markers(obstacles, 1.5, 'map')
    assert [m.action for m in msg.markers] == [Marker.DELETEALL, Marker.ADD, Marker.ADD]
    assert [m.type for m in msg.markers[1:]] == [Marker.CYLINDER, Marker.CUBE]
    assert all(m.header.frame_id == 'map' for m in msg.markers)
    back = markers_to_obstacles(msg.markers)
    np.testing.assert_allclose(back.circles, obstacles.circles, atol=1e-12)
    np.testing.assert_allclose(back.boxes, obstacles.boxes, atol=1e-12)


# --------------------------------------------------------------------------- node


def values_of(msg: DiagnosticArray) -> dict | None:
    """Return the sim's contact status values (and its level) of a DiagnosticArray, or None."""
    for status in msg.status:
        if status.name == DIAGNOSTICS_NAME:
            return {**diagnostic_status_values(status), 'level': status.level[0],
                    'message': status.message}
    return None


def test_sim_scans_obstacles_moves_them_and_refuses_bad_ones(domain_id, node_processes):
    sim = node_processes.start('sim', params={
        'publish_clock': True, 'real_time_factor': 2.0, 'scan_rate': 10.0,
        'obstacles': json.dumps([CIRCLE, BOX]), 'laser_pose': [0.1, 0.0, 0.0],
        'scan_beams': 541})
    with TestNode(domain_id) as probe:
        scans = probe.subscribe(LaserScan, 'scan', qos_profile_sensor_data)
        markers = probe.subscribe(MarkerArray, '/unicycle_sim/obstacles', LATCHED)
        static = probe.subscribe(TFMessage, '/tf_static', LATCHED) if TFMessage else None
        assert probe.wait_for(lambda: len(scans) >= 6 and len(markers) >= 1, WAIT), \
            sim.describe()
        scan = scans.last
        assert (scan.header.frame_id, len(scan.ranges)) == ('laser', 541)
        assert scan.angle_min == pytest.approx(-0.75 * math.pi)
        assert scan.angle_max == pytest.approx(0.75 * math.pi)
        # The beam straight ahead hits the circle 1 - 0.3 m ahead of the base, from 0.1 m.
        ahead = int(np.argmin(np.abs(scan.angle_min + scan.angle_increment
                                     * np.arange(541))))
        assert scan.ranges[ahead] == pytest.approx(0.6, abs=1e-5)
        # The box (y from 1.8 to 2.2, x in [-0.5, 0.5]) straight to the left: 1.8 m.
        left = int(np.argmin(np.abs(scan.angle_min + scan.angle_increment * np.arange(541)
                                    - math.pi / 2)))
        assert scan.ranges[left] == pytest.approx(1.8, abs=1e-5)
        assert math.isinf(scan.ranges[0])            # behind-right: nothing
        # Stamped on the step, one scan period of sim time apart.
        stamps = np.array([time_msg_to_seconds(s.header.stamp) for s in scans.messages])
        np.testing.assert_allclose(np.diff(stamps[-5:]), 0.1, atol=1e-6)
        got = markers_to_obstacles(markers.last.markers)
        np.testing.assert_allclose(got.circles, [[1.0, 0.0, 0.3]])
        assert markers.last.markers[1].header.frame_id == 'odom'
        if static is not None:
            assert probe.wait_for(lambda: len(static) >= 1, WAIT), sim.describe()
            tf = static.last.transforms[0]
            assert (tf.header.frame_id, tf.child_frame_id) == ('base_link', 'laser')
            assert tf.transform.translation.x == pytest.approx(0.1)

        # Move the circle 1 m further out: the scan sees it there, the markers follow.
        moved = {**CIRCLE, 'x': 2.0}
        result, = set_parameters(probe, 'unicycle_sim', {'obstacles': json.dumps([moved])})
        assert result.successful, result.reason
        assert probe.wait_for(lambda: len(markers) >= 2, WAIT), sim.describe()
        assert len(markers_to_obstacles(markers.last.markers)) == 1
        scans.clear()
        assert probe.wait_for(lambda: len(scans) >= 1 and
                              scans.last.ranges[ahead] == pytest.approx(1.6, abs=1e-5), WAIT)
        # A bad value is refused with the reason, and the world stays as it was.
        result, = set_parameters(probe, 'unicycle_sim',
                                 {'obstacles': '[{type: circle, x: 1, y: 0, radius: -1}]'})
        assert not result.successful and 'radius must be > 0' in result.reason, result.reason
        scans.clear()
        assert probe.wait_for(lambda: len(scans) >= 2, WAIT)
        assert scans.last.ranges[ahead] == pytest.approx(1.6, abs=1e-5)
        assert len(markers) == 2
    assert sim.stop() == 0, sim.describe()
    assert 'refused: obstacles:' in sim.output()


def test_sim_reports_a_contact(domain_id, node_processes):
    sim = node_processes.start('sim', params={
        'publish_clock': True, 'real_time_factor': 2.0, 'cmd_timeout': 0.0,
        'obstacles': json.dumps([CIRCLE]), 'robot_radius': 0.25, 'publish_scan': False})
    with TestNode(domain_id) as probe:
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 100)
        odom = probe.subscribe(Odometry, 'odom', 100)
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for(lambda: len(diag) >= 1, WAIT), sim.describe()
        first = values_of(diag.last)
        assert first['contact'] == 'false' and first['contacts'] == '0'
        assert first['level'] == 0
        # 1 - 0.3 - 0.25 m ahead.
        assert float(first['min_clearance']) == pytest.approx(0.45, abs=1e-6)
        assert probe.wait_for_subscribers(pub, 1, WAIT), sim.describe()
        pub.publish(cmd_to_twist(0.5, 0.0))

        def in_contact_status():
            return any((values_of(m) or {}).get('contact') == 'true' for m in diag.messages)

        assert probe.wait_for(in_contact_status, WAIT), sim.describe()
        status = next(values_of(m) for m in diag.messages
                      if (values_of(m) or {}).get('contact') == 'true')
        assert status['level'] == 2 and status['contacts'] == '1'
        assert float(status['min_clearance']) == 0.0
        assert 'circle 0 at (1, 0)' in status['message']
        # The contact began where the disc reaches the circle: x = 1 - 0.3 - 0.25.
        pub.publish(cmd_to_twist(0.0, 0.0))
        assert probe.wait_for(lambda: odom.last is not None and odometry_to_pose(
            odom.last)[0] > 0.45, WAIT)
        assert sim.wait_for_output('contact with circle 0 at (1, 0), radius 0.3 m at pose '
                                   '(0.4', WAIT), sim.describe()
    assert sim.stop() == 0, sim.describe()
    assert 'contacts: 1' in sim.output(), sim.describe()


def test_recorder_keeps_scan_and_obstacles_by_default(domain_id, node_processes, tmp_path):
    """The recorder's default topics: the scan and the markers, read back by AnyReader."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores
    from test_recorder import metadata_counts

    bag = tmp_path / 'bags' / 'world'
    sim = node_processes.start('sim', params={
        'publish_clock': True, 'obstacles': json.dumps([CIRCLE, BOX])})
    recorder = node_processes.start('recorder', params={
        'output_dir': str(bag.parent), 'bag_name': bag.name})
    with TestNode(domain_id) as probe:
        wanted = {'/scan': 5, '/unicycle_sim/obstacles': 1, '/odom': 5}
        if TFMessage is not None:
            wanted['/tf_static'] = 1

        def recorded() -> bool:
            counts = metadata_counts(bag)
            return all(counts.get(t, 0) >= n for t, n in wanted.items())

        assert probe.wait_for(recorded, WAIT), (metadata_counts(bag), node_processes.describe())
        result, = set_parameters(probe, 'unicycle_sim',
                                 {'obstacles': json.dumps([{**CIRCLE, 'x': 3.0}])})
        assert result.successful, result.reason
        assert probe.wait_for(lambda: metadata_counts(bag).get('/unicycle_sim/obstacles', 0)
                              >= 2, WAIT), (metadata_counts(bag), recorder.describe())
    assert recorder.stop() == 0, recorder.describe()
    assert sim.stop() == 0, sim.describe()

    scans, marker_sets = [], []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/scan'] == 'sensor_msgs/msg/LaserScan'
        assert types['/unicycle_sim/obstacles'] == 'visualization_msgs/msg/MarkerArray'
        for connection, _, raw in reader.messages():
            if connection.topic == '/scan':
                scans.append(reader.deserialize(raw, connection.msgtype))
            elif connection.topic == '/unicycle_sim/obstacles':
                marker_sets.append(reader.deserialize(raw, connection.msgtype))
    assert len(scans) >= 5 and all(len(s.ranges) == 541 for s in scans)
    assert all(s.header.frame_id == 'laser' for s in scans)
    # The robot at rest at the origin sees the circle 0.6 m ahead of the laser, every scan.
    points = scan_to_points(scans[0])
    assert np.min(np.hypot(points[:, 0] - 0.9, points[:, 1])) < 0.3 + 1e-5
    first, last = marker_sets[0].markers, marker_sets[-1].markers
    assert [m.type for m in first if m.action == Marker.ADD] == [Marker.CYLINDER, Marker.CUBE]
    assert [(m.type, m.pose.position.x) for m in last if m.action == Marker.ADD] == \
        [(Marker.CYLINDER, 3.0)]
