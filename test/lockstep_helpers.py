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
A closed loop over DDS in lockstep: ``sim`` + ``controller`` + ``path_publisher``, recorded.

As in test_controller_closed_loop.py: the sim publishes ``/clock`` and holds it at every
controller tick until the command stamped for that tick has come (``lockstep``, stamped
``cmd_vel`` both ways), every other node runs on ``use_sim_time``, and a probe records
odometry, the commands and the controller's diagnostics (deep queues) until the controller
reports ``goal_reached`` and DDS has delivered everything up to then.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import NDArray
from ros_helpers import TestNode

from mpc_follower import conversions
from mpc_follower.nodes.path_publisher import PATH_QOS

WAIT = 60.0               # s, deadline of every wait (generous: the machine may be loaded)
LOCKSTEP_TIMEOUT = 10.0   # s of wall time: only a stuck process waits that long


def stamp_s(msg: Any) -> float:
    """Return a stamped message's header stamp in seconds."""
    return conversions.time_msg_to_seconds(msg.header.stamp)


def status_of(msg: DiagnosticArray) -> str:
    """Return the controller's ``status`` value of a DiagnosticArray."""
    return conversions.diagnostic_status_values(msg.status[0]).get('status', '')


def lockstep_sim(start: tuple[float, float, float], dt: float, rate: float,
                 **values: Any) -> dict[str, Any]:
    """Return the sim's parameters of a lockstep run from ``start`` with ticks of ``dt`` s."""
    x0, y0, yaw0 = start
    return {'initial_x': x0, 'initial_y': y0, 'initial_yaw': yaw0, 'rate': rate,
            'publish_clock': True, 'cmd_vel_stamped': True, 'lockstep': True,
            'lockstep_period': dt, 'lockstep_timeout': LOCKSTEP_TIMEOUT,
            'clock_period': dt, **values}


@dataclass
class LockstepRun:
    """What the probe recorded of one run, up to (and a little past) the goal."""

    path: NDArray[np.float64]        # the path as received, conversions.path_to_array
    t: NDArray[np.float64]           # (K,) odometry stamps (s, simulated time)
    poses: NDArray[np.float64]       # (K, 3)
    twists: NDArray[np.float64]      # (K, 2)
    cmd_t: NDArray[np.float64]       # (C,) command stamps (s)
    cmds: NDArray[np.float64]        # (C, 2)
    statuses: list[tuple[float, str]]   # (stamp s, status) of every diagnostics message
    t_goal: float | None             # s: the first diagnostics with goal_reached; None: never
    sim_output: str
    last_diagnostics: dict[str, str] = field(default_factory=dict)   # the last one's values
    controller_output: str = ''

    @property
    def t_start(self) -> float:
        """Return the stamp of the first non-zero command (s): the run's start."""
        moving = np.nonzero(np.any(self.cmds != 0.0, axis=1))[0]
        assert moving.size, 'the controller never commanded a motion'
        return float(self.cmd_t[moving[0]])

    def settled(self, settle_time: float) -> NDArray[np.bool_]:
        """Return which odometry samples are ``settle_time`` s after the start, to the goal."""
        end = self.t_goal if self.t_goal is not None else np.inf
        return (self.t >= self.t_start + settle_time) & (self.t <= end)


def run_lockstep(domain_id: int, node_processes: Any, *, start: tuple[float, float, float],
                 dt: float, controller: Mapping[str, Any], path: Mapping[str, Any],
                 sim: Mapping[str, Any] | None = None, budget: float = 120.0,
                 sim_rate: float = 20.0, duration: float | None = None) -> LockstepRun:
    """
    Run the three nodes in lockstep until the goal; return what the probe recorded.

    ``budget``: s of wall time for the run. ``duration``: s of simulated time from the first
    motion after which a run that has not reached the goal ends too (``t_goal`` None); None:
    the goal is a must.
    """
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom', 10_000)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 10_000)
        received = probe.subscribe(Path, 'path', PATH_QOS)
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        # The sim and the controller start together (their start-ups overlap).
        sim_proc = node_processes.start('sim', params=lockstep_sim(start, dt, sim_rate,
                                                                   **(sim or {})))
        procs = [sim_proc, node_processes.start('controller', params={
            **controller, 'use_sim_time': True, 'enable_stamped_cmd_vel': True})]
        assert probe.wait_for(lambda: len(odom) > 0, WAIT), node_processes.describe()
        assert probe.wait_for_publishers(cmds, timeout=WAIT), node_processes.describe()
        assert probe.wait_for_publishers(diag, timeout=WAIT), node_processes.describe()
        procs.append(node_processes.start('path_publisher', params=dict(path)))
        assert probe.wait_for(lambda: received.last is not None, WAIT), \
            node_processes.describe()
        points, _ = conversions.path_to_array(received.last)

        # ``duration`` counts from the first motion: until the path reaches the controller
        # (the path_publisher's start-up, seconds of wall time beside CPU hogs) the sim runs
        # on the controller's zeros as fast as it answers them (once: 100 s of sim time).
        first_move = {'seen': 0, 't': None}

        def t_moving() -> float | None:
            messages = cmds.messages
            while first_move['t'] is None and first_move['seen'] < len(messages):
                msg = messages[first_move['seen']]
                first_move['seen'] += 1
                if msg.twist.linear.x != 0.0 or msg.twist.angular.z != 0.0:
                    first_move['t'] = stamp_s(msg)
            return first_move['t']

        def goal() -> bool:
            return diag.last is not None and status_of(diag.last) == 'goal_reached'

        def over() -> bool:
            if duration is None:
                return False
            t0 = t_moving()
            return t0 is not None and stamp_s(odom.last) > t0 + duration

        ended = probe.wait_for(lambda: goal() or over() or
                               not all(p.running() for p in procs), budget)
        assert ended and (goal() or over()), \
            f'goal not reached\n{node_processes.describe()}'
        t_goal = next((stamp_s(m) for m in diag.messages if status_of(m) == 'goal_reached'),
                      None)
        t_end = t_goal if t_goal is not None else stamp_s(odom.last)
        # A second of simulated time past the goal (or the end), from every queue.
        assert probe.wait_for(lambda: stamp_s(odom.last) >= t_end + 1.0 and
                              stamp_s(cmds.last) >= t_end + 1.0 and
                              stamp_s(diag.last) >= t_end + 1.0, WAIT), \
            node_processes.describe()
        odom_msgs, cmd_msgs = list(odom.messages), list(cmds.messages)
        statuses = [(stamp_s(m), status_of(m)) for m in diag.messages]
        last_diagnostics = conversions.diagnostic_status_values(diag.last.status[0])
    assert sim_proc.stop() == 0, sim_proc.describe()
    return LockstepRun(
        path=points,
        t=np.array([stamp_s(m) for m in odom_msgs]),
        poses=np.array([conversions.odometry_to_pose(m) for m in odom_msgs]),
        twists=np.array([conversions.odometry_to_twist(m) for m in odom_msgs]),
        cmd_t=np.array([stamp_s(m) for m in cmd_msgs]),
        cmds=np.array([conversions.twist_to_cmd(m) for m in cmd_msgs]),
        statuses=statuses, t_goal=t_goal, sim_output=sim_proc.output(),
        last_diagnostics=last_diagnostics, controller_output=procs[1].output())
