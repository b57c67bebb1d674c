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
``demo``: run the whole graph (sim, path publisher, controller, recorder), then analyze.

Each node is its own process (the venv's console scripts with ``--ros-args -p ...``), in
its own process group, with its own ``ROS_DOMAIN_ID`` (``--domain-id``, else a free one in
1..100 held with the same lock files as the tests, ``/tmp/mpc_follower_domains``) and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: ``mpc_follower.tools.processes``, which the
node tests use too. By default the run is on simulated time: the sim
publishes ``/clock`` ``--real-time-factor`` times faster than the wall clock and every other
node has ``use_sim_time:=true`` (``--real-time``: factor 1). The sim holds its clock while
the controller's latest command is a controller period old (``command_pacing``): on a busy
machine the simulated clock runs slower than asked (the progress lines say so), and the
controller never falls behind it, as it never would behind a real robot.

Sequence: the recorder, the sim and the controller start; the controller, without a path,
commands zero. Once the recorder is subscribed to odometry and to every output of the
controller, the path publisher starts: the robot moves only then, so the bag holds the whole
run, its first commands included (the recorder subscribes to a topic only once it has a
publisher; started with the path already there, the controller's first commands were sent
while the recorder was still discovering them, and one run's bag lacked 11 s of them). The
path is latched, so the recorder gets it whenever it subscribes. A monitor node in this
process prints a progress line every few seconds from the controller's diagnostics. The run
ends when the controller reports ``goal_reached``, when ``--timeout`` simulated seconds have
passed since the path came, when the controller's status is one that waiting cannot change
(``demo_watch.stuck_reason``, ``STUCK_STATUSES``: the reason is printed), or on Ctrl-C
(SIGINT) or SIGTERM. The nodes are then stopped
(SIGINT to each process group in the order controller, sim, path publisher, recorder;
SIGKILL after a grace period), and the bag is analyzed (``analyze.analyze_bag``:
metrics.json and the plots go into the bag folder). No child outlives the demo: process
groups are killed in a ``finally`` and at exit, and each child gets SIGTERM from the kernel
should the demo itself die (Linux ``PR_SET_PDEATHSIG``).

Output: the bag is ``OUTPUT/demo_<scenario>_<time>/`` (rosbag2, MCAP); the nodes' logs are
in ``OUTPUT/demo_<scenario>_<time>_logs/``.

Parameters: the scenario (``core.scenarios``) fixes the path, start pose and controller
configuration. The demo's own scenario ``map_frame`` is the figure-eight with the path in
``map``: the path publisher publishes ``map -> odom`` on ``/tf`` and corrects it once by
``graph.MAP_CORRECTION`` half-way through the expected run (``graph.map_frame``), the
controller follows the path through TF (the analysis compares odometry with the path, so the
correction shows there as an offset of its size).

``--params-file`` is a ROS parameters file for the controller that overrides the scenario's
configuration: its MpcConfig values are merged into the scenario's (and validated before
anything starts), the merged configuration is what the controller gets (``-p``), the
analysis' bounds and the printed summary use, and the file itself is passed too (for the
node-only parameters such as ``odom_timeout``).

Modules: this one starts and stops the run (domain, processes, analysis, command line);
``demo_graph`` says what runs (scenario, parameters, topics); ``demo_watch`` watches it
(the monitor node, the waits, the progress lines, the outcome).

Exit codes: 0 goal reached; 1 error (a node failed, no bag, the controller cannot go on);
2 timeout without reaching the goal; 130 interrupted (the bag is still closed cleanly and
analyzed).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import datetime
import math
from pathlib import Path
import signal
import sys
from typing import Any, Callable, Iterator, Mapping, Optional, Sequence

from mpc_follower import graph
from mpc_follower.tools import analyze, processes
from mpc_follower.tools.demo_graph import (controller_config, demo_scenario, DEMO_SCENARIOS,
                                           DemoError, node_specs, PATH_TOPIC, START_TOPICS,
                                           write_path_csv)
from mpc_follower.tools.demo_watch import (EXIT_ERROR, EXIT_INTERRUPTED, EXIT_OK, follow,
                                           Interrupted, Monitor, wait_until)
from mpc_follower.tools.processes import NodeProcess, STOP_TIMEOUT

DEFAULT_REAL_TIME_FACTOR = 4.0


# --------------------------------------------------------------------------- domains


@contextlib.contextmanager
def domain_id(requested: Optional[int] = None) -> Iterator[int]:
    """
    Hold a ROS_DOMAIN_ID in 1..100 (``requested``, else a free random one).

    The lock is ``processes.allocate_domain_id``'s, on the same files the tests lock, so a
    demo and a test run never share a domain; a random one is never the shell's
    ``ROS_DOMAIN_ID`` (on a robot's computer the real base listens to ``cmd_vel`` there)
    nor one with DDS participants. A requested id is used even if it is taken, with a
    warning.
    """
    if requested is not None and requested in processes.busy_domains():
        print(f'demo: warning: DDS participants already run on ROS_DOMAIN_ID {requested}: '
              "they see this demo's /cmd_vel", file=sys.stderr)
    with contextlib.ExitStack() as stack:
        try:
            dom = stack.enter_context(processes.allocate_domain_id(timeout=0.0,
                                                                   requested=requested))
        except processes.DomainBusyError as exc:
            if requested is None:
                raise DemoError(str(exc)) from None
            print(f'demo: warning: ROS_DOMAIN_ID {requested} is in use by another run',
                  file=sys.stderr)
            dom = requested
        yield dom


