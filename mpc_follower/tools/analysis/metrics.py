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
Tracking metrics of decoded bag data: the tracked window, the errors and the metrics document.

Time zero is the first odometry sample with a path, or if later, the last one before the
first non-zero command after it (a robot waiting for its controller is not tracking) or
before the odometry first moves (turns) by more than REST_DISTANCE (rad), whichever comes
first: a recorder that discovered the commands late does not have the first ones. Each
odometry sample is compared with the last path received before it (in the bag's order;
consecutive equal paths are one run); samples before the first path, or after an empty one,
are left out. The tracked window ends at the goal (see ``tracking``). The generic maths
(projection onto the path, RMS, convergence) is ``mpc_follower.core.metrics``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core import metrics as core_metrics
from mpc_follower.tools.analysis.clearance import clearance_metrics
from mpc_follower.tools.analysis.load import BagData, BagError

FloatArray = NDArray[np.float64]

# Bounds checked, by the names of the controller's diagnostics keys (min_linear_vel: the
# lower bound it applies, -max_linear_vel when reversing) and of the options.
BOUND_KEYS = ('max_linear_vel', 'min_linear_vel', 'max_angular_vel')
# The drive train's gains (controller parameters and diagnostics keys): commands are sent
# over them, so are their bounds.
GAIN_KEYS = ('linear_gain', 'angular_gain')
# Diagnostics statuses of ticks without a solve (the controller's Status values).
IDLE_STATUSES = frozenset({'no_path', 'no_odometry', 'stale_odometry', 'controller_error',
                           'invalid_pose', 'goal_reached', 'blocked', 'rotating_to_goal',
                           're_approaching', 'no_progress'})
# A robot that moves less than this (m) from a sample to the end of the bag is at rest there.
REST_DISTANCE = 1e-3
# A command counts as beyond a bound when it exceeds it by more than this (float noise).
BOUND_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Tracking:
    """Odometry samples that had a path, with their errors (for metrics and plots)."""

    t: FloatArray                # (K,) s, on the stamp clock (BagData.odom_t)
    poses: FloatArray            # (K, 3) [x m, y m, yaw rad]
    cross_track: FloatArray      # (K,) m, + left of the path
    heading: FloatArray          # (K,) rad, wrapped to [-pi, pi)
    path: FloatArray             # (M, 2|3) m: the last path (the goal is its end)
    metrics: core_metrics.TrackingMetrics
    after_goal_samples: int = 0  # odometry samples after the goal, left out of the metrics
    after_goal_duration: float = 0.0   # s from the goal to the last of them


def path_segments(paths: Sequence[tuple[int, FloatArray]]) -> list[int]:
    """
    Return the segment of each path message: consecutive equal paths share one.

    A path that is sent again unchanged (``republish_period``, or any re-sent identical
    path) continues the run it belongs to, so it must not restart the progress tracking.
    """
    segments: list[int] = []
    for index, (_, points) in enumerate(paths):
        same = index > 0 and np.array_equal(points, paths[index - 1][1])
        segments.append(segments[-1] if same else (segments[-1] + 1 if segments else 0))
    return segments


