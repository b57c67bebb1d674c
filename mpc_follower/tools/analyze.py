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
``analyze BAG``: tracking metrics and plots of a rosbag2 MCAP bag with odometry and a path.

BAG is a bag directory (``metadata.yaml`` + ``*.mcap``) or a single ``.mcap`` file, ours or
not. Messages are read with the ``mcap`` stream reader (so a bag whose recorder was killed,
with no summary or footer, is read as far as it goes, with a warning) and decoded with
rclpy's ``deserialize_message`` into the installed message classes.

Topics are found by type unless given: ``nav_msgs/msg/Odometry`` (odometry),
``nav_msgs/msg/Path`` (the reference path: not a ``*predicted*``/``*reference*`` plan),
``geometry_msgs/msg/Twist`` or ``TwistStamped`` (commands, preferring ``cmd_vel``) and
``diagnostic_msgs/msg/DiagnosticArray`` (the controller's diagnostics).

Time zero is the first odometry sample with a path, or if later, the last one before the
first non-zero command after it (a robot waiting for its controller is not tracking) or
before the odometry first moves (turns) by more than REST_DISTANCE (rad), whichever comes
first: a recorder that discovered the commands late does not have the first ones.
Odometry and diagnostics use their header stamps (simulated time in a sim-time run);
commands without a stamp (a Twist) are put on that clock by their MCAP publish time (the
middleware's source timestamp) or log time, whichever agrees with the odometry stamps (a
stable offset: the log time of a recorder on the simulated clock, in a sim-time run), else
by interpolating their send time between odometry samples (see ``command_times``; the clock
used is reported as ``commands.clock``); unstamped diagnostics are interpolated that way.
Each odometry sample is compared with the last path received before it (in the bag's
order; consecutive equal paths are one run); samples before the first path, or after an
empty one, are left out. The tracked window ends at the goal (see ``tracking``).

Metrics (``metrics.json`` in ``--output``, default the bag's folder, and a table on stdout):
cross-track error RMS / max (overall and after convergence), heading error RMS, time to
converge, goal reached and time to goal, command rate and jitter (std and p99 of the
intervals, over the commands sent while tracking), solve time p50 / p99 (the
diagnostics' ``solve_time``), and commands beyond the controller's bounds
(``--max-linear-vel`` etc., else the diagnostics' keys of the same names when the controller
publishes them). Plots (PNG): the path with the driven trajectory and robot poses, the
tracking errors over time, v and w against their bounds, and the solve-time histogram.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys
from typing import Any, Mapping, NamedTuple, Optional, Sequence

from mcap.reader import NonSeekingReader
import numpy as np
from numpy.typing import NDArray

from mpc_follower import bagio
from mpc_follower.core import metrics as core_metrics

FloatArray = NDArray[np.float64]

ODOM_TYPE = 'nav_msgs/msg/Odometry'
PATH_TYPE = 'nav_msgs/msg/Path'
CMD_TYPES = ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped')
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
# Bounds checked, by the names of the controller's diagnostics keys (min_linear_vel: the
# lower bound it applies, -max_linear_vel when reversing) and of the options.
BOUND_KEYS = ('max_linear_vel', 'min_linear_vel', 'max_angular_vel')
# Diagnostics statuses of ticks without a solve (the controller's Status values).
IDLE_STATUSES = frozenset({'no_path', 'no_odometry', 'stale_odometry', 'controller_error',
                           'invalid_pose', 'goal_reached'})
# Two clocks agree when their offset varies by less than this (s): a simulated /clock at
# 50 Hz read by the recorder lags the stamps by up to a tick or two.
CLOCK_AGREEMENT = 0.1
# A robot that moves less than this (m) from a sample to the end of the bag is at rest there.
REST_DISTANCE = 1e-3
# A command counts as beyond a bound when it exceeds it by more than this (float noise).
BOUND_TOLERANCE = 1e-6
PLOT_FILES = ('trajectory.png', 'tracking_error.png', 'commands.png', 'solve_time.png')


class BagError(RuntimeError):
    """A bag cannot be analyzed (no file, nothing readable, no odometry or no path)."""


# --------------------------------------------------------------------------- reading


class Record(NamedTuple):
    """One message of a bag: where it is, its two times (ns) and its data."""

    order: int          # index in the bag (files in turn, each in file order): receive order
    log_time: int
    publish_time: int
    data: Any           # serialized CDR bytes, or the decoded message


@dataclass
class RawBag:
    """Undecoded messages of a bag: ``topics`` topic -> type, ``messages`` topic -> records."""

    topics: dict[str, str] = field(default_factory=dict)
    messages: dict[str, list[Record]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    truncated: bool = False


def storage_files(bag: Path) -> list[Path]:
    """Return the MCAP files of a bag directory, or the file itself for a ``.mcap`` path."""
    bag = Path(bag)
    if bag.is_file():
        return [bag]
    if bag.is_dir():
        files = bagio.bag_storage_files(bag)
        if files:
            return files
    raise BagError(f'no MCAP bag at {bag} (a bag directory with *.mcap, or a .mcap file)')


def read_raw(bag: Path) -> RawBag:
    """
    Read every message of a bag, in file order.

    File order is the order a recorder received the messages in; log times are not used to
    reorder them (a recorder's log clock may jump, e.g. when /clock starts). A file that
    ends without its footer (a killed recorder) or breaks off inside a record is read up to
    there: ``truncated`` is set and ``warnings`` says where it stopped.
    """
    raw = RawBag()
    order = 0
    for path in storage_files(bag):
        with open(path, 'rb') as stream:
            reader = NonSeekingReader(stream, validate_crcs=False)
            count = 0
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    raw.topics.setdefault(channel.topic, schema.name if schema else '')
                    raw.messages.setdefault(channel.topic, []).append(Record(
                        order, message.log_time, message.publish_time, message.data))
                    count += 1
                    order += 1
            except Exception as exc:  # noqa: B902 - any decode error of a cut file ends it
                raw.truncated = True
                what = type(exc).__name__ + (f': {exc}' if str(exc) else '')
                raw.warnings.append(
                    f'{path.name} is truncated or damaged ({what}); read {count} messages '
                    'up to there')
    return raw


def decode(type_name: str, records: Sequence[Record]) -> list[Record]:
    """Deserialize CDR messages of one type (the records' data become messages)."""
    from rclpy.serialization import deserialize_message
    cls = bagio.message_class(type_name)
    return [r._replace(data=deserialize_message(r.data, cls)) for r in records]


def timing_ns(records: Sequence[Record]) -> NDArray[np.int64]:
    """
    Return when messages were sent: their publish times if all have one, else log times.

    The publish time (the middleware's source timestamp) does not carry the recorder's own
    delays, and with ``use_sim_time`` a recorder's log time is the (coarse) simulated clock.
    """
    pub = np.array([r.publish_time for r in records], dtype=np.int64)
    if pub.size and np.all(pub > 0):
        return pub
    return np.array([r.log_time for r in records], dtype=np.int64)


# --------------------------------------------------------------------------- topics


def _pick(candidates: list[str], preferred: Sequence[str], role: str,
          warnings: list[str]) -> Optional[str]:
    if not candidates:
        return None
    for name in preferred:
        hits = [c for c in candidates if c.rstrip('/').split('/')[-1] == name]
        if hits:
            chosen = sorted(hits, key=len)[0]
            break
    else:
        chosen = sorted(candidates)[0]
    if len(candidates) > 1:
        warnings.append(f'{role}: several topics ({", ".join(sorted(candidates))}); using '
                        f'{chosen} (choose with --{role}-topic)')
    return chosen


def choose_topics(topics: Mapping[str, str], odom: Optional[str] = None,
                  path: Optional[str] = None, cmd: Optional[str] = None,
                  diagnostics: Optional[str] = None,
                  warnings: Optional[list[str]] = None) -> dict[str, Optional[str]]:
    """Return the topic of each role (odom, path, cmd, diagnostics): given, else by type."""
    warnings = warnings if warnings is not None else []

    def of_type(*types: str) -> list[str]:
        return [name for name, t in topics.items() if t in types]

    # The controller's own plans are paths too, but not the reference to follow.
    plans = ('predicted', 'reference')
    chosen = {
        'odom': odom or _pick(of_type(ODOM_TYPE), ('odom',), 'odom', warnings),
        'path': path or _pick([p for p in of_type(PATH_TYPE)
                               if not any(w in p.split('/')[-1] for w in plans)],
                              ('path', 'plan'), 'path', warnings),
        'cmd': cmd or _pick(of_type(*CMD_TYPES), ('cmd_vel',), 'cmd', warnings),
        'diagnostics': diagnostics or _pick(of_type(DIAGNOSTICS_TYPE), ('diagnostics',),
                                            'diagnostics', warnings),
    }
    for role, name in chosen.items():
        if name is not None and name not in topics:
            raise BagError(f'--{role}-topic {name}: not in the bag (topics: '
                           f'{", ".join(sorted(topics))})')
    return chosen


# --------------------------------------------------------------------------- decoded data


@dataclass(frozen=True)
class BagData:
    """What the analysis needs from a bag, decoded; times in s on the stamp clock."""

    bag: Path
    topics: dict[str, Optional[str]]
    odom_t: FloatArray             # (K,)
    odom_order: NDArray[np.int64]  # (K,) receive order (Record.order)
    poses: FloatArray              # (K, 3)
    paths: list[tuple[int, FloatArray]]   # (receive order, (M, 2|3) points; (0, 2) if empty)
    cmd_t: FloatArray              # (C,)
    cmd: FloatArray                # (C, 2) [v, w]
    diag_t: FloatArray             # (D,)
    diag_values: list[dict[str, str]]
    time_base: str
    truncated: bool
    warnings: tuple[str, ...]
    cmd_clock: str = 'bag times'   # which clock the command times come from


def _clock_offset(stamps: FloatArray, sent_ns: NDArray[np.int64]) -> Optional[float]:
    """Return the median ``stamps - sent`` (s) if that offset is stable, else None."""
    if not sent_ns.size or not np.all(sent_ns > 0):
        return None
    offset = stamps - sent_ns * 1e-9
    spread = np.percentile(offset, 99.0) - np.percentile(offset, 1.0)
    return float(np.median(offset)) if spread <= CLOCK_AGREEMENT else None


def command_times(odom: Sequence[Record], stamps: FloatArray, cmds: Sequence[Record],
                  to_clock: Any) -> tuple[FloatArray, str]:
    """
    Return the times of unstamped commands on the odometry stamps' clock, and its name.

    The commands' own MCAP times are used on the clock that agrees with the odometry
    stamps (a stable offset between the two, see ``CLOCK_AGREEMENT``): the publish time
    (the sender's clock: a wall-clock run) first, else the log time (the recorder writes it
    on the simulated clock with ``use_sim_time``, where the controller's ticks step
    exactly). When neither agrees (a recorder on the wall clock of a sim-time run), the send
    times are interpolated onto the stamps between odometry samples (``to_clock``), which
    carries the wall clock's jitter scaled by the real-time factor.
    """
    for name, field_name in (('publish time', 'publish_time'), ('log time', 'log_time')):
        odom_ns = np.array([getattr(r, field_name) for r in odom], dtype=np.int64)
        cmd_ns = np.array([getattr(r, field_name) for r in cmds], dtype=np.int64)
        offset = _clock_offset(stamps, odom_ns)
        if offset is not None and np.all(cmd_ns > 0):
            return cmd_ns * 1e-9 + offset, f'{name} (agrees with the odometry stamps)'
    return to_clock(cmds), 'send time interpolated onto the odometry stamps'


def _stamp_seconds(msg: Any) -> float:
    from mpc_follower.conversions import time_msg_to_seconds
    return time_msg_to_seconds(msg.header.stamp)


def load_bag(bag: Path, odom_topic: Optional[str] = None, path_topic: Optional[str] = None,
             cmd_topic: Optional[str] = None,
             diagnostics_topic: Optional[str] = None) -> BagData:
    """
    Read and decode a bag's odometry, paths, commands and diagnostics.

    Raises BagError when the bag has no odometry or no path.
    """
    from mpc_follower.conversions import (diagnostic_status_values, odometry_to_pose,
                                          path_to_array, twist_to_cmd)
    raw = read_raw(bag)
    warnings = list(raw.warnings)
    if not raw.topics:
        raise BagError(f'no messages could be read from {bag}')
    roles = choose_topics(raw.topics, odom_topic, path_topic, cmd_topic, diagnostics_topic,
                          warnings)
    for role in ('odom', 'path'):
        if roles[role] is None or not raw.messages.get(roles[role]):
            raise BagError(f'no {role} messages in {bag} (topics: '
                           f'{", ".join(f"{n} [{t}]" for n, t in sorted(raw.topics.items()))})')

    def decoded(role: str) -> list[Record]:
        name = roles[role]
        if name is None:
            return []
        return decode(raw.topics[name], raw.messages.get(name, []))

    odom = decoded('odom')
    odom_sent = timing_ns(odom) * 1e-9
    poses = np.array([odometry_to_pose(r.data) for r in odom], dtype=float).reshape(-1, 3)
    stamps = np.array([_stamp_seconds(r.data) for r in odom], dtype=float)
    use_stamps = stamps.size >= 2 and np.all(stamps > 0.0) and np.all(np.diff(stamps) >= 0.0)
    if use_stamps:
        odom_t, time_base = stamps, 'header stamps'
        # Send time -> stamp clock: interpolated within odometry's span, a straight-line
        # fit beyond it.
        slope, offset = np.polyfit(odom_sent, stamps, 1)
    else:
        warnings.append('odometry stamps are zero or go backwards: using the bag times')
        odom_t, time_base = odom_sent, 'bag times'

    def to_clock(records: Sequence[Record]) -> FloatArray:
        sent = timing_ns(records) * 1e-9
        if not use_stamps:
            return sent
        outside = (sent < odom_sent[0]) | (sent > odom_sent[-1])
        return np.where(outside, slope * sent + offset, np.interp(sent, odom_sent, stamps))

    paths = [(r.order, path_to_array(r.data)[0]) for r in decoded('path')]
    cmds = decoded('cmd')
    cmd = np.array([twist_to_cmd(r.data) for r in cmds], dtype=float).reshape(-1, 2)
    cmd_stamps = np.array([_stamp_seconds(r.data) if hasattr(r.data, 'header') else 0.0
                           for r in cmds], dtype=float)
    if use_stamps and cmd_stamps.size and np.all(cmd_stamps > 0.0):
        cmd_t, cmd_clock = cmd_stamps, 'header stamps'
    elif use_stamps and cmds:
        cmd_t, cmd_clock = command_times(odom, stamps, cmds, to_clock)
    else:
        cmd_t, cmd_clock = to_clock(cmds), 'bag times'
    diag_items, diag_stamps, diag_values = [], [], []
    for record in decoded('diagnostics'):
        for status in record.data.status:
            values = diagnostic_status_values(status)
            if 'solve_time' in values or 'status' in values:
                diag_items.append(record)
                diag_stamps.append(_stamp_seconds(record.data))
                diag_values.append(values)
    diag_t = np.array(diag_stamps, dtype=float)
    if not (use_stamps and np.all(diag_t > 0.0)):
        diag_t = to_clock(diag_items) if diag_items else diag_t
    return BagData(bag=Path(bag), topics=roles, odom_t=odom_t,
                   odom_order=np.array([r.order for r in odom], dtype=np.int64),
                   poses=poses, paths=paths, cmd_t=cmd_t, cmd=cmd, diag_t=diag_t,
                   diag_values=diag_values, time_base=time_base, truncated=raw.truncated,
                   warnings=tuple(warnings), cmd_clock=cmd_clock)


# --------------------------------------------------------------------------- metrics


@dataclass(frozen=True)
class Tracking:
    """Odometry samples that had a path, with their errors (for metrics and plots)."""

    t: FloatArray
    poses: FloatArray
    cross_track: FloatArray
    heading: FloatArray
    path: FloatArray             # the last path (the goal is its end)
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
    """Return the count, rate (Hz) and interval statistics (s) of command times."""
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
    """Return the velocity bounds: given values first, else the diagnostics' last values."""
    bounds: dict[str, Any] = {}
    sources = set()
    for key in BOUND_KEYS:
        value = given.get(key)
        if value is not None:
            bounds[key] = float(value)
            sources.add('options')
            continue
        found = [_float(v[key]) for v in diag_values if key in v]
        found = [f for f in found if math.isfinite(f)]
        bounds[key] = found[-1] if found else None
        if found:
            sources.add('diagnostics')
    bounds['source'] = ' + '.join(sorted(sources)) or 'unknown'
    return bounds


def _beyond(values: FloatArray, limit: Optional[float], sign: float) -> Optional[NDArray]:
    """Return where ``sign * values`` exceeds ``sign * limit`` by more than the tolerance."""
    if limit is None:
        return None
    return sign * (values - limit) > BOUND_TOLERANCE * max(1.0, abs(limit))


def violation_masks(cmd: FloatArray, bounds: Mapping[str, Any]) -> dict[str, Optional[NDArray]]:
    """Return per-command masks of v and w beyond their bounds (None where not known)."""
    v, w = cmd[:, 0], cmd[:, 1]
    over = _beyond(v, bounds.get('max_linear_vel'), 1.0)
    under = _beyond(v, bounds.get('min_linear_vel'), -1.0)
    linear = over if under is None else (under if over is None else over | under)
    return {'linear': linear, 'angular': _beyond(np.abs(w), bounds.get('max_angular_vel'), 1.0)}


def bound_violations(cmd: FloatArray, bounds: Mapping[str, Any]) -> dict[str, Any]:
    """Count commands whose v or w is beyond the known bounds (None when none is known)."""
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
    odometry, a bad pose, the goal reached) are left out.
    """
    solve = np.array([_float(v.get('solve_time')) for v in diag_values
                      if v.get('status') not in IDLE_STATUSES], dtype=float)
    return solve[np.isfinite(solve)]


def controller_stats(diag_t: FloatArray, diag_values: Sequence[Mapping[str, str]],
                     t0: float) -> dict[str, Any]:
    """Return solve-time percentiles (s), status counts and the controller's own goal time."""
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


@dataclass(frozen=True)
class Analysis:
    """Result of ``analyze_bag``: the metrics document and the files written."""

    metrics: dict[str, Any]
    json_path: Optional[Path]
    plots: tuple[Path, ...]
    warnings: tuple[str, ...]
    data: BagData
    tracking: Tracking


def compute_metrics(data: BagData, bounds: Mapping[str, Optional[float]] | None = None,
                    convergence_threshold: float = 0.05, convergence_hold: float = 2.0,
                    goal_tolerance: float = 0.1) -> tuple[dict[str, Any], Tracking]:
    """Return the metrics document of decoded bag data (JSON-ready) and the tracking."""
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
    }
    return document, track


def analyze_bag(bag: Path, output: Optional[Path] = None, plots: bool = True,
                json_path: Optional[Path] = None, odom_topic: Optional[str] = None,
                path_topic: Optional[str] = None, cmd_topic: Optional[str] = None,
                diagnostics_topic: Optional[str] = None,
                bounds: Mapping[str, Optional[float]] | None = None,
                convergence_threshold: float = 0.05, convergence_hold: float = 2.0,
                goal_tolerance: float = 0.1) -> Analysis:
    """
    Analyze a bag: write its metrics and plots, and return them.

    The metrics go to ``json_path`` (default ``<output>/metrics.json``) and, with ``plots``,
    the PNG figures into ``output`` (default: the bag's folder).

    Raises BagError when the bag cannot be analyzed.
    """
    bag = Path(bag)
    data = load_bag(bag, odom_topic, path_topic, cmd_topic, diagnostics_topic)
    document, track = compute_metrics(data, bounds, convergence_threshold, convergence_hold,
                                      goal_tolerance)
    out = Path(output) if output is not None else (bag if bag.is_dir() else bag.parent)
    out.mkdir(parents=True, exist_ok=True)
    written: tuple[Path, ...] = ()
    if plots:
        written = write_plots(data, track, document, out)
        document['plots'] = [str(p) for p in written]
    target = Path(json_path) if json_path is not None else out / 'metrics.json'
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(json.dumps(json_ready(document), indent=2, allow_nan=False) + '\n',
                      encoding='utf-8')
    return Analysis(metrics=document, json_path=target, plots=written,
                    warnings=data.warnings, data=data, tracking=track)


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


# --------------------------------------------------------------------------- plots

ROBOT_COLOUR = (0.25, 0.41, 0.88)   # the seed's robot markers


def _robot_triangle(x: float, y: float, yaw: float, size: float) -> FloatArray:
    """Return the corners (3, 2) of a triangle at (x, y) pointing along yaw."""
    local = np.array([[1.0, 0.0], [-0.6, 0.55], [-0.6, -0.55]]) * size
    c, s = math.cos(yaw), math.sin(yaw)
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def write_plots(data: BagData, track: Tracking, document: Mapping[str, Any],
                out: Path) -> tuple[Path, ...]:
    """Write the four PNG figures of an analysis into ``out``; return their paths."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from matplotlib.patches import Circle, Polygon

    written = []
    t0 = float(track.t[0])
    t = track.t - t0
    m = track.metrics
    name = data.bag.name

    # 1. path, driven trajectory and robot poses.
    path = track.path
    xy = track.poses[:, :2]
    both = np.vstack([path[:, :2], xy])
    lo, hi = both.min(axis=0), both.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    width = float(np.clip(10.0 * span[0] / max(span[0], span[1]), 4.0, 12.0))
    height = float(np.clip(width * span[1] / span[0], 3.5, 9.0)) + 1.0
    fig, ax = plt.subplots(figsize=(width, height))
    ax.plot(path[:, 0], path[:, 1], 'r--', lw=1.5, label='path')
    ax.plot(xy[:, 0], xy[:, 1], '-', color=ROBOT_COLOUR, lw=1.2, label='driven trajectory')
    n_marks = 30
    # Small against the plot and against the spacing of the marks along the trajectory.
    size = min(0.02 * float(max(span)), 0.3 * max(m.distance_travelled, 1e-3) / n_marks)
    marks = np.unique(np.searchsorted(t, np.linspace(0.0, t[-1], n_marks)))
    for i in marks[marks < t.size]:
        x, y, yaw = track.poses[i]
        if np.all(np.isfinite([x, y, yaw])):
            ax.add_patch(Polygon(_robot_triangle(x, y, yaw, size), closed=True,
                                 facecolor=ROBOT_COLOUR, edgecolor='k', lw=0.5))
    ax.plot([], [], '>', color=ROBOT_COLOUR, mec='k', mew=0.5, ls='none',
            label=f'robot pose (every {t[-1] / max(n_marks - 1, 1):.1f} s)')
    ax.plot(*xy[0], 'o', color='tab:green', ms=7, label='start')
    ax.add_patch(Circle(tuple(path[-1, :2]), m.goal_tolerance, fill=False, color='k', lw=1.0))
    ax.plot(*path[-1, :2], 'kx', ms=8, label=f'goal (tolerance {m.goal_tolerance:g} m)')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.4)
    ax.set_title(f'{name}: cross-track RMS {m.cross_track_rms * 100:.1f} cm, '
                 f'max {m.cross_track_max * 100:.1f} cm; goal '
                 + (f'reached at {m.time_to_goal:.1f} s' if m.goal_reached else 'not reached'))
    ax.legend(loc='best', fontsize=8, framealpha=0.85)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[0]))

    # 2. tracking errors over time.
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    ax1.plot(t, track.cross_track * 100.0, color=ROBOT_COLOUR, lw=1.0,
             label='cross-track error (+ left of path)')
    thr = m.convergence_threshold * 100.0
    ax1.axhspan(-thr, thr, color='tab:green', alpha=0.12,
                label=f'convergence band (\u00b1{thr:g} cm)')
    ax2.plot(t, np.degrees(track.heading), color='tab:orange', lw=1.0, label='heading error')
    for ax in (ax1, ax2):
        if m.convergence_time is not None:
            ax.axvline(m.convergence_time, color='tab:green', ls=':', lw=1.2,
                       label=f'converged at {m.convergence_time:.1f} s')
        if m.time_to_goal is not None:
            ax.axvline(m.time_to_goal, color='k', ls='--', lw=1.0,
                       label=f'goal at {m.time_to_goal:.1f} s')
        ax.grid(True, alpha=0.4)
        ax.legend(loc='upper right', fontsize=8)
    ax1.set_ylabel('cross-track error [cm]')
    ax2.set_ylabel('heading error [deg]')
    ax2.set_xlabel(f'time [s] ({data.time_base}, from the start of the motion)')
    ax1.set_title(f'{name}: tracking error (RMS {m.cross_track_rms * 100:.2f} cm, heading RMS '
                  f'{math.degrees(m.heading_rms):.2f} deg)')
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[1]))

    # 3. commands against bounds.
    bounds = document['bounds']
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    tc = data.cmd_t - t0
    ax1.step(tc, data.cmd[:, 0], where='post', color=ROBOT_COLOUR, lw=1.0, label='v command')
    ax2.step(tc, data.cmd[:, 1], where='post', color='tab:purple', lw=1.0, label='w command')
    lines = ((ax1, bounds.get('max_linear_vel'), 'max_linear_vel'),
             (ax1, bounds.get('min_linear_vel'), 'min_linear_vel'),
             (ax2, bounds.get('max_angular_vel'), 'max_angular_vel'),
             (ax2, -bounds['max_angular_vel'] if bounds.get('max_angular_vel') is not None
              else None, '-max_angular_vel'))
    for ax, value, label in lines:
        if value is not None:
            ax.axhline(value, color='r', ls='--', lw=1.0, label=f'{label} = {value:.3g}')
    if data.cmd.size:
        masks = violation_masks(data.cmd, bounds)
        for ax, column, key in ((ax1, 0, 'linear'), (ax2, 1, 'angular')):
            bad = masks[key]
            if bad is not None and bad.any():
                ax.plot(tc[bad], data.cmd[bad, column], 'rx', ms=5,
                        label=f'beyond bounds ({int(bad.sum())})')
    else:
        ax1.text(0.5, 0.5, 'no commands in the bag', transform=ax1.transAxes, ha='center')
    ax1.set_ylabel('v [m/s]')
    ax2.set_ylabel('w [rad/s]')
    ax2.set_xlabel(f'time [s] ({data.time_base}, from the start of the motion)')
    ax2.set_xlim(-0.02 * t[-1] - 0.5, 1.02 * t[-1] + 0.5)   # the tracked span (sharex)
    rate = document['commands']['rate_hz']
    known = (f'bounds from {bounds["source"]}' if bounds['source'] != 'unknown'
             else 'bounds unknown: see --max-linear-vel')
    ax1.set_title(f'{name}: velocity commands ('
                  + (f'{rate:.1f} Hz, ' if rate else '') + f'{known})')
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.4)
        ax.legend(loc='upper right', fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[2]))

    # 4. solve-time histogram.
    solve = solve_times(data.diag_values) * 1e3
    fig, ax = plt.subplots(figsize=(8, 4.5))
    if solve.size:
        ax.hist(solve, bins=60, range=(0.0, float(solve.max()) * 1.02), color=ROBOT_COLOUR,
                edgecolor='white', lw=0.5, label=f'{solve.size} ticks')
        ax.set_yscale('log')        # the tail of rare slow ticks stays visible
        for q, style in ((50.0, '-'), (99.0, '--')):
            value = float(np.percentile(solve, q))
            ax.axvline(value, color='k', ls=style, lw=1.0, label=f'p{q:g} = {value:.2f} ms')
        ax.legend(loc='upper right', fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no solve_time in the diagnostics', transform=ax.transAxes,
                ha='center')
    ax.set_xlabel('solve time per controller tick [ms]')
    ax.set_ylabel('controller ticks (sampled by the diagnostics)')
    ax.grid(True, which='major', alpha=0.4)
    ax.set_title(f'{name}: histogram of MPC solve times (from /diagnostics)')
    fig.tight_layout()
    written.append(_save(fig, out / PLOT_FILES[3]))
    return tuple(written)


def _save(fig: Any, path: Path) -> Path:
    from matplotlib import pyplot as plt
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- command line


def _fmt(value: Any, scale: float = 1.0, digits: int = 3, unit: str = '') -> str:
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, (int, np.integer)) and scale == 1.0:
        return f'{int(value)}{" " + unit if unit else ""}'
    return f'{float(value) * scale:.{digits}g}{" " + unit if unit else ""}'


def format_table(document: Mapping[str, Any]) -> str:
    """Return the main metrics as an aligned two-column text table."""
    tr = document['tracking']
    cmd = document['commands']
    solve = document['controller']['solve_time']
    viol = document['bound_violations']
    bounds = document['bounds']
    rows = [
        ('odometry samples (tracked)', _fmt(tr['samples'])),
        ('duration', _fmt(tr['duration'], digits=4, unit='s')),
        ('path length', _fmt(tr['path_length'], digits=4, unit='m')),
        ('distance travelled', _fmt(tr['distance_travelled'], digits=4, unit='m')),
        ('cross-track error RMS', _fmt(tr['cross_track_rms'], 100.0, unit='cm')),
        ('cross-track error max', _fmt(tr['cross_track_max'], 100.0, unit='cm')),
        ('heading error RMS', _fmt(tr['heading_rms'], 180.0 / math.pi, unit='deg')),
        (f'time to converge (< {tr["convergence_threshold"] * 100:g} cm)',
         _fmt(tr['convergence_time'], digits=4, unit='s')),
        ('cross-track RMS after convergence', _fmt(tr['cross_track_rms_converged'], 100.0,
                                                   unit='cm')),
        ('cross-track max after convergence', _fmt(tr['cross_track_max_converged'], 100.0,
                                                   unit='cm')),
        (f'goal reached (within {tr["goal_tolerance"]:g} m)', _fmt(tr['goal_reached'])),
        ('time to goal', _fmt(tr['time_to_goal'], digits=4, unit='s')),
        ('final distance to goal', _fmt(tr['final_distance_to_goal'], 100.0, unit='cm')),
        ('after the goal (not tracked)',
         f"{_fmt(document['after_goal']['samples'])} samples, "
         f"{_fmt(document['after_goal']['duration'], digits=4, unit='s')}"),
        ('controller says goal reached', _fmt(document['controller']['goal_reached'])),
        ('commands (while on the path)', _fmt(cmd['count'])),
        ('command rate', _fmt(cmd['rate_hz'], digits=4, unit='Hz')),
        ('command interval std (jitter)', _fmt(cmd['interval_std'], 1e3, unit='ms')),
        ('command interval p99', _fmt(cmd['interval_p99'], 1e3, unit='ms')),
        ('command interval max', _fmt(cmd['interval_max'], 1e3, unit='ms')),
        ('command times from', str(cmd.get('clock', '-'))),
        ('solve time p50', _fmt(solve['p50'], 1e3, unit='ms')),
        ('solve time p99', _fmt(solve['p99'], 1e3, unit='ms')),
        ('solve time max', _fmt(solve['max'], 1e3, unit='ms')),
        (f'bounds ({bounds["source"]})',
         f'v in [{_fmt(bounds["min_linear_vel"])}, {_fmt(bounds["max_linear_vel"])}] m/s, '
         f'|w| <= {_fmt(bounds["max_angular_vel"])} rad/s'),
        ('commands beyond bounds (v / w)',
         f'{_fmt(viol["total"])} ({_fmt(viol["linear"])} / {_fmt(viol["angular"])})'),
    ]
    width = max(len(name) for name, _ in rows)
    return '\n'.join(f'{name:<{width}}  {value}' for name, value in rows)


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``analyze``."""
    parser = argparse.ArgumentParser(
        prog='analyze', description='Tracking metrics and plots of a rosbag2 MCAP bag.')
    parser.add_argument('bag', type=Path, help='bag directory (metadata.yaml + .mcap) or a '
                        '.mcap file')
    parser.add_argument('--odom-topic', help='odometry topic (default: by type)')
    parser.add_argument('--path-topic', help='reference path topic (default: by type)')
    parser.add_argument('--cmd-topic', help='velocity command topic (default: by type)')
    parser.add_argument('--diagnostics-topic', help='diagnostics topic (default: by type)')
    parser.add_argument('--output', type=Path, help='folder for metrics.json and the plots '
                        '(default: the bag folder)')
    parser.add_argument('--no-plots', action='store_true', help='write no PNG figures')
    parser.add_argument('--json', type=Path, help='metrics file (default: OUTPUT/metrics.json)')
    parser.add_argument('--max-linear-vel', type=float, help='controller bound on v [m/s]')
    parser.add_argument('--min-linear-vel', type=float, help='controller lower bound on v '
                        '[m/s] (negative when reversing is allowed)')
    parser.add_argument('--max-angular-vel', type=float, help='controller bound on |w| '
                        '[rad/s]')
    parser.add_argument('--convergence-threshold', type=float, default=0.05,
                        help='cross-track error below which the robot is on the path [m] '
                        '(default 0.05)')
    parser.add_argument('--convergence-hold', type=float, default=2.0,
                        help='for how long it must stay below it [s] (default 2)')
    parser.add_argument('--goal-tolerance', type=float, default=0.1,
                        help='distance to the path end that counts as the goal [m] '
                        '(default 0.1)')
    return parser


def run(args: argparse.Namespace) -> Analysis:
    """Run ``analyze_bag`` with parsed command-line arguments."""
    return analyze_bag(
        args.bag, output=args.output, plots=not args.no_plots, json_path=args.json,
        odom_topic=args.odom_topic, path_topic=args.path_topic, cmd_topic=args.cmd_topic,
        diagnostics_topic=args.diagnostics_topic,
        bounds={'max_linear_vel': args.max_linear_vel, 'min_linear_vel': args.min_linear_vel,
                'max_angular_vel': args.max_angular_vel},
        convergence_threshold=args.convergence_threshold,
        convergence_hold=args.convergence_hold, goal_tolerance=args.goal_tolerance)


def report(analysis: Analysis) -> str:
    """Return the text printed after an analysis: the bag, the table, the files written."""
    lines = [f'bag: {analysis.metrics["bag"]}']
    lines.append(format_table(analysis.metrics))
    lines.append(f'metrics: {analysis.json_path}')
    lines.extend(f'plot: {p}' for p in analysis.plots)
    return '\n'.join(lines)


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Analyze a bag from the command line; return 0, or 1 if it cannot be analyzed."""
    args = build_parser().parse_args(argv)
    try:
        analysis = run(args)
    except (BagError, OSError, ValueError) as exc:
        print(f'analyze: {exc}', file=sys.stderr)
        return 1
    for warning in analysis.warnings:
        print(f'analyze: warning: {warning}', file=sys.stderr)
    print(report(analysis))
    return 0


if __name__ == '__main__':
    sys.exit(main())