def domain_banner(dom: int) -> str:
    """Return the lines that tell which domain the run is on and how to watch it."""
    env = f'ROS_DOMAIN_ID={dom} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'
    echo = ('python -c "import rclpy; from geometry_msgs.msg import Twist; rclpy.init(); '
            "n = rclpy.create_node('echo'); n.create_subscription(Twist, 'cmd_vel', print, "
            '10); rclpy.spin(n)"')
    rule = '=' * 78
    return '\n'.join([
        rule,
        f'demo: this run is on its own ROS domain: ROS_DOMAIN_ID={dom} (--domain-id N to '
        'choose)',
        "      (a random one is never the shell's ROS_DOMAIN_ID: a robot there obeys cmd_vel)",
        '  watch it with a ROS 2 install:',
        f'    {env} ros2 topic echo /cmd_vel',
        '  or here, without the ros2 command (in another shell: source scripts/env.sh):',
        f'    {env} {echo}',
        rule])


# --------------------------------------------------------------------------- processes


def start_child(name: str, executable: str, params: Mapping[str, Any], domain: int,
                log_dir: Path, ros_args: Sequence[str] = ()) -> NodeProcess:
    """
    Start node ``name`` in its own process group; its output goes to ``log_dir/<name>.log``.

    The kernel sends it SIGTERM should the demo die.
    """
    try:
        return NodeProcess(executable, domain, params=params, ros_args=ros_args,
                           log_dir=log_dir, name=name, log_name=f'{name}.log',
                           die_with_parent=True).start()
    except FileNotFoundError as exc:
        raise DemoError(str(exc)) from None


def stop_children(children: Sequence[NodeProcess],
                  timeout: float = STOP_TIMEOUT) -> dict[str, int]:
    """
    Stop children in order: SIGINT to each group, wait, SIGKILL; return exit codes.

    A group is always SIGKILLed at the end, so nothing a child started survives either.
    """
    return {child.name: child.stop(timeout, group=True) for child in children}


# --------------------------------------------------------------------------- the run


def _bag_name(scenario: str, output: Path) -> str:
    base = f'demo_{scenario}_{datetime.datetime.now():%Y%m%d-%H%M%S}'
    name, index = base, 1
    while (output / name).exists() or (output / f'{name}_logs').exists():
        name, index = f'{base}_{index}', index + 1
    return name


