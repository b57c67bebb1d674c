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
``analyze`` on synthesized bags whose trajectory, command timing and bounds are known.

The bags are written two ways: with the project's ``bagio.BagWriter`` (what the recorder
uses) and with the rosbags library's own rosbag2 MCAP writer (a bag that is not ours), both
from messages serialized by rclpy.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import subprocess
import sys

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist
from nav_msgs.msg import Odometry, Path as PathMsg
import numpy as np
import pytest
from rclpy.serialization import serialize_message

from mpc_follower import bagio
from mpc_follower.tools import analyze
from mpc_follower.tools.analysis.table import format_table
from mpc_follower.tools.units import format_quantity

PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
WALL0 = 1_700_000_000_000_000_000   # receive (wall) clock of the bag, ns
RTF = 4.0                           # simulated seconds per wall second
SIM0 = 100.0                        # simulated time of the first sample, s
OFFSET = 0.12                       # lateral offset of the robot from the path, m
DURATION = 20.0                     # s of simulated time
TYPES = {'/odom': 'nav_msgs/msg/Odometry', '/path': 'nav_msgs/msg/Path',
         '/cmd_vel': 'geometry_msgs/msg/Twist',
         '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
         '/mpc_follower/predicted_path': 'nav_msgs/msg/Path'}


def stamp(t: float) -> Time:
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def wall_ns(sim_t: float) -> int:
    """Wall-clock time at which a message of simulated time sim_t was sent."""
    return WALL0 + int(round((sim_t - SIM0) / RTF * 1e9))


def sim_clock_ns(sim_t: float) -> int:
    """Return the simulated time a node on /clock (50 Hz) sees shortly after sim_t."""
    return int(math.floor(round(sim_t / 0.02, 6)) * 20_000_000)


def odom(t: float, x: float, y: float, yaw: float) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp(t)
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.orientation.z = math.sin(yaw / 2)
    msg.pose.pose.orientation.w = math.cos(yaw / 2)
    return msg


def path(points: np.ndarray) -> PathMsg:
    msg = PathMsg()
    msg.header.frame_id = 'odom'
    for x, y in points:
        pose = PoseStamped()
        pose.pose.position.x = float(x)
        pose.pose.position.y = float(y)
        msg.poses.append(pose)
    return msg


def twist(v: float, w: float) -> Twist:
    msg = Twist()
    msg.linear.x = v
    msg.angular.z = w
    return msg


def diagnostics(t: float, solve_time: float, status: str) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp(t)
    values = {'status': status, 'solve_time': f'{solve_time:.6g}', 'max_linear_vel': '0.5',
              'min_linear_vel': '0', 'max_angular_vel': '1'}
    msg.status = [DiagnosticStatus(name='controller: path follower', values=[
        KeyValue(key=k, value=v) for k, v in values.items()])]
    return msg


def scenario_messages() -> list[tuple[str, float, object]]:
    """
    Messages of a known run, in order: (topic, simulated send time s, message).

    The path is y = 0 for x in [0, 10]; the robot drives x = 0.5 t at y = OFFSET, so the
    cross-track error is OFFSET throughout. Commands come at 20 Hz with intervals
    alternating 40 / 60 ms (std 10 ms, on the 50 Hz /clock ticks); command 100 has
    v = 0.6 > 0.5 (one violation) and command 150 has w = -1.2 (one more). Diagnostics at
    10 Hz carry solve times 1..200 ms, the last two with status goal_reached.
    """
    out = []
    out.append(('/path', SIM0 - 0.005, path(np.column_stack(
        [np.linspace(0.0, 10.0, 101), np.zeros(101)]))))
    for k in range(int(DURATION * 50) + 1):           # odometry at 50 Hz
        t = SIM0 + k / 50.0
        out.append(('/odom', t, odom(t, 0.5 * (t - SIM0), OFFSET, 0.0)))
    t = SIM0
    for k in range(400):                              # 20 s of commands
        v, w = 0.5, 0.0
        if k == 100:
            v = 0.6
        if k == 150:
            w = -1.2
        out.append(('/cmd_vel', t, twist(v, w)))
        t += 0.04 if k % 2 == 0 else 0.06
    for k in range(200):                              # diagnostics at 10 Hz
        t = SIM0 + 0.1 * k
        status = 'goal_reached' if k >= 198 else 'ok'
        out.append(('/diagnostics', t, diagnostics(t, 1e-3 * (k + 1), status)))
    out.append(('/mpc_follower/predicted_path', SIM0 + 1.0,
                path(np.array([[0.0, 0.0], [1.0, 0.0]]))))
    out.sort(key=lambda item: item[1])
    return out


