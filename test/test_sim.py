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

"""Simulated unicycle: core kinematics in process, and the ``sim`` node as its own process."""

import dataclasses
import math
import signal
import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from rosgraph_msgs.msg import Clock

from mpc_follower.conversions import (cmd_to_twist, cmd_to_twist_stamped, odometry_to_pose,
                                      odometry_to_twist, time_msg_to_seconds)
from mpc_follower.core.model import exact_step
from mpc_follower.core.sim import SimParams, SimState, UnicycleSim
from mpc_follower.nodes.sim import MAX_CATCH_UP_STEPS

# --------------------------------------------------------------------------- core


def assert_step_stamps(stamps_ns: np.ndarray, period_ns: int) -> None:
    """
    Check odometry stamps advance by exactly one step, apart from documented stall skips.

    A stall of more than ``MAX_CATCH_UP_STEPS`` steps (a loaded machine) is skipped and the
    schedule restarts from the clock, so that gap is longer than the catch-up limit; every
    other gap is one period to the nanosecond, and those are most of them.
    """
    gaps = np.diff(stamps_ns)
    exact = np.abs(gaps - period_ns) <= 1
    skipped = gaps > MAX_CATCH_UP_STEPS * period_ns
    assert np.all(exact | skipped), gaps
    assert np.count_nonzero(exact) >= 0.75 * len(gaps), gaps


def test_unlimited_sim_follows_the_exact_circle():
    sim = UnicycleSim(initial_pose=(0.0, 0.0, 0.0))
    v, w, dt = 1.0, 0.5, 0.02
    for _ in range(157):
        state = sim.step((v, w), dt)
    t = 157 * dt
    radius = v / w
    np.testing.assert_allclose(state.pose[:2], [radius * math.sin(w * t),
                                                radius * (1 - math.cos(w * t))], atol=1e-12)
    assert math.isclose(state.pose[2], w * t, abs_tol=1e-12)
    assert math.isclose(state.t, t, rel_tol=1e-12)
    np.testing.assert_array_equal(state.twist, [v, w])


def test_yaw_is_wrapped_and_step_matches_exact_step():
    sim = UnicycleSim(initial_pose=(1.0, 2.0, 3.0))
    state = sim.step((0.5, 2.0), 0.1)
    expected = exact_step([1.0, 2.0, 3.0], [0.5, 2.0], 0.1)
    np.testing.assert_allclose(state.pose[:2], expected[:2], atol=1e-15)
    assert -math.pi <= state.pose[2] < math.pi
    assert math.isclose(state.pose[2], expected[2] - 2 * math.pi)
    assert UnicycleSim(initial_pose=(0, 0, 7.0)).state.pose[2] == pytest.approx(7.0 - 2 * math.pi)


def test_velocity_limits_saturate_both_signs():
    sim = UnicycleSim(SimParams(max_linear_vel=0.5, max_angular_vel=1.0))
    np.testing.assert_array_equal(sim.step((2.0, -3.0), 0.1).twist, [0.5, -1.0])
    np.testing.assert_array_equal(sim.step((-2.0, 0.2), 0.1).twist, [-0.5, 0.2])


def test_acceleration_limits_ramp_the_twist():
    sim = UnicycleSim(SimParams(max_linear_accel=2.0, max_angular_accel=1.0))
    twists = [sim.step((1.0, -1.0), 0.1).twist.copy() for _ in range(7)]
    np.testing.assert_allclose([t[0] for t in twists], [0.2, 0.4, 0.6, 0.8, 1.0, 1.0, 1.0])
    np.testing.assert_allclose([t[1] for t in twists], [-0.1 * (k + 1) for k in range(7)])
    # Braking is limited too.
    np.testing.assert_allclose(sim.step((0.0, 0.0), 0.1).twist, [0.8, -0.6])


def test_actuator_lag_is_the_exact_first_order_response():
    tau = 0.2
    for dt, n in ((0.01, 50), (0.05, 10), (0.25, 2)):
        sim = UnicycleSim(SimParams(actuator_time_constant=tau))
        for _ in range(n):
            state = sim.step((1.0, 2.0), dt)
        expected = 1.0 - math.exp(-0.5 / tau)  # same at t = 0.5 s whatever the step
        np.testing.assert_allclose(state.twist, [expected, 2.0 * expected], rtol=1e-12)
    first = UnicycleSim(SimParams(actuator_time_constant=tau)).step((1.0, 0.0), 0.02)
    assert math.isclose(first.twist[0], 1.0 - math.exp(-0.02 / tau))
    # The pose integrates the applied (lagged) twist, not the command.
    assert math.isclose(first.pose[0], first.twist[0] * 0.02)


