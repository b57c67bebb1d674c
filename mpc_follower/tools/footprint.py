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

``python -m mpc_follower.tools.footprint`` runs, for each configuration, one graph: the sim,
a path publisher, a sink subscribed to every output, the real ``controller`` and, beside it
in the same graph, a **floor node**: a node with the controller's typed subscriptions
(odometry, path, the scan, and ``/tf`` when TF traffic is part of the configuration: the
controller subscribes it always, a configuration shows what that costs) and its
publications at the same rates (``cmd_vel``, remapped so the sim drives from the controller
alone; the two predicted paths of ``horizon + 1`` poses; ``/diagnostics`` with as many
key/value pairs as the controller's) on the default executor, doing no work: it publishes
messages built once. The ratio of the two CPU figures is what the controller costs beyond
what any rclpy node with its interface costs.

CPU is the time on a CPU of each process's threads (``/proc/<pid>/task/*/schedstat``, in
ns; ``utime + stime`` of ``stat`` where there is no schedstat) as a percentage of one core,
read for both processes at the same instants: after a warm-up, ``--windows`` windows of
``--window`` s each. Measured side by side, both see the same machine load; the table gives
both over all the windows, their ratio, and the median and spread (lowest to highest) of
the ratio window by window.

``--breakdown`` runs the same graphs with the controller (and the floor) under cProfile
(``MPC_FOLLOWER_PROFILE``, ``nodes/runner.py``) and prints where the main thread's CPU goes
(tick, message conversion, predicted paths, diagnostics, path intake, TF ingestion, taking
messages, rclpy and its executor) and how the process's CPU splits between the main thread
and the others (DDS, the path intake's worker). See ``docs/footprint.md``.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass, field
import math
import os
import shutil
import signal
import statistics
import sys
import tempfile
import time
from typing import Any, Iterator, Sequence

from mpc_follower.tools.processes import allocate_domain_id, localhost_dds, NodeProcess

CLK_TCK = os.sysconf('SC_CLK_TCK') if hasattr(os, 'sysconf') else 100
PROFILE_ENV = 'MPC_FOLLOWER_PROFILE'    # as nodes/runner.py (not imported: no rclpy here)
FLOOR_NAME = 'footprint_floor'
DIAGNOSTIC_VALUES = 48                  # key/value pairs of the controller's /diagnostics


@dataclass(frozen=True)
class Configuration:
    """One measured set-up: controller parameters and what the rest of the graph sends."""

    name: str
    controller: dict[str, Any] = field(default_factory=dict)
    path_poses: int = 0          # > 0: a straight path of this many poses instead of the shape
    republish_period: float = 0.0   # s: the path publisher sends the path again this often
    tf_rate: float = 0.0         # transforms a second on /tf (0: no TF traffic)
    floor_tf: bool = False       # the floor subscribes /tf and /tf_static without TF traffic


CONFIGURATIONS = (
    Configuration('defaults'),
    Configuration('defaults, floor with the /tf subscriptions', floor_tf=True),
    Configuration('predictions off', {'publish_predictions': False}),
    Configuration('50 Hz', {'controller_frequency': 50.0}),
    Configuration('N = 50', {'horizon': 50}),
    Configuration('same 4,000-pose path every 1 s', path_poses=4000, republish_period=1.0),
    Configuration('/tf 200 transforms/s, path in map', tf_rate=200.0),
)


def task_cpu_seconds(pid: int, tid: int) -> float:
    """
    Return the CPU time (s) thread ``tid`` of process ``pid`` has used so far.

    From ``/proc/<pid>/task/<tid>/schedstat`` (time on a CPU, in ns); where the kernel has
    no schedstat, ``utime + stime`` of ``.../stat`` (in clock ticks, 10 ms).
    """
    base = f'/proc/{pid}/task/{tid}'
    try:
        with open(f'{base}/schedstat', 'rb') as f:
            return int(f.read().split()[0]) * 1e-9
    except (OSError, ValueError, IndexError):
        with open(f'{base}/stat', 'rb') as f:
            stat = f.read().decode()
        fields = stat[stat.rindex(')') + 2:].split()
        return (int(fields[11]) + int(fields[12])) / CLK_TCK


def thread_cpu_seconds(pid: int) -> dict[int, tuple[str, float]]:
    """Return ``{tid: (thread name, CPU s)}`` of every thread of process ``pid``."""
    threads = {}
    for tid in os.listdir(f'/proc/{pid}/task'):
        with contextlib.suppress(OSError):
            with open(f'/proc/{pid}/task/{tid}/comm', encoding='utf-8') as f:
                name = f.read().strip()
            threads[int(tid)] = (name, task_cpu_seconds(pid, int(tid)))
    return threads


def process_cpu_seconds(pid: int) -> float:
    """Return the CPU time (s) of the threads process ``pid`` has now (ended ones aside)."""
    return sum(cpu for _, cpu in thread_cpu_seconds(pid).values())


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
    from sensor_msgs.msg import LaserScan
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data,
                           QoSProfile, ReliabilityPolicy)

    from mpc_follower import conversions
    from mpc_follower.nodes.runner import profiled

    rclpy.init(args=list(argv))
    node = Node(FLOOR_NAME)
    frequency = float(node.declare_parameter('controller_frequency', 20.0).value)
    horizon = int(node.declare_parameter('horizon', 20).value)
    predictions = bool(node.declare_parameter('publish_predictions', True).value)
    tf = bool(node.declare_parameter('subscribe_tf', False).value)
    # The controller's interface, QoS for QoS (nodes/controller_node.py).
    cmd = node.create_publisher(Twist, 'cmd_vel', 10)
    latest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
    predicted = node.create_publisher(Path, '~/predicted_path', latest)
    reference = node.create_publisher(Path, '~/reference_path', latest)
    diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)
    node.create_subscription(Odometry, 'odom', lambda msg: None, qos_profile_sensor_data)
    # The scan, as the controller subscribes it (always; it checks the scan with
    # use_collision_detection, the default).
    node.create_subscription(LaserScan, 'scan', lambda msg: None, qos_profile_sensor_data)
    node.create_subscription(Path, 'path', lambda msg: None, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    if tf:   # the controller's TF subscriptions (nodes/tf_listener.py)
        from mpc_follower.nodes.tf_listener import TF_QOS, TF_STATIC_QOS, TFMessage
        node.create_subscription(TFMessage, '/tf', lambda msg: None, TF_QOS)
        node.create_subscription(TFMessage, '/tf_static', lambda msg: None, TF_STATIC_QOS)
    # Every message built once: publishing is all the floor does.
    now = node.get_clock().now()
    twist = conversions.cmd_to_twist(0.0, 0.0)
    plan = conversions.array_to_path(np.zeros((horizon + 1, 3)), 'odom', now)
    status = conversions.diagnostic_array(
        0, f'{FLOOR_NAME}: path follower', 'following the path',
        {f'value_{k}': 0.123456 for k in range(DIAGNOSTIC_VALUES)}, now)
    every = max(1, round(frequency * 0.1))   # /diagnostics at 10 Hz, as the controller
    ticks = [0]

    def tick() -> None:
        cmd.publish(twist)
        if predictions:
            predicted.publish(plan)
            reference.publish(plan)
        ticks[0] += 1
        if ticks[0] % every == 1 % every:
            diagnostics.publish(status)

    node.create_timer(1.0 / frequency, tick)
    try:
        with profiled():
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# --------------------------------------------------------------------------- the harness


class Sink:
    """An in-process node subscribed to every output of the measured nodes (counts only)."""

    def __init__(self, domain_id: int, subjects: Sequence[str]) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Path

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('footprint_sink', context=self.context)
        self.counts: dict[str, int] = {}

        def counter(key: str) -> Any:
            self.counts[key] = 0

            def count(msg: Any) -> None:
                self.counts[key] += 1
            return count

        self.node.create_subscription(Twist, 'cmd_vel', counter('cmd_vel'), 10)
        self.node.create_subscription(Twist, f'{FLOOR_NAME}/cmd_vel',
                                      counter('floor/cmd_vel'), 10)
        for subject in subjects:
            for topic in ('predicted_path', 'reference_path'):
                self.node.create_subscription(Path, f'/{subject}/{topic}',
                                              counter(f'{subject}/{topic}'), 1)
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
        """Spin until ``count`` more commands came from the controller and the floor each."""
        keys = ('cmd_vel', 'floor/cmd_vel')
        target = {k: self.counts[k] + count for k in keys}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self.counts[k] >= target[k] for k in keys):
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return False

    def close(self) -> None:
        """Destroy the node and shut the private context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)


@dataclass(frozen=True)
class Subjects:
    """The two measured processes of a graph, and the sink."""

    controller: NodeProcess
    floor: NodeProcess
    sink: Sink


@contextlib.contextmanager
def _graph(domain_id: int, log_dir: str, config: Configuration,
           profile_dir: str | None = None) -> Iterator[Subjects]:
    """Start sim, path publisher, controller and floor side by side; yield them."""
    procs: list[NodeProcess] = []
    sink: Sink | None = None

    def env(name: str) -> dict[str, str]:
        return {PROFILE_ENV: os.path.join(profile_dir, f'{name}.prof')} if profile_dir else {}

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
        keys = ('controller_frequency', 'horizon', 'publish_predictions')
        floor = NodeProcess(sys.executable, domain_id,
                            args=['-m', 'mpc_follower.tools.footprint', '--floor-node'],
                            params={**{k: v for k, v in config.controller.items()
                                       if k in keys},
                                    'subscribe_tf': config.tf_rate > 0.0 or config.floor_tf},
                            ros_args=['-r', f'cmd_vel:={FLOOR_NAME}/cmd_vel'],
                            log_dir=log_dir, name='floor', env=env('floor')).start()
        procs.append(floor)
        controller = NodeProcess('controller', domain_id, params=dict(config.controller),
                                 log_dir=log_dir, env=env('controller')).start()
        procs.append(controller)
        sink = Sink(domain_id, ('mpc_follower', FLOOR_NAME))
        yield Subjects(controller, floor, sink)
    finally:
        if sink is not None:
            sink.close()
        for proc in reversed(procs):
            proc.stop()


@dataclass(frozen=True)
class Footprint:
    """CPU (% of one core) of controller and floor in each window, read at the same instants."""

    controller: tuple[float, ...]
    floor: tuple[float, ...]

    @property
    def ratios(self) -> tuple[float, ...]:
        """Return controller / floor of each window."""
        return tuple(c / f if f > 0.0 else math.inf for c, f in zip(self.controller, self.floor))

    def row(self, name: str) -> str:
        """Return the table row: overall CPU and ratio, the windows' median ratio and spread."""
        r = self.ratios
        ctl, flo = statistics.fmean(self.controller), statistics.fmean(self.floor)
        ratio = ctl / flo if flo > 0.0 else math.inf
        return (f'| {name} | {ctl:.2f} | {flo:.2f} | {ratio:.2f}x | '
                f'{statistics.median(r):.2f}x ({min(r):.2f}-{max(r):.2f}) |')


