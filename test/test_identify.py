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
``identify`` (the console script) on MCAP bags written with ``bagio.BagWriter``.

The runs come from the plant of ``test_core_identification`` (known dead time and lag),
serialized by rclpy into real CDR messages: our topic names with an unstamped Twist (put
on the odometry clock by its publish time), and other names with a TwistStamped.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
import subprocess

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from ros_helpers import find_executable
from test_core_identification import plant, with_zeros_between
import yaml

from mpc_follower import bagio
from mpc_follower.conversions import cmd_to_twist, cmd_to_twist_stamped, \
    pose_twist_to_odometry
from mpc_follower.core.config import MpcConfig

T0 = 1_700_000_000.0    # s: the wall clock of the run's start


def stamp(t: float) -> Time:
    ns = int(round((T0 + t) * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


QOS = bagio.qos_dict(history='keep_last', depth=10, reliability='reliable',
                     durability='volatile')


def write_run(bag: Path, delay: float, tau: float, cmd_topic: str = '/cmd_vel',
              odom_topic: str = '/odom', stamped: bool = False, constant: bool = False,
              twist_covariance: float = 1e-4, other_publisher: bool = False,
              **plant_args) -> Path:
    """
    Write a run of the plant: commands and odometry in send order.

    ``other_publisher``: a second publisher on the command topic (listed in the metadata)
    sends zeros between the plan's commands for 8 s, as a controller left running.
    """
    cmd_t, cmd, odom_t, twist, poses = plant(
        delay, tau, commands=with_zeros_between if other_publisher else None, **plant_args)
    if constant:
        cmd[:] = [0.2, 0.0]
        twist[:] = [0.2, 0.0]
    writer = bagio.BagWriter(bag)
    writer.add_topic(cmd_topic, 'geometry_msgs/msg/TwistStamped' if stamped
                     else 'geometry_msgs/msg/Twist',
                     offered_qos_profiles=[QOS, QOS] if other_publisher else [QOS])
    writer.add_topic(odom_topic, 'nav_msgs/msg/Odometry')
    events = []
    for t, (v, w) in zip(cmd_t, cmd):
        msg = cmd_to_twist_stamped(v, w, stamp(t)) if stamped else cmd_to_twist(v, w)
        events.append((t, cmd_topic, msg))
    for t, tw, pose in zip(odom_t, twist, poses):
        events.append((t, odom_topic, pose_twist_to_odometry(
            pose, tw, stamp(t), twist_covariance=np.diag(
                [twist_covariance, 0, 0, 0, 0, twist_covariance]))))
    for t, topic, msg in sorted(events, key=lambda e: e[0]):
        sent = int(round((T0 + t) * 1e9))
        writer.write(topic, serialize_message(msg), sent + 300_000, sent)
    writer.close()
    return bag


def run_identify(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([find_executable('identify'), *args], capture_output=True,
                          text=True, timeout=300)


def fragment(stdout: str) -> dict:
    """Return the params-file fragment printed (YAML from ``mpc_follower:`` on)."""
    text = stdout[stdout.index('mpc_follower:'):]
    return yaml.safe_load(text)


def test_our_topics_unstamped_twist(tmp_path: Path) -> None:
    bag = write_run(tmp_path / 'run', delay=0.15, tau=0.25)
    out = tmp_path / 'result.json'
    done = run_identify(str(bag), '--json', str(out))
    assert done.returncode == 0, done.stdout + done.stderr
    params = fragment(done.stdout)['mpc_follower']['ros__parameters']
    assert params['input_delay'] == pytest.approx(0.15, abs=0.02)
    assert params['linear_time_constant'] == pytest.approx(0.25, rel=0.2)
    assert params['angular_time_constant'] == pytest.approx(0.25, rel=0.2)
    for axis in ('linear', 'angular'):
        assert params[f'{axis}_delay'] == pytest.approx(0.15, abs=0.02)
        assert params[f'{axis}_gain'] == pytest.approx(1.0, rel=0.05)
        assert params[f'{axis}_deadband'] == 0.0
        # No saturation: not proposed, and said why.
        assert f'max_{axis}_accel' not in params and f'max_{axis}_decel' not in params
        assert f'# max_{axis}_accel: not proposed: no saturation up to' in done.stdout
    # Every name the controller does not declare is said to be not yet used.
    declared = {f.name for f in dataclasses.fields(MpcConfig)}
    for line in done.stdout[done.stdout.index('mpc_follower:'):].splitlines():
        name = line.strip().split(':')[0]
        if name in params:
            assert (name in declared) != ('not yet used' in line), line
    doc = json.loads(out.read_text())
    assert doc['identified'] is True
    assert doc['linear']['r_squared'] > 0.95
    assert doc['linear']['gain'] == pytest.approx(1.0, rel=0.05)
    assert doc['topics']['cmd'] == '/cmd_vel'


def test_clean_data_is_identified_with_a_fragment(tmp_path: Path) -> None:
    # Noise off: R² 1.000 and residuals correlated; identified all the same (issue 16).
    bag = write_run(tmp_path / 'clean', delay=0.1, tau=0.2, noise=(0.0, 0.0))
    done = run_identify(str(bag))
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'warning' not in done.stdout
    params = fragment(done.stdout)['mpc_follower']['ros__parameters']
    assert params['input_delay'] == pytest.approx(0.1, abs=0.01)
    assert params['linear_time_constant'] == pytest.approx(0.2, rel=0.05)
    assert params['angular_time_constant'] == pytest.approx(0.2, rel=0.05)


def test_limited_base_with_gain_and_deadband(tmp_path: Path) -> None:
    bag = write_run(tmp_path / 'heavy', delay=0.1, tau=0.2, gain=(1.0, 0.8),
                    deadband=(0.05, 0.1), accel=(1.0, 3.0), decel=(0.5, 1.5),
                    deadband_steps=True)
    done = run_identify(str(bag))
    print(done.stdout)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'acceleration-limited: the linear axis saturates at about' in done.stdout
    params = fragment(done.stdout)['mpc_follower']['ros__parameters']
    assert params['angular_gain'] == pytest.approx(0.8, rel=0.2)
    assert params['linear_deadband'] == pytest.approx(0.05, rel=0.2)
    assert params['angular_deadband'] == pytest.approx(0.1, rel=0.2)
    assert params['max_linear_decel'] == pytest.approx(0.5, rel=0.2)
    assert params['max_angular_decel'] == pytest.approx(1.5, rel=0.2)


def test_another_publisher_is_named_not_acceleration(tmp_path: Path) -> None:
    bag = write_run(tmp_path / 'two', delay=0.05, tau=0.2, other_publisher=True)
    done = run_identify(str(bag))
    assert 'the bag lists 2 publishers on /cmd_vel' in done.stdout, done.stdout
    assert 'another publisher on the command topic' in done.stdout
    assert 'acceleration' not in done.stdout.split('# params file')[0].replace(
        'largest accel', '')


def test_other_names_twist_stamped(tmp_path: Path) -> None:
    bag = write_run(tmp_path / 'other', delay=0.05, tau=0.1, cmd_topic='/base/cmd',
                    odom_topic='/base/wheel_odom', stamped=True)
    done = run_identify(str(bag), '--cmd-topic', '/base/cmd', '--odom-topic',
                        '/base/wheel_odom')
    assert done.returncode == 0, done.stdout + done.stderr
    params = fragment(done.stdout)['mpc_follower']['ros__parameters']
    assert params['input_delay'] == pytest.approx(0.05, abs=0.02)
    assert params['linear_time_constant'] == pytest.approx(0.1, abs=0.02)
    assert params['angular_time_constant'] == pytest.approx(0.1, abs=0.02)
    missing = run_identify(str(bag), '--cmd-topic', '/cmd_vel')
    assert missing.returncode == 1 and '/cmd_vel' in missing.stderr


def test_start_end_window_leaves_angular_unidentified(tmp_path: Path) -> None:
    bag = write_run(tmp_path / 'run', delay=0.05, tau=0.2)
    done = run_identify(str(bag), '--start', '0', '--end', '12')
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'angular: cannot tell' in done.stdout
    params = fragment(done.stdout)['mpc_follower']['ros__parameters']
    assert set(params) == {'input_delay', 'linear_time_constant', 'linear_delay',
                           'linear_gain', 'linear_deadband'}
    assert params['linear_time_constant'] == pytest.approx(0.2, rel=0.2)


@pytest.mark.parametrize('what', ['constant', 'unknown covariance'])
def test_cannot_tell_exits_2_with_reason(tmp_path: Path, what: str) -> None:
    bag = write_run(tmp_path / 'run', 0.05, 0.2, constant=what == 'constant',
                    twist_covariance=-1.0 if what == 'unknown covariance' else 1e-4)
    done = run_identify(str(bag))
    assert done.returncode == 2, done.stdout + done.stderr
    assert 'cannot tell' in done.stderr
    assert ('excitation' if what == 'constant' else 'covariance') in done.stdout
    assert 'ros__parameters' not in done.stdout


def test_no_bag_is_an_error(tmp_path: Path) -> None:
    done = run_identify(str(tmp_path / 'nothing'))
    assert done.returncode == 1 and 'identify:' in done.stderr
