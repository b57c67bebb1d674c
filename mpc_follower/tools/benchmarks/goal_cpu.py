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
The controller's CPU driven by ``follow_path`` goals against the same paths on the topic.

On a private ROS domain this starts ``sim`` (real time, publishing ``/clock``) and
``controller`` (simulated time, no obstacle check; ``--lifecycle``: ``lifecycle_controller``,
configured and activated first) once, then drives it through ``--windows`` windows per mode,
alternating (goal, topic, topic, goal, ...) so that a drift of the machine's load falls on
both. Each window gives the robot a new straight path of ``--length`` m from its pose, as a
FollowPath goal or on the ``path`` topic (reliable, transient local), lets ``--settle`` s of
simulated time pass, then measures the controller process's CPU (user + system seconds of
all its threads, ``tools/footprint.process_cpu_seconds``) over ``--window`` s of simulated
time (odometry stamps). The figure is CPU seconds per simulated second (1.0: one core).
Prints the median and the 99th percentile of each mode, and the ratio of the medians.

    python -m mpc_follower.tools.benchmarks.goal_cpu                 # 10 windows a mode
    python -m mpc_follower.tools.benchmarks.goal_cpu --windows 20 --lifecycle
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time
from typing import Any, Sequence

import numpy as np

from mpc_follower.tools.footprint import process_cpu_seconds

GOAL, TOPIC = 'goal', 'topic'
WAIT = 60.0   # s of wall time: the longest wait for the graph or for simulated time


def order(windows: int) -> list[str]:
    """Return the modes of the windows: goal, topic, topic, goal, goal, topic, ..."""
    pairs = [(GOAL, TOPIC) if k % 2 == 0 else (TOPIC, GOAL) for k in range(windows)]
    return [mode for pair in pairs for mode in pair]


def statistics(samples: Sequence[float]) -> str:
    """Return 'median / p99 (n)' of ``samples``."""
    a = np.asarray(samples, dtype=float)
    if a.size == 0:
        return 'no samples'
    return f'{np.median(a):.3f} / {np.percentile(a, 99):.3f} ({a.size})'


