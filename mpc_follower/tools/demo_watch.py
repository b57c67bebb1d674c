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
How ``demo`` watches a run: a monitor node, the waits, the progress lines, the outcome.

``Monitor`` is an rclpy node in the demo's own process (its own context, no signal
handlers) that reads the controller's status from ``/diagnostics``, asks the graph who
subscribes what and sets the sim's obstacles. ``wait_until`` waits (wall clock, bounded by
``STARTUP_TIMEOUT``) for a condition of the start-up; ``follow`` watches the run until the
goal, the timeout or a stop and returns the exit code; both end early when a child exits
(``DemoError``) or a signal came (``Interrupted``).

``follow`` also ends the run, with the controller's reason, when waiting cannot change its
status (``stuck_reason``): a refused path (the demo publishes it once), or one of
``STUCK_STATUSES`` held for ``STUCK_TIME`` of simulated time (nothing in a demo's graph
changes a TF tree, a sensor or a configuration by itself). Its timeouts are in simulated
time; the wall clock only guards against a clock that stops (``STALL_TIMEOUT``), so a busy
machine, on which the sim slows its clock down to keep the controller in step (the sim's
``command_pacing``), makes a run slower, never a failure; the progress lines then say how
fast the simulated clock runs.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from typing import Any, Callable, Mapping, Optional, Sequence

from mpc_follower import graph
from mpc_follower.tools import processes
from mpc_follower.tools.demo_graph import DemoError
from mpc_follower.tools.processes import NodeProcess

PROGRESS_PERIOD = 3.0        # s (wall) between progress lines
STARTUP_TIMEOUT = 60.0       # s (wall) for the nodes to discover each other
GOAL_LINGER = 0.5            # s (wall) recorded after the goal is reached
STALL_TIMEOUT = 30.0         # s (wall) without the controller's diagnostics advancing
STUCK_TIME = 10.0            # s (sim) of a status in STUCK_STATUSES that ends the run
# Statuses of the controller that only a change of the graph (TF, sensor, configuration)
# ends; 'blocked' is not among them (the obstacle scenario takes the obstacle away).
STUCK_STATUSES = ('tf_error', 'scan_error', 'invalid_scan', 'invalid_odometry', 'invalid_pose',
                  'solver_failed', 'controller_error')
SLOW_CLOCK = 0.5             # simulated clock below this share of the factor asked: said
EXIT_OK, EXIT_ERROR, EXIT_TIMEOUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class Interrupted(Exception):
    """SIGINT or SIGTERM arrived during the run."""


class Monitor:
    """An in-process rclpy node (own context, no signal handlers) watching the run."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        from diagnostic_msgs.msg import DiagnosticArray

        # DDS stays on this machine (read by the middleware when the context starts).
        processes.localhost_dds(os.environ)
        self._context = Context()
        rclpy.init(context=self._context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('demo_monitor', context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        self.values: dict[str, str] = {}
        self.message = ''       # the controller's diagnostic message
        self.sim_time: Optional[float] = None
        self.goal_reached = False
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics, 10)

    def _on_diagnostics(self, msg: Any) -> None:
        from mpc_follower.conversions import diagnostic_status_values, time_msg_to_seconds
        for status in msg.status:
            values = diagnostic_status_values(status)
            if 'status' in values and 'progress' in values:
                self.values = values
                self.message = status.message
                self.sim_time = time_msg_to_seconds(msg.header.stamp)
                self.goal_reached = self.goal_reached or values['status'] == 'goal_reached'

    def spin(self, seconds: float) -> None:
        """Process callbacks for about ``seconds`` (wall)."""
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0.0:
                return
            self._executor.spin_once(timeout_sec=min(left, 0.05))

    def set_sim_obstacles(self, obstacles: str, timeout: float = 10.0) -> str:
        """Set the sim's ``obstacles`` parameter; return '' or why it did not work."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        client = self.node.create_client(SetParameters,
                                         f'/{graph.SIM.name}/set_parameters')
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                return 'no set_parameters service'
            request = SetParameters.Request(
                parameters=[Parameter('obstacles', value=obstacles).to_parameter_msg()])
            future = client.call_async(request)
            deadline = time.monotonic() + timeout
            while not future.done() and time.monotonic() < deadline:
                self._executor.spin_once(timeout_sec=0.05)
            if not future.done():
                return 'no answer'
            result = future.result().results[0]
            return '' if result.successful else result.reason
        finally:
            self.node.destroy_client(client)

    def subscribed(self, topic: str, node_name: str) -> bool:
        """Return whether node ``node_name`` subscribes ``topic``."""
        return any(info.node_name == node_name
                   for info in self.node.get_subscriptions_info_by_topic(topic))

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        self._executor.shutdown()
        self.node.destroy_node()
        with contextlib.suppress(Exception):
            self._context.try_shutdown()


