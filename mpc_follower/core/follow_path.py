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
Nav2's FollowPath rules without ROS: error codes, plugin names and the speed limit.

The ``follow_path`` action server (``nodes/follow_path_server.py``) asks this module what a
tick means for the goal that runs (``failure``: the follower's or the node's status string
to one of Nav2's error codes, or None while the goal goes on), whether a goal names plugins
this controller has (``plugin_error``), and what a ``nav2_msgs/SpeedLimit`` does to the
configuration (``speed_cap``, ``speed_limited``). The codes are those of
``nav2_msgs/action/FollowPath`` (Jazzy, 1.3.13); docs/nav2.md has the table.

Statuses are matched by their string values, so a status the follower does not have yet
(``no_progress``, the progress watch's) maps to its code once it exists and never matters
before.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from mpc_follower.core.config import MpcConfig

# nav2_msgs/action/FollowPath Result error codes (the message's constants).
NONE = 0
UNKNOWN = 100
INVALID_CONTROLLER = 101
TF_ERROR = 102
INVALID_PATH = 103
PATIENCE_EXCEEDED = 104
FAILED_TO_MAKE_PROGRESS = 105
NO_VALID_CONTROL = 106
CONTROLLER_TIMED_OUT = 107

# The plugin names a goal may give (empty: the one there is), as Nav2's defaults.
CONTROLLER_ID = 'FollowPath'
GOAL_CHECKER_ID = 'general_goal_checker'
PROGRESS_CHECKER_ID = 'progress_checker'

# A status (core.Status value, or the controller node's own when it has no command) that
# ends the goal, with the code it ends with and why. Every other status lets it go on.
_FAILURES: dict[str, tuple[int, str]] = {
    'solver_failed': (NO_VALID_CONTROL, 'the MPC found no command and its fallback is spent'),
    'invalid_pose': (TF_ERROR, "the robot's pose is not finite"),
    'tf_error': (TF_ERROR, "the robot cannot be placed in the path's frame"),
    'no_path': (UNKNOWN, 'the controller lost the path'),
    'controller_error': (UNKNOWN, 'the controller raised an error'),
    'stale_scan': (CONTROLLER_TIMED_OUT, 'the laser scan is stale (scan_timeout)'),
    # As controller_server when its costmap is not current within costmap_update_timeout.
    'stale_costmap': (CONTROLLER_TIMED_OUT, 'the local costmap is stale (costmap_timeout)'),
    'no_progress': (FAILED_TO_MAKE_PROGRESS, 'the robot made no progress'),
}


@dataclass(frozen=True)
class Outcome:
    """How a goal ends: Nav2's error code and a message (code 0: no error)."""

    code: int
    message: str = ''


def failure(status: str, detail: str = '') -> Outcome | None:
    """Return how a goal ends on ``status`` (a status string), or None: it goes on."""
    entry = _FAILURES.get(str(status))
    if entry is None:
        return None
    code, why = entry
    return Outcome(code, f'{why}: {detail}' if detail else why)


def failure_statuses() -> dict[str, int]:
    """Return every status that ends a goal, with its code (for docs and tests)."""
    return {status: code for status, (code, _) in _FAILURES.items()}


def plugin_error(controller_id: str, goal_checker_id: str, progress_checker_id: str,
                 controllers: tuple[str, ...] = (CONTROLLER_ID,),
                 goal_checkers: tuple[str, ...] = (GOAL_CHECKER_ID,),
                 progress_checkers: tuple[str, ...] = (PROGRESS_CHECKER_ID,)
                 ) -> Outcome | None:
    """
    Return why a goal's plugin names are refused (Nav2's code), or None: they are fine.

    Empty means the one configured, as controller_server takes it when it has one; an
    unknown controller is INVALID_CONTROLLER (101), an unknown checker UNKNOWN (100).
    """
    if controller_id and controller_id not in controllers:
        return Outcome(INVALID_CONTROLLER, f"no controller '{controller_id}' (there is "
                                           f"{', '.join(controllers)})")
    for kind, name, known in (('goal checker', goal_checker_id, goal_checkers),
                              ('progress checker', progress_checker_id, progress_checkers)):
        if name and name not in known:
            return Outcome(UNKNOWN, f"no {kind} '{name}' (there is {', '.join(known)})")
    return None


def speed_cap(desired_linear_vel: float, speed_limit: float, percentage: bool) -> float | None:
    """
    Return the cap on the reference speed a SpeedLimit asks for (m/s), None for no limit.

    ``speed_limit`` 0 is no limit; a percentage is of ``desired_linear_vel`` (as Nav2's
    Regulated Pure Pursuit applies it), otherwise it is in m/s. Raises ``ValueError`` for a
    negative or non-finite value.
    """
    limit = float(speed_limit)
    if not math.isfinite(limit) or limit < 0.0:
        raise ValueError(f'speed_limit: must be a finite number >= 0, got {speed_limit!r}')
    if limit == 0.0:
        return None
    return desired_linear_vel * limit / 100.0 if percentage else limit


def speed_limited(cfg: MpcConfig, cap: float | None) -> MpcConfig:
    """
    Return ``cfg`` with ``desired_linear_vel`` capped at ``cap`` (m/s; None: ``cfg`` as is).

    A cap never raises the speed above ``desired_linear_vel``, and never lowers it below
    ``min_linear_vel`` (the configuration's own floor without reversing) or 1 mm/s.
    """
    if cap is None or cap >= cfg.desired_linear_vel:
        return cfg
    floor = 1e-3 if cfg.allow_reversing else max(cfg.min_linear_vel, 1e-3)
    return cfg.replace(desired_linear_vel=max(cap, floor))