def write_bagio(bag: Path, messages: list, flush_every: int = 0) -> Path:
    """
    Write a bag with the project's BagWriter; return the bag directory.

    Times as our recorder with use_sim_time writes them: the log time is the coarse
    simulated clock, the publish time the sender's wall clock. Before /clock runs (the path,
    sent before SIM0) the log time is the wall clock: bigger than every later one, so only
    the bag's order says that the path came first.
    """
    writer = bagio.BagWriter(bag, chunk_size=16 * 1024)
    for name, type_name in TYPES.items():
        writer.add_topic(name, type_name)
    for i, (topic, t, msg) in enumerate(messages):
        log_time = wall_ns(t) if t < SIM0 else sim_clock_ns(t)
        writer.write(topic, serialize_message(msg), log_time, wall_ns(t))
        if flush_every and i % flush_every == 0:
            writer.flush()
    writer.close()
    return bag


def write_rosbags(bag: Path, messages: list) -> Path:
    """
    Write the same bag with rosbags' rosbag2 MCAP writer (a writer we did not write).

    It has one time per message: the wall clock.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {name: writer.add_connection(name, t, typestore=store)
                 for name, t in TYPES.items()}
        for topic, t, msg in messages:
            writer.write(conns[topic], wall_ns(t), serialize_message(msg))
    return bag


@pytest.fixture(scope='module')
def messages():
    return scenario_messages()


@pytest.fixture(scope='module')
def bag(tmp_path_factory, messages):
    return write_bagio(tmp_path_factory.mktemp('bags') / 'run', messages)


def check_known_metrics(m: dict) -> None:
    tr = m['tracking']
    assert tr['cross_track_rms'] == pytest.approx(OFFSET, abs=1e-9)
    assert tr['cross_track_max'] == pytest.approx(OFFSET, abs=1e-9)
    assert tr['heading_rms'] == pytest.approx(0.0, abs=1e-9)
    assert tr['samples'] == 1001
    assert tr['duration'] == pytest.approx(DURATION, abs=1e-6)
    assert tr['distance_travelled'] == pytest.approx(10.0, abs=1e-6)
    # 0.12 m off the path: never within 0.05 m of it, nor within 0.1 m of the goal.
    assert tr['convergence_time'] is None
    assert not tr['goal_reached']
    cmd = m['commands']
    assert cmd['count'] == 400
    assert cmd['rate_hz'] == pytest.approx(20.0, rel=1e-3)
    assert cmd['interval_std'] == pytest.approx(0.010, abs=2e-5)
    assert cmd['interval_p99'] == pytest.approx(0.060, abs=2e-5)
    solve = m['controller']['solve_time']
    # The last two ticks say goal_reached: no solve, not counted.
    assert solve['count'] == 198
    assert solve['p50'] == pytest.approx(np.percentile(np.arange(1, 199) * 1e-3, 50.0))
    assert solve['p99'] == pytest.approx(np.percentile(np.arange(1, 199) * 1e-3, 99.0))
    assert m['controller']['goal_reached']
    assert m['controller']['time_to_goal'] == pytest.approx(19.8, abs=1e-6)
    assert m['topics'] == {'odom': '/odom', 'path': '/path', 'cmd': '/cmd_vel',
                           'diagnostics': '/diagnostics'}
    assert m['time_base'] == 'header stamps'


def test_known_metrics_and_plots(bag, tmp_path):
    out = tmp_path / 'out'
    result = analyze.analyze_bag(bag, output=out)
    m = json.loads((out / 'metrics.json').read_text())
    check_known_metrics(m)
    assert m['bounds']['source'] == 'diagnostics'
    assert m['bound_violations'] == {'linear': 1, 'angular': 1, 'total': 2,
                                     'fraction': pytest.approx(2 / 400)}
    assert not m['truncated'] and m['warnings'] == []
    assert [p.name for p in result.plots] == list(analyze.PLOT_FILES)
    for p in result.plots:
        data = p.read_bytes()
        assert data.startswith(PNG_MAGIC) and len(data) > 10_000, p


def test_goal_and_convergence_with_tolerances(bag, tmp_path):
    result = analyze.analyze_bag(bag, output=tmp_path, plots=False, convergence_threshold=0.2,
                                 convergence_hold=1.0, goal_tolerance=0.16)
    tr = result.metrics['tracking']
    assert tr['convergence_time'] == pytest.approx(0.0)
    assert tr['cross_track_rms_converged'] == pytest.approx(OFFSET)
    # Within 0.16 m of (10, 0) at y = OFFSET once x >= 10 - sqrt(0.16^2 - OFFSET^2), x = 0.5 t.
    first = math.ceil((10.0 - math.sqrt(0.16 ** 2 - OFFSET ** 2)) / 0.5 * 50.0) / 50.0
    assert tr['goal_reached'] and tr['time_to_goal'] == pytest.approx(first, abs=1e-6)
    assert not list(tmp_path.glob('*.png'))


def test_bounds_from_options_override(bag, tmp_path):
    result = analyze.analyze_bag(bag, output=tmp_path, plots=False,
                                 bounds={'max_linear_vel': 0.55, 'max_angular_vel': 1.5})
    assert result.metrics['bounds']['max_linear_vel'] == 0.55
    assert result.metrics['bounds']['min_linear_vel'] == 0.0       # still from diagnostics
    assert result.metrics['bound_violations']['linear'] == 1
    assert result.metrics['bound_violations']['angular'] == 0


def test_bag_written_by_rosbags_single_mcap_file(tmp_path, messages):
    bag = write_rosbags(tmp_path / 'theirs', messages)
    mcap_files = list(bag.glob('*.mcap'))
    assert len(mcap_files) == 1
    out = tmp_path / 'out'
    # The .mcap file alone (no metadata.yaml) is a bag too.
    result = analyze.analyze_bag(mcap_files[0], output=out, plots=False)
    check_known_metrics(result.metrics)
    assert (out / 'metrics.json').is_file()


def test_truncated_bag(tmp_path, messages):
    bag = write_bagio(tmp_path / 'cut', messages, flush_every=50)
    mcap = next(bag.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])             # the recorder was killed mid-run
    result = analyze.analyze_bag(bag, plots=True)
    m = result.metrics
    assert m['truncated']
    assert any('truncated' in w for w in m['warnings'])
    tr = m['tracking']
    # What was read is the start of the run, and its metrics are the same.
    assert 100 < tr['samples'] < 1001
    assert tr['cross_track_rms'] == pytest.approx(OFFSET, abs=1e-9)
    assert tr['duration'] == pytest.approx((tr['samples'] - 1) / 50.0, abs=1e-6)
    assert (bag / 'metrics.json').is_file()
    assert all(p.read_bytes().startswith(PNG_MAGIC) for p in result.plots)


def test_command_line(bag, tmp_path):
    json_path = tmp_path / 'm.json'
    proc = subprocess.run(
        [sys.executable, '-m', 'mpc_follower.tools.analyze', str(bag), '--output',
         str(tmp_path), '--no-plots', '--json', str(json_path), '--odom-topic', '/odom',
         '--max-linear-vel', '0.7'], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'cross-track error RMS' in proc.stdout and '12.0 cm' in proc.stdout
    m = json.loads(json_path.read_text())
    assert m['bound_violations']['linear'] == 0
    assert not list(tmp_path.glob('*.png'))
    bad = subprocess.run([sys.executable, '-m', 'mpc_follower.tools.analyze', str(bag),
                          '--odom-topic', '/nope', '--no-plots', '--output', str(tmp_path)],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 1 and '/nope' in bad.stderr


def test_bag_without_path_is_an_error(tmp_path, messages):
    bag = write_bagio(tmp_path / 'nopath', [m for m in messages if m[0] != '/path'])
    with pytest.raises(analyze.BagError, match='path'):
        analyze.analyze_bag(bag, plots=False)


def test_time_zero_is_the_first_motion_command(tmp_path, messages):
    # The robot waits 5 s, 0.5 m off the path and commanded to stand still, before the
    # known run: that wait is not tracking.
    wait = [('/odom', SIM0 - 5.0 + k / 50.0, odom(SIM0 - 5.0 + k / 50.0, 0.0, 0.5, 0.0))
            for k in range(250)]
    wait += [('/cmd_vel', SIM0 - 5.0 + k / 20.0, twist(0.0, 0.0)) for k in range(100)]
    path_first = [(m[0], SIM0 - 5.5, m[2]) for m in messages if m[0] == '/path']
    rest = [m for m in messages if m[0] != '/path']
    bag = write_bagio(tmp_path / 'wait', sorted(path_first + wait + rest, key=lambda m: m[1]))
    m = analyze.analyze_bag(bag, plots=False).metrics
    assert m['time_zero'] == pytest.approx(SIM0)
    assert m['odom_samples_not_tracked'] == 250
    assert m['tracking']['samples'] == 1001
    assert m['tracking']['cross_track_max'] == pytest.approx(OFFSET, abs=1e-9)
    assert m['commands']['count'] == 400


def test_time_zero_is_the_first_motion_when_the_first_commands_are_missing(tmp_path,
                                                                           messages):
    # A wait where the run starts, but the recorder found the commands 2 s late: the first
    # motion in the odometry starts the tracking, not the first command in the bag.
    wait = [('/odom', SIM0 - 5.0 + k / 50.0, odom(SIM0 - 5.0 + k / 50.0, 0.0, OFFSET, 0.0))
            for k in range(250)]
    path_first = [(m[0], SIM0 - 5.5, m[2]) for m in messages if m[0] == '/path']
    rest = [m for m in messages if m[0] != '/path' and
            not (m[0] == '/cmd_vel' and m[1] < SIM0 + 2.0)]
    bag = write_bagio(tmp_path / 'late', sorted(path_first + wait + rest, key=lambda m: m[1]))
    m = analyze.analyze_bag(bag, plots=False).metrics
    assert m['time_zero'] == pytest.approx(SIM0)
    assert m['tracking']['samples'] == 1001
    assert m['commands']['count'] < 400


def square_lap_messages(copy_at: float | None) -> list[tuple[str, float, object]]:
    """
    Return a closed 4 m square lap driven exactly at 0.5 m/s, then 5 s at the goal.

    The path is sent at the start and, unchanged, once more at ``copy_at`` s (a republished
    path), unless that is None. Odometry at 10 Hz, commands at 20 Hz (zero once the lap
    is done).
    """
    corners = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [0.0, 0.0]])
    points = np.vstack([np.linspace(a, b, 41)[:-1] for a, b in zip(corners, corners[1:])]
                       + [corners[-1:]])
    lap = 16.0 / 0.5
    out = [('/path', SIM0 - 0.005, path(points))]
    if copy_at is not None:
        out.append(('/path', SIM0 + copy_at, path(points)))
    for k in range(int((lap + 5.0) * 10) + 1):
        t = SIM0 + k / 10.0
        s = min(0.5 * k / 10.0, 16.0)
        side = min(int(s // 4.0), 3)
        a, b = corners[side], corners[side + 1]
        x, y = a + (b - a) * (s - 4.0 * side) / 4.0
        yaw = math.atan2(*(b - a)[::-1])
        out.append(('/odom', t, odom(t, float(x), float(y), yaw)))
    for k in range(int((lap + 5.0) * 20)):
        t = SIM0 + k / 20.0
        out.append(('/cmd_vel', t, twist(0.5 if t - SIM0 < lap else 0.0, 0.0)))
    out.sort(key=lambda item: item[1])
    return out


def test_republished_path_is_one_run_that_ends_at_the_goal(tmp_path):
    bag = write_bagio(tmp_path / 'lap', square_lap_messages(copy_at=31.0))
    m = analyze.analyze_bag(bag, plots=False).metrics
    once = analyze.analyze_bag(write_bagio(tmp_path / 'once', square_lap_messages(None)),
                               plots=False).metrics
    tr = m['tracking']
    assert m['paths_received'] == 2 and once['paths_received'] == 1
    # The copy changes nothing: the same metrics as with the path sent once.
    assert tr == once['tracking']
    # One run over the whole lap: the copy did not restart the progress at the start.
    assert tr['goal_reached']
    assert tr['path_length'] == pytest.approx(16.0)
    assert tr['final_progress'] == pytest.approx(16.0 - 0.1, abs=0.1 + 1e-9)
    assert tr['cross_track_max'] == pytest.approx(0.0, abs=1e-9)
    # Heading errors only where the path's yaw turns at the corners (< 10 deg RMS).
    assert 0.0 < math.degrees(tr['heading_rms']) < 10.0
    # The goal is first within 0.1 m of the end (s >= 15.9 m, at 31.8 s, or 31.9 s by float
    # rounding); the window ends where the robot comes to rest there, at the end of the lap
    # (32 s); the 5 s standing there are not tracked.
    t_goal = tr['time_to_goal']
    assert t_goal == pytest.approx(31.85, abs=0.06)
    assert tr['duration'] == pytest.approx(32.0, abs=1e-9)
    assert tr['samples'] == 321
    assert tr['final_distance_to_goal'] == pytest.approx(0.0, abs=1e-9)
    assert m['after_goal'] == {'samples': 371 - tr['samples'],
                               'duration': pytest.approx(5.0, abs=1e-6)}


def test_a_changed_path_restarts_the_tracking(tmp_path):
    messages = square_lap_messages(copy_at=31.0)
    shifted = [(topic, t, path(np.array([[0.0, 0.0], [2.0, 0.0]])) if t > SIM0 else msg)
               if topic == '/path' else (topic, t, msg) for topic, t, msg in messages]
    m = analyze.analyze_bag(write_bagio(tmp_path / 'new', shifted), plots=False).metrics
    # From 31 s on the robot (near (0, 0.5)) follows the 2 m line: its length and end count.
    assert m['tracking']['path_length'] == pytest.approx(2.0)
    assert not m['tracking']['goal_reached']
    assert m['after_goal'] == {'samples': 0, 'duration': 0.0}


def test_command_timing_on_the_recording_clock(tmp_path, messages):
    # Sim-time run: the wall-clock publish times of the commands jitter by +-3 ms (12 ms
    # of simulated time at RTF 4), while the recorder's log times (its simulated clock)
    # step with the controller's ticks.
    writer = bagio.BagWriter(tmp_path / 'jitter')
    for name, type_name in TYPES.items():
        writer.add_topic(name, type_name)
    for i, (topic, t, msg) in enumerate(messages):
        log_time = wall_ns(t) if t < SIM0 else sim_clock_ns(t)
        jitter = (3_000_000 if i % 3 == 0 else -3_000_000) if topic == '/cmd_vel' else 0
        writer.write(topic, serialize_message(msg), log_time, wall_ns(t) + jitter)
    writer.close()
    cmd = analyze.analyze_bag(tmp_path / 'jitter', plots=False).metrics['commands']
    assert cmd['clock'].startswith('log time')
    assert cmd['interval_std'] == pytest.approx(0.010, abs=1e-6)
    assert cmd['interval_max'] == pytest.approx(0.060, abs=1e-6)
    # A bag with only wall-clock times (rosbags): the send times are mapped onto the stamps.
    theirs = analyze.analyze_bag(write_rosbags(tmp_path / 'theirs', messages), plots=False)
    assert theirs.metrics['commands']['clock'].startswith('send time interpolated')
    assert 'command times from' in analyze.report(theirs)


@pytest.mark.parametrize('value, unit, text', [
    (1.62e-15, 's', '< 0.001 ms'),      # a jitter of float noise (printed 1.62e-12 ms once)
    (10.8, 'm', '10.8 m'),              # a distance of metres (printed 1.08e+03 cm once)
    (0.12, 'm', '12.0 cm'),
    (0.00205, 'm', '2.05 mm'),
    (0.9996, 'm', '1.00 m'),            # rounds up into the next unit
    (0.009996, 'm', '1.00 cm'),
    (-0.5, 'm', '-50.0 cm'),
    (0.000208, 's', '0.208 ms'),
    (0.075, 's', '75.0 ms'),
    (192.4, 's', '192 s'),
    (3874.2, 's', '3874 s'),            # no digit before the point is rounded away
    (math.radians(2.0), 'rad', '2.00 deg'),
    (20.0, 'Hz', '20.0 Hz'),
    (0.0, 'm', '0 m'),
    (0.0, 'rad', '0 deg'),
    (None, 's', '-'),
    (math.nan, 's', '-'),
    (True, '', 'yes'),
    (np.int64(1001), '', '1001'),
])
def test_format_quantity(value, unit, text):
    assert format_quantity(value, unit) == text


def test_format_quantity_never_uses_an_exponent():
    for exponent in range(-18, 10):
        for unit in ('m', 's', 'rad', 'Hz'):
            for sign in (1.0, -1.0):
                text = format_quantity(sign * 1.234 * 10.0 ** exponent, unit)
                assert 'e' not in text.split()[0].lower(), (exponent, unit, text)


def table_rows(document: dict) -> dict[str, str]:
    """Return the printed table's rows, name -> value."""
    rows = (line.split('  ', 1) for line in format_table(document).splitlines())
    return {name.strip(): value.strip() for name, value in rows}


