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
The controller node with obstacles, over DDS: it stops before what its laser sees.

The probe plays the robot in lockstep with the controller (``ProbeSim`` of
test_controller_node.py: the exact unicycle, ``odom``, ``/clock``) and its laser: every
second step (10 Hz at 20 Hz ticks) it publishes a ``sensor_msgs/LaserScan`` of its own world
(circles, cast with ``core.raycast.simulate_scan`` from the laser's pose), stamped with the
step's time, in the frame 'laser' mounted 0.1 m ahead of base_link (``/tf_static``). The
clearance is the probe's: the distance from the robot's disc to every obstacle at every step.
Every figure is in simulated time; ``pytest -s`` prints them.

The tests that need neither a controller that never had a scan nor parameters of their own
share one controller (``collision``), started once per module and xdist worker: before each
test the path is dropped (steady zero), the robot is put back at the origin, the laser reset
(no obstacles, scanning, no history), and it scans a few times before the test begins.
"""

from __future__ import annotations

import math
from typing import Any, Iterator

from geometry_msgs.msg import TransformStamped
import numpy as np
import pytest
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.time import Time
from ros_helpers import domain_id_fixture, node_processes_fixture, TestNode  # noqa: F401
from ros_helpers import module_domain_id_fixture, module_node_processes_fixture  # noqa: F401
from sensor_msgs.msg import LaserScan
from test_controller_node import (cmd, commands_after, controller_params, diagnostics_of,
                                  EPS, is_moving, is_zero, report, Rig, stamp_ns,
                                  TICK, TICK_NS, WAIT, wait_reaction, wait_steady)

from mpc_follower.core.collision import reaction_time, stopping_distance
from mpc_follower.core.paths import straight_line
from mpc_follower.core.raycast import Obstacles, simulate_scan
from mpc_follower.core.scan import compose

tf2_msgs = pytest.importorskip('tf2_msgs.msg')

RADIUS = 0.2            # m, the controller's default disc
MARGIN = 0.05           # m, its default collision_margin
SCAN_EVERY = 2          # steps between scans: 10 Hz at 20 Hz ticks
SCAN_PERIOD = SCAN_EVERY * TICK
SCAN_TIMEOUT = 0.5      # s, the default
LASER_POSE = (0.1, 0.0, 0.0)   # base_link -> laser
LASER_270 = (-0.75 * math.pi, math.radians(0.5), 541)   # angle_min, increment, beams
LASER_360 = (-math.pi, math.radians(0.5), 720)
RANGE_MIN, RANGE_MAX = 0.05, 10.0
SPEED = 0.5             # m/s, desired = max here
STATIC = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)


def circles(*items: tuple[float, float, float]) -> Obstacles:
    """Return circle obstacles (x, y, radius)."""
    return Obstacles(np.array(items, dtype=float).reshape(-1, 3), np.zeros((0, 5)))


def clearance(obstacles: Obstacles, pose: np.ndarray) -> float:
    """Return the distance from the robot's disc at ``pose`` to the nearest circle (m)."""
    c = obstacles.circles
    if not len(c):
        return math.inf
    return float(np.min(np.hypot(c[:, 0] - pose[0], c[:, 1] - pose[1]) - c[:, 2])) - RADIUS


class Laser:
    """The probe's laser on the lockstep sim, and the clearance at every step."""

    def __init__(self, rig: Rig, beams: tuple[float, int, int] = LASER_270) -> None:
        self.rig = rig
        self.sim = rig.sim
        self.beams = beams
        self.obstacles = Obstacles.empty()
        self.on = True
        self.malformed = False          # the next scan: angle_increment 0
        self.last_ns: int | None = None   # stamp of the last scan published
        self.clearances: list[tuple[int, float]] = []   # (sim time ns, clearance m)
        self.after_scan: Any = None     # called with the sim time after each scan
        self.pub = rig.probe.create_publisher(LaserScan, 'scan', qos_profile_sensor_data)
        self.tf_pub = rig.probe.create_publisher(tf2_msgs.TFMessage, '/tf_static', STATIC)
        mount = TransformStamped()
        mount.header.frame_id = 'base_link'
        mount.child_frame_id = 'laser'
        mount.transform.translation.x = LASER_POSE[0]
        mount.transform.rotation.w = 1.0
        self.tf_pub.publish(tf2_msgs.TFMessage(transforms=[mount]))
        self.sim.on_step = self._step
        assert rig.probe.wait_for_subscribers(self.pub, timeout=WAIT), rig.proc.describe()
        assert rig.probe.wait_for_subscribers(self.tf_pub, timeout=WAIT), rig.proc.describe()

    def reset(self) -> None:
        """Make the laser as a new one: no obstacles, scanning, no history."""
        self.obstacles = Obstacles.empty()
        self.on = True
        self.malformed = False
        self.after_scan = None
        self.clearances.clear()

    def _step(self, t_ns: int) -> None:
        self.clearances.append((t_ns, clearance(self.obstacles, self.sim.pose)))
        if not self.on or (t_ns // TICK_NS) % SCAN_EVERY:
            return
        angle_min, increment, count = self.beams
        msg = LaserScan()
        msg.header.stamp = Time(nanoseconds=t_ns).to_msg()
        msg.header.frame_id = 'laser'
        msg.angle_min = angle_min
        msg.angle_increment = 0.0 if self.malformed else increment
        msg.angle_max = angle_min + increment * (count - 1)
        msg.range_min, msg.range_max = RANGE_MIN, RANGE_MAX
        msg.scan_time = SCAN_PERIOD
        sensor = compose(self.sim.pose, LASER_POSE)
        ranges = simulate_scan(self.obstacles, sensor, angle_min, increment, count,
                               RANGE_MIN, RANGE_MAX)
        msg.ranges = ranges.astype(np.float32).tolist()
        self.pub.publish(msg)
        self.malformed = False
        self.last_ns = t_ns
        if self.after_scan is not None:
            self.after_scan(t_ns)

    def min_clearance(self, after_ns: int = 0) -> float:
        """Return the smallest clearance since ``after_ns``."""
        return min((c for t, c in self.clearances if t > after_ns), default=math.inf)


def make_rig(node_processes: Any, probe: TestNode, **params: Any) -> Rig:
    """Start a controller with collision detection and return its lockstep rig."""
    proc = node_processes.start('controller', params=controller_params(
        use_collision_detection=True, desired_linear_vel=SPEED, max_linear_vel=SPEED,
        **params))
    rig = Rig(proc, probe, 'ok')
    rig.begin()
    return rig


def drive(rig: Rig, laser: Laser) -> tuple[Rig, Laser]:
    """Drive along a 40 m line (no obstacles) steadily."""
    rig.publish_path(straight_line(length=40.0, points=400))
    assert wait_steady(rig.probe, rig.cmds, is_moving), rig.log()
    return rig, laser


@pytest.fixture(name='probe')
def probe_fixture(domain_id) -> Iterator[TestNode]:
    """Yield the probe node."""
    with TestNode(domain_id) as probe:
        yield probe


def shared_rig(module_domain_id: int, module_node_processes: Any,
               **params: Any) -> Iterator[tuple[Rig, Laser]]:
    """Yield a controller with collision detection, its rig and laser, for a module."""
    with TestNode(module_domain_id) as probe:
        rig = make_rig(module_node_processes, probe, **params)
        yield rig, Laser(rig)


def reset_rig(rig: Rig, laser: Laser) -> tuple[Rig, Laser]:
    """Start a test on a shared rig: no path, the robot at the origin, the laser afresh."""
    assert rig.proc.running(), rig.proc.describe()
    rig.begin()
    laser.reset()
    rig.stop_following()
    rig.sim.pose = np.zeros(3)
    assert rig.sim.wait_ticks(SCAN_EVERY + 2), rig.proc.output()
    return rig, laser


@pytest.fixture(name='shared_collision', scope='module')
def shared_collision_fixture(module_domain_id, module_node_processes):
    """Yield the module's controller (default collision parameters), rig and laser."""
    yield from shared_rig(module_domain_id, module_node_processes)


@pytest.fixture(name='collision')
def collision_fixture(shared_collision) -> tuple[Rig, Laser]:
    """Yield the shared default rig and laser, reset for this test."""
    return reset_rig(*shared_collision)


def status(rig: Rig) -> dict[str, str]:
    """Return the latest diagnostics' key/values."""
    return diagnostics_of(rig.diag.last)[2]


def wait_goal(rig: Rig, after_ns: int, timeout: float = 4 * WAIT) -> int | None:
    """Wait for goal_reached in diagnostics stamped after ``after_ns``; return its stamp."""
    seen = {'count': 0, 'goal': None}     # each message is read once (thousands per run)

    def first() -> int | None:
        messages = rig.diag.messages
        while seen['goal'] is None and seen['count'] < len(messages):
            m = messages[seen['count']]
            seen['count'] += 1
            if stamp_ns(m) > after_ns and diagnostics_of(m)[2]['status'] == 'goal_reached':
                seen['goal'] = stamp_ns(m)
        return seen['goal']
    rig.probe.wait_for(lambda: first() is not None, timeout)
    return first()


# --------------------------------------------------------------------------- tests


def test_no_scan_then_stop_before_an_obstacle_and_finish_after_it_is_removed(
        node_processes, probe):
    """No scan: not moving, says why. A circle on the path: stops with the margin, resumes."""
    rig = make_rig(node_processes, probe)
    laser = Laser(rig)
    laser.on = False
    assert rig.sim.wait_ticks(3), rig.proc.output()
    t0 = rig.publish_path(straight_line(length=4.0, points=200))
    assert rig.wait_diagnostics(lambda v: v['status'] == 'no_scan'), rig.log()
    assert 'use_collision_detection false' in diagnostics_of(rig.diag.last)[1]
    assert rig.wait_log('waiting for a first scan'), rig.log()
    assert all(is_zero(m) for m in commands_after(rig.cmds, t0))

    laser.obstacles = circles((2.0, 0.0, 0.15))
    laser.on = True
    t_scan = rig.sim.t_ns
    assert wait_reaction(probe, rig.cmds, t_scan, is_moving) is not None, rig.log()
    assert rig.wait_diagnostics(lambda v: v['status'] == 'blocked'), rig.log()
    values = status(rig)
    stop_clearance = float(values['clearance'])
    report('clearance reported when blocked', stop_clearance, 'm')
    assert float(values['allowed_speed']) < 1e-3 and 'nearest point' in \
        diagnostics_of(rig.diag.last)[1]
    # Stopped: the robot waits (steady zero) with the margin to spare.
    assert wait_steady(probe, rig.cmds, is_zero, count=20)
    waiting = laser.min_clearance(t0)
    report('closest approach to the obstacle (probe)', waiting, 'm')
    assert MARGIN - 1e-3 <= waiting, waiting
    assert stop_clearance == pytest.approx(waiting, abs=0.01)

    t_removed = rig.sim.t_ns
    laser.obstacles = Obstacles.empty()
    resume = wait_reaction(probe, rig.cmds, t_removed, is_moving)
    report('obstacle removed -> moving again, sim time', resume)
    assert resume is not None and resume <= SCAN_PERIOD + 2 * TICK + EPS, resume
    first = next(m for m in commands_after(rig.cmds, t_removed) if is_moving(m))
    assert cmd(first)[0] <= 1.0 * TICK + 1e-6, cmd(first)   # max_linear_accel 1 m/s^2
    assert wait_goal(rig, t_removed) is not None, rig.log()
    assert rig.proc.running()


def test_an_obstacle_appearing_at_the_stopping_distance_is_not_touched(collision):
    """At full speed a circle appears just after a scan, as close as braking allows."""
    rig, laser = collision
    probe = rig.probe
    rig.publish_path(straight_line(length=12.0, points=600))
    assert probe.wait_for(lambda: rig.cmds.last is not None and
                          cmd(rig.cmds.last)[0] >= SPEED - 0.01, WAIT), rig.log()
    reach = SPEED + 1.0 * TICK
    brake = stopping_distance(reach, reaction_time(SCAN_PERIOD, TICK), 1.0)
    placed: list[int] = []

    def appear(t_ns: int) -> None:
        if not placed:
            x = rig.sim.pose[0] + RADIUS + MARGIN + brake + 0.1 + 1e-3
            laser.obstacles = circles((x, 0.0, 0.1))
            placed.append(t_ns)
    laser.after_scan = appear
    assert probe.wait_for(lambda: bool(placed), WAIT)
    assert wait_steady(probe, rig.cmds, is_zero, count=20), rig.log()
    closest = laser.min_clearance(placed[0])
    report(f'obstacle appeared {brake + MARGIN:.3f} m ahead of the disc at {SPEED} m/s: '
           'closest approach', closest, 'm')
    assert closest > 0.0, closest
    assert rig.wait_diagnostics(lambda v: v['status'] == 'blocked'), rig.log()
    assert rig.proc.running()


def corridor(path: np.ndarray, gap: float) -> Obstacles:
    """Return walls of touching circles ``gap`` m beyond the disc on both sides of ``path``."""
    r = 0.03
    xy = path[:, :2]
    head = (xy[1] - xy[0]) / np.linalg.norm(xy[1] - xy[0])
    tail = (xy[-1] - xy[-2]) / np.linalg.norm(xy[-1] - xy[-2])
    xy = np.vstack([xy[0] - head, xy, xy[-1] + tail])     # a metre beyond both ends
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    q = np.arange(0.0, s[-1], r)
    x, y = np.interp(q, s, xy[:, 0]), np.interp(q, s, xy[:, 1])
    t = np.arctan2(np.gradient(y), np.gradient(x))
    offset = RADIUS + gap + r
    items = [np.column_stack([x - side * offset * np.sin(t), y + side * offset * np.cos(t),
                              np.full(len(q), r)]) for side in (1.0, -1.0)]
    return Obstacles(np.vstack(items), np.zeros((0, 5)))


def bend(length: float = 5.0, radius: float = 4.0) -> np.ndarray:
    """Return a straight metre, a gentle arc of ``radius`` to the left, a straight metre."""
    angle = (length - 2.0) / radius
    t = np.linspace(0.0, angle, 120)
    arc = np.column_stack([1.0 + radius * np.sin(t), radius * (1.0 - np.cos(t))])
    end = arc[-1] + np.outer(np.linspace(0.0, 1.0, 40)[1:], [math.cos(angle), math.sin(angle)])
    return np.vstack([np.column_stack([np.linspace(0.0, 1.0, 40)[:-1], np.zeros(39)]), arc,
                      end])


def test_corridors_0_15_m_beyond_the_disc_do_not_slow_the_robot(collision):
    """Straight and gently bent corridors: no stop, time to the goal within 10 % of free."""
    rig, laser = collision
    for name, path in (('straight', straight_line(length=5.0, points=250)), ('bent', bend())):
        times = {}
        for walls in (False, True):
            rig.stop_following()
            rig.sim.pose = np.array([path[0, 0], path[0, 1], 0.0])
            laser.obstacles = corridor(path, 0.15) if walls else Obstacles.empty()
            assert rig.sim.wait_ticks(SCAN_EVERY + 2)
            t0 = rig.publish_path(path)
            t_goal = wait_goal(rig, t0)
            assert t_goal is not None, rig.log()
            times[walls] = (t_goal - t0) * 1e-9
            seen = {diagnostics_of(m)[2]['status'] for m in list(rig.diag.messages)
                    if stamp_ns(m) > t0 and stamp_ns(m) < t_goal}
            assert 'blocked' not in seen, seen
            if walls:
                report(f'{name} corridor: closest approach to a wall',
                       laser.min_clearance(t0), 'm')
                assert laser.min_clearance(t0) > MARGIN
        report(f'{name} corridor: time to goal with walls / without',
               times[True] / times[False], '')
        report(f'{name}: time to goal without walls', times[False])
        assert times[True] <= 1.1 * times[False], times
    assert rig.proc.running()


def test_a_dead_scan_stops_within_scan_timeout_and_a_live_one_resumes(collision):
    """The scans stop: zero within scan_timeout plus a tick of the last one; back: moving."""
    rig, laser = drive(*collision)
    probe = rig.probe
    laser.on = False
    last = laser.last_ns
    stale = wait_reaction(probe, rig.cmds, last, is_zero)
    report(f'dead scan -> zero (scan_timeout {SCAN_TIMEOUT} s), sim time from the last scan',
           stale)
    assert stale is not None and SCAN_TIMEOUT - EPS <= stale <= SCAN_TIMEOUT + TICK + EPS
    assert all(is_moving(m) for m in commands_after(rig.cmds, last)
               if stamp_ns(m) < last + stale * 1e9 - TICK_NS / 2)
    assert rig.wait_diagnostics(lambda v: v['status'] == 'stale_scan'), rig.log()
    assert 'scan_timeout' in diagnostics_of(rig.diag.last)[1]
    t_back = rig.sim.t_ns
    laser.on = True
    resume = wait_reaction(probe, rig.cmds, t_back, is_moving)
    report('scans back -> moving, sim time', resume)
    assert resume is not None and resume <= SCAN_PERIOD + 2 * TICK + EPS, resume
    assert rig.proc.running()


def test_a_malformed_scan_is_refused_logged_and_stops(collision):
    """angle_increment 0: refused with the reason, zero until a valid scan, no crash."""
    rig, laser = drive(*collision)
    probe = rig.probe
    laser.malformed = True
    assert probe.wait_for(lambda: not laser.malformed, WAIT)
    t_bad = laser.last_ns
    stop = wait_reaction(probe, rig.cmds, t_bad - 1, is_zero)
    report('malformed scan -> zero, sim time', stop)
    assert stop is not None and stop <= TICK + EPS, stop
    assert rig.wait_log('malformed scan refused: scan: angle_increment must not be 0')
    resume = wait_reaction(probe, rig.cmds, t_bad, is_moving)
    assert resume is not None and resume <= SCAN_PERIOD + 2 * TICK + EPS, resume
    assert rig.proc.running()


def straight_cusp(forward: float = 2.0, back: float = 3.0) -> np.ndarray:
    """Return (x, y, yaw): forward along +x, then backwards along -x facing +x."""
    x1 = np.linspace(0.0, forward, 81)
    x2 = np.linspace(forward, forward - back, 81)[1:]
    x = np.concatenate([x1, x2])
    return np.column_stack([x, np.zeros(len(x)), np.zeros(len(x))])


@pytest.mark.parametrize('beams', [LASER_360, LASER_270], ids=['360', '270'])
def test_reversing_stops_before_an_obstacle_behind(node_processes, probe, beams):
    """
    A cusp, then backwards towards a circle behind the robot.

    360-degree laser: it reverses and stops with the margin before the circle. 270-degree
    laser: behind it is unseen, which counts as occupied: it does not reverse at all.
    """
    rig = make_rig(node_processes, probe, allow_reversing=True)
    laser = Laser(rig, beams)
    laser.obstacles = circles((-0.6, 0.0, 0.1))   # behind the start
    assert rig.sim.wait_ticks(3), rig.proc.output()
    t0 = rig.publish_path(straight_cusp())
    assert rig.probe.wait_for(lambda: any(cmd(m)[0] > 0.1 for m in
                                          commands_after(rig.cmds, t0)), WAIT)
    assert rig.wait_diagnostics(lambda v: v['status'] == 'blocked'), rig.log()
    assert wait_steady(probe, rig.cmds, is_zero, count=20), rig.log()
    reversed_ = min(cmd(m)[0] for m in commands_after(rig.cmds, t0))
    values = status(rig)
    closest = laser.min_clearance(t0)
    report(f'{beams[2]} beams: reversed down to', reversed_, 'm/s')
    report(f'{beams[2]} beams: closest approach to the circle behind', closest, 'm')
    report(f'{beams[2]} beams: robot stopped at x', rig.sim.pose[0], 'm')
    if beams is LASER_360:
        assert reversed_ < -0.1 and values['unseen'] == 'false', (reversed_, values)
        assert MARGIN - 1e-3 <= closest, closest
    else:
        assert reversed_ > -1e-3 and values['unseen'] == 'true', (reversed_, values)
        assert rig.sim.pose[0] > 1.8
    assert rig.proc.running()
