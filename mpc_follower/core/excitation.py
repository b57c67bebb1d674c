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
The excitation that ``excite`` drives for ``identify``, and its safety predictions.

``excitation_plan``: speed steps (``0 -> b/2 -> b -> 0``, forward and back), small steps that
reveal a deadband (a staircase of ``DEADBAND_LEVELS`` of the top speed, forward and back),
turns in place (``+w/2, +w, 0, -w, -w/2``) and the same staircase turning; ``plan_command``
the command at a time of it. ``stopping_distance``, ``predicted_stop_pose``, ``leaves_area``
and ``blocked_by_scan`` are what the node checks before each command. ``interleaved_commands``
finds, in a recorded command stream, commands that a single sender of such a plan does not
produce (another publisher on ``cmd_vel``). Pure functions of their parameters.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

# The deadband staircase, as fractions of max_linear_vel / max_angular_vel (neighbours at most
# 1.33x apart: the middle of two is within 15 % of any deadband between them).
DEADBAND_LEVELS = (0.03, 0.04, 0.05, 0.065, 0.085, 0.11, 0.145, 0.19, 0.25, 0.3)


@dataclass(frozen=True)
class Segment:
    """One piece of the excitation plan: hold (v, w) for ``duration`` s after ramping."""

    duration: float    # s
    v: float           # m/s
    w: float           # rad/s
    label: str = ''


def excitation_plan(max_linear_vel: float, max_angular_vel: float,
                    step_duration: float = 2.0, rest_duration: float = 1.5,
                    area_radius: float = 1.0,
                    max_linear_accel: Optional[float] = None,
                    deadband_steps: bool = True) -> list[Segment]:
    """
    Return the plan of steps and turns that ``excite`` drives, within the limits and area.

    Linear: rest, forward steps ``0 -> a -> b -> 0`` (a = b / 2, b = the top speed), rest,
    the same backwards (so the robot comes back), rest; then (``deadband_steps``) the
    staircase ``DEADBAND_LEVELS * max_linear_vel`` forward, rest, backwards, rest, each level
    held ``step_duration / 2``. Angular, turning in place: ``+w/2, +w, 0, -w, -w/2, 0`` with
    rests, ``w = max_angular_vel``, then its staircase turning both ways. The top speed is
    lowered so that one forward (or backward) pass, ramps with ``max_linear_accel``
    included, stays within ``area_radius / 2`` of the start: the nominal path stays in half
    the area, the rest is margin for lag and stopping; the staircase keeps its levels up to
    that speed, less its top ones where it would go farther. Raises ValueError for limits
    that are not > 0.
    """
    for name, value in (('max_linear_vel', max_linear_vel),
                        ('max_angular_vel', max_angular_vel),
                        ('step_duration', step_duration), ('area_radius', area_radius)):
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'{name}: must be finite and > 0, got {value!r}')
    if not math.isfinite(rest_duration) or rest_duration < 0.0:
        raise ValueError(f'rest_duration: must be finite and >= 0, got {rest_duration!r}')
    if max_linear_accel is not None and not (max_linear_accel > 0.0):
        raise ValueError(f'max_linear_accel: must be > 0 or None, got {max_linear_accel!r}')
    # One pass holds b/2 and b for a step each: 1.5 b T (plus the ramps' own distance,
    # bounded by b^2 / accel), at most area_radius / 2.
    extra = 0.0 if max_linear_accel is None else 1.0 / max_linear_accel
    b = max_linear_vel
    budget = area_radius / 2.0
    if 1.5 * b * step_duration + b * b * extra > budget:
        # Solve extra b^2 + 1.5 T b - budget = 0 for b.
        if extra > 0.0:
            b = (-1.5 * step_duration + math.sqrt((1.5 * step_duration) ** 2
                                                  + 4.0 * extra * budget)) / (2.0 * extra)
        else:
            b = budget / (1.5 * step_duration)
    w = max_angular_vel
    rest = Segment(rest_duration, 0.0, 0.0, 'rest')
    plan = [rest]
    for sign, name in ((1.0, 'forward'), (-1.0, 'backward')):
        plan += [Segment(step_duration, sign * b / 2.0, 0.0, f'{name} {b / 2.0:.3g} m/s'),
                 Segment(step_duration, sign * b, 0.0, f'{name} {b:.3g} m/s'), rest]
    if deadband_steps:
        levels = [f * max_linear_vel for f in DEADBAND_LEVELS if f * max_linear_vel <= b]
        hold = step_duration / 2.0
        # One staircase pass goes sum(levels) hold, plus its last ramp down: the top levels
        # go where that is farther than the budget.
        while levels and sum(levels) * hold + levels[-1] ** 2 * extra > budget:
            levels.pop()
        for sign, name in ((1.0, 'forward'), (-1.0, 'backward')):
            plan += [Segment(hold, sign * v, 0.0, f'{name} small {v:.3g} m/s')
                     for v in levels]
            plan.append(rest)
    for value in (w / 2.0, w, 0.0, -w, -w / 2.0, 0.0):
        duration = step_duration if value else rest_duration
        plan.append(Segment(duration, 0.0, value, f'turn {value:+.3g} rad/s' if value
                            else 'rest'))
    if deadband_steps:
        for sign in (1.0, -1.0):
            plan += [Segment(step_duration / 2.0, 0.0, sign * f * w,
                             f'turn small {sign * f * w:+.3g} rad/s') for f in DEADBAND_LEVELS]
            plan.append(rest)
    return [seg for seg in plan if seg.duration > 0.0]


def plan_duration(plan: Sequence[Segment]) -> float:
    """Return the plan's total duration (s)."""
    return float(sum(seg.duration for seg in plan))


