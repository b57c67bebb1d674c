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
The controller's ``follow_path`` action over DDS, as Nav2's controller_server answers it.

``sim`` (lockstep, stamped ``cmd_vel``) and ``controller`` run as processes on simulated
time; the probe is an rclpy ``ActionClient`` on the nav2_msgs built here (interfaces/), with
deep queues for ``cmd_vel`` and for the feedback topic, which it reads with a subscription of
its own (rclpy's client drops feedback still queued when it takes the result). A lockstep
hold lasts at most ``IDLE_HOLD`` s of wall time: in action mode the controller publishes
nothing while idle; after two such holds the sim runs at real time until the next command.
Everything is asserted on simulated time, message counts and order, never on wall-clock
durations.

Most tests share one sim and one controller (``nav2``, started once per module and xdist
worker): each sends its goals from where the robot stands (paths laid out ahead of it with
``ahead``), and before each test the shared pair is reset (goals still running cancelled, the
final zero awaited, what was received forgotten); after a failed test the pair is started
afresh. Tests that need their own parameters start their own ``Nav2Probe``. The 1 Hz
resends, the speed limits, the preemption and the topic-path supersede (it leaves the
controller in topic mode) run with a controller of their own and the probe as the robot and
the clock (``ProbeSim`` of test_controller_node.py): each path, goal and limit is sent while
the clock is held, so a starved probe cannot fall behind the robot (starved beside two hogs,
one found a goal over before it looked).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import math
import signal
from typing import Any, Iterator

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import TwistStamped
from lockstep_helpers import lockstep_sim, stamp_s
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import module_domain_id_fixture, module_node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from stream_helpers import is_moving
from test_controller_node import ProbeSim

from mpc_follower import conversions

FollowPath = pytest.importorskip('nav2_msgs.action').FollowPath
SpeedLimit = pytest.importorskip('nav2_msgs.msg').SpeedLimit

WAIT = 60.0           # s of wall time: deadline of every wait (the machine may be loaded)
DT = 0.05             # s: controller period (20 Hz) and lockstep period
IDLE_HOLD = 1.0       # s of wall time: the longest lockstep hold (quiet: real time after two)
DEEP = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
CONTROLLER = {'use_sim_time': True, 'enable_stamped_cmd_vel': True,
              'use_collision_detection': False, 'desired_linear_vel': 0.5,
              'max_linear_vel': 1.0, 'max_linear_accel': 1.0}
SUCCEEDED, CANCELED, ABORTED = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED,
                                GoalStatus.STATUS_ABORTED)


def line(length: float, heading: float = 0.0, start: tuple[float, float] = (0.0, 0.0),
         step: float = 0.05) -> np.ndarray:
    """Return (M, 2) points of a straight line from ``start`` at ``heading`` (rad)."""
    s = np.linspace(0.0, length, int(round(length / step)) + 1)
    return np.column_stack([start[0] + s * math.cos(heading), start[1] + s * math.sin(heading)])


def path_msg(points: Any, frame: str = 'odom') -> Path:
    """Return a Path of ``points`` in ``frame`` (orientations along the tangent)."""
    return conversions.array_to_path(np.asarray(points, dtype=float), frame)


@dataclass
class Goal:
    """A goal sent: its handle, its result (when it came) and its feedback."""

    handle: Any
    result_future: Any
    feedback: list[Any] = field(default_factory=list)

    @property
    def done(self) -> bool:
        """Return whether the result came."""
        return self.result_future.done()

    @property
    def status(self) -> int:
        """Return the goal's final status."""
        return self.result_future.result().status

    @property
    def result(self) -> Any:
        """Return the FollowPath result."""
        return self.result_future.result().result


