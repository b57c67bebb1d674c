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

"""The disc check's whole result against a brute force: every point against every segment."""

import math

import numpy as np
import pytest

from mpc_follower.core import sweep
from mpc_follower.core.collision import allowed_speed, CollisionChecker
from mpc_follower.core.collision import HORIZON, ScanCoverage
from mpc_follower.tools.collision_benchmark import bend, corridor_world, odom_points

R, M = 0.2, 0.05
REACH = R + M
A, SCAN = 1.0, 0.1


def arc(poses):
    return np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))))


def entries(points, poses):
    """
    Per point: (arc length, way pose ending the step) of its first contact, or None.

    Every point against every segment in order, in plain floats: the first segment that
    comes within REACH of the point, entered where |a + t d - p| = REACH (t = 0 when the
    point is within REACH of the segment's start).
    """
    s = arc(poses)
    out = []
    for px, py in np.asarray(points, float).tolist():
        first = None
        if len(poses) == 1:
            if math.hypot(px - poses[0, 0], py - poses[0, 1]) < REACH:
                first = (0.0, 0)
        for i in range(len(poses) - 1):
            (ax, ay), (bx, by) = poses[i, :2].tolist(), poses[i + 1, :2].tolist()
            dx, dy, wx, wy = bx - ax, by - ay, px - ax, py - ay
            len2, wd, w2 = dx * dx + dy * dy, wx * dx + wy * dy, wx * wx + wy * wy
            t = min(max(wd / len2, 0.0), 1.0) if len2 > 1e-24 else 0.0
            if math.hypot(wx - t * dx, wy - t * dy) >= REACH:
                continue
            if w2 < REACH * REACH:
                first = (float(s[i]), i)
            else:
                t_in = (wd - math.sqrt(max(wd * wd - len2 * (w2 - REACH * REACH), 0.0))) / len2
                first = (float(s[i] + min(t_in, 1.0) * (s[i + 1] - s[i])), i + 1)
            break
        out.append(first)
    return out


def margin(points, poses):
    """Return the least | distance to the polyline - REACH | over the points (m)."""
    xy = poses[:, :2]
    worst = math.inf
    for p in np.asarray(points, float):
        if len(xy) == 1:
            dist = float(np.hypot(*(p - xy[0])))
        else:
            a, d = xy[:-1], xy[1:] - xy[:-1]
            len2 = np.maximum((d * d).sum(1), 1e-300)
            t = np.clip(((p - a) * d).sum(1) / len2, 0.0, 1.0)
            dist = float(np.hypot(*(a + t[:, None] * d - p).T).min())
        worst = min(worst, abs(dist - REACH))
    return worst


def unseen_points(poses, coverage, checked, resolution=0.05):
    """Return the unseen area's virtual points (odometry frame), as the module describes."""
    radius = checked + R + M
    extent = max(1.0, math.ceil(radius))
    ticks = np.arange(-extent, extent + 0.5 * resolution, resolution)
    grid = np.column_stack([g.ravel() for g in np.meshgrid(ticks, ticks)])
    norm = np.hypot(grid[:, 0], grid[:, 1])
    grid = grid[(norm <= radius) & ~coverage.seen(grid) & (norm > R + M + 1e-6)]
    c, s = math.cos(poses[0, 2]), math.sin(poses[0, 2])
    return grid @ np.array([[c, s], [-s, c]]) + poses[0, :2]


def assert_as_brute_force(points, poses, coverage=None):
    """Check with ``poses`` as the whole way (speed 0) and compare every field."""
    res = CollisionChecker().check(points, poses, speed=0.0, max_linear_accel=A,
                                   scan_period=SCAN, tick_period=0.0, coverage=coverage)
    points = np.asarray(points, float).reshape(-1, 2)
    found = [(e[0], e[1], tuple(p), False) for e, p in zip(entries(points, poses), points)
             if e is not None]
    if coverage is not None:
        virtual = unseen_points(poses, coverage, float(arc(poses)[-1]))
        found += [(max(e[0] - 0.05, 0.0), e[1], tuple(p), True)
                  for e, p in zip(entries(virtual, poses), virtual) if e is not None]
    clearance = max(float(np.hypot(*(points - poses[0, :2]).T).min()) - R, 0.0) \
        if len(points) else math.inf
    assert res.clearance == pytest.approx(clearance, abs=1e-12)
    assert res.checked_distance == pytest.approx(float(arc(poses)[-1]), abs=1e-12)
    if not found:
        assert res.clear and res.point is None and res.index == -1 and res.source == ''
        assert math.isinf(res.allowed_speed) and not res.unseen
        return
    least = min(f[0] for f in found)
    assert res.free_distance == pytest.approx(least, abs=1e-9)
    # The point named is one of those first touched (ties: grids, repeated points), and
    # the index names the pose ending the step of its contact.
    first = [f for f in found if f[0] <= least + 1e-9]
    assert any(res.point == pytest.approx(f[2], abs=1e-12) and res.index == f[1] and
               res.unseen == f[3] for f in first), (res, first)
    assert res.source == HORIZON
    assert res.allowed_speed == pytest.approx(allowed_speed(least, SCAN, A), abs=1e-9)


