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
Benchmark taking in a long ``nav_msgs/Path``: today's rclpy objects against raw CDR.

In process, for 1,000 to 1,000,000 poses (``--sizes``), each timed ``--repeats`` times
(3 at most for a million) with ``time.perf_counter_ns``:

* ``serialize``: ``rclpy.serialization.serialize_message`` of the message (the
  publisher's share of the transport);
* ``deserialize`` and ``path_to_array``: today's intake, rclpy's Python objects (which a
  normal subscription makes on the executor's thread) then ``conversions.path_to_array``;
* ``cdr parse`` and ``cdr points``: the new intake of the bytes a ``raw=True``
  subscription delivers, ``pathcdr.path_array_from_cdr`` alone and
  ``conversions.path_cdr_to_array`` (parse and ``[x, y, yaw]`` points).

Over DDS (``--dds``): a publisher process sends ``--dds-poses`` poses ``--dds-count``
times (pre-serialized bytes, 1 s apart, after the subscription matched); a subscriber
process (a normal or a ``raw=True`` subscription) takes each one in; both stamp with
``CLOCK_MONOTONIC`` (one clock for the machine). ``transport`` is publish -> callback
entry (for a normal subscription that includes rclpy's deserialization), ``intake`` the
callback's own work, ``publish -> points`` the sum. A 50 Hz timer in the subscriber stands
for the command stream: ``max timer gap`` is the longest time between two of its ticks
while the paths arrive.

With the nodes (``--node``): a ``sim`` (``/clock`` at 200 Hz, real time) and a
``controller`` (20 Hz on sim time, stamped commands); an in-process probe publishes a path of
``--node-poses`` poses ``--node-count`` times (each a new one, 6 s apart) while the robot
follows the previous one, and times the commands it receives (``CLOCK_MONOTONIC``): the gaps
between commands in the 3 s after each publication against those in the 3 s before it, in
wall-clock time and in the commands' stamps (simulated time: a tick the controller skipped
shows there). This is the figure test/test_long_path.py no longer asserts.

Prints markdown tables of the median and the 99th percentile (the largest of few samples).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import subprocess
import sys
import time
from typing import Callable, Sequence

import numpy as np

DDS_TOPIC = 'intake_benchmark_path'
TIMER_PERIOD_S = 0.02
NODE_WINDOW_S = 3.0        # s of wall time before and after each publication
NODE_SPACING_S = 6.0       # s between two publications


def _random_poses(count: int, seed: int = 0) -> np.ndarray:
    """Return ``(count, 7)`` poses along a smooth curve with unit quaternions."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 0.01 * count, count)
    yaw = 0.3 * np.sin(0.05 * s) + 0.01 * rng.standard_normal(count)
    poses = np.zeros((count, 7))
    poses[:, 0] = s
    poses[:, 1] = np.sin(0.1 * s)
    poses[:, 5] = np.sin(0.5 * yaw)
    poses[:, 6] = np.cos(0.5 * yaw)
    return poses


def _time_ms(fn: Callable[[], object], repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        gc.collect()
        start = time.perf_counter_ns()
        fn()
        times.append(1e-6 * (time.perf_counter_ns() - start))
    return times


def _stats(times: Sequence[float]) -> tuple[float, float]:
    return float(np.median(times)), float(np.percentile(times, 99))


def in_process(sizes: Sequence[int], repeats: int) -> list[dict]:
    """Return one row per (size, stage): median and p99 in ms."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message, serialize_message

    from mpc_follower.conversions import path_cdr_to_array, path_to_array
    from mpc_follower.pathcdr import path_array_from_cdr, path_array_to_cdr

    rows = []
    for size in sizes:
        n = max(1, min(repeats, 3 if size >= 1_000_000 else repeats))
        data = path_array_to_cdr(_random_poses(size), 'map', 1, 0)
        msg = deserialize_message(data, Path)
        data = serialize_message(msg)
        stages = {
            'serialize': lambda m=msg: serialize_message(m),
            'deserialize': lambda d=data: deserialize_message(d, Path),
            'path_to_array': lambda m=msg: path_to_array(m),
            'cdr parse': lambda d=data: path_array_from_cdr(d),
            'cdr points': lambda d=data: path_cdr_to_array(d),
        }
        for stage, fn in stages.items():
            fn()  # warm up
            median, p99 = _stats(_time_ms(fn, n))
            rows.append({'poses': size, 'stage': stage, 'median_ms': median, 'p99_ms': p99,
                         'repeats': n, 'bytes': len(data)})
        del stages, msg  # a million poses of Python objects: free them now
        points_new, _ = path_cdr_to_array(data)
        points_old, _ = path_to_array(deserialize_message(data, Path))
        assert np.allclose(points_new, points_old, rtol=0.0, atol=1e-15)
    return rows


# --------------------------------------------------------------------------- over DDS


def _qos(count: int):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=max(1, count), reliability=ReliabilityPolicy.RELIABLE)


def run_publisher(poses: int, count: int, timeout_s: float) -> int:
    """Publish ``count`` pre-serialized paths 1 s apart once matched; print publish times."""
    import rclpy
    from nav_msgs.msg import Path

    from mpc_follower.pathcdr import path_array_to_cdr

    rclpy.init()
    node = rclpy.create_node('intake_benchmark_publisher')
    pub = node.create_publisher(Path, DDS_TOPIC, _qos(count))
    base = _random_poses(poses)
    payloads = [path_array_to_cdr(base, 'map', i, 0) for i in range(count)]
    deadline = time.monotonic() + timeout_s
    while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    if pub.get_subscription_count() < 1:
        print(json.dumps({'error': 'no subscriber matched'}), flush=True)
        return 1
    time.sleep(0.5)  # let the subscriber's reader finish matching the writer
    for i, payload in enumerate(payloads):
        t_pub = time.monotonic_ns()
        pub.publish(payload)
        print(json.dumps({'index': i, 't_pub': t_pub}), flush=True)
        time.sleep(1.0)
    time.sleep(2.0)  # keep the writer alive for late fragments
    node.destroy_node()
    rclpy.shutdown()
    return 0


def run_subscriber(raw: bool, count: int, timeout_s: float) -> int:
    """Take ``count`` paths in (raw CDR or rclpy objects); print receive and parse times."""
    import rclpy
    from nav_msgs.msg import Path

    from mpc_follower.conversions import path_cdr_to_array, path_to_array

    rclpy.init()
    node = rclpy.create_node('intake_benchmark_subscriber')
    results: list[dict] = []
    ticks: list[int] = []

    def on_path(msg) -> None:
        t_recv = time.monotonic_ns()
        points, _ = path_cdr_to_array(msg) if raw else path_to_array(msg)
        t_done = time.monotonic_ns()
        index = path_index(msg)
        results.append({'index': index, 't_recv': t_recv, 't_done': t_done,
                        'points': int(points.shape[0])})

    def path_index(msg) -> int:
        if raw:
            return int.from_bytes(bytes(msg[4:8]), 'little', signed=True)
        return int(msg.header.stamp.sec)

    node.create_subscription(Path, DDS_TOPIC, on_path, _qos(count), raw=raw)
    node.create_timer(TIMER_PERIOD_S, lambda: ticks.append(time.monotonic_ns()))
    deadline = time.monotonic() + timeout_s
    while len(results) < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    for _ in range(10):  # a few more ticks after the last path
        rclpy.spin_once(node, timeout_sec=0.1)
    gaps = np.diff(ticks) * 1e-6 if len(ticks) > 1 else np.zeros(1)
    print(json.dumps({'results': results, 'max_gap_ms': float(gaps.max()),
                      'ticks': len(ticks)}), flush=True)
    node.destroy_node()
    rclpy.shutdown()
    return 0 if len(results) == count else 1


def over_dds(poses: int, count: int, timeout_s: float) -> list[dict]:
    """Run publisher and subscriber processes for both intakes; return one row each."""
    from mpc_follower.tools.processes import allocate_domain_id, ros_env

    rows = []
    for raw in (False, True):
        with allocate_domain_id() as domain:
            env = ros_env(domain)
            me = [sys.executable, '-m', 'mpc_follower.tools.intake_benchmark']
            common = ['--dds-count', str(count), '--timeout', str(timeout_s)]
            sub = subprocess.Popen(me + ['--role', 'raw-subscriber' if raw else 'subscriber']
                                   + common, env=env, stdout=subprocess.PIPE, text=True)
            pub = subprocess.Popen(me + ['--role', 'publisher', '--dds-poses', str(poses)]
                                   + common, env=env, stdout=subprocess.PIPE, text=True)
            pub_out, _ = pub.communicate(timeout=timeout_s + 60)
            sub_out, _ = sub.communicate(timeout=timeout_s + 60)
        published = {}
        for line in pub_out.splitlines():
            item = json.loads(line)
            if 'error' in item:
                raise RuntimeError(f'publisher: {item["error"]}')
            published[item['index']] = item['t_pub']
        report = json.loads(sub_out.strip().splitlines()[-1])
        got = report['results']
        transport = [1e-6 * (r['t_recv'] - published[r['index']]) for r in got]
        intake = [1e-6 * (r['t_done'] - r['t_recv']) for r in got]
        total = [1e-6 * (r['t_done'] - published[r['index']]) for r in got]
        rows.append({'subscription': 'raw=True + path_cdr_to_array' if raw
                     else 'rclpy objects + path_to_array',
                     'poses': poses, 'received': f'{len(got)}/{count}',
                     'transport': _stats(transport), 'intake': _stats(intake),
                     'total': _stats(total), 'max_gap_ms': report['max_gap_ms']})
    return rows


# --------------------------------------------------------------------------- with the nodes


def node_gaps(poses: int, count: int, timeout_s: float) -> dict[str, list[float]]:
    """
    Return the command gaps (ms) before and after each publication of a long path.

    Keys: ``before`` / ``after`` (wall-clock gaps between received commands) and
    ``before stamps`` / ``after stamps`` (the same commands' stamp differences, sim time).
    """
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Path
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    from mpc_follower.pathcdr import path_array_to_cdr
    from mpc_follower.tools.processes import allocate_domain_id, localhost_dds, NodeProcess

    received: list[tuple[int, int]] = []     # (receive ns monotonic, stamp ns)

    def on_cmd(msg: TwistStamped) -> None:
        stamp = msg.header.stamp
        received.append((time.monotonic_ns(), stamp.sec * 1_000_000_000 + stamp.nanosec))

    gaps: dict[str, list[float]] = {'before': [], 'after': [], 'before stamps': [],
                                    'after stamps': []}
    with allocate_domain_id() as domain:
        sim = NodeProcess('sim', domain, params={
            'rate': 200.0, 'publish_clock': True, 'cmd_vel_stamped': True,
            'publish_tf': False, 'publish_scan': False}, die_with_parent=True)
        controller = NodeProcess('controller', domain, params={
            'controller_frequency': 20.0, 'desired_linear_vel': 0.4, 'use_sim_time': True,
            'enable_stamped_cmd_vel': True, 'use_collision_detection': False},
            die_with_parent=True)
        localhost_dds(os.environ)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain,
                   signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node('intake_benchmark_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            with sim, controller:
                node.create_subscription(TwistStamped, 'cmd_vel', on_cmd, QoSProfile(
                    depth=1000, reliability=ReliabilityPolicy.RELIABLE))
                pub = node.create_publisher(Path, 'path', QoSProfile(
                    depth=1, reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL))
                deadline = time.monotonic() + timeout_s
                while (len(received) < 40 or pub.get_subscription_count() < 1) and \
                        time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.05)
                if len(received) < 40:
                    raise RuntimeError('no commands from the controller:\n'
                                       + controller.describe())
                line = _random_poses(poses)
                for i in range(count):
                    line[:, 1] += 0.01          # each one a new path
                    data = path_array_to_cdr(line, 'odom', i + 1, 0)
                    t_pub = time.monotonic_ns()
                    pub.publish(data)
                    end = time.monotonic() + NODE_SPACING_S
                    while time.monotonic() < end:
                        executor.spin_once(timeout_sec=0.01)
                    rows = np.array(received, dtype=np.int64)
                    for key, lo, hi in (('before', t_pub - int(NODE_WINDOW_S * 1e9), t_pub),
                                        ('after', t_pub, t_pub + int(NODE_WINDOW_S * 1e9))):
                        inside = rows[(rows[:, 0] >= lo) & (rows[:, 0] < hi)]
                        gaps[key] += (1e-6 * np.diff(inside[:, 0])).tolist()
                        gaps[key + ' stamps'] += (1e-6 * np.diff(inside[:, 1])).tolist()
                if controller.output().count('following a new path') < count:
                    raise RuntimeError('the controller did not take every path in:\n'
                                       + controller.describe())
        finally:
            executor.shutdown()
            node.destroy_node()
            context.shutdown()
    return gaps


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark; print the tables."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='*',
                        default=[1000, 10000, 100000, 1000000])
    parser.add_argument('--repeats', type=int, default=10)
    parser.add_argument('--dds', action='store_true', help='also measure over DDS')
    parser.add_argument('--dds-poses', type=int, default=100000)
    parser.add_argument('--dds-count', type=int, default=5)
    parser.add_argument('--node', action='store_true',
                        help='also measure the command gaps of the sim and controller nodes')
    parser.add_argument('--node-poses', type=int, default=100000)
    parser.add_argument('--node-count', type=int, default=5)
    parser.add_argument('--timeout', type=float, default=60.0)
    parser.add_argument('--role', choices=['publisher', 'subscriber', 'raw-subscriber'],
                        help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == 'publisher':
        return run_publisher(args.dds_poses, args.dds_count, args.timeout)
    if args.role is not None:
        return run_subscriber(args.role == 'raw-subscriber', args.dds_count, args.timeout)
    if args.sizes:
        print('| poses | CDR bytes | stage | median ms | p99 ms | us/pose (median) |')
        print('|---:|---:|---|---:|---:|---:|')
        for row in in_process(args.sizes, args.repeats):
            print(f'| {row["poses"]:,} | {row["bytes"]:,} | {row["stage"]} | '
                  f'{row["median_ms"]:.3f} | {row["p99_ms"]:.3f} | '
                  f'{1e3 * row["median_ms"] / row["poses"]:.3f} |', flush=True)
    if args.dds:
        print()
        print(f'Over DDS, {args.dds_count} paths each (median / p99 ms); max timer gap of '
              f'a {1e3 * TIMER_PERIOD_S:g} ms timer:')
        print('| subscription | poses | received | transport | intake | publish -> points '
              '| max timer gap ms |')
        print('|---|---:|---:|---:|---:|---:|---:|')
        for row in over_dds(args.dds_poses, args.dds_count, args.timeout):
            cells = ' | '.join(f'{m:.1f} / {p:.1f}' for m, p in
                               (row['transport'], row['intake'], row['total']))
            print(f'| {row["subscription"]} | {row["poses"]:,} | {row["received"]} | '
                  f'{cells} | {row["max_gap_ms"]:.1f} |', flush=True)
    if args.node:
        print()
        print(f'sim + controller (20 Hz): {args.node_count} paths of {args.node_poses:,} poses '
              f'published {NODE_SPACING_S:g} s apart; gaps between the commands received '
              f'{NODE_WINDOW_S:g} s before and after each publication (ms; the load average '
              f'was {os.getloadavg()[0]:.1f}):')
        print('| window | gaps | median | p99 | max | stamps: median | p99 | max |')
        print('|---|---:|---:|---:|---:|---:|---:|---:|')
        gaps = node_gaps(args.node_poses, args.node_count, args.timeout)
        for key in ('before', 'after'):
            wall, stamps = np.array(gaps[key]), np.array(gaps[key + ' stamps'])
            if wall.size == 0:
                print(f'| {key} | 0 | | | | | | |')
                continue
            print(f'| {key} the publication | {wall.size} | {np.median(wall):.1f} | '
                  f'{np.percentile(wall, 99):.1f} | {wall.max():.1f} | '
                  f'{np.median(stamps):.1f} | {np.percentile(stamps, 99):.1f} | '
                  f'{stamps.max():.1f} |', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