class Nav2Probe:
    """The probe: a FollowPath action client, odometry and commands."""

    def __init__(self, probe: TestNode, node_processes: Any, controller: dict | None = None,
                 start: tuple[float, float, float] = (0.0, 0.0, 0.0),
                 sim: dict | None = None) -> None:
        self.probe = probe
        self.processes = node_processes
        self.odom = probe.subscribe(Odometry, 'odom', 10_000)
        self.cmds = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        self.client = ActionClient(probe.node, FollowPath, 'follow_path')
        # The feedback from the topic itself: rclpy's client drops a goal's feedback callback
        # when it takes the result, and a starved probe still had feedback queued then (it
        # got 270 of 297 beside two hogs).
        self._feedback: dict[bytes, list[Any]] = {}
        probe.node.create_subscription(FollowPath.Impl.FeedbackMessage,
                                       'follow_path/_action/feedback', self._on_feedback, DEEP)
        self.goals: list[Goal] = []
        self.sim = node_processes.start('sim', params=lockstep_sim(
            start, DT, 1.0 / DT, lockstep_timeout=IDLE_HOLD, **(sim or {})))
        assert probe.wait_for(lambda: len(self.odom) > 0, WAIT), node_processes.describe()
        self.controller = node_processes.start('controller',
                                               params={**CONTROLLER, **(controller or {})})
        assert probe.wait_for_publishers(self.cmds, timeout=WAIT), node_processes.describe()
        assert probe.wait_for_action_server(self.client, WAIT), node_processes.describe()
        # The controller ticks (topic mode: zeros), and the probe has caught up with the sim.
        assert probe.wait_for(lambda: len(self.cmds) > 0, WAIT), node_processes.describe()
        assert probe.wait_for(lambda: self.now() >= stamp_s(self.cmds.last), WAIT)

    def now(self) -> float:
        """Return the latest odometry stamp (s of simulated time)."""
        return stamp_s(self.odom.last)

    def pose(self) -> np.ndarray:
        """Return the latest odometry pose."""
        return conversions.odometry_to_pose(self.odom.last)

    def settled_pose(self) -> np.ndarray:
        """
        Return the pose at rest after a goal: the final zero came, and odometry from then.

        The result can reach the probe before the odometry of the robot at rest does (seen:
        the pose read at the result 0.1-0.4 m back along the path, on a busy probe).
        """
        assert self.probe.wait_for(
            lambda: len(self.cmds) and conversions.twist_to_cmd(self.cmds.last) == (0.0, 0.0),
            WAIT), self.processes.describe()
        t_zero = stamp_s(self.cmds.last)
        assert self.probe.wait_for(lambda: self.now() >= t_zero, WAIT), \
            self.processes.describe()
        return self.pose()

    def wait_sim(self, seconds: float) -> None:
        """Wait until ``seconds`` of simulated time have passed."""
        until = self.now() + seconds
        assert self.probe.wait_for(lambda: self.now() >= until, WAIT), self.processes.describe()

    def send(self, points: Any, frame: str = 'odom', path: Path | None = None,
             **ids: str) -> Goal:
        """Send a goal; wait for it to be accepted; return it."""
        msg = FollowPath.Goal(path=path if path is not None else path_msg(points, frame), **ids)
        future = self.client.send_goal_async(msg)
        assert self.probe.wait_for(future.done, WAIT), self.processes.describe()
        handle = future.result()
        assert handle.accepted
        goal = Goal(handle, handle.get_result_async())
        goal.feedback = self._feedback.setdefault(bytes(handle.goal_id.uuid), [])
        self.goals.append(goal)
        return goal

    def _on_feedback(self, msg: Any) -> None:
        self._feedback.setdefault(bytes(msg.goal_id.uuid), []).append(msg.feedback)

    def wait_result(self, goal: Goal) -> Goal:
        """Wait for the goal's result."""
        assert self.probe.wait_for(lambda: goal.done, WAIT), self.processes.describe()
        return goal

    def commands(self, after: float = -math.inf) -> tuple[np.ndarray, np.ndarray]:
        """Return the stamps (s) and (v, w) of the commands stamped after ``after``."""
        return commands_of(self.cmds, after)

    def ahead(self, points: Any) -> np.ndarray:
        """Return ``points`` given in the robot's frame (x ahead) in odom, from its pose."""
        x, y, yaw = self.pose()
        c, s = math.cos(yaw), math.sin(yaw)
        return np.asarray(points, dtype=float).reshape(-1, 2) @ np.array([[c, s], [-s, c]]) \
            + np.array([x, y])

    def reset(self) -> None:
        """
        Make the shared pair as a test expects it: no goal, idle, nothing received kept.

        Goals still running are cancelled and their results awaited; the final zero of the
        last goal, which may come after its result, is awaited; the probe catches up with the
        sim; then the commands and feedback received are forgotten.
        """
        for goal in self.goals:
            if not goal.done:
                cancel = goal.handle.cancel_goal_async()
                assert self.probe.wait_for(cancel.done, WAIT), self.processes.describe()
            self.wait_result(goal)
        if len(self.cmds):
            assert self.probe.wait_for(
                lambda: conversions.twist_to_cmd(self.cmds.last) == (0.0, 0.0), WAIT), \
                self.processes.describe()
            assert self.probe.wait_for(lambda: self.now() >= stamp_s(self.cmds.last), WAIT)
        self.goals.clear()
        self._feedback.clear()
        self.cmds.clear()


