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

"""Transforms and the TF buffer: known answers, 4x4 matrix products, staleness, errors."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from mpc_follower.core.transforms import slerp, Transform, TransformBuffer


def axis_angle(axis, angle) -> np.ndarray:
    """Return the quaternion [x, y, z, w] of a rotation by ``angle`` about ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return np.concatenate([math.sin(0.5 * angle) * a, [math.cos(0.5 * angle)]])


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def homogeneous(rotation, translation) -> np.ndarray:
    """Return the 4x4 matrix of a rotation matrix and a translation (independent path)."""
    m = np.eye(4)
    m[:3, :3] = rotation
    m[:3, 3] = translation
    return m


def wrap(a):
    return math.remainder(a, 2.0 * math.pi)


coord = st.floats(min_value=-100.0, max_value=100.0, allow_nan=False)
angle = st.floats(min_value=-math.pi, max_value=math.pi, allow_nan=False)
euler = st.tuples(angle, angle, angle)
translations = st.tuples(coord, coord, coord)


def from_euler(rpy, t) -> tuple[Transform, np.ndarray]:
    """Return a Transform and its 4x4 matrix built from Rz(yaw) Ry(pitch) Rx(roll)."""
    roll, pitch, yaw = rpy
    r = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    m = homogeneous(r, t)
    return Transform.from_matrix(m), m


def test_matrix_of_axis_angle_rotations_is_the_analytic_matrix():
    for axis, ref in (((1, 0, 0), rot_x), ((0, 1, 0), rot_y), ((0, 0, 1), rot_z)):
        for a in (0.3, -2.0, math.pi):
            t = Transform([1.0, 2.0, 3.0], axis_angle(axis, a))
            np.testing.assert_allclose(t.matrix(), homogeneous(ref(a), [1, 2, 3]),
                                       atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(euler, translations), min_size=1, max_size=5),
       st.lists(translations, min_size=1, max_size=4))
def test_composition_inverse_and_apply_equal_matrix_products(chain, points):
    transforms, matrices = zip(*(from_euler(rpy, t) for rpy, t in chain))
    total = transforms[0]
    product = matrices[0]
    for t, m in zip(transforms[1:], matrices[1:]):
        total = total * t
        product = product @ m
    np.testing.assert_allclose(total.matrix(), product, atol=1e-9)
    np.testing.assert_allclose(total.inverse().matrix(), np.linalg.inv(product), atol=1e-9)
    p = np.array(points)
    expected = (product @ np.column_stack([p, np.ones(len(p))]).T).T[:, :3]
    np.testing.assert_allclose(total.apply(p), expected, atol=1e-9)
    assert math.isclose(float(np.linalg.norm(total.rotation)), 1.0, rel_tol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(euler, translations), min_size=3, max_size=6),
       st.data())
def test_buffer_lookups_between_any_two_frames_equal_matrix_products(edges, data):
    # A random tree: frame i (i >= 1) hangs from a random earlier frame.
    buf = TransformBuffer()
    to_root = {'f0': np.eye(4)}  # T_root_frame as 4x4 matrices
    for i, (rpy, t) in enumerate(edges, start=1):
        parent = f'f{data.draw(st.integers(0, i - 1))}'
        transform, m = from_euler(rpy, t)
        assert buf.add(parent, f'f{i}', 5.0, transform) == ''
        to_root[f'f{i}'] = to_root[parent] @ m
    names = sorted(to_root)
    target = data.draw(st.sampled_from(names))
    source = data.draw(st.sampled_from(names))
    result = buf.lookup(target, source, now=5.5)
    assert result.ok, result.error
    expected = np.linalg.inv(to_root[target]) @ to_root[source]
    np.testing.assert_allclose(result.transform.matrix(), expected, atol=1e-8)


def test_from_matrix_round_trips_every_branch_of_shepperd():
    # Rotations near identity (trace largest) and by ~pi about x, y, z (a diagonal largest).
    for q in (axis_angle((1, 2, 3), 0.1), axis_angle((1, 0.01, 0), 3.1),
              axis_angle((0.01, 1, 0), 3.1), axis_angle((0, 0.01, 1), 3.1)):
        t = Transform([0.5, -1.0, 2.0], q)
        back = Transform.from_matrix(t.matrix())
        assert abs(float(back.rotation @ t.rotation)) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(back.translation, t.translation)


