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
ROS's flake8 check: ament_flake8 with its own rules (setup.cfg adds our module names).

It runs in a fresh interpreter, not in the pytest worker as in ros2/examples: flake8 forks
a pool of processes, and a worker that has run node tests has rclpy's and DDS's threads; a
child forked beside them once waited for ever on a lock that one of them held.
"""

import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SETUP_CFG = ROOT / 'setup.cfg'
DEADLINE = 600.0    # s: generous, for a loaded machine


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    proc = subprocess.run([sys.executable, '-m', 'ament_flake8.main', '--config',
                           str(SETUP_CFG), str(ROOT)], capture_output=True, text=True,
                          timeout=DEADLINE)
    assert proc.returncode == 0, f'code style errors / warnings:\n{proc.stdout}{proc.stderr}'