class SharedNav2:
    """One sim and controller for the tests of a module; started again when one failed."""

    def __init__(self, domain_id: int, node_processes: Any) -> None:
        self.domain_id = domain_id
        self.processes = node_processes
        self.probe: TestNode | None = None
        self.nav2: Nav2Probe | None = None
        self.dirty = True

    def get(self) -> Nav2Probe:
        """Return the pair, reset for a new test (started afresh when dirty)."""
        if self.dirty or self.nav2 is None:
            self.close()
            self.probe = TestNode(self.domain_id)
            self.nav2 = Nav2Probe(self.probe, self.processes)
            self.dirty = False
        self.nav2.reset()
        return self.nav2

    def close(self) -> None:
        """Stop the pair and the probe."""
        self.processes.stop_all()
        if self.probe is not None:
            self.probe.close()
        self.probe = self.nav2 = None


@pytest.fixture(name='shared_nav2', scope='module')
def shared_nav2_fixture(module_domain_id, module_node_processes):
    """Yield the SharedNav2 of this module (on this worker); stop it at the end."""
    shared = SharedNav2(module_domain_id, module_node_processes)
    try:
        yield shared
    finally:
        shared.close()


@pytest.fixture(name='nav2')
def nav2_fixture(shared_nav2, request):
    """
    Yield the shared Nav2Probe (default parameters), reset for this test.

    After a test that failed, the next one gets a new pair.
    """
    nav2 = shared_nav2.get()
    yield nav2
    report = getattr(request.node, 'rep_call', None)
    if report is None or not report.passed:
        shared_nav2.dirty = True


def commands_of(cmds: Any, after: float = -math.inf) -> tuple[np.ndarray, np.ndarray]:
    """Return the stamps (s) and (v, w) of the TwistStamped in ``cmds`` stamped after ``after``."""
    t = np.array([stamp_s(m) for m in cmds.messages])
    u = np.array([conversions.twist_to_cmd(m) for m in cmds.messages]).reshape(-1, 2)
    keep = t > after
    return t[keep], u[keep]


@contextlib.contextmanager
def held_controller(domain_id: int, node_processes: Any) -> Iterator[tuple[Any, ...]]:
    """
    Yield ``(probe, sim, client, ctl)``: a controller of its own, the probe as robot and clock.

    ``sim`` is a ``ProbeSim`` (the controller ticks only when it steps), ``client`` a
    FollowPath client that the server has matched (``wait_for_action_server``); goals go
    through ``send_held``, so a starved probe cannot fall behind the robot.
    """
    ctl = node_processes.start('controller', params=CONTROLLER)
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe, period=DT)
        client = ActionClient(probe.node, FollowPath, 'follow_path')
        assert probe.wait_for_action_server(client, WAIT), ctl.describe()
        yield probe, sim, client, ctl


def send_held(probe: TestNode, sim: ProbeSim, client: ActionClient, points: np.ndarray,
              ctl: Any) -> Goal:
    """Send a goal while ``sim`` holds the clock (no tick until it is accepted); return it."""
    sim.paused = True
    try:
        future = client.send_goal_async(FollowPath.Goal(path=path_msg(points)))
        assert probe.wait_for(future.done, WAIT), ctl.describe()
    finally:
        sim.paused = False
    assert future.result().accepted
    return Goal(future.result(), future.result().get_result_async())


def moving_span(u: np.ndarray) -> tuple[int, int]:
    """Return the index of the first non-zero command and of the last command."""
    moving = np.nonzero(np.any(u != 0.0, axis=1))[0]
    assert moving.size, 'the controller never commanded a motion'
    return int(moving[0]), len(u) - 1


