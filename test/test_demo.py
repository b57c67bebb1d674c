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
The ``demo`` command end to end: every node as its own process, a bag, metrics, cleanup.

The figure-eight demo, checked end to end (domain, bag, analysis, plots), runs beside two CPU
hogs in ``test_demo_busy.py``: one run checks it all, on the harder machine.

The bag is read back with rosbags (a reader we did not write); that no process outlives the
demo is checked by the pids it reports and by scanning /proc for any process whose
environment carries the run's own ROS log folder.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import pytest
from ros_helpers import DIE_WITH_PARENT, find_executable, TestNode
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores

from mpc_follower import graph
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.tools import demo, demo_graph, processes

DEADLINE = 300.0     # s (wall) a demo run may take before the test gives up: not a figure


def run_name(output: str) -> tuple[list[int], Path, Path]:
    """Return the child pids, the bag folder and the log folder a demo printed."""
    pids = [int(p) for p in re.findall(r'started \w+ \(pid (\d+)\)', output)]
    logs = Path(re.search(r'logs in (\S+)', output).group(1))
    bag = logs.with_name(logs.name[:-len('_logs')])
    return pids, bag, logs


def survivors(pids: list[int], log_dir: Path) -> list[str]:
    """Return a description of every process still alive from the demo's run."""
    alive = []
    for pid in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError, FileNotFoundError):
            os.kill(pid, 0)
            state = Path(f'/proc/{pid}/stat').read_text().split()[2]
            if state != 'Z':
                alive.append(f'pid {pid} ({state})')
    marker = f'ROS_LOG_DIR={log_dir}/ros_log'.encode()
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) == os.getpid():
            continue
        with contextlib.suppress(OSError):
            if marker in (entry / 'environ').read_bytes().split(b'\0'):
                alive.append(f'pid {entry.name}: {(entry / "cmdline").read_bytes()!r}')
    return alive


def read_with_rosbags(bag: Path) -> dict[str, list]:
    """Decode every odometry and command message with rosbags: {topic: [messages]}."""
    store = get_typestore(Stores.ROS2_JAZZY)
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=store) as reader:
        wanted = [c for c in reader.connections if c.topic in ('/odom', '/cmd_vel', '/path')]
        for conn, _, raw in reader.messages(connections=wanted):
            out.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return out