def tracking(data: BagData, convergence_threshold: float, convergence_hold: float,
             goal_tolerance: float) -> Tracking:
    """
    Compare each odometry sample with the path segment received before it.

    ``convergence_threshold`` (m) and ``convergence_hold`` (s) define convergence, and
    ``goal_tolerance`` (m) the goal (see ``core.metrics.metrics_from_errors``).
    Raises BagError if no odometry sample came after a usable path.

    Consecutive equal path messages are one segment (see ``path_segments``), tracked as one
    run with that path's own length and end. The tracked window starts at time zero (see
    the module docstring) and ends at the goal: the first sample at rest (moving less than
    REST_DISTANCE from then on) within ``goal_tolerance`` of its segment's end with the
    progress along it within ``goal_tolerance`` of the end (or, for a robot that never rests
    there, the first sample within it)
    (the geometric criterion of ``core.metrics``; the controller's own ``goal_reached``
    status is reported apart, in ``controller``, since its tolerance may differ). Samples
    after the goal (the robot standing at it) are counted in ``after_goal``.
    """
    segment_of = np.array(path_segments(data.paths), dtype=np.int64)
    path_order = np.array([order for order, _ in data.paths], dtype=np.int64)
    message = np.searchsorted(path_order, data.odom_order, side='right') - 1
    active = np.where(message >= 0, segment_of[np.maximum(message, 0)], -1)
    n = data.poses.shape[0]
    keep = np.zeros(n, dtype=bool)
    cte, heading, progress = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    remaining, to_end = np.full(n, np.nan), np.full(n, np.nan)
    ends: dict[int, tuple[FloatArray, float]] = {}
    for seg in np.unique(active[active >= 0]):
        points = data.paths[int(np.nonzero(segment_of == seg)[0][0])][1]
        mask = active == seg
        try:
            err = core_metrics.tracking_errors(data.poses[mask], points)
        except ValueError:        # an empty or unusable path: those samples have none
            continue
        keep |= mask
        cte[mask], heading[mask], progress[mask] = err.cross_track, err.heading, err.progress
        remaining[mask] = err.path_length - err.progress
        to_end[mask] = np.hypot(*(data.poses[mask, :2] - points[-1, :2]).T)
        ends[int(seg)] = (points, err.path_length)
    if not ends:
        raise BagError('no odometry sample came after a usable path')
    # Time zero: the first motion command once odometry had a path (the robot waiting for
    # its controller is not tracking), or the first motion in the odometry if that came
    # first (a recorder that discovered the commands late has not got the first ones); the
    # tracking starts with the pose it moved from.
    kept = np.nonzero(keep)[0]
    t_first = data.odom_t[kept[0]]
    moving = np.nonzero(np.any(data.cmd != 0.0, axis=1) & (data.cmd_t >= t_first))[0]
    start_pose = data.poses[kept[0]]
    turned = np.abs((data.poses[kept, 2] - start_pose[2] + np.pi) % (2.0 * np.pi) - np.pi)
    moved = kept[(np.hypot(*(data.poses[kept, :2] - start_pose[:2]).T) > REST_DISTANCE) |
                 (turned > REST_DISTANCE)]
    t_cmd = data.cmd_t[moving[0]] if moving.size else np.inf
    t_moved = data.odom_t[moved[0]] if moved.size else np.inf
    if t_moved < t_cmd:
        before = np.nonzero(keep & (data.odom_t < t_moved))[0]
    else:
        before = np.nonzero(keep & (data.odom_t <= t_cmd))[0]
    if before.size:
        keep &= data.odom_t >= data.odom_t[before[-1]]
    at_goal = keep & (to_end <= goal_tolerance) & (remaining <= goal_tolerance)
    # The goal is where the robot comes to rest within the tolerance (it keeps approaching the
    # end inside the tolerance circle): the first sample there after which it moves less than
    # REST_DISTANCE; a robot that never rests there ends at its first sample within it.
    still = np.maximum.accumulate(np.hypot(*(data.poses[::-1, :2] - data.poses[-1, :2]).T))
    at_rest = still[::-1] <= REST_DISTANCE
    goal_at = np.nonzero(at_goal & at_rest)[0]
    if not goal_at.size:
        goal_at = np.nonzero(at_goal)[0]
    after_goal = np.zeros(n, dtype=bool)
    if goal_at.size:
        after_goal = keep & (np.arange(n) > goal_at[0])
        keep &= ~after_goal
    # The goal is the end of the last segment tracked; each sample keeps its distance to
    # its own segment's end (progress is re-based on the last segment's length).
    last_path, length = ends[int(active[keep][-1])]
    errors = core_metrics.TrackingErrors(cross_track=cte[keep], heading=heading[keep],
                                         progress=length - remaining[keep],
                                         path_length=length)
    summary = core_metrics.metrics_from_errors(
        data.odom_t[keep], data.poses[keep], errors, last_path[-1, :2], convergence_threshold,
        convergence_hold, goal_tolerance)
    t_after = data.odom_t[after_goal]
    return Tracking(t=data.odom_t[keep], poses=data.poses[keep], cross_track=errors.cross_track,
                    heading=errors.heading, path=last_path, metrics=summary,
                    after_goal_samples=int(t_after.size),
                    after_goal_duration=(float(t_after[-1] - data.odom_t[keep][-1])
                                         if t_after.size else 0.0))