def looped(step: float = 0.05) -> np.ndarray:
    """
    Return (M, 2) points of a path that crosses itself, from the origin heading along +x.

    A prolate cycloid (x = a t - b sin t, y = -b cos t, a = 0.9, b = 1.8 m) for t in
    [-2.2, 2.2]: it crosses itself at t = -1.9 and t = 1.9 (a t = b sin t), about 5 m of
    loop apart, 7 m long in all.
    """
    t = np.linspace(-2.2, 2.2, 2001)
    a, b = 0.9, 1.8
    xy = np.column_stack([a * t - b * np.sin(t), -b * np.cos(t)])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    even = np.linspace(0.0, s[-1], int(round(s[-1] / step)) + 1)
    xy = np.column_stack([np.interp(even, s, xy[:, 0]), np.interp(even, s, xy[:, 1])])
    heading = math.atan2(*(xy[1] - xy[0])[::-1])
    c, n = math.cos(-heading), math.sin(-heading)
    return (xy - xy[0]) @ np.array([[c, n], [-n, c]])


def test_a_path_is_followed_to_succeeded_with_feedback_each_tick_then_quiet(nav2):
    """
    SUCCEEDED code 0; feedback every tick; the zero; then silence.

    The path crosses itself: ``distance_to_goal`` is the follower's progress along it, so it
    falls at each tick by no more than the distance driven, and never jumps at the crossing
    (the pose nearest the robot there is on the other pass, 5 m of path away).
    """
    points = nav2.ahead(looped())
    length = float(np.sum(np.hypot(*np.diff(points, axis=0).T)))
    goal = nav2.wait_result(nav2.send(points))
    assert goal.status == SUCCEEDED, goal.result
    assert goal.result.error_code == FollowPath.Result.NONE
    assert np.hypot(*(nav2.settled_pose()[:2] - points[-1])) < 0.1

    # A node just started is in topic mode (zeros): the goal's ticks run from the first
    # motion. The goal's last command, a zero, may reach the probe after the result: wait for it.
    # Then a second of simulated time from its stamp (the probe's odometry may lag it).
    assert nav2.probe.wait_for(
        lambda: conversions.twist_to_cmd(nav2.cmds.last) == (0.0, 0.0), WAIT)
    t_zero = stamp_s(nav2.cmds.last)
    assert nav2.probe.wait_for(lambda: nav2.now() >= t_zero + 1.0, WAIT)
    t, u = nav2.commands()
    first, last = moving_span(u)
    assert np.all(u[last] == 0.0), 'the goal ends with a zero command'
    ticks = last - first          # the goal's ticks before the succeeding one (a zero)
    # The last ticks' feedback may still wait in the probe's queue (another topic than the
    # result and the commands): wait for it; a missing one shows as more or fewer than ticks.
    nav2.probe.wait_for(lambda: len(goal.feedback) >= ticks, WAIT)
    speeds = np.array([f.speed for f in goal.feedback])
    distances = np.array([f.distance_to_goal for f in goal.feedback])
    assert len(goal.feedback) == ticks, (len(goal.feedback), ticks)
    np.testing.assert_allclose(speeds, np.abs(u[first:last, 0]), atol=1e-6)
    assert abs(distances[0] - length) < 0.05, (distances[0], length)
    assert np.all(np.diff(distances) <= 1e-4), 'distance_to_goal rose'
    drop = CONTROLLER['max_linear_vel'] * DT + 0.02
    assert np.all(np.diff(distances) >= -drop), 'distance_to_goal jumped'
    assert distances[-1] < 0.06
    # Idle in action mode: nothing on cmd_vel (a second of simulated time and more).
    assert nav2.now() >= t[last] + 1.0
    assert len(nav2.commands(after=t[last])[0]) == 0

    # The same path again is a new goal, taken afresh: it succeeds too.
    again = nav2.wait_result(nav2.send(points))
    assert again.status == SUCCEEDED and again.result.error_code == 0