def test_table_prints_every_figure_in_its_unit(bag, tmp_path):
    document = analyze.analyze_bag(bag, output=tmp_path, plots=False).metrics
    rows = table_rows(document)
    assert rows['cross-track error RMS'] == '12.0 cm'
    assert rows['command interval std (jitter)'] == '10.0 ms'
    assert rows['command interval p99'] == '60.0 ms'
    assert rows['duration'] == '20.0 s'
    assert rows['path length'] == '10.0 m'
    document['commands']['interval_std'] = 1.62e-15
    document['tracking']['final_distance_to_goal'] = 10.8
    rows = table_rows(document)
    assert rows['command interval std (jitter)'] == '< 0.001 ms'
    assert rows['final distance to goal'] == '10.8 m'


def converging_messages() -> list[tuple[str, float, object]]:
    """
    Return the known run, converging: 150 mm off at the start, 0.3 mm after a few seconds.

    And one command (v = 0.3) 3 s after the last odometry, outside the tracked span.
    """
    out = []
    for topic, t, msg in scenario_messages():
        if topic == '/odom':
            y = 0.15 * math.exp(-(t - SIM0) / 0.5) + 0.0003
            msg = odom(t, 0.5 * (t - SIM0), y, 0.0)
        out.append((topic, t, msg))
    out.append(('/cmd_vel', SIM0 + DURATION + 3.0, twist(0.3, 0.0)))
    return out


