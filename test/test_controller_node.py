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
``cmd_vel``, publishing ``odom``) and the path source, and owns the clock: the controller
runs on ``use_sim_time`` with stamped ``cmd_vel``, and the probe publishes ``/clock`` in
lockstep with it (one tick, then it waits for the command stamped for that tick). So every
figure here is in simulated time and ticks, the same on an idle and a loaded machine: rates
are commands per simulated second, reaction times the sim time from an event to the first
command that shows it. An event on a reliable topic (a path) is published while the clock
is held and acknowledged before it moves on, so the very next tick must react to it.
Wall-clock figures are measured by ``mpc_follower/tools/node_timing.py``, not here.
The helpers here are shared with test_params.py and test_controller_closed_loop.py.
"""

from __future__ import annotations

import math
import signal
import sys
import time
from typing import Any, Callable, Iterator, Sequence

from builtin_interfaces.msg import Time as BuiltinTime
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import ArrayLike
import pytest
from rclpy.duration import Duration
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.time import Time
from ros_helpers import allocate_domain_id, HARD_TIMEOUT, NodeProcess, Received, TestNode
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from rosgraph_msgs.msg import Clock
from test_recorder import metadata_counts

from mpc_follower import conversions
from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.model import exact_step
from mpc_follower.core.paths import straight_line
from mpc_follower.nodes.controller import predict_pose, stamp_nanoseconds
from mpc_follower.tools import analyze, footprint

WAIT = 60.0            # s, deadline of every wait (generous: the machine may be loaded)
FREQ = 20.0            # Hz, controller_frequency used by these tests
TICK = 1.0 / FREQ
TICK_NS = 50_000_000
ODOM_TIMEOUT = 0.5     # s
HOLD_TIMEOUT = 2.0     # s of wall time a lockstep hold lasts at most (counted)
EPS = 1e-9             # s, rounding of sim-time differences

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
VOLATILE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
RELIABLE_ODOM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE)


# --------------------------------------------------------------------------- helpers


def stamp_ns(msg: Any) -> int:
    """Return header.stamp of a message in nanoseconds."""
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


class ProbeSim:
    """
    An in-process unicycle in lockstep with the controller, owning ``/clock``.

    Each step advances simulated time by ``period`` (the controller's), integrates the
    latest ``cmd_vel`` exactly over it, publishes ``odom`` (then) ``/clock``, and holds
    until the command of that tick has come: stamped at or after the held time (TwistStamped)
    or, for Twist, any command during the hold. Until the first command (the controller is
    not up yet) it steps every ``period`` of wall time; a hold that outlasts
    ``HOLD_TIMEOUT`` ends anyway and is counted in ``timeouts``. ``paused`` holds the clock
    even when the command came (``publish_between_ticks``); ``hold`` False steps every
    ``period`` of wall time without waiting for commands (a controller that should be
    silent, as one between goals in action mode). It runs in the probe's
    callbacks, so it steps whenever the test spins the probe (``wait_for``).

    ``mode``: 'ok' publishes the pose, 'silent' publishes nothing (odometry stops), 'nan'
    publishes a NaN pose, 'stuck' publishes the pose but does not move (wheels that spin).
    """

    def __init__(self, probe: TestNode, pose: ArrayLike = (0.0, 0.0, 0.0),
                 period: float = TICK, stamped: bool = True,
                 odom_qos: Any = qos_profile_sensor_data, frame_id: str = 'odom',
                 mode: str = 'ok') -> None:
        self.probe = probe
        self.pose = np.asarray(pose, dtype=float).copy()
        self.mode = mode
        self.frame_id = frame_id
        self.period_ns = int(round(period * 1e9))
        self.stamped = stamped
        self.t_ns = 0
        self.paused = False
        self.hold = True
        self.timeouts = 0
        self.last_valid_odom: int | None = None   # sim time (ns) of the last 'ok' odometry
        # Replaces the odometry stamp (sim time in ns -> header.stamp) when set.
        self.stamp: Callable[[int], Any] | None = None
        # Called with the sim time (ns) after each step's odometry, before its /clock.
        self.on_step: Callable[[int], None] | None = None
        self.poses: list[np.ndarray] = []
        self._commanded = False
        self._answered = False
        self._since = time.monotonic()
        self.cmds = Received()
        self.cmds.subscription = probe.node.create_subscription(
            TwistStamped if stamped else Twist, 'cmd_vel', self._on_cmd, 100)
        self.odom_pub = probe.create_publisher(Odometry, 'odom', odom_qos)
        self.clock_pub = probe.create_publisher(Clock, '/clock', 10)
        self._timer = probe.node.create_timer(0.005, self._on_timer)

    @property
    def now(self) -> float:
        """Return the simulated time (s)."""
        return self.t_ns * 1e-9

    def _on_cmd(self, msg: Any) -> None:
        self.cmds(msg)
        self._commanded = True
        if not self.stamped or stamp_ns(msg) >= self.t_ns:
            self._answered = True
            self._maybe_step()

    def _on_timer(self) -> None:
        waited = time.monotonic() - self._since
        if not self._commanded or not self.hold:
            if waited >= self.period_ns * 1e-9:
                self._answered = True
        elif not self._answered and waited >= HOLD_TIMEOUT:
            self.timeouts += 1
            self._answered = True
        self._maybe_step()

    def _maybe_step(self) -> None:
        if self._answered and not self.paused:
            self._step()

    def _step(self) -> None:
        dt = self.period_ns * 1e-9
        twist = (0.0, 0.0)      # odometry's twist: the one applied over the step (honest)
        if self.cmds.last is not None and self.mode != 'stuck':
            u = np.array(conversions.twist_to_cmd(self.cmds.last))
            if np.all(np.isfinite(u)):
                self.pose = exact_step(self.pose, u, dt)
                twist = (float(u[0]), float(u[1]))
        self.t_ns += self.period_ns
        self.poses.append(self.pose.copy())
        stamp = Time(nanoseconds=self.t_ns).to_msg()
        if self.mode != 'silent':
            pose = self.pose if self.mode in ('ok', 'stuck') else np.full(3, math.nan)
            msg = conversions.pose_twist_to_odometry(pose, twist, stamp,
                                                     frame_id=self.frame_id)
            if self.stamp is not None:
                msg.header.stamp = self.stamp(self.t_ns)
            self.odom_pub.publish(msg)
            if self.mode == 'ok':
                self.last_valid_odom = self.t_ns
        if self.on_step is not None:
            self.on_step(self.t_ns)
        self.clock_pub.publish(Clock(clock=stamp))
        self._answered = False
        self._since = time.monotonic()

    def set_mode(self, mode: str) -> int:
        """Switch the odometry mode from the next step on; return the sim time (ns)."""
        self.mode = mode
        return self.t_ns

    def publish_between_ticks(self, publisher: Any, msg: Any) -> int:
        """
        Publish ``msg`` while the clock is held, acknowledged before it moves on.

        For a reliable publisher the controller has the message before the next tick (its
        executor takes /clock and the other subscriptions before the timer). Return the
        sim time (ns) of the hold: the first command stamped after it must show the event.
        """
        self.paused = True
        try:
            publisher.publish(msg)
            assert publisher.wait_for_all_acked(Duration(seconds=WAIT)), 'not acknowledged'
            return self.t_ns
        finally:
            self.paused = False

    def wait_sim(self, seconds: float, timeout: float = WAIT) -> bool:
        """Spin the probe until ``seconds`` of simulated time have passed."""
        end = self.t_ns + int(round(seconds * 1e9))
        return self.probe.wait_for(lambda: self.t_ns >= end, timeout)

    def wait_ticks(self, ticks: int, timeout: float = WAIT) -> bool:
        """Spin until ``ticks`` more commands (one per tick) have come."""
        n = len(self.cmds) + ticks
        return self.probe.wait_for(lambda: len(self.cmds) >= n, timeout)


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


def commands_after(received: Received, after_ns: int) -> list[Any]:
    """Return the commands stamped after ``after_ns``, in order."""
    return [m for m in list(received.messages) if stamp_ns(m) > after_ns]


def reaction(received: Received, after_ns: int, predicate: Callable[[Any], bool]
             ) -> float | None:
    """Return the sim time (s) from ``after_ns`` to the first later command with it."""
    first = next((m for m in commands_after(received, after_ns) if predicate(m)), None)
    return None if first is None else (stamp_ns(first) - after_ns) * 1e-9


def wait_reaction(probe: TestNode, received: Received, after_ns: int,
                  predicate: Callable[[Any], bool], timeout: float = WAIT) -> float | None:
    """
    Spin until a command stamped after ``after_ns`` has ``predicate``; return the delay.

    The same command as ``reaction`` finds; each message is read once (the commands of a
    module's run are thousands, and the probe checks after every message).
    """
    seen: dict[str, Any] = {'count': 0, 'first': None}

    def first() -> Any:
        messages = received.messages
        while seen['first'] is None and seen['count'] < len(messages):
            msg = messages[seen['count']]
            seen['count'] += 1
            if stamp_ns(msg) > after_ns and predicate(msg):
                seen['first'] = msg
        return seen['first']

    probe.wait_for(lambda: first() is not None, timeout)
    found = first()
    return None if found is None else (stamp_ns(found) - after_ns) * 1e-9


def assert_next_tick(probe: TestNode, received: Received, after_ns: int,
                     predicate: Callable[[Any], bool], what: str) -> None:
    """Assert the first command after ``after_ns`` (the next tick) has ``predicate``."""
    assert probe.wait_for(lambda: commands_after(received, after_ns), WAIT), what
    first = commands_after(received, after_ns)[0]
    report(f'{what} (ticks)', (stamp_ns(first) - after_ns) / TICK_NS, '')
    assert stamp_ns(first) - after_ns == TICK_NS, (what, stamp_ns(first), after_ns)
    assert predicate(first), (what, cmd(first))


def wait_steady(probe: TestNode, received: Received, predicate: Callable[[Any], bool],
                count: int = 5, timeout: float = 30.0) -> bool:
    """Wait until the last ``count`` commands all satisfy ``predicate``."""
    def ok() -> bool:
        last = received.messages[-count:]
        return len(last) == count and all(predicate(m) for m in last)
    return probe.wait_for(ok, timeout)


def command_rate(received: Received, since_ns: int, until_ns: int) -> float:
    """Return the messages per simulated second stamped in (``since_ns``, ``until_ns``]."""
    n = sum(since_ns < stamp_ns(m) <= until_ns for m in list(received.messages))
    return n / ((until_ns - since_ns) * 1e-9)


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
    """Return the controller parameters of these tests (with ``overrides``): sim time."""
    params = {'controller_frequency': FREQ, 'odom_timeout': ODOM_TIMEOUT,
              'desired_linear_vel': 0.3, 'max_linear_vel': 0.5, 'use_sim_time': True,
              'enable_stamped_cmd_vel': True, 'use_collision_detection': False}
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


# --------------------------------------------------------------------------- the rig


LINE = straight_line(length=40.0, points=400)
# A path in a frame TF does not connect to odometry's (no transform is published here).
FOREIGN = "TF error: target frame 'map' is unknown to TF"


class Rig:
    """The controller process, the probe, its lockstep sim and the path publisher."""

    def __init__(self, proc: NodeProcess, probe: TestNode, mode: str) -> None:
        self.proc = proc
        self.probe = probe
        self.sim = ProbeSim(probe, mode=mode)
        self.path_pub = probe.create_publisher(Path, 'path', LATCHED)
        self.diag = probe.subscribe(DiagnosticArray, '/diagnostics', 100)
        self.predicted = probe.subscribe(Path, '/mpc_follower/predicted_path')
        self.reference = probe.subscribe(Path, '/mpc_follower/reference_path')
        wait_matched(probe, proc, [self.sim.odom_pub, self.path_pub, self.sim.clock_pub],
                     [self.sim.cmds, self.diag])
        self.log_from = 0

    def begin(self) -> None:
        """Start a test on this rig: ``log()`` shows what the node logs from now on."""
        self.log_from = len(self.proc.output())

    def log(self) -> str:
        """Return what the node logged since ``begin()``."""
        return self.proc.output()[self.log_from:]

    def wait_log(self, text: str) -> bool:
        """Spin (the sim runs on) until the node logs ``text``."""
        return self.probe.wait_for(lambda: text in self.log(), WAIT)

    def stop_following(self) -> None:
        """Publish an empty path (stop, forget) and wait for steady zero."""
        self.sim.set_mode('ok')
        self.publish_path(np.zeros((0, 2)))
        assert wait_steady(self.probe, self.cmds, is_zero), self.proc.output()

    @property
    def cmds(self) -> Received:
        """Return the commands received."""
        return self.sim.cmds

    def publish_path(self, points: ArrayLike, frame_id: str = 'odom') -> int:
        """Publish a path between two ticks; return the sim time (ns) of the hold."""
        return self.sim.publish_between_ticks(self.path_pub, path_msg(points, frame_id))

    def follow(self) -> None:
        """Have fresh odometry and follow a new 40 m line ahead steadily."""
        self.sim.set_mode('ok')
        assert self.sim.wait_ticks(3), self.proc.output()
        self.publish_path(line_ahead(self.sim.pose, 40.0, 400))
        assert wait_steady(self.probe, self.cmds, is_moving), self.proc.output()

    def wait_diagnostics(self, predicate: Callable[[dict[str, str]], bool]) -> bool:
        """Wait for diagnostics stamped after now whose key/values satisfy ``predicate``."""
        now = self.sim.t_ns
        return self.probe.wait_for(lambda: self.diag.last is not None and stamp_ns(
            self.diag.last) > now and predicate(diagnostics_of(self.diag.last)[2]), WAIT)

    def assert_alive(self) -> None:
        """Assert the node still runs and never commanded a non-finite number."""
        assert_all_finite(self.cmds)
        assert self.proc.running(), self.proc.describe()
        report('lockstep holds that timed out', self.sim.timeouts, '')


@pytest.fixture(name='rig')
def rig_fixture(domain_id, node_processes) -> Iterator[Rig]:
    """Yield a new controller with a probe sim in lockstep; odometry 'silent' at first."""
    proc = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        yield Rig(proc, probe, 'silent')


@pytest.fixture(name='shared', scope='module')
def shared_fixture(tmp_path_factory) -> Iterator[Rig]:
    """
    Yield one controller and probe for the behaviour tests of this module (start-up once).

    Each test takes it through ``stopped`` or ``driving`` and asserts only on what comes
    after its own start: commands stamped later, ``log()``.
    """
    with allocate_domain_id(timeout=HARD_TIMEOUT) as domain:
        proc = NodeProcess('controller', domain, params=controller_params(),
                           log_dir=tmp_path_factory.mktemp('controller'),
                           die_with_parent=True).start()
        try:
            with TestNode(domain) as probe:
                yield Rig(proc, probe, 'ok')
        finally:
            proc.stop()
            sys.stdout.write(f'\n--- shared controller ---\n{proc.describe()}\n')


@pytest.fixture(name='stopped')
def stopped_fixture(shared: Rig) -> Rig:
    """Yield the shared rig with fresh odometry and no path (zero commands)."""
    shared.begin()
    shared.stop_following()
    return shared


@pytest.fixture(name='driving')
def driving_fixture(shared: Rig) -> Rig:
    """Yield the shared rig following a new line steadily."""
    shared.begin()
    shared.follow()
    return shared


# --------------------------------------------------------------------------- behaviours


def test_idle_zeros_and_diagnostics_then_a_foreign_path_refused_once_odometry_comes(rig):
    """
    Before any odometry or path: zero at the controller rate, diagnostics at 10 Hz.

    Then, on the same node, still without odometry: a path in 'map' gets a TF error when
    odometry (in 'odom') comes; zero commands throughout.
    """
    assert rig.sim.wait_ticks(50), rig.proc.output()
    assert all(is_zero(m) for m in rig.cmds.messages)
    stamps = np.array([stamp_ns(m) for m in rig.cmds.messages])[2:]
    # One command per tick of simulated time (the first clock may give two).
    np.testing.assert_array_equal(np.diff(stamps), TICK_NS)
    since, until = int(stamps[0]), int(stamps[-1])
    rate = command_rate(rig.cmds, since, until)
    report('idle command rate per simulated second', rate, 'Hz')
    assert rate == pytest.approx(FREQ)
    assert rig.wait_diagnostics(lambda v: v['status'] == 'no_odometry')
    assert 'waiting for odometry' in diagnostics_of(rig.diag.last)[1]
    diag_stamps = np.array([stamp_ns(m) for m in rig.diag.messages])
    assert diag_stamps.size >= 10, diag_stamps
    np.testing.assert_array_equal(np.diff(diag_stamps[1:]), 2 * TICK_NS)
    report('diagnostics per simulated second', 1.0 / (2 * TICK), 'Hz')
    rig.assert_alive()

    # A foreign path: no verdict while odometry's frame is unknown, a TF error once known.
    t_path = rig.publish_path(LINE, frame_id='map')
    # Ten ticks after the path was taken in, still no verdict: odometry's frame is unknown.
    assert rig.sim.wait_ticks(10), rig.proc.output()
    assert FOREIGN not in rig.proc.output()
    assert all(is_zero(m) for m in commands_after(rig.cmds, t_path))
    t_odom = rig.sim.set_mode('ok')
    assert wait_output(rig.probe, rig.proc, FOREIGN, WAIT), rig.proc.output()
    # Odometry but no valid path: still zero.
    assert rig.sim.wait_ticks(10), rig.proc.output()
    assert all(is_zero(m) for m in commands_after(rig.cmds, t_odom))
    rig.assert_alive()


def test_path_drives_at_the_rate_with_predictions_and_diagnostics(stopped):
    """A path: the next tick drives; 20 commands per simulated second; plan and status."""
    t_path = stopped.publish_path(line_ahead(stopped.sim.pose, 40.0, 400))
    assert_next_tick(stopped.probe, stopped.cmds, t_path, is_moving,
                     'path -> first forward command')
    assert stopped.sim.wait_sim(2.0), stopped.proc.output()
    start, end = t_path + 10 * TICK_NS, stopped.sim.t_ns - 2 * TICK_NS
    assert stopped.probe.wait_for(lambda: stopped.cmds.last is not None and
                                  stamp_ns(stopped.cmds.last) >= end, WAIT)
    rate = command_rate(stopped.cmds, start, end)
    report(f'command rate following, per simulated second ({FREQ:g} Hz)', rate, 'Hz')
    assert rate == pytest.approx(FREQ)
    assert wait_steady(stopped.probe, stopped.cmds, is_moving)

    assert stopped.probe.wait_for(lambda: stopped.predicted.last is not None and
                                  stopped.reference.last is not None and
                                  len(stopped.predicted.last.poses) > 0, WAIT)
    plan = conversions.poses_to_array(stopped.predicted.last.poses)
    assert stopped.predicted.last.header.frame_id == 'odom'
    assert plan.shape == (21, 3) and np.all(np.isfinite(plan))
    assert len(stopped.reference.last.poses) == 21
    assert stopped.wait_diagnostics(lambda v: v.get('status') == 'ok')
    level, message, values = diagnostics_of(stopped.diag.last)
    assert level == 0, message
    for key in ('status', 'solve_time', 'cross_track_error', 'progress', 'path_length',
                'odom_age'):
        assert key in values, values
    report('solve_time in the diagnostics (wall clock, not asserted)',
           float(values['solve_time']) * 1e3, 'ms')
    assert float(values['solve_time']) > 0.0
    assert abs(float(values['path_length']) - 40.0) < 0.5
    # Odometry of this tick or the one before (lockstep: sim time).
    assert 0.0 <= float(values['odom_age']) <= TICK + EPS, values['odom_age']
    assert abs(float(values['cross_track_error'])) < 0.05
    stopped.assert_alive()


def test_non_finite_odometry_stops_at_the_next_tick_and_resumes(driving):
    """Odometry with a NaN pose: zero at the next tick, resume when it is finite again."""
    t_nan = driving.sim.set_mode('nan')
    assert_next_tick(driving.probe, driving.cmds, t_nan, is_zero, 'NaN odometry -> zero')
    assert driving.wait_diagnostics(lambda v: v['status'] == 'invalid_odometry')
    assert wait_steady(driving.probe, driving.cmds, is_zero)
    t_resume = driving.sim.set_mode('ok')
    resume = wait_reaction(driving.probe, driving.cmds, t_resume, is_moving)
    report('finite odometry again -> forward command, sim time', resume)
    assert resume is not None and resume <= 2 * TICK + EPS, resume
    driving.assert_alive()


@pytest.mark.parametrize('bad', ['silent'])
def test_stale_odometry_stops_after_odom_timeout_and_resumes(driving, bad):
    """No odometry: zero once the last valid one is older than odom_timeout."""
    driving.sim.set_mode(bad)
    last_odom = driving.sim.last_valid_odom
    stale = wait_reaction(driving.probe, driving.cmds, last_odom, is_zero)
    report(f'{bad} odometry -> zero (odom_timeout {ODOM_TIMEOUT} s), sim time', stale)
    # Stale when older than odom_timeout on the node clock: the odometry was taken in at
    # its own tick or the one before.
    assert stale is not None and ODOM_TIMEOUT - EPS <= stale <= ODOM_TIMEOUT + TICK + EPS, \
        stale
    assert all(is_moving(m) for m in commands_after(driving.cmds, last_odom)
               if stamp_ns(m) < last_odom + stale * 1e9 - TICK_NS / 2)
    assert wait_steady(driving.probe, driving.cmds, is_zero)
    assert driving.wait_diagnostics(lambda v: v['status'] == 'stale_odometry')
    assert 'odometry is' in diagnostics_of(driving.diag.last)[1]
    t_resume = driving.sim.set_mode('ok')
    resume = wait_reaction(driving.probe, driving.cmds, t_resume, is_moving)
    report(f'odometry back after {bad} -> forward command, sim time', resume)
    # The first valid odometry comes with the next step: that tick or the next one.
    assert resume is not None and resume <= 2 * TICK + EPS, resume
    first = next(m for m in commands_after(driving.cmds, t_resume) if is_moving(m))
    report('first speed after the odometry stall (robot was stopped)', cmd(first)[0], 'm/s')
    # It starts again from standstill within the acceleration bound (default 1 m/s^2).
    assert cmd(first)[0] <= MpcConfig().max_linear_accel / FREQ + 1e-6, cmd(first)
    driving.assert_alive()


def test_empty_path_stops_and_a_new_path_resumes(driving):
    """An empty path: zero at the next tick, the path forgotten; a new path drives again."""
    t_event = driving.publish_path(np.zeros((0, 2)))
    assert_next_tick(driving.probe, driving.cmds, t_event, is_zero, 'empty path -> zero')
    assert wait_steady(driving.probe, driving.cmds, is_zero, count=10)
    t_event = driving.publish_path(line_ahead(driving.sim.pose, 40.0, 400))
    assert_next_tick(driving.probe, driving.cmds, t_event, is_moving,
                     'new path after empty -> forward command')
    driving.assert_alive()


NAN_LINE = np.column_stack([LINE[:, 0], np.where(LINE[:, 0] > 5.0, np.nan, 0.0)])


@pytest.mark.parametrize('bad, what', [(NAN_LINE, 'NaN'),
                                       (np.array([[1.0, 1.0], [1.0, 1.0]]),
                                        'one distinct point')])
def test_invalid_path_is_refused_with_the_reason(driving, bad, what):
    """An invalid path: zero at the next tick, the follower's reason logged, old path gone."""
    t_event = driving.publish_path(bad)
    assert_next_tick(driving.probe, driving.cmds, t_event, is_zero,
                     f'invalid path ({what}) -> zero')
    assert wait_steady(driving.probe, driving.cmds, is_zero, count=10)
    reason = follower_refusal(bad)
    assert driving.wait_log(f'path refused, stopping: {reason}'), reason
    assert driving.wait_diagnostics(lambda v: True)
    level, message, _ = diagnostics_of(driving.diag.last)
    assert level == 2 and 'path refused' in message, message
    t_event = driving.publish_path(line_ahead(driving.sim.pose, 40.0, 400))
    assert_next_tick(driving.probe, driving.cmds, t_event, is_moving,
                     'valid path -> forward command')
    driving.assert_alive()


def test_path_in_a_frame_without_transform_stops_with_a_tf_error(driving):
    """A path in 'map' and no map -> odom transform: zero at the next tick, a TF error."""
    t_event = driving.publish_path(line_ahead(driving.sim.pose, 40.0, 400), frame_id='map')
    assert_next_tick(driving.probe, driving.cmds, t_event, is_zero,
                     "path in 'map' (odometry in 'odom', no TF) -> zero")
    assert driving.wait_log(FOREIGN), driving.proc.output()
    assert driving.wait_diagnostics(lambda v: v.get('status') == 'tf_error')
    assert 'map' in diagnostics_of(driving.diag.last)[1]
    assert wait_steady(driving.probe, driving.cmds, is_zero, count=10)
    driving.assert_alive()


def test_empty_frame_id_is_taken_as_odometry_frame(stopped):
    """A path with frame_id '': followed in odometry's frame, with a warning."""
    t_event = stopped.publish_path(line_ahead(stopped.sim.pose, 40.0, 400), frame_id='')
    assert_next_tick(stopped.probe, stopped.cmds, t_event, is_moving,
                     "path with frame_id '' -> forward command")
    assert stopped.wait_log('empty frame_id'), stopped.proc.output()
    stopped.assert_alive()


def test_goal_reached_stops_once_and_a_republished_path_does_not_restart(driving):
    """Goal: zero, logged once; the same path again is not a new run."""
    short = line_ahead(driving.sim.pose, 0.6)
    t_event = driving.publish_path(short)
    goal = wait_reaction(driving.probe, driving.cmds, t_event, is_zero)
    report('short path (0.6 m) -> goal reached (zero), sim time', goal)
    assert goal is not None, driving.proc.output()
    assert wait_steady(driving.probe, driving.cmds, is_zero, count=20)
    assert np.hypot(*(driving.sim.pose[:2] - short[-1])) < 0.1, (driving.sim.pose, short[-1])
    assert driving.log().count('goal reached') == 1, driving.proc.output()
    assert driving.wait_diagnostics(lambda v: v['status'] == 'goal_reached')
    # The same path again (republished): taken in before the next tick, then 20 ticks.
    t_event = driving.publish_path(short)
    assert driving.sim.wait_ticks(20), driving.proc.output()
    assert not any(is_moving(m) for m in commands_after(driving.cmds, t_event))
    assert driving.wait_diagnostics(lambda v: v['status'] == 'goal_reached')
    assert driving.log().count('goal reached') == 1, driving.proc.output()
    driving.assert_alive()


def test_garbage_neither_ends_the_node_nor_reaches_cmd_vel(driving):
    """Inf/huge/NaN odometry, zero quaternions, bad paths: never a non-finite command."""
    for pose in ((math.inf, 0.0, 0.0), (0.0, -math.inf, 0.0), (1e308, 1e308, 0.0),
                 (0.0, 0.0, math.nan)):
        driving.sim.odom_pub.publish(conversions.pose_twist_to_odometry(pose, (math.nan, 0.0)))
    zero_quaternion = conversions.pose_twist_to_odometry((0.0, 0.0, 0.0), (0.0, 0.0))
    zero_quaternion.pose.pose.orientation.w = 0.0
    driving.sim.odom_pub.publish(zero_quaternion)
    nan_yaw = path_msg(LINE)
    nan_yaw.poses[3].pose.orientation.w = math.nan
    garbage = [path_msg(p) for p in (np.array([[1.0, 2.0]]),
                                     np.array([[0.0, 0.0], [math.inf, 1.0]]),
                                     1e12 * LINE, np.vstack([LINE[:10]] * 3))] + [nan_yaw]
    for msg in garbage:
        t_event = driving.sim.publish_between_ticks(driving.path_pub, msg)
        assert driving.probe.wait_for(lambda: commands_after(driving.cmds, t_event), WAIT)
    driving.publish_path(line_ahead(driving.sim.pose, 5.0))
    assert wait_steady(driving.probe, driving.cmds, is_moving), driving.proc.output()
    driving.assert_alive()


# --------------------------------------------------------------------------- signals, QoS


def assert_signal_stops_with_zero(probe, proc, sim, sig) -> None:
    """Signal the moving controller: it exits 0 and its last command is zero."""
    before = len(sim.cmds)
    proc.send_signal(sig)
    assert probe.wait_for(lambda: proc.poll() is not None, WAIT), 'did not exit'
    assert proc.returncode == 0, proc.describe()
    # The node waits for the final zero to be acknowledged before it exits: it is in the
    # probe's reader; take everything there is.
    assert probe.wait_for(lambda: any(is_zero(m) for m in sim.cmds.messages[before:]), WAIT)
    for _ in range(200):
        probe.spin_once(0.0)
    assert is_zero(sim.cmds.last), proc.describe()
    assert is_moving(sim.cmds.messages[-2])


def test_sigint_publishes_zero_last_and_exits_0_volatile_path(domain_id, node_processes):
    """
    SIGINT while driving: a zero command reaches cmd_vel last, exit code 0.

    Also: path_durability 'volatile' follows a volatile path publisher, a reliable odom
    publisher matches the best-effort odom subscription, and plain Twist is published
    without enable_stamped_cmd_vel (the lockstep then goes by arrival).
    """
    proc = node_processes.start('controller', params=controller_params(
        path_durability='volatile', enable_stamped_cmd_vel=False))
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe, odom_qos=RELIABLE_ODOM, stamped=False)
        path_pub = probe.create_publisher(Path, 'path', VOLATILE)
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        path_pub.publish(path_msg(LINE))
        assert probe.wait_for(lambda: any(is_moving(m) for m in sim.cmds.messages), WAIT), \
            proc.output()
        assert isinstance(sim.cmds.last, Twist)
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
        path_pub.publish(path_msg(LINE))
        volatile_pub = probe.create_publisher(Path, 'path', VOLATILE)
        sim = ProbeSim(probe)
        proc = node_processes.start('controller', params=controller_params(
            robot_base_frame='base_footprint'))
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        assert probe.wait_for(lambda: any(is_moving(m) for m in sim.cmds.messages), WAIT), \
            proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=10)
        last = sim.cmds.last
        assert isinstance(last, TwistStamped)
        assert last.header.frame_id == 'base_footprint'
        # Stamped with the node clock: the ticks of simulated time, one per tick.
        stamps = np.array([stamp_ns(m) for m in sim.cmds.messages[-10:]])
        np.testing.assert_array_equal(stamps % TICK_NS, 0)
        np.testing.assert_array_equal(np.diff(stamps), TICK_NS)
        assert stamps[-1] <= sim.t_ns
        assert volatile_pub.get_subscription_count() == 0
        assert wait_output(probe, proc, 'incompatible QoS (policy DURABILITY)', WAIT), \
            proc.output()
        assert 'publish the path transient_local' in proc.output()
        best_effort_pub = probe.create_publisher(Path, 'path', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert wait_output(probe, proc, 'incompatible QoS (policy RELIABILITY)', WAIT), \
            proc.output()
        assert 'publish the path reliable' in proc.output()
        assert best_effort_pub.get_subscription_count() == 0

        assert_signal_stops_with_zero(probe, proc, sim, signal.SIGTERM)


def test_diagnostics_carry_the_bounds_that_analyze_reads(domain_id, node_processes, tmp_path):
    """
    The diagnostics name the bounds in use; analyze takes them from a recorded bag.

    With allow_reversing the lower bound on v is -max_linear_vel (not min_linear_vel). The
    commands are sent over the linear gain, and so are analyze's bounds on them.
    """
    params = {'desired_linear_vel': 0.3, 'max_linear_vel': 0.4, 'min_linear_vel': 0.1,
              'allow_reversing': True, 'max_angular_vel': 1.5, 'max_linear_accel': 0.8,
              'max_angular_accel': 3.0, 'linear_gain': 0.8}
    cfg = MpcConfig(**params)
    bag = tmp_path / 'bounds'
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics')
        path_pub.publish(path_msg(LINE))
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
                    'max_linear_accel': 0.8, 'max_angular_accel': 3.0, 'linear_gain': 0.8,
                    'angular_gain': 1.0}
        assert cfg.v_lower == expected['min_linear_vel']
        assert {k: float(values[k]) for k in expected} == expected, values
        # The footprint benchmark's floor node publishes as many key/value pairs.
        assert len(values) == footprint.DIAGNOSTIC_VALUES, sorted(values)
        # Let the recorder record diagnostics of the run, then finish the bag. It subscribes
        # to a topic when it discovers it, which beside a busy machine can be seconds after
        # the odometry: wait on the diagnostics' own count.
        assert probe.wait_for(lambda: metadata_counts(bag).get('/diagnostics', 0) >= 5,
                              WAIT), recorder.output()
        assert proc.stop() == 0, proc.describe()
        assert recorder.stop() == 0, recorder.describe()
    result = analyze.analyze_bag(bag, output=tmp_path / 'analysis', plots=False)
    found = result.metrics['bounds']
    assert found['source'] == 'diagnostics', found
    assert {k: found[k] for k in analyze.BOUND_KEYS} == pytest.approx(
        {'max_linear_vel': 0.5, 'min_linear_vel': -0.5, 'max_angular_vel': 1.5})
    assert result.metrics['bound_violations']['total'] == 0


