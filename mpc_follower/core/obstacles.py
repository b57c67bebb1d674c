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
What the way is checked against: obstacle sources, each giving points near the robot.

``CollisionChecker.check_sources`` takes any objects with the ``ObstacleSource`` interface:
one call, ``about(origin, yaw, radius)``, returning the source's points about the robot's
position (``ObstaclePoints``). Two sources are here: ``ScanPoints`` (a scan's points in the
odometry frame) and ``Unseen`` (the area a scan's angular range does not cover, filled with
virtual points by ``UnseenArea``). A costmap's occupied cells (``costmap.GridCells``) are
one more source, checked with the margin grown by half a cell's diagonal
(``costmap.cell_config``).

Unseen area (``unseen_is_obstacle`` true): the part of the plane around the robot that the
scan's angular range does not cover counts as occupied: it is filled with virtual points on a
grid of ``unseen_resolution`` out to the length of the checked way plus the footprint's
radius, minus the robot's own footprint inflated by the margin (where the robot stands is
known to be free), and they are checked like scan points. The robot does not drive or turn
into what its scan cannot see; beyond ``range_max`` is not treated as unseen.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.collision_config import CollisionConfig, ScanCoverage
from mpc_follower.core.footprint import edge_planes

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ObstaclePoints:
    """A source's points about the robot's position, as the checker takes them."""

    q: FloatArray                  # (2, K): x and y rows, less the robot's position (m)
    p2: FloatArray                 # (K,): |q|^2 (m^2)
    # (K, 2) the same points in the odometry frame as the source has them (the point named
    # in the result); None: q plus the robot's position.
    odom: FloatArray | None = None
    cell: float = 0.0              # the points stand for an area to within this (m): a
    #                                contact with them counts this much nearer
    unseen: bool = False           # the points stand for area the robot cannot see (they do
    #                                not count in the clearance)

    def point(self, index: int, origin: FloatArray) -> tuple[float, float]:
        """Return the point ``index`` in the odometry frame (``origin``: the robot's x, y)."""
        if self.odom is not None:
            p = self.odom[index]
        else:
            p = self.q[:, index] + origin
        return float(p[0]), float(p[1])


class ObstacleSource(Protocol):
    """What ``CollisionChecker.check_sources`` checks the way against."""

    def about(self, origin: FloatArray, yaw: float, radius: float) -> ObstaclePoints:
        """
        Return the points about ``origin`` (the robot's x, y in the odometry frame).

        ``yaw``: the robot's heading; ``radius``: the points farther than this from the
        robot cannot touch the checked way (a source may return them anyway).
        """


class ScanPoints:
    """A scan's points (K, 2), finite, in the odometry frame: an obstacle source."""

    def __init__(self, points: ArrayLike) -> None:
        """Take the points (anything of 2K numbers, as rows x, y)."""
        self._points = points

    def about(self, origin: FloatArray, yaw: float, radius: float) -> ObstaclePoints:
        """Return every point about ``origin`` (the radius is not used: all are returned)."""
        pts = np.asarray(self._points, dtype=float).reshape(-1, 2)
        # The points as rows x and y (2, K): the operations then run along the points.
        q = np.empty((2, len(pts)))
        np.subtract(pts[:, 0], origin[0], out=q[0])
        np.subtract(pts[:, 1], origin[1], out=q[1])
        p2 = q * q
        p2 = np.add(p2[0], p2[1], out=p2[0])
        return ObstaclePoints(q, p2, pts)


class UnseenArea:
    """
    The virtual points that fill what a scan does not see (kept between ticks).

    The grid is built once per coverage and extent, nearest points first (of several grid
    points touched first at the same arc length, the first of them in that order is the one
    named).
    """

    def __init__(self, config: CollisionConfig) -> None:
        """Fill with ``config``'s resolution, clear of its footprint inflated by the margin."""
        self.config = config
        self._grid_key: tuple | None = None
        # The virtual points in the base frame, nearest first, and their norms.
        self._grid = np.zeros((0, 2))
        self._grid_norm = np.zeros(0)
        self._grid_norm2 = np.zeros(0)

    def of(self, coverage: ScanCoverage) -> 'Unseen':
        """Return the source of the area outside ``coverage``."""
        return Unseen(self, coverage)

    def points(self, coverage: ScanCoverage, yaw: float,
               radius: float) -> tuple[FloatArray, FloatArray]:
        """
        Return the grid within ``radius`` of the robot, as rows x and y (2, K), and |q|^2.

        The points are about the robot's position, in odometry axes (the base frame turned
        by ``yaw``).
        """
        cfg = self.config
        extent = max(1.0, math.ceil(radius))
        key = (coverage, extent)
        if self._grid_key != key or self._grid_key is None:
            h = cfg.unseen_resolution
            ticks = np.arange(-extent, extent + 0.5 * h, h)
            gx, gy = np.meshgrid(ticks, ticks)
            grid = np.column_stack([gx.ravel(), gy.ravel()])
            grid = grid[np.hypot(grid[:, 0], grid[:, 1]) <= extent]
            grid = grid[~coverage.seen(grid)]
            # Where the robot stands (inflated by the margin) is known to be free.
            if cfg.polygon is None:
                own = np.hypot(grid[:, 0], grid[:, 1]) <= \
                    cfg.robot_radius + cfg.collision_margin + 1e-6
            else:
                normals, offsets = edge_planes(cfg.polygon)
                own = np.all(grid @ normals.T <= offsets + cfg.inflation + 1e-6, axis=1)
            grid = grid[~own]
            norm = np.hypot(grid[:, 0], grid[:, 1])
            order = np.argsort(norm, kind='stable')
            self._grid = grid[order]
            self._grid_norm = norm[order]
            self._grid_norm2 = self._grid_norm * self._grid_norm
            self._grid_key = key
        n = int(np.searchsorted(self._grid_norm, radius, side='right'))
        c, s = math.cos(yaw), math.sin(yaw)
        return (self._grid[:n] @ np.array([[c, s], [-s, c]])).T, self._grid_norm2[:n]


class Unseen:
    """The area outside a scan's coverage: an obstacle source (``UnseenArea.of``)."""

    def __init__(self, area: UnseenArea, coverage: ScanCoverage) -> None:
        """Take the area's grid and the scan's coverage."""
        self._area, self._coverage = area, coverage

    def about(self, origin: FloatArray, yaw: float, radius: float) -> ObstaclePoints:
        """Return the virtual points within ``radius``; the grid stands for the area to a cell."""
        q, p2 = self._area.points(self._coverage, yaw, radius)
        return ObstaclePoints(q, p2, None, self._area.config.unseen_resolution, True)