def test_plots_show_the_settled_millimetres_and_every_command(tmp_path, monkeypatch):
    from mpc_follower.tools.analysis import plots
    figures = {}
    save = plots._save

    def keep(fig, path):
        figures[path.name] = fig
        return save(fig, path)

    monkeypatch.setattr(plots, '_save', keep)
    bag = write_bagio(tmp_path / 'converging', converging_messages())
    result = analyze.analyze_bag(bag, output=tmp_path / 'out')
    assert result.metrics['tracking']['convergence_time'] is not None
    # The cross-track error on a log scale in mm: the transient (150 mm) and the settled
    # 0.3 mm are both inside the axis, each far from its ends.
    error_axes = figures['tracking_error.png'].axes
    log_axes = [ax for ax in error_axes if ax.get_yscale() == 'log']
    assert len(log_axes) == 1 and 'mm' in log_axes[0].get_ylabel()
    bottom, top = log_axes[0].get_ylim()
    assert bottom < 0.3 < 1.0 < 150.0 < top
    drawn = np.concatenate([line.get_ydata() for line in log_axes[0].lines
                            if line.get_label() == '|cross-track error|'])
    assert drawn.min() == pytest.approx(0.3, rel=0.01) and drawn.max() > 140.0
    # The commands as sent: the late one inside the time axis, the largest one not clipped.
    v_axis = figures['commands.png'].axes[0]
    left, right = v_axis.get_xlim()
    v_line = next(line for line in v_axis.lines if line.get_label() == 'v command')
    times = np.asarray(v_line.get_xdata())
    values = np.asarray(v_line.get_ydata())
    assert (values == 0.3).sum() == 1
    assert left <= times.min() and times[values == 0.3].max() <= right
    assert values.max() == pytest.approx(0.6) and v_axis.get_ylim()[1] >= 0.6
