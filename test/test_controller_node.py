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
The controller node as its own process, observed from outside on ``cmd_vel``.

An in-process probe node plays the robot (``ProbeSim``: the exact unicycle driven by
``cmd_vel``, publishing ``odom``) and the path source. Every safety behaviour is checked on
what reaches ``cmd_vel``, with its reaction time measured and printed (``-s`` shows them).
The helpers here are shared with test_params.py and test_controller_closed_loop.py.
"""

from __future__ import annotations

import math
import signal
import time
from typing import Any, Callable, Sequence

from builtin_interfaces.msg import Time as BuiltinTime
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import ArrayLike
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.time import Time
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import NodeProcess, Received, TestNode

from mpc_follower import bagio, conversions
from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.model import exact_step
from mpc_follower.core.paths import straight_line
from mpc_follower.nodes.controller import predict_pose, stamp_nanoseconds
from mpc_follower.tools import analyze

WAIT = 15.0            # s, deadline of discovery / start-up waits
FREQ = 20.0            # Hz, controller_frequency used by these tests
TICK = 1.0 / FREQ
ODOM_TIMEOUT = 0.5     # s
# Allowance for DDS delivery and the probe's own executor on a loaded 2-core machine.
SLACK = 0.15           # s

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
RELIABLE_ODOM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE)


# --------------------------------------------------------------------------- helpers


class ProbeSim:
    """
    An in-process unicycle: integrates the latest ``cmd_vel`` exactly, publishes ``odom``.

    ``mode``: 'ok' publishes the pose, 'silent' publishes nothing (odometry stops), 'nan'
    publishes a NaN pose. It runs on a timer of the probe node, so it steps whenever the test
    spins the probe (``wait_for`` / ``spin_for``).
    """

    def __init__(self, probe: TestNode, pose: ArrayLike = (0.0, 0.0, 0.0), rate: float = 50.0,
                 stamped: bool = False, odom_qos: Any = qos_profile_sensor_data,
                 frame_id: str = 'odom', mode: str = 'ok') -> None:
        self.probe = probe
        self.pose = np.asarray(pose, dtype=float).copy()
        self.mode = mode
        self.frame_id = frame_id
        self.cmds = probe.subscribe(TwistStamped if stamped else Twist, 'cmd_vel', 50)
        self.odom_pub = probe.create_publisher(Odometry, 'odom', odom_qos)
        self.last_valid_odom: float | None = None   # time.monotonic() of the last 'ok' odom
        # Replaces the odometry stamp (probe clock now -> header.stamp) when set.
        self.stamp: Callable[[Time], Any] | None = None
        self.poses: list[np.ndarray] = []
        self.pose_times: list[float] = []
        self._last = time.monotonic()
        self._timer = probe.node.create_timer(1.0 / rate, self._step)

    def _step(self) -> None:
        now = time.monotonic()
        dt, self._last = min(now - self._last, 0.1), now
        if self.cmds.last is not None:
            u = np.array(conversions.twist_to_cmd(self.cmds.last))
            if np.all(np.isfinite(u)):
                self.pose = exact_step(self.pose, u, dt)
        self.poses.append(self.pose.copy())
        self.pose_times.append(now)
        if self.mode == 'silent':
            return
        pose = self.pose if self.mode == 'ok' else np.full(3, math.nan)
        clock = self.probe.node.get_clock().now()
        msg = conversions.pose_twist_to_odometry(pose, (0.0, 0.0), clock, frame_id=self.frame_id)
        if self.stamp is not None:
            msg.header.stamp = self.stamp(clock)
        self.odom_pub.publish(msg)
        if self.mode == 'ok':
            self.last_valid_odom = now

    def set_mode(self, mode: str) -> float:
        """Switch the odometry mode; return the monotonic time of the switch."""
        self.mode = mode
        return time.monotonic()


def cmd(msg: Any) -> tuple[float, float]:
    """Return (v, w) of a Twist or TwistStamped."""
    return conversions.twist_to_cmd(msg)


def is_zero(msg: Any) -> bool:
    """Return whether a command is exactly zero."""
    v, w = cmd(msg)
    return v == 0.0 and w == 0.0


def is_moving(msg: Any) -> bool:
    """Return whether a command drives forward."""
    return cmd(msg)[0] > 1e-3


def first_time(received: Received, after: float, predicate: Callable[[Any], bool]
               ) -> float | None:
    """Return the receive time of the first message after ``after`` with ``predicate``."""
    for msg, t in zip(list(received.messages), list(received.times)):
        if t > after and predicate(msg):
            return t
    return None


def wait_reaction(probe: TestNode, received: Received, after: float,
                  predicate: Callable[[Any], bool], timeout: float) -> float | None:
    """Spin until a message after ``after`` satisfies ``predicate``; return the delay (s)."""
    probe.wait_for(lambda: first_time(received, after, predicate) is not None, timeout)
    t = first_time(received, after, predicate)
    return None if t is None else t - after


def wait_steady(probe: TestNode, received: Received, predicate: Callable[[Any], bool],
                count: int = 5, timeout: float = 10.0) -> bool:
    """Wait until the last ``count`` commands all satisfy ``predicate``."""
    def ok() -> bool:
        last = list(received.messages)[-count:]
        return len(last) == count and all(predicate(m) for m in last)
    return probe.wait_for(ok, timeout)


def command_rate(received: Received, since: float) -> float:
    """Return the message rate (Hz) of messages received after ``since``."""
    times = [t for t in received.times if t > since]
    if len(times) < 2:
        return 0.0
    return (len(times) - 1) / (times[-1] - times[0])


def path_msg(points: ArrayLike, frame_id: str = 'odom', stamp: Any = None) -> Path:
    """Return a nav_msgs/Path; NaN and degenerate points pass unchanged."""
    return conversions.array_to_path(np.asarray(points, dtype=float), frame_id, stamp)


def line_ahead(pose: ArrayLike, length: float, points: int = 200) -> np.ndarray:
    """Return a straight path from the robot's position along its heading."""
    p = np.asarray(pose, dtype=float)
    return straight_line(length=length, heading=float(p[2]), points=points,
                         start=(float(p[0]), float(p[1])))


