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
Benchmark the collision check's time per tick (core.collision.CollisionChecker.check).

The robot drives at 1 m/s along a gentle bend (radius 5 m; the path at 0.02 m spacing) with
the MPC's horizon N = 20 at 20 Hz (the prediction: 1 m along the path); braking at 0.5 m/s^2
after the reaction time (0.1 s scan period + one tick) from 1.05 m/s takes 1.26 m, so the
reference poses beyond the horizon are checked too. The scan is
ray-cast (core.raycast) with 1,000 beams over 270 degrees from a sensor 0.1 m ahead of the
base, in a corridor 0.8 m wide with a post 1.2 m ahead, 0.15 m beside the way: the obstacles near
the way put hundreds of points in the checked region. The clear-scan baseline is the same
robot in a room whose walls are 6 m away. Cases: disc and polygon footprints, with and
without the unseen-area check. ``run()`` returns the rows (for tools/benchmark.py).

The costmap cases check the same world as Nav2's local costmap would hold it: a rolling
window of 200 x 200 cells of 5 cm about the robot (10 m x 10 m), 100 in the obstacles and
50 out to 0.5 m (an inflation below the threshold: with Nav2's inscribed band at 99 the
corridor is blocked, see docs/obstacles.md); the cells at or above 99 are checked through
their centres (``core.costmap``), in the same run as the scan. The
costmap row's 'points' is its occupied cells; the cost of taking them from a new grid
(``Grid.occupied``, once per costmap, not per tick) is printed below the table.

The target is on the tick: at N = 20 the check adds at most 0.1 ms to the tick's p50. Each
case times, in the same loop (so under the same machine load), three things per tick: the
check alone; the tick with the check (the check, then ``PathFollower.compute`` at N = 20 on
the bend with the check's speed limit); and the tick without it (another, identical follower
given the same speed limit, so that both solve the same problem and the difference is the
check). The two ticks alternate which goes first. The addition is p50(with) - p50(without).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import gc
import math
import time
from typing import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.collision import CollisionChecker, CollisionConfig, CollisionResult
from mpc_follower.core.collision import ScanCoverage
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.costmap import cell_config, Grid, GridCells, INSCRIBED
from mpc_follower.core.follower import PathFollower
from mpc_follower.core.raycast import parse_obstacles, simulate_scan
from mpc_follower.core.scan import compose, scan_points, transform_points

FloatArray = NDArray[np.float64]

BEAMS = 1000
FIELD = 1.5 * math.pi                  # 270 degrees
SENSOR = (0.1, 0.0, 0.0)               # sensor pose in the base frame
RECT = '[[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-0.3, 0.2]]'
ACCEL = 0.5                            # braking (m/s^2)
TARGET_MS = 0.1                        # the check adds at most this to the tick's p50
TARGET_CASE = 'disc, obstacles near the way'
CELLS = 200                            # costmap cells per side
CELL = 0.05                            # m


@dataclass(frozen=True)
class Row:
    """Timing of one case (ms) and what the check found."""

    case: str
    points: int
    p50_ms: float               # the check alone
    p99_ms: float
    tick_p50_ms: float          # the tick with the check
    tick_p99_ms: float
    bare_p50_ms: float          # the tick without it (same speed limit)
    bare_p99_ms: float
    result: CollisionResult

    @property
    def added_ms(self) -> float:
        """Return what the check adds to the p50 of the tick (ms)."""
        return self.tick_p50_ms - self.bare_p50_ms


def bend(length: float = 6.0, radius: float = 5.0, spacing: float = 0.02) -> FloatArray:
    """Return poses (M, 3) along a left bend of the given radius from the origin."""
    s = np.arange(0.0, length + 0.5 * spacing, spacing)
    yaw = s / radius
    return np.column_stack([radius * np.sin(yaw), radius * (1.0 - np.cos(yaw)), yaw])


def corridor_world(path: FloatArray, half_width: float = 0.4) -> list[dict]:
    """Return posts along both sides of the path, a box wall, and a post beside the way ahead."""
    items = []
    for x, y, yaw in path[::10]:
        for side in (-1.0, 1.0):
            items.append({'type': 'circle', 'x': x - side * half_width * math.sin(yaw),
                          'y': y + side * half_width * math.cos(yaw), 'radius': 0.05})
    x, y, yaw = path[60]
    items.append({'type': 'circle', 'x': x - 0.15 * math.sin(yaw),
                  'y': y + 0.15 * math.cos(yaw), 'radius': 0.05})
    items.append({'type': 'box', 'x': 0.0, 'y': -0.6, 'width': 2.0, 'height': 0.1,
                  'yaw': 0.0})
    return items


def room_world() -> list[dict]:
    """Four walls 6 m from the robot."""
    return [{'type': 'box', 'x': x, 'y': y, 'width': w, 'height': h}
            for x, y, w, h in ((6.0, 0.0, 0.2, 12.0), (-6.0, 0.0, 0.2, 12.0),
                               (0.0, 6.0, 12.0, 0.2), (0.0, -6.0, 12.0, 0.2))]


