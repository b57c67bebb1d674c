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
The follower's phases: one state machine, decided each tick in one place (``PhaseMachine``).

Each tick the follower gathers what it sees (``Situation``: the pose, the path, the speed
limit, where the robot is against the goal, its last command, odometry's twist) and the
machine decides the phase; the follower then runs that phase's step. The machine holds the
phase's memory: the goal latches, the ticks counted near the goal and the progress watch.

=================  ===========================================================================
phase              when (checked in this order; the first that holds wins)
=================  ===========================================================================
STOPPED            the pose is invalid (``invalid_pose``), there is no path (``no_path``)
GOAL_REACHED       the goal was reached (latched until a new path); also on the tick where
                   ``reached_goal_position`` (no goal heading) or ``reached_goal_heading``
                   first holds (both only while odometry says the robot has stopped)
STOPPED            no progress (``no_progress``, latched until a new path; with its reason)
STOPPED            the speed limit is ~0 (``blocked``)
ROTATE_TO_GOAL     the goal position is reached (latched) and there is a goal heading
ROTATE_TO_PATH     ``use_rotate_to_heading``: from the path's first tick not stopped, off its
                   last section's tolerance, whose heading error to the path exceeds
                   ``rotate_to_heading_min_angle``, until it is within 0.1 rad (latched)
STOPPED            the progress watch fires away from the goal or during a re-approach
                   (``no_progress``, latched from then on)
RE_APPROACH        latched from ``should_re_approach`` (level with the path's end, outside
                   xy_goal_tolerance: the goal passed or missed) or the progress watch
                   firing near the goal (``re_approaching``)
APPROACH           on the last section, within ``xy_goal_tolerance`` of the path's end
TRACKING           otherwise
=================  ===========================================================================

TRACKING and APPROACH run the same step (the MPC along the path; the window slows to the
goal): APPROACH is where the goal may be declared. A failed solve stops from either of them
(STOPPED, ``solver_failed``). ROTATE_TO_GOAL turns in place with ``turn_step``'s profile;
RE_APPROACH brakes to a stop, turns in place to the goal and drives to it
(``re_approach_step``). ROTATE_TO_PATH turns in place with the same profile, at most
``rotate_to_heading_angular_vel``, to the heading the path is driven with at the robot's
progress (status ``ok``), then hands over to TRACKING. Both turns stop commanding early by
the turn the lagging actual rate still has in it (``turn_step``'s ``lag``). The progress
watch (``ProgressWatch``) runs in TRACKING, APPROACH and RE_APPROACH and starts over in the
other phases.
"""

from __future__ import annotations

from dataclasses import dataclass
import enum
import math

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.model import exact_step, wrap_angle

FloatArray = NDArray[np.float64]

# Turning to the goal heading plans with this share of max_angular_accel: at half of it the
# profile w = sqrt(2 a |e|) sampled at dt never asks for more than the bound's step.
TURN_ACCEL = 0.5
# Within this of pi from the goal heading, the robot keeps turning the way it turns (either
# way is as short; a heading error that wraps round must not reverse the turn).
_KEEP_TURNING = math.pi - 0.05


class Status(str, enum.Enum):
    """What the follower did this tick."""

    OK = 'ok'
    NO_PATH = 'no_path'
    INVALID_POSE = 'invalid_pose'
    GOAL_REACHED = 'goal_reached'
    FALLBACK = 'fallback'
    SOLVER_FAILED = 'solver_failed'
    ROTATING_TO_GOAL = 'rotating_to_goal'    # at the goal position, turning to its heading
    BLOCKED = 'blocked'                      # the speed limit is ~0: stopped
    RE_APPROACHING = 're_approaching'        # the goal passed or missed: driving back to it
    NO_PROGRESS = 'no_progress'              # stopped: no progress (Command.reason says why)

    @staticmethod
    def is_stop(status: 'Status') -> bool:
        """Whether the status commands v = w = 0."""
        return status in _STOPS

    def __str__(self) -> str:
        return self.value


_STOPS = frozenset({Status.NO_PATH, Status.INVALID_POSE, Status.GOAL_REACHED,
                    Status.SOLVER_FAILED, Status.BLOCKED, Status.NO_PROGRESS})


class Phase(str, enum.Enum):
    """The follower's phase this tick (the module's table says when each holds)."""

    TRACKING = 'tracking'                # the MPC along the path
    APPROACH = 'approach'                # the MPC, within xy_goal_tolerance of the goal
    ROTATE_TO_GOAL = 'rotate_to_goal'    # at the goal position: turning in place to its heading
    ROTATE_TO_PATH = 'rotate_to_path'    # at the start: turning in place to the path's heading
    RE_APPROACH = 're_approach'          # the goal passed or missed: turn to it, drive to it
    GOAL_REACHED = 'goal_reached'        # stopped at the goal until a new path
    STOPPED = 'stopped'                  # stopped this tick; the status says why

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Situation:
    """What decides the phase: one tick's view of the robot against the path and the goal."""

    pose_valid: bool = True
    has_path: bool = True
    blocked: bool = False          # the speed limit is below BLOCKED_SPEED
    near_end: bool = False         # on the last section, within xy_goal_tolerance of the end
    #                                 in arc length
    to_goal: float = math.inf      # distance from the robot to the goal position (m)
    level_with_goal: bool = False  # progress at the path's end (within 1e-6 m)
    slow: bool = False             # a zero command is within the acceleration bounds
    heading_error: float | None = None   # the goal heading less the yaw (rad); None: none
    # use_rotate_to_heading: the path's heading at the robot's progress (the one it is driven
    # with) less the yaw (rad); None: not asked.
    path_heading_error: float | None = None
    # Measured (odometry's twist): |v| above trans_stopped_velocity, |w| above
    # rot_stopped_velocity. False where not measured (the last command decides, as before).
    moving: bool = False
    turning: bool = False
    # The progress watch: the tick's time (s), the robot's position (m), and the distance to
    # the goal (m) where the goal is near along the path (the last section, within
    # max(xy_goal_tolerance, required_movement_radius) of its end), else inf.
    t: float = 0.0
    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    goal_near: float = math.inf


@dataclass(frozen=True)
class Decision:
    """The phase of this tick and, where the phase fixes it, the status."""

    phase: Phase
    status: Status | None = None   # None: the phase's step decides (TRACKING, APPROACH)
    reason: str = ''               # why it stopped (NO_PROGRESS)


# A gap longer than this (s) between two ticks (the node stopped asking: stale odometry, no
# scan) starts the progress watch over.
_WATCH_GAP = 1.0
# Away from the goal, turning by more than this (rad) is progress too (a slow turn in place at
# a sharp corner).
_TURNED = 0.5
# The turn in place to the path hands over to the MPC within this of the path's heading (rad).
_ON_PATH_HEADING = 0.1


class ProgressWatch:
    """
    Nav2's SimpleProgressChecker: the robot must move ``radius`` within ``allowance`` s.

    Away from the goal, turning by more than 0.5 rad counts too (a slow turn in place at a
    sharp corner). Near the goal (``goal_near`` within ``radius`` when the watch started),
    moving is not enough: the distance to the goal must shrink, by half its excess over the
    tolerance (at least 1 mm). Each progress starts the watch over from there.
    """

    def __init__(self, cfg: MpcConfig) -> None:
        """Watch with ``cfg``'s radius and allowance (an allowance of 0: never fires)."""
        self.configure(cfg)
        self.reset()

    def configure(self, cfg: MpcConfig) -> None:
        """Use ``cfg`` from the next check on."""
        self.radius = cfg.required_movement_radius
        self.allowance = cfg.movement_time_allowance
        self._tol = cfg.xy_goal_tolerance

    def reset(self) -> None:
        """Start over at the next check."""
        self._base: tuple[float, ...] | None = None   # t, x, y, yaw, to goal
        self._last = -math.inf

    def check(self, s: Situation) -> str:
        """Return why there is no progress ('' while there is, or the watch is off)."""
        if self.allowance <= 0.0:
            return ''
        gap = s.t - self._last
        self._last = s.t
        base = self._base
        if base is None or not 0.0 <= gap <= _WATCH_GAP:
            self._base = (s.t, s.x, s.y, s.yaw, s.goal_near)
            return ''
        t0, x0, y0, yaw0, d0 = base
        if d0 <= self.radius:
            progressed = s.goal_near < d0 - max(0.5 * (d0 - self._tol), 1e-3)
        else:
            progressed = math.hypot(s.x - x0, s.y - y0) > self.radius or \
                abs(float(wrap_angle(s.yaw - yaw0))) > _TURNED
        if progressed:
            self._base = (s.t, s.x, s.y, s.yaw, s.goal_near)
            return ''
        if s.t - t0 < self.allowance:
            return ''
        if d0 <= self.radius:
            return (f'{d0:.3f} m from the goal, no nearer to it in {self.allowance:g} s '
                    '(movement_time_allowance)')
        return (f'moved less than {self.radius:g} m (required_movement_radius) in '
                f'{self.allowance:g} s (movement_time_allowance)')


class PhaseMachine:
    """
    Decide the follower's phase each tick (``step``); it holds the latches and the counters.

    The goal position counts as reached (``reached_goal_position``) once the robot is within
    xy_goal_tolerance of it, and either close to it (a quarter of the tolerance) or level
    with it (so that it does not stop at the rim of the tolerance circle while it can do
    better), and slow enough to stop within the acceleration bounds; after two seconds so
    close it counts anyway. The goal heading, likewise (``reached_goal_heading``): within
    yaw_goal_tolerance and slow enough, and either within a quarter of it or two seconds.
    Either only while the measured motion has stopped (``Situation.moving``, ``turning``).
    The goal passed (``should_re_approach``) or the progress watch firing near the goal
    starts a re-approach; the watch firing elsewhere, or during the re-approach, stops with
    ``no_progress`` (latched until a new path).
    """

    def __init__(self, cfg: MpcConfig) -> None:
        """Decide with ``cfg``'s tolerances and rate."""
        self.watch = ProgressWatch(cfg)
        self.configure(cfg)
        self.reset()

    def configure(self, cfg: MpcConfig) -> None:
        """Use ``cfg`` from the next step on (the latches and counters are kept)."""
        self._xy_tol = cfg.xy_goal_tolerance
        self._yaw_tol = cfg.yaw_goal_tolerance
        self._patience = 2.0 * cfg.controller_frequency     # two seconds of ticks
        self._rotate_min = cfg.rotate_to_heading_min_angle
        self.watch.configure(cfg)

    def reset(self) -> None:
        """Forget the latches and counters (a new path, or none)."""
        self.goal = False              # the goal is reached (latched)
        self.at_goal = False           # the goal position is reached (latched; goal heading)
        self.re_approach = False       # re-approaching the goal (latched)
        self.no_progress = ''          # why there was no progress (latched; '' none)
        self._near_goal = 0            # ticks within the goal position's tolerance
        self._near_heading = 0         # ticks within the goal heading's tolerance
        self.started = False           # the path's first tick not stopped has been decided
        self.to_path = False           # turning in place to the path's heading (latched)
        self.watch.reset()

    def step(self, s: Situation) -> Decision:
        """Return this tick's phase for the situation ``s`` (the one transition function)."""
        if not s.pose_valid:
            return Decision(Phase.STOPPED, Status.INVALID_POSE)
        if not s.has_path:
            return Decision(Phase.STOPPED, Status.NO_PATH)
        if self.reached_goal_position(s):
            if s.heading_error is None:
                self.goal = True
            else:
                self.at_goal = True
        if self.goal:
            return Decision(Phase.GOAL_REACHED, Status.GOAL_REACHED)
        if self.no_progress:
            return Decision(Phase.STOPPED, Status.NO_PROGRESS, self.no_progress)
        if s.blocked:
            self.watch.reset()
            return Decision(Phase.STOPPED, Status.BLOCKED)
        if self.at_goal:
            self.watch.reset()
            if self.reached_goal_heading(s):
                self.goal = True
                return Decision(Phase.GOAL_REACHED, Status.GOAL_REACHED)
            return Decision(Phase.ROTATE_TO_GOAL, Status.ROTATING_TO_GOAL)
        if self.rotates_to_path(s):
            self.watch.reset()
            return Decision(Phase.ROTATE_TO_PATH, Status.OK)
        if not self.re_approach and self.should_re_approach(s):
            self._start_re_approach()
        why = self.watch.check(s)
        if why:
            if self.re_approach or s.goal_near > self.watch.radius:
                self.no_progress = why if not self.re_approach else f're-approach: {why}'
                if s.goal_near <= self._xy_tol and s.moving:
                    self.no_progress += (' (within the goal tolerance, but odometry says the '
                                         'robot still moves: trans_stopped_velocity)')
                return Decision(Phase.STOPPED, Status.NO_PROGRESS, self.no_progress)
            self._start_re_approach()
        if self.re_approach:
            return Decision(Phase.RE_APPROACH, Status.RE_APPROACHING)
        return Decision(Phase.APPROACH if s.near_end else Phase.TRACKING)

    def _start_re_approach(self) -> None:
        self.re_approach = True
        self._near_goal = 0
        self.watch.reset()

    def rotates_to_path(self, s: Situation) -> bool:
        """Whether the robot turns in place to the path's heading this tick (at the start)."""
        e = s.path_heading_error
        if not self.started:
            self.started = True
            self.to_path = e is not None and not s.near_end and abs(e) > self._rotate_min
        if self.to_path and (e is None or abs(e) <= _ON_PATH_HEADING):
            self.to_path = False
        return self.to_path

    def should_re_approach(self, s: Situation) -> bool:
        """Whether the goal is passed: level with the path's end, outside the tolerance."""
        return s.near_end and s.level_with_goal and s.to_goal > self._xy_tol

    def reached_goal_position(self, s: Situation) -> bool:
        """Whether the goal position counts as reached this tick (counts the ticks near it)."""
        if not s.near_end:
            return False
        tol = self._xy_tol
        if not (s.to_goal <= tol and (s.to_goal <= 0.25 * tol or s.level_with_goal)):
            return False
        self._near_goal += 1
        if s.moving or (s.turning and s.heading_error is None):
            return False
        return s.slow or self._near_goal >= self._patience

    def reached_goal_heading(self, s: Situation) -> bool:
        """Whether the goal heading counts as reached this tick (counts the ticks near it)."""
        e, tol = s.heading_error, self._yaw_tol
        if e is None or not (abs(e) <= tol and s.slow):
            return False
        self._near_heading += 1
        if s.moving or s.turning:
            return False
        return abs(e) <= 0.25 * tol or self._near_heading >= self._patience


def heading_error(goal_yaw: float, yaw: float, w: float) -> float:
    """Return ``goal_yaw`` less ``yaw`` (rad), the shortest way unless turning (w) past pi."""
    e = float(wrap_angle(goal_yaw - yaw))
    if abs(e) > _KEEP_TURNING and e * w < 0.0:
        e += math.copysign(2.0 * math.pi, w)
    return e


@dataclass(frozen=True)
class TurnLimits:
    """What a turn in place is bounded by (from the configuration; see ``turn_limits``)."""

    dv: float          # the largest change of v in a step (m/s)
    dw: float          # the largest change of w in a step (rad/s)
    w_max: float       # max_angular_vel (rad/s)
    half_b: float      # half the wheel separation (m)
    wheel_max: float   # max_wheel_speed (m/s; 0: none)
    top: float         # the fastest turn in place, wheel limit included (rad/s)
    brake: float       # 2 * TURN_ACCEL * max_angular_accel (rad/s^2)
    dt: float          # the step (s)


def turn_limits(cfg: MpcConfig) -> TurnLimits:
    """Return the bounds of a turn in place for ``cfg``."""
    dv, dw = cfg.input_steps
    top = cfg.max_angular_vel
    if cfg.max_wheel_speed > 0.0:
        top = min(top, cfg.max_wheel_speed / (0.5 * cfg.wheel_separation))
    return TurnLimits(dv, dw, cfg.max_angular_vel, cfg.wheel_separation / 2.0,
                      cfg.max_wheel_speed, top, 2.0 * TURN_ACCEL * cfg.max_angular_accel,
                      cfg.dt)


def turn_step(e: float, pv: float, pw: float, lim: TurnLimits,
              lag: float = 0.0) -> tuple[float, float]:
    """
    Return the next (v, w) turning in place by ``e`` (rad) from the command (pv, pw).

    v brakes to zero within the acceleration bound; w follows the profile
    sign(e) * min(top, sqrt(2 a r), r / dt) of what is left to turn, r = max(0, |e| - lag
    towards e) (a = TURN_ACCEL * max_angular_accel, so that it stops at the heading), within
    max_angular_accel of ``pw``, max_angular_vel and the wheel-speed limit. ``lag`` (rad,
    signed): the turn the actual rate still makes once commanded to zero (the angular time
    constant times the actual w predicted for when this command takes effect; RPP subtracts
    the same); ``e`` is already the heading error then (the dead time is predicted).
    """
    v = min(max(0.0, pv - lim.dv), pv + lim.dv)
    r = max(0.0, abs(e) - math.copysign(1.0, e) * lag) if lag else abs(e)
    mag = min(lim.top, math.sqrt(lim.brake * r), r / lim.dt)
    w = min(max(math.copysign(mag, e), pw - lim.dw), pw + lim.dw)
    w = min(max(w, -lim.w_max), lim.w_max)
    if lim.wheel_max > 0.0 and abs(v) + abs(w) * lim.half_b > lim.wheel_max:
        w = math.copysign(max(lim.wheel_max - abs(v), 0.0) / lim.half_b, w)
    return v, w


def rotate_to_goal(x0: FloatArray, e: float, pv: float, pw: float, lim: TurnLimits,
                   horizon: int, lag: float = 0.0) -> tuple[float, float, FloatArray]:
    """
    Return the ROTATE_TO_GOAL (and ROTATE_TO_PATH) step: turning in place by ``e``, its plan.

    Returns (v, w) from the last command (pv, pw) and the predicted poses (N+1, 3) of the
    profile continued over the horizon from the pose ``x0``; ``lag``: ``turn_step``'s, for
    the first step.
    """
    yaw = float(x0[2])
    v, w = turn_step(e, pv, pw, lim, lag)
    predicted = np.empty((horizon + 1, 3))
    predicted[0] = x0[:3]
    vk, wk = v, w
    for k in range(horizon):
        predicted[k + 1] = exact_step(predicted[k], (vk, wk), lim.dt)
        vk, wk = turn_step(e - (float(predicted[k + 1, 2]) - yaw), vk, wk, lim)
    return v, w, predicted


# The re-approach drives to the goal once its heading is within this of the goal's bearing
# (rad), and turns in place before that.
_ALIGNED = 0.1


def re_approach_step(x: FloatArray, goal: tuple[float, float], pv: float, pw: float,
                     lim: TurnLimits, drive: tuple[float, float, bool], stop_at: float,
                     moving: bool, lag: tuple[float, float] = (0.0, 0.0)
                     ) -> tuple[float, float]:
    """
    Return the next (v, w) of the re-approach from the pose ``x`` to the point ``goal``.

    Until the robot has stopped (``moving``: odometry's |v| above trans_stopped_velocity,
    or the last command ``pv`` beyond a step), it brakes, w too; then it turns in place to
    the goal's bearing (to its opposite, driving backwards, where ``drive``'s reversing is
    allowed and the goal is behind), then drives to it: |v| = min(v_cap, sqrt(2 a d),
    d / dt) of the distance d (a = TURN_ACCEL * the linear acceleration), steering with the
    turn profile, until within ``stop_at`` of it. ``drive``: (v_cap, linear acceleration,
    reversing allowed). ``lag`` (m, rad; signed): what the lagging actual twist still moves
    and turns once commanded to zero (each time constant times the actual v and w predicted
    for when this command takes effect): the turn in place stops early by the turn
    (``turn_step``'s ``lag``), and d is less the coast along the way it drives, so that the
    robot comes to rest on the goal.
    """
    v_cap, accel, reverse_ok = drive
    dx, dy = goal[0] - float(x[0]), goal[1] - float(x[1])
    dist = math.hypot(dx, dy)
    e = float(wrap_angle(math.atan2(dy, dx) - float(x[2])))
    sign = 1.0
    if reverse_ok and abs(e) > 0.5 * math.pi:
        sign, e = -1.0, float(wrap_angle(e - math.pi))
    brake_v = min(max(0.0, pv - lim.dv), pv + lim.dv) if pv >= 0.0 else \
        max(min(0.0, pv + lim.dv), pv - lim.dv)
    if dist <= stop_at or moving and abs(e) > _ALIGNED:
        w = min(max(0.0, pw - lim.dw), pw + lim.dw) if pw >= 0.0 else \
            max(min(0.0, pw + lim.dw), pw - lim.dw)
        return brake_v, w
    if abs(e) > _ALIGNED:
        return turn_step(e, pv, pw, lim, lag[1])
    left = max(0.0, dist - sign * lag[0])
    speed = min(v_cap, math.sqrt(2.0 * TURN_ACCEL * accel * left), left / lim.dt)
    v = min(max(sign * speed, pv - lim.dv), pv + lim.dv)
    mag = min(lim.top, math.sqrt(lim.brake * abs(e)), abs(e) / lim.dt)
    w = min(max(math.copysign(mag, e), pw - lim.dw), pw + lim.dw)
    w = min(max(w, -lim.w_max), lim.w_max)
    if lim.wheel_max > 0.0 and abs(v) + abs(w) * lim.half_b > lim.wheel_max:
        scale = lim.wheel_max / (abs(v) + abs(w) * lim.half_b)
        v, w = v * scale, w * scale
    return v, w


def re_approach(x0: FloatArray, goal: tuple[float, float], pv: float, pw: float,
                lim: TurnLimits, drive: tuple[float, float, bool], stop_at: float,
                moving: bool, horizon: int, lag: tuple[float, float] = (0.0, 0.0)
                ) -> tuple[float, float, FloatArray]:
    """
    Return the RE_APPROACH step: its command and its plan (``re_approach_step``).

    The plan (N+1, 3) continues the step law over the horizon from ``x0``, the robot taken
    as stopped after the first step; ``lag``: ``re_approach_step``'s, for the first step.
    """
    v, w = re_approach_step(x0, goal, pv, pw, lim, drive, stop_at, moving, lag)
    predicted = np.empty((horizon + 1, 3))
    predicted[0] = x0[:3]
    vk, wk = v, w
    for k in range(horizon):
        predicted[k + 1] = exact_step(predicted[k], (vk, wk), lim.dt)
        vk, wk = re_approach_step(predicted[k + 1], goal, vk, wk, lim, drive, stop_at,
                                  abs(vk) > lim.dv)
    return v, w, predicted