def test_to_2d_of_an_upside_down_sensor_keeps_its_heading():
    # Laser at (0.2, 0.1, 0.3) on base_link, turned 90 deg left then rolled over (roll = pi).
    laser = Transform.from_matrix(homogeneous(rot_z(math.pi / 2) @ rot_x(math.pi),
                                              [0.2, 0.1, 0.3]))
    x, y, yaw = laser.to_2d()
    assert (x, y) == pytest.approx((0.2, 0.1))
    assert yaw == pytest.approx(math.pi / 2)
    # A naive ZYX yaw of the quaternion of roll = pi, yaw = 0.7 is still 0.7; of
    # roll = pi, pitch = 0.5 the plane projection of x is what counts.
    tilted = Transform.from_matrix(homogeneous(rot_z(0.7) @ rot_y(0.5) @ rot_x(math.pi),
                                               [0, 0, 0]))
    assert tilted.to_2d()[2] == pytest.approx(0.7)
    # A point 1 m ahead of the upside-down laser at its left (its +y is base_link's -x
    # after the roll) lands where 3-D says, projected on z = 0.
    np.testing.assert_allclose(laser.apply_2d([[1.0, 1.0]]), [[0.2 + 1.0, 0.1 + 1.0]],
                               atol=1e-12)
    looking_up = Transform([0, 0, 0], axis_angle((0, 1, 0), -math.pi / 2))
    assert math.isnan(looking_up.to_2d()[2])


def test_pose_2d_and_from_2d_are_planar_composition():
    t = Transform.from_2d(1.0, 2.0, math.pi / 2)
    np.testing.assert_allclose(t.pose_2d([1.0, 0.0, 0.5]), [1.0, 3.0, math.pi / 2 + 0.5],
                               atol=1e-12)
    assert t.to_2d() == pytest.approx((1.0, 2.0, math.pi / 2))


def test_bad_transforms_are_value_errors():
    with pytest.raises(ValueError, match='rotation'):
        Transform([0, 0, 0], [0, 0, 0, 0])
    with pytest.raises(ValueError, match='translation'):
        Transform([0, math.nan, 0], [0, 0, 0, 1])
    # A non-normalized quaternion is normalized.
    assert Transform([0, 0, 0], [0, 0, 0, 2]).rotation.tolist() == [0, 0, 0, 1]


def test_slerp_matches_the_analytic_rotation_and_takes_the_short_arc():
    axis = np.array([1.0, -2.0, 0.5])
    a = Transform([0, 0, 0], axis_angle(axis, 0.2))
    b = Transform([2, -4, 6], axis_angle(axis, 1.4))
    for s in (0.0, 0.25, 0.5, 0.9, 1.0):
        mid = slerp(a, b, s)
        expected = axis_angle(axis, 0.2 + s * 1.2)
        assert abs(float(mid.rotation @ expected)) == pytest.approx(1.0, abs=1e-12)
        np.testing.assert_allclose(mid.translation, [2 * s, -4 * s, 6 * s])
    # -q is the same rotation: the midpoint of yaw 0.1 and yaw 0.3 given as -q is yaw 0.2.
    c = Transform([0, 0, 0], -axis_angle((0, 0, 1), 0.3))
    assert slerp(Transform.from_2d(0, 0, 0.1), c, 0.5).to_2d()[2] == pytest.approx(0.2)
    # Across +-pi the short way round.
    d = slerp(Transform.from_2d(0, 0, 3.0), Transform.from_2d(0, 0, -3.0), 0.5)
    assert abs(wrap(d.to_2d()[2] - math.pi)) < 1e-9


def robot_tree(odom_stamps=(10.0,), static_laser=True) -> TransformBuffer:
    """Return map -> odom (dynamic), odom -> base_link (dynamic), base_link -> laser."""
    buf = TransformBuffer(transform_timeout=1.0)
    for s in odom_stamps:
        assert buf.add('map', 'odom', s, Transform.from_2d(1.0, 0.0, math.pi / 2)) == ''
        assert buf.add('odom', 'base_link', s, Transform.from_2d(s, 0.0, 0.0)) == ''
    laser = Transform.from_matrix(homogeneous(rot_x(math.pi), [0.3, 0.0, 0.2]))
    assert buf.add('base_link', 'laser', 0.0, laser, static=static_laser) == ''
    return buf


