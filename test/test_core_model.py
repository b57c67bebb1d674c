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

"""The unicycle model: the exact step, its Jacobians (against docs/method.md's), the wrap."""

import math

import numpy as np
import pytest

from mpc_follower.core.model import (exact_jacobian_pairs, exact_step, rollout_exact_pairs,
                                     wrap_angle)


def _dynamics(x, u):
    """Return xdot of the continuous unicycle: [v cos(yaw), v sin(yaw), w]."""
    return np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])


def _rk4_fine(x, u, dt, steps=2000):
    h = dt / steps
    for _ in range(steps):
        k1 = _dynamics(x, u)
        k2 = _dynamics(x + 0.5 * h * k1, u)
        k3 = _dynamics(x + 0.5 * h * k2, u)
        k4 = _dynamics(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def jacobians(yaw, u, dt, min_speed=0.0):
    """Return A (N, 3, 3) and B (N, 3, 2) from ``exact_jacobian_pairs``."""
    pairs = exact_jacobian_pairs(yaw, u, dt, min_speed)
    n = pairs.shape[1]
    a = np.tile(np.eye(3), (n, 1, 1))
    a[:, 0, 2], a[:, 1, 2] = pairs[0].real, pairs[0].imag
    b = np.zeros((n, 3, 2))
    b[:, 0, 0], b[:, 1, 0] = pairs[1].real, pairs[1].imag
    b[:, 0, 1], b[:, 1, 1] = pairs[2].real, pairs[2].imag
    b[:, 2, 1] = dt
    return a, b


def _finite_difference_jacobians(step, x, u, dt, eps):
    """Central differences of a discrete model ``step(x, u, dt)`` in x and in u."""
    a = np.column_stack([(step(x + eps * e, u, dt) - step(x - eps * e, u, dt)) / (2 * eps)
                         for e in np.eye(3)])
    b = np.column_stack([(step(x, u + eps * e, dt) - step(x, u - eps * e, dt)) / (2 * eps)
                         for e in np.eye(2)])
    return a, b


@pytest.mark.parametrize('u', [(0.7, 0.0), (0.5, 1.3), (-0.4, -2.0), (0.0, 1.0), (1.0, 1e-9)])
def test_exact_step_matches_fine_integration(u):
    x = np.array([0.3, -1.2, 2.9])
    u = np.array(u)
    np.testing.assert_allclose(exact_step(x, u, 0.4), _rk4_fine(x, u, 0.4), atol=1e-10)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle([0.0, np.pi / 2, 3 * np.pi, -3.5 * np.pi, 7.0]),
                               [0.0, np.pi / 2, -np.pi, np.pi / 2, 7.0 - 2 * np.pi])


def test_exact_linearization_matches_finite_differences_of_the_exact_model():
    rng = np.random.default_rng(7)
    dt, eps = 0.1, 1e-6
    for i in range(100):
        x = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        u = rng.uniform([-1, -3], [1, 3])
        if i % 4 == 0:
            u[1] = rng.uniform(-1e-5, 1e-5)          # straight-line limit of the arc
        a, b = jacobians(x[None, 2], u[None], dt)
        a_fd, b_fd = _finite_difference_jacobians(exact_step, x, u, dt, eps)
        np.testing.assert_allclose(a[0], a_fd, atol=1e-8)
        np.testing.assert_allclose(b[0], b_fd, atol=1e-8)


def test_wrap_angle_keeps_floats_floats_and_wraps_in_place():
    assert isinstance(wrap_angle(3.5 * math.pi), float)
    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-math.pi) == -math.pi
    a = np.array([4.0, -4.0, 0.5])
    expected = wrap_angle(a)
    assert wrap_angle(a, out=a) is a
    np.testing.assert_array_equal(a, expected)
    rng = np.random.default_rng(1)
    angles = rng.uniform(-50.0, 50.0, 200)
    wrapped = wrap_angle(angles)
    assert np.all((wrapped >= -math.pi) & (wrapped < math.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    assert [wrap_angle(float(x)) for x in angles] == wrapped.tolist()


def test_exact_jacobians_at_zero_turn_rate_are_the_methods_euler_ones():
    # docs/method.md's A(k), B(k) (forward Euler): the exact ones agree but for B[0:2, 1],
    # which Euler leaves at zero (the turn's effect on the step's position comes second order).
    v, th, t = 0.09, 0.7, 0.05
    a, b = jacobians([th], [[v, 0.0]], t)
    np.testing.assert_allclose(a[0], [[1, 0, -v * np.sin(th) * t], [0, 1, v * np.cos(th) * t],
                                      [0, 0, 1]], atol=1e-15)
    np.testing.assert_allclose(b[0][:, 0], [np.cos(th) * t, np.sin(th) * t, 0], atol=1e-15)
    assert b[0][2, 1] == t


def test_speed_clamp_keeps_the_heading_coupling():
    a, _ = jacobians(np.zeros(3), np.array([[0.0, 0], [-0.01, 0], [0.5, 0]]), 0.1, 0.05)
    np.testing.assert_allclose(a[:, 1, 2], [0.005, -0.005, 0.05])


@pytest.mark.parametrize('forward', [False, True])
def test_fused_rollout_is_repeated_exact_steps_with_their_jacobians(forward):
    rng = np.random.default_rng(5)
    x0 = np.array([0.3, 0.1, -2.5])
    u = rng.uniform([0.0, -2.0], [1.0, 2.0], (16, 2))
    u[2, 0] = 0.0                      # at rest: the speed clamp lifts it to min_speed
    u[4, 1] = 0.0                      # straight: S = 1 exactly
    u[6, 1] = 1e-7                     # nearly straight: dS/dh from its series
    x0_copy, u_copy = x0.copy(), u.copy()
    x = np.full((17, 3), np.nan)
    pairs = np.full((3, 16), np.nan, dtype=complex)
    rollout_exact_pairs(x0, u, 0.1, 0.05, x, pairs, forward)
    step = x0
    for k in range(16):
        step = exact_step(step, u[k], 0.1)
        np.testing.assert_allclose(x[k + 1], step, atol=1e-12)
    np.testing.assert_array_equal(pairs, exact_jacobian_pairs(x[:-1, 2], u, 0.1, 0.05))
    np.testing.assert_array_equal(x0, x0_copy)
    np.testing.assert_array_equal(u, u_copy)
