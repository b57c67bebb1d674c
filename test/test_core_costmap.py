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

"""The costmap as an obstacle source: threshold, frames, and the check against a brute force."""

import math

import numpy as np
import pytest

from mpc_follower.core.collision import CollisionChecker, CollisionConfig
from mpc_follower.core.costmap import cell_config, Grid, GridCells, half_diagonal, INSCRIBED
from mpc_follower.tools.collision_benchmark import bend

R, M = 0.2, 0.05
RES = 0.05
H = half_diagonal(RES)


def check(grid, way, threshold=INSCRIBED, allow_unknown=True, config=None):
    """Return the checker's result for the grid's cells along ``way`` (no path beyond)."""
    config = config or CollisionConfig(robot_radius=R, collision_margin=M)
    checker = CollisionChecker(cell_config(config, grid.resolution))
    cells = GridCells(grid.occupied(threshold, allow_unknown))
    return checker.check_sources([cells], way, None, speed=0.0, max_linear_accel=1.0,
                                 scan_period=0.1, tick_period=0.05)


def straight(length=3.0, n=31):
    """Return poses along +x from the origin."""
    x = np.linspace(0.0, length, n)
    return np.column_stack([x, np.zeros(n), np.zeros(n)])


def one_cell(value, col=40, row=20, shape=(41, 81), origin=(-1.0, -1.025, 0.0)):
    """Return a grid with one cell of ``value``; by default its centre is on the x-axis."""
    data = np.zeros(shape, dtype=np.int8)
    data[row, col] = value
    return Grid(data, RES, origin)


def test_a_cell_at_the_threshold_blocks_one_below_does_not():
    """Cell centre at x = 1.025 on the way: at 99 the contact is exact; 98 is free space."""
    grid = one_cell(99)
    centre = grid.occupied(99)
    assert centre == pytest.approx(np.array([[1.025, 0.0]]))
    hit = check(grid, straight())
    assert hit.free_distance == pytest.approx(1.025 - (R + M + H), abs=1e-9)
    assert hit.point == pytest.approx((1.025, 0.0))
    assert check(one_cell(98), straight()).clear
    # Lethal only (100): the inscribed cell is free; a lethal cell blocks at both thresholds.
    assert check(grid, straight(), threshold=100).clear
    assert not check(one_cell(100), straight(), threshold=100).clear
    assert not check(one_cell(100), straight()).clear


def test_unknown_cells_are_free_unless_unknown_is_not_allowed():
    """-1: no information; free by default (as RPP), an obstacle with allow_unknown false."""
    grid = one_cell(-1)
    assert check(grid, straight()).clear
    hit = check(grid, straight(), allow_unknown=False)
    assert hit.free_distance == pytest.approx(1.025 - (R + M + H), abs=1e-9)


def test_the_grid_origin_offset_and_rotation_place_the_cells():
    """Origin at (2, 1) turned 90 degrees: cell (row 3, col 5) is at 2 - 3.5 h, 1 + 5.5 h."""
    data = np.zeros((10, 10), dtype=np.int8)
    data[3, 5] = 100
    grid = Grid(data, RES, (2.0, 1.0, 0.5 * math.pi))
    (x, y), = grid.occupied(99)
    assert (x, y) == pytest.approx((2.0 - 3.5 * RES, 1.0 + 5.5 * RES))
    # On a way along y through that x: the contact is the cell's, less the grown reach.
    way = np.column_stack([np.full(31, x), np.linspace(0.0, 3.0, 31), np.full(31, 0.5 * math.pi)])
    hit = check(grid, way)
    assert hit.free_distance == pytest.approx(y - (R + M + H), abs=1e-9)
    assert hit.point == pytest.approx((x, y))


def test_a_malformed_grid_is_refused():
    """Values not matching the size, a zero cell size, a non-finite origin."""
    with pytest.raises(ValueError, match='resolution'):
        Grid(np.zeros((2, 2), dtype=np.int8), 0.0, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='origin'):
        Grid(np.zeros((2, 2), dtype=np.int8), RES, (math.nan, 0.0, 0.0))
    with pytest.raises(ValueError, match='2-D'):
        Grid(np.zeros(4, dtype=np.int8), RES, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='threshold'):
        one_cell(99).occupied(0)


def arc(poses):
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))))


