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
How close the robot came to obstacles, how long it was blocked, how often it touched one.

Clearance (m): the distance from the robot's disc (radius: ``--robot-radius``, else the
controller's ``robot_radius`` from its diagnostics, else 0.2 m, said so in the output) to
the nearest obstacle, 0 when overlapping. From the obstacles (``clearance_source``
'obstacles'): the true geometry of the sim's markers, at each odometry sample the set in
force at its time (the latest set stamped at or before it; samples before the first set
have none). From the scans when the bag has no obstacle markers ('scan'): at each scan, the
distance from the base origin to its nearest return (through the laser's mounting pose)
minus the radius. The minimum over the whole bag is ``min_clearance`` (None without
either).

Time blocked (s): the time the controller's diagnostics say ``status: blocked``, each such
sample counting until the next diagnostics sample (the last one until the last odometry).
Contacts: the sim's count (``contacts`` of its contact status), None if not recorded.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.clearance import disc_clearance
from mpc_follower.tools.analysis.load import BagData

FloatArray = NDArray[np.float64]

DEFAULT_ROBOT_RADIUS = 0.2      # m, when neither the options nor the diagnostics say
BLOCKED_STATUS = 'blocked'


def robot_radius(diag_values: Sequence[Mapping[str, str]],
                 given: Optional[float] = None) -> tuple[float, str]:
    """Return the robot radius (m) and where it came from: given, diagnostics or default."""
    if given is not None:
        return float(given), 'options'
    for values in reversed(diag_values):
        try:
            radius = float(values.get('robot_radius', ''))
        except ValueError:
            continue
        if math.isfinite(radius) and radius >= 0.0:
            return radius, 'diagnostics'
    return DEFAULT_ROBOT_RADIUS, f'default {DEFAULT_ROBOT_RADIUS:g} m (not in the diagnostics)'


def time_blocked(diag_t: FloatArray, diag_values: Sequence[Mapping[str, str]],
                 t_end: float) -> float:
    """Return the time (s) the diagnostics report status 'blocked' (see the module doc)."""
    if not len(diag_values):
        return 0.0
    t = np.asarray(diag_t, dtype=float)
    until = np.append(t[1:], max(float(t_end), float(t[-1])))
    blocked = np.array([v.get('status') == BLOCKED_STATUS for v in diag_values])
    return float(np.sum((until - t)[blocked]))


def obstacle_clearance(odom_t: FloatArray, poses: FloatArray,
                       sets: Sequence[tuple[float, Any]], radius: float) -> FloatArray:
    """Return the clearance (K,) of each pose to the obstacle set in force (NaN: none yet)."""
    out = np.full(len(odom_t), np.nan)
    starts = np.array([t for t, _ in sets], dtype=float)
    which = np.searchsorted(starts, odom_t, side='right') - 1
    for k, (_, obstacles) in enumerate(sets):
        mask = which == k
        if np.any(mask):
            out[mask] = disc_clearance(obstacles, poses[mask, :2], radius)
    return out


def pose_at(odom_t: FloatArray, poses: FloatArray, t: FloatArray) -> FloatArray:
    """Return the odometry poses (N, 3) interpolated at times ``t`` (s; yaw unwrapped)."""
    yaw = np.unwrap(poses[:, 2])
    return np.column_stack([np.interp(t, odom_t, poses[:, 0]),
                            np.interp(t, odom_t, poses[:, 1]), np.interp(t, odom_t, yaw)])


def scan_clearance(scans: Sequence[FloatArray], radius: float) -> FloatArray:
    """Return the clearance (S,) seen by each scan (points in the base frame; inf: none)."""
    return np.array([max(float(np.min(np.hypot(p[:, 0], p[:, 1]))) - radius, 0.0)
                     if len(p) else math.inf for p in scans], dtype=float)


def clearance_metrics(data: BagData, t0: float,
                      radius_given: Optional[float] = None) -> dict[str, Any]:
    """
    Return the clearance document keys: min_clearance, clearance_source, time_blocked, contacts.

    And 'clearance' (the details: robot radius and its source, the topics, when and where the
    minimum was, with its time from time zero ``t0``).
    """
    world = data.world
    radius, radius_source = robot_radius(data.diag_values, radius_given)
    source, minimum, at_t, at_pose = None, None, None, None
    if world.obstacle_sets:
        d = obstacle_clearance(data.odom_t, data.poses, world.obstacle_sets, radius)
        if np.any(np.isfinite(d)):
            k = int(np.nanargmin(np.where(np.isfinite(d), d, np.nan)))
            source, minimum = 'obstacles', float(d[k])
            at_t, at_pose = float(data.odom_t[k]), [float(v) for v in data.poses[k]]
    elif world.scans:
        d = scan_clearance(world.scans, radius)
        if np.any(np.isfinite(d)):
            k = int(np.argmin(d))
            source, minimum, at_t = 'scan', float(d[k]), float(world.scan_t[k])
            if data.odom_t.size:
                at_pose = [float(v) for v in pose_at(data.odom_t, data.poses,
                                                     np.array([at_t]))[0]]
    contacts = None
    for values in reversed(world.contact_values):
        try:
            contacts = int(values['contacts'])
            break
        except ValueError:
            continue
    t_end = float(data.odom_t[-1]) if data.odom_t.size else 0.0
    return {
        'min_clearance': minimum,
        'clearance_source': source,
        'time_blocked': time_blocked(data.diag_t, data.diag_values, t_end),
        'contacts': contacts,
        'clearance': {
            'robot_radius': radius, 'robot_radius_source': radius_source,
            'obstacles_topic': world.obstacles_topic, 'scan_topic': world.scan_topic,
            'obstacle_sets': len(world.obstacle_sets), 'scans': len(world.scans),
            'laser_pose_source': world.laser_pose_source or None,
            'min_clearance_time': at_t - t0 if at_t is not None else None,
            'min_clearance_pose': at_pose,
        },
    }
