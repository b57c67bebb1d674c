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

"""The collision check: free distance, allowed speed, footprints, reverse and unseen area."""

import math

from hypothesis import assume, given, settings, strategies as st
import numpy as np
import pytest

from mpc_follower.core.collision import allowed_speed, CollisionChecker
from mpc_follower.core.collision import CollisionConfig, HORIZON, REFERENCE, ScanCoverage
from mpc_follower.core.collision import stopping_distance
from mpc_follower.core.footprint import parse_footprint, polygon_distance
from mpc_follower.core.obstacles import ObstaclePoints, ScanPoints
from mpc_follower.core.raycast import parse_obstacles, simulate_scan
from mpc_follower.core.scan import scan_points, transform_points
from mpc_follower.core.sweep import _samples

R, M = 0.2, 0.05                      # default radius and margin
A, SCAN, TICK = 1.0, 0.1, 0.05        # accel, scan period, tick period
T_REACT = SCAN + TICK
RECT = '[[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-0.3, 0.2]]'


def line(x0, x1, n=21, y=0.0, yaw=0.0):
    """Poses along x from x0 to x1 at height y, facing yaw."""
    x = np.linspace(x0, x1, n)
    return np.column_stack([x, np.full(n, y), np.full(n, yaw)])


def check(points, predicted, reference=None, speed=0.5, config=None, **kw):
    checker = CollisionChecker(config or CollisionConfig())
    return checker.check(np.asarray(points, float).reshape(-1, 2), predicted, reference,
                         speed=speed, max_linear_accel=A, scan_period=SCAN, tick_period=TICK,
                         **kw)


def segment_distance(p, poly):
    a, b = poly[:-1, :2], poly[1:, :2]
    d = b - a
    len2 = np.maximum((d * d).sum(1), 1e-300)
    t = np.clip(((p - a) * d).sum(1) / len2, 0.0, 1.0)
    return float(np.hypot(*(a + t[:, None] * d - p).T).min())


def test_disc_straight_at_a_point_free_distance_and_stopping_equation():
    # The horizon covers 0.5 m; the stopping distance at 1 m/s needs the reference beyond it.
    pred, ref = line(0.0, 0.5), line(0.0, 3.0, 151)
    for distance, source in ((0.6, HORIZON), (0.9, REFERENCE)):
        res = check([[distance, 0.0]], pred, ref, speed=1.0)
        assert res.free_distance == pytest.approx(distance - R - M, abs=1e-9)
        assert res.source == source and not res.blocked
        v = res.allowed_speed
        assert v * T_REACT + v * v / (2 * A) == pytest.approx(res.free_distance, rel=1e-12)
        assert res.clearance == pytest.approx(distance - R)
        assert res.point == (distance, 0.0)
    # The index names the pose in its source array that ends the step of the first contact.
    res = check([[0.9, 0.0]], pred, ref, speed=1.0)
    assert ref[res.index - 1, 0] < 0.9 - R - M <= ref[res.index, 0] + 1e-12


def test_point_beyond_the_stopping_distance_is_clear_and_unlimited():
    pred, ref = line(0.0, 0.5), line(0.0, 10.0, 501)
    res = check([[4.0, 0.0]], pred, ref, speed=1.0)
    reach = 1.0 + A * TICK
    assert res.clear and math.isinf(res.allowed_speed) and not res.blocked
    assert stopping_distance(reach, T_REACT, A) <= res.checked_distance < 4.0 - R - M
    assert res.stopping_distance == pytest.approx(stopping_distance(1.0, T_REACT, A))


def test_allowed_speed_solves_the_stopping_equation():
    for s in (1e-6, 0.01, 0.3, 2.0, 50.0):
        v = allowed_speed(s, T_REACT, A)
        assert v * T_REACT + v * v / (2 * A) == pytest.approx(s, rel=1e-12)
    assert allowed_speed(0.0, T_REACT, A) == 0.0 == allowed_speed(-1.0, T_REACT, A)
    assert math.isinf(allowed_speed(math.inf, T_REACT, A))


def test_point_beside_the_way_clear_just_outside_blocks_just_inside():
    pred = line(0.0, 1.0)
    assert check([[0.5, R + M + 0.01]], pred).clear
    res = check([[0.5, R + M - 0.01]], pred)
    assert not res.clear and res.free_distance < 0.5


