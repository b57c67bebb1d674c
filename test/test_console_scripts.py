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
Every console script of setup.py, before rclpy: the shell's ROS_DOMAIN_ID is checked first.

Each script runs as its own process with a poisoned ``rclpy`` first on PYTHONPATH (importing
it raises), so a script that got as far as importing rclpy shows a traceback instead of the
one-line refusal. Each script is run with a domain of each kind (too high, not a number), the
variant of the kind alternating by script, so that every variant reaches half the scripts;
the reason of each variant is checked in process too.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path
import subprocess

import pytest
import test_cli as cli

from mpc_follower.ros_domain import BAD_DOMAIN_EXIT, domain_problem, MAX_DOMAIN_ID
from mpc_follower.tools.processes import find_executable

ROOT = Path(__file__).resolve().parents[1]
WAIT = 60.0
POISON = "raise ImportError('rclpy was imported')\n"


def console_scripts() -> list[str]:
    """Return the console scripts that setup.py declares."""
    setup = ast.parse((ROOT / 'setup.py').read_text())
    for call in ast.walk(setup):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', '') == 'setup':
            entry_points = next(ast.literal_eval(k.value) for k in call.keywords
                                if k.arg == 'entry_points')
            return sorted(s.split('=')[0].strip() for s in entry_points['console_scripts'])
    raise AssertionError('no setup() call in setup.py')


SCRIPTS = console_scripts()


@pytest.fixture(name='poisoned_path')
def poisoned_path_fixture(tmp_path_factory) -> str:
    """Return a folder holding an ``rclpy`` package whose import raises."""
    folder = tmp_path_factory.mktemp('poison')
    (folder / 'rclpy').mkdir()
    (folder / 'rclpy' / '__init__.py').write_text(POISON)
    return str(folder)


def run_script(script: str, domain: str, poisoned_path: str, tmp_path: Path,
               args: tuple[str, ...] = ()) -> subprocess.CompletedProcess:
    env = dict(os.environ, ROS_DOMAIN_ID=domain, ROS_LOG_DIR=str(tmp_path / 'ros_log'),
               PYTHONPATH=os.pathsep.join([poisoned_path, os.environ.get('PYTHONPATH', '')]))
    return subprocess.run([find_executable(script), *args], capture_output=True, text=True,
                          timeout=WAIT, env=env, cwd=tmp_path)


def test_the_poison_works(poisoned_path, tmp_path):
    result = subprocess.run(['python', '-c', 'import rclpy'], capture_output=True, text=True,
                            timeout=WAIT, env=dict(os.environ, PYTHONPATH=poisoned_path))
    assert result.returncode != 0 and 'rclpy was imported' in result.stderr, result


BAD_DOMAINS = {
    'too high': [(str(MAX_DOMAIN_ID + 1), f'ROS_DOMAIN_ID={MAX_DOMAIN_ID + 1} is too high'),
                 ('1000', 'ROS_DOMAIN_ID=1000 is too high')],
    'not an id': [('abc', "ROS_DOMAIN_ID='abc' is not a domain id"),
                  ('-1', "ROS_DOMAIN_ID='-1' is not a domain id")],
}


@pytest.mark.parametrize('domain, reason', [c for cases in BAD_DOMAINS.values() for c in cases])
def test_each_bad_domain_has_its_reason(domain, reason):
    assert domain_problem({'ROS_DOMAIN_ID': domain}).startswith(reason)
    assert f'0 to {MAX_DOMAIN_ID}' in domain_problem({'ROS_DOMAIN_ID': domain})


@pytest.mark.parametrize('script', SCRIPTS)
def test_a_bad_domain_is_refused_in_one_line_before_rclpy(script, poisoned_path, tmp_path):
    """Both kinds of bad domain, as a process: the variant of each kind alternates by script."""
    k = SCRIPTS.index(script)
    for kind, cases in BAD_DOMAINS.items():
        domain, reason = cases[k % len(cases)]
        result = run_script(script, domain, poisoned_path, tmp_path, ('--help',))
        lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
        assert result.returncode == BAD_DOMAIN_EXIT, (kind, result)
        assert len(lines) == 1 and lines[0].startswith(f'{script}: {reason}'), result
        assert f'0 to {MAX_DOMAIN_ID}' in lines[0], result
        assert not (tmp_path / 'ros_log').exists()


def test_every_script_is_checked():
    assert {'controller', 'sim', 'path_publisher', 'recorder', 'excite', 'demo', 'analyze',
            'recover', 'benchmark', 'identify'} <= set(SCRIPTS)


@pytest.mark.parametrize('domain', ['', '0', '42', str(MAX_DOMAIN_ID)])
def test_domains_in_range_and_unset_pass(domain):
    assert domain_problem({'ROS_DOMAIN_ID': domain}) == ''
    assert domain_problem({}) == ''


@pytest.mark.parametrize('script', SCRIPTS)
def test_help_answers_without_importing_rclpy(script, poisoned_path, tmp_path):
    result = run_script(script, '', poisoned_path, tmp_path, ('--help',))
    assert result.returncode == 0, result
    assert result.stdout.startswith(f'usage: {script} '), result
    assert 'rclpy was imported' not in result.stderr and 'Traceback' not in result.stderr
    if script in cli.NODES:         # what test_cli checks of its other help forms
        cli.assert_help(script, result.stdout)
    if script == 'controller':
        cli.assert_controller_help(result.stdout)


@pytest.mark.parametrize('script', ['path_publisher', 'recorder'])
def test_a_missing_params_file_is_refused_without_rclpy(script, poisoned_path, tmp_path):
    missing = tmp_path / 'nope.yaml'
    result = run_script(script, '', poisoned_path, tmp_path,
                        ('--ros-args', '--params-file', str(missing)))
    assert result.returncode == 1, result
    assert result.stderr.strip() == f"{script}: params file '{missing}' does not exist"
    assert result.stdout.strip() == '' and not (tmp_path / 'ros_log').exists(), result
