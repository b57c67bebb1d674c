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
import re
import signal
import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.time import Time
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


def stamp_ns_of(time_msg):
    return time_msg.sec * 1_000_000_000 + time_msg.nanosec


def stamp_ns(msg):
    return stamp_ns_of(msg.header.stamp)


def drive(probe, pub, msg, until, timeout=30.0):
    """Publish ``msg`` at about 20 Hz while spinning, until ``until()`` holds; return it."""
    deadline = time.monotonic() + timeout
    while not until() and time.monotonic() < deadline:
        pub.publish(msg)
        probe.spin_for(0.05)
    return until()


def moving_count(odom):
    """Return how many odometry messages carry a nonzero twist."""
    return sum(odometry_to_twist(m) != (0.0, 0.0) for m in list(odom.messages))


def test_sim_node_publishes_odom_at_rate(domain_id, node_processes):
    """
    One odometry message per step, stamped one period after the previous one.

    ``rate`` and ``initial_x`` are given as integers (float parameters take them); SIGTERM
    ends the node as SIGINT does (exit 0, no traceback; every other test stops it by SIGINT).
    """
    sim = node_processes.start('sim', params={
        'rate': 50, 'initial_x': 1, 'initial_y': -2.0, 'initial_yaw': 0.5,
        'odom_frame_id': 'world', 'base_frame_id': 'robot',
        'odom_noise_std': [0.0, 0.0, 0.0]})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom', 200)
        assert probe.wait_for(lambda: len(odom) >= 5, 30), sim.describe()
        odom.clear()
        assert probe.wait_for(lambda: len(odom) >= 100, 30), sim.describe()
        # The rate on the sim's own time: stamps 20 ms apart (stall skips aside).
        stamps = np.array([stamp_ns(m) for m in odom.messages])
        assert_step_stamps(stamps, 20_000_000)
        last = odom.last
        assert (last.header.frame_id, last.child_frame_id) == ('world', 'robot')
        np.testing.assert_allclose(odometry_to_pose(last), [1.0, -2.0, 0.5], atol=1e-12)
        assert odometry_to_twist(last) == (0.0, 0.0)
    assert sim.stop(sig=signal.SIGTERM) == 0, sim.describe()
    assert 'Traceback' not in sim.output()


def test_sim_node_integrates_commands_exactly(domain_id, node_processes):
    start = np.array([1.0, 2.0, 0.3])
    # On sim time: the stamps count the steps exactly (no stall skips).
    sim = node_processes.start('sim', params={
        'initial_x': 1.0, 'initial_y': 2.0, 'initial_yaw': 0.3, 'cmd_timeout': 0.5,
        'publish_clock': True})
    v, w = 0.5, 0.8
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert probe.wait_for(lambda: len(odom) >= 3, 30), sim.describe()
        # Until 50 steps (1 s of sim time) have integrated the command.
        assert drive(probe, pub, cmd_to_twist(v, w), lambda: moving_count(odom) >= 50), \
            sim.describe()
    moving = [k for k, m in enumerate(odom.messages) if odometry_to_twist(m) != (0.0, 0.0)]
    first = moving[0]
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
    """One command moves the robot for exactly cmd_timeout of sim time, then it rests."""
    sim = node_processes.start('sim', params={'cmd_timeout': 0.3, 'publish_clock': True})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom', 200)
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert probe.wait_for(lambda: len(odom) >= 3, 30), sim.describe()
        pub.publish(cmd_to_twist(0.4, 0.0))
        assert probe.wait_for(lambda: moving_count(odom) > 0, 30), sim.describe()
        first_moving = next(k for k, m in enumerate(odom.messages)
                            if odometry_to_twist(m) != (0.0, 0.0))
        # Then 30 more steps: the stop and 15 steps at rest at least.
        assert probe.wait_for(lambda: len(odom) >= first_moving + 30, 30), sim.describe()
        assert sim.wait_for_output('no cmd_vel for 0.3 s: stopping', 10.0), sim.describe()
    after = odom.messages[first_moving:]
    stopped = next(k for k, m in enumerate(after) if odometry_to_twist(m) == (0.0, 0.0))
    moved_for = (stamp_ns(after[stopped]) - stamp_ns(after[0])) * 1e-9
    print(f'moved for {moved_for:.3f} s of sim time after one command (timeout 0.3 s)')
    assert abs(moved_for - 0.3) < 0.01, moved_for
    resting = odometry_to_pose(after[stopped])
    assert resting[0] > 0.1
    for m in after[stopped:]:
        assert odometry_to_twist(m) == (0.0, 0.0)
        np.testing.assert_array_equal(odometry_to_pose(m), resting)
    assert sim.stop() == 0, sim.describe()