def assert_all_finite(received: Received) -> None:
    """Assert no command ever carried a non-finite number."""
    bad = [cmd(m) for m in received.messages if not all(map(math.isfinite, cmd(m)))]
    assert not bad, f'non-finite commands on cmd_vel: {bad[:5]}'


def controller_params(**overrides: Any) -> dict[str, Any]:
    """Return the controller parameters of these tests (with ``overrides``)."""
    params = {'controller_frequency': FREQ, 'odom_timeout': ODOM_TIMEOUT,
              'desired_linear_vel': 0.3, 'max_linear_vel': 0.5}
    params.update(overrides)
    return params


def wait_matched(probe: TestNode, proc: NodeProcess, publishers: Sequence[Any] = (),
                 subscriptions: Sequence[Any] = ()) -> None:
    """Wait until the controller process is matched with the probe's endpoints."""
    for pub in publishers:
        assert probe.wait_for_subscribers(pub, timeout=WAIT), \
            f'{pub.topic_name}: no subscriber\n{proc.describe()}'
    for sub in subscriptions:
        assert probe.wait_for_publishers(sub, timeout=WAIT), \
            f'no publisher for a subscription\n{proc.describe()}'


def wait_output(probe: TestNode, proc: NodeProcess, text: str, timeout: float = 5.0) -> bool:
    """Spin the probe (its sim keeps running) until ``text`` is in the process's output."""
    return probe.wait_for(lambda: text in proc.output(), timeout)


def report(name: str, value: float | None, unit: str = 's') -> None:
    """Print a measured figure (shown with ``pytest -s``)."""
    text = 'never' if value is None else f'{value:.3f} {unit}'
    print(f'[controller] {name}: {text}')