def corridor(path_xy, half_width, n=1000):
    """Wall points on both sides of a polyline at half_width from it."""
    d = np.gradient(path_xy, axis=0)
    normal = np.column_stack([-d[:, 1], d[:, 0]]) / np.hypot(d[:, 0], d[:, 1])[:, None]
    idx = np.linspace(0, len(path_xy) - 1, n // 2).astype(int)
    return np.vstack([path_xy[idx] + half_width * normal[idx],
                      path_xy[idx] - half_width * normal[idx]])


@pytest.mark.parametrize('bend_radius', [math.inf, 5.0])
def test_corridor_walls_beyond_the_footprint_are_clear_straight_and_on_a_bend(bend_radius):
    s = np.linspace(0.0, 4.0, 401)
    if math.isinf(bend_radius):
        xy = np.column_stack([s, np.zeros_like(s)])
        yaw = np.zeros_like(s)
    else:
        yaw = s / bend_radius
        xy = bend_radius * np.column_stack([np.sin(yaw), 1.0 - np.cos(yaw)])
    path = np.column_stack([xy, yaw])
    walls = corridor(xy, R + 0.15)
    res = check(walls, path[:51:2], path, speed=1.0)
    assert res.clear and res.clearance == pytest.approx(0.15, abs=1e-3)
    narrow = check(corridor(xy, R + M - 0.01), path[:51:2], path, speed=1.0)
    assert narrow.blocked


def test_turning_in_place_sweeps_the_circumscribed_circle():
    cfg = CollisionConfig(footprint=RECT)
    point = [[0.0, 0.33]]            # outside the rectangle, inside its 0.36 m circle
    still = np.zeros((1, 3))
    turn = np.column_stack([np.zeros(11), np.zeros(11), np.linspace(0.0, 0.3, 11)])
    assert check(point, still, config=cfg).clear
    res = check(point, turn, config=cfg)
    assert res.blocked and res.free_distance == 0.0 and res.source == HORIZON
    # A disc turning in place: the same disc, nothing changes.
    assert check([[0.0, R + M + 0.01]], turn).clear
    assert check([[0.0, R + M - 0.01]], turn).blocked


def test_reverse_path_with_an_obstacle_behind_limits_and_blocks():
    back = line(0.0, -0.5)             # facing +x, driving backwards
    ref = line(0.0, -3.0, 151)
    res = check([[-0.8, 0.0]], back, ref, speed=-1.0)
    assert res.free_distance == pytest.approx(0.8 - R - M, abs=1e-9)
    assert res.allowed_speed == pytest.approx(allowed_speed(0.8 - R - M, T_REACT, A))
    assert res.source == REFERENCE and ref[res.index, 0] < -(0.8 - R - M)
    assert check([[-(R + M) + 0.005, 0.0]], back, ref, speed=-0.5).blocked
    # Driving forwards, the same point behind does not matter.
    assert check([[-0.8, 0.0]], line(0.0, 0.5), line(0.0, 3.0, 151), speed=0.5).clear


def test_unseen_sector_behind_a_270_degree_laser():
    cov = ScanCoverage(-0.75 * math.pi, 0.75 * math.pi, (0.1, 0.0, 0.0))
    forward, back = line(0.0, 0.5), line(0.0, -0.5)
    assert check([], forward, coverage=cov).clear
    res = check([], back, speed=-0.5, coverage=cov)
    assert res.blocked and res.unseen and res.point[0] < 0.0
    assert check([], back, speed=-0.5, coverage=ScanCoverage(-math.pi, math.pi)).clear
    allow = CollisionConfig(unseen_is_obstacle=False)
    assert check([], back, speed=-0.5, coverage=cov, config=allow).clear
    # A narrow field of view: the disc's sides sweep into the unseen area at once.
    assert check([], forward, coverage=ScanCoverage(-0.5, 0.5)).blocked
    # A scan point nearer than the unseen area is the first contact.
    res = check([[0.4, 0.0]], forward, coverage=ScanCoverage(-2.0, 2.0))
    assert not res.unseen and res.free_distance == pytest.approx(0.4 - R - M)
    # Turning towards an unseen side with a polygon robot blocks too.
    turn = np.column_stack([np.zeros(11), np.zeros(11), np.linspace(0.0, 0.3, 11)])
    res = check([], turn, coverage=ScanCoverage(-0.5, 0.5), config=CollisionConfig(
        footprint=RECT))
    assert res.blocked and res.unseen


def test_scan_coverage_from_scan_and_seen():
    cov = ScanCoverage.from_scan(-1.0, 0.01, 201, (0.0, 0.0, math.pi))
    assert cov.angle_min == pytest.approx(-1.005) and cov.angle_max == pytest.approx(1.005)
    assert cov.seen([[-1.0, 0.0], [1.0, 0.0]]).tolist() == [True, False]
    assert ScanCoverage.from_scan(math.pi, -2 * math.pi / 360, 360).full
    with pytest.raises(ValueError, match='angle_max'):
        ScanCoverage(1.0, 0.0)


def test_polygon_footprint_from_nav2_string_and_straight_approach():
    hull = parse_footprint(RECT)
    assert hull.shape == (4, 2) and set(map(tuple, hull)) == {
        (0.3, 0.2), (0.3, -0.2), (-0.3, -0.2), (-0.3, 0.2)}
    cfg = CollisionConfig(footprint=RECT)
    assert cfg.radius == pytest.approx(math.hypot(0.3, 0.2))
    exact = 1.0 - 0.3 - M
    res = check([[1.0, 0.0]], line(0.0, 1.0), config=cfg)
    # Conservative, by at most a sample and the half-sample inflation.
    assert exact - 1.5 * cfg.sample_spacing - 1e-9 <= res.free_distance <= exact
    # Sideways the rectangle is narrower than the disc of its circumscribed circle.
    assert check([[0.5, 0.2 + M + 0.02]], line(0.0, 1.0), config=cfg).clear
    res = check([[0.5, 0.2 + M - 0.01]], line(0.0, 1.0), config=cfg)
    assert 0.5 - 0.3 - 0.1 < res.free_distance < 0.5 - 0.3


@pytest.mark.parametrize('text, match', [
    ('[[0, 0], [1, 0]]', 'at least 3'),
    ('[[0, 0], [1, 0], [2, 0]]', 'degenerate'),
    ('[[0, 0], [1, nan], [0, 1]]', 'form'),
    ('[[0, 0], [1, 0], [0, 1e999]]', 'finite'),
    ('[[0, 0, 0], [1, 0, 0], [0, 1, 0]]', 'pairs'),
    ('not a list', 'form'),
])
def test_malformed_footprints_raise(text, match):
    with pytest.raises(ValueError, match=match):
        parse_footprint(text)
    with pytest.raises(ValueError, match='footprint'):
        CollisionConfig(footprint=text)


def test_config_validates_and_describes_itself():
    names = {d['name']: d for d in CollisionConfig.describe()}
    assert names['robot_radius']['default'] == 0.2 and names['robot_radius']['unit'] == 'm'
    assert names['collision_margin']['default'] == 0.05
    assert 'footprint' in names and all('description' in d for d in names.values())
    assert parse_footprint('[]') is None and CollisionConfig(footprint='[]').polygon is None
    for bad in ({'robot_radius': 0.0}, {'collision_margin': -0.1}, {'robot_radius': 'x'},
                {'collision_margin': math.nan}, {'unseen_is_obstacle': 1},
                {'no_such_field': 1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            CollisionConfig.from_mapping(bad)
    assert CollisionConfig.from_mapping({'robot_radius': 1}).robot_radius == 1.0


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match='max_linear_accel'):
        CollisionChecker().check([], line(0, 1), speed=0.1, max_linear_accel=0.0,
                                 scan_period=SCAN, tick_period=TICK)
    with pytest.raises(ValueError, match='predicted'):
        check([], np.zeros((0, 3)))
    with pytest.raises(ValueError, match='reaction'):
        check([], line(0, 1), extra_delay=-1.0)


def test_extra_delay_lowers_the_allowed_speed():
    base = check([[1.0, 0.0]], line(0.0, 1.0))
    slow = check([[1.0, 0.0]], line(0.0, 1.0), extra_delay=0.2)
    assert slow.free_distance == base.free_distance
    assert slow.allowed_speed == pytest.approx(allowed_speed(base.free_distance,
                                                             T_REACT + 0.2, A))
    assert slow.allowed_speed < base.allowed_speed


def test_simulated_scan_of_a_box_ahead_gives_the_free_distance():
    world = parse_obstacles([{'type': 'box', 'x': 2.0, 'y': 0.0, 'width': 0.5,
                              'height': 2.0}])
    sensor = (0.1, 0.0, 0.0)                  # in the base frame
    robot = np.array([1.0, 0.0, 0.0])
    ranges = simulate_scan(world, transform_points([sensor[:2]], robot)[0].tolist() + [0.0],
                           -math.pi, 2 * math.pi / 720, 720, 0.05, 10.0)
    pts = transform_points(transform_points(
        scan_points(ranges, -math.pi, 2 * math.pi / 720, 0.05, 10.0), sensor), robot)
    path = line(1.0, 5.0, 201)
    res = check(pts, path[:21], path, speed=1.0)
    assert res.source == REFERENCE
    assert res.free_distance == pytest.approx(1.75 - 1.0 - R - M, abs=1e-6)


coord = st.floats(-2.0, 2.0, allow_nan=False)


def turning_poses(turns, step):
    """Poses of a robot that turns by each angle in turn after each step of ``step`` m."""
    yaw = np.cumsum([0.0] + turns)
    xy = np.vstack([[0.0, 0.0], np.cumsum(step * np.column_stack(
        [np.cos(yaw[:-1]), np.sin(yaw[:-1])]), axis=0)])
    return np.column_stack([xy, yaw])


@settings(max_examples=200, deadline=None)
@given(px=coord, py=coord, turns=st.lists(st.floats(-0.5, 0.5), min_size=1, max_size=20),
       step=st.floats(0.0, 0.2))
def test_disc_blocks_iff_the_point_is_near_the_swept_centers(px, py, turns, step):
    poses = turning_poses(turns, step)
    xy = poses[:, :2]
    p = np.array([px, py])
    dist = segment_distance(p, poses) if len(poses) > 1 else float(np.hypot(*p))
    assume(abs(dist - (R + M)) > 1e-9)
    # speed 0: the way is the prediction only (it is longer than the stopping distance).
    res = CollisionChecker().check([p], poses, speed=0.0, max_linear_accel=100.0,
                                   scan_period=0.0, tick_period=0.0)
    assert res.clear == (dist >= R + M)
    if not res.clear:
        # The first contact is where the centers first come within R + M of the point.
        s = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))))
        fine = np.linspace(0.0, s[-1], 4001)
        cx, cy = np.interp(fine, s, xy[:, 0]), np.interp(fine, s, xy[:, 1])
        inside = np.hypot(cx - px, cy - py) < R + M
        if inside.any():
            assert res.free_distance <= fine[np.argmax(inside)] + 1e-9
            assert res.free_distance >= fine[max(np.argmax(inside) - 1, 0)] - 1e-9