def test_a_path_resent_every_second_never_stops_the_robot(domain_id, node_processes):
    """
    As bt_navigator replans at 1 Hz: each goal aborts the one before (code 0), no zero.

    The probe plays the robot and owns the clock (``ProbeSim``), and holds the clock while it
    sends a goal: every goal but the last is resent while it runs, 3 m or more short of the
    end, however far a loaded machine leaves the probe behind. With the sim node in
    lockstep, beside two hogs, the probe's odometry lagged the sim so far that a goal
    resent "3 m short" had ended before the next came.
    """
    with held_controller(domain_id, node_processes) as (probe, sim, client, ctl):
        points = line(6.0)
        # No tick, so no end of the goal running, until a goal is accepted.
        goals = [send_held(probe, sim, client, points, ctl)]
        while np.hypot(*(sim.pose[:2] - points[-1])) > 3.0:
            assert sim.wait_sim(1.0), ctl.describe()
            goals.append(send_held(probe, sim, client, points, ctl))
        for goal in goals:
            assert probe.wait_for(lambda: goal.done, WAIT), ctl.describe()
        # The goal's last command, a zero, may reach the probe after the result.
        assert probe.wait_for(
            lambda: conversions.twist_to_cmd(sim.cmds.last) == (0.0, 0.0), WAIT)
    print(f'[resend] {len(goals)} goals; statuses {[g.status for g in goals]}; '
          f'{len(sim.cmds)} commands, {sim.timeouts} hold timeouts')
    assert goals[-1].status == SUCCEEDED, goals[-1].result
    assert np.hypot(*(sim.pose[:2] - points[-1])) < 0.1
    assert len(goals) >= 3
    for goal in goals[:-1]:
        assert goal.status == ABORTED and goal.result.error_code == 0, goal.result
    _, u = commands_of(sim.cmds)
    first, last = moving_span(u)
    assert np.all(np.any(u[first:last] != 0.0, axis=1)), 'a zero command on the way'
    assert np.all(u[first:last, 0] > 0.0)


def test_a_different_path_preempts_without_a_stop(domain_id, node_processes):
    """
    A new goal on another path: the old one ABORTED (code 0), the new one to its end.

    With the probe as robot and clock (``ProbeSim``), both goals sent while the clock is held:
    on the shared lockstep pair, a probe starved beside two hogs sent the second goal after
    the first had already succeeded.
    """
    with held_controller(domain_id, node_processes) as (probe, sim, client, ctl):
        first_goal = send_held(probe, sim, client, line(4.0), ctl)
        assert sim.wait_ticks(int(round(1.5 / DT))), ctl.describe()
        assert not first_goal.done                      # 4 m: 8 s and more
        other = line(2.5, heading=0.35, start=tuple(sim.pose[:2]))
        second = send_held(probe, sim, client, other, ctl)
        assert probe.wait_for(lambda: first_goal.done, WAIT), ctl.describe()
        assert first_goal.status == ABORTED and first_goal.result.error_code == 0
        assert probe.wait_for(lambda: second.done, WAIT), ctl.describe()
        assert second.status == SUCCEEDED, second.result
        assert np.hypot(*(sim.pose[:2] - other[-1])) < 0.1
        _, u = commands_of(sim.cmds)
    first, last = moving_span(u)
    assert np.all(np.any(u[first:last] != 0.0, axis=1)), 'a zero command on the way'


FREEZE_TRIES = 20     # SIGSTOPs of the sim until one lands between two steps
FREEZE_WAIT = 5.0     # s of wall time a frozen sim's last command may take to arrive
FREEZE_QUIET = 0.5    # s of wall time with nothing new that confirms the freeze