def follower_refusal(points: ArrayLike) -> str:
    """Return the core's reason for refusing a path (what the node must log)."""
    try:
        PathFollower().set_path(points)
    except ValueError as exc:
        return str(exc)
    raise AssertionError('the core accepts this path')


def diagnostics_of(msg: DiagnosticArray) -> tuple[int, str, dict[str, str]]:
    """Return (level, message, key/values) of the controller's status in a DiagnosticArray."""
    status = msg.status[0]
    return status.level[0], status.message, conversions.diagnostic_status_values(status)


# --------------------------------------------------------------------------- tests


def assert_signal_stops_with_zero(probe, proc, sim, sig) -> None:
    """Signal the moving controller: it exits 0 and its last command is zero."""
    t_signal = time.monotonic()
    proc.send_signal(sig)
    assert probe.wait_for(lambda: proc.poll() is not None, 10.0), 'did not exit'
    assert proc.returncode == 0, proc.describe()
    zero = wait_reaction(probe, sim.cmds, t_signal, is_zero, 2.0)
    report(f'{signal.Signals(sig).name} -> zero command', zero)
    probe.spin_for(0.2)
    assert zero is not None and is_zero(sim.cmds.last), proc.describe()
    assert is_moving(sim.cmds.messages[-2])


def test_safety_behaviours_on_cmd_vel(domain_id, node_processes):
    """Zero commands at the rate when idle; stale/NaN odom, empty/bad/foreign paths stop."""
    proc = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe, mode='silent')
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics')
        predicted = probe.subscribe(Path, '/mpc_follower/predicted_path')
        reference = probe.subscribe(Path, '/mpc_follower/reference_path')
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        cmds = sim.cmds

        # Before any odometry or path: zero commands at the controller rate.
        t0 = time.monotonic()
        assert probe.wait_for(lambda: len([t for t in cmds.times if t > t0]) >= 20, WAIT)
        idle_rate = command_rate(cmds, t0)
        report('idle command rate (no odom, no path)', idle_rate, 'Hz')
        assert all(is_zero(m) for m in cmds.messages)
        assert abs(idle_rate - FREQ) < 0.2 * FREQ
        assert probe.wait_for(lambda: diag.last is not None and
                              'waiting for odometry' in diagnostics_of(diag.last)[1], WAIT)
        assert diagnostics_of(diag.last)[2]['status'] == 'no_odometry'

        t0 = time.monotonic()
        probe.spin_for(1.0)
        diag_rate = command_rate(diag, t0)
        report('diagnostics rate', diag_rate, 'Hz')
        assert 8.0 < diag_rate < 11.0

        # A path in 'map' before any odometry: refused once odometry (in 'odom') arrives.
        line = straight_line(length=40.0, points=400)
        path_pub.publish(path_msg(line, frame_id='map'))
        probe.spin_for(0.3)
        foreign = "path frame_id 'map' is not the odometry frame 'odom'"
        assert foreign not in proc.output()
        sim.set_mode('ok')
        assert wait_output(probe, proc, foreign, 5.0), proc.output()
        # Odometry but no (valid) path: still zero.
        t0 = time.monotonic()
        assert probe.wait_for(lambda: len([t for t in cmds.times if t > t0 + 0.3]) >= 5, WAIT)
        assert all(is_zero(m) for m in cmds.messages)

        # A path: the robot drives.
        t_path = time.monotonic()
        path_pub.publish(path_msg(line))
        start_delay = wait_reaction(probe, cmds, t_path, is_moving, WAIT)
        report('path -> first forward command', start_delay)
        assert start_delay is not None, proc.output()
        t0 = time.monotonic()
        probe.spin_for(2.0)
        rate = command_rate(cmds, t0)
        report(f'command rate while following (controller_frequency {FREQ:g} Hz)', rate, 'Hz')
        assert abs(rate - FREQ) < 0.15 * FREQ
        assert wait_steady(probe, cmds, is_moving)

        # Predictions and diagnostics while following.
        assert probe.wait_for(lambda: predicted.last is not None and reference.last is not None
                              and len(predicted.last.poses) > 0, WAIT)
        plan = conversions.poses_to_array(predicted.last.poses)
        assert predicted.last.header.frame_id == 'odom'
        assert plan.shape == (21, 3) and np.all(np.isfinite(plan))
        assert len(reference.last.poses) == 21
        t0 = time.monotonic()
        assert probe.wait_for(lambda: diag.times and diag.times[-1] > t0 and
                              diagnostics_of(diag.last)[2].get('status') == 'ok', WAIT)
        level, message, values = diagnostics_of(diag.last)
        assert level == 0, message
        for key in ('status', 'solve_time', 'cross_track_error', 'progress', 'path_length',
                    'odom_age'):
            assert key in values, values
        assert 0.0 < float(values['solve_time']) < 0.05
        assert abs(float(values['path_length']) - 40.0) < 0.5
        assert 0.0 <= float(values['odom_age']) <= ODOM_TIMEOUT
        assert abs(float(values['cross_track_error'])) < 0.05

        # Odometry stops: zero once it is older than odom_timeout; resumes when it returns.
        sim.set_mode('silent')
        last_odom = sim.last_valid_odom
        stale = wait_reaction(probe, cmds, last_odom, is_zero, WAIT)
        report(f'odometry stops -> zero (odom_timeout {ODOM_TIMEOUT} s)', stale)
        assert stale is not None and ODOM_TIMEOUT - TICK < stale < ODOM_TIMEOUT + 2 * TICK + \
            SLACK, stale
        assert wait_steady(probe, cmds, is_zero)
        t0 = time.monotonic()
        assert probe.wait_for(lambda: diag.times and diag.times[-1] > t0, WAIT)
        assert 'odometry is' in diagnostics_of(diag.last)[1]
        assert diagnostics_of(diag.last)[2]['status'] == 'stale_odometry'
        t_resume = sim.set_mode('ok')
        resume = wait_reaction(probe, cmds, t_resume, is_moving, WAIT)
        report('odometry back -> forward command', resume)
        assert resume is not None and resume < 2 * TICK + SLACK
        first = next(m for m, t in zip(cmds.messages, cmds.times) if t > t_resume and
                     is_moving(m))
        report('first speed after the odometry stall (robot was stopped)', cmd(first)[0],
               'm/s')
        # It starts again from standstill within the acceleration bound (default 1 m/s^2).
        assert cmd(first)[0] <= MpcConfig().max_linear_accel / FREQ + 1e-6, cmd(first)

        # Non-finite odometry is ignored: the last valid one ages out the same way.
        assert wait_steady(probe, cmds, is_moving)
        sim.set_mode('nan')
        last_odom = sim.last_valid_odom
        nan_stop = wait_reaction(probe, cmds, last_odom, is_zero, WAIT)
        report('NaN odometry -> zero (after odom_timeout)', nan_stop)
        assert nan_stop is not None and ODOM_TIMEOUT - TICK < nan_stop < ODOM_TIMEOUT + \
            2 * TICK + SLACK, nan_stop
        assert wait_steady(probe, cmds, is_zero)
        t_resume = sim.set_mode('ok')
        resume = wait_reaction(probe, cmds, t_resume, is_moving, WAIT)
        report('valid odometry after NaN -> forward command', resume)
        assert resume is not None and resume < 2 * TICK + SLACK

        # An empty path stops and forgets; a new path resumes.
        assert wait_steady(probe, cmds, is_moving)
        t_event = time.monotonic()
        path_pub.publish(path_msg(np.zeros((0, 2))))
        empty_stop = wait_reaction(probe, cmds, t_event, is_zero, WAIT)
        report('empty path -> zero', empty_stop)
        assert empty_stop is not None and empty_stop < 2 * TICK + SLACK
        assert wait_steady(probe, cmds, is_zero, count=10)
        t_event = time.monotonic()
        path_pub.publish(path_msg(line))
        resume = wait_reaction(probe, cmds, t_event, is_moving, WAIT)
        report('new path after empty -> forward command', resume)
        assert resume is not None and resume < 2 * TICK + SLACK

        # Invalid paths are refused with the follower's reason; the old path is forgotten.
        nan_line = np.column_stack([line[:, 0], np.where(line[:, 0] > 5.0, np.nan, 0.0)])
        for bad, what in ((nan_line, 'NaN'),
                          (np.array([[1.0, 1.0], [1.0, 1.0]]), 'one distinct point')):
            assert wait_steady(probe, cmds, is_moving)
            t_event = time.monotonic()
            path_pub.publish(path_msg(bad))
            bad_stop = wait_reaction(probe, cmds, t_event, is_zero, WAIT)
            report(f'invalid path ({what}) -> zero', bad_stop)
            assert bad_stop is not None and bad_stop < 2 * TICK + SLACK
            assert wait_steady(probe, cmds, is_zero, count=10)
            reason = follower_refusal(bad)
            assert wait_output(probe, proc, f'path refused, stopping: {reason}', 5.0), reason
            level, message, _ = diagnostics_of(diag.last)
            assert level == 2 and 'path refused' in message, message
            path_pub.publish(path_msg(line))
        assert wait_reaction(probe, cmds, time.monotonic(), is_moving, WAIT) is not None

        # A path in another frame is refused naming both frames.
        assert wait_steady(probe, cmds, is_moving)
        t_event = time.monotonic()
        path_pub.publish(path_msg(line, frame_id='map'))
        frame_stop = wait_reaction(probe, cmds, t_event, is_zero, WAIT)
        report("path in 'map' (odometry in 'odom') -> zero", frame_stop)
        assert frame_stop is not None and frame_stop < 2 * TICK + SLACK
        assert probe.wait_for(lambda: proc.output().count(foreign) == 2, 5.0), proc.output()
        assert wait_steady(probe, cmds, is_zero, count=10)

        # A path with an empty frame_id is taken to be in odometry's frame (warning).
        t_event = time.monotonic()
        path_pub.publish(path_msg(line, frame_id=''))
        resume = wait_reaction(probe, cmds, t_event, is_moving, WAIT)
        report("path with frame_id '' -> forward command", resume)
        assert resume is not None and resume < 2 * TICK + SLACK
        assert wait_output(probe, proc, 'empty frame_id', 5.0)

        # Goal reached: zero velocity, logged once.
        assert wait_steady(probe, cmds, is_moving)
        t_event = time.monotonic()
        short = line_ahead(sim.pose, 0.6)
        path_pub.publish(path_msg(short))
        goal = wait_reaction(probe, cmds, t_event, is_zero, WAIT)
        report('short path (0.6 m) -> goal reached (zero)', goal)
        assert goal is not None
        assert wait_steady(probe, cmds, is_zero, count=20)
        assert np.hypot(*(sim.pose[:2] - short[-1])) < 0.1, (sim.pose, short[-1])
        assert proc.output().count('goal reached') == 1, proc.output()
        assert diagnostics_of(diag.last)[2]['status'] == 'goal_reached'
        # The same path again (republished) is not a new run: no motion, no second log.
        t_event = time.monotonic()
        path_pub.publish(path_msg(short))
        probe.spin_for(1.0)
        assert first_time(cmds, t_event, is_moving) is None
        assert diagnostics_of(diag.last)[2]['status'] == 'goal_reached'
        assert proc.output().count('goal reached') == 1, proc.output()

        # Garbage in: the node keeps running and never commands a non-finite number.
        for pose in ((math.inf, 0.0, 0.0), (0.0, -math.inf, 0.0), (1e308, 1e308, 0.0),
                     (0.0, 0.0, math.nan)):
            sim.odom_pub.publish(conversions.pose_twist_to_odometry(pose, (math.nan, 0.0)))
        zero_quaternion = conversions.pose_twist_to_odometry((0.0, 0.0, 0.0), (0.0, 0.0))
        zero_quaternion.pose.pose.orientation.w = 0.0
        sim.odom_pub.publish(zero_quaternion)
        garbage = [np.array([[1.0, 2.0]]), np.array([[0.0, 0.0], [math.inf, 1.0]]),
                   1e12 * line, np.vstack([line[:10]] * 3)]
        for points in garbage:
            path_pub.publish(path_msg(points))
            probe.spin_for(0.1)
        nan_yaw = path_msg(line)
        nan_yaw.poses[3].pose.orientation.w = math.nan
        path_pub.publish(nan_yaw)
        probe.spin_for(0.5)
        path_pub.publish(path_msg(line_ahead(sim.pose, 5.0)))
        assert wait_steady(probe, cmds, is_moving), proc.output()

        assert_all_finite(cmds)
        assert proc.running(), proc.describe()
        assert proc.stop() == 0, proc.describe()


