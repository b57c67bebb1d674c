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
Read and decode what the analysis needs from a bag, every time on one clock (``BagData``).

Topics are found by type unless given: ``nav_msgs/msg/Odometry`` (odometry),
``nav_msgs/msg/Path`` (the reference path: not a ``*predicted*``/``*reference*`` plan),
``geometry_msgs/msg/Twist`` or ``TwistStamped`` (commands, preferring ``cmd_vel``) and
``diagnostic_msgs/msg/DiagnosticArray`` (the controller's diagnostics).

Odometry and diagnostics use their header stamps (simulated time in a sim-time run);
commands without a stamp (a Twist) are put on that clock by their MCAP publish time (the
middleware's source timestamp) or log time, whichever agrees with the odometry stamps (a
stable offset: the log time of a recorder on the simulated clock, in a sim-time run), else
by interpolating their send time between odometry samples (see ``command_times``; the clock
used is reported as ``commands.clock``); unstamped diagnostics are interpolated that way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.bagio import BagError, decode, read_raw, Record
from mpc_follower.tools.analysis.world import load_world, World

FloatArray = NDArray[np.float64]

ODOM_TYPE = 'nav_msgs/msg/Odometry'
PATH_TYPE = 'nav_msgs/msg/Path'
CMD_TYPES = ('geometry_msgs/msg/Twist', 'geometry_msgs/msg/TwistStamped')
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
# Two clocks agree when their offset varies by less than this (s): a simulated /clock at
# 50 Hz read by the recorder lags the stamps by up to a tick or two.
CLOCK_AGREEMENT = 0.1


def timing_ns(records: Sequence[Record]) -> NDArray[np.int64]:
    """
    Return when messages were sent (ns): their publish times if all have one, else log times.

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
    """
    Return the topic of each role (odom, path, cmd, diagnostics): given, else by type.

    ``topics`` maps topic -> type name; None for a role no topic has. A choice among several
    is added to ``warnings``. Raises BagError if a given topic is not in ``topics``.
    """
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
    odom_t: FloatArray             # (K,) s
    odom_order: NDArray[np.int64]  # (K,) receive order (Record.order)
    poses: FloatArray              # (K, 3) [x m, y m, yaw rad]
    paths: list[tuple[int, FloatArray]]   # (receive order, (M, 2|3) points in m [, rad];
    #                                        (0, 2) if empty)
    cmd_t: FloatArray              # (C,) s
    cmd: FloatArray                # (C, 2) [v m/s, w rad/s]
    diag_t: FloatArray             # (D,) s
    diag_values: list[dict[str, str]]   # one diagnostics status's key -> value each
    time_base: str                 # 'header stamps' or 'bag times'
    truncated: bool
    warnings: tuple[str, ...]
    cmd_clock: str = 'bag times'   # which clock the command times come from
    twists: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # (K, 2) odometry
    #                                 twist [v m/s, w rad/s]
    twist_cov: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))  # (K, 2) its
    #                                 covariance diagonal for v, w
    world: World = field(default_factory=World)   # obstacles, scans, the sim's contacts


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
    Return the times (s) of unstamped commands on the odometry stamps' clock, and its name.

    ``stamps`` are the odometry's header stamps (s), ``to_clock`` maps records to that clock
    by their send time (the fallback).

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
             diagnostics_topic: Optional[str] = None,
             require: Sequence[str] = ('odom', 'path'),
             obstacles_topic: Optional[str] = None,
             scan_topic: Optional[str] = None) -> BagData:
    """
    Read and decode a bag's odometry, paths, commands and diagnostics.

    ``bag`` is a bag directory or a ``.mcap`` file; a topic left None is found by type
    (``choose_topics``). Every time is put on the odometry stamps' clock (s; see the module
    docstring). Raises BagError when the bag has no messages of a role in ``require``
    (default odometry and a path). The obstacles, scans and the sim's contact status are
    in ``world`` (``analysis.world``; ``obstacles_topic`` and ``scan_topic`` as the others).
    """
    from mpc_follower.conversions import (diagnostic_status_values, odometry_to_pose,
                                          odometry_to_twist, path_to_array, twist_to_cmd)
    raw = read_raw(bag)
    warnings = list(raw.warnings)
    if not raw.topics:
        raise BagError(f'no messages could be read from {bag}')
    roles = choose_topics(raw.topics, odom_topic, path_topic, cmd_topic, diagnostics_topic,
                          warnings)
    for role in require:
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
    twists = np.array([odometry_to_twist(r.data) for r in odom], dtype=float).reshape(-1, 2)
    twist_cov = np.array([(r.data.twist.covariance[0], r.data.twist.covariance[35])
                          for r in odom], dtype=float).reshape(-1, 2)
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
    diag_records = decoded('diagnostics')
    for record in diag_records:
        for status in record.data.status:
            values = diagnostic_status_values(status)
            if 'solve_time' in values or 'status' in values:
                diag_items.append(record)
                diag_stamps.append(_stamp_seconds(record.data))
                diag_values.append(values)
    diag_t = np.array(diag_stamps, dtype=float)
    if not (use_stamps and np.all(diag_t > 0.0)):
        diag_t = to_clock(diag_items) if diag_items else diag_t
    world = load_world(raw, warnings, use_stamps, to_clock, obstacles_topic, scan_topic,
                       diag_records)
    return BagData(bag=Path(bag), topics=roles, odom_t=odom_t,
                   odom_order=np.array([r.order for r in odom], dtype=np.int64),
                   poses=poses, paths=paths, cmd_t=cmd_t, cmd=cmd, diag_t=diag_t,
                   diag_values=diag_values, time_base=time_base, truncated=raw.truncated,
                   warnings=tuple(warnings), cmd_clock=cmd_clock, twists=twists,
                   twist_cov=twist_cov, world=world)
