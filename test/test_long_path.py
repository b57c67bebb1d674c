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
Paths as a planner sends them, over DDS: a 100,000-pose path, and replans at 5 Hz.

Both run in lockstep on simulated time, with stamped commands: every tick has its command,
applied over its tick, however loaded the machine. The long path runs with the sim node,
which publishes ``/clock``; the replans with the probe as the robot and the clock
(``ProbeSim`` of test_controller_node.py), so that the replans keep pace with the robot.
What is asserted is in simulated time or in the order of events, never in wall-clock time.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from lockstep_helpers import lockstep_sim
from nav_msgs.msg import Path
import numpy as np
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from stream_helpers import (acceleration_violations, commands, controller_params,
                            diagnostics_of, first_index, is_moving, LATCHED, TICK, WAIT)
from test_controller_node import ProbeSim

from mpc_follower import conversions
from mpc_follower.core.paths import straight_line
from mpc_follower.pathcdr import path_array_to_cdr

POSES = 100_000
REPLAN_TICKS = 4          # a replan every fourth tick: 5 Hz of simulated time
REPLANS = 20
# The lockstep run is as fast as the machine: deep reader queues keep every message.
DEEP_QOS = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)


def sim_probe(domain_id: int) -> TestNode:
    """Return a probe on simulated time."""
    return TestNode(domain_id, parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])


def cdr_path(points: np.ndarray, frame_id: str, now) -> bytes:
    """Return the serialized Path of (M, 2) points (what a planner's rclcpp sends)."""
    poses = np.zeros((points.shape[0], 7))
    poses[:, :2] = points[:, :2]
    poses[:, 6] = 1.0
    sec, nanosec = divmod(now.nanoseconds, 1_000_000_000)
    return path_array_to_cdr(poses, frame_id, sec, nanosec)


def test_a_100000_pose_path_never_interrupts_the_commands(domain_id, node_processes):
    """
    While 100,000 poses arrive and are taken in, every tick has its command; then it moves.

    In lockstep (the sim holds /clock at each tick until its command came), so that the
    assertions hold on any machine: one command per tick, its stamps one period apart, from
    before the publication to after the swap; no stop once moving, the same path again
    included. How long the ticks wait meanwhile is wall-clock time: the benchmark measures
    it (``python -m mpc_follower.tools.intake_benchmark --sizes --node``, docs/controller.md).
    """
    node_processes.start('sim', params=lockstep_sim(
        (0.0, 0.0, 0.0), TICK, 1.0 / TICK, publish_tf=False, publish_scan=False))
    ctl = node_processes.start('controller', params=controller_params())
    with sim_probe(domain_id) as probe:
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', DEEP_QOS)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', DEEP_QOS)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        assert probe.wait_for(lambda: len(cmds) > 20, WAIT), ctl.describe()
        line = straight_line(length=0.02 * (POSES - 1), points=POSES)
        data = cdr_path(line, 'odom', probe.node.get_clock().now())
        n_pub = len(cmds)
        path_pub.publish(data)
        assert probe.wait_for(lambda: first_index(cmds.messages, n_pub, is_moving) is not None,
                              WAIT), ctl.describe()
        i_move = first_index(cmds.messages, n_pub, is_moving)
        # A little further, to see the stream after the swap too.
        assert probe.wait_for(lambda: len(cmds) > i_move + 20, WAIT)
        rows = commands(cmds)
        window = rows[n_pub - 1:i_move + 20]
        delay = rows[i_move, 0] - rows[n_pub - 1, 0]
        print(f'[long path] {POSES} poses: {i_move - n_pub} ticks between the publication and '
              f'the first moving command ({delay:.2f} s of sim time, lockstep)')
        np.testing.assert_allclose(np.diff(window[:, 0]), TICK, atol=1e-6)
        assert np.all(window[i_move - n_pub + 1:, 1] > 0.0), 'a stop after the first motion'
        assert probe.wait_for(lambda: diag.last is not None and
                              diagnostics_of(diag.last)[2].get('status') == 'ok', WAIT)
        assert abs(float(diagnostics_of(diag.last)[2]['path_length'])
                   - line[-1, 0]) < 1.0

        # The same path again (a new stamp): not a new run, no interruption either.
        n_again = len(cmds)
        path_pub.publish(cdr_path(line, 'odom', probe.node.get_clock().now()))
        assert probe.wait_for(lambda: len(cmds) > n_again + 40, WAIT)
        again = commands(cmds)[n_again - 1:]
        assert np.all(again[:, 1] > 0.0), 'the same path again stopped the robot'
        np.testing.assert_allclose(np.diff(again[:, 0]), TICK, atol=1e-6)
        assert not acceleration_violations(commands(cmds)[n_pub:])
        assert ctl.output().count('following a new path of 100000 poses') == 1


def test_replans_at_5_hz_neither_stop_nor_jump_back(domain_id, node_processes):
    """
    The remaining path and a shifted replan re-sent at 5 Hz: no zero, bounded, onwards.

    The probe plays the robot and owns the clock (``ProbeSim``, lockstep with the
    controller): a replan every fourth step, 5 Hz of simulated time, from the robot's pose
    at that step. The run goes as fast as the slower of the two, so a starved probe cannot
    fall behind the robot (with the sim node in lockstep, beside two hogs, the robot once
    reached the line's end before the probe had replanned 20 times).
    """
    ctl = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        line = straight_line(length=12.0, points=1201)
        path_pub.publish(conversions.array_to_path(line, 'odom'))
        assert probe.wait_for(lambda: any(is_moving(m) for m in sim.cmds.messages), WAIT), \
            ctl.describe()
        i_move = first_index(sim.cmds.messages, 0, is_moving)
        replans, steps = [0], [0]

        def replan(t_ns: int) -> None:
            steps[0] += 1
            if steps[0] % REPLAN_TICKS or replans[0] >= REPLANS:
                return
            ahead = line[line[:, 0] >= sim.pose[0]]
            shifted = ahead.copy()
            if replans[0] % 2:   # every other one a planner's slightly different answer
                shifted[:, 1] += 0.02
            path_pub.publish(conversions.array_to_path(shifted, 'odom'))
            replans[0] += 1

        sim.on_step = replan
        # Twenty replans, then two seconds on the last one (the robot still short of the end).
        assert probe.wait_for(lambda: replans[0] >= REPLANS, WAIT), ctl.describe()
        assert sim.wait_sim(2.0), ctl.describe()
        sim.on_step = None
        t_end = sim.now
    rows = commands(sim.cmds)[i_move:]
    rows = rows[rows[:, 0] <= t_end]
    xs = np.array([pose[0] for pose in sim.poses])
    print(f'[replan] {replans[0]} replans; speed {rows[-40:, 1].mean():.3f} m/s, '
          f'x {xs[-1]:.2f} m at {t_end:.2f} s, {sim.timeouts} hold timeouts')
    assert xs[-1] < line[-1, 0] - 1.0, 'at the end of the line: the replans were not tested'
    assert np.all(rows[:, 1] > 0.0), 'a stop between replans'
    bad = acceleration_violations(rows)
    assert not bad, bad[:5]
    assert np.all(np.diff(xs) > -1e-3), 'the robot went back'
    assert xs[-1] > 2.0