def plan_segment(plan: Sequence[Segment], t: float) -> Optional[int]:
    """Return the index of the segment running at ``t`` s from the start, None after."""
    edge = 0.0
    for index, seg in enumerate(plan):
        edge += seg.duration
        if t < edge:
            return index
    return None


def plan_command(plan: Sequence[Segment], t: float, previous: tuple[float, float],
                 dt: float, max_linear_accel: Optional[float] = None,
                 max_angular_accel: Optional[float] = None) -> tuple[float, float]:
    """
    Return the command at ``t`` s: the running segment's, ramped from ``previous``.

    With an acceleration limit (None: steps) the command moves towards the segment's value
    by at most ``accel * dt``; after the plan it is zero (ramped down the same way).
    """
    index = plan_segment(plan, t)
    target = (0.0, 0.0) if index is None else (plan[index].v, plan[index].w)
    out = []
    for goal, prev, accel in zip(target, previous, (max_linear_accel, max_angular_accel)):
        if accel is None or accel <= 0.0:
            out.append(float(goal))
        else:
            step = accel * dt
            out.append(float(min(max(goal, prev - step), prev + step)))
    return out[0], out[1]


def stopping_distance(v: float, stop_latency: float,
                      max_linear_accel: Optional[float] = None) -> float:
    """
    Return how far (m) a base at ``v`` m/s goes after a zero command.

    ``stop_latency`` s of travel at ``v`` (dead time and lag, before they are identified)
    plus ``v^2 / (2 accel)`` when the base brakes at ``max_linear_accel``.
    """
    distance = abs(v) * stop_latency
    if max_linear_accel is not None and max_linear_accel > 0.0:
        distance += v * v / (2.0 * max_linear_accel)
    return float(distance)


def predicted_stop_pose(pose: ArrayLike, v: float, w: float, stop_latency: float,
                        max_linear_accel: Optional[float] = None) -> FloatArray:
    """Return the pose one stopping distance ahead along the arc of ``(v, w)``."""
    x, y, yaw = (float(c) for c in np.asarray(pose, dtype=float).reshape(3))
    distance = math.copysign(stopping_distance(v, stop_latency, max_linear_accel), v)
    if abs(v) < 1e-9:
        return np.array([x, y, yaw + w * stop_latency])
    turn = w / v * distance
    if abs(turn) < 1e-9:
        return np.array([x + distance * math.cos(yaw), y + distance * math.sin(yaw), yaw])
    radius = distance / turn
    return np.array([x + radius * (math.sin(yaw + turn) - math.sin(yaw)),
                     y - radius * (math.cos(yaw + turn) - math.cos(yaw)), yaw + turn])


def leaves_area(pose: ArrayLike, start: ArrayLike, v: float, w: float, area_radius: float,
                stop_latency: float, max_linear_accel: Optional[float] = None) -> bool:
    """
    Return True if stopping from ``(v, w)`` at ``pose`` would end outside the area.

    The area is the circle of ``area_radius`` m around ``start`` (x, y). A command that
    moves towards the centre is allowed even from outside (to come back).
    """
    ahead = predicted_stop_pose(pose, v, w, stop_latency, max_linear_accel)
    centre = np.asarray(start, dtype=float).reshape(-1)[:2]
    here = float(np.hypot(*(np.asarray(pose, dtype=float)[:2] - centre)))
    there = float(np.hypot(*(ahead[:2] - centre)))
    return there > area_radius and there > here - 1e-9


def blocked_by_scan(ranges: ArrayLike, angle_min: float, angle_increment: float,
                    range_min: float, range_max: float, v: float, clearance: float,
                    half_angle: float = math.pi / 4.0) -> bool:
    """
    Return True if a finite scan point lies within ``clearance`` m in the direction of motion.

    The direction is the scanner's +x for ``v`` > 0 and -x for ``v`` < 0 (the scanner is
    taken as aligned with the base); points within ``half_angle`` rad of it count. Turning
    in place (``v`` = 0) checks nothing. Points outside ``[range_min, range_max]`` are
    ignored, as the LaserScan message says they are invalid.
    """
    if abs(v) < 1e-9:
        return False
    r = np.asarray(ranges, dtype=float).reshape(-1)
    angles = angle_min + angle_increment * np.arange(r.size)
    heading = 0.0 if v > 0.0 else math.pi
    off = np.abs(np.angle(np.exp(1j * (angles - heading))))
    valid = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    return bool(np.any(valid & (off <= half_angle) & (r < clearance)))


def interleaved_commands(cmd: ArrayLike, tolerance: float = 1e-6) -> NDArray[np.bool_]:
    """
    Return, per command (C, 2), whether it is one that a single plan sender does not send.

    A plan's commands hold a segment's value or ramp towards it at a constant rate; a
    command that leaves its predecessor's value, not at the rate that led there, and whose
    successor goes back (a spike of one message, against both neighbours) does not come
    from it (the peak of a ramp that turns back does). Two publishers on one topic,
    e.g. ``excite`` and a controller left running, interleave exactly so. The commands are
    in receive order; ``tolerance`` is per axis, in the axis' unit.
    """
    c = np.asarray(cmd, dtype=float).reshape(-1, 2)
    out = np.zeros(c.shape[0], dtype=bool)
    if c.shape[0] < 3:
        return out
    before = c[1:-1] - c[:-2]
    after = c[2:] - c[1:-1]
    back = np.abs(c[2:] - c[:-2]) <= tolerance
    earlier = np.vstack([np.full((1, 2), np.nan), before[:-1]])    # the change before that
    ramp = np.abs(earlier - before) <= tolerance
    spike = (np.abs(before) > tolerance) & (np.abs(after) > tolerance) & back & ~ramp
    out[1:-1] = np.any(spike, axis=1)
    return out
