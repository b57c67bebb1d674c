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

"""The ``path_publisher`` node as its own process, and its file readers in process."""

import math
import subprocess

from nav_msgs.msg import Path
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import find_executable, ros_env, TestNode
from rosgraph_msgs.msg import Clock

from mpc_follower.conversions import quaternion_to_yaw
from mpc_follower.core.paths import make_path
from mpc_follower.nodes.path_publisher import load_path_file, PathFileError

LATE_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def received_points(msg):
    """Return (M, 3) [x, y, yaw] straight from the message fields."""
    return np.array([[p.pose.position.x, p.pose.position.y,
                      quaternion_to_yaw(p.pose.orientation)] for p in msg.poses])


def tangent(xy):
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    return np.append(yaw, yaw[-1])


def assert_same_yaw(a, b):
    np.testing.assert_allclose(np.cos(a - b), 1.0, atol=1e-9)


def late_path(domain_id, node, timeout=30.0):
    """Subscribe only after the node says it published; return the path received."""
    assert node.wait_for_output('published', timeout), node.describe()
    with TestNode(domain_id) as probe:
        got = probe.subscribe(Path, 'path', LATE_QOS)
        assert probe.wait_for(lambda: len(got) >= 1, timeout), node.describe()
        return got.last


def test_late_subscriber_gets_the_default_sine(domain_id, node_processes):
    node = node_processes.start('path_publisher')
    msg = late_path(domain_id, node)
    expected = make_path('sine')
    pts = received_points(msg)
    assert msg.header.frame_id == 'odom'
    assert all(p.header.frame_id == 'odom' for p in msg.poses)
    np.testing.assert_allclose(pts[:, :2], expected, atol=1e-12)
    assert_same_yaw(pts[:, 2], tangent(expected))
    assert node.running()
    assert node.stop() == 0, node.describe()


@pytest.mark.parametrize('shape, shape_params, kwargs', [
    ('figure_eight', '{radius: 1.5, points: 120}', {'radius': 1.5, 'points': 120}),
    ('cusp', '{"length": 2.0, "radius": 1.0}', {'length': 2.0, 'radius': 1.0}),
])
def test_shapes_with_params_offset_and_frame(domain_id, node_processes, shape, shape_params,
                                             kwargs):
    ox, oy, oyaw = 1.0, -2.0, math.pi / 2
    node = node_processes.start('path_publisher', params={
        'shape': shape, 'shape_params': shape_params, 'frame_id': 'map',
        'offset_x': ox, 'offset_y': oy, 'offset_yaw': oyaw})
    msg = late_path(domain_id, node)
    assert msg.header.frame_id == 'map'
    base = make_path(shape, **kwargs)
    # Rotating by +90 degrees maps (x, y) to (-y, x).
    xy = np.column_stack([-base[:, 1] + ox, base[:, 0] + oy])
    pts = received_points(msg)
    np.testing.assert_allclose(pts[:, :2], xy, atol=1e-9)
    if base.shape[1] == 3:  # the cusp's given headings, rotated; not the tangent
        assert_same_yaw(pts[:, 2], base[:, 2] + oyaw)
        assert not np.allclose(np.cos(pts[:, 2] - tangent(xy)), 1.0)
    else:
        assert_same_yaw(pts[:, 2], tangent(xy))
    assert node.stop() == 0, node.describe()


