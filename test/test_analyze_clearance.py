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
``analyze``'s clearance, time blocked and contacts, on bags whose obstacles and run are known.

The run of ``test_analyze`` (the robot drives x = 0.5 t at y = OFFSET for 20 s from SIM0),
written with ``bagio.BagWriter``, plus: the sim's obstacle markers (a first set, then at
12 s a moved one), or instead laser scans ray-cast against the first set from a laser
mounted ahead of the base (with its /tf_static); the controller's diagnostics with
``robot_radius`` and 3 s of ``blocked``; the sim's contact status.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from test_analyze import (check_known_metrics, diagnostics, DURATION, OFFSET, PNG_MAGIC,
                          scenario_messages, SIM0, sim_clock_ns, stamp, TYPES, wall_ns,
                          write_bagio)

from mpc_follower import bagio
from mpc_follower.conversions import pose_to_transform
from mpc_follower.core.raycast import parse_obstacles, simulate_scan
from mpc_follower.core.scan import compose
from mpc_follower.scan_conversions import obstacles_to_markers, ranges_to_scan
from mpc_follower.tools import analyze
from mpc_follower.tools.analysis.metrics import solve_times

try:
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None

RADIUS = 0.25                  # the controller's robot_radius in its diagnostics
FIRST = parse_obstacles([{'type': 'circle', 'x': 5.0, 'y': 1.0, 'radius': 0.3}])
# At 12 s the circle is gone; one circle where the robot had passed, a box ahead below.
SECOND = parse_obstacles([{'type': 'circle', 'x': 2.0, 'y': 0.5, 'radius': 0.3},
                          {'type': 'box', 'x': 8.0, 'y': -0.6, 'width': 1.0, 'height': 0.4}])
MOVED_AT = 12.0
BLOCKED = (5.0, 8.0)           # s after SIM0 with status blocked: 3 s
LASER = (0.3, 0.0, 0.0)
CONTACT_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'


def controller_diagnostics(messages: list) -> list:
    """Return the scenario's diagnostics with robot_radius, and blocked within BLOCKED."""
    out = []
    for topic, t, msg in messages:
        if topic == '/diagnostics':
            values = {kv.key: kv.value for kv in msg.status[0].values}
            status = 'blocked' if BLOCKED[0] <= t - SIM0 < BLOCKED[1] else values['status']
            msg = diagnostics(t, float(values['solve_time']), status)
            msg.status[0].values.append(KeyValue(key='robot_radius', value=f'{RADIUS:g}'))
        out.append((topic, t, msg))
    return out