def progress_line(values: Mapping[str, str], sim_time: Optional[float],
                  t_path: Optional[float]) -> str:
    """Return one progress line from the controller's diagnostic values."""
    def num(key: str) -> float:
        try:
            return float(values.get(key, 'nan'))
        except ValueError:
            return math.nan

    if not values:
        return "waiting for the controller's diagnostics"
    progress, length, cte = num('progress'), num('path_length'), num('cross_track_error')
    since = (sim_time - t_path) if sim_time is not None and t_path is not None else None
    parts = [f'sim time {sim_time:7.1f} s' if sim_time is not None else 'sim time -']
    if since is not None:
        parts.append(f'({since:6.1f} s on the path)')
    if math.isfinite(progress) and math.isfinite(length) and length > 0.0:
        parts.append(f'progress {progress:6.2f} / {length:.2f} m '
                     f'({100 * progress / length:3.0f}%)')
    if math.isfinite(cte):
        parts.append(f'cross-track {100 * cte:6.2f} cm')
    parts.append(f'status {values.get("status", "-")}')
    return '  '.join(parts)


def stuck_reason(values: Mapping[str, str]) -> str:
    """Return why the controller cannot go on by waiting, at once ('' if it might)."""
    if values.get('path_error'):
        return f"path refused: {values['path_error']}"
    return ''


def check_children(children: Sequence[NodeProcess]) -> None:
    """Raise ``DemoError`` with the tail of its log if a child has exited."""
    for child in children:
        code = child.poll()
        if code is not None:
            raise DemoError(f'{child.name} exited with code {code}:\n{child.tail()}')


def wait_until(condition: Callable[[], bool], monitor: Monitor,
               children: Sequence[NodeProcess], stop: Callable[[], bool], what: str) -> None:
    """Spin ``monitor`` until ``condition()``; ``DemoError`` after ``STARTUP_TIMEOUT``."""
    deadline = time.monotonic() + STARTUP_TIMEOUT
    while not condition():
        if stop():
            raise Interrupted()
        check_children(children)
        if time.monotonic() > deadline:
            raise DemoError(f'timed out after {STARTUP_TIMEOUT:g} s waiting for {what}')
        monitor.spin(0.1)


