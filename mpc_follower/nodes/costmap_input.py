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
The controller's costmap intake and its obstacle check, as the scan's (``scan_input``).

``CostmapInput`` takes ``nav_msgs/OccupancyGrid`` messages (Nav2's ``local_costmap/costmap``;
``on_costmap``: a malformed one is refused with a throttled log and stops the robot until a
valid one comes). At a tick, ``check`` takes the latest grid's occupied cells (at or above
``lethal_cost_threshold``; unknown ones too unless ``allow_unknown``; once per grid) from the
grid's frame into the path's (the MPC's) through TF when that is another frame, and sweeps
the footprint along the same way as the scan's check, with the margin grown by half a cell's
diagonal (``core.costmap``): the speed limit, or why the robot must stop (no costmap yet, a
stale or malformed one, one that cannot be placed). The rules are in ``docs/obstacles.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rclpy.time import Time

from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.collision import CollisionChecker, CollisionConfig
from mpc_follower.core.costmap import cell_config, Grid, GridCells, half_diagonal
from mpc_follower.core.transforms import TransformBuffer
from mpc_follower.grid_conversions import occupancy_grid_to_grid
from mpc_follower.nodes.controller_inputs import stamp_nanoseconds
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.scan_input import (BLOCKED, CLEAR, COSTMAP_ERROR, DISABLED,
                                           INVALID_COSTMAP, LIMITED, NO_COSTMAP, ScanCheck,
                                           SensorIntake, STALE_COSTMAP, way_ahead)

FloatArray = NDArray[np.float64]

DEFAULT_COSTMAP_PERIOD = 0.5    # s: assumed until two have come (Nav2's publish_frequency 2 Hz)
SOURCE = 'costmap'


@dataclass(frozen=True)
class Costmap:
    """A costmap taken in: its grid, frame, stamp and arrival."""

    grid: Grid
    frame_id: str
    stamp: float | None     # header.stamp (s); None when unset
    received: float         # node clock (s)


class CostmapInput(SensorIntake):
    """The latest costmap and the obstacle check against its occupied cells."""

    def __init__(self, config: CollisionConfig, logger: Any,
                 tf: TransformBuffer | None = None, tf_missing: str = '') -> None:
        super().__init__(logger, 'costmap', DEFAULT_COSTMAP_PERIOD)
        self.tf = tf
        self.tf_missing = tf_missing
        self.config = config
        self._checkers: dict[float, CollisionChecker] = {}   # by cell size
        self.costmap: Costmap | None = None
        self._cells: tuple[Costmap, int, bool, FloatArray] | None = None   # grid-frame cache

    def set_config(self, config: CollisionConfig) -> None:
        """Check with a new shape or margin from the next tick on."""
        if config != self.config:
            self.config = config
            self._checkers.clear()

    def on_costmap(self, msg: Any, now: Time) -> None:
        """Keep ``msg`` as the latest costmap, or refuse it (malformed): stop until a good one."""
        t = now.nanoseconds * 1e-9
        try:
            grid = occupancy_grid_to_grid(msg)
        except ValueError as exc:
            self.refuse(f'malformed costmap refused: {exc}', t)
            return
        stamp_ns = stamp_nanoseconds(msg.header.stamp)
        stamp = None if stamp_ns is None else stamp_ns * 1e-9
        self.accept(stamp, self.costmap.stamp if self.costmap is not None else None)
        self.costmap = Costmap(grid, msg.header.frame_id, stamp, t)

    def age(self, now_s: float) -> float | None:
        """Return how long ago the latest costmap came (node clock, s; None: none yet)."""
        return None if self.costmap is None else now_s - self.costmap.received

    def check(self, now_s: float, pose: FloatArray, follower: PathFollower, cfg: MpcConfig,
              settings: NodeSettings, speed: float, odom_frame: str,
              path_frame: str) -> ScanCheck:
        """Return this tick's check against the costmap, as ``ScanInput.check`` does."""
        if not settings.use_collision_detection:
            return ScanCheck(DISABLED, source=SOURCE)
        costmap = self.costmap
        if self.invalid:
            return ScanCheck(INVALID_COSTMAP, self.invalid, source=SOURCE)
        if costmap is None:
            return ScanCheck(NO_COSTMAP, 'waiting for a first costmap on '
                             f'{settings.local_costmap_topic} (observation_sources '
                             f"'{settings.observation_sources}')", source=SOURCE)
        age = now_s - costmap.received
        if not 0.0 <= age <= settings.costmap_timeout:
            why = 'received after the node clock time (the clock jumped back)' if age < 0 \
                else f'{age:.2f} s old (costmap_timeout {settings.costmap_timeout:g} s)'
            return ScanCheck(STALE_COSTMAP, f'the latest costmap is {why}', source=SOURCE)
        target = (path_frame or odom_frame).lstrip('/')
        try:
            cells = self._cells_in(costmap, target, odom_frame, settings, now_s)
        except LookupError as exc:
            return ScanCheck(COSTMAP_ERROR, f'cannot place the costmap: {exc}',
                             source=SOURCE)
        checker = self._checker(costmap.grid.resolution)
        period = min(self.period, settings.costmap_timeout)
        way, ahead = way_ahead(pose, follower, cfg, speed, period, checker.config)
        result = checker.check_sources(
            [GridCells(cells)], way, ahead, speed=speed, max_linear_accel=cfg.max_linear_accel,
            scan_period=period, tick_period=cfg.dt,
            extra_delay=cfg.input_delay + max(cfg.time_constants))
        # The clearance to the cells' squares, not their centres (to within half a diagonal).
        h = half_diagonal(costmap.grid.resolution)
        result = replace(result, clearance=max(result.clearance - h, 0.0))
        if result.clear:
            return ScanCheck(CLEAR, result=result, source=SOURCE)
        return ScanCheck(BLOCKED if result.blocked else LIMITED,
                         speed_limit=result.allowed_speed, result=result, source=SOURCE)

    def _checker(self, resolution: float) -> CollisionChecker:
        """Return the checker of cells of ``resolution`` (the margin grown by h)."""
        checker = self._checkers.get(resolution)
        if checker is None:
            checker = self._checkers[resolution] = CollisionChecker(
                cell_config(self.config, resolution))
        return checker

    def _cells_in(self, costmap: Costmap, target: str, odom_frame: str,
                  settings: NodeSettings, now_s: float) -> FloatArray:
        """
        Return the occupied cells' centres in ``target`` (the grid frame's cached per grid).

        A costmap with an empty frame_id is taken to be in odometry's frame.
        """
        key = (settings.lethal_cost_threshold, settings.allow_unknown)
        cached = self._cells
        if cached is not None and cached[0] is costmap and cached[1:3] == key:
            cells = cached[3]
        else:
            cells = costmap.grid.occupied(*key)
            self._cells = (costmap, *key, cells)
        frame = costmap.frame_id.lstrip('/') or odom_frame.lstrip('/')
        if not frame or frame == target or not target:
            return cells
        if self.tf is None:
            raise LookupError(f"the costmap is in '{frame}', not '{target}', and there is no "
                              f'TF ({self.tf_missing})')
        result = self.tf.lookup(target, frame, now=now_s)
        if not result.ok:
            raise LookupError(f"no transform from the costmap frame '{frame}' to '{target}': "
                              f'{result.error}')
        return result.transform.apply_2d(cells) if len(cells) else cells