def _check_running(subjects: Subjects) -> None:
    for proc in (subjects.controller, subjects.floor):
        if proc.poll() is not None:
            raise RuntimeError(f'{proc.name} ended:\n{proc.tail()}')


def _start(subjects: Subjects, warmup: float) -> None:
    if not subjects.sink.wait_for_commands(20, timeout=60.0):
        _check_running(subjects)
        raise RuntimeError(f'no commands within 60 s:\n{subjects.controller.tail()}\n'
                           f'{subjects.floor.tail()}')
    subjects.sink.spin_for(warmup)


def _windows(subjects: Subjects, windows: int, window: float) -> Footprint:
    """Return the CPU of controller and floor over ``windows`` windows of ``window`` s."""
    pids = (subjects.controller.pid, subjects.floor.pid)
    ctl: list[float] = []
    flo: list[float] = []
    c0, t0 = [process_cpu_seconds(p) for p in pids], time.monotonic()
    for _ in range(windows):
        subjects.sink.spin_for(window)
        c1, t1 = [process_cpu_seconds(p) for p in pids], time.monotonic()
        ctl.append(100.0 * (c1[0] - c0[0]) / (t1 - t0))
        flo.append(100.0 * (c1[1] - c0[1]) / (t1 - t0))
        c0, t0 = c1, t1
    _check_running(subjects)
    return Footprint(tuple(ctl), tuple(flo))