def turning(rng, n, step, turns, yaw0=0.0):
    yaw = yaw0 + np.concatenate(([0.0], np.cumsum(turns)))
    steps = np.broadcast_to(step, (n - 1,))
    xy = np.vstack([[0.0, 0.0], np.cumsum(steps[:, None] * np.column_stack(
        [np.cos(yaw[:-1]), np.sin(yaw[:-1])]), axis=0)])
    return np.column_stack([xy, yaw])


def random_way(rng, kind):
    n = int(rng.integers(2, 30))
    if kind == 'single':
        poses = np.array([[0.0, 0.0, rng.uniform(-3.0, 3.0)]])
    elif kind == 'in place':            # steps with no translation, turning
        steps = rng.uniform(0.0, 0.08, n - 1) * (rng.random(n - 1) < 0.5)
        poses = turning(rng, n, steps, rng.uniform(-0.8, 0.8, n - 1))
    elif kind == 'reversing':           # the poses face away from the way they go
        poses = turning(rng, n, rng.uniform(0.0, 0.1), rng.uniform(-0.2, 0.2, n - 1))
        poses[:, 2] += math.pi
    else:
        poses = turning(rng, n, rng.uniform(0.0, 0.1), rng.uniform(-0.3, 0.3, n - 1),
                        rng.uniform(-3.0, 3.0))
    poses[:, :2] += rng.uniform(-50.0, 50.0, 2)
    return poses


def random_points(rng, poses):
    kind = rng.integers(0, 4)
    n = int(rng.integers(1, 60))
    near = poses[rng.integers(0, len(poses), n), :2] + rng.uniform(-0.6, 0.6, (n, 2))
    if kind == 0:
        return near
    if kind == 1:                        # repeated points
        return np.vstack([near, near[::-1]])
    if kind == 2:                        # far ones among them
        return np.vstack([near, poses[0, :2] + rng.uniform(20.0, 30.0, (n, 2))])
    return np.zeros((0, 2))


@pytest.mark.parametrize('kind', ['turning', 'single', 'in place', 'reversing'])
def test_disc_result_is_that_of_every_point_against_every_segment(kind):
    rng = np.random.default_rng(['turning', 'single', 'in place', 'reversing'].index(kind))
    cases = 0
    while cases < 150:
        poses = random_way(rng, kind)
        points = random_points(rng, poses)
        if len(points) and margin(points, poses) < 1e-7:
            continue                     # too near the reach to call in plain floats
        assert_as_brute_force(points, poses)
        cases += 1


def test_disc_result_with_the_unseen_area_is_that_of_every_point_and_cell():
    rng = np.random.default_rng(5)
    for _ in range(20):
        poses = random_way(rng, 'turning')[:int(rng.integers(2, 12))]
        points = random_points(rng, poses)
        if len(points) and margin(points, poses) < 1e-7:
            continue
        half = rng.uniform(0.5, 2.9)
        coverage = ScanCoverage(-half, half, (rng.uniform(-0.2, 0.2), 0.0, 0.0))
        assert_as_brute_force(points, poses, coverage)


@pytest.mark.parametrize('coverage', [None, ScanCoverage(-0.75 * math.pi - 0.001,
                                                         0.75 * math.pi + 0.001,
                                                         (0.1, 0.0, 0.0))])
def test_disc_result_on_the_benchmark_bend_and_corridor(coverage):
    # The benchmark's scene (a 1,000-beam scan of a corridor and a post beside the way),
    # the way the bend's first 1.3 m; and the robot further on, the scan from there.
    path = bend()
    for start in (0, 40):
        poses = path[start:start + 66]
        points = odom_points(corridor_world(path), poses[0])
        assert margin(points, poses) > 1e-7
        assert_as_brute_force(points, poses, coverage)


def test_points_solved_one_by_one_give_the_vectorized_result_to_the_bit(monkeypatch):
    # The few points that touch the first touched segment are solved in floats, the many
    # (or when a later segment could hold the first contact) in arrays: the same operations.
    rng = np.random.default_rng(11)
    cases = [(random_way(rng, kind), None) for kind in ('turning', 'in place', 'reversing')
             for _ in range(60)]
    cases = [(poses, random_points(rng, poses)) for poses, _ in cases]
    path = bend()
    cases.append((path[:66], odom_points(corridor_world(path), path[0])))

    def results():
        checker = CollisionChecker()
        return [repr(checker.check(points, poses, speed=0.0, max_linear_accel=A,
                                   scan_period=SCAN, tick_period=0.0))
                for poses, points in cases]

    one_by_one = results()
    assert sum('inf' not in r.split('free_distance=')[1][:4] for r in one_by_one) > 50
    monkeypatch.setattr(sweep, '_FEW', -1)
    assert results() == one_by_one