def test_sim_node_clock_and_odometry_on_sim_time(domain_id, node_processes):
    """
    /clock and odometry stamps on sim time: 50 messages per simulated second, on its grid.

    The real-time factor itself is a wall-clock figure: tools/node_timing.py measures it.
    """
    sim = node_processes.start('sim', params={
        'publish_clock': True, 'real_time_factor': 4.0, 'cmd_timeout': 0.5,
        'cmd_vel_stamped': True})
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock', 500)
        odom = probe.subscribe(Odometry, 'odom', 500)
        pub = probe.create_publisher(TwistStamped, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert probe.wait_for(lambda: len(clock) >= 5, 30), sim.describe()
        clock.clear()
        odom.clear()
        # One command only: the robot must move for cmd_timeout of *simulated* time.
        pub.publish(cmd_to_twist_stamped(0.5, 0.0, None, 'base_link'))
        # Until 2 s of sim time have passed since the command could have come.
        assert probe.wait_for(lambda: len(odom) >= 100 and time_msg_to_seconds(
            clock.last.clock) > stamp(odom.messages[0]) + 2.0, 30), sim.describe()
    sim_t = np.array([time_msg_to_seconds(m.clock) for m in clock.messages])
    assert np.all(np.diff(sim_t) > 0)
    # Odometry is stamped with simulated time: on the 1 / rate grid, within /clock's span.
    stamps = np.array([stamp(m) for m in odom.messages])
    assert len(stamps) >= 100
    # One odometry message per step: 50 per second of simulated time, none skipped.
    np.testing.assert_allclose(np.diff(stamps), 0.02, atol=1e-6)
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


def test_sim_node_clock_period_publishes_one_clock_a_period(domain_id, node_processes):
    """With clock_period, /clock comes once a period (on its multiples); odometry every step."""
    sim = node_processes.start('sim', params={
        'rate': 100.0, 'publish_clock': True, 'real_time_factor': 4.0, 'clock_period': 0.05})
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock', 500)
        odom = probe.subscribe(Odometry, 'odom', 500)
        assert probe.wait_for(lambda: len(clock) >= 12, 60), sim.describe()
    assert sim.stop() == 0, sim.describe()
    clock_ns = np.array([m.clock.sec * 1_000_000_000 + m.clock.nanosec
                         for m in clock.messages])
    assert np.all(np.diff(clock_ns) > 0)
    np.testing.assert_array_equal(clock_ns % 50_000_000, 0)
    # Odometry still every step (10 ms), so several steps between two /clock messages.
    odom_ns = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                        for m in odom.messages])
    inside = odom_ns[(odom_ns > clock_ns[1]) & (odom_ns <= clock_ns[-1])]
    assert len(inside) > 2 * (len(clock_ns) - 2), (len(inside), len(clock_ns))


def test_sim_node_survives_non_finite_commands(domain_id, node_processes):
    sim = node_processes.start('sim', params={'cmd_timeout': 0.0})
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        assert drive(probe, pub, cmd_to_twist(0.5, 0.0), lambda: odom.last is not None
                     and odometry_to_twist(odom.last)[0] == 0.5), sim.describe()
        assert drive(probe, pub, cmd_to_twist(math.nan, 0.1),
                     lambda: odometry_to_twist(odom.last) == (0.0, 0.0)), sim.describe()
        assert np.all(np.isfinite(odometry_to_pose(odom.last)))
        assert sim.wait_for_output('non-finite cmd_vel', 5.0), sim.describe()
        # Still running and obeying good commands; with cmd_timeout 0 it never times out:
        # 40 steps (0.8 s of sim time, past the default 0.5 s) after, still that command.
        pub.publish(cmd_to_twist(-0.2, 0.3))
        assert probe.wait_for(lambda: odometry_to_twist(odom.last) == (-0.2, 0.3), 5.0)
        odom.clear()
        assert probe.wait_for(lambda: len(odom) >= 40, 30), sim.describe()
        assert all(odometry_to_twist(m) == (-0.2, 0.3) for m in odom.messages)
    assert sim.running()
    assert sim.stop() == 0, sim.describe()       # SIGINT
    assert 'Traceback' not in sim.output()