def odom_points(items: list[dict], pose: FloatArray, seed: int = 0) -> FloatArray:
    """Ray-cast a scan from the sensor at ``pose`` and return its points in odom."""
    world = parse_obstacles(items)
    inc = FIELD / (BEAMS - 1)
    ranges = simulate_scan(world, compose(pose, SENSOR), -0.5 * FIELD, inc, BEAMS, 0.05,
                           12.0, noise_std=0.005, rng=seed)
    return transform_points(transform_points(
        scan_points(ranges, -0.5 * FIELD, inc, 0.05, 12.0), SENSOR), pose)


def costmap_grid(items: list[dict], pose: FloatArray, band: float = 0.0) -> Grid:
    """Return the world as a rolling costmap about ``pose``: 100 in, 99 within ``band``."""
    world = parse_obstacles(items)
    half = 0.5 * CELLS * CELL
    ticks = (np.arange(CELLS) + 0.5) * CELL
    gx, gy = np.meshgrid(ticks + pose[0] - half, ticks + pose[1] - half)
    d = np.full(gx.shape, np.inf)
    for x, y, r in world.circles:
        d = np.minimum(d, np.hypot(gx - x, gy - y) - r)
    for x, y, w, h, yaw in world.boxes:
        c, sn = math.cos(yaw), math.sin(yaw)
        lx, ly = c * (gx - x) + sn * (gy - y), -sn * (gx - x) + c * (gy - y)
        d = np.minimum(d, np.hypot(np.maximum(np.abs(lx) - 0.5 * w, 0.0),
                                   np.maximum(np.abs(ly) - 0.5 * h, 0.0)))
    values = np.where(d <= 0.0, 100, np.where(d <= band, INSCRIBED,
                                              np.where(d <= 0.5, 50, 0)))
    return Grid(values.astype(np.int8), CELL, (pose[0] - half, pose[1] - half, 0.0))


def time_check(checker: CollisionChecker, points: FloatArray, predicted: FloatArray,
               reference: FloatArray, coverage: ScanCoverage | None, speed: float,
               ticks: int, check: Callable[[], CollisionResult] | None = None
               ) -> tuple[FloatArray, FloatArray, FloatArray, CollisionResult]:
    """
    Time ``ticks`` checks and ticks with and without the check (after 100 untimed ones).

    Returns the times (ms) of the check alone, of the tick with it and of the tick without
    it, and the check's result. ``check``: another check to time (the costmap's) instead.
    """
    def scan_check() -> CollisionResult:
        return checker.check(points, predicted, reference, speed=speed, max_linear_accel=ACCEL,
                             scan_period=0.1, tick_period=0.05, coverage=coverage)

    check = check or scan_check
    pose = predicted[0]
    limit = check().allowed_speed
    with_check, without = _follower(reference), _follower(reference)

    def tick() -> None:
        with_check.compute(pose, speed_limit=check().allowed_speed)

    def bare() -> None:
        without.compute(pose, speed_limit=limit)

    for _ in range(100):
        result = check()
        tick()
        bare()
    gc.collect()
    alone, ticked, untouched = np.empty(ticks), np.empty(ticks), np.empty(ticks)
    clock = time.perf_counter_ns
    for i in range(ticks):
        t0 = clock()
        check()
        t1 = clock()
        if i % 2:
            tick()
            t2 = clock()
            bare()
            t3 = clock()
            ticked[i], untouched[i] = t2 - t1, t3 - t2
        else:
            bare()
            t2 = clock()
            tick()
            t3 = clock()
            untouched[i], ticked[i] = t2 - t1, t3 - t2
        alone[i] = t1 - t0
    return alone / 1e6, ticked / 1e6, untouched / 1e6, result


def _follower(path: FloatArray) -> PathFollower:
    """Return a follower at N = 20, 20 Hz on the path (as the benchmark's horizon assumes)."""
    follower = PathFollower(MpcConfig(horizon=20, controller_frequency=20.0))
    follower.set_path(path)
    return follower


