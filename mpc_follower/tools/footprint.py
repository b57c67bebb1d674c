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
CPU footprint of the controller process against the rclpy floor, measured from ``/proc``.

``footprint`` (console script) runs, for each configuration, the sim, a path publisher and a
sink subscribed to every output, once with the real ``controller`` and once with a **floor
node**: a node with the controller's typed subscriptions (odometry, path, and ``/tf`` when TF
traffic is part of the configuration) and its publications at the same rates (``cmd_vel``, the
two predicted paths of ``horizon + 1`` poses, ``/diagnostics``) on the default executor,
doing no work. The ratio of the two CPU figures is what the controller costs beyond what any
rclpy node with its interface costs.

CPU is ``utime + stime`` of the process (``/proc/<pid>/stat``) over a window after a warm-up,
as a percentage of one core. Both runs of a configuration run back to back, on the same
private ``ROS_DOMAIN_ID``.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, field
import math
import os
import sys
import tempfile
import time
from typing import Any, Iterator, Sequence

from mpc_follower.tools.processes import allocate_domain_id, localhost_dds, NodeProcess

CLK_TCK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100


@dataclass(frozen=True)
class Configuration:
    """One measured set-up: controller parameters and what the rest of the graph sends."""

    name: str
    controller: dict[str, Any] = field(default_factory=dict)
    path_poses: int = 0          # > 0: a straight path of this many poses instead of the shape
    republish_period: float = 0.0   # s: the path publisher sends the path again this often
    tf_rate: float = 0.0         # transforms a second on /tf (0: no TF traffic)


CONFIGURATIONS = (
    Configuration('defaults'),
    Configuration('predictions off', {'publish_predictions': False}),
    Configuration('50 Hz', {'controller_frequency': 50.0}),
    Configuration('N = 50', {'horizon': 50}),
    Configuration('same 4,000-pose path every 1 s', path_poses=4000, republish_period=1.0),
    Configuration('/tf 200 transforms/s, path in map', tf_rate=200.0),
)


