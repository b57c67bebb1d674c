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
What a bag holds of the robot's surroundings, decoded (``World``), for the clearance.

Topics by type unless given: ``visualization_msgs/msg/MarkerArray`` named ``obstacles`` (the
sim's ``~/obstacles``: each array is the whole set, CYLINDER circles and CUBE boxes),
``sensor_msgs/msg/LaserScan`` (preferring ``scan``), and the laser's mounting pose from
``/tf_static`` (the transform whose child is the scan's frame; without it the laser is
taken to be at the base origin, with a note). The sim's contact status comes from the
diagnostics (a status with the keys ``contact`` and ``contacts``).

Obstacle sets and scans are timed by their header stamps when the odometry's are used
(simulated time in a sim-time run; the sim stamps its first set at 0 s), else by their send
times put on the odometry's clock (``to_clock``). Scans are decoded only when there are no
obstacle markers (they are then the only view of the surroundings).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.bagio import BagError, decode, RawBag, Record

FloatArray = NDArray[np.float64]

MARKERS_TYPE = 'visualization_msgs/msg/MarkerArray'
SCAN_TYPE = 'sensor_msgs/msg/LaserScan'
TF_TYPE = 'tf2_msgs/msg/TFMessage'


@dataclass(frozen=True)
class World:
    """Obstacle sets, scans and the sim's contact status of a bag (times in s)."""

    obstacles_topic: Optional[str] = None
    scan_topic: Optional[str] = None
    obstacle_sets: list[tuple[float, Any]] = field(default_factory=list)  # (t, Obstacles)
    scan_t: FloatArray = field(default_factory=lambda: np.zeros(0))        # (S,) s
    scans: list[FloatArray] = field(default_factory=list)   # (K, 2) points, base frame, m
    laser_pose: FloatArray = field(default_factory=lambda: np.zeros(3))    # in the base
    laser_pose_source: str = ''    # '/tf_static' or why it was assumed
    contact_t: FloatArray = field(default_factory=lambda: np.zeros(0))     # (D,) s
    contact_values: list[dict[str, str]] = field(default_factory=list)


def _topic(topics: Mapping[str, str], given: Optional[str], type_name: str, name: str,
           warnings: list[str]) -> Optional[str]:
    if given is not None:
        if given not in topics:
            raise BagError(f'--{name}-topic {given}: not in the bag (topics: '
                           f'{", ".join(sorted(topics))})')
        return given
    found = sorted(t for t, kind in topics.items() if kind == type_name)
    named = [t for t in found if t.rstrip('/').split('/')[-1] == name]
    if name == 'obstacles':
        found = named          # other marker arrays are not obstacles
    chosen = (sorted(named, key=len) or found or [None])[0]
    if len(found) > 1:
        warnings.append(f'{name}: several topics ({", ".join(found)}); using {chosen} '
                        f'(choose with --{name}-topic)')
    return chosen


def _decoded(raw: RawBag, topic: Optional[str], warnings: list[str]) -> list[Record]:
    if topic is None or not raw.messages.get(topic):
        return []
    try:
        return decode(raw.topics[topic], raw.messages[topic])
    except Exception as exc:  # noqa: B902 - a type this installation cannot decode
        warnings.append(f'{topic}: cannot decode {raw.topics[topic]} ({exc}): left out')
        return []


def _laser_pose(raw: RawBag, frame: str, warnings: list[str]) -> tuple[FloatArray, str]:
    """Return the scan frame's pose in its parent from /tf_static, or zero and why not."""
    from mpc_follower.scan_conversions import transform_to_pose
    static = [t for t, kind in raw.topics.items() if kind == TF_TYPE and 'static' in t]
    for record in _decoded(raw, static[0] if static else None, warnings):
        for transform in record.data.transforms:
            if transform.child_frame_id == frame:
                return transform_to_pose(transform), f'/tf_static ({transform.header.frame_id}'\
                    f' -> {frame})'
    return np.zeros(3), f'assumed at the base origin (no static transform to {frame!r})'


def load_world(raw: RawBag, warnings: list[str], use_stamps: bool,
               to_clock: Callable[[Sequence[Record]], FloatArray],
               obstacles_topic: Optional[str] = None,
               scan_topic: Optional[str] = None,
               diagnostics: Sequence[Record] = ()) -> World:
    """
    Decode a bag's obstacle markers, scans (if no markers) and the sim's contact status.

    ``diagnostics`` are the decoded diagnostics records; ``to_clock`` maps records to the
    odometry's clock by their send times (used when ``use_stamps`` is false).
    """
    from mpc_follower.conversions import diagnostic_status_values, time_msg_to_seconds
    from mpc_follower.scan_conversions import markers_to_obstacles, scan_to_points
    from mpc_follower.core.scan import transform_points

    def times(records: list[Record], stamp: Callable[[Any], Any]) -> FloatArray:
        if use_stamps:
            return np.array([time_msg_to_seconds(stamp(r.data)) for r in records], dtype=float)
        return to_clock(records) if records else np.zeros(0)

    o_topic = _topic(raw.topics, obstacles_topic, MARKERS_TYPE, 'obstacles', warnings)
    s_topic = _topic(raw.topics, scan_topic, SCAN_TYPE, 'scan', warnings)
    records = [r for r in _decoded(raw, o_topic, warnings) if r.data.markers]
    t_sets = times(records, lambda m: m.markers[0].header.stamp)
    sets = sorted(((float(t), r.order, markers_to_obstacles(r.data.markers))
                   for t, r in zip(t_sets, records)), key=lambda item: item[:2])
    scan_t, scans = np.zeros(0), []
    laser, laser_source = np.zeros(3), ''
    if not sets:
        scan_records = _decoded(raw, s_topic, warnings)
        if scan_records:
            laser, laser_source = _laser_pose(raw, scan_records[0].data.header.frame_id,
                                              warnings)
            kept = []
            for record in scan_records:
                try:
                    scans.append(transform_points(scan_to_points(record.data), laser))
                    kept.append(record)
                except ValueError as exc:
                    warnings.append(f'{s_topic}: a malformed scan left out ({exc})')
            scan_t = times(kept, lambda m: m.header.stamp)
    contact_records, contact_values = [], []
    for record in diagnostics:
        for status in record.data.status:
            values = diagnostic_status_values(status)
            if 'contact' in values and 'contacts' in values:
                contact_records.append(record)
                contact_values.append(values)
    return World(obstacles_topic=o_topic, scan_topic=s_topic,
                 obstacle_sets=[(t, o) for t, _, o in sets], scan_t=scan_t, scans=scans,
                 laser_pose=laser, laser_pose_source=laser_source,
                 contact_t=times(contact_records, lambda m: m.header.stamp),
                 contact_values=contact_values)