def test_sigint_publishes_zero_last_and_exits_0_volatile_path(domain_id, node_processes):
    """
    SIGINT while driving: a zero command reaches cmd_vel last, exit code 0.

    Also: path_durability 'volatile' follows a volatile path publisher, and a reliable odom
    publisher matches the best-effort odom subscription.
    """
    proc = node_processes.start('controller',
                                params=controller_params(path_durability='volatile'))
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe, odom_qos=RELIABLE_ODOM)
        path_pub = probe.create_publisher(Path, 'path', VOLATILE)
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        path_pub.publish(path_msg(straight_line(length=40.0, points=400)))
        assert wait_reaction(probe, sim.cmds, 0.0, is_moving, WAIT) is not None, proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=10)
        assert_signal_stops_with_zero(probe, proc, sim, signal.SIGINT)
        assert_all_finite(sim.cmds)


def test_sigterm_stamped_cmd_vel_latched_path(domain_id, node_processes):
    """
    Publish TwistStamped (stamp, frame), follow a latched path; exit 0 on SIGTERM.

    A volatile and a best-effort path publisher next to the transient-local subscription are
    reported, each with its own fix.
    """
    with TestNode(domain_id) as probe:
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        path_pub.publish(path_msg(straight_line(length=40.0, points=400)))
        volatile_pub = probe.create_publisher(Path, 'path', VOLATILE)
        sim = ProbeSim(probe, stamped=True)
        proc = node_processes.start('controller', params=controller_params(
            enable_stamped_cmd_vel=True, robot_base_frame='base_footprint'))
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        assert wait_reaction(probe, sim.cmds, 0.0, is_moving, WAIT) is not None, proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=10)
        last = sim.cmds.last
        assert isinstance(last, TwistStamped)
        assert last.header.frame_id == 'base_footprint'
        age = (probe.node.get_clock().now() - Time.from_msg(last.header.stamp)).nanoseconds
        assert 0.0 <= age * 1e-9 < 1.0, age
        stamps = [Time.from_msg(m.header.stamp).nanoseconds for m in sim.cmds.messages[-10:]]
        assert all(b > a for a, b in zip(stamps, stamps[1:]))
        assert volatile_pub.get_subscription_count() == 0
        assert wait_output(probe, proc, 'incompatible QoS (policy DURABILITY)', 5.0), \
            proc.output()
        assert 'publish the path transient_local' in proc.output()
        best_effort_pub = probe.create_publisher(Path, 'path', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert wait_output(probe, proc, 'incompatible QoS (policy RELIABILITY)', 5.0), \
            proc.output()
        assert 'publish the path reliable' in proc.output()
        assert best_effort_pub.get_subscription_count() == 0

        assert_signal_stops_with_zero(probe, proc, sim, signal.SIGTERM)


def test_diagnostics_carry_the_bounds_that_analyze_reads(domain_id, node_processes, tmp_path):
    """
    The diagnostics name the bounds in use; analyze takes them from a recorded bag.

    With allow_reversing the lower bound on v is -max_linear_vel (not min_linear_vel).
    """
    params = {'desired_linear_vel': 0.3, 'max_linear_vel': 0.4, 'min_linear_vel': 0.1,
              'allow_reversing': True, 'max_angular_vel': 1.5, 'max_linear_accel': 0.8,
              'max_angular_accel': 3.0}
    cfg = MpcConfig(**params)
    bag = tmp_path / 'bounds'
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics')
        path_pub.publish(path_msg(straight_line(length=40.0, points=400)))
        recorder = node_processes.start('recorder', params={
            'topics': ['/odom', '/path', '/cmd_vel', '/diagnostics'],
            'output_dir': str(tmp_path), 'bag_name': bag.name})
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), recorder.describe()
        assert probe.wait_for_subscribers(sim.odom_pub, timeout=WAIT), recorder.describe()
        proc = node_processes.start('controller', params=controller_params(**params))
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds, diag])
        assert probe.wait_for(lambda: diag.last is not None and
                              diagnostics_of(diag.last)[2].get('status') == 'ok', WAIT), \
            proc.output()
        values = diagnostics_of(diag.last)[2]
        expected = {'max_linear_vel': 0.4, 'min_linear_vel': -0.4, 'max_angular_vel': 1.5,
                    'max_linear_accel': 0.8, 'max_angular_accel': 3.0}
        assert cfg.v_lower == expected['min_linear_vel']
        assert {k: float(values[k]) for k in expected} == expected, values
        # Let the recorder see the diagnostics of the run, then finish the bag.
        assert probe.wait_for(lambda: (bagio.read_metadata(bag) or {}).get(
            'message_count', 0) > 200, WAIT), recorder.output()
        assert proc.stop() == 0, proc.describe()
        assert recorder.stop() == 0, recorder.describe()
    result = analyze.analyze_bag(bag, output=tmp_path / 'analysis', plots=False)
    found = result.metrics['bounds']
    assert found['source'] == 'diagnostics', found
    assert {k: found[k] for k in analyze.BOUND_KEYS} == \
        {k: expected[k] for k in analyze.BOUND_KEYS}
    assert result.metrics['bound_violations']['total'] == 0


