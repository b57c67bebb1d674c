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
The controller driven by nav2_simple_commander's BasicNavigator, unmodified (Nav2 1.3.13).

``BasicNavigator().followPath(path)``, then ``isTaskComplete()`` / ``getFeedback()`` /
``getResult()``, as a Nav2 user's script does, against the controller and the lockstep sim
(``test_follow_path.Nav2Probe``). ``robot_navigator.py`` (test/third_party/) imports about
twenty nav2_msgs types: it needs the full nav2_msgs, which ``scripts/build_nav2_full.sh``
builds into a cache outside the checkout (about 10 CPU-minutes, once per pinned commit and
Python version). The navigator runs in a process of its own with that build first on its
paths (test/simple_commander_driver.py); the controller uses the subset the venv has
(scripts/setup.sh), so the run also shows the two builds talk to each other. Without the
cache the test is skipped, and the reason names the command that builds it.
"""

from __future__ import annotations

import json
import os
import pathlib
import subprocess
import sys
import tempfile

import numpy as np
import pytest
from ros_helpers import DIE_WITH_PARENT, ros_env
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from test_follow_path import ABORTED, CANCELED, Nav2Probe, SUCCEEDED

ROOT = pathlib.Path(__file__).resolve().parents[1]
BUILD = 'bash scripts/build_nav2_full.sh'
DEADLINE = 120.0      # s of wall time: the navigator's longest wait for one task


def full_nav2_prefix() -> pathlib.Path:
    """Return where scripts/build_nav2_full.sh builds the full nav2_msgs for this Python."""
    out = subprocess.run(['bash', str(ROOT / 'scripts' / 'build_nav2_full.sh'), '--prefix'],
                         env={**os.environ, 'MPC_FOLLOWER_VENV': sys.prefix},
                         capture_output=True, text=True, check=True, timeout=60.0)
    return pathlib.Path(out.stdout.strip())


PREFIX = full_nav2_prefix()
pytestmark = pytest.mark.skipif(
    not (PREFIX / '.complete').is_file(),
    reason=f'the full nav2_msgs is not built in {PREFIX}: run `{BUILD}` (about 10 '
           'CPU-minutes, once)')


def navigator_env(domain_id: int) -> dict[str, str]:
    """Return the navigator process's environment: the full nav2_msgs first on its paths."""
    env = ros_env(domain_id)
    # The venv's Python re-runs itself with the ROS libraries on LD_LIBRARY_PATH unless this
    # process (pytest, run by it) did so already: the order given here is then kept.
    site = next((PREFIX / 'lib').glob('python3*/site-packages'))
    paths = [str(site), str(ROOT / 'test' / 'third_party')]
    env['PYTHONPATH'] = os.pathsep.join(paths + [env.get('PYTHONPATH', '')]).rstrip(':')
    env['LD_LIBRARY_PATH'] = os.pathsep.join(
        [str(PREFIX / 'lib'), env.get('LD_LIBRARY_PATH', '')]).rstrip(':')
    env['AMENT_PREFIX_PATH'] = os.pathsep.join(
        [str(PREFIX), env.get('AMENT_PREFIX_PATH', sys.prefix)])
    return env


def run_navigator(probe: TestNode, tasks: list[dict]) -> list[dict]:
    """
    Run BasicNavigator on ``tasks`` (simple_commander_driver.py); return its answers.

    The probe spins meanwhile, so that its odometry and commands stay current.
    """
    spec = json.dumps({'tasks': tasks, 'deadline': DEADLINE})
    with tempfile.TemporaryFile('w+') as out:
        proc = subprocess.Popen(
            [sys.executable, str(ROOT / 'test' / 'simple_commander_driver.py'), spec],
            env=navigator_env(probe.domain_id), stdout=out, stderr=subprocess.STDOUT,
            text=True, preexec_fn=DIE_WITH_PARENT)
        try:
            ended = probe.wait_for(lambda: proc.poll() is not None,
                                   DEADLINE * len(tasks) + 60.0)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait()
        out.seek(0)
        text = out.read()
    assert ended and proc.returncode == 0, text
    answers = [json.loads(line) for line in text.splitlines() if line.startswith('{')]
    assert len(answers) == len(tasks), text
    return answers


def test_basic_navigator_follows_a_path_to_succeeded(domain_id, node_processes):
    """followPath: feedback, distance falling, SUCCEEDED at the goal; then FAILED, CANCELED."""
    x = np.linspace(0.0, 2.5, 51)
    points = np.column_stack([x, 0.25 * np.sin(1.5 * x)])
    with TestNode(domain_id) as probe:
        nav2 = Nav2Probe(probe, node_processes)
        follow, empty, cancel = run_navigator(probe, [
            {'points': points.tolist()},
            {'points': []},
            {'points': (points + (points[-1] - points[0])).tolist(), 'cancel_below': 2.0}])
        assert follow['nav2_msgs'].startswith(str(PREFIX)), follow['nav2_msgs']

        # SUCCEEDED at the goal, with feedback on the way (distance_to_goal falling).
        assert follow['accepted'] and follow['result'] == 'SUCCEEDED', follow
        assert follow['status'] == SUCCEEDED and follow['error_code'] == 0, follow
        feedback = np.array(follow['feedback']).reshape(-1, 2)
        assert len(feedback) >= 2, follow
        assert np.all(np.diff(feedback[:, 0]) <= 1e-4), feedback[:, 0]
        assert feedback[0, 0] > feedback[-1, 0], feedback[:, 0]
        assert np.any(feedback[:, 1] > 0.1), feedback[:, 1]
        nav2.wait_sim(0.5)
        assert np.hypot(*(nav2.pose()[:2] - points[-1])) < 0.1, nav2.pose()

        # An empty path: FAILED (ABORTED, INVALID_PATH); a cancelled task: CANCELED.
        assert empty['result'] == 'FAILED' and empty['status'] == ABORTED, empty
        assert empty['error_code'] == 103, empty
        assert cancel['result'] == 'CANCELED' and cancel['status'] == CANCELED, cancel
        nav2.wait_sim(0.5)
        _, u = nav2.commands()
        assert np.all(u[-1] == 0.0), 'the cancel ends with a zero command'


@pytest.mark.parametrize('name', ['action/FollowPath', 'msg/SpeedLimit'])
def test_the_full_build_has_the_subsets_type_hashes(name):
    """The full nav2_msgs and the venv's subset give the same types (same hashes)."""
    def hashes(prefix: str | pathlib.Path) -> list[dict]:
        path = pathlib.Path(prefix) / 'share' / 'nav2_msgs' / f'{name}.json'
        return json.loads(path.read_text())['type_hashes']

    full = hashes(PREFIX)
    assert full == hashes(sys.prefix)
    assert full[0]['type_name'] == f'nav2_msgs/{name}'
