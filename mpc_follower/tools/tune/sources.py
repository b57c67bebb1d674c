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
The paths ``tune`` runs on: built-in shapes, path files, and the paths of a recorded bag.

``--path`` takes, in turn:

* a built-in shape of ``core.paths`` (what ``path_publisher`` calls ``shape``), with its
  keyword arguments after a colon as a YAML mapping: ``figure_eight``,
  ``'sine:{length: 4.0}'``;
* a ``.csv`` / ``.yaml`` / ``.yml`` path file (``mpc_follower.path_files``, the path
  publisher's format);
* a bag directory or ``.mcap`` file (``--bag``): every distinct ``nav_msgs/Path`` on its
  path topic (``path`` by default, else the only Path topic), read raw (no ROS needed).

The robot starts on the path's first point, facing along it (a built-in shape that is also a
scenario of ``core.scenarios`` starts where that scenario does). A path with a yaw column
has a goal heading: its last yaw. A run lasts at most 1.5 times the time the path takes at
``desired_linear_vel``, plus 5 s.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.paths import PATHS
from mpc_follower.core.reference import validate_path
from mpc_follower.core.scenarios import make_scenario, SCENARIO_NAMES
from mpc_follower.path_files import build_shape, load_path_file, PathFileError
from mpc_follower.tools.tune.inputs import InputError

FloatArray = NDArray[np.float64]
PATH_TYPE = 'nav_msgs/msg/Path'


@dataclass(frozen=True)
class TunePath:
    """One path to run: its points, start pose and goal heading (None: none)."""

    name: str
    points: FloatArray               # (M, 2) or (M, 3)
    start: tuple[float, float, float]
    goal_yaw: Optional[float]

    @property
    def length(self) -> float:
        """Return how long the path is along it (m)."""
        return float(np.sum(np.hypot(*np.diff(self.points[:, :2], axis=0).T)))

    def duration(self, speed: float) -> float:
        """Return the longest run on this path at ``speed`` (m/s): 1.5 L / v + 5 s."""
        return 1.5 * self.length / max(speed, 1e-3) + 5.0


def _start_of(points: FloatArray) -> tuple[float, float, float]:
    if points.shape[1] == 3:
        yaw = float(points[0, 2])
    else:
        d = points[1:, :2] - points[0, :2]
        moved = np.nonzero(np.hypot(d[:, 0], d[:, 1]) > 1e-9)[0]
        yaw = float(math.atan2(d[moved[0], 1], d[moved[0], 0]))
    return (float(points[0, 0]), float(points[0, 1]), yaw)


def make_tune_path(name: str, points: Any, start: Optional[Sequence[float]] = None) -> TunePath:
    """Validate the points and build the path (start: its first pose unless given)."""
    try:
        p = validate_path(points)
    except ValueError as exc:
        raise InputError(f'{name}: {exc}') from None
    s = tuple(float(v) for v in start) if start is not None else _start_of(p)
    goal = float(p[-1, 2]) if p.shape[1] == 3 else None
    return TunePath(name, p, s, goal)   # type: ignore[arg-type]


def shape_path(spec: str) -> TunePath:
    """Build a built-in shape from ``NAME`` or ``NAME:{kwargs}``."""
    name, _, args = spec.partition(':')
    try:
        points = build_shape(name, args, what=f'--path {spec!r}')
    except ValueError as exc:
        raise InputError(str(exc)) from None
    start = None
    if name in SCENARIO_NAMES and not args.strip():
        scenario = make_scenario(name)
        if scenario.path_shape == name:
            start = scenario.start
    return make_tune_path(spec, points, start)


def _yaw(q: FloatArray) -> FloatArray:
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def bag_paths(bag: Path, topic: Optional[str] = None) -> list[TunePath]:
    """Return the distinct paths of a bag's path topic, in the order first received."""
    from mpc_follower.bagio.reader import BagError, read_raw
    from mpc_follower.pathcdr import path_array_from_cdr
    try:
        raw = read_raw(Path(bag))
    except (BagError, OSError) as exc:
        raise InputError(f'--bag {bag}: {exc}') from None
    path_topics = [t for t, ty in raw.topics.items() if ty == PATH_TYPE]
    if topic is None:
        named = [t for t in path_topics if t.lstrip('/') == 'path']
        if not named and len(path_topics) != 1:
            raise InputError(f'--bag {bag}: no `path` topic; give --bag-topic, one of '
                             f'{path_topics}')
        topic = (named or path_topics)[0]
    if topic not in path_topics:
        raise InputError(f'--bag {bag}: no {PATH_TYPE} topic {topic!r} (has {path_topics})')
    out: list[TunePath] = []
    seen: list[FloatArray] = []
    for record in raw.messages.get(topic, []):
        poses = path_array_from_cdr(record.data).poses
        if poses.shape[0] < 2:
            continue
        q = poses[:, 3:7]
        identity = np.allclose(q, [0.0, 0.0, 0.0, 1.0])
        points = poses[:, :2] if identity else np.column_stack([poses[:, :2], _yaw(q)])
        if any(p.shape == points.shape and np.array_equal(p, points) for p in seen):
            continue
        seen.append(points)
        out.append(make_tune_path(f'{Path(bag).name}#{len(out)}', points))
    if not out:
        raise InputError(f'--bag {bag}: no path with two poses or more on {topic}')
    return out


def load_path(spec: str) -> TunePath:
    """Build a path from a ``--path`` argument (a shape, or a path file by its extension)."""
    name = spec.partition(':')[0]
    if name in PATHS:
        return shape_path(spec)
    if Path(spec).suffix.lower() in ('.csv', '.yaml', '.yml'):
        try:
            return make_tune_path(Path(spec).name, load_path_file(spec))
        except PathFileError as exc:
            raise InputError(str(exc)) from None
    raise InputError(f'--path {spec!r}: neither a shape ({", ".join(sorted(PATHS))}) nor a '
                     '.csv/.yaml path file (a bag goes with --bag)')