def measure(config: Configuration, domain_id: int, log_dir: str, warmup: float,
            window: float, windows: int) -> Footprint:
    """Return the CPU use of controller and floor of ``config``, window by window."""
    with _graph(domain_id, log_dir, config) as subjects:
        _start(subjects, warmup)
        return _windows(subjects, windows, window)


# --------------------------------------------------------------------------- the breakdown

# (category, [(file suffix, function name)]): the cumulative CPU of these functions.
# Those the tick calls (TICK_NESTED, and the path's swap) are taken out of 'tick: the rest'.
TAKE = 'rclpy: taking messages (deserialization)'
TAKEN_AT_TICK = 'odometry, scans, TF: taken by the tick (deserialization)'
CATEGORIES: tuple[tuple[str, tuple[tuple[str, str], ...]], ...] = (
    ('tick: MPC compute (core)', (('core/follower.py', 'compute'),)),
    ('odometry in (conversion, checks)', (('nodes/controller_node.py', '_on_odom'),)),
    ('scan in (conversion, checks)', (('nodes/controller_node.py', '_on_scan'),)),
    ('cmd_vel out (conversion, publish)',
     (('nodes/controller_node.py', 'publish_command'),)),
    ('predicted paths (conversion, publish)',
     (('nodes/controller_node.py', '_publish_predictions'),)),
    ('diagnostics (conversion, publish)',
     (('nodes/controller_node.py', '_publish_diagnostics'),)),
    ('path intake (submit, swap in)', (('nodes/path_intake.py', 'submit'),
                                       ('nodes/controller_node.py', '_take_path'))),
    ('TF ingestion', (('nodes/tf_listener.py', '_take'),)),
    ('QoS watch (graph queries)', (('nodes/polled.py', 'check_next'),)),
    (TAKEN_AT_TICK, (('nodes/polled.py', 'take'),)),
    ('floor: publishing', (('tools/footprint.py', 'tick'),)),
    (TAKE, (('~', 'take_message'),)),
)
TICK_NESTED = ('tick: MPC compute (core)', 'odometry in (conversion, checks)',
               'scan in (conversion, checks)', 'cmd_vel out (conversion, publish)',
               'predicted paths (conversion, publish)', 'diagnostics (conversion, publish)',
               'TF ingestion', 'QoS watch (graph queries)', TAKEN_AT_TICK)
