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
Benchmark the controller's ``follow_path`` answers: goal and cancel response times.

bt_navigator fails FollowPath when the goal response takes longer than 20 ms. On a private
ROS domain this starts ``sim`` (real time, 50 Hz odometry) and ``controller`` (defaults,
no obstacle check), and, as the baseline of the same run, a bare rclpy action server of
the same type that accepts every goal and cancel at once (``--serve``: a single-threaded
executor and nothing else). An rclpy ActionClient sends each server ``--goals`` goals of
``--poses`` poses (a straight path from the robot: the controller follows each one, each
preempting the one before), ``--rate`` a second, and cancels every other one. The time
from ``send_goal_async`` to the accepted response, and from ``cancel_goal_async`` to the
cancel response, is taken on the client's clock (``time.perf_counter``; its executor
spins on a thread of its own); a response that has not come within 10 s counts as lost.
``--load`` busy processes (default: one per core) run meanwhile. Prints the median, the
99th percentile and the largest.

    python -m mpc_follower.tools.goal_benchmark            # 200 goals of 1,000 poses
    python -m mpc_follower.tools.goal_benchmark --load 0   # on an otherwise idle machine
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sys
import threading
import time
from typing import Any, Sequence

import numpy as np

SERVE_FLAG = '--serve'
LOST_AFTER = 10.0   # s: a response that has not come by then counts as lost


def _busy(stop: Any) -> None:
    """Burn one core until ``stop`` is set."""
    x = 0
    while not stop.is_set():
        for _ in range(10_000):
            x += 1


def serve() -> int:
    """Run the baseline: a bare FollowPath action server accepting everything at once."""
    import rclpy
    from rclpy.action import ActionServer, CancelResponse, GoalResponse
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from nav2_msgs.action import FollowPath

    rclpy.init()
    node = rclpy.create_node('goal_benchmark_baseline')

    def execute(handle: Any) -> Any:
        # Ends at once (a blocking wait would hold the single thread); the client measures
        # only the goal and cancel responses.
        if handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.succeed()
        return FollowPath.Result()

    ActionServer(node, FollowPath, 'baseline_follow_path', execute_callback=execute,
                 goal_callback=lambda goal: GoalResponse.ACCEPT,
                 cancel_callback=lambda handle: CancelResponse.ACCEPT)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def percentiles(samples: Sequence[float]) -> str:
    """Return 'p50 / p99 / max' of ``samples`` (s) in ms."""
    if not samples:
        return 'no samples'
    a = np.asarray(samples) * 1e3
    return (f'{np.percentile(a, 50):.2f} / {np.percentile(a, 99):.2f} / {a.max():.2f} ms '
            f'({len(a)})')


def measure(node: Any, action: str, goals: int, poses: int, rate: float,
            origin: Any) -> tuple[list[float], list[float], int]:
    """
    Send ``goals`` goals to ``action`` (cancelling every other one); return the times.

    Also returns how many responses did not come within ``LOST_AFTER`` s (lost).
    """
    from rclpy.action import ActionClient

    from mpc_follower import conversions
    from nav2_msgs.action import FollowPath

    client = ActionClient(node, FollowPath, action)
    if not client.wait_for_server(timeout_sec=30.0):
        raise RuntimeError(f'no {action} server')
    goal_times: list[float] = []
    cancel_times: list[float] = []
    lost = 0
    for k in range(goals):
        x, y, yaw = origin()
        s = np.linspace(0.0, 0.05 * (poses - 1), poses)
        points = np.column_stack([x + s * math.cos(yaw), y + s * math.sin(yaw)])
        goal = FollowPath.Goal(path=conversions.array_to_path(points, 'odom'))
        done = threading.Event()
        stamps: dict[str, float] = {}

        def answered(future: Any, key: str = 'goal') -> None:
            stamps[key] = time.perf_counter()
            done.set()

        start = time.perf_counter()
        future = client.send_goal_async(goal)
        future.add_done_callback(answered)
        if not done.wait(LOST_AFTER):
            lost += 1
            continue
        goal_times.append(stamps['goal'] - start)
        handle = future.result()
        if k % 2 == 1 and handle.accepted:
            done.clear()
            start = time.perf_counter()
            cancel = handle.cancel_goal_async()
            cancel.add_done_callback(lambda f: answered(f, 'cancel'))
            if not done.wait(LOST_AFTER):
                lost += 1
                continue
            cancel_times.append(stamps['cancel'] - start)
        time.sleep(max(0.0, 1.0 / rate - (time.perf_counter() - start)))
    client.destroy()
    return goal_times, cancel_times, lost


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the figures."""
    args_in = list(sys.argv[1:] if argv is None else argv)
    if args_in[:1] == [SERVE_FLAG]:
        return serve()
    parser = argparse.ArgumentParser(prog='goal_benchmark', description=__doc__.split('\n\n')[0])
    parser.add_argument('--goals', type=int, default=200, help='goals per server')
    parser.add_argument('--poses', type=int, default=1000, help='poses per goal path')
    parser.add_argument('--rate', type=float, default=10.0, help='goals a second')
    parser.add_argument('--load', type=int, default=os.cpu_count() or 2,
                        help='busy processes meanwhile')
    args = parser.parse_args(args_in)

    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor

    from mpc_follower import conversions
    from mpc_follower.tools.processes import allocate_domain_id, localhost_dds, NodeProcess

    stop = multiprocessing.Event()
    burners = [multiprocessing.Process(target=_busy, args=(stop,), daemon=True)
               for _ in range(args.load)]
    with allocate_domain_id() as domain:
        procs = [NodeProcess('sim', domain, params={'rate': 50.0}).start(),
                 NodeProcess('controller', domain,
                             params={'use_collision_detection': False}).start(),
                 NodeProcess(sys.executable, domain, ['-m', 'mpc_follower.tools.goal_benchmark',
                                                      SERVE_FLAG]).start()]
        localhost_dds(os.environ)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node('goal_benchmark_client', context=context)
        latest: list[Any] = [None]

        def on_odom(msg: Any) -> None:
            latest[0] = msg
        node.create_subscription(Odometry, 'odom', on_odom, 10)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, daemon=True)
        spinner.start()

        def origin() -> Any:
            msg = latest[0]
            return conversions.odometry_to_pose(msg) if msg is not None else (0.0, 0.0, 0.0)

        try:
            for burner in burners:
                burner.start()
            figures = {}
            for label, action in (('controller', 'follow_path'),
                                  ('baseline', 'baseline_follow_path')):
                figures[label] = measure(node, action, args.goals, args.poses, args.rate,
                                         origin)
        finally:
            stop.set()
            for burner in burners:
                burner.join(5.0)
            executor.shutdown(timeout_sec=1.0)
            node.destroy_node()
            context.try_shutdown()
            for proc in procs:
                proc.stop()
    print(f'follow_path response times, p50 / p99 / max (samples): {args.goals} goals of '
          f'{args.poses} poses at {args.rate:g} Hz, every other one cancelled, '
          f'{args.load} busy processes on {os.cpu_count()} cores (load average '
          f'{os.getloadavg()[0]:.1f} at the end)')
    print('| server | goal response | cancel response | lost |')
    print('|---|---:|---:|---:|')
    for label, (goal_times, cancel_times, lost) in figures.items():
        print(f'| {label} | {percentiles(goal_times)} | {percentiles(cancel_times)} | '
              f'{lost} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
