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
A node's logger whose ``throttle_duration_sec`` is decided before rclpy looks for the caller.

rclpy's logger finds its caller on every call, also one its throttle then drops
(``inspect.getframeinfo`` and ``os.path.realpath`` on each frame: about 5 ms on a loaded
machine, 70 % of an idle controller tick that logs "waiting for odometry" throttled).
``GatedLogger`` keeps the throttle itself, per call site (code object and line of the
caller, read from the frame: no file access), with rclpy's semantics: the first call logs,
then none until ``throttle_duration_sec`` s (steady clock) have passed since the last one
logged. A call that passes goes on to rclpy's logger without the throttle argument; this
module is registered as an internal caller of rclpy's (the list rclpy keeps for that), so
the record still names the real caller's file, function and line. Other arguments
(``once``, ``skip_first``) go to rclpy as they are.
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import Any

THROTTLE = 'throttle_duration_sec'


def _register_as_internal_caller() -> None:
    """Have rclpy's caller lookup skip this file (it keeps a list for third parties)."""
    try:
        from rclpy.impl import rcutils_logger
        callers = rcutils_logger._internal_callers
    except (ImportError, AttributeError):   # another rclpy: the records name this file
        return
    here = os.path.realpath(__file__)
    if here not in callers:
        callers.append(here)


class GatedLogger:
    """``logger`` with its throttled calls dropped here, at the cost of a dict look-up."""

    def __init__(self, logger: Any) -> None:
        _register_as_internal_caller()
        self._logger = logger
        self._next: dict[tuple[Any, int], float] = {}   # call site -> steady time it opens

    def _due(self, kwargs: dict[str, Any]) -> bool:
        """Return whether the caller's caller may log now; take the throttle from ``kwargs``."""
        period = kwargs.pop(THROTTLE, None)
        if period is None:
            return True
        frame = sys._getframe(2)
        site = (frame.f_code, frame.f_lineno)
        now = time.monotonic()
        if now < self._next.get(site, -math.inf):
            return False
        self._next[site] = now + float(period)
        return True

    def debug(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at DEBUG unless its throttle holds."""
        return self._due(kwargs) and self._logger.debug(message, **kwargs)

    def info(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at INFO unless its throttle holds."""
        return self._due(kwargs) and self._logger.info(message, **kwargs)

    def warning(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at WARN unless its throttle holds."""
        return self._due(kwargs) and self._logger.warning(message, **kwargs)

    def warn(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at WARN unless its throttle holds (rclpy's older name)."""
        return self._due(kwargs) and self._logger.warning(message, **kwargs)

    def error(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at ERROR unless its throttle holds."""
        return self._due(kwargs) and self._logger.error(message, **kwargs)

    def fatal(self, message: str, **kwargs: Any) -> bool:
        """Log ``message`` at FATAL unless its throttle holds."""
        return self._due(kwargs) and self._logger.fatal(message, **kwargs)

    def __getattr__(self, name: str) -> Any:
        """Everything else (name, get_child, set_level, log ...) is the wrapped logger's."""
        return getattr(self._logger, name)