def test_cancel_is_a_zero_within_one_control_period_and_canceled(nav2):
    """
    Cancel: the next tick's command is a zero, the last one; then CANCELED.

    The sim is frozen (SIGSTOP: no clock, so no tick) while the cancel is requested and
    answered, so the tick it must act on is known: the first command stamped after the
    latest one (T) is a zero, stamped T + DT at the latest.
    """
    def caught_up() -> bool:
        """Return whether the probe has the command of the latest odometry it has."""
        return stamp_s(nav2.cmds.last) >= nav2.now()

    def freeze() -> None:
        """
        Stop the sim where the controller has answered the latest odometry.

        The sim publishes a step's odometry before its /clock: stopped between the two, the
        tick of that odometry cannot come. Then it runs on a step and is stopped again. On a
        loaded machine the probe may judge "caught up" before a step's odometry, sent just
        before the stop, has reached it (a tick would then still come): the freeze counts
        only once nothing more has come for ``FREEZE_QUIET`` s; else the sim runs on a step.
        """
        for _ in range(FREEZE_TRIES):
            nav2.sim.send_signal(signal.SIGSTOP)
            if nav2.probe.wait_for(caught_up, FREEZE_WAIT):
                counts = len(nav2.odom), len(nav2.cmds)
                nav2.probe.spin_for(FREEZE_QUIET)
                if (len(nav2.odom), len(nav2.cmds)) == counts:
                    return
            nav2.sim.send_signal(signal.SIGCONT)
            t = nav2.now()
            assert nav2.probe.wait_for(lambda: nav2.now() > t, WAIT)
        raise AssertionError(f'the probe never caught up with the frozen sim in '
                             f'{FREEZE_TRIES} tries')

    goal = nav2.send(nav2.ahead(line(4.0)))
    nav2.wait_sim(1.5)
    freeze()
    try:
        cancel = goal.handle.cancel_goal_async()
        assert nav2.probe.wait_for(cancel.done, WAIT)
        assert len(cancel.result().goals_canceling) == 1
        assert nav2.probe.wait_for(caught_up, WAIT)
        t_cancel = stamp_s(nav2.cmds.last)
        assert not goal.done
    finally:
        nav2.sim.send_signal(signal.SIGCONT)
    nav2.wait_result(goal)
    assert goal.status == CANCELED, goal.result
    assert goal.result.error_code == 0
    # The zero, then a second of simulated time from its stamp (the probe's odometry may
    # lag the command: a second from the odometry's stamp could end short of it).
    assert nav2.probe.wait_for(lambda: stamp_s(nav2.cmds.last) > t_cancel, WAIT)
    t_zero = stamp_s(nav2.cmds.last)
    assert nav2.probe.wait_for(lambda: nav2.now() >= t_zero + 1.0, WAIT), \
        nav2.processes.describe()
    t, u = nav2.commands()
    after = np.nonzero(t > t_cancel)[0]
    assert after.size == 1, (t[after], u[after])     # one zero, then nothing (action mode)
    assert np.all(u[after[0]] == 0.0), u[after[0]]
    assert t[after[0]] <= t_cancel + DT + 1e-6, (t_cancel, t[after[0]])
    first, last = moving_span(u)
    assert last == after[0]
    assert np.all(np.any(u[first:last] != 0.0, axis=1))
    assert len(goal.feedback) == last - first      # every tick before the zero fed back
    assert nav2.now() >= t[last] + 1.0             # and nothing since


