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
The controller's inputs in process: odometry stamps against the node clock, a path again.

``ControllerInputs`` with a logger that keeps what it is told: the clock-skew warning comes
for a skew that persists, never for one late tick; the same path published after its goal
is logged once (how to drive it again), and the robot stays; an empty path clears it, and
the same path is then a new one. Over DDS: ``path_publisher -p empty:=true`` sends it.
"""

from __future__ import annotations

from typing import Any

from nav_msgs.msg import Path
import numpy as np
from rclpy.time import Time
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode

from mpc_follower.conversions import OdometryReading
from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.nodes.controller_inputs import (ControllerInputs, SKEW_PERSISTENCE,
                                                  SKEW_TICKS)
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.path_intake import PreparedPath
from mpc_follower.nodes.path_publisher import PATH_QOS

TICK_NS = 50_000_000      # 20 Hz
SKEW = 'off the node clock'


class Log:
    """A logger that keeps (level, text) of every call."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def _keep(self, level: str) -> Any:
        return lambda text, **_: self.lines.append((level, text))

    def __getattr__(self, level: str) -> Any:
        return self._keep(level)

    def count(self, text: str) -> int:
        return sum(text in line for _, line in self.lines)


def odometry(stamp_ns: int) -> OdometryReading:
    return OdometryReading(pose=np.zeros(3), frame_id='odom', stamp_ns=stamp_ns,
                           twist=(0.0, 0.0))


def run_ticks(inputs: ControllerInputs, ticks: int, received: Any, stamp: Any,
              late: Any = lambda k: 0) -> None:
    """Tick ``ticks`` times at 20 Hz: odometry in at ``received(k)``, the tick ``late(k)`` on."""
    cfg = MpcConfig()
    for k in range(1, ticks + 1):
        t = 10_000_000_000 + k * TICK_NS
        inputs.on_odom(odometry(stamp(t)), Time(nanoseconds=received(t)))
        inputs.control_input(Time(nanoseconds=t + late(k)), (0.0, 0.0), cfg)


def test_a_late_tick_does_not_warn_of_a_clock_skew_and_a_skew_does():
    log = Log()
    inputs = ControllerInputs(PathFollower(MpcConfig()), NodeSettings(), log)
    # Odometry stamped when it arrives; every 10th tick runs 0.133 s late (a busy machine),
    # and one tick a whole second late: its stamp is old at the tick, and no skew.
    run_ticks(inputs, 200, received=lambda t: t, stamp=lambda t: t,
              late=lambda k: 1_000_000_000 if k == 100 else 133_000_000 if k % 10 == 0 else 0)
    assert log.count(SKEW) == 0, log.lines
    # Odometry that arrives late over and over (received at the tick, stamped 0.3 s earlier):
    # that is a skew (or use_sim_time on one side), and it is said once it has persisted.
    ticks = int(SKEW_PERSISTENCE * 1e9 / TICK_NS) + SKEW_TICKS
    run_ticks(inputs, ticks, received=lambda t: t, stamp=lambda t: t - 300_000_000)
    assert log.count(SKEW) >= 1, log.lines     # (this logger does not throttle)
    first = log.lines[0][1]
    assert 'odometry stamps have been 0.300 s or more off the node clock (older' in first
    assert f'for {SKEW_PERSISTENCE:.1f} s' in first, log.lines
    # A stamp from the future (the other side's clock ahead) as well.
    log.lines.clear()
    run_ticks(inputs, 2 * ticks, received=lambda t: t, stamp=lambda t: t + 500_000_000)
    assert log.count(SKEW) >= 1 and '(newer than their reception)' in log.lines[-1][1]


def test_a_skew_shorter_than_the_persistence_is_not_warned():
    log = Log()
    inputs = ControllerInputs(PathFollower(MpcConfig()), NodeSettings(), log)
    # Bursts of old stamps, each shorter than SKEW_PERSISTENCE, between good ones.
    burst = int(SKEW_PERSISTENCE * 1e9 / TICK_NS) - 2
    for _ in range(5):
        run_ticks(inputs, burst, received=lambda t: t, stamp=lambda t: t - 300_000_000)
        run_ticks(inputs, 3, received=lambda t: t, stamp=lambda t: t)
    assert log.count(SKEW) == 0, log.lines


def prepared(points: np.ndarray, cfg: MpcConfig) -> PreparedPath:
    """Return the intake's result for a path in odom (a follower on it, if any poses)."""
    follower = None
    if points.shape[0]:
        follower = PathFollower(cfg)
        follower.set_path(points)
    return PreparedPath(points=points, frame_id='odom', follower=follower)


def test_the_same_path_after_the_goal_is_logged_once_and_an_empty_path_restarts_it():
    cfg = MpcConfig()
    log = Log()
    inputs = ControllerInputs(PathFollower(cfg), NodeSettings(), log)
    line = np.column_stack([np.linspace(0.0, 0.3, 7), np.zeros(7)])
    goal = np.array([0.3, 0.0, 0.0])
    assert inputs.take_path(prepared(line, cfg), cfg)
    # Republished while following: the same path, ignored in silence (progress is kept).
    assert not inputs.take_path(prepared(line, cfg), cfg)
    assert log.count('same path') == 0
    inputs.follower.compute(goal, last_command=(0.0, 0.0), now=0.0)
    assert inputs.follower.goal_reached
    # After the goal: ignored still (a publisher at a rate must not start the robot over),
    # and said once, with what to do.
    for _ in range(3):
        assert not inputs.take_path(prepared(line, cfg), cfg)
    assert log.count('the same path again after its goal was reached') == 1, log.lines
    assert 'path_publisher --ros-args -p empty:=true' in log.lines[-1][1]
    assert inputs.follower.goal_reached
    # The empty path clears it; the same path is then a new one, from its start.
    assert not inputs.take_path(prepared(np.zeros((0, 2)), cfg), cfg)
    assert inputs.current_path() == (None, None, None)
    assert inputs.take_path(prepared(line, cfg), cfg)
    assert not inputs.follower.goal_reached
    # Its goal again, the same path again: said once more (once per goal).
    inputs.follower.compute(goal, last_command=(0.0, 0.0), now=1.0)
    assert not inputs.take_path(prepared(line, cfg), cfg)
    assert log.count('the same path again after its goal was reached') == 2, log.lines


def test_path_publisher_publishes_an_empty_path(domain_id, node_processes):
    proc = node_processes.start('path_publisher', params={'empty': True, 'frame_id': 'map'})
    with TestNode(domain_id) as probe:
        paths = probe.subscribe(Path, 'path', PATH_QOS)
        assert probe.wait_for(lambda: len(paths) > 0, 60), proc.describe()
    assert paths.last.poses == [] and paths.last.header.frame_id == 'map'
    assert proc.stop() == 0, proc.describe()
    assert 'published an empty path in frame map' in proc.output(), proc.describe()