TICK = ('nodes/controller_node.py', '_on_tick')
REST = 'rclpy: executor and the rest'
TICK_REST = 'tick: the rest (TF lookup, latency compensation, checks)'


def _match(key: tuple[str, int, str], wanted: tuple[str, str]) -> bool:
    filename, _, function = key
    suffix, name = wanted
    if suffix == '~':
        return filename == '~' and name in function
    return function == name and filename.replace(os.sep, '/').endswith(suffix)


def profile_breakdown(path: str) -> tuple[float, dict[str, float]]:
    """Return (profiled main-thread CPU s, CPU s of each category) of a cProfile dump."""
    import pstats

    stats = pstats.Stats(path).stats    # type: ignore[attr-defined]
    total = sum(entry[2] for entry in stats.values())

    def cumulative(wanted: tuple[str, str]) -> float:
        return sum(entry[3] for key, entry in stats.items() if _match(key, wanted))

    shares = {name: sum(cumulative(w) for w in funcs) for name, funcs in CATEGORIES}
    # What the tick takes is in its own category: the executor's takes are the rest.
    taken_by_tick = sum(timing[3] for key, entry in stats.items()
                        if _match(key, ('~', 'take_message'))
                        for caller, timing in entry[4].items()
                        if _match(caller, ('nodes/polled.py', 'take')))
    shares[TAKE] = max(0.0, shares[TAKE] - taken_by_tick)
    tick = cumulative(TICK) - cumulative(('nodes/controller_node.py', '_take_path'))
    shares[TICK_REST] = max(0.0, tick - sum(shares[n] for n in TICK_NESTED))
    shares[REST] = max(0.0, total - sum(shares.values()))
    return total, shares


def _thread_split(before: dict[int, tuple[str, float]],
                  after: dict[int, tuple[str, float]], seconds: float,
                  main: int) -> dict[str, float]:
    """Return % of a core per thread group over a window: main thread, then by name."""
    split: dict[str, float] = {}
    for tid, (name, cpu) in after.items():
        used = cpu - before.get(tid, (name, 0.0))[1]
        label = 'main thread (Python)' if tid == main else \
            f'thread {name.rstrip("0123456789.")}*'
        split[label] = split.get(label, 0.0) + 100.0 * used / seconds
    return dict(sorted(split.items(), key=lambda kv: -kv[1]))


def _take_profile(proc: NodeProcess, path: str, timeout: float = 10.0) -> None:
    """Have ``proc`` write its statistics so far to ``path`` (and start over); wait for it."""
    with contextlib.suppress(FileNotFoundError):
        os.remove(path)
    proc.send_signal(signal.SIGUSR1)
    deadline = time.monotonic() + timeout
    while not os.path.exists(path):
        if time.monotonic() > deadline or proc.poll() is not None:
            raise RuntimeError(f'{proc.name} wrote no profile:\n{proc.tail()}')
        time.sleep(0.02)