def test_chain_map_odom_base_link_laser_upside_down():
    buf = robot_tree()
    result = buf.lookup('map', 'laser', now=10.2)
    assert result.ok, result.error
    # base_link at x = 10 in odom; odom at (1, 0) turned +90 deg in map: base at (1, 10).
    # The laser 0.3 m ahead of base_link, rolled over: heading still +90 deg in map.
    x, y, yaw = result.transform.to_2d()
    assert (x, y, yaw) == pytest.approx((1.0, 10.3, math.pi / 2))
    assert result.transform.translation[2] == pytest.approx(0.2)
    assert result.stamp == 10.0
    # A point 1 m to the laser's left (+y) is to the robot's right after the roll: map -x.
    np.testing.assert_allclose(result.transform.apply_2d([0.0, 1.0]), [2.0, 10.3],
                               atol=1e-12)
    # The other way round is the inverse, and across branches works too.
    back = buf.lookup('laser', 'map', now=10.2)
    np.testing.assert_allclose(back.transform.matrix(),
                               np.linalg.inv(result.transform.matrix()), atol=1e-12)
    assert buf.lookup('odom', 'laser').transform.to_2d() == pytest.approx((10.3, 0.0, 0.0))


def test_interpolation_between_stamps_is_linear_and_slerp():
    buf = TransformBuffer()
    buf.add('odom', 'base_link', 1.0, Transform.from_2d(0.0, 0.0, 0.0))
    buf.add('odom', 'base_link', 3.0, Transform([4.0, -2.0, 1.0], axis_angle((0, 0, 1), 1.0)))
    r = buf.lookup('odom', 'base_link', time=1.5, now=3.0)
    assert r.ok, r.error
    np.testing.assert_allclose(r.transform.translation, [1.0, -0.5, 0.25])
    assert r.transform.to_2d()[2] == pytest.approx(0.25)
    assert r.stamp == 1.5
    # Latest without a time; the exact stamps give the stored transforms.
    assert buf.lookup('odom', 'base_link').transform.to_2d()[2] == pytest.approx(1.0)
    assert buf.lookup('odom', 'base_link', time=1.0).transform.to_2d() == (0.0, 0.0, 0.0)
    # Out of order arrivals are sorted in.
    buf.add('odom', 'base_link', 2.0, Transform.from_2d(10.0, 0.0, 0.0))
    r = buf.lookup('odom', 'base_link', time=2.5)
    np.testing.assert_allclose(r.transform.translation, [7.0, -1.0, 0.5])


def test_extrapolation_beyond_history_is_an_error_naming_the_edge():
    buf = robot_tree(odom_stamps=(10.0, 10.1))
    r = buf.lookup('map', 'base_link', time=10.2)
    assert not r.ok and r.transform is None
    assert "'map' -> 'odom'" in r.error or "'odom' -> 'base_link'" in r.error
    assert 'outside its history' in r.error
    assert buf.lookup('map', 'base_link', time=10.05).ok
    # The static laser edge has no history: any time is fine for it.
    assert buf.lookup('base_link', 'laser', time=1e6).ok


def test_static_never_stale_dynamic_stale_after_timeout_then_fresh_again():
    buf = robot_tree(odom_stamps=(10.0,))
    assert buf.lookup('base_link', 'laser', now=1e9).ok
    assert buf.lookup('map', 'base_link', now=11.0).ok  # exactly the timeout
    stale = buf.lookup('map', 'laser', now=11.5)
    assert not stale.ok
    assert 'stale' in stale.error and 'transform_timeout = 1 s' in stale.error
    assert "'odom' -> 'base_link'" in stale.error and '1.500 s ago' in stale.error
    # odom -> base_link fresh again, map -> odom still stale (AMCL stopped).
    buf.add('odom', 'base_link', 11.4, Transform.from_2d(11.4, 0.0, 0.0))
    assert buf.lookup('odom', 'laser', now=11.5).ok
    still = buf.lookup('map', 'laser', now=11.5)
    assert "'map' -> 'odom'" in still.error
    buf.add('map', 'odom', 11.45, Transform.from_2d(1.0, 0.0, math.pi / 2))
    recovered = buf.lookup('map', 'laser', now=11.5)
    assert recovered.ok, recovered.error
    assert recovered.transform.to_2d() == pytest.approx((1.0, 11.7, math.pi / 2))


