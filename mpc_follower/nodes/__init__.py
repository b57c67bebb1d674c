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
ROS 2 nodes of mpc_follower, and how their processes take SIGINT and SIGTERM.

A node process ends on SIGINT (Ctrl-C) or SIGTERM with exit code 0 and no traceback, at
any moment of its life:

* While the node module is still being imported (rclpy, numpy, scipy, osqp: about 0.3 s,
  before ``main`` runs): this package is imported first, and when the process is one of the
  node console scripts (``NODE_SCRIPTS``, the script name of ``__main__``) it installs
  handlers that only record the signal (raising there would break the import of a C
  extension half-way). ``main`` then returns 0 at once, before ``rclpy.init``. Other
  importers (tests, tools, ``python -c``) keep their own handling. This package imports no
  ROS module, so that it is in place before rclpy is.
* From the first line of ``main`` on (``runner.run_node``): ``StopSignals`` records the
  signals (taking over those recorded during the imports), and the node stops between two
  callbacks (the controller publishes zero, the recorder finishes the bag), also when the
  signal came during ``rclpy.init`` or the node's construction.

Not covered: the Python start-up before this package is imported (the interpreter's own
start and the ROS wheels' re-exec, the first 20 ms or so) and the interpreter's teardown
after ``main`` returned, where Python's default handling applies.
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType
from typing import Any

NODE_SCRIPTS = frozenset({'controller', 'sim', 'path_publisher', 'recorder'})
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StartupSignals:
    """A signal handler that records the stop signals received while a node starts."""

    def __init__(self) -> None:
        self.received: list[int] = []

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.received.append(signum)


def install_startup_handlers(script: str | None = None) -> StartupSignals | None:
    """
    Record SIGINT and SIGTERM while a node console script imports its module.

    Only for a process whose ``__main__`` is one of ``NODE_SCRIPTS`` (``script`` overrides
    the name) and whose SIGINT handler is still Python's default; returns the handler
    installed, or None.
    """
    if script is None:
        main_file = getattr(sys.modules.get('__main__'), '__file__', None) or ''
        script = os.path.basename(main_file)
    if script not in NODE_SCRIPTS:
        return None
    if signal.getsignal(signal.SIGINT) is not signal.default_int_handler:
        return None
    handler = StartupSignals()
    for signum in STOP_SIGNALS:
        signal.signal(signum, handler)
    return handler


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


install_startup_handlers()
