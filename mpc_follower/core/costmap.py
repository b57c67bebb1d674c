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
A costmap as an obstacle source: the occupied cells of an occupancy grid.

``Grid``: the values (0-100, -1 unknown, as nav_msgs/OccupancyGrid holds them; rows along y),
the cell size and the pose of cell (0, 0)'s outer corner in the grid's frame. ``occupied``
gives the centres of the cells whose value is at or above a threshold (and of the unknown
cells, unless unknown is allowed) in the grid's frame; ``GridCells`` is them, taken into the
odometry frame, as an ``obstacles.ObstacleSource``.

A cell counts as occupied over its whole square. The checker tests points, so a cell is
checked as its centre with the margin grown by half the cell's diagonal
(``cell_config``): when the centre keeps ``collision_margin + h`` from the footprint, every
point of the cell keeps ``collision_margin`` (the triangle inequality). The check is
conservative by at most ``h`` (3.5 cm at Nav2's 5 cm cells) and otherwise exact.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision_config import CollisionConfig
from mpc_follower.core.obstacles import ObstaclePoints
from mpc_follower.core.scan import transform_points

FloatArray = NDArray[np.float64]

UNKNOWN = -1            # nav_msgs/OccupancyGrid: no information
MAX_VALUE = 100         # nav_msgs/OccupancyGrid: certainly occupied (Nav2: lethal)
# Nav2's costmap_2d publisher (costmap_2d_publisher.cpp, its cost translation table) maps
# INSCRIBED_INFLATED_OBSTACLE (253) to 99, LETHAL_OBSTACLE (254) to 100, NO_INFORMATION
# (255) to -1, FREE_SPACE (0) to 0 and the costs 1-252 to 1 + 97 (c - 1) / 251 (1-98).
INSCRIBED = 99


def check_grid_geometry(width: int, height: int, count: int, resolution: float,
                        origin: ArrayLike) -> None:
    """Raise ``ValueError`` naming what is wrong with a grid's size, cell size or origin."""
    if not (isinstance(resolution, (int, float)) and math.isfinite(resolution) and
            resolution > 0.0):
        raise ValueError(f'costmap: resolution must be finite and > 0, got {resolution!r}')
    if width < 0 or height < 0 or count != width * height:
        raise ValueError(f'costmap: {count} values for a grid of {width} x {height} cells')
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.shape != (3,) or not np.all(np.isfinite(o)):
        raise ValueError(f'costmap: the origin (x, y, yaw) must be finite, got {o.tolist()}')


@dataclass(frozen=True)
class Grid:
    """An occupancy grid: values (H, W), cell size (m), origin (x, y, yaw) in its frame."""

    data: NDArray[np.int8]          # row i is y = i; values 0-100, -1 unknown
    resolution: float
    origin: tuple[float, float, float]   # cell (0, 0)'s outer corner, the grid's axes

    def __post_init__(self) -> None:
        data = np.asarray(self.data)
        if data.ndim != 2:
            raise ValueError(f'costmap: the values must be a 2-D array, got {data.shape}')
        check_grid_geometry(data.shape[1], data.shape[0], data.size, self.resolution,
                            self.origin)
        object.__setattr__(self, 'origin', tuple(float(v) for v in self.origin))

    def occupied(self, threshold: int, allow_unknown: bool = True) -> FloatArray:
        """
        Return the centres (K, 2) of the occupied cells in the grid's frame (m).

        Occupied: a value at or above ``threshold`` (1-100), or unknown (-1) when not
        ``allow_unknown``. Row-major order (y, then x).
        """
        if not 1 <= threshold <= MAX_VALUE:
            raise ValueError(f'costmap: threshold must be in [1, {MAX_VALUE}], got '
                             f'{threshold!r}')
        data = np.asarray(self.data)
        mask = data >= threshold
        if not allow_unknown:
            mask |= data == UNKNOWN
        rows, cols = mask.nonzero()
        h = self.resolution
        local = np.column_stack([(cols + 0.5) * h, (rows + 0.5) * h])
        return transform_points(local, self.origin)


def half_diagonal(resolution: float) -> float:
    """Return the distance from a cell's centre to its corners (m)."""
    return resolution * math.sqrt(0.5)


def cell_config(config: CollisionConfig, resolution: float) -> CollisionConfig:
    """Return ``config`` with the margin grown by half a cell's diagonal (checks centres)."""
    return config.replace(collision_margin=config.collision_margin + half_diagonal(resolution))


class GridCells:
    """Occupied cells' centres (K, 2) in the odometry frame: an obstacle source."""

    def __init__(self, points: ArrayLike) -> None:
        """Take the centres (anything of 2K numbers, as rows x, y)."""
        self._points = np.asarray(points, dtype=float).reshape(-1, 2)

    def __len__(self) -> int:
        return len(self._points)

    def about(self, origin: FloatArray, yaw: float, radius: float) -> ObstaclePoints:
        """Return the centres within ``radius`` of ``origin`` (a grid holds many far ones)."""
        pts = self._points
        dx = pts[:, 0] - origin[0]
        dy = pts[:, 1] - origin[1]
        p2 = dx * dx
        p2 += dy * dy
        keep = (p2 <= radius * radius * (1.0 + 1e-9) + 1e-12).nonzero()[0]
        if len(keep) < len(pts):
            dx, dy, p2, pts = dx[keep], dy[keep], p2[keep], pts[keep]
        return ObstaclePoints(np.stack([dx, dy]), p2, pts)