def test_noise_is_on_the_measurement_only_and_reproducible():
    params = SimParams(pose_noise_std=(0.05, 0.1, 0.02), twist_noise_std=0.01, seed=42)
    noisy, again, clean = UnicycleSim(params), UnicycleSim(params), UnicycleSim()
    samples = []
    for _ in range(2000):
        cmd = (0.3, 0.1)
        true = noisy.step(cmd, 0.02)
        again.step(cmd, 0.02)
        np.testing.assert_array_equal(true.pose, clean.step(cmd, 0.02).pose)
        m = noisy.measure()
        m2 = again.measure()
        np.testing.assert_array_equal(m.pose, m2.pose)
        np.testing.assert_array_equal(m.twist, m2.twist)
        assert m.t == true.t
        samples.append(np.concatenate([m.pose - true.pose, m.twist - true.twist]))
    err = np.array(samples)
    err[:, 2] = np.remainder(err[:, 2] + math.pi, 2 * math.pi) - math.pi
    np.testing.assert_allclose(err.std(axis=0), [0.05, 0.1, 0.02, 0.01, 0.01], rtol=0.08)
    np.testing.assert_allclose(err.mean(axis=0), 0.0, atol=0.01)
    other = UnicycleSim(params.replace(seed=43))
    other.step((0.3, 0.1), 0.02)
    assert not np.array_equal(other.measure().pose, UnicycleSim(params).measure().pose)
    np.testing.assert_allclose(params.pose_covariance, [0.0025, 0.01, 0, 0, 0, 0.0004])
    np.testing.assert_allclose(params.twist_covariance, [0.0001, 0, 0, 0, 0, 0.0001])


def test_inputs_are_not_modified_and_states_are_frozen():
    pose = np.array([1.0, 2.0, 0.5])
    cmd = np.array([5.0, 5.0])
    sim = UnicycleSim(SimParams(max_linear_vel=1.0, max_angular_vel=1.0,
                                actuator_time_constant=0.1), pose)
    pose[0] = 100.0  # the sim keeps its own copy
    assert sim.state.pose[0] == 1.0
    state = sim.step(cmd, 0.1)
    np.testing.assert_array_equal(cmd, [5.0, 5.0])
    with pytest.raises(ValueError):
        state.pose[0] = 0.0
    with pytest.raises(ValueError):
        state.twist[0] = 0.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        state.t = 1.0
    before = state.pose.copy()
    sim.step(cmd, 0.1)
    np.testing.assert_array_equal(state.pose, before)
    assert isinstance(state, SimState)


@pytest.mark.parametrize('kwargs, field', [
    ({'max_linear_vel': -1.0}, 'max_linear_vel'),
    ({'max_angular_accel': math.nan}, 'max_angular_accel'),
    ({'actuator_time_constant': math.inf}, 'actuator_time_constant'),
    ({'max_angular_vel': True}, 'max_angular_vel'),
    ({'pose_noise_std': (0.1, 0.1)}, 'pose_noise_std'),
    ({'twist_noise_std': -0.1}, 'twist_noise_std'),
    ({'seed': -3}, 'seed'),
    ({'seed': 1.5}, 'seed'),
])
def test_params_validate(kwargs, field):
    with pytest.raises(ValueError, match=field):
        SimParams(**kwargs)


def test_step_rejects_bad_command_and_dt_without_changing_state():
    sim = UnicycleSim()
    sim.step((1.0, 0.0), 0.1)
    before = sim.state
    for cmd, dt in (((math.nan, 0.0), 0.1), ((0.0, math.inf), 0.1), ((1.0, 0.0), 0.0),
                    ((1.0, 0.0), -0.1), ((1.0, 0.0), math.nan)):
        with pytest.raises(ValueError):
            sim.step(cmd, dt)
    assert sim.state is before
    assert sim.reset((3.0, 4.0, 0.0)).twist.tolist() == [0.0, 0.0]
    with pytest.raises(ValueError, match='pose'):
        sim.reset((math.nan, 0.0, 0.0))


# --------------------------------------------------------------------------- node


def stamp(msg):
    return time_msg_to_seconds(msg.header.stamp)


def stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def drive(probe, pub, msg, duration):
    """Publish ``msg`` at 20 Hz for ``duration`` s while spinning; return the last send time."""
    end = time.monotonic() + duration
    while time.monotonic() < end:
        pub.publish(msg)
        sent = time.monotonic()
        probe.spin_for(0.05)
    return sent