def test_bad_odometry_stamps_neither_end_the_node_nor_move_the_pose(domain_id, node_processes):
    """
    Odometry stamped sec=-5 is used without latency compensation; the node keeps driving.

    Stamps older than max_odom_latency are not extrapolated: a warning names the offset.
    """
    proc = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        sim.stamp = lambda now_ns: BuiltinTime(sec=-5, nanosec=0)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        path_pub.publish(path_msg(LINE))
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        assert wait_reaction(probe, sim.cmds, 0, is_moving, WAIT) is not None, proc.output()
        assert wait_steady(probe, sim.cmds, is_moving, count=20), proc.output()
        assert sim.wait_ticks(10), proc.output()
        assert proc.running(), proc.describe()
        assert 'Traceback' not in proc.output() and 'ignoring the message' not in \
            proc.output(), proc.output()

        sim.stamp = lambda now_ns: Time(nanoseconds=now_ns - 300_000_000).to_msg()
        assert wait_output(probe, proc, 'off the node clock', WAIT), proc.output()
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


def test_a_base_that_does_not_move_stops_with_no_progress_and_says_why(domain_id,
                                                                       node_processes):
    """The progress watch: zero on cmd_vel, status no_progress with its reason, an error log."""
    proc = node_processes.start('controller',
                                params=controller_params(movement_time_allowance=1.0))
    with TestNode(domain_id) as probe:
        rig = Rig(proc, probe, 'stuck')
        assert rig.sim.wait_ticks(3), proc.output()
        t_path = rig.publish_path(line_ahead(rig.sim.pose, 5.0))
        assert wait_reaction(probe, rig.cmds, t_path, is_moving) is not None, proc.output()
        assert rig.wait_diagnostics(lambda v: v['status'] == 'no_progress'), proc.output()
        level, message, _ = diagnostics_of(rig.diag.last)
        assert level == 2 and 'required_movement_radius' in message, message
        t_diag = stamp_ns(rig.diag.last)
        # From then on, zero on every tick; the node says why in its log.
        assert rig.sim.wait_ticks(10), proc.output()
        assert all(is_zero(m) for m in commands_after(rig.cmds, t_diag))
        assert rig.wait_log('no progress, stopped: moved less than 0.5 m'), proc.output()
        rig.assert_alive()