def follow(monitor: Monitor, children: Sequence[NodeProcess], stop: Callable[[], bool],
           sim_timeout: float, rtf: float, log: Callable[[str], None],
           clear_after_blocked: Optional[float] = None) -> int:
    """
    Watch the run until the goal, the timeout, a stuck status or a stop; return the exit code.

    The timeout is ``sim_timeout`` s of simulated time on the path (or before the controller
    ever follows it). With ``clear_after_blocked``: once the controller has been ``blocked``
    that long (sim time), the sim's obstacles are taken away (its ``obstacles`` parameter set
    to '[]').
    """
    t_start: Optional[float] = None
    t_path: Optional[float] = None
    t_blocked: Optional[float] = None
    stuck: tuple[str, float] = ('', math.nan)     # a STUCK_STATUSES status and since when
    clock = _ClockRate(rtf, log)
    next_line = time.monotonic() + PROGRESS_PERIOD
    while True:
        monitor.spin(0.1)
        if stop():
            raise Interrupted()
        check_children(children)
        values, now = monitor.values, monitor.sim_time
        clock.seen(now)
        if clock.stalled():
            log(f"demo: error: the controller's diagnostics have not advanced for "
                f'{STALL_TIMEOUT:g} s (wall): the simulated clock or the controller stopped')
            return EXIT_ERROR
        if now is None:
            continue
        t_start = now if t_start is None else t_start
        status = values.get('status', '')
        reason = stuck_reason(values)
        if status in STUCK_STATUSES:
            stuck = stuck if stuck[0] == status else (status, now)
            if now - stuck[1] >= STUCK_TIME:
                reason = f'status {status} for {now - stuck[1]:.1f} s: {monitor.message}'
        else:
            stuck = ('', math.nan)
        if reason:
            log(progress_line(values, now, t_path))
            log(f'demo: error: the controller cannot go on, and waiting will not change it: '
                f'{reason}')
            return EXIT_ERROR
        if t_path is None and status in ('ok', 'fallback'):
            t_path = now
            log(f'demo: following the path from sim time {now:.1f} s')
        if clear_after_blocked is not None and now is not None and \
                values.get('status') == 'blocked':
            if t_blocked is None:
                t_blocked = now
                log(f'demo: blocked at sim time {now:.1f} s, clearance '
                    f"{values.get('clearance', '-')} m")
            elif now - t_blocked >= clear_after_blocked:
                reason = monitor.set_sim_obstacles('[]')
                log(f'demo: took the obstacles away at sim time {now:.1f} s'
                    + (f' (refused: {reason})' if reason else ''))
                clear_after_blocked = None
        if monitor.goal_reached:
            log(progress_line(values, now, t_path))
            log('demo: goal reached')
            monitor.spin(GOAL_LINGER)
            return EXIT_OK
        if time.monotonic() >= next_line:
            next_line += PROGRESS_PERIOD
            log(progress_line(values, now, t_path) + clock.report(now))
        if now - (t_path if t_path is not None else t_start) > sim_timeout:
            log(f'demo: timeout: goal not reached after {sim_timeout:g} s of simulated time'
                + (' on the path' if t_path is not None else
                   ' (the controller never followed the path)'))
            return EXIT_TIMEOUT


class _ClockRate:
    """How fast the simulated clock runs against the wall (said when slower than asked)."""

    def __init__(self, rtf: float, log: Callable[[str], None]) -> None:
        self._rtf = rtf
        self._log = log
        self._last: Optional[tuple[float, float]] = None    # (sim time, wall) at a report
        self._advanced = time.monotonic()                   # wall when sim time last moved
        self._sim: Optional[float] = None
        self._told = False

    def seen(self, sim_time: Optional[float]) -> None:
        """Take the latest simulated time seen in (None: none yet)."""
        if sim_time is not None and sim_time != self._sim:
            self._sim, self._advanced = sim_time, time.monotonic()

    def stalled(self) -> bool:
        """Return whether simulated time has not moved for ``STALL_TIMEOUT`` s of wall time."""
        return time.monotonic() - self._advanced > STALL_TIMEOUT

    def report(self, sim_time: float) -> str:
        """Return the clock's rate since the last report, when slower than asked ('' else)."""
        wall = time.monotonic()
        last, self._last = self._last, (sim_time, wall)
        if last is None or wall <= last[1]:
            return ''
        rate = (sim_time - last[0]) / (wall - last[1])
        if rate >= SLOW_CLOCK * self._rtf:
            return ''
        if not self._told:
            self._told = True
            self._log(f'demo: the simulated clock runs at {rate:.2g}x real time, not '
                      f'{self._rtf:g}x: the machine is busy and the sim holds its clock while '
                      "the controller's commands are late (no robot's world runs ahead of its "
                      'controller); the run takes longer, its result is the same')
        return f'  clock {rate:.2g}x'