def test_sim_node_publishes_odom_at_rate(domain_id, node_processes):
    sim = node_processes.start('sim', params={
        'rate': 50.0, 'initial_x': 1.0, 'initial_y': -2.0, 'initial_yaw': 0.5,
        'odom_frame_id': 'world', 'base_frame_id': 'robot',
        'odom_noise_std': [0.0, 0.0, 0.0]})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        assert probe.wait_for(lambda: len(odom) >= 5, 30), sim.describe()
        odom.clear()
        probe.spin_for(2.0)
        n = len(odom)
        span = odom.times[-1] - odom.times[0]
        rate = (n - 1) / span
        print(f'odom rate {rate:.2f} Hz over {span:.2f} s ({n} messages)')
        assert 45.0 < rate < 55.0, sim.describe()
        stamps = np.array([stamp_ns(m) for m in odom.messages])
        assert_step_stamps(stamps, 20_000_000)
        last = odom.last
        assert (last.header.frame_id, last.child_frame_id) == ('world', 'robot')
        np.testing.assert_allclose(odometry_to_pose(last), [1.0, -2.0, 0.5], atol=1e-12)
        assert odometry_to_twist(last) == (0.0, 0.0)
    assert sim.stop() == 0, sim.describe()


def test_sim_node_integrates_commands_exactly(domain_id, node_processes):
    start = np.array([1.0, 2.0, 0.3])
    sim = node_processes.start('sim', params={
        'initial_x': 1.0, 'initial_y': 2.0, 'initial_yaw': 0.3, 'cmd_timeout': 0.5})
    v, w = 0.5, 0.8
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert probe.wait_for(lambda: len(odom) >= 3, 30), sim.describe()
        sent = time.monotonic()
        drive(probe, pub, cmd_to_twist(v, w), 1.2)
    moving = [k for k, m in enumerate(odom.messages) if odometry_to_twist(m) != (0.0, 0.0)]
    assert moving, sim.describe()
    first = moving[0]
    latency = odom.times[first] - sent
    print(f'cmd_vel -> odom latency {latency * 1e3:.1f} ms')
    assert latency < 0.5
    before = odom.messages[first - 1]
    np.testing.assert_allclose(odometry_to_pose(before), start, atol=1e-12)
    errors = []
    for k in moving:
        msg = odom.messages[k]
        assert odometry_to_twist(msg) == pytest.approx((v, w), abs=1e-12)
        expected = exact_step(start, [v, w], (stamp_ns(msg) - stamp_ns(before)) * 1e-9)
        got = odometry_to_pose(msg)
        errors.append(max(np.max(np.abs(got[:2] - expected[:2])),
                          abs(math.remainder(got[2] - expected[2], 2 * math.pi))))
    duration = (stamp_ns(odom.messages[moving[-1]]) - stamp_ns(before)) * 1e-9
    print(f'integration error {max(errors):.2e} over {duration:.2f} s ({len(moving)} steps)')
    assert duration > 0.9
    assert max(errors) < 1e-6
    assert sim.stop() == 0, sim.describe()


def test_sim_node_stops_after_cmd_timeout(domain_id, node_processes):
    sim = node_processes.start('sim', params={'cmd_timeout': 0.3})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        last_sent = drive(probe, pub, cmd_to_twist(0.4, 0.0), 0.5)
        assert probe.wait_for(lambda: odom.last is not None
                              and odometry_to_twist(odom.last) == (0.0, 0.0)
                              and odom.times[-1] > last_sent, 5.0), sim.describe()
        stopped_at = odom.times[-1] - last_sent
        print(f'stopped {stopped_at * 1e3:.0f} ms after the last command (timeout 300 ms)')
        assert 0.25 < stopped_at < 0.6
        resting = odometry_to_pose(odom.last)
        assert resting[0] > 0.1
        odom.clear()
        probe.spin_for(0.5)
        assert len(odom) > 15
        for m in odom.messages:
            np.testing.assert_array_equal(odometry_to_pose(m), resting)
        assert sim.wait_for_output('no cmd_vel for 0.3 s: stopping', 1.0), sim.describe()
    assert sim.stop() == 0, sim.describe()