@settings(max_examples=150, deadline=None)
@given(px=coord, py=coord, turns=st.lists(st.floats(-0.8, 0.8), min_size=1, max_size=12),
       step=st.floats(0.0, 0.15))
def test_polygon_never_misses_a_point_inside_the_footprint_at_a_pose(px, py, turns, step):
    poses = turning_poses(turns, step)
    hull = parse_footprint(RECT)
    cfg = CollisionConfig(footprint=RECT)
    res = CollisionChecker(cfg).check([[px, py]], poses, speed=0.0, max_linear_accel=100.0,
                                      scan_period=0.0, tick_period=0.0)
    for pose in poses:
        c, s = math.cos(pose[2]), math.sin(pose[2])
        local = np.array([[c, s], [-s, c]]) @ (np.array([px, py]) - pose[:2])
        if polygon_distance(local, hull)[0] < M:
            assert not res.clear
            break


@pytest.mark.parametrize('config', [CollisionConfig(), CollisionConfig(footprint=RECT)])
def test_clearance_is_the_distance_from_the_footprint_to_the_nearest_point(config):
    rng = np.random.default_rng(3)
    hull = config.polygon
    for _ in range(30):
        pose = np.array([*rng.uniform(-50.0, 50.0, 2), rng.uniform(-math.pi, math.pi)])
        pts = pose[:2] + rng.uniform(-3.0, 3.0, (int(rng.integers(1, 400)), 2))
        c, s = math.cos(pose[2]), math.sin(pose[2])
        local = (pts - pose[:2]) @ np.array([[c, -s], [s, c]])
        exact = (np.hypot(local[:, 0], local[:, 1]) - R).clip(0.0).min() if hull is None \
            else polygon_distance(local, hull).min()
        res = check(pts, pose[None, :], config=config)
        assert res.clearance == pytest.approx(exact, abs=1e-9)


