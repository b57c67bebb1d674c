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
What the collision check is configured with: the robot's shape and margin, and a scan's view.

``CollisionConfig``: the footprint (a disc or Nav2's polygon), the clearance kept from every
obstacle point and how the polygon's sweep is sampled (the controller node declares its
parameters from it). ``ScanCoverage``: the bearings a scan sees from its sensor's pose in
the base frame; outside them the area is unseen (``obstacles.UnseenArea``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import cached_property
import math
from typing import Any, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.footprint import circumradius, parse_footprint
from mpc_follower.core.scan import inverse_transform_points

FloatArray = NDArray[np.float64]


def _desc(text: str, unit: str = '', lo: float | None = None, hi: float | None = None) -> dict:
    return {'description': text, 'unit': unit, 'min': lo, 'max': hi}


@dataclass(frozen=True)
class CollisionConfig:
    """The robot's shape and the clearance it keeps from every scan point (SI units)."""

    robot_radius: float = field(default=0.2, metadata=_desc(
        'radius of the disc footprint (used when footprint is unset)', 'm', 1e-3, 10.0))
    footprint: str = field(default='', metadata=_desc(
        "polygon footprint '[[x, y], [x, y], ...]' in the base frame (Nav2's form); "
        "overrides robot_radius when set ('' or '[]': unset)"))
    collision_margin: float = field(default=0.05, metadata=_desc(
        'clearance the robot keeps from every scan point', 'm', 0.0, 5.0))
    sample_spacing: float = field(default=0.02, metadata=_desc(
        'polygon footprint: largest motion of a footprint point between two checked poses; '
        'the polygon is inflated by half of it', 'm', 1e-3, 0.5))
    unseen_is_obstacle: bool = field(default=True, metadata=_desc(
        "the area outside the scan's angular range counts as occupied near the robot"))
    unseen_resolution: float = field(default=0.05, metadata=_desc(
        'grid spacing of the virtual points that fill the unseen area', 'm', 5e-3, 1.0))

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == 'float':
                ok = isinstance(value, (int, float)) and not isinstance(value, bool) and \
                    math.isfinite(value)
                if not ok:
                    raise ValueError(f'{f.name}: must be a finite number, got {value!r}')
                value = float(value)
                object.__setattr__(self, f.name, value)
                lo, hi = f.metadata['min'], f.metadata['max']
                if not lo <= value <= hi:
                    raise ValueError(f'{f.name}: must be in [{lo}, {hi}], got {value!r}')
            elif f.type == 'bool' and not isinstance(value, bool):
                raise ValueError(f'{f.name}: must be true or false, got {value!r}')
            elif f.type == 'str' and not isinstance(value, str):
                raise ValueError(f'{f.name}: must be a string, got {value!r}')
        parse_footprint(self.footprint)

    @cached_property
    def polygon(self) -> FloatArray | None:
        """Convex hull (P, 2) of the footprint polygon, counter-clockwise; None for a disc."""
        return parse_footprint(self.footprint)

    @property
    def radius(self) -> float:
        """Radius of the footprint's circumscribed circle about the base origin (m)."""
        return circumradius(self.polygon, self.robot_radius)

    @property
    def inflation(self) -> float:
        """How far the checked footprint reaches beyond the robot's (m)."""
        if self.polygon is None:
            return self.collision_margin
        return self.collision_margin + 0.5 * self.sample_spacing

    def replace(self, **changes: Any) -> 'CollisionConfig':
        """Return a validated copy with ``changes`` applied."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f'{sorted(unknown)[0]}: not a CollisionConfig field')
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'CollisionConfig':
        """Build from a mapping of field names (unknown keys raise ``ValueError``)."""
        return cls().replace(**dict(values))

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Per field: name, default, type name, description, unit, min and max (for ROS)."""
        return [{'name': f.name, 'default': f.default, 'type': f.type, **f.metadata}
                for f in dataclasses.fields(CollisionConfig)]


@dataclass(frozen=True)
class ScanCoverage:
    """The bearings a scan sees: [angle_min, angle_max] (rad) from its sensor's pose in base."""

    angle_min: float
    angle_max: float
    sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        values = (self.angle_min, self.angle_max, *self.sensor_pose)
        if len(self.sensor_pose) != 3 or not all(math.isfinite(v) for v in values):
            raise ValueError(f'coverage: angles and sensor pose (x, y, yaw) must be finite, '
                             f'got {self!r}')
        if self.angle_max < self.angle_min:
            raise ValueError(f'coverage: angle_max ({self.angle_max}) < angle_min '
                             f'({self.angle_min})')
        object.__setattr__(self, 'sensor_pose', tuple(float(v) for v in self.sensor_pose))

    @classmethod
    def from_scan(cls, angle_min: float, angle_increment: float, count: int,
                  sensor_pose: ArrayLike = (0.0, 0.0, 0.0)) -> 'ScanCoverage':
        """Coverage of ``count`` beams; each beam covers half an increment on either side."""
        last = angle_min + angle_increment * max(count - 1, 0)
        half = 0.5 * abs(angle_increment)
        return cls(min(angle_min, last) - half, max(angle_min, last) + half,
                   tuple(float(v) for v in np.asarray(sensor_pose, dtype=float)[:3]))

    @property
    def full(self) -> bool:
        """Whether the scan sees all around."""
        return self.angle_max - self.angle_min >= 2.0 * math.pi - 1e-9

    def seen(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether each base-frame point (K, 2) lies within the covered bearings."""
        q = inverse_transform_points(points, self.sensor_pose)
        if self.full:
            return np.ones(len(q), dtype=bool)
        rel = (np.arctan2(q[:, 1], q[:, 0]) - self.angle_min) % (2.0 * math.pi)
        return rel <= self.angle_max - self.angle_min