def _float(text: Optional[str]) -> float:
    try:
        return float(text) if text not in (None, '') else math.nan
    except ValueError:
        return math.nan


def _percentile(values: FloatArray, q: float) -> Optional[float]:
    return float(np.percentile(values, q)) if values.size else None


def command_stats(cmd_t: FloatArray) -> dict[str, Any]:
    """Return the count, rate (Hz) and interval statistics (s) of command times (s)."""
    intervals = np.diff(cmd_t)
    stats: dict[str, Any] = {'count': int(cmd_t.size), 'rate_hz': None, 'interval_mean': None,
                             'interval_std': None, 'interval_p99': None, 'interval_max': None}
    if intervals.size:
        mean = float(np.mean(intervals))
        stats.update(rate_hz=1.0 / mean if mean > 0.0 else None, interval_mean=mean,
                     interval_std=float(np.std(intervals)),
                     interval_p99=_percentile(intervals, 99.0),
                     interval_max=float(np.max(intervals)))
    return stats


def resolve_bounds(diag_values: Sequence[Mapping[str, str]],
                   given: Mapping[str, Optional[float]]) -> dict[str, Any]:
    """
    Return the bounds on the commands sent: given values first, else the diagnostics' last.

    Keys ``BOUND_KEYS`` (v in m/s, |w| in rad/s; None where unknown), ``GAIN_KEYS`` and
    ``source`` ('options', 'diagnostics', both joined by ' + ', or 'unknown'). The
    controller bounds the planned motion and sends it over the drive train's gain (a base
    that does 0.8 of what it is told is told 1/0.8 of the motion), so each velocity bound
    here is the planned one over its axis's gain (1 where none is known).
    """
    bounds: dict[str, Any] = {}
    sources = set()

    def last(key: str) -> Optional[float]:
        value = given.get(key)
        if value is not None:
            sources.add('options')
            return float(value)
        found = [_float(v[key]) for v in diag_values if key in v]
        found = [f for f in found if math.isfinite(f)]
        if found:
            sources.add('diagnostics')
        return found[-1] if found else None

    gains = {key: last(key) for key in GAIN_KEYS}
    gains = {key: g if g is not None and g > 0.0 else 1.0 for key, g in gains.items()}
    for key in BOUND_KEYS:
        value = last(key)
        gain = gains['angular_gain' if 'angular' in key else 'linear_gain']
        bounds[key] = value / gain if value is not None else None
    bounds.update(gains)
    bounds['source'] = ' + '.join(sorted(sources)) or 'unknown'
    return bounds


def _beyond(values: FloatArray, limit: Optional[float], sign: float) -> Optional[NDArray]:
    """Return where ``sign * values`` exceeds ``sign * limit`` by more than the tolerance."""
    if limit is None:
        return None
    return sign * (values - limit) > BOUND_TOLERANCE * max(1.0, abs(limit))


def violation_masks(cmd: FloatArray, bounds: Mapping[str, Any]) -> dict[str, Optional[NDArray]]:
    """
    Return per-command masks of v and w beyond their bounds (None where not known).

    ``cmd`` is (C, 2) [v m/s, w rad/s], ``bounds`` as ``resolve_bounds`` returns them; the
    masks ('linear', 'angular') are (C,) bool.
    """
    v, w = cmd[:, 0], cmd[:, 1]
    over = _beyond(v, bounds.get('max_linear_vel'), 1.0)
    under = _beyond(v, bounds.get('min_linear_vel'), -1.0)
    linear = over if under is None else (under if over is None else over | under)
    return {'linear': linear, 'angular': _beyond(np.abs(w), bounds.get('max_angular_vel'), 1.0)}


def bound_violations(cmd: FloatArray, bounds: Mapping[str, Any]) -> dict[str, Any]:
    """
    Count commands whose v or w is beyond the known bounds (None when none is known).

    ``cmd`` is (C, 2) [v m/s, w rad/s]; returns counts 'linear', 'angular', 'total' and the
    'fraction' of commands beyond any bound.
    """
    masks = violation_masks(cmd, bounds)
    known = [mask for mask in masks.values() if mask is not None]
    if not known:
        return {'linear': None, 'angular': None, 'total': None, 'fraction': None}
    any_bad = np.logical_or.reduce(known)
    return {'linear': int(masks['linear'].sum()) if masks['linear'] is not None else None,
            'angular': int(masks['angular'].sum()) if masks['angular'] is not None else None,
            'total': int(any_bad.sum()),
            'fraction': float(any_bad.mean()) if any_bad.size else 0.0}