def run(ticks: int = 2000, speed: float = 1.0) -> list[Row]:
    """Time every case; return the rows."""
    path = bend()
    predicted = _horizon(path, speed)
    pose = predicted[0]
    near = odom_points(corridor_world(path), pose)
    clear = odom_points(room_world(), pose)
    coverage = ScanCoverage.from_scan(-0.5 * FIELD, FIELD / (BEAMS - 1), BEAMS, SENSOR)
    cases = [('disc, clear scan (baseline)', CollisionConfig(), clear, None),
             (TARGET_CASE, CollisionConfig(), near, None),
             ('disc, obstacles + unseen area', CollisionConfig(), near, coverage),
             ('polygon, clear scan (baseline)', CollisionConfig(footprint=RECT), clear, None),
             ('polygon, obstacles near the way', CollisionConfig(footprint=RECT), near, None),
             ('polygon, obstacles + unseen area', CollisionConfig(footprint=RECT), near,
              coverage)]
    rows = []
    for name, cfg, pts, cov in cases:
        alone, ticked, bare, result = time_check(CollisionChecker(cfg), pts, predicted, path,
                                                 cov, speed, ticks)
        rows.append(Row(name, len(pts), *_p50_p99(alone), *_p50_p99(ticked), *_p50_p99(bare),
                        result))
    grid = costmap_grid(corridor_world(path), pose)
    cells = grid.occupied(INSCRIBED)
    for name, cfg in ((f'disc, costmap {CELLS} x {CELLS}', CollisionConfig()),
                      (f'polygon, costmap {CELLS} x {CELLS}', CollisionConfig(footprint=RECT))):
        checker = CollisionChecker(cell_config(cfg, CELL))

        def check(checker: CollisionChecker = checker) -> CollisionResult:
            return checker.check_sources([GridCells(cells)], predicted, path, speed=speed,
                                         max_linear_accel=ACCEL, scan_period=0.1,
                                         tick_period=0.05)
        alone, ticked, bare, result = time_check(checker, cells, predicted, path, None, speed,
                                                 ticks, check)
        rows.append(Row(name, len(cells), *_p50_p99(alone), *_p50_p99(ticked),
                        *_p50_p99(bare), result))
    return rows


def time_cells(ticks: int = 2000, speed: float = 1.0) -> tuple[float, float, int]:
    """Return p50, p99 (ms) of taking the occupied cells from a new grid, and their count."""
    path = bend()
    grid = costmap_grid(corridor_world(path), _horizon(path, speed)[0])
    times = np.empty(ticks)
    clock = time.perf_counter_ns
    for i in range(ticks):
        t0 = clock()
        cells = grid.occupied(INSCRIBED)
        times[i] = clock() - t0
    return (*_p50_p99(times / 1e6), len(cells))


def _p50_p99(ms: FloatArray) -> tuple[float, float]:
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 99))


def _horizon(path: FloatArray, speed: float, steps: int = 20, dt: float = 0.05) -> FloatArray:
    """Return N + 1 poses along the path at ``speed`` (the MPC's prediction, idealized)."""
    s = np.hypot(*np.diff(path[:, :2], axis=0).T).cumsum()
    s = np.concatenate(([0.0], s))
    want = speed * dt * np.arange(steps + 1)
    return np.column_stack([np.interp(want, s, path[:, i]) for i in range(3)])


def table(rows: Sequence[Row]) -> str:
    """Format the rows as a markdown table."""
    lines = ['| case | scan points | check p50 ms | check p99 ms | tick without p50 / p99 ms | '
             'tick with p50 / p99 ms | added to p50 ms | free distance m | '
             'allowed speed m/s | first contact |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|---|']
    for r in rows:
        res = r.result
        where = 'none' if res.clear else \
            f'{res.source}[{res.index}]{" (unseen)" if res.unseen else ""}'
        lines.append(f'| {r.case} | {r.points} | {r.p50_ms:.4f} | {r.p99_ms:.4f} | '
                     f'{r.bare_p50_ms:.4f} / {r.bare_p99_ms:.4f} | '
                     f'{r.tick_p50_ms:.4f} / {r.tick_p99_ms:.4f} | {r.added_ms:.4f} | '
                     f'{res.free_distance:.3f} | {res.allowed_speed:.3f} | {where} |')
    return '\n'.join(lines)


def verdict(rows: Sequence[Row]) -> str:
    """Return the PASS/FAIL line of the target (the tick addition of the target case)."""
    row = next(r for r in rows if r.case == TARGET_CASE)
    ok = row.added_ms <= TARGET_MS
    return (f'{"PASS" if ok else "FAIL"}: {TARGET_CASE}, N = 20, {BEAMS} beams: the check '
            f'adds {row.added_ms:.4f} ms to the p50 of the tick ({row.bare_p50_ms:.4f} -> '
            f'{row.tick_p50_ms:.4f} ms; {"<=" if ok else ">"} {TARGET_MS:g} ms); the check '
            f'alone: p50 {row.p50_ms:.4f} ms, p99 {row.p99_ms:.4f} ms')


def main(args: Sequence[str] | None = None) -> int:
    """Run the benchmark and print a markdown table and the check against the target."""
    parser = argparse.ArgumentParser(prog='collision_benchmark',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--ticks', type=int, default=2000, help='timed ticks per case')
    parser.add_argument('--speed', type=float, default=1.0, help='robot speed (m/s)')
    opts = parser.parse_args(args)
    rows = run(opts.ticks, opts.speed)
    print(table(rows))
    p50, p99, count = time_cells(max(opts.ticks // 4, 100), opts.speed)
    print(f'\ncostmap {CELLS} x {CELLS}: its {count} occupied cells taken from a new grid '
          f'(once per costmap) in p50 {p50:.4f} ms, p99 {p99:.4f} ms')
    print(f'\n{verdict(rows)}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
