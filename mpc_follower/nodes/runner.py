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
The ``main`` of every node here: help, init, construct, spin until SIGINT/SIGTERM, shut down.

``run_node`` answers ``-h``/``--help`` (anywhere on the command line, also after
``--ros-args``) with the node's ``NodeInfo`` (what it does, its topics, its parameters)
without importing rclpy (this module imports it only past the help and the params file
check: a node module that imports it lazily too answers ``--help`` without it); a params
file that does not exist or does not parse, unknown ROS arguments and refused parameters are
one line ``<prog>: <reason>`` on stderr and exit code 1.

Signals are handled by ``mpc_follower.nodes.StopSignals`` (a flag, checked between two
callbacks) from before ``rclpy.init`` on, rclpy's own handlers are not installed; see the
``mpc_follower.nodes`` docstring for the start-up.

Profiling: with ``MPC_FOLLOWER_PROFILE=/path/out.prof`` in the environment, the spin runs
under ``cProfile`` (timer: the main thread's CPU time, so waiting for work counts nothing)
and the statistics are written to that file when the node stops (``pstats`` reads them;
``footprint --breakdown`` sums them up); SIGUSR1 writes them and starts over. Unset,
nothing is profiled and nothing costs more.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
import importlib
import os
import re
import sys
import textwrap
import time
from typing import Any, Callable, Iterator, Mapping, NamedTuple, Sequence, TYPE_CHECKING

from mpc_follower.nodes import startup_pause, StopSignals

if TYPE_CHECKING:   # rclpy is imported by run_node, after the help and the argument checks
    from rclpy.node import Node

SPIN_PERIOD = 0.1   # s: longest wait for work, so a stop signal is acted on within it
HELP_FLAGS = ('-h', '--help')
PROFILE_ENV = 'MPC_FOLLOWER_PROFILE'   # file to write the spin's cProfile statistics to


class Topic(NamedTuple):
    """One topic of a node, for its help: 'in' or 'out', name, message type, remark."""

    direction: str
    name: str
    msg_type: str
    remark: str = ''


def _format_default(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'"
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(_format_default(v) for v in value) + ']'
    return repr(value) if isinstance(value, float) else str(value)


@dataclass(frozen=True)
class NodeInfo:
    """What ``--help`` says about a node: program, summary, topics, parameters, epilog."""

    prog: str
    summary: str
    topics: Sequence[Topic]
    parameters: Sequence[tuple[str, Any, str]]   # (name, default, meaning)
    epilog: str = ''    # printed as it is after the parameters (e.g. a file format)

    def help_text(self) -> str:
        """Return the help text."""
        wrap = textwrap.TextWrapper(width=99, initial_indent='      ',
                                    subsequent_indent='      ')
        lines = [f'usage: {self.prog} [-h] [--ros-args [-p NAME:=VALUE ...] '
                 '[--params-file FILE] [-r FROM:=TO ...]]', '']
        lines += textwrap.wrap(' '.join(self.summary.split()), 99) + ['', 'topics:']
        width = max(len(t.name) for t in self.topics)
        kinds = max(len(t.msg_type) for t in self.topics)
        for t in self.topics:
            lines.append(f'  {t.direction:<3} {t.name:<{width}}  {t.msg_type:<{kinds}}'
                         + (f'  {t.remark}' if t.remark else ''))
        lines += ['', 'parameters (name = default):']
        for name, default, meaning in self.parameters:
            lines.append(f'  {name} = {_format_default(default)}')
            lines += wrap.wrap(meaning)
        if self.epilog:
            lines += ['', self.epilog.rstrip('\n')]
        return '\n'.join(lines) + '\n'


class NodeModule:
    """
    A node's module, imported when first needed (rclpy with it), and its node built.

    A console-script module (``controller``, ``sim``...) answers ``--help`` without rclpy:
    ``run_node(NODE.build, ..., before_init=NODE.load)``, and forwards the node module's names
    with ``def __getattr__(name): return NODE.attribute(__name__, name)``.
    """

    def __init__(self, module: str, node_class: str) -> None:
        self.module, self.node_class = module, node_class

    def load(self) -> Any:
        """Import the node module (rclpy with it): past the help, before ``rclpy.init``."""
        return importlib.import_module(self.module)

    def build(self) -> Any:
        """Build the node; rclpy's refusals of a parameter become a ValueError."""
        from rclpy.exceptions import ParameterException

        try:
            return getattr(self.load(), self.node_class)()
        except ParameterException as exc:
            raise ValueError(str(exc)) from None

    def attribute(self, owner: str, name: str) -> Any:
        """Return ``name`` of the node module, for the module ``owner``'s ``__getattr__``."""
        if name.startswith('__'):
            raise AttributeError(f'module {owner!r} has no attribute {name!r}')
        try:
            return getattr(self.load(), name)
        except AttributeError:
            raise AttributeError(f'module {owner!r} has no attribute {name!r}') from None


def wants_help(argv: Sequence[str]) -> bool:
    """Return whether ``-h`` or ``--help`` is among the arguments (argv[0] aside)."""
    return any(arg in HELP_FLAGS for arg in argv[1:])


def params_file_problem(argv: Sequence[str]) -> str:
    """Return why a ``--params-file`` of the ROS arguments cannot be read ('' if none)."""
    in_ros = False
    for k, arg in enumerate(argv):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file':
            if k + 1 >= len(argv):
                return '--params-file needs a file name'
            path = argv[k + 1]
            if not os.path.exists(path):
                return f"params file '{path}' does not exist"
            if not os.path.isfile(path) or not os.access(path, os.R_OK):
                return f"params file '{path}' is not a readable file"
    return ''


def rcl_error_line(exc: BaseException) -> str:
    """Return rclpy.init's error as one line, without rcl's source locations."""
    text = ' '.join(str(exc).split())
    text = re.sub(r'(, at /\S+:\d+)+', '', text)
    parse = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)", text)
    if parse:
        return f"cannot parse params file '{parse.group(1)}': {parse.group(2).rstrip('. ')}"
    return f'cannot start: {text}'


def make_executor(events: bool = False, context: Any = None) -> Any:
    """
    Return the executor a node spins: the SingleThreadedExecutor, or the EventsExecutor.

    ``events``: rclpy's EventsExecutor (``rclpy.experimental``, in Jazzy's rclpy; the
    SingleThreadedExecutor where it is missing). It dispatches each message, timer and
    request from C++, where the SingleThreadedExecutor builds its wait set again in Python at
    every wake-up (a lockstep ``sim`` wakes for each command and sends three messages: the
    node processes of the closed-loop seed test over DDS took 19-23 CPU s with it, 26-28
    without). It runs every subscription's callback, so the controller, whose
    tick takes odometry, scans and TF itself (``polled.TakenByTheTick``), keeps the
    SingleThreadedExecutor, and so does its action server's thread. So do the recorder (with
    Jazzy's EventsExecutor, a raw subscription made while spinning ended the spin with
    "SystemError: null argument to internal routine"), and the nodes with timers on simulated
    time (``path_publisher``'s republish timer stopped firing in two runs of three;
    rclcpp's events executor has no simulated time either, ros2/rclcpp#2457): only ``sim``,
    whose timers are on the steady clock and which publishes ``/clock`` itself, uses it.
    ``context``: the executor's (rclpy's default one if None).
    """
    from rclpy.executors import SingleThreadedExecutor
    if events:
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            pass
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_until_stopped(executor: Any, stop: StopSignals,
                       period: float = SPIN_PERIOD) -> None:
    """Spin ``executor`` until ``stop`` records a signal or its context shuts down."""
    from rclpy.executors import ExternalShutdownException
    try:
        while executor.context.ok() and stop.requested is None:
            executor.spin_once(timeout_sec=period)
    except ExternalShutdownException:
        pass


@contextlib.contextmanager
def profiled(environ: Mapping[str, str] | None = None) -> Iterator[None]:
    """
    Profile the block with cProfile when ``PROFILE_ENV`` names a file; dump there at exit.

    The timer is the calling thread's CPU time (``time.thread_time``): only that thread is
    profiled, and time spent blocked (the executor waiting for work) counts nothing.
    SIGUSR1 writes the statistics so far to the file and starts them over (a harness
    leaves out the start-up so, and takes the statistics of a window). The file is replaced
    whole (written aside, then renamed). Without ``PROFILE_ENV`` this does nothing.
    """
    path = (os.environ if environ is None else environ).get(PROFILE_ENV, '')
    if not path:
        yield
        return
    import cProfile
    import signal
    current = [cProfile.Profile(time.thread_time)]

    def dump() -> None:
        current[0].disable()
        current[0].dump_stats(path + '.part')
        os.replace(path + '.part', path)

    def restart(signum: int, frame: Any) -> None:
        dump()
        current[0] = cProfile.Profile(time.thread_time)
        current[0].enable()

    previous = signal.signal(signal.SIGUSR1, restart)
    current[0].enable()
    try:
        yield
    finally:
        signal.signal(signal.SIGUSR1, previous)
        dump()


def run_node(make_node: Callable[[], Node], args: list[str] | None = None, *,
             info: NodeInfo, errors: tuple[type[BaseException], ...] = (),
             error_prefix: str = '',
             on_stop: Callable[[Any, int | None], None] | None = None,
             before_init: Callable[[], Any] | None = None, events: bool = False) -> int:
    """
    Run the node ``make_node()`` builds until SIGINT or SIGTERM; return the exit code.

    ``args`` are the whole command line (default ``sys.argv``). ``-h``/``--help`` prints
    ``info.help_text()`` and gives 0. A params file that is missing or does not parse, unknown
    ROS arguments, or an exception of ``errors`` while building the node (bad parameters, a
    bag that exists) is one line ``<prog>: <error_prefix><reason>`` on stderr and gives 1.
    Otherwise the node spins until a stop signal; then ``on_stop(node, signal number or
    None)`` runs (zero command, finish the bag), the node is destroyed, rclpy shut down, and
    the code is 0. A signal during the module imports returns 0 before ``rclpy.init``, one
    during ``rclpy.init`` before the node is built.

    ``before_init()`` runs past the help and the params-file check, before ``rclpy.init``:
    the node module's imports (a console-script module that imports no rclpy). Imported
    after ``rclpy.init`` instead, they delay the node's discovery of the other participants:
    ``excite`` then missed a publisher that was already there (test_excite.py).

    ``events``: spin rclpy's EventsExecutor where rclpy has it (``make_executor``).
    """
    argv = list(sys.argv if args is None else args)

    def fail(reason: str) -> int:
        print(f'{info.prog}: {reason}', file=sys.stderr, flush=True)
        return 1

    with StopSignals() as stop:
        if stop.requested is not None:
            return 0    # stopped while the module was imported: nothing started yet
        if wants_help(argv):
            sys.stdout.write(info.help_text())
            return 0
        problem = params_file_problem(argv)
        if problem:
            return fail(problem)
        if before_init is not None:
            before_init()
            if stop.requested is not None:
                return 0    # stopped while the node module was imported
        import rclpy
        import rclpy.executors   # noqa: F401 (make_executor's, imported before rclpy.init)
        import rclpy.logging
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.signals import SignalHandlerOptions
        # rcl logs its own "Failed to parse global arguments" before raising: the line here
        # says it all (unless the command line sets log levels: those stay as given).
        quiet = '--log-level' not in argv
        if quiet:
            rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.UnknownROSArgsError as exc:
            return fail(f'unknown ROS arguments: {exc} (see {info.prog} --help)')
        except _rclpy.RCLError as exc:
            return fail(rcl_error_line(exc))
        finally:
            if quiet:
                rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.UNSET)
        startup_pause('rclpy_init', lambda: stop.requested is not None)
        if stop.requested is not None:
            rclpy.try_shutdown()
            return 0    # stopped during rclpy.init: the node is not built
        try:
            node = make_node()
        except errors as exc:
            rclpy.try_shutdown()
            return fail(f'{error_prefix}{exc}')
        from mpc_follower.nodes.parameters import warn_unknown_parameters
        warn_unknown_parameters(node)   # a typo in a params file is not silently ignored
        startup_pause('node_built', lambda: stop.requested is not None)
        executor = make_executor(events)
        executor.add_node(node)
        try:
            with profiled():
                spin_until_stopped(executor, stop)
        finally:
            if on_stop is not None:
                on_stop(node, stop.requested)
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown()
    return 0