@settings(max_examples=150, deadline=None)
@given(turns=st.lists(st.floats(-0.8, 0.8), min_size=1, max_size=16),
       step=st.floats(0.0, 0.15), seed=st.integers(0, 2 ** 16), count=st.integers(1, 8))
def test_polygon_first_contact_is_that_of_every_sample_against_every_point(turns, step, seed,
                                                                           count):
    # The candidate pre-passes must not change the first contact: test every point at every
    # sample of the way (as the module's docstring describes the polygon check).
    poses = turning_poses(turns, step)
    rng = np.random.default_rng(seed)
    pts = poses[rng.integers(0, len(poses), count), :2] + rng.uniform(-0.6, 0.6, (count, 2))
    cfg = CollisionConfig(footprint=RECT)
    res = CollisionChecker(cfg).check(pts, poses, speed=0.0, max_linear_accel=100.0,
                                      scan_period=0.0, tick_period=0.0)
    arc = np.concatenate(([0.0], np.cumsum(np.hypot(*np.diff(poses[:, :2], axis=0).T))))
    xy, yaw, s, _, circle, _ = _samples(poses[:, :2], poses[:, 2], arc, cfg.radius,
                                        cfg.sample_spacing)
    hull = parse_footprint(RECT)
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.hypot(*edges.T)[:, None]
    offsets = (normals * hull).sum(axis=1) + cfg.inflation
    reach = cfg.radius + M + cfg.sample_spacing
    near = [len(poses) == 1 and np.hypot(*p) < reach or
            len(poses) > 1 and segment_distance(p, poses) < reach for p in pts]
    first = None
    for i in range(len(s)):
        c, sn = math.cos(yaw[i]), math.sin(yaw[i])
        local = (pts - xy[i]) @ np.array([[c, -sn], [sn, c]])
        if np.isnan(circle[i]):
            inside = np.all(local @ normals.T <= offsets, axis=1)
        else:
            inside = np.hypot(*local.T) < cfg.radius + M + circle[i]
        if np.any(inside & near):
            first = i
            break
    if first is None:
        assert res.clear
    else:
        assert res.free_distance == pytest.approx(s[first - 1] if first else 0.0, abs=1e-9)