def test_speed_limit_in_percent_and_m_s_and_zero_restores(domain_id, node_processes):
    """
    50 % of desired_linear_vel, then 0.15 m/s, then none: reached within the accel bound.

    The probe plays the robot and owns the clock (``ProbeSim``): each limit is published
    while the clock is held, and each phase is judged in simulated time. With the sim node in
    lockstep, a probe starved beside two hogs saw a phase settle tens of seconds of sim time
    late, and the run ended on a 9 m line (and on a 200 m one) before the limit was lifted.
    """
    with held_controller(domain_id, node_processes) as (probe, sim, client, ctl):
        limit_pub = probe.create_publisher(SpeedLimit, 'speed_limit', 10)
        assert probe.wait_for_subscribers(limit_pub, timeout=WAIT), ctl.describe()
        a_max = CONTROLLER['max_linear_accel']

        def limit(value: float, percentage: bool) -> float:
            """Publish a limit while the clock is held; return that sim time (s)."""
            return sim.publish_between_ticks(limit_pub, SpeedLimit(
                percentage=percentage, speed_limit=float(value))) * 1e-9

        def settle_at(speed: float, since: float) -> float:
            """Wait for a second of ticks at ``speed`` after ``since``; return its start."""
            ticks = int(round(1.0 / DT))

            def settled() -> bool:
                t, u = commands_of(sim.cmds, after=since)
                return len(u) >= ticks and bool(np.all(np.abs(u[-ticks:, 0] - speed) < 0.02))
            assert probe.wait_for(settled, WAIT), (commands_of(sim.cmds)[1][-3:], ctl.describe())
            t, _ = commands_of(sim.cmds, after=since)
            return float(t[-ticks])

        points = line(9.0)
        goal = send_held(probe, sim, client, points, ctl)
        settle_at(0.5, 0.0)
        t_half = settle_at(0.25, limit(50.0, percentage=True))
        # The limit holds across goals: a new goal (the rest of the way) keeps it.
        rest = line(9.0 - float(np.hypot(*sim.pose[:2])), start=tuple(sim.pose[:2]))
        goal = send_held(probe, sim, client, rest, ctl)
        t_rest = sim.now
        assert sim.wait_sim(1.0), ctl.describe()
        t, u = commands_of(sim.cmds, after=t_rest)
        assert len(u) and np.all(np.abs(u[:, 0] - 0.25) < 0.02), u[:, 0]
        t_slow = settle_at(0.15, limit(0.15, percentage=False))
        t_free = settle_at(0.5, limit(0.0, percentage=False))
        assert np.hypot(*(sim.pose[:2] - points[-1])) > 1.0, 'the line ended too soon'
        cancel = goal.handle.cancel_goal_async()
        assert probe.wait_for(cancel.done, WAIT), ctl.describe()
        assert probe.wait_for(lambda: goal.done, WAIT), ctl.describe()
        # The zero and the result travel on two topics: the zero may come second. Then
        # nothing more on cmd_vel (the action mode's idle).
        assert probe.wait_for(
            lambda: conversions.twist_to_cmd(sim.cmds.last) == (0.0, 0.0), WAIT), \
            [(stamp_s(m), conversions.twist_to_cmd(m)) for m in list(sim.cmds.messages)[-5:]]
        count = len(sim.cmds.messages)
        sim.hold = False      # no command is awaited: a step every tick of wall time
        assert sim.wait_sim(0.5), ctl.describe()
        assert len(sim.cmds.messages) == count
    assert goal.status == CANCELED
    t, u = commands_of(sim.cmds)
    first, last = moving_span(u)
    assert np.all(u[last] == 0.0)      # the cancel: a zero at once (as Nav2's)
    # Before it, no step beyond the acceleration bound, and never faster than the limit.
    assert np.all(np.abs(np.diff(u[:last, 0])) <= a_max * DT + 1e-6)
    half = (t > t_half) & (t < t_slow - 1.0)
    assert np.all(u[half, 0] <= 0.25 + 0.02)
    assert t_half < t_slow < t_free


BAD_GOALS = [
    ('empty', {'points': np.zeros((0, 2))}, FollowPath.Result.INVALID_PATH),
    ('not finite', {'points': [[0.0, 0.0], [math.nan, 1.0], [2.0, 0.0]]},
     FollowPath.Result.INVALID_PATH),
    ('one distinct pose', {'points': [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]},
     FollowPath.Result.INVALID_PATH),
    ('frame without TF', {'points': line(2.0), 'frame': 'map'}, FollowPath.Result.TF_ERROR),
    ('unknown controller', {'points': line(2.0), 'controller_id': 'DWB'},
     FollowPath.Result.INVALID_CONTROLLER),
    ('unknown goal checker', {'points': line(2.0), 'goal_checker_id': 'precise'},
     FollowPath.Result.UNKNOWN),
    ('unknown progress checker', {'points': line(2.0), 'progress_checker_id': 'slow'},
     FollowPath.Result.UNKNOWN),
]


def test_a_bad_goal_ends_aborted_with_nav2s_code(nav2):
    """
    Each bad goal: ABORTED with its code and a message; the robot never moved.

    The goals one after the other, each answered before the next; then half a second of
    simulated time: no command but zeros, for any of them.
    """
    for case, goal_kwargs, code in BAD_GOALS:
        goal = nav2.wait_result(nav2.send(**goal_kwargs))
        assert goal.status == ABORTED, case
        assert goal.result.error_code == code, (case, goal.result)
        assert goal.result.error_msg, case
    nav2.wait_sim(0.5)
    _, u = nav2.commands()
    assert np.all(u == 0.0)


def test_the_configured_names_are_accepted_and_the_robot_is_quiet_when_idle(nav2):
    """controller_id etc. as Nav2's defaults run; after the goal nothing on cmd_vel."""
    goal = nav2.send(nav2.ahead(line(1.0)), controller_id='FollowPath',
                     goal_checker_id='general_goal_checker',
                     progress_checker_id='progress_checker')
    nav2.wait_result(goal)
    assert goal.status == SUCCEEDED, goal.result
    # The goal's last command, a zero, may reach the probe after the result (two topics; a
    # loaded machine delivers the commands late): wait for it, then nothing more comes.
    assert nav2.probe.wait_for(
        lambda: conversions.twist_to_cmd(nav2.cmds.last) == (0.0, 0.0), WAIT)
    t, _ = nav2.commands()
    nav2.wait_sim(2.0)
    assert len(nav2.commands(after=t[-1])[0]) == 0


