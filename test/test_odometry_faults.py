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
Non-finite odometry over DDS: the estimate is broken, the controller stops at once.

The probe plays the robot (``ProbeRobot``) and publishes odometry itself. ``odom_timeout`` is
long (5 s, 100 ticks), so a zero that comes within a few commands of the NaN is the NaN's
doing, not staleness; the order of events is asserted, not durations.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from stream_helpers import (controller_params, diagnostics_of, first_index, is_moving,
                            is_zero, LATCHED, ProbeRobot, WAIT)

from mpc_follower import conversions
from mpc_follower.core.paths import straight_line

ODOM_TIMEOUT = 5.0   # s: 100 ticks at 20 Hz


def test_nan_odometry_stops_at_the_next_tick_and_finite_odometry_resumes(
        domain_id, node_processes):
    """A NaN odometry: zero within a few commands, invalid_odometry; finite: moving again."""
    ctl = node_processes.start('controller', params=controller_params(
        use_sim_time=False, odom_timeout=ODOM_TIMEOUT))
    with TestNode(domain_id) as probe:
        robot = ProbeRobot(probe)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 50)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        assert probe.wait_for_subscribers(robot.odom_pub, timeout=WAIT), ctl.describe()
        path_pub.publish(conversions.array_to_path(straight_line(length=30.0), 'odom'))
        cmds = robot.cmds
        assert probe.wait_for(lambda: len(cmds) > 20 and all(
            is_moving(m) for m in cmds.messages[-5:]), WAIT), ctl.describe()

        # One NaN odometry message, then none: the zero is the NaN's, not staleness'.
        robot.mode = 'nan'
        assert probe.wait_for(lambda: robot.sent > 0 and robot.mode == 'nan', WAIT)
        sent = robot.sent
        probe.wait_for(lambda: robot.sent > sent, WAIT)
        robot.mode = 'silent'
        n_nan = len(cmds)
        assert probe.wait_for(lambda: first_index(cmds.messages, n_nan, is_zero) is not None,
                              WAIT), ctl.describe()
        i_zero = first_index(cmds.messages, n_nan, is_zero)
        print(f'[odometry] commands between the NaN odometry and the zero: {i_zero - n_nan}')
        assert i_zero - n_nan < 20    # staleness would take 100 ticks
        n_diag = len(diag)
        assert probe.wait_for(lambda: any(diagnostics_of(m)[2].get('status') ==
                                          'invalid_odometry' for m in diag.messages[n_diag:]),
                              WAIT)
        level, message, _ = next(diagnostics_of(m) for m in diag.messages[n_diag:]
                                 if diagnostics_of(m)[2].get('status') == 'invalid_odometry')
        assert level == 2 and 'non-finite' in message, message
        assert 'non-finite pose' in ctl.output()
        n = len(cmds)
        assert probe.wait_for(lambda: len(cmds) > n + 10, WAIT)
        assert all(is_zero(m) for m in cmds.messages[i_zero:])

        # More NaN keeps it stopped; finite odometry again: commands resume.
        robot.mode = 'nan'
        n = len(cmds)
        assert probe.wait_for(lambda: len(cmds) > n + 10, WAIT)
        assert all(is_zero(m) for m in cmds.messages[i_zero:])
        robot.mode = 'ok'
        n_ok = len(cmds)
        assert probe.wait_for(lambda: first_index(cmds.messages, n_ok, is_moving) is not None,
                              WAIT), ctl.describe()
        assert 'finite odometry again' in ctl.output()
        assert ctl.running(), ctl.describe()