def test_csv_and_yaml_files(domain_id, node_processes, tmp_path):
    csv_file = tmp_path / 'path.csv'
    csv_file.write_text('# a comment\nyaw, x, y\n0.0, 0, 0\n0.5, 1.0, 0.5\n\n1.0, 2.0, 1.5\n')
    yaml_file = tmp_path / 'path.yaml'
    yaml_file.write_text('- {x: 0.0, y: 0.0}\n- {x: 1.0, y: 0.0}\n- {x: 1.0, y: 2.0}\n')
    csv_node = node_processes.start('path_publisher', params={'file': str(csv_file)})
    yaml_node = node_processes.start('path_publisher', params={'file': str(yaml_file)},
                                     ros_args=['-r', 'path:=path_yaml'])
    msg = late_path(domain_id, csv_node)
    pts = received_points(msg)
    np.testing.assert_allclose(pts, [[0, 0, 0], [1.0, 0.5, 0.5], [2.0, 1.5, 1.0]], atol=1e-12)
    assert yaml_node.wait_for_output('published', 30), yaml_node.describe()
    with TestNode(domain_id) as probe:
        got = probe.subscribe(Path, 'path_yaml', LATE_QOS)
        assert probe.wait_for(lambda: len(got) >= 1, 30), yaml_node.describe()
    pts = received_points(got.last)
    np.testing.assert_allclose(pts[:, :2], [[0, 0], [1, 0], [1, 2]], atol=1e-12)
    assert_same_yaw(pts[:, 2], [0.0, math.pi / 2, math.pi / 2])
    assert csv_node.stop() == 0 and yaml_node.stop() == 0


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def test_republish_period_on_sim_time(domain_id, node_processes):
    """
    On sim time, republish_period 0.2 s publishes once per 0.2 s of /clock.

    The probe owns /clock: it steps 50 ms at a time and at each 0.2 s waits for the path
    stamped then, so the count is exact however loaded the machine is.
    """
    node = node_processes.start('path_publisher', params={
        'shape': 'straight_line', 'republish_period': 0.2, 'use_sim_time': True})
    step, period, end = 50_000_000, 200_000_000, 1_000_000_000
    with TestNode(domain_id) as probe:
        got = probe.subscribe(Path, 'path', QoSProfile(
            depth=50, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        clock_pub = probe.create_publisher(Clock, '/clock', 10)
        assert probe.wait_for_subscribers(clock_pub, 1, 30), node.describe()
        assert probe.wait_for(lambda: len(got) >= 1, 30), node.describe()

        def clock_at(t):
            clock_pub.publish(Clock(clock=Time(nanoseconds=t).to_msg()))
            return True

        for t in range(step, end + 1, step):
            clock_at(t)
            if t % period == 0:   # the clock again each spin (it is best effort)
                assert probe.wait_for(lambda: clock_at(t) and any(
                    stamp_ns(m) == t for m in got.messages), 30), (t, node.describe())
    stamps = [stamp_ns(m) for m in got.messages]
    # The first at start (sim time 0: no clock yet), then one for each period, in order.
    assert stamps == [0] + list(range(period, end + 1, period)), stamps
    np.testing.assert_allclose(received_points(got.last)[:, :2], make_path('straight_line'))
    assert node.stop() == 0, node.describe()


def test_integer_values_for_float_parameters(domain_id, node_processes):
    node = node_processes.start('path_publisher', params={
        'shape': 'straight_line', 'republish_period': 1, 'offset_x': 2})
    with TestNode(domain_id) as probe:
        got = probe.subscribe(Path, 'path', LATE_QOS)
        assert probe.wait_for(lambda: len(got) >= 2, 30), node.describe()
    expected = make_path('straight_line') + [2.0, 0.0]
    np.testing.assert_allclose(received_points(got.last)[:, :2], expected, atol=1e-12)
    assert node.running(), node.describe()
    assert node.stop() == 0, node.describe()


@pytest.mark.parametrize('params, message', [
    ({'file': '/nonexistent/path.csv'}, 'cannot read'),
    ({'file': 'BAD_CSV'}, 'line 3: not a number'),
    ({'shape': 'spiral'}, "unknown path 'spiral'"),
    ({'shape': 'circle', 'shape_params': '{diameter: 2}'}, 'diameter'),
    ({'shape': 'circle', 'shape_params': '{radius: 0}'},
     'gives no valid path: path: needs at least two distinct points, all points coincide'),
    ({'shape': 'straight_line', 'offset_x': 1e12}, 'gives no valid path: path: coordinates'),
])
def test_bad_input_exits_1_with_a_clear_message(domain_id, node_processes, tmp_path, params,
                                                message):
    if params.get('file') == 'BAD_CSV':
        bad = tmp_path / 'bad.csv'
        bad.write_text('x,y\n0,0\n1,oops\n')
        params = {'file': str(bad)}
    node = node_processes.start('path_publisher', params=params)
    assert node.wait(30) == 1, node.describe()
    assert message in node.output(), node.describe()
    assert 'Traceback' not in node.output()


# --------------------------------------------------------------------------- readers


def test_csv_without_header_and_yaml_forms(tmp_path):
    f = tmp_path / 'a.csv'
    f.write_text('0,0\n1,1\n2,0\n')
    np.testing.assert_array_equal(load_path_file(str(f)), [[0, 0], [1, 1], [2, 0]])
    f = tmp_path / 'b.CSV'
    f.write_text('t,x,y,v\n0,5,6,1\n1,7,8,1\n')  # extra columns, selected by name
    np.testing.assert_array_equal(load_path_file(str(f)), [[5, 6], [7, 8]])
    f = tmp_path / 'c.yml'
    f.write_text('points:\n  - [0, 0, 0.1]\n  - [1, 0, 0.2]\n')
    np.testing.assert_array_equal(load_path_file(str(f)), [[0, 0, 0.1], [1, 0, 0.2]])


@pytest.mark.parametrize('name, text, message', [
    ('one.csv', 'x,y\n1,2\n', 'at least 2 points'),
    ('mixed.csv', '0,0\n1,1,0.5\n', 'every point has a yaw or none'),
    ('wide.csv', '0,0,0,0\n1,1,1,1\n', 'expected x,y or x,y,yaw'),
    ('nan.csv', '0,0\nnan,1\n', 'point 1 is not finite'),
    ('empty.csv', '\n', 'no points'),
    ('header.csv', 'a,b,c,d\n0,0,0,0\n', 'names no x and y'),
    ('broken.yaml', '- [0, 0\n- [1', 'not valid YAML'),
    ('scalar.yaml', '42\n', 'expected a list of points'),
    ('dict.yaml', 'foo: []\n', 'needs a "points" list'),
    ('nox.yaml', '- {y: 1}\n- {x: 1, y: 2}\n', 'point 0 needs x and y'),
    ('word.yaml', '- [0, zero]\n- [1, 1]\n', 'point 0: not a number'),
    ('path.txt', '0,0\n1,1\n', 'unknown path file type'),
])
def test_bad_files_raise_path_file_error(tmp_path, name, text, message):
    f = tmp_path / name
    f.write_text(text)
    with pytest.raises(PathFileError, match=message):
        load_path_file(str(f))


def test_csv_errors_name_the_file_line_counting_comments_and_blanks(tmp_path):
    f = tmp_path / 'commented.csv'
    f.write_text('# a path\n\nx,y\n0,0\n# skipped\n1,oops\n')
    with pytest.raises(PathFileError, match=r'line 6: not a number'):
        load_path_file(str(f))
    f.write_text('# no header\n0,0\n\n1,1,1,1\n')
    with pytest.raises(PathFileError, match=r'line 4: expected x,y or x,y,yaw'):
        load_path_file(str(f))


def test_binary_file_is_an_error(tmp_path):
    f = tmp_path / 'bin.csv'
    f.write_bytes(b'\xff\xfe\x00\x81')
    with pytest.raises(PathFileError, match='not a text file'):
        load_path_file(str(f))


def test_help_describes_the_file_formats_and_its_examples_load(domain_id, tmp_path):
    result = subprocess.run([find_executable('path_publisher'), '--help'], capture_output=True,
                            text=True, timeout=60, env=ros_env(domain_id, {
                                'ROS_LOG_DIR': str(tmp_path / 'ros_log')}))
    assert result.returncode == 0, result.stderr
    out = result.stdout
    for text in ('path files (file:=PATH', '.csv', 'x,y or x,y,yaw', 'header',
                 '.yaml, .yml', '{x: .., y: .., yaw: ..}', 'points (or poses)',
                 'at least 2 points'):
        assert text in out, (text, out)
    # The two example files side by side under '# path.csv' and '# path.yaml' load.
    lines = out.splitlines()
    top = next(k for k, line in enumerate(lines) if line.strip().startswith('# path.csv'))
    column = lines[top].index('# path.yaml')
    block = lines[top + 1:next(k for k in range(top, len(lines)) if not lines[k].strip())]
    (tmp_path / 'path.csv').write_text('\n'.join(line[:column].strip() for line in block))
    (tmp_path / 'path.yaml').write_text('\n'.join(line[column:] for line in block))
    csv_points = load_path_file(str(tmp_path / 'path.csv'))
    yaml_points = load_path_file(str(tmp_path / 'path.yaml'))
    assert csv_points.shape == (3, 3) and yaml_points.shape == (3, 2)
    np.testing.assert_allclose(csv_points[:, :2], yaml_points)
