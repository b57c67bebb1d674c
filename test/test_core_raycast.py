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

"""The simulator's ray caster, obstacle parsing and contact checks."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mpc_follower.core.raycast import cast_rays, in_contact, Obstacles, parse_obstacles
from mpc_follower.core.raycast import simulate_scan

RECT = [[0.3, 0.2], [0.3, -0.2], [-0.3, -0.2], [-0.3, 0.2]]


def world(*items):
    return parse_obstacles(list(items))


def circle(x, y, r):
    return {'type': 'circle', 'x': x, 'y': y, 'radius': r}


def box(x, y, w, h, yaw=0.0):
    return {'type': 'box', 'x': x, 'y': y, 'width': w, 'height': h, 'yaw': yaw}


@settings(max_examples=100, deadline=None)
@given(angle=st.floats(-0.15, 0.15))
def test_ray_against_a_circle_at_the_analytic_range(angle):
    d, r = 3.0, 0.5
    expected = d * math.cos(angle) - math.sqrt(r * r - (d * math.sin(angle)) ** 2)
    got = cast_rays(world(circle(d, 0.0, r)), [0.0, 0.0], [angle])[0]
    assert got == pytest.approx(expected, abs=1e-9)


def test_ray_misses_and_rays_pointing_away_see_nothing():
    w = world(circle(3.0, 0.0, 0.5), box(-3.0, 5.0, 1.0, 1.0))
    got = cast_rays(w, [0.0, 0.0], [0.2, math.pi, -math.pi / 2])
    assert np.all(np.isinf(got))


def test_ray_against_axis_aligned_and_rotated_boxes():
    w = world(box(2.0, 0.0, 1.0, 2.0))
    angles = np.array([0.0, 0.3, -0.3, math.pi / 2])
    got = cast_rays(w, [0.0, 0.0], angles)
    np.testing.assert_allclose(got[:3], 1.5 / np.cos(angles[:3]), atol=1e-12)
    assert math.isinf(got[3])
    # A unit square turned 45 degrees: its corner faces the sensor at 2 - sqrt(2) / 2.
    diamond = world(box(2.0, 0.0, 1.0, 1.0, math.pi / 4))
    assert cast_rays(diamond, [0.0, 0.0], [0.0])[0] == pytest.approx(2.0 - math.sqrt(0.5))
    # Rays parallel to the box's sides, from beside it and from its side's line.
    assert math.isinf(cast_rays(w, [0.0, 1.5], [0.0])[0])
    assert cast_rays(w, [0.0, 0.9], [0.0])[0] == pytest.approx(1.5)


def test_simulated_scan_picks_the_nearest_obstacle_and_reports_limits_as_rep117():
    w = world(circle(3.0, 0.0, 0.5), box(1.5, 0.0, 0.2, 0.2), box(0.0, 0.0, 0.1, 0.1))
    # Sensor at (0, 2) facing -y: beam 0 meets the small box at the origin (top face 1.95 away).
    ranges = simulate_scan(w, [0.0, 2.0, -math.pi / 2], 0.0, math.pi / 2, 3, 0.1, 10.0)
    assert ranges[0] == pytest.approx(1.95)
    assert math.isinf(ranges[1]) and ranges[1] > 0          # towards +x: nothing
    assert math.isinf(ranges[2]) and ranges[2] > 0          # towards +y: nothing
    along = simulate_scan(w, [-1.0, 0.0, 0.0], 0.0, 1.0, 1, 0.1, 10.0)
    assert along[0] == pytest.approx(0.95)                  # the nearest of three
    far = simulate_scan(w, [-1.0, 0.0, 0.0], 0.0, 1.0, 1, 0.1, 0.5)
    assert far[0] == math.inf                               # beyond range_max
    inside = simulate_scan(w, [3.0, 0.0, 0.0], 0.0, 1.0, 1, 0.1, 10.0)
    assert inside[0] == -math.inf                           # closer than range_min


def test_noise_is_reproducible_with_the_seed():
    w = world(circle(3.0, 0.0, 0.5))
    args = (w, [0.0, 0.0, 0.0], -0.1, 0.001, 200, 0.1, 10.0)
    a = simulate_scan(*args, noise_std=0.01, rng=7)
    b = simulate_scan(*args, noise_std=0.01, rng=np.random.default_rng(7))
    c = simulate_scan(*args, noise_std=0.01, rng=8)
    clean = simulate_scan(*args)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    err = a - clean
    assert np.all(np.isfinite(err)) and 0.005 < err.std() < 0.02


def test_contact_of_disc_and_polygon_footprints():
    w = world(circle(1.0, 0.0, 0.3), box(0.0, 2.0, 1.0, 1.0, 0.3))
    assert in_contact(w, [0.55, 0.0, 0.0], radius=0.2)
    assert not in_contact(w, [0.45, 0.0, 0.0], radius=0.2)
    assert in_contact(w, [0.0, 1.35, 0.0], radius=0.2)      # the box's side is 0.5 away
    assert not in_contact(w, [0.0, 1.0, 0.0], radius=0.2)
    # Rectangle 0.6 x 0.4: its corner reach (0.36) is beyond its side (0.2).
    assert not in_contact(w, [1.0, -0.55, 0.0], polygon=RECT)
    assert in_contact(w, [1.0, -0.55, math.pi / 2], polygon=RECT)
    assert in_contact(w, [0.5, 1.5, 0.0], polygon=RECT)
    assert not in_contact(w, [-1.2, 2.0, 0.0], polygon=RECT)
    assert not in_contact(Obstacles.empty(), [0.0, 0.0, 0.0])


def test_polygon_box_contact_by_separating_axes():
    w = world(box(0.0, 0.0, 1.0, 1.0, math.pi / 4))       # diamond, corners at 0.707
    assert not in_contact(w, [0.0, 0.95, 0.0], polygon=RECT)    # 0.75 bottom, corner above
    assert in_contact(w, [0.0, 0.85, 0.0], polygon=RECT)
    # Corner against corner diagonally: the circumscribed circles overlap, the shapes do not.
    assert not in_contact(w, [0.7, 0.7, 0.0], polygon=RECT)


@pytest.mark.parametrize('spec, match', [
    ([{'type': 'triangle'}], "'circle' or 'box'"),
    ([{'type': 'circle', 'x': 0, 'y': 0}], 'radius must be a finite number'),
    ([{'type': 'circle', 'x': 0, 'y': 0, 'radius': -1}], 'must be > 0'),
    ([{'type': 'box', 'x': 0, 'y': 0, 'width': 1, 'height': 0}], 'must be > 0'),
    ([{'type': 'box', 'x': 0, 'y': math.nan, 'width': 1, 'height': 1}], 'finite'),
    ([{'type': 'circle', 'x': 0, 'y': 0, 'radius': 1, 'r': 2}], "unknown key 'r'"),
    ([3], 'mapping'),
    ('{"obstacles": 3}', 'list'),
    ('[oops', 'JSON'),
    ({'walls': []}, "'obstacles'"),
])
def test_malformed_obstacles_raise(spec, match):
    with pytest.raises(ValueError, match=match):
        parse_obstacles(spec)


def test_obstacles_from_yaml_like_mapping_and_json():
    spec = {'obstacles': [circle(1, 2, 0.5), box(3, 4, 1, 2)]}
    w = parse_obstacles(spec)
    np.testing.assert_array_equal(w.circles, [[1, 2, 0.5]])
    np.testing.assert_array_equal(w.boxes, [[3, 4, 1, 2, 0]])
    assert len(parse_obstacles('[{"type": "circle", "x": 0, "y": 0, "radius": 1}]')) == 1
    assert len(parse_obstacles('')) == 0 and len(parse_obstacles(None)) == 0
