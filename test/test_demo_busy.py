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
its teardown; they die with pytest too) the demo reaches the goal with every tick's
command: the sim holds its clock while the controller's commands are late
(``command_pacing``), so no tick is skipped and the analysis is that of an idle machine.
A controller status that waiting cannot change (a scan it cannot place: the robot's base
frame named wrong) ends the demo with the reason, in simulated seconds.
"""

from __future__ import annotations

import json
import sys
from typing import Iterator

import pytest
import test_demo as runs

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


def test_the_demo_reaches_the_goal_beside_two_cpu_hogs(tmp_path, two_hogs):
    with runs.demo_process(tmp_path, '--scenario', 'figure_eight') as proc:
        output, _ = proc.communicate(timeout=DEADLINE)
    assert all(hog.running() for hog in two_hogs)
    assert proc.returncode == 0, output
    assert 'goal reached' in output
    pids, bag, logs = runs.run_name(output)
    assert runs.survivors(pids, logs) == [], output
    m = json.loads((bag / 'metrics.json').read_text())
    assert m['tracking']['goal_reached'] and m['controller']['goal_reached']
    assert m['tracking']['cross_track_rms'] < 0.02
    assert m['bound_violations']['total'] == 0
    # Every tick's command, on simulated time: no tick skipped however slow the machine.
    assert m['commands']['rate_hz'] == pytest.approx(20.0, rel=0.05), m['commands']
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