def process_cpu_seconds(pid: int) -> float:
    """Return the CPU time (user + system, s) that process ``pid`` has used so far."""
    with open(f'/proc/{pid}/stat', 'rb') as f:
        stat = f.read().decode()
    fields = stat[stat.rindex(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


# --------------------------------------------------------------------------- the floor node


def run_floor_node(argv: Sequence[str]) -> int:
    """Run the floor node: the controller's interface, no work, until SIGINT/SIGTERM."""
    import numpy as np
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node

    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry, Path
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data,
                           QoSProfile, ReliabilityPolicy)

    from mpc_follower import conversions

    rclpy.init(args=list(argv))
    node = Node('footprint_floor')
    frequency = float(node.declare_parameter('controller_frequency', 20.0).value)
    horizon = int(node.declare_parameter('horizon', 20).value)
    predictions = bool(node.declare_parameter('publish_predictions', True).value)
    tf = bool(node.declare_parameter('subscribe_tf', False).value)
    # The controller's interface, QoS for QoS (nodes/controller.py).
    cmd = node.create_publisher(Twist, 'cmd_vel', 10)
    latest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
    predicted = node.create_publisher(Path, '~/predicted_path', latest)
    reference = node.create_publisher(Path, '~/reference_path', latest)
    diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
    node.create_subscription(Odometry, 'odom', lambda msg: None, qos_profile_sensor_data)
    node.create_subscription(Path, 'path', lambda msg: None, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    if tf:   # the controller's TF subscriptions (nodes/tf_listener.py)
        from mpc_follower.nodes.tf_listener import TF_QOS, TF_STATIC_QOS, TFMessage
        node.create_subscription(TFMessage, '/tf', lambda msg: None, TF_QOS)
        node.create_subscription(TFMessage, '/tf_static', lambda msg: None, TF_STATIC_QOS)
    plan = np.zeros((horizon + 1, 3))
    every = max(1, round(frequency * 0.1))   # /diagnostics at 10 Hz, as the controller
    ticks = [0]

    def tick() -> None:
        now = node.get_clock().now()
        cmd.publish(conversions.cmd_to_twist(0.0, 0.0))
        if predictions:
            predicted.publish(conversions.array_to_path(plan, 'odom', now))
            reference.publish(conversions.array_to_path(plan, 'odom', now))
        ticks[0] += 1
        if ticks[0] % every == 1 % every:
            diagnostics.publish(conversions.diagnostic_array(
                0, 'footprint_floor', 'floor', {'status': 'ok', 'solve_time': 0.0}, now))

    node.create_timer(1.0 / frequency, tick)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --------------------------------------------------------------------------- the harness


class Sink:
    """An in-process node subscribed to every output of the measured node (counts only)."""

    def __init__(self, domain_id: int, subject: str) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Path

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('footprint_sink', context=self.context)
        self.counts = {'cmd_vel': 0, 'predicted_path': 0, 'reference_path': 0,
                       'diagnostics': 0}

        def counter(key: str) -> Any:
            def count(msg: Any) -> None:
                self.counts[key] += 1
            return count

        self.node.create_subscription(Twist, 'cmd_vel', counter('cmd_vel'), 10)
        for topic in ('predicted_path', 'reference_path'):
            self.node.create_subscription(Path, f'/{subject}/{topic}', counter(topic), 1)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      counter('diagnostics'), 10)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_for(self, seconds: float) -> None:
        """Process messages for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def wait_for_commands(self, count: int, timeout: float) -> bool:
        """Spin until ``count`` more commands arrived or ``timeout`` s passed."""
        target = self.counts['cmd_vel'] + count
        deadline = time.monotonic() + timeout
        while self.counts['cmd_vel'] < target and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return self.counts['cmd_vel'] >= target

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


@contextlib.contextmanager
def _graph(domain_id: int, log_dir: str, config: Configuration,
           floor: bool) -> Iterator[tuple[NodeProcess, Sink]]:
    """Start sim, path publisher and the subject (controller or floor); yield the subject."""
    procs: list[NodeProcess] = []
    sink: Sink | None = None
    try:
        procs.append(NodeProcess('sim', domain_id, params={'rate': 50.0, 'publish_tf': False},
                                 log_dir=log_dir).start())
        if config.path_poses:
            shape = {'shape': 'straight_line',
                     'shape_params': f'{{length: {0.02 * config.path_poses}, '
                                     f'points: {config.path_poses}}}'}
        else:
            shape = {'shape': 'figure_eight', 'shape_params': '{laps: 3.0, points: 2400}'}
        tf = {'frame_id': 'map', 'publish_map_to_odom': True, 'tf_rate': config.tf_rate,
              'map_to_odom': [0.5, -0.2, 0.1]} if config.tf_rate > 0.0 else {}
        procs.append(NodeProcess('path_publisher', domain_id, params={
            **shape, **tf, 'republish_period': config.republish_period},
            log_dir=log_dir).start())
        if floor:
            keys = ('controller_frequency', 'horizon', 'publish_predictions')
            subject = NodeProcess(sys.executable, domain_id,
                                  args=['-m', 'mpc_follower.tools.footprint', '--floor-node'],
                                  params={**{k: v for k, v in config.controller.items()
                                             if k in keys},
                                          'subscribe_tf': config.tf_rate > 0.0},
                                  log_dir=log_dir, name='floor').start()
            name = 'footprint_floor'
        else:
            subject = NodeProcess('controller', domain_id, params=dict(config.controller),
                                  log_dir=log_dir).start()
            name = 'mpc_follower'
        procs.append(subject)
        sink = Sink(domain_id, name)
        yield subject, sink
    finally:
        if sink is not None:
            sink.close()
        for proc in reversed(procs):
            proc.stop()


def measure(config: Configuration, floor: bool, domain_id: int, log_dir: str,
            warmup: float, window: float) -> float:
    """Return the CPU use (% of one core) of the subject of ``config``."""
    with _graph(domain_id, log_dir, config, floor) as (subject, sink):
        if not sink.wait_for_commands(20, timeout=60.0):
            raise RuntimeError(f'{subject.name}: no commands within 60 s:\n{subject.tail()}')
        sink.spin_for(warmup)
        c0, t0 = process_cpu_seconds(subject.pid), time.monotonic()
        sink.spin_for(window)
        c1, t1 = process_cpu_seconds(subject.pid), time.monotonic()
        if subject.poll() is not None:
            raise RuntimeError(f'{subject.name} ended:\n{subject.tail()}')
        return 100.0 * (c1 - c0) / (t1 - t0)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every configuration (or those named) and print the table."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == '--floor-node':
        return run_floor_node(argv[1:])
    parser = argparse.ArgumentParser(prog='footprint', description=__doc__.split('\n\n')[0])
    parser.add_argument('--window', type=float, default=20.0,
                        help='measured seconds per run (default 20)')
    parser.add_argument('--warmup', type=float, default=3.0,
                        help='seconds before measuring (default 3)')
    parser.add_argument('--only', nargs='*', default=None, metavar='NAME',
                        help='configurations to run (default: all): '
                             + ', '.join(repr(c.name) for c in CONFIGURATIONS))
    opts = parser.parse_args(argv)
    localhost_dds(os.environ)
    configs = [c for c in CONFIGURATIONS if opts.only is None or c.name in opts.only]
    print(f'CPU of one core, {opts.window:g} s windows after {opts.warmup:g} s; '
          f'load average at start {os.getloadavg()[0]:.2f}')
    print('| configuration | controller % | floor % | controller / floor |')
    print('|---|---:|---:|---:|')
    with tempfile.TemporaryDirectory(prefix='mpc_follower_footprint_') as log_dir, \
            allocate_domain_id() as domain_id:
        for config in configs:
            floor = measure(config, True, domain_id, log_dir, opts.warmup, opts.window)
            ctl = measure(config, False, domain_id, log_dir, opts.warmup, opts.window)
            ratio = ctl / floor if floor > 0 else math.inf
            print(f'| {config.name} | {ctl:.2f} | {floor:.2f} | {ratio:.2f}x |', flush=True)
    print(f'load average at end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