def test_bad_odometry_stamps_neither_end_the_node_nor_move_the_pose(domain_id, node_processes):
    """
    Odometry stamped sec=-5 is used without latency compensation; the node keeps driving.

    Stamps older than max_odom_latency are not extrapolated: a warning names the offset.
    """
    proc = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        sim.stamp = lambda now: BuiltinTime(sec=-5, nanosec=0)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        path_pub.publish(path_msg(straight_line(length=40.0, points=400)))
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        assert wait_reaction(probe, sim.cmds, 0.0, is_moving, WAIT) is not None, proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=20), proc.output()
        probe.spin_for(0.5)
        assert proc.running(), proc.describe()
        assert 'Traceback' not in proc.output() and 'ignoring the message' not in \
            proc.output(), proc.output()

        sim.stamp = lambda now: (now - Duration(seconds=0.3)).to_msg()
        assert wait_output(probe, proc, 'off the node clock', 5.0), proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=20), proc.output()
        assert proc.running(), proc.describe()
        assert_all_finite(sim.cmds)
        assert proc.stop() == 0, proc.describe()


def test_predict_pose_only_within_max_latency():
    """The pose moves by the stamp age only when 0 < age <= max_latency; bad stamps: None."""
    pose = np.array([1.0, 2.0, 0.5])
    moved = predict_pose(pose, (0.5, 0.2), 0.05, 0.1)
    np.testing.assert_allclose(moved, exact_step(pose, np.array([0.5, 0.2]), 0.05))
    assert np.hypot(*(moved[:2] - pose[:2])) > 0.02
    for age in (0.3, 0.1001, 0.0, -0.05, math.nan):
        np.testing.assert_array_equal(predict_pose(pose, (0.5, 0.2), age, 0.1), pose)
    assert stamp_nanoseconds(BuiltinTime(sec=-5, nanosec=0)) is None
    assert stamp_nanoseconds(BuiltinTime(sec=0, nanosec=0)) is None
    assert stamp_nanoseconds(BuiltinTime(sec=3, nanosec=5)) == 3_000_000_005