def breakdown(config: Configuration, domain_id: int, log_dir: str, warmup: float,
              window: float, windows: int, keep: str | None = None) -> None:
    """
    Run ``config`` with both nodes profiled; print the thread split and the breakdown.

    Both profiles and the thread split cover the measured windows only. ``keep``: a folder
    to leave the two cProfile dumps in (``<configuration>.<node>.prof``).
    """
    names = ('controller', 'floor')
    with tempfile.TemporaryDirectory(prefix='mpc_follower_profile_') as profile_dir:
        files = [os.path.join(profile_dir, f'{n}.prof') for n in names]
        with _graph(domain_id, log_dir, config, profile_dir) as subjects:
            _start(subjects, warmup)
            procs = (subjects.controller, subjects.floor)
            for proc, path in zip(procs, files):   # start over: no start-up in the statistics
                _take_profile(proc, path)
            before = [thread_cpu_seconds(p.pid) for p in procs]
            t0 = time.monotonic()
            footprint = _windows(subjects, windows, window)
            seconds = time.monotonic() - t0
            splits = [_thread_split(b, thread_cpu_seconds(p.pid), seconds, p.pid)
                      for b, p in zip(before, procs)]
            for proc, path in zip(procs, files):
                _take_profile(proc, path)
            profiles = [profile_breakdown(path) for path in files]
            if keep:
                os.makedirs(keep, exist_ok=True)
                slug = ''.join(c if c.isalnum() else '_' for c in config.name)
                for n, path in zip(names, files):
                    shutil.copy(path, os.path.join(keep, f'{slug}.{n}.prof'))
    print(f'\n### {config.name}\n\nboth profiled: controller {footprint.row("")[4:]}\n')
    print('| threads: % of a core | controller | floor |')
    print('|---|---:|---:|')
    for label in dict.fromkeys([*splits[0], *splits[1]]):
        if max(splits[0].get(label, 0.0), splits[1].get(label, 0.0)) < 0.005:
            continue
        print(f'| {label} | {splits[0].get(label, 0.0):.2f} | {splits[1].get(label, 0.0):.2f} |')
    print('\n| main thread, profiled: ms of CPU a second (share) | controller | floor |')
    print('|---|---:|---:|')
    (ct, cs), (ft, fs) = profiles
    for name in cs:
        if cs[name] or fs[name]:
            print(f'| {name} | {1e3 * cs[name] / seconds:.2f} ({100.0 * cs[name] / ct:.0f} %) '
                  f'| {1e3 * fs[name] / seconds:.2f} ({100.0 * fs[name] / ft:.0f} %) |')
    print(f'| total | {1e3 * ct / seconds:.2f} | {1e3 * ft / seconds:.2f} |', flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Measure every configuration (or those named) and print the table (or the breakdown)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == '--floor-node':
        return run_floor_node(argv[1:])
    parser = argparse.ArgumentParser(prog='footprint', description=__doc__.split('\n\n')[0])
    parser.add_argument('--window', type=float, default=5.0,
                        help='seconds per measured window (default 5)')
    parser.add_argument('--windows', type=int, default=5,
                        help='windows per configuration (default 5)')
    parser.add_argument('--warmup', type=float, default=3.0,
                        help='seconds before measuring (default 3)')
    parser.add_argument('--breakdown', action='store_true',
                        help='profile both nodes and print where their CPU goes')
    parser.add_argument('--keep-profiles', default=None, metavar='DIR',
                        help='with --breakdown: leave the cProfile dumps in DIR')
    parser.add_argument('--only', nargs='*', default=None, metavar='NAME',
                        help='configurations to run (default: all): '
                             + ', '.join(repr(c.name) for c in CONFIGURATIONS))
    opts = parser.parse_args(argv)
    if opts.windows < 1 or opts.window <= 0.0:
        parser.error('--windows must be >= 1 and --window > 0')
    localhost_dds(os.environ)
    configs = [c for c in CONFIGURATIONS if opts.only is None or c.name in opts.only]
    unknown = set(opts.only or ()) - {c.name for c in CONFIGURATIONS}
    if unknown:
        parser.error(f'unknown configurations: {", ".join(sorted(unknown))}')
    print(f'% of one core, controller and floor side by side over {opts.windows} windows of '
          f'{opts.window:g} s after {opts.warmup:g} s; load average at start '
          f'{os.getloadavg()[0]:.2f}')
    if not opts.breakdown:
        print('| configuration | controller % | floor % | controller / floor '
              '| windows: median (range) |')
        print('|---|---:|---:|---:|---:|')
    with tempfile.TemporaryDirectory(prefix='mpc_follower_footprint_') as log_dir, \
            allocate_domain_id() as domain_id:
        for config in configs:
            if opts.breakdown:
                breakdown(config, domain_id, log_dir, opts.warmup, opts.window, opts.windows,
                          opts.keep_profiles)
            else:
                print(measure(config, domain_id, log_dir, opts.warmup, opts.window,
                              opts.windows).row(config.name), flush=True)
    print(f'load average at end {os.getloadavg()[0]:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