def start_demo(tmp_path: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [find_executable('demo'), '--output', str(tmp_path), *args], stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, start_new_session=True, preexec_fn=DIE_WITH_PARENT,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', MPLBACKEND='Agg'))


@contextlib.contextmanager
def demo_process(tmp_path: Path, *args: str):
    proc = start_demo(tmp_path, *args)
    try:
        yield proc
    finally:
        if proc.poll() is None:          # a failed test: leave nothing behind
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def printed_domain(output: str) -> int:
    return int(re.search(r'ROS_DOMAIN_ID=(\d+)', output).group(1))


def stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_map_frame_with_a_correction_half_way(tmp_path):
    """The path in map, map -> odom corrected half-way: the robot ends at the map's goal."""
    # The bag is read here: the analysis (metrics, plots) is the figure-eight's, whose end to
    # end run is beside two CPU hogs (test_demo_busy.py).
    with demo_process(tmp_path, '--scenario', 'map_frame', '--no-analyze') as proc:
        output, _ = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == 0, output
    assert 'goal reached' in output
    pids, bag, logs = run_name(output)
    assert survivors(pids, logs) == [], output
    assert not (bag / 'metrics.json').exists()     # --no-analyze
    publisher = (logs / 'path_publisher.log').read_text()
    assert 'publishing map -> odom on /tf' in publisher, publisher
    scenario, values = demo.demo_scenario('map_frame')
    dx, dy, dyaw = graph.MAP_CORRECTION
    assert values['correction'] == [dx, dy, dyaw]
    # The correction came half-way, before the goal.
    assert 'correction [0.0, 0.05, 0.035]: map_to_odom is now' in publisher, publisher
    msgs = read_with_rosbags(bag)
    assert msgs['/path'][-1].header.frame_id == 'map'
    # Odometry ends where the map's goal is after the correction (map -> odom moved by it):
    # 5 cm off the goal's coordinates, within the goal tolerance of the corrected point.
    goal = msgs['/path'][-1].poses[-1].pose.position
    gx, gy = goal.x - dx, goal.y - dy
    c, s = math.cos(dyaw), math.sin(dyaw)
    expected = (c * gx + s * gy, -s * gx + c * gy)
    last = msgs['/odom'][-1].pose.pose.position
    assert math.hypot(last.x - expected[0], last.y - expected[1]) <= \
        scenario.config.xy_goal_tolerance + 0.005
    assert math.hypot(last.x - goal.x, last.y - goal.y) > 0.02


def test_ctrl_c_leaves_a_valid_bag_and_no_process(tmp_path, domain_id):
    # --domain-id: the run is on that domain (this test holds its lock, so the demo warns
    # and uses it anyway), where a probe sees the robot's odometry and commands.
    with demo_process(tmp_path, '--scenario', 'seed', '--domain-id', str(domain_id)) as proc:
        lines = []
        deadline = time.monotonic() + DEADLINE
        for line in proc.stdout:         # wait until the robot is on its way
            lines.append(line)
            if 'progress' in line and 'on the path' in line or time.monotonic() > deadline:
                break
        with TestNode(domain_id) as probe:
            odom, cmd = probe.subscribe(Odometry, 'odom'), probe.subscribe(Twist, 'cmd_vel')
            seen = probe.wait_for(lambda: len(odom) > 0 and len(cmd) > 0, 30)
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    output = ''.join(lines) + rest
    assert seen, output
    assert printed_domain(output) == domain_id, output
    assert f'ROS_DOMAIN_ID {domain_id} is in use by another run' in output
    assert proc.returncode == demo.EXIT_INTERRUPTED, output
    assert 'interrupted' in output
    pids, bag, logs = run_name(output)
    assert survivors(pids, logs) == [], output
    # Closed cleanly: complete MCAP (no recovery needed) that rosbags reads in full.
    assert not list(bag.glob('*.truncated'))
    msgs = read_with_rosbags(bag)
    assert len(msgs['/odom']) > 50 and msgs['/path']
    assert (bag / 'metrics.json').is_file(), output
    m = json.loads((bag / 'metrics.json').read_text())
    assert not m['truncated']
    assert not m['tracking']['goal_reached']


def test_params_file_overrides_the_scenario(tmp_path):
    params = tmp_path / 'p.yaml'
    params.write_text('/**:\n  ros__parameters:\n    max_linear_vel: 0.15\n    horizon: 8\n'
                      '    odom_timeout: 1.0\n'
                      'mpc_follower:\n  ros__parameters:\n    horizon: 9\n')
    cfg = demo.controller_config(make_scenario('seed'), params)
    assert cfg.max_linear_vel == 0.15 and cfg.horizon == 9     # the node's own key wins
    assert cfg.desired_linear_vel == 0.09                      # the rest is the scenario's
    params.write_text('/**:\n  ros__parameters:\n    max_linear_vel: 0.01\n')
    with pytest.raises(demo.DemoError, match='desired_linear_vel'):
        demo.controller_config(make_scenario('seed'), params)


def test_parameter_formatting_and_sim_rate():
    assert processes.format_param(1000.0) == '1000.0' and processes.format_param(3) == '3'
    assert processes.format_param((1e3, 1.0)) == '[1000.0, 1.0]'
    assert processes.format_param(True) == 'true' and processes.format_param('a b') == '"a b"'
    cfg = make_scenario('seed').config
    # 20 Hz control on 40 Hz sim steps: every period is exactly two /clock steps.
    assert demo_graph.sim_rate(cfg) == 40.0
    assert demo_graph.sim_rate(cfg.replace(controller_frequency=50.0)) == 100.0


def test_process_helpers_import_no_ros():
    """tools/processes.py (shared with test/ros_helpers.py) works without a ROS import."""
    code = ('import sys\n'
            'import mpc_follower.tools.processes\n'
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('rclpy', 'rcl_interfaces', 'rosidl_runtime_py')))\n")
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '[]', result.stdout