def test_sim_node_bad_parameter_exits_1(domain_id, node_processes):
    sim = node_processes.start('sim', params={'rate': -5.0})
    nan_timeout = node_processes.start('sim', ros_args=['-p', 'cmd_timeout:=.nan'])
    lockstep = node_processes.start('sim', params={'lockstep': True})
    period = node_processes.start('sim', params={'lockstep': True, 'publish_clock': True,
                                                 'lockstep_period': 0.0})
    for proc, text in ((lockstep, 'lockstep: needs publish_clock:=true'),
                       (period, 'lockstep_period: must be > 0')):
        assert proc.wait(30) == 1, proc.describe()
        assert text in proc.output(), proc.describe()
    assert sim.wait(30) == 1, sim.describe()
    assert 'rate: must be > 0' in sim.output()
    assert nan_timeout.wait(30) == 1, nan_timeout.describe()
    assert 'cmd_timeout: must be finite' in nan_timeout.output(), nan_timeout.describe()


# --------------------------------------------------------------------------- lockstep

PERIOD_NS = 50_000_000      # lockstep_period 0.05 s: five 10 ms steps a tick
STEP_NS = 10_000_000


def lockstep_params(timeout: float = 3.0, **extra: Any) -> dict[str, Any]:
    """Return the parameters of a 100 Hz lockstep sim held every PERIOD_NS, stamped cmd_vel."""
    return {'rate': 100.0, 'publish_clock': True, 'lockstep': True,
            'lockstep_period': 0.05, 'lockstep_timeout': timeout,
            'cmd_vel_stamped': True, 'cmd_timeout': 0.0, **extra}