def solve_times(diag_values: Sequence[Mapping[str, str]]) -> FloatArray:
    """
    Return the diagnostics' finite ``solve_time`` values (s) of ticks that solved.

    Ticks whose ``status`` says the controller did not solve (``IDLE_STATUSES``: no path, no
    odometry, a bad pose, the goal reached, blocked, rotating to the goal heading, the
    re-approach of a passed goal, no progress) are left out.
    """
    solve = np.array([_float(v.get('solve_time')) for v in diag_values
                      if v.get('status') not in IDLE_STATUSES], dtype=float)
    return solve[np.isfinite(solve)]


def controller_stats(diag_t: FloatArray, diag_values: Sequence[Mapping[str, str]],
                     t0: float) -> dict[str, Any]:
    """
    Return solve-time percentiles (s), status counts and the controller's own goal time.

    ``diag_t`` (s) are the diagnostics' times, ``t0`` (s) time zero on that clock: the
    goal time ``time_to_goal`` (s) counts from it.
    """
    solve = solve_times(diag_values)
    statuses: dict[str, int] = {}
    goal_time = None
    for t, values in zip(diag_t, diag_values):
        status = values.get('status', '')
        statuses[status] = statuses.get(status, 0) + 1
        if status == 'goal_reached' and goal_time is None:
            goal_time = float(t - t0)
    return {
        'solve_time': {'count': int(solve.size), 'p50': _percentile(solve, 50.0),
                       'p99': _percentile(solve, 99.0),
                       'max': float(solve.max()) if solve.size else None,
                       'mean': float(solve.mean()) if solve.size else None},
        'statuses': statuses,
        'goal_reached': goal_time is not None,
        'time_to_goal': goal_time,
    }


def compute_metrics(data: BagData, bounds: Mapping[str, Optional[float]] | None = None,
                    convergence_threshold: float = 0.05, convergence_hold: float = 2.0,
                    goal_tolerance: float = 0.1,
                    robot_radius: Optional[float] = None) -> tuple[dict[str, Any], Tracking]:
    """
    Return the metrics document of decoded bag data and the tracking.

    ``bounds`` (m/s, rad/s; see ``resolve_bounds``), ``convergence_threshold`` (m),
    ``convergence_hold`` (s), ``goal_tolerance`` (m). The document holds SI units (m, s,
    rad, Hz) and numpy scalars: ``json_ready`` makes it what ``metrics.json`` holds. The
    clearance, time blocked and contacts: ``analysis.clearance`` (``robot_radius`` in m
    overrides the diagnostics').
    Raises BagError if nothing can be tracked.
    """
    track = tracking(data, convergence_threshold, convergence_hold, goal_tolerance)
    resolved = resolve_bounds(data.diag_values, bounds or {})
    controller = controller_stats(data.diag_t, data.diag_values, float(track.t[0]))
    document = {
        'bag': str(data.bag),
        'truncated': data.truncated,
        'warnings': list(data.warnings),
        'topics': dict(data.topics),
        'time_base': data.time_base,
        'odom_samples': int(data.poses.shape[0]),
        'odom_samples_not_tracked': int(data.poses.shape[0] - track.t.size),
        'time_zero': float(track.t[0]),
        'paths_received': len(data.paths),
        'tracking': track.metrics.as_dict(),
        'after_goal': {'samples': track.after_goal_samples,
                       'duration': track.after_goal_duration},
        # Timing while the path was followed (not the start-up before the first odometry).
        'commands': {**command_stats(data.cmd_t[(data.cmd_t >= track.t[0])
                                                & (data.cmd_t <= track.t[-1])]),
                     'clock': data.cmd_clock},
        'bounds': resolved,
        'bound_violations': bound_violations(data.cmd, resolved),
        'controller': controller,
        **clearance_metrics(data, float(track.t[0]), robot_radius),
    }
    return document, track


def json_ready(value: Any) -> Any:
    """Return ``value`` with non-finite floats as None and numpy scalars as Python ones."""
    if isinstance(value, Mapping):
        return {str(k): json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value