def contact_status(t: float, contacts: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp(t)
    msg.status = [DiagnosticStatus(name='unicycle_sim: contact', message='no contact', values=[
        KeyValue(key='contact', value='false'), KeyValue(key='contacts', value=str(contacts)),
        KeyValue(key='min_clearance', value='1.0')])]
    return msg


def write(bag: Path, messages: list, types: dict) -> Path:
    """Write messages (topic, sim time, message) with BagWriter, times as write_bagio's."""
    writer = bagio.BagWriter(bag, chunk_size=16 * 1024)
    for name, type_name in types.items():
        writer.add_topic(name, type_name)
    for topic, t, msg in sorted(messages, key=lambda item: item[1]):
        log_time = wall_ns(t) if t < SIM0 else sim_clock_ns(t)
        writer.write(topic, serialize_message(msg), log_time, wall_ns(t))
    writer.close()
    return bag


def pose_at(t: float) -> tuple[float, float, float]:
    return 0.5 * (t - SIM0), OFFSET, 0.0


@pytest.fixture(scope='module')
def run():
    messages = controller_diagnostics(scenario_messages())
    messages += [('/diagnostics', SIM0 + k, contact_status(SIM0 + k, min(k // 8, 2)))
                 for k in range(21)]
    return messages


def test_clearance_from_moving_obstacles(tmp_path, run):
    messages = run + [
        ('/unicycle_sim/obstacles', SIM0 - 0.01, obstacles_to_markers(FIRST, SIM0 - 0.01)),
        ('/unicycle_sim/obstacles', SIM0 + MOVED_AT,
         obstacles_to_markers(SECOND, SIM0 + MOVED_AT))]
    types = {**TYPES, '/unicycle_sim/obstacles': 'visualization_msgs/msg/MarkerArray'}
    bag = write(tmp_path / 'obstacles', messages, types)
    result = analyze.analyze_bag(bag, output=tmp_path / 'out')
    m = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    plain = analyze.analyze_bag(write_bagio(tmp_path / 'plain', scenario_messages()),
                                output=tmp_path / 'plain_out', plots=False).metrics
    for key in ('tracking', 'commands', 'bounds', 'bound_violations', 'topics', 'time_base'):
        assert m[key] == json.loads(json.dumps(plain[key])), key
    # Before 12 s the circle at (5, 1): 1 - OFFSET - 0.3 - RADIUS at x = 5 (t = 10 s); after,
    # the box's top edge at y = -0.4 for x in [7.5, 8.5]: OFFSET + 0.4 - RADIUS, closer. With
    # the second set all along it would be 0 (the circle at x = 2), with the first only 0.33.
    assert m['min_clearance'] == pytest.approx(OFFSET + 0.4 - RADIUS, abs=1e-9)
    assert m['clearance_source'] == 'obstacles'
    near = m['clearance']
    assert near['robot_radius'] == RADIUS and near['robot_radius_source'] == 'diagnostics'
    assert near['obstacle_sets'] == 2 and near['obstacles_topic'] == '/unicycle_sim/obstacles'
    assert 15.0 - 1e-6 <= near['min_clearance_time'] <= 17.0 + 1e-6
    assert m['time_blocked'] == pytest.approx(BLOCKED[1] - BLOCKED[0], abs=1e-6)
    assert m['contacts'] == 2
    # Blocked ticks solve no QP: left out of the solve times (30 of the 198 'ok' ones).
    assert m['controller']['solve_time']['count'] == 198 - 30
    assert solve_times([{'status': 'blocked', 'solve_time': '0.001'},
                        {'status': 'rotating_to_goal', 'solve_time': '0.001'}]).size == 0
    table = analyze.report(result)
    assert 'minimum clearance (from the obstacles)' in table and '27.0 cm' in table
    assert 'time blocked' in table and '3.00 s' in table
    trajectory = tmp_path / 'out' / 'trajectory.png'
    assert trajectory.read_bytes().startswith(PNG_MAGIC)
    # The option overrides the diagnostics' radius.
    again = analyze.analyze_bag(bag, output=tmp_path / 'r', plots=False, robot_radius=0.1)
    assert again.metrics['min_clearance'] == pytest.approx(OFFSET + 0.4 - 0.1, abs=1e-9)
    assert again.metrics['clearance']['robot_radius_source'] == 'options'


def test_clearance_from_scans_through_the_laser_pose(tmp_path, run):
    messages = list(run)
    for k in range(int(DURATION * 10) + 1):
        t = SIM0 + 0.1 * k
        ranges = simulate_scan(FIRST, compose(pose_at(t), LASER), -0.75 * math.pi,
                               1.5 * math.pi / 540, 541, 0.05, 10.0)
        messages.append(('/scan', t, ranges_to_scan(ranges, stamp(t), 'laser',
                                                    -0.75 * math.pi, 1.5 * math.pi / 540,
                                                    0.05, 10.0, 0.1)))
    types = {**TYPES, '/scan': 'sensor_msgs/msg/LaserScan'}
    if TFMessage is not None:
        types['/tf_static'] = 'tf2_msgs/msg/TFMessage'
        messages.append(('/tf_static', SIM0 - 0.02, TFMessage(transforms=[
            pose_to_transform(LASER, stamp(SIM0), 'base_link', 'laser')])))
    bag = write(tmp_path / 'scans', messages, types)
    result = analyze.analyze_bag(bag, output=tmp_path / 'out')
    m = result.metrics
    assert m['clearance_source'] == 'scan'
    # The nearest return to the base, at x = 5: the circle's bottom, 1 - OFFSET - 0.3 away
    # (the beams sample it: to within a millimetre).
    expected = 1.0 - OFFSET - 0.3 - RADIUS
    if TFMessage is not None:
        assert m['min_clearance'] == pytest.approx(expected, abs=2e-3)
        assert m['clearance']['laser_pose_source'].startswith('/tf_static')
    else:  # pragma: no cover - without tf2_msgs the laser is taken to be at the base
        assert 'assumed' in m['clearance']['laser_pose_source']
    assert m['clearance']['min_clearance_time'] == pytest.approx(10.0, abs=0.3)
    assert m['time_blocked'] == pytest.approx(3.0, abs=1e-6)
    assert (tmp_path / 'out' / 'trajectory.png').stat().st_size > 10_000


def test_bag_without_obstacles_scans_or_blocking(tmp_path):
    bag = write_bagio(tmp_path / 'plain', scenario_messages())
    result = analyze.analyze_bag(bag, output=tmp_path / 'out', plots=False)
    m = json.loads((tmp_path / 'out' / 'metrics.json').read_text())
    check_known_metrics(m)
    assert m['min_clearance'] is None and m['clearance_source'] is None
    assert m['time_blocked'] == 0.0 and m['contacts'] is None
    assert m['clearance']['robot_radius'] == 0.2
    assert m['clearance']['robot_radius_source'].startswith('default 0.2 m')
    assert 'robot radius (default 0.2 m' in analyze.report(result)
    assert np.isfinite(m['tracking']['cross_track_rms'])
