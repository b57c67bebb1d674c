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
Wall-clock figures of the nodes, measured: what the tests no longer assert.

``python -m mpc_follower.tools.node_timing [--seconds S]`` starts the nodes as processes on
a free ROS_DOMAIN_ID (``tools.processes``) and prints, on the wall clock of this machine:

* ``sim``: the odometry rate at ``rate`` 50 Hz, and the real-time factor of ``/clock`` at
  ``real_time_factor`` 4;
* ``controller`` (wall time, no odometry, no path): the rate of its zero commands at
  ``controller_frequency`` 20 Hz, and the delay from SIGINT to the zero command that ends
  them.

The tests check the same behaviours on simulated time (rates per simulated second,
reactions in ticks), where a loaded machine changes nothing; these figures do depend on
the load, which is why they are measured here and not asserted anywhere.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from typing import Any

from mpc_follower.tools.processes import allocate_domain_id, localhost_dds, NodeProcess

WAIT = 30.0   # s: deadline of discovery and start-up


def _rate(times: list[float]) -> float:
    """Return messages per second of the receive times ``times``."""
    return (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0


class _Probe:
    """An rclpy node on its own context that records receive times of topics."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        localhost_dds(os.environ)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node('node_timing', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def record(self, msg_type: Any, topic: str) -> list[tuple[float, Any]]:
        """Subscribe ``topic``; return the list its (receive time, message) pairs go to."""
        got: list[tuple[float, Any]] = []
        self.node.create_subscription(msg_type, topic,
                                      lambda m: got.append((time.monotonic(), m)), 100)
        return got

    def spin(self, seconds: float) -> None:
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, done: Any, timeout: float = WAIT) -> bool:
        """Spin until ``done()`` or ``timeout`` s; return ``done()``."""
        end = time.monotonic() + timeout
        while not done() and time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)
        return bool(done())

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.node.destroy_node()
        self.context.shutdown()


def measure_sim(domain: int, log_dir: str, seconds: float) -> dict[str, float]:
    """Return the sim's odometry rate (Hz, wall) and its /clock real-time factor."""
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock

    out: dict[str, float] = {}
    probe = _Probe(domain)
    try:
        odom = probe.record(Odometry, 'odom')
        clock = probe.record(Clock, '/clock')
        with NodeProcess('sim', domain, params={'rate': 50.0}, log_dir=log_dir):
            assert probe.spin_until(lambda: len(odom) > 5), 'no odometry from the sim'
            odom.clear()
            probe.spin(seconds)
            out['sim odometry rate at rate 50 Hz (Hz)'] = _rate([t for t, _ in odom])
        with NodeProcess('sim', domain, params={'publish_clock': True, 'real_time_factor': 4.0},
                         log_dir=log_dir):
            assert probe.spin_until(lambda: len(clock) > 5), 'no /clock from the sim'
            clock.clear()
            probe.spin(seconds)
            sim = [m.clock.sec + m.clock.nanosec * 1e-9 for _, m in clock]
            wall = [t for t, _ in clock]
            out['sim real-time factor at real_time_factor 4'] = \
                (sim[-1] - sim[0]) / (wall[-1] - wall[0])
    finally:
        probe.close()
    return out


def measure_controller(domain: int, log_dir: str, seconds: float) -> dict[str, float]:
    """Return the controller's idle command rate (Hz, wall) and SIGINT -> zero delay (s)."""
    from geometry_msgs.msg import Twist

    out: dict[str, float] = {}
    probe = _Probe(domain)
    try:
        cmds = probe.record(Twist, 'cmd_vel')
        with NodeProcess('controller', domain, params={'controller_frequency': 20.0},
                         log_dir=log_dir) as proc:
            assert probe.spin_until(lambda: len(cmds) > 5), 'no cmd_vel from the controller'
            cmds.clear()
            probe.spin(seconds)
            out['controller idle command rate at 20 Hz (Hz)'] = _rate([t for t, _ in cmds])
            n = len(cmds)
            sent = time.monotonic()
            proc.send_signal(signal.SIGINT)
            probe.spin_until(lambda: proc.poll() is not None)
            probe.spin(0.2)     # what is still on its way
            out['controller SIGINT -> last zero command (s)'] = cmds[-1][0] - sent \
                if len(cmds) > n else float('nan')
    finally:
        probe.close()
    return out


def main(argv: list[str] | None = None) -> int:
    """Measure and print the wall-clock figures (exit code 0)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('--seconds', type=float, default=3.0,
                        help='length of each measurement window (s, wall clock)')
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix='node_timing_') as log_dir, \
            allocate_domain_id() as domain:
        figures = {**measure_sim(domain, log_dir, args.seconds),
                   **measure_controller(domain, log_dir, args.seconds)}
    for name, value in figures.items():
        print(f'{name:50s} {value:.3f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