def test_sim_node_clock_runs_at_real_time_factor(domain_id, node_processes):
    sim = node_processes.start('sim', params={
        'publish_clock': True, 'real_time_factor': 4.0, 'cmd_timeout': 0.5,
        'cmd_vel_stamped': True})
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock')
        odom = probe.subscribe(Odometry, 'odom', 50)
        pub = probe.create_publisher(TwistStamped, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert probe.wait_for(lambda: len(clock) >= 5, 30), sim.describe()
        clock.clear()
        odom.clear()
        # One command only: the robot must move for cmd_timeout of *simulated* time.
        pub.publish(cmd_to_twist_stamped(0.5, 0.0, None, 'base_link'))
        probe.spin_for(2.0)
    sim_t = np.array([time_msg_to_seconds(m.clock) for m in clock.messages])
    factor = (sim_t[-1] - sim_t[0]) / (clock.times[-1] - clock.times[0])
    print(f'real time factor {factor:.2f} (asked 4.0), {len(clock)} clock messages')
    assert 3.6 < factor < 4.4, sim.describe()
    assert np.all(np.diff(sim_t) > 0)
    # Odometry is stamped with simulated time: on the 1 / rate grid, within /clock's span.
    stamps = np.array([stamp(m) for m in odom.messages])
    assert len(stamps) > 100
    np.testing.assert_allclose(stamps * 50.0, np.round(stamps * 50.0), atol=1e-6)
    assert sim_t[0] - 0.1 <= stamps[0] and stamps[-1] <= sim_t[-1] + 0.1
    moving = [stamp(m) for m in odom.messages if odometry_to_twist(m)[0] != 0.0]
    stopped = [stamp(m) for m in odom.messages
               if odometry_to_twist(m) == (0.0, 0.0) and moving and stamp(m) > moving[0]]
    assert moving and stopped, sim.describe()
    moved_for = stopped[0] - moving[0]
    print(f'moved for {moved_for:.3f} s of sim time after one command (timeout 0.5 s)')
    assert abs(moved_for - 0.5) < 0.03
    assert sim.stop() == 0, sim.describe()


def test_sim_node_survives_non_finite_commands(domain_id, node_processes):
    sim = node_processes.start('sim', params={'cmd_timeout': 0.0})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        drive(probe, pub, cmd_to_twist(0.5, 0.0), 0.3)
        assert probe.wait_for(lambda: odom.last is not None
                              and odometry_to_twist(odom.last)[0] == 0.5, 5.0)
        drive(probe, pub, cmd_to_twist(math.nan, 0.1), 0.3)
        assert probe.wait_for(lambda: odometry_to_twist(odom.last) == (0.0, 0.0), 5.0)
        assert np.all(np.isfinite(odometry_to_pose(odom.last)))
        assert sim.wait_for_output('non-finite cmd_vel', 5.0), sim.describe()
        # Still running and obeying good commands; with cmd_timeout 0 it never times out.
        pub.publish(cmd_to_twist(-0.2, 0.3))
        assert probe.wait_for(lambda: odometry_to_twist(odom.last) == (-0.2, 0.3), 5.0)
        probe.spin_for(0.8)
        assert odometry_to_twist(odom.last) == (-0.2, 0.3)
    assert sim.running()
    assert sim.stop() == 0, sim.describe()


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_sim_node_exits_cleanly_on_signal(domain_id, node_processes, sig):
    sim = node_processes.start('sim')
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        assert probe.wait_for(lambda: len(odom) >= 1, 30), sim.describe()
    assert sim.stop(sig=sig) == 0, sim.describe()
    assert 'Traceback' not in sim.output()


def test_sim_node_bad_parameter_exits_1(domain_id, node_processes):
    sim = node_processes.start('sim', params={'rate': -5.0})
    nan_timeout = node_processes.start('sim', ros_args=['-p', 'cmd_timeout:=.nan'])
    assert sim.wait(30) == 1, sim.describe()
    assert 'rate: must be > 0' in sim.output()
    assert nan_timeout.wait(30) == 1, nan_timeout.describe()
    assert 'cmd_timeout: must be finite' in nan_timeout.output(), nan_timeout.describe()


def test_sim_node_takes_integer_values_for_float_parameters(domain_id, node_processes):
    sim = node_processes.start('sim', params={'rate': 100, 'initial_x': 2})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        assert probe.wait_for(lambda: len(odom) >= 20, 30), sim.describe()
        stamps = np.array([stamp_ns(m) for m in odom.messages])
        assert_step_stamps(stamps, 10_000_000)
        np.testing.assert_allclose(odometry_to_pose(odom.last), [2.0, 0.0, 0.0], atol=1e-12)
    assert sim.stop() == 0, sim.describe()