def squares(data, resolution, origin, threshold, allow_unknown):
    """Per occupied cell, its centre in the grid's own axes, by loops over rows and columns."""
    out = []
    for row in range(data.shape[0]):
        for col in range(data.shape[1]):
            v = int(data[row, col])
            if v >= threshold or (v == -1 and not allow_unknown):
                out.append(((col + 0.5) * resolution, (row + 0.5) * resolution))
    return np.array(out).reshape(-1, 2)


def first_touch(poses, data, resolution, origin, reach, threshold=INSCRIBED,
                allow_unknown=True, step=1e-3):
    """
    Arc length where a disc of ``reach`` about the way first touches an occupied square.

    The way sampled every ``step`` m; each sample taken into the grid's axes and its
    distance to every occupied square worked out exactly. inf when none is touched.
    """
    centres = squares(data, resolution, origin, threshold, allow_unknown)
    if not len(centres):
        return math.inf
    s = arc(poses)
    samples = np.arange(0.0, s[-1] + 0.5 * step, step)
    px, py = np.interp(samples, s, poses[:, 0]), np.interp(samples, s, poses[:, 1])
    ox, oy, yaw = origin
    c, sn = math.cos(yaw), math.sin(yaw)
    lx = c * (px - ox) + sn * (py - oy)          # the samples in the grid's axes
    ly = -sn * (px - ox) + c * (py - oy)
    dx = np.maximum(np.abs(lx[:, None] - centres[:, 0]) - 0.5 * resolution, 0.0)
    dy = np.maximum(np.abs(ly[:, None] - centres[:, 1]) - 0.5 * resolution, 0.0)
    touched = (np.hypot(dx, dy) < reach).any(axis=1)
    return float(samples[touched.argmax()]) if touched.any() else math.inf


@pytest.mark.parametrize('seed', range(8))
def test_the_check_against_a_brute_force_over_the_squares(seed):
    """
    Random grids (offset, turned, Nav2's 0-100 and -1) along a bend, against the squares.

    The contact is never later than the first touch of a square by the disc grown by the
    margin, never earlier than that of the disc grown by half a cell's diagonal more (the
    bound of the check through the centres).
    """
    rng = np.random.default_rng(seed)
    way = bend(length=3.0, radius=rng.uniform(2.0, 8.0), spacing=0.05)
    shape = (60, 80)
    data = rng.choice([0, 30, 98, 99, 100, -1], size=shape,
                      p=[0.9, 0.03, 0.03, 0.015, 0.015, 0.01]).astype(np.int8)
    origin = (rng.uniform(-1.5, -0.5), rng.uniform(-1.5, -0.5), rng.uniform(-0.4, 0.4))
    # Free where the robot stands (0.5 m about the origin): the first contact is ahead.
    cols, rows = np.meshgrid(np.arange(shape[1]), np.arange(shape[0]))
    c, sn = math.cos(origin[2]), math.sin(origin[2])
    lx, ly = (cols + 0.5) * RES, (rows + 0.5) * RES
    wx, wy = origin[0] + c * lx - sn * ly, origin[1] + sn * lx + c * ly
    data[np.hypot(wx, wy) < 0.5] = 0
    grid = Grid(data, RES, origin)
    allow = bool(seed % 2)
    result = check(grid, way, allow_unknown=allow)
    late = first_touch(way, data, RES, origin, R + M, allow_unknown=allow)
    early = first_touch(way, data, RES, origin, R + M + H, allow_unknown=allow)
    assert early - 1e-3 - 1e-9 <= result.free_distance <= late + 1e-9, \
        (early, result.free_distance, late)
    assert 0.0 < early < math.inf   # the grids do put cells near the way, not at the start


def test_the_polygon_footprint_keeps_the_margin_from_every_cell():
    """A rectangle footprint: never later than a brute force of the disc that holds it."""
    rect = '[[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-0.3, 0.2]]'
    cfg = CollisionConfig(footprint=rect, collision_margin=M)
    grid = one_cell(100, col=40, row=20)
    hit = check(grid, straight(), config=cfg)
    # The front edge at x = 0.3 reaches the cell's near side (1.0) less the margin.
    assert 1.0 - 0.3 - M - H - 0.5 * cfg.sample_spacing - 0.02 <= hit.free_distance
    assert hit.free_distance <= 1.0 - 0.3 - M + 1e-9
