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
The demo on a busy machine, and a demo that cannot go on.

Beside two CPU hogs (``python3 -c 'while True: pass'``, started for the test and killed in
its teardown; they die with pytest too) the figure-eight demo runs end to end, as on an idle
machine: its own domain, the goal, the bag read back with rosbags, the analysis and its plots,
no process left. It reaches the goal with every tick's command: the sim holds its clock while
the controller's commands are late (``command_pacing``), so no tick is skipped and the
analysis is that of an idle machine.
A controller status that waiting cannot change (a scan it cannot place: the robot's base
frame named wrong) ends the demo with the reason, in simulated seconds.
"""

from __future__ import annotations

import json
import math
import sys
from typing import Iterator

import pytest
import test_demo as runs

from mpc_follower.core.scenarios import make_scenario
from mpc_follower.tools import demo_watch, processes

DEADLINE = 900.0    # s (wall) a demo beside the hogs may take before the test gives up


@pytest.fixture(name='two_hogs')
def two_hogs_fixture(tmp_path) -> Iterator[list[processes.NodeProcess]]:
    """Run two CPU hogs for the test's duration (killed at teardown, and with pytest)."""
    hogs = [processes.NodeProcess(sys.executable, domain_id=0, args=['-c', 'while True: pass'],
                                  log_dir=tmp_path, name=f'hog{k}', log_name=f'hog{k}.log',
                                  die_with_parent=True).start() for k in range(2)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()


def test_the_demo_end_to_end_beside_two_cpu_hogs(tmp_path, two_hogs):
    """
    The figure-eight demo as a user runs it, on a starved machine: the goal, the bag, the plots.

    One run for both: every check of the demo on an idle machine holds beside the hogs, where
    the sim's command pacing has to hold its clock too.
    """
    with runs.demo_process(tmp_path, '--scenario', 'figure_eight') as proc:
        output, _ = proc.communicate(timeout=DEADLINE)
    assert all(hog.running() for hog in two_hogs)
    assert proc.returncode == 0, output
    # Its own domain, never the shell's (exported on any ROS user's machine).
    domain = runs.printed_domain(output)
    assert domain in processes.DOMAIN_IDS and domain != processes.shell_domain_id(), output
    assert f'ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ' \
        'ros2 topic echo /cmd_vel' in output
    pids, bag, logs = runs.run_name(output)
    assert len(pids) == 4, output
    assert runs.survivors(pids, logs) == [], output
    assert 'goal reached' in output and 'cross-track error RMS' in output
    # The bag, as rosbags reads it: odometry along the whole run, commands, the path.
    msgs = runs.read_with_rosbags(bag)
    assert len(msgs['/path']) >= 1 and len(msgs['/path'][-1].poses) > 100
    odom = msgs['/odom']
    assert len(odom) > 500 and len(msgs['/cmd_vel']) > 300
    # On simulated time: odometry stamped by the sim's clock, steadily, and the goal within
    # the scenario's duration of it.
    stamps = [runs.stamp(m) for m in odom]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert 0.0 < stamps[-1] - stamps[0] < make_scenario('figure_eight').duration
    # The whole run's commands: the recorder was subscribed before the controller had the
    # path, so the bag starts with the zero commands sent while it waited for it.
    first = msgs['/cmd_vel'][0]
    assert first.linear.x == 0.0 and first.angular.z == 0.0
    last = odom[-1].pose.pose.position
    goal = msgs['/path'][-1].poses[-1].pose.position
    assert math.hypot(last.x - goal.x, last.y - goal.y) < 0.1
    # The analysis.
    m = json.loads((bag / 'metrics.json').read_text())
    assert m['tracking']['goal_reached'] and m['controller']['goal_reached']
    assert m['tracking']['cross_track_rms'] < 0.02
    assert m['bound_violations']['total'] == 0
    # Every tick's command, on simulated time: no tick skipped however slow the machine.
    assert m['commands']['rate_hz'] == pytest.approx(20.0, rel=0.05), m['commands']
    for name in ('trajectory.png', 'tracking_error.png', 'commands.png', 'solve_time.png'):
        assert (bag / name).stat().st_size > 10_000
    sim_log = (logs / 'sim.log').read_text()
    assert 'command pacing:' in sim_log, sim_log
    assert 'no cmd_vel for 0.5 s: stopping' not in sim_log.split('command pacing: no cmd')[0]


def test_a_status_that_waiting_cannot_change_ends_the_demo(tmp_path):
    params = tmp_path / 'wrong_base.yaml'
    params.write_text('/**:\n  ros__parameters:\n    robot_base_frame: base_footprint\n')
    # No analysis: the outcome and its reason are the point (an error stays an error).
    with runs.demo_process(tmp_path, '--scenario', 'figure_eight', '--no-analyze',
                           '--params-file', str(params)) as proc:
        output, _ = proc.communicate(timeout=DEADLINE)
    assert proc.returncode == demo_watch.EXIT_ERROR, output
    assert 'the controller cannot go on, and waiting will not change it: status scan_error ' \
        f'for {demo_watch.STUCK_TIME:.0f}' in output, output
    assert "cannot place the scan: no transform from the scan frame 'laser' to the base " \
        "frame 'base_footprint'" in output, output
    assert 'demo: timeout' not in output
    pids, _, logs = runs.run_name(output)
    assert runs.survivors(pids, logs) == [], output


def test_a_refused_path_ends_the_demo_at_once():
    """The demo publishes its path once: a refusal cannot change by waiting."""
    assert demo_watch.stuck_reason({'status': 'no_path', 'path_error': 'not finite'}) == \
        'path refused: not finite'
    assert demo_watch.stuck_reason({'status': 'no_path', 'path_error': ''}) == ''
    assert demo_watch.stuck_reason({'status': 'scan_error'}) == ''   # only once it persists
