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
The controller's costmap intake in process: where a grid's cells go, and when it stops.

A grid in its own frame is placed in the path's through TF; no costmap, a stale, a
malformed or an unplaceable one stop the robot with the reason, as the scan's cases do.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from rclpy.time import Time
from test_scan_input import follower, Log

from mpc_follower.core import MpcConfig
from mpc_follower.core.collision import CollisionConfig
from mpc_follower.core.costmap import half_diagonal
from mpc_follower.core.transforms import Transform, TransformBuffer
from mpc_follower.grid_conversions import grid_to_occupancy_grid
from mpc_follower.nodes.costmap_input import CostmapInput
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.scan_input import (BLOCKED, CLEAR, COSTMAP_ERROR, DISABLED,
                                           INVALID_COSTMAP, LIMITED, NO_COSTMAP,
                                           STALE_COSTMAP, tighter)

RES = 0.05
REACH = 0.2 + 0.05 + half_diagonal(RES)


def grid_msg(value: int, col: int, frame: str = 'odom', stamp: float = 1.0,
             origin: tuple[float, float, float] = (-1.0, -1.025, 0.0)) -> Any:
    """Return a 41 x 80 grid with one cell of ``value``, centre ((col + 0.5) h, 1.025) local."""
    data = np.zeros((41, 80), dtype=np.int8)
    data[20, col] = value
    return grid_to_occupancy_grid(data, RES, origin, frame, stamp)


def check(inputs: CostmapInput, now: float, path_frame: str = '', **settings: Any) -> Any:
    """Run the tick's check at ``now`` for a robot at rest at the origin facing +x."""
    settings = {'observation_sources': 'costmap', **settings}
    now = at(now).nanoseconds * 1e-9      # as the node has it: from the clock's ns
    return inputs.check(now, np.zeros(3), follower(), MpcConfig(), NodeSettings(**settings),
                        0.5, 'odom', path_frame)


def at(t: float) -> Time:
    return Time(nanoseconds=int(round(t * 1e9)))


def test_a_cell_at_the_threshold_limits_and_the_threshold_applies_at_run_time():
    """A 99 cell 0.625 m ahead limits the speed; with lethal_cost_threshold 100 it is free."""
    inputs = CostmapInput(CollisionConfig(), Log(), TransformBuffer())
    # Column 32: the cell's centre at x = -1 + 32.5 h = 0.625, y = 0 (on the way).
    inputs.on_costmap(grid_msg(99, 32), at(1.0))
    result = check(inputs, 1.0)
    assert result.status == LIMITED and result.source == 'costmap', result
    np.testing.assert_allclose(result.result.point, (0.625, 0.0), atol=1e-9)
    assert result.result.clearance == pytest.approx(0.625 - 0.2 - half_diagonal(RES))
    assert result.result.free_distance == pytest.approx(0.625 - REACH)
    assert check(inputs, 1.0, lethal_cost_threshold=100).status == CLEAR
    inputs.on_costmap(grid_msg(-1, 32), at(1.1))
    assert check(inputs, 1.1).status == CLEAR
    assert check(inputs, 1.1, allow_unknown=False).status == LIMITED
    # A cell within reach of the robot blocks (centre at x = 0.275 < REACH).
    inputs.on_costmap(grid_msg(100, 25), at(1.2))
    assert check(inputs, 1.2).status == BLOCKED


def test_a_grid_in_its_own_frame_is_placed_through_tf():
    """The grid in 'local_map', odom -> local_map turned by 90 degrees; the path in 'map'."""
    tf = TransformBuffer()
    assert not tf.add('odom', 'local_map', 0.0, Transform.from_2d(1.0, -1.0, 0.5 * math.pi),
                      static=True)
    inputs = CostmapInput(CollisionConfig(), Log(), tf)
    # A local_map point (lx, ly) is at (1 - ly, -1 + lx) in odom. Column 8 with the origin
    # at (-0.425, -0.625): local (0.0, 0.4), odom (0.6, -1.0): beside the way, clear.
    inputs.on_costmap(grid_msg(100, 8, 'local_map', origin=(-0.425, -0.625, 0.0)), at(1.0))
    assert check(inputs, 1.0).status == CLEAR
    # Origin (0.575, -0.625): local (1.0, 0.4), odom (0.6, 0.0): on the way.
    inputs.on_costmap(grid_msg(100, 8, 'local_map', origin=(0.575, -0.625, 0.0)), at(1.1))
    result = check(inputs, 1.1)
    assert result.status == LIMITED, result
    np.testing.assert_allclose(result.result.point, (0.6, 0.0), atol=1e-9)
    # The path in 'map', which TF does not know: the costmap cannot be placed.
    unplaced = check(inputs, 1.1, path_frame='map')
    assert unplaced.status == COSTMAP_ERROR and "'local_map' to 'map'" in unplaced.message
    assert unplaced.stop


def test_without_a_usable_costmap_the_robot_stops_and_says_why():
    """None yet, stale, malformed (logged once a second), then valid again; disabled."""
    log = Log()
    inputs = CostmapInput(CollisionConfig(), log, TransformBuffer())
    none = check(inputs, 0.5)
    assert none.status == NO_COSTMAP and 'local_costmap/costmap' in none.message and none.stop
    inputs.on_costmap(grid_msg(0, 32), at(1.0))
    assert check(inputs, 1.0).status == CLEAR
    stale = check(inputs, 2.01)
    assert stale.status == STALE_COSTMAP and 'costmap_timeout 1 s' in stale.message
    bad = grid_msg(0, 32)
    bad.info.resolution = 0.0
    inputs.on_costmap(bad, at(2.1))
    inputs.on_costmap(bad, at(2.2))
    refused = check(inputs, 2.2)
    assert refused.status == INVALID_COSTMAP and 'resolution' in refused.message
    assert sum('malformed costmap refused' in line for line in log.lines) == 1, log.lines
    inputs.on_costmap(grid_msg(0, 32), at(2.3))
    assert check(inputs, 2.3).status == CLEAR
    assert check(inputs, 2.3, use_collision_detection=False).status == DISABLED


def test_the_tighter_of_scan_and_costmap_binds_and_either_stopping_stops():
    """tighter: the first that stops, else the least speed limit (None: none)."""
    from mpc_follower.nodes.scan_input import ScanCheck, STALE_SCAN
    scan = ScanCheck(LIMITED, speed_limit=0.4)
    costmap = ScanCheck(LIMITED, speed_limit=0.3, source='costmap')
    assert tighter([scan, costmap]) is costmap
    assert tighter([ScanCheck(CLEAR), costmap]) is costmap
    assert tighter([scan, ScanCheck(CLEAR, source='costmap')]) is scan
    stale = ScanCheck(STALE_SCAN, 'old')
    assert tighter([stale, costmap]) is stale
    assert tighter([scan, ScanCheck(STALE_COSTMAP, source='costmap')]).status == STALE_COSTMAP


def test_the_costmap_parameters_are_validated():
    """observation_sources names scan and/or costmap; the threshold is an integer 1-100."""
    assert NodeSettings(observation_sources='costmap scan').uses('costmap')
    assert not NodeSettings().uses('costmap') and NodeSettings().uses('scan')
    for bad in ('', 'laser', 'scan laser'):
        with pytest.raises(ValueError, match='observation_sources'):
            NodeSettings(observation_sources=bad)
    for bad in (0, 101, True, 99.0):
        with pytest.raises(ValueError, match='lethal_cost_threshold'):
            NodeSettings(lethal_cost_threshold=bad)
    with pytest.raises(ValueError, match='costmap_timeout'):
        NodeSettings(costmap_timeout=0.0)