def test_a_topic_path_and_a_goal_supersede_each_other(domain_id, node_processes):
    """
    Topic path followed; a goal takes over; a topic path ends the goal (ABORTED, 0).

    A controller of its own (it ends in topic mode: zeros while idle), with the probe as the
    robot and the clock (``ProbeSim``): each path and the goal are sent while the clock is
    held. With the sim node in lockstep, a probe starved beside two hogs looked 1.5 s into
    the 6 s goal and found it had already succeeded.
    """
    from mpc_follower.nodes.path_publisher import PATH_QOS
    with held_controller(domain_id, node_processes) as (probe, sim, client, ctl):
        path_pub = probe.create_publisher(Path, 'path', PATH_QOS)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        ticks = int(round(1.5 / DT))                    # 1.5 s of simulated time

        sim.publish_between_ticks(path_pub, path_msg(line(6.0)))
        assert probe.wait_for(lambda: any(is_moving(m) for m in sim.cmds.messages), WAIT), \
            ctl.describe()
        assert sim.wait_ticks(ticks), ctl.describe()
        assert sim.pose[0] > 0.2
        goal = send_held(probe, sim, client, line(3.0, heading=0.3, start=tuple(sim.pose[:2])),
                         ctl)
        assert sim.wait_ticks(ticks), ctl.describe()
        assert not goal.done                            # 3 m: 6 s and more
        sim.publish_between_ticks(path_pub, path_msg(line(1.0, heading=0.3,
                                                          start=tuple(sim.pose[:2]))))
        assert probe.wait_for(lambda: goal.done, WAIT), ctl.describe()
        assert goal.status == ABORTED and goal.result.error_code == 0, goal.result
        # Topic mode again: the path is followed to its end, and zeros come while not
        # following.
        assert sim.wait_ticks(int(round(4.0 / DT))), ctl.describe()
        stamps, u = commands_of(sim.cmds)
        last_second = u[stamps > stamps[-1] - 1.0]
        assert len(last_second) >= 15 and np.all(last_second == 0.0), last_second
        moving = np.nonzero(np.any(u != 0.0, axis=1))[0]
        assert np.all(np.any(u[moving[0]:moving[-1]] != 0.0, axis=1)), 'a stop on the way'


def test_a_robot_held_in_place_ends_with_105_when_the_allowance_runs_out(
        domain_id, node_processes):
    """A base that hardly moves (1 mm/s): ABORTED, FAILED_TO_MAKE_PROGRESS, at the allowance."""
    allowance = 3.0
    with TestNode(domain_id) as probe:
        nav2 = Nav2Probe(probe, node_processes,
                         controller={'movement_time_allowance': allowance},
                         sim={'max_linear_vel': 1e-3, 'max_angular_vel': 1e-3})
        goal = nav2.wait_result(nav2.send(line(4.0)))
        assert goal.status == ABORTED, goal.result
        assert goal.result.error_code == FollowPath.Result.FAILED_TO_MAKE_PROGRESS, goal.result
        assert 'movement_time_allowance' in goal.result.error_msg, goal.result
        # The final zero can reach the probe after the result and the odometry (seen beside
        # two hogs): at rest first, then half a second of sim time for anything after it.
        nav2.settled_pose()
        nav2.wait_sim(0.5)
        t, u = nav2.commands()
        first, last = moving_span(u)
        assert np.all(u[last] == 0.0)
        assert np.all(np.any(u[first:last] != 0.0, axis=1)), 'a zero before the end'
        # The goal ended at the tick the allowance ran out, not before, nor much after.
        assert allowance - DT - 1e-6 <= t[last] - t[first] <= allowance + 2.0 * DT + 1e-6, \
            (t[first], t[last])
        assert np.hypot(*nav2.pose()[:2]) < 0.01
        assert len(nav2.commands(after=t[last])[0]) == 0