def test_future_dated_stamps_are_fresh():
    buf = robot_tree(odom_stamps=(10.0,))
    # AMCL dates map -> odom ahead (transform_tolerance): fine, and latest is used.
    buf.add('map', 'odom', 12.0, Transform.from_2d(2.0, 0.0, math.pi / 2))
    r = buf.lookup('map', 'base_link', now=10.5)
    assert r.ok, r.error
    assert r.transform.to_2d() == pytest.approx((2.0, 10.0, math.pi / 2))
    # The stamp of the answer is the oldest latest stamp on the chain.
    assert r.stamp == 10.0


def test_reparenting_replaces_the_edge():
    buf = robot_tree()
    assert buf.parent('base_link') == 'odom'
    assert buf.add('map', 'base_link', 10.0, Transform.from_2d(5.0, 5.0, 0.0)) == ''
    assert buf.parent('base_link') == 'map'
    assert buf.lookup('map', 'laser').transform.to_2d() == pytest.approx((5.3, 5.0, 0.0))
    # odom is still known (from map) but no longer above base_link.
    assert buf.lookup('odom', 'base_link').transform.to_2d() == pytest.approx(
        (5.0, -4.0, -math.pi / 2))


def test_unknown_disconnected_and_refused_frames_have_clear_messages():
    buf = robot_tree()
    r = buf.lookup('map', 'camera')
    assert not r.ok and "source frame 'camera' is unknown" in r.error
    assert 'base_link' in r.error  # known frames listed
    assert "target frame 'world'" in buf.lookup('world', 'map').error
    buf.add('earth', 'moon', 0.0, Transform(), static=True)
    r = buf.lookup('map', 'moon')
    assert not r.ok
    assert "no TF chain from 'moon' to 'map'" in r.error and "'earth'" in r.error
    # A loop is refused and the tree is unchanged.
    err = buf.add('laser', 'map', 10.0, Transform())
    assert 'loop' in err and buf.parent('map') is None
    assert 'own parent' in buf.add('map', 'map', 0.0, Transform())
    assert 'empty' in buf.add('', 'x', 0.0, Transform())
    assert 'stamp' in buf.add('a', 'b', math.nan, Transform())
    # Leading slashes (ROS 1 style) name the same frame; identity for the same frame.
    assert buf.lookup('/map', 'map').transform.to_2d() == (0.0, 0.0, 0.0)


def test_history_is_bounded_in_time_and_entries():
    buf = TransformBuffer(history_s=2.0, max_entries=50)
    for i in range(1000):
        buf.add('odom', 'base_link', 0.01 * i, Transform.from_2d(0.01 * i, 0.0, 0.0))
    assert buf.lookup('odom', 'base_link', time=9.99 - 0.49).ok
    r = buf.lookup('odom', 'base_link', time=9.99 - 0.6)
    assert 'outside its history' in r.error
    buf = TransformBuffer(history_s=2.0, max_entries=1000)
    for i in range(1000):
        buf.add('odom', 'base_link', 0.01 * i, Transform.from_2d(0.01 * i, 0.0, 0.0))
    assert buf.lookup('odom', 'base_link', time=8.0).ok
    assert not buf.lookup('odom', 'base_link', time=7.9).ok


def test_static_edge_keeps_only_its_latest_and_kind_changes_start_afresh():
    buf = TransformBuffer()
    buf.add('base_link', 'laser', 0.0, Transform.from_2d(1.0, 0.0, 0.0), static=True)
    buf.add('base_link', 'laser', 5.0, Transform.from_2d(2.0, 0.0, 0.0), static=True)
    assert buf.lookup('base_link', 'laser', time=0.0).transform.to_2d()[0] == 2.0
    buf.add('base_link', 'laser', 6.0, Transform.from_2d(3.0, 0.0, 0.0), static=False)
    assert not buf.lookup('base_link', 'laser', now=8.0).ok  # now dynamic, and stale


def test_constructor_validates():
    with pytest.raises(ValueError, match='transform_timeout'):
        TransformBuffer(transform_timeout=0.0)
    with pytest.raises(ValueError, match='max_entries'):
        TransformBuffer(max_entries=1)