class _Points:
    """A source of fixed points, as a costmap's occupied cells would be (cell: their size)."""

    def __init__(self, points, cell=0.0):
        self._scan = ScanPoints(points)
        self._cell = cell

    def about(self, origin, yaw, radius):
        got = self._scan.about(origin, yaw, radius)
        return ObstaclePoints(got.q, got.p2, got.odom, self._cell)


def test_a_second_source_joins_beside_the_scan_without_changing_the_checker():
    checker = CollisionChecker()
    predicted = line(0.0, 1.0)
    scan = np.array([[3.0, 0.0], [1.0, 2.0]])
    other = np.array([[0.6, 0.05]])
    kw = {'speed': 1.0, 'max_linear_accel': A, 'scan_period': SCAN, 'tick_period': TICK}
    both = checker.check(np.vstack([scan, other]), predicted, line(0.0, 5.0, 101), **kw)
    joined = checker.check_sources([ScanPoints(scan), _Points(other)], predicted,
                                   line(0.0, 5.0, 101), **kw)
    # The first contact is the other source's point, as with all points in one scan.
    assert joined == both
    assert joined.point == (0.6, 0.05)
    assert joined.free_distance == pytest.approx(0.6 - math.sqrt((R + M) ** 2 - 0.05 ** 2))
    # A source whose points stand for cells: its contact counts a cell nearer.
    cells = checker.check_sources([_Points(other, cell=0.1)], predicted, line(0.0, 5.0, 101),
                                  **kw)
    assert cells.free_distance == pytest.approx(both.free_distance - 0.1)
    assert cells.allowed_speed < both.allowed_speed
