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
The console scripts' front door, over real processes.

``-h``/``--help`` anywhere on the command line prints what the node does, its topics and its
parameters (from the schema) and exits 0 without initializing rclpy (no ROS log file is
written); a params file that is missing or does not parse, a parameter out of range or of the
wrong type, and unknown ROS arguments are one line on stderr and exit code 1. Every process
gets its own ROS_LOG_DIR in the test's tmp dir and the test's own ROS_DOMAIN_ID.
"""

from __future__ import annotations

import importlib
import os
from typing import Any, Sequence

import pytest
from ros_helpers import domain_id_fixture, NodeProcess  # noqa: F401

from mpc_follower.nodes.runner import NodeInfo

WAIT = 60.0
NODES = ('controller', 'sim', 'path_publisher', 'recorder')
# '--help' itself: test_console_scripts runs it for every script (rclpy poisoned there) and
# checks these nodes' topics and parameters with the same assert_help.
HELP_FORMS = (['-h'], ['--ros-args', '-h'], ['--ros-args', '-p', 'horizon:=3', '--help'])


def run(script: str, domain_id: int, log_dir: Any, args: Sequence[str] = ()) -> NodeProcess:
    """Run ``script args`` to its end (own ROS_LOG_DIR under ``log_dir``); return it."""
    proc = NodeProcess(script, domain_id, args=args, log_dir=log_dir,
                       die_with_parent=True).start()
    code = proc.wait(WAIT)
    if code is None:
        proc.stop()
        pytest.fail(f'{script} {list(args)} did not end in {WAIT:g} s:\n{proc.describe()}')
    return proc


def ros_logs(log_dir: Any) -> list[str]:
    """Return the ROS log files written under ``log_dir`` (rclpy.init writes one)."""
    folder = os.path.join(str(log_dir), 'ros_log')
    return os.listdir(folder) if os.path.isdir(folder) else []


def info(node: str) -> NodeInfo:
    return importlib.import_module(f'mpc_follower.nodes.{node}').INFO


@pytest.mark.parametrize('node', NODES)
def test_help_names_topics_and_parameters_and_starts_nothing(node, domain_id, tmp_path):
    for k, args in enumerate(HELP_FORMS):
        log_dir = tmp_path / str(k)
        proc = run(node, domain_id, log_dir, args)
        out = proc.output()
        assert proc.returncode == 0, proc.describe()
        assert 'Traceback' not in out, proc.describe()
        assert_help(node, out)
        assert not ros_logs(log_dir), f'rclpy was initialized: {ros_logs(log_dir)}'
        if node == 'controller' and k == 0:
            assert_controller_help(out)


def assert_help(node: str, out: str) -> None:
    """Assert ``out`` is the usage of ``node`` with all its topics and parameters."""
    expected = info(node)
    assert expected.parameters and expected.topics
    assert out.startswith(f'usage: {node} '), out
    for topic in expected.topics:
        assert any(topic.name in line and topic.msg_type in line
                   for line in out.splitlines()), (topic, out)
    for name, _default, _meaning in expected.parameters:
        assert f'\n  {name} = ' in out, (name, out)


def assert_controller_help(out: str) -> None:
    """Assert the controller's help is generated from the schema."""
    # Defaults and meanings come from MpcConfig.describe() and NodeSettings.describe().
    assert '\n  horizon = 20\n      prediction horizon N (steps) [steps]; 2 to 500\n' in out, out
    assert "\n  path_durability = 'transient_local'\n" in out, out
    for topic in ('odom', 'path', 'cmd_vel', '/diagnostics'):
        assert f' {topic} ' in out, out


def one_line_error(proc: NodeProcess, node: str, *texts: str) -> str:
    """Assert exit code 1, no traceback, and one line '<node>: ...' holding ``texts``."""
    out = proc.output()
    lines = [line for line in out.splitlines() if line.strip()]
    assert proc.returncode == 1, proc.describe()
    assert 'Traceback' not in out, proc.describe()
    assert len(lines) == 1 and lines[0].startswith(f'{node}: '), proc.describe()
    for text in texts:
        assert text in lines[0], (text, proc.describe())
    return lines[0]


@pytest.mark.parametrize('node', ('controller', 'sim'))   # the others: test_console_scripts
def test_missing_params_file_is_one_line(node, domain_id, tmp_path):
    missing = tmp_path / 'nope.yaml'
    proc = run(node, domain_id, tmp_path / 'log', ['--ros-args', '--params-file', str(missing)])
    one_line_error(proc, node, f"params file '{missing}' does not exist")
    assert not ros_logs(tmp_path / 'log')


@pytest.mark.parametrize('content, reason', [
    ('mpc_follower: [ros__parameters\n', "cannot parse params file '"),
    ('mpc_follower:\n  ros__parameters:\n    - 1\n', 'Cannot have a value before'),
])
def test_params_file_that_does_not_parse_is_one_line(content, reason, domain_id, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(content)
    proc = run('controller', domain_id, tmp_path / 'log',
               ['--ros-args', '--params-file', str(bad)])
    one_line_error(proc, 'controller', f"cannot parse params file '{bad}'", reason)


@pytest.mark.parametrize('ros_args, texts', [
    (['-p', 'horizon:=0'], ["parameter 'horizon' = 0 is out of range: must be in [2, 500]",
                            'prediction horizon']),
    (['-p', 'controller_frequency:=5000.0'],
     ["parameter 'controller_frequency' = 5000.0 is out of range: must be in [0.5, 1000]"]),
    (['-p', 'horizon:=20.5'], ["parameter 'horizon' = 20.5 has the wrong type: integer"]),
    (['-p', 'desired_linear_vel:=2.0'],
     ['invalid parameters: desired_linear_vel: must be <= max_linear_vel']),
    (['--no-such-ros-arg'], ['unknown ROS arguments', '--no-such-ros-arg']),
])
def test_refused_start_up_parameters_are_one_line(ros_args, texts, domain_id, tmp_path):
    proc = run('controller', domain_id, tmp_path, ['--ros-args', *ros_args])
    one_line_error(proc, 'controller', *texts)


def test_out_of_range_value_in_a_params_file_is_one_line(domain_id, tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('mpc_follower:\n  ros__parameters:\n    horizon: 1\n')
    proc = run('controller', domain_id, tmp_path / 'log',
               ['--ros-args', '--params-file', str(params)])
    one_line_error(proc, 'controller', "parameter 'horizon' = 1 is out of range")


def test_the_sim_s_executor_is_the_events_one_where_rclpy_has_it():
    """make_executor: the EventsExecutor if asked for and rclpy has it, else single-threaded."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from mpc_follower.nodes import runner
    try:
        from rclpy.experimental import EventsExecutor
    except ImportError:
        EventsExecutor = None
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=0)
    try:
        plain = runner.make_executor(False, context)
        assert isinstance(plain, SingleThreadedExecutor)
        events = runner.make_executor(True, context)
        if EventsExecutor is None:
            assert isinstance(events, SingleThreadedExecutor)
        else:
            assert type(events).__name__ == 'EventsExecutor', type(events)
        for executor in (plain, events):
            executor.shutdown()
    finally:
        context.try_shutdown()
