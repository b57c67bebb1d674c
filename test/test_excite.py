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
The ``excite`` node: its help, and over DDS with the ``sim`` console script.

Each DDS test has its own domain; events are waited for, never slept for.
"""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess

from geometry_msgs.msg import Twist, TwistStamped
from lockstep_helpers import lockstep_sim, stamp_s
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import find_executable, TestNode
import yaml

from mpc_follower.core.excitation import excitation_plan

WAIT = 60.0
SHORT_PLAN = {'step_duration': 1.0, 'rest_duration': 0.5}


def is_zero(msg: Twist) -> bool:
    return msg.linear.x == 0.0 and msg.angular.z == 0.0


def test_help_prints_topics_and_parameters_without_ros() -> None:
    done = subprocess.run([find_executable('excite'), '--help'], capture_output=True,
                          text=True, timeout=60, env={'PATH': '/usr/bin:/bin'})
    assert done.returncode == 0, done.stderr
    for word in ('cmd_vel', 'odom', 'scan', 'area_radius', 'odom_timeout', 'min_clearance',
                 'max_linear_vel', 'recorder', 'identify'):
        assert word in done.stdout


def start_driving(node_processes, probe, params=None, sim_params=None):
    """Start sim and excite; return (sim, excite, odom, cmd) once excite drives."""
    sim = node_processes.start('sim', params={'rate': 50.0, **(sim_params or {})})
    odom = probe.subscribe(Odometry, 'odom')
    cmd = probe.subscribe(Twist, 'cmd_vel')
    assert probe.wait_for(lambda: len(odom) > 0, timeout=WAIT), sim.describe()
    excite = node_processes.start('excite', params={**SHORT_PLAN, **(params or {})})
    assert probe.wait_for(lambda: any(not is_zero(m) for m in cmd.messages), timeout=WAIT), \
        excite.describe()
    return sim, excite, odom, cmd


def test_stale_odometry_stops_with_zero(domain_id: int, node_processes) -> None:
    with TestNode(domain_id) as probe:
        sim, excite, odom, cmd = start_driving(node_processes, probe)
        assert probe.wait_for(lambda: abs(odom.last.twist.twist.linear.x) > 0.01,
                              timeout=WAIT)
        assert sim.stop() == 0
        last_odom = odom.times[-1]
        assert probe.wait_for(lambda: excite.poll() is not None, timeout=WAIT), \
            excite.describe()
        probe.spin_for(0.2)
    assert excite.poll() == 0, excite.describe()
    assert 'no odometry' in excite.output()
    after = [m for m, t in zip(cmd.messages, cmd.times) if t > last_odom]
    assert after, 'no command after the last odometry'
    assert is_zero(after[-1]) and all(is_zero(m) for m in after[-3:])
    # That it was driving before the odometry stopped is the odometry's twist (above): the
    # probe's own receive times of commands and odometry do not order them on a loaded
    # machine.


def runs_of_turning(pieces: list[tuple[float, float]]) -> list[float]:
    """Return the durations (s, rounded to 10 ms) of each run of pieces (duration, w) with w."""
    runs, current = [], 0.0
    for duration, w in [*pieces, (0.0, 0.0)]:
        if w != 0.0:
            current += duration
        elif current > 0.0:
            runs.append(round(current, 2))
            current = 0.0
    return runs


def test_area_boundary_stops_the_segment(domain_id: int, node_processes) -> None:
    radius, rtf = 0.3, 4.0
    with TestNode(domain_id) as probe:
        # excite on the clock of a sim running 4x faster than real time (stamped commands):
        # the plan takes its duration of simulated time, a quarter of it of wall time.
        sim = node_processes.start('sim', params={
            'rate': 100.0, 'publish_clock': True, 'real_time_factor': rtf,
            'clock_period': 0.01, 'cmd_vel_stamped': True})
        odom = probe.subscribe(Odometry, 'odom', 10_000)
        cmd = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        assert probe.wait_for(lambda: len(odom) > 0, timeout=WAIT), sim.describe()
        excite = node_processes.start('excite', params={
            **SHORT_PLAN, 'area_radius': radius, 'stop_latency': 4.0, 'max_linear_vel': 0.5,
            'use_sim_time': True, 'enable_stamped_cmd_vel': True})
        assert excite.wait_for_output('would leave the area', timeout=WAIT), \
            excite.describe()
        assert probe.wait_for(lambda: excite.poll() is not None, timeout=WAIT), \
            excite.describe()
        # Every odometry message up to a second after the last command.
        assert probe.wait_for(lambda: cmd.last is not None and
                              stamp_s(odom.last) >= stamp_s(cmd.last) + 1.0, timeout=WAIT)
    assert excite.poll() == 0, excite.describe()
    assert 'plan done' in excite.output()
    assert is_zero(cmd.last.twist)
    # The plan ran on simulated time: its turns in place (which the area never stops) lasted
    # their durations of it; on the steady clock they would have lasted up to 4 times those.
    plan = excitation_plan(0.5, 1.0, SHORT_PLAN['step_duration'],
                           SHORT_PLAN['rest_duration'], radius)
    planned = runs_of_turning([(seg.duration, seg.w) for seg in plan])
    ticks = [(0.05, m.twist.angular.z) for m in cmd.messages]     # a command lasts a tick
    turned = runs_of_turning(ticks)
    print(f'turns planned {planned} s, driven {turned} s of simulated time')
    assert len(turned) == len(planned), (turned, planned)
    assert np.allclose(turned, planned, rtol=0.15), (turned, planned)
    xy = np.array([[m.pose.pose.position.x, m.pose.pose.position.y] for m in odom.messages])
    distance = np.hypot(*(xy - xy[0]).T)
    assert distance.max() <= radius, distance.max()


def test_another_publisher_on_cmd_vel_is_refused_by_name(domain_id: int,
                                                         node_processes) -> None:
    with TestNode(domain_id, name='left_running') as probe:
        other = probe.create_publisher(Twist, 'cmd_vel')
        cmd = probe.subscribe(Twist, 'cmd_vel')
        odom = probe.subscribe(Odometry, 'odom')
        # excite is refusing before the odometry comes: had it seen the odometry first, it
        # would have started (and been stopped by the publisher it then found, a case below).
        excite = node_processes.start('excite', params=SHORT_PLAN)
        assert probe.wait_for_publishers(cmd, count=2, timeout=WAIT), excite.describe()
        assert excite.wait_for_output('another publisher on /cmd_vel: /left_running',
                                      timeout=WAIT), excite.describe()
        node_processes.start('sim', params={'rate': 50.0})
        assert probe.wait_for(lambda: len(odom) > 0, timeout=WAIT)
        # It keeps refusing (a second throttled error), and commands nothing meanwhile.
        assert excite.wait_for_output('not driving while it is there', timeout=WAIT)
        assert probe.wait_for(lambda: excite.output().count('not driving') >= 2,
                              timeout=WAIT), excite.describe()
        assert not any(not is_zero(m) for m in cmd.messages)
        assert excite.poll() is None
        # Gone: excite drives.
        probe.node.destroy_publisher(other)
        assert probe.wait_for(lambda: any(not is_zero(m) for m in cmd.messages),
                              timeout=WAIT), excite.describe()
        # One that appears during the run stops it at once: named, or, when its endpoint
        # came before the graph's word of whose it is (seen beside CPU hogs), as unknown.
        probe.create_publisher(Twist, 'cmd_vel')
        assert excite.wait_for_output('appeared: ', timeout=WAIT), excite.describe()
        assert probe.wait_for(lambda: excite.poll() is not None, timeout=WAIT)
        assert probe.wait_for(lambda: is_zero(cmd.last), timeout=WAIT)
    out = excite.output()
    assert 'appeared: /left_running' in out or 'appeared: a node not discovered yet' in out, \
        out
    assert 'the run is aborted' in out


def test_sigint_sends_zero_and_exits_0(domain_id: int, node_processes) -> None:
    with TestNode(domain_id) as probe:
        sim, excite, odom, cmd = start_driving(node_processes, probe)
        assert excite.stop(sig=signal.SIGINT) == 0, excite.describe()
        assert probe.wait_for(lambda: is_zero(cmd.last), timeout=WAIT)
    assert 'zero command sent' in excite.output()


def test_full_chain_identifies_the_sim(domain_id: int, node_processes,
                                       tmp_path: Path) -> None:
    tau = 0.2
    with TestNode(domain_id) as probe:
        # The sim in lockstep with excite on its clock, recorded on it: excite stamps each
        # command with its tick, and the sim holds its clock at every tick until that command
        # has come. The run goes as fast as the machine allows; a loaded machine slows it.
        odom = probe.subscribe(Odometry, 'odom')
        node_processes.start('sim', params=lockstep_sim(
            (0.0, 0.0, 0.0), 0.05, 100.0, actuator_time_constant=tau,
            odom_twist_noise_std=[0.01, 0.02], noise_seed=3))
        recorder = node_processes.start('recorder', params={
            'topics': ['cmd_vel', 'odom'], 'output_dir': str(tmp_path), 'bag_name': 'ex',
            'use_sim_time': True})
        assert probe.wait_for(lambda: len(odom) > 0, timeout=WAIT)
        # The sim and the recorder both take cmd_vel before excite starts sending it.
        listener = probe.create_publisher(TwistStamped, 'cmd_vel')
        assert probe.wait_for_subscribers(listener, count=2, timeout=WAIT), \
            recorder.describe()
        # Gone before excite starts: excite does not drive beside another publisher.
        probe.node.destroy_publisher(listener)
        excite = node_processes.start('excite', params={
            'step_duration': 1.5, 'rest_duration': 1.0, 'area_radius': 2.0, 'rate': 20.0,
            'use_sim_time': True, 'enable_stamped_cmd_vel': True})
        assert probe.wait_for(lambda: excite.poll() is not None, timeout=WAIT), \
            excite.describe()
        assert excite.poll() == 0, excite.describe()
        assert recorder.stop() == 0, recorder.describe()
    done = subprocess.run([find_executable('identify'), str(tmp_path / 'ex')],
                          capture_output=True, text=True, timeout=300)
    print(done.stdout)
    assert done.returncode == 0, done.stdout + done.stderr
    text = done.stdout[done.stdout.index('mpc_follower:'):]
    params = yaml.safe_load(text)['mpc_follower']['ros__parameters']
    assert params['linear_time_constant'] == pytest.approx(tau, rel=0.2)
    assert params['angular_time_constant'] == pytest.approx(tau, rel=0.2)
    # The sim applies a command from the start of its 10 ms step on and has no dead time:
    # the fit finds a small negative one (clipped to 0 for the controller).
    assert 0.0 <= params['input_delay'] <= 0.03
