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
ROS 2 nodes of mpc_follower, their console scripts, and how they take SIGINT and SIGTERM.

A node process ends on SIGINT (Ctrl-C) or SIGTERM with exit code 0 and no traceback, at
any moment of its life:

* The console scripts (setup.py) enter here, at ``controller_script()``, ``sim_script()``,
  ``path_publisher_script()``, ``recorder_script()``, ``excite_script()`` and
  ``lifecycle_controller_script()`` (not named as the modules, which they would hide): this
  package imports no ROS module, so the first thing that runs installs handlers that only
  record the signal (``StartupSignals``; raising there would break the import of a C
  extension half-way), then the script's module is imported and its ``main`` runs. That
  module imports no rclpy (``--help`` answers without it); the node's module
  (``controller_node``, ``sim_node``...: rclpy, numpy, scipy, osqp, about 0.3 s) is imported
  when the node is built. A signal recorded so far makes ``main`` return 0 at once, before
  ``rclpy.init``. Importing a node module (tests, tools, ``python -c``) changes no signal
  handling.
* From the first line of a node's ``main`` on (``runner.run_node``): ``StopSignals`` records
  the signals (taking over those recorded during the imports), and the node stops between two
  callbacks (the controller publishes zero, the recorder finishes the bag), also when the
  signal came during ``rclpy.init`` or the node's construction.

Not covered: the Python start-up before the console script runs (the interpreter's own start
and the ROS wheels' re-exec, the first 20 ms or so) and the interpreter's teardown after
``main`` returned, where Python's default handling applies.

``STARTUP_PAUSE_ENV`` is a test hook: set to a phase name (``STARTUP_PHASES``), the process
writes ``startup phase: <name>`` to stderr there and waits (at most ``STARTUP_PAUSE_MAX``
s) until a stop signal is recorded, so that a test can signal it in that phase for sure;
set to ``STARTUP_REPORT`` it says every phase and does not wait.
"""

from __future__ import annotations

import importlib
import os
import signal
import sys
import time
from types import FrameType
from typing import Any, Callable

from mpc_follower.ros_domain import refuse_bad_domain

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STARTUP_PAUSE_ENV = 'MPC_FOLLOWER_STARTUP_PAUSE'
# Where the hook can pause: before the node module is imported, after rclpy.init, after
# the node is built (before it spins).
STARTUP_PHASES = ('imports', 'rclpy_init', 'node_built')
STARTUP_PAUSE_MAX = 30.0    # s
STARTUP_REPORT = 'report'   # STARTUP_PAUSE_ENV value: say each phase, do not wait


class StartupSignals:
    """A signal handler that records the stop signals received while a node starts."""

    def __init__(self) -> None:
        self.received: list[int] = []

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)


class StopSignals:
    """
    Record SIGINT and SIGTERM instead of raising, while the ``with`` block runs.

    ``requested`` is the first signal number received (None before), counting those that a
    ``StartupSignals`` handler recorded before the block; the previous handlers are
    restored when the block ends.
    """

    def __init__(self) -> None:
        self.received: list[int] = []
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> int | None:
        """Return the first stop signal received, or None."""
        return self.received[0] if self.received else None

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)

    def __enter__(self) -> 'StopSignals':
        self._previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        startup = {id(h): h for h in self._previous.values() if isinstance(h, StartupSignals)}
        for handler in startup.values():
            self.received.extend(handler.received)
        return self

    def __exit__(self, *exc: Any) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)


def startup_pause(phase: str, stopped: Callable[[], bool]) -> None:
    """At ``phase`` named by ``STARTUP_PAUSE_ENV``: say so, wait until ``stopped()``."""
    wanted = os.environ.get(STARTUP_PAUSE_ENV)
    if wanted == STARTUP_REPORT:
        print(f'startup phase: {phase}', file=sys.stderr, flush=True)
    if wanted != phase:
        return
    print(f'startup phase: {phase}', file=sys.stderr, flush=True)
    deadline = time.monotonic() + STARTUP_PAUSE_MAX
    while not stopped() and time.monotonic() < deadline:
        time.sleep(0.01)


def console_script(module: str) -> int:
    """
    Run node module ``mpc_follower.nodes.<module>``'s ``main``; stop signals recorded first.

    The handlers go in before the module (and rclpy with it) is imported; ``main`` takes the
    recorded signals over (``StopSignals``). A ``ROS_DOMAIN_ID`` that Fast DDS cannot take
    ends the process first (``ros_domain``, exit code 2).
    """
    refuse_bad_domain(module)
    handler = StartupSignals()
    for signum in STOP_SIGNALS:
        signal.signal(signum, handler)
    startup_pause('imports', lambda: bool(handler.received))
    return importlib.import_module(f'mpc_follower.nodes.{module}').main()


def controller_script() -> int:
    """Console script ``controller``."""
    return console_script('controller')


def lifecycle_controller_script() -> int:
    """Console script ``lifecycle_controller``: the controller as a managed lifecycle node."""
    return console_script('lifecycle_controller')


def sim_script() -> int:
    """Console script ``sim``."""
    return console_script('sim')


def path_publisher_script() -> int:
    """Console script ``path_publisher``."""
    return console_script('path_publisher')


def recorder_script() -> int:
    """Console script ``recorder``."""
    return console_script('recorder')


def excite_script() -> int:
    """Console script ``excite``."""
    return console_script('excite')