class Driver:
    """The benchmark's client: odometry, a path publisher, a FollowPath client."""

    def __init__(self, domain: int) -> None:
        import rclpy
        from nav_msgs.msg import Odometry, Path
        from rclpy.action import ActionClient
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

        from nav2_msgs.action import FollowPath

        from mpc_follower.tools.processes import localhost_dds

        localhost_dds(os.environ)
        self.FollowPath = FollowPath
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node('goal_cpu_benchmark', context=self.context)
        self.latest: Any = None
        self.node.create_subscription(Odometry, 'odom', self._on_odom, 10)
        self.path_pub = self.node.create_publisher(Path, 'path', QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.client = ActionClient(self.node, FollowPath, 'follow_path')
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinner = threading.Thread(target=self.executor.spin, daemon=True)
        self._spinner.start()

    def _on_odom(self, msg: Any) -> None:
        self.latest = msg

    def wait(self, predicate: Any, what: str) -> None:
        """Wait (polling) until ``predicate()``; raise after ``WAIT`` s."""
        deadline = time.monotonic() + WAIT
        while not predicate():
            if time.monotonic() > deadline:
                raise RuntimeError(f'no {what} within {WAIT:g} s')
            time.sleep(0.02)

    def now(self) -> float:
        """Return the latest odometry stamp (s of simulated time)."""
        stamp = self.latest.header.stamp
        return stamp.sec + stamp.nanosec * 1e-9

    def wait_sim(self, seconds: float) -> None:
        """Wait until ``seconds`` of simulated time have passed."""
        until = self.now() + seconds
        self.wait(lambda: self.now() >= until, 'simulated time')

    def path(self, length: float) -> Any:
        """Return a straight Path of ``length`` m from the robot's pose, along its heading."""
        from mpc_follower import conversions
        x, y, yaw = conversions.odometry_to_pose(self.latest)
        s = np.linspace(0.0, length, int(round(length / 0.05)) + 1)
        points = np.column_stack([x + s * math.cos(yaw), y + s * math.sin(yaw)])
        return conversions.array_to_path(points, 'odom')

    def give(self, mode: str, length: float) -> None:
        """Give the controller a new path as ``mode`` (a goal, or on the topic)."""
        path = self.path(length)
        if mode == TOPIC:
            self.path_pub.publish(path)
            return
        future = self.client.send_goal_async(self.FollowPath.Goal(path=path))
        self.wait(future.done, 'goal response')
        if not future.result().accepted:
            raise RuntimeError('the goal was rejected')

    def close(self) -> None:
        """Stop spinning and destroy the client."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()


def activate(driver: Driver, name: str) -> None:
    """Configure and activate the lifecycle controller ``name`` (as the lifecycle manager)."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState

    client = driver.node.create_client(ChangeState, f'/{name}/change_state')
    driver.wait(client.service_is_ready, 'change_state service')
    for transition in (Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE):
        future = client.call_async(ChangeState.Request(transition=Transition(id=transition)))
        driver.wait(future.done, 'transition')
        if not future.result().success:
            raise RuntimeError(f'transition {transition} failed')


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the figures."""
    parser = argparse.ArgumentParser(prog='goal_cpu', description=__doc__.split('\n\n')[0])
    parser.add_argument('--windows', type=int, default=10, help='windows per mode')
    parser.add_argument('--window', type=float, default=5.0,
                        help='s of simulated time measured per window')
    parser.add_argument('--settle', type=float, default=1.0,
                        help='s of simulated time between a new path and its window')
    parser.add_argument('--length', type=float, default=6.0, help='m: each path')
    parser.add_argument('--lifecycle', action='store_true',
                        help='the lifecycle_controller, configured and activated')
    args = parser.parse_args(argv)

    from mpc_follower.tools.processes import allocate_domain_id, NodeProcess

    controller = 'lifecycle_controller' if args.lifecycle else 'controller'
    samples: dict[str, list[float]] = {GOAL: [], TOPIC: []}
    with allocate_domain_id() as domain:
        procs = [NodeProcess('sim', domain, params={'rate': 50.0, 'publish_clock': True}
                             ).start(),
                 NodeProcess(controller, domain, params={
                     'use_sim_time': True, 'use_collision_detection': False,
                     'desired_linear_vel': 0.5, 'max_linear_vel': 1.0}).start()]
        driver = Driver(domain)
        try:
            driver.wait(lambda: driver.latest is not None, 'odometry')
            if args.lifecycle:
                activate(driver, 'mpc_follower')
            driver.wait(driver.client.server_is_ready, 'follow_path server')
            driver.wait(lambda: driver.path_pub.get_subscription_count() > 0,
                        'path subscription')
            pid = procs[1].pid
            for mode in order(args.windows):
                driver.give(mode, args.length)
                driver.wait_sim(args.settle)
                c0, t0 = process_cpu_seconds(pid), driver.now()
                driver.wait_sim(args.window)
                c1, t1 = process_cpu_seconds(pid), driver.now()
                samples[mode].append((c1 - c0) / (t1 - t0))
        finally:
            driver.close()
            for proc in procs:
                proc.stop()
    print(f'{controller} CPU per simulated second (1.0 = one core), median / p99 (windows): '
          f'{args.windows} windows of {args.window:g} s per mode, alternating, on '
          f'{os.cpu_count()} cores (load average {os.getloadavg()[0]:.1f} at the end)')
    print('| driven by | CPU s per simulated s |')
    print('|---|---:|')
    print(f'| follow_path goals | {statistics(samples[GOAL])} |')
    print(f'| path topic | {statistics(samples[TOPIC])} |')
    ratio = np.median(samples[GOAL]) / np.median(samples[TOPIC])
    print(f'goal / topic, medians: {ratio:.2f}x')
    return 0


if __name__ == '__main__':
    sys.exit(main())