def test_sim_node_lockstep_holds_the_clock_until_the_tick_command(domain_id, node_processes):
    """
    In lockstep the clock waits at each tick for the command stamped for it.

    The probe answers each boundary only after it saw /clock there, each with another
    speed: the steps after a boundary carry that boundary's command (had the sim run on,
    they would carry the previous one). An older stamp is applied but does not end the hold;
    an unanswered tick ends after lockstep_timeout, logged and counted.

    Lockstep starts with the sim's first command (logged with its time): until then a hold
    lasts one wall period, which a loaded machine can outlast while the probe still reads
    older /clock messages. So the probe answers (warm-up) until that line is in the sim's
    log, and the scripted ticks all come after it: every one of them is held.
    """
    sim = node_processes.start('sim', params=lockstep_params())
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock', 1000)
        odom = probe.subscribe(Odometry, 'odom', 1000)
        pub = probe.create_publisher(TwistStamped, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        answered: dict[int, float] = {}    # boundary (ns) -> speed commanded for it
        after = [0]                          # the scripted ticks come after this (ns)

        def clock_ns() -> int:
            return stamp_ns_of(clock.last.clock) if clock.last is not None else -1

        def next_boundary() -> int:
            assert probe.wait_for(lambda: clock_ns() % PERIOD_NS == 0 and
                                  clock_ns() > max(after[0], max(answered, default=0)),
                                  30), sim.describe()
            return clock_ns()

        def answer(boundary: int, v: float, stamp_at: int | None = None) -> None:
            stamp_at = boundary if stamp_at is None else stamp_at
            msg = cmd_to_twist_stamped(v, 0.0, Time(nanoseconds=stamp_at), 'base_link')
            pub.publish(msg)
            if stamp_at >= boundary:
                answered[boundary] = v

        # Warm-up: answer until the sim logs its first command, where lockstep starts.
        while 'lockstep: first command at' not in sim.output():
            answer(next_boundary(), 0.05)
        first = re.search(r'lockstep: first command at ([0-9.]+) s', sim.output())
        after[0] = max(max(answered), round(float(first.group(1)) * 1e9))
        answered.clear()
        for k in range(12):
            answer(next_boundary(), 0.1 * (k % 4 + 1))
        # An older stamp first (applied, but not the tick's command), then the tick's.
        boundary = next_boundary()
        answer(boundary, 0.9, stamp_at=boundary - PERIOD_NS)
        answer(boundary, 0.25)
        # No answer: the hold ends after lockstep_timeout, logged; the old command goes on.
        skipped = next_boundary()
        assert sim.wait_for_output(f'no cmd_vel for the tick at {skipped * 1e-9:.3f} s', 30), \
            sim.describe()
        answered[skipped] = 0.25
        for k in range(3):
            answer(next_boundary(), 0.15)
        last = max(answered)
        assert probe.wait_for(lambda: clock_ns() >= last + PERIOD_NS, 30), sim.describe()
        assert probe.wait_for(lambda: odom.last is not None and
                              stamp_ns(odom.last) >= last + PERIOD_NS, 30), sim.describe()
    assert sim.stop() == 0, sim.describe()
    assert 'holds, 1 timeouts' in sim.output(), sim.describe()

    # Every step published, on /clock and odometry alike.
    ticks = np.array([stamp_ns_of(m.clock) for m in clock.messages])
    np.testing.assert_array_equal(np.diff(ticks), STEP_NS)
    odom_ns = np.array([stamp_ns(m) for m in odom.messages])
    np.testing.assert_array_equal(np.diff(odom_ns), STEP_NS)
    # The steps of each scripted tick (all after the first command) carry its command.
    assert len(answered) == 17 and min(answered) > after[0], (sorted(answered), after[0])
    for boundary, v in answered.items():
        steps = [m for m, t in zip(odom.messages, odom_ns) if boundary < t <= boundary
                 + PERIOD_NS]
        assert len(steps) == PERIOD_NS // STEP_NS, boundary
        assert all(odometry_to_twist(m) == pytest.approx((v, 0.0)) for m in steps), \
            (boundary * 1e-9, v, [odometry_to_twist(m) for m in steps])


def test_sim_node_lockstep_runs_on_while_its_controller_is_quiet(domain_id, node_processes):
    """
    A controller that goes quiet (Nav2's between goals) is not waited for tick after tick.

    Two holds in a row time out (counted), then the sim runs at real time (logged, nothing
    counted) until a command comes; that restores lockstep: every tick after it is held
    again. Without it, 20 quiet ticks would take 20 lockstep timeouts (40 s here).
    """
    sim = node_processes.start('sim', params=lockstep_params(timeout=2.0))
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock', 1000)
        pub = probe.create_publisher(TwistStamped, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
        answered = [0]

        def clock_ns() -> int:
            return stamp_ns_of(clock.last.clock) if clock.last is not None else -1

        def answer_next() -> None:
            assert probe.wait_for(lambda: clock_ns() % PERIOD_NS == 0 and
                                  clock_ns() > answered[0], 30), sim.describe()
            answered[0] = clock_ns()
            pub.publish(cmd_to_twist_stamped(0.1, 0.0, Time(nanoseconds=answered[0]),
                                             'base_link'))

        while 'lockstep: first command at' not in sim.output():
            answer_next()
        # Quiet: two timeouts, then real time.
        assert sim.wait_for_output('the controller is quiet', 30), sim.describe()
        quiet_at = clock_ns()
        assert probe.wait_for(lambda: clock_ns() >= quiet_at + 20 * PERIOD_NS, 30), \
            sim.describe()
        # A command again: lockstep again, each tick held for its command.
        answered[0] = clock_ns() - 1
        while 'lockstep: commands again at' not in sim.output():
            answer_next()
        for _ in range(5):
            answer_next()
    assert sim.stop() == 0, sim.describe()
    assert 'holds, 2 timeouts, 1 quiet stretches at real time' in sim.output(), sim.describe()


# --------------------------------------------------------------------------- dead time, lags

STEP_S = STEP_NS * 1e-9


def lockstep_step_response(probe, sim, v: float, w: float, ticks_before: int = 10,
                           ticks_after: int = 20):
    """
    Answer every lockstep tick: zero for ``ticks_before`` ticks, then (v, w) for the rest.

    Return the sim time (s) of the tick the step command was stamped for, and the
    odometry received as (stamps s, twists (N, 2)).
    """
    clock = probe.subscribe(Clock, '/clock', 1000)
    odom = probe.subscribe(Odometry, 'odom', 1000)
    pub = probe.create_publisher(TwistStamped, 'cmd_vel', 10)
    assert probe.wait_for_subscribers(pub, 1, 30), sim.describe()
    last = -1
    answered = 0
    step_at = None

    def clock_ns() -> int:
        return stamp_ns_of(clock.last.clock) if clock.last is not None else -1

    while answered < ticks_before + ticks_after:
        assert probe.wait_for(lambda: clock_ns() % PERIOD_NS == 0 and clock_ns() > last,
                              30), sim.describe()
        last = clock_ns()
        moving = answered >= ticks_before
        if moving and step_at is None:
            step_at = last
        pub.publish(cmd_to_twist_stamped(v if moving else 0.0, w if moving else 0.0,
                                         Time(nanoseconds=last), 'base_link'))
        answered += 1
    assert probe.wait_for(lambda: odom.last is not None and stamp_ns(odom.last) >= last,
                          30), sim.describe()
    stamps = np.array([stamp_ns(m) for m in odom.messages]) * 1e-9
    twists = np.array([odometry_to_twist(m) for m in odom.messages])
    return step_at * 1e-9, stamps, twists


def test_sim_node_input_delay_over_dds(domain_id, node_processes):
    """A velocity step shows in odometry's twist input_delay s of sim time later."""
    sim = node_processes.start('sim', params=lockstep_params(input_delay=0.2))
    with TestNode(domain_id) as probe:
        t_cmd, stamps, twists = lockstep_step_response(probe, sim, 0.4, 0.3)
    assert sim.stop() == 0, sim.describe()
    after = stamps > t_cmd
    first = stamps[after][np.nonzero(twists[after, 0] != 0.0)[0][0]]
    delay = first - t_cmd
    print(f'step at {t_cmd:.3f} s of sim time, first in odometry at {first:.3f} s: '
          f'{delay:.3f} s (input_delay 0.2 s, step {STEP_S:g} s)')
    assert abs(delay - 0.2) <= STEP_S + 1e-9, delay
    # Nothing before, the whole step from then on (no lag).
    assert np.all(twists[stamps < first] == 0.0)
    np.testing.assert_allclose(twists[stamps >= first], [[0.4, 0.3]] * int(np.sum(
        stamps >= first)), atol=1e-12)


def test_sim_node_per_axis_lags_over_dds(domain_id, node_processes):
    """Per-axis time constants: each axis rises to 63 % after its own tau."""
    sim = node_processes.start('sim', params=lockstep_params(
        actuator_time_constant=0.5, linear_time_constant=0.25, angular_time_constant=0.1))
    with TestNode(domain_id) as probe:
        t_cmd, stamps, twists = lockstep_step_response(probe, sim, 1.0, 2.0)
    assert sim.stop() == 0, sim.describe()
    after = stamps > t_cmd + 1e-9
    t = stamps[after] - t_cmd
    for axis, (target, tau) in enumerate(((1.0, 0.25), (2.0, 0.1))):
        response = twists[after, axis] / target
        rise = t[np.nonzero(response >= 1.0 - math.exp(-1.0))[0][0]]
        print(f'axis {axis}: 63 % after {rise:.3f} s (tau {tau} s)')
        assert tau - 1e-9 <= rise <= tau + STEP_S + 1e-9, rise
        # The exact first-order response at every step.
        np.testing.assert_allclose(response, 1.0 - np.exp(-t / tau), atol=1e-9)
    assert np.all(twists[stamps <= t_cmd + 1e-9] == 0.0)