def test_node_process_kills_its_group_once_and_dies_with_parent(tmp_path):
    # A leader that starts a grandchild in its group, then exits by itself on SIGINT.
    script = tmp_path / 'leader.py'
    script.write_text(
        'import ctypes, signal, subprocess, sys, time\n'
        'sig = ctypes.c_int(0)\n'
        'ctypes.CDLL(None).prctl(2, ctypes.byref(sig))\n'   # PR_GET_PDEATHSIG
        'child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])\n'
        'print(child.pid, sig.value, flush=True)\n'
        'signal.signal(signal.SIGINT, lambda *a: sys.exit(3))\n'
        'time.sleep(60)\n')
    proc = processes.NodeProcess(sys.executable, domain_id=0, args=[str(script)],
                                 log_dir=tmp_path, die_with_parent=True).start()
    assert proc.wait_for_output('\n', timeout=20.0), proc.describe()
    grandchild, death_signal = (int(w) for w in proc.output().split()[:2])
    # PR_SET_PDEATHSIG took effect in the child (the closure ran after the fork).
    assert death_signal == signal.SIGTERM
    assert proc.running()
    assert proc.stop(timeout=10.0) == 3, proc.describe()
    # The leader exited by itself, and its group was still killed before it was reaped.
    deadline = time.monotonic() + 10.0
    while Path(f'/proc/{grandchild}').exists() and time.monotonic() < deadline:
        with open(f'/proc/{grandchild}/stat') as stat:
            if stat.read().split(') ')[-1].startswith('Z'):
                break
        time.sleep(0.05)
    alive = Path(f'/proc/{grandchild}/stat')
    assert not alive.exists() or alive.read_text().split(') ')[-1].startswith('Z')
    # Reaped: kill() and stop() return the cached code and signal nobody.
    sent = []
    real_killpg = os.killpg
    try:
        os.killpg = lambda *a: sent.append(a)
        assert proc.kill() == 3 and proc.stop() == 3
    finally:
        os.killpg = real_killpg
    assert sent == []


def test_domains_skip_the_shell_s_and_busy_ones_and_leave_no_lock_file(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    locks = tmp_path / 'locks'
    options = {'timeout': 0.0, 'lock_dir': str(locks), 'busy': lambda: {3},
               'domain_ids': [3, 7, 9]}
    for _ in range(5):       # the order is random: 7 (the shell's) and 3 (busy) never come
        with processes.allocate_domain_id(**options) as dom:
            assert dom == 9
            assert (locks / '9.lock').is_file()
            with pytest.raises(processes.DomainBusyError, match='7'):
                with processes.allocate_domain_id(**options):
                    pass
        assert not locks.exists()     # the file went on release, then the empty folder
    # Asked for by name, the shell's domain is given (the user chose it).
    with processes.allocate_domain_id(requested=7, **options) as dom:
        assert dom == 7


def test_a_running_node_makes_its_domain_busy(domain_id, node_processes, tmp_path):
    other = next(d for d in processes.DOMAIN_IDS if d not in processes.busy_domains()
                 and d not in (domain_id, processes.shell_domain_id()))
    assert domain_id not in processes.busy_domains()
    sim = node_processes.start('sim')
    deadline = time.monotonic() + 30.0
    while domain_id not in processes.busy_domains() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert domain_id in processes.busy_domains(), sim.describe()
    # Its lock (in another folder here) is free: only the participant keeps it from being
    # chosen.
    with processes.allocate_domain_id(timeout=0.0, lock_dir=str(tmp_path / 'locks'),
                                      domain_ids=[domain_id, other]) as dom:
        assert dom == other
    assert sim.stop() == 0, sim.describe()
    deadline = time.monotonic() + 30.0
    while domain_id in processes.busy_domains() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert domain_id not in processes.busy_domains()


def test_the_node_s_domain_wins_over_the_shell_s(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', '42')
    code = ('import os; print(os.environ["ROS_DOMAIN_ID"], '
            'os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"], os.environ["ROS_LOG_DIR"])')
    # A whole copy of the environment as extra variables (as the colcon test passes).
    proc = processes.NodeProcess(
        sys.executable, domain_id=17, args=['-c', code], log_dir=tmp_path,
        env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET')).start()
    assert proc.wait(timeout=30.0) == 0, proc.describe()
    assert proc.output().split()[:2] == ['17', 'LOCALHOST'], proc.describe()
    assert proc.domain_id == 17 and 'ROS_DOMAIN_ID=17,' in proc.describe()