def run_demo(scenario_name: str = 'seed', output: Path = Path('bags'), real_time: bool = False,
             real_time_factor: float = DEFAULT_REAL_TIME_FACTOR,
             params_file: Optional[Path] = None, timeout: Optional[float] = None,
             domain: Optional[int] = None, analyze_bag: bool = True,
             stop_flag: Optional[Callable[[], bool]] = None,
             log: Callable[[str], None] = print) -> int:
    """Run one scenario end to end; return the exit code (see the module docstring)."""
    scenario, publisher_values = demo_scenario(scenario_name)
    cfg = controller_config(scenario, params_file)
    rtf = 1.0 if real_time else float(real_time_factor)
    if not (math.isfinite(rtf) and rtf > 0.0):
        raise DemoError(f'--real-time-factor: must be > 0, got {real_time_factor}')
    sim_timeout = float(timeout) if timeout is not None else scenario.duration
    output = Path(output).resolve()
    output.mkdir(parents=True, exist_ok=True)
    bag_name = _bag_name(scenario.name, output)
    bag_dir = output / bag_name
    log_dir = output / f'{bag_name}_logs'
    log_dir.mkdir(parents=True)
    path_csv = write_path_csv(scenario.path, log_dir / 'path.csv')
    stop = stop_flag or (lambda: False)
    children: list[NodeProcess] = []
    cleanup = _Cleanup(children)
    atexit.register(cleanup)
    outcome = EXIT_ERROR
    with domain_id(domain) as dom:
        log(f'demo: scenario {scenario.name}: {scenario.description}')
        log(domain_banner(dom))
        log(f'demo: ROS_DOMAIN_ID={dom}, '
            + (f'simulated time at {rtf:g}x real time' if not real_time else 'real time')
            + f', timeout {sim_timeout:g} s of simulated time; logs in {log_dir}')
        specs = node_specs(scenario, cfg, rtf, path_csv, output, bag_name, publisher_values)
        monitor = None
        try:
            monitor = Monitor(dom)
            extra = ['--params-file', str(params_file)] if params_file is not None else []
            for name in ('recorder', 'sim', 'controller', 'path_publisher'):
                if name == 'path_publisher':
                    # The robot moves as soon as the controller has the path: the bag must
                    # hold odometry and the controller's outputs from before then.
                    wait_until(lambda: all(monitor.subscribed(t, graph.RECORDER.name)
                                           for t in START_TOPICS),
                               monitor, children, stop,
                               'the recorder to subscribe to ' + ', '.join(START_TOPICS))
                node, params = specs[name]
                children.append(start_child(
                    name, node.executable, params, dom, log_dir,
                    [*node.ros_args(), *(extra if node is graph.CONTROLLER else ())]))
                log(f'demo: started {name} (pid {children[-1].pid})')
            # The latched path reaches the recorder once it subscribes (it polls the graph):
            # from here on the bag holds the path, so a Ctrl-C leaves a bag that analyzes.
            wait_until(lambda: monitor.subscribed(PATH_TOPIC, graph.RECORDER.name),
                       monitor, children, stop, f'the recorder to subscribe to {PATH_TOPIC}')
            outcome = follow(monitor, children, stop, sim_timeout, rtf, log,
                             scenario.clear_after_blocked)
        except Interrupted:
            outcome = EXIT_INTERRUPTED
            log('demo: interrupted: stopping the nodes')
        except DemoError as exc:
            log(f'demo: error: {exc}')
            outcome = EXIT_ERROR
        finally:
            order = {n: i for i, n in enumerate(('controller', 'sim', 'path_publisher',
                                                 'recorder'))}
            codes = stop_children(sorted(children, key=lambda c: order[c.name]))
            if monitor is not None:
                monitor.close()
            atexit.unregister(cleanup)
        bad = {n: c for n, c in codes.items() if c != 0}
        if bad:
            log('demo: warning: node exit codes ' + ', '.join(f'{n} {c}' for n, c in bad.items()))
    if not (bag_dir / 'metadata.yaml').is_file():
        log(f'demo: no bag was written ({bag_dir}); see the logs in {log_dir}')
        return EXIT_ERROR
    log(f'demo: bag {bag_dir}')
    if analyze_bag:
        try:
            result = analyze.analyze_bag(
                bag_dir, bounds={'max_linear_vel': cfg.max_linear_vel,
                                 'min_linear_vel': cfg.v_lower,
                                 'max_angular_vel': cfg.max_angular_vel},
                goal_tolerance=max(0.1, 2.0 * cfg.xy_goal_tolerance))
        except (analyze.BagError, OSError, ValueError) as exc:
            log(f'demo: the bag cannot be analyzed: {exc}')
            return EXIT_ERROR if outcome == EXIT_OK else outcome
        for warning in result.warnings:
            log(f'demo: analyze: warning: {warning}')
        log(analyze.report(result))
    return outcome


class _Cleanup:
    """At exit: kill every child's process group that is still there."""

    def __init__(self, children: list[NodeProcess]) -> None:
        self.children = children

    def __call__(self) -> None:
        for child in self.children:
            child.kill()


# --------------------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``demo``."""
    parser = argparse.ArgumentParser(
        prog='demo', description='Run the simulated robot, path publisher, MPC controller and '
        'recorder as separate ROS processes on one scenario, then analyze the bag.')
    parser.add_argument('--scenario', choices=DEMO_SCENARIOS, default='seed',
                        help="scenario to run (default: seed, the seed's sine path; "
                        'map_frame: the figure-eight in the map frame, map -> odom '
                        'corrected half-way; obstacle: a box on a line, taken away after '
                        'the robot has stopped before it)')
    parser.add_argument('--real-time', action='store_true',
                        help='run at wall-clock speed (real-time factor 1)')
    parser.add_argument('--real-time-factor', type=float, default=DEFAULT_REAL_TIME_FACTOR,
                        help='simulated seconds per wall second (default %(default)g)')
    parser.add_argument('--output', type=Path, default=Path('bags'),
                        help='folder for the bag (a new folder in it; default ./bags)')
    parser.add_argument('--params-file', type=Path,
                        help='ROS parameters file for the controller; overrides the '
                        "scenario's configuration")
    parser.add_argument('--timeout', type=float,
                        help='give up after this many simulated seconds on the path '
                        "(default: the scenario's duration)")
    parser.add_argument('--domain-id', type=int, choices=range(0, 233), metavar='ID',
                        help='ROS_DOMAIN_ID (default: a free one in 1..100)')
    parser.add_argument('--no-analyze', action='store_true', help='do not analyze the bag')
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo from the command line; return its exit code."""
    args = build_parser().parse_args(argv)
    signals: list[int] = []

    def on_signal(signum: int, _frame: Any) -> None:
        signals.append(signum)

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return run_demo(args.scenario, output=args.output, real_time=args.real_time,
                        real_time_factor=args.real_time_factor, params_file=args.params_file,
                        timeout=args.timeout, domain=args.domain_id,
                        analyze_bag=not args.no_analyze, stop_flag=lambda: bool(signals),
                        log=lambda text: print(text, flush=True))
    except DemoError as exc:
        print(f'demo: error: {exc}', file=sys.stderr)
        return EXIT_ERROR
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


if __name__ == '__main__':
    sys.exit(main())
