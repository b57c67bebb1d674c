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

"""The unicycle model: discretizations and the seed's linearization."""

import numpy as np
import pytest

from mpc_follower.core.model import (euler_step, exact_step, linearize, linearize_exact,
                                     rollout_euler, rollout_exact, unicycle_dynamics,
                                     wrap_angle)


def _rk4_fine(x, u, dt, steps=2000):
    h = dt / steps
    for _ in range(steps):
        k1 = unicycle_dynamics(x, u)
        k2 = unicycle_dynamics(x + 0.5 * h * k1, u)
        k3 = unicycle_dynamics(x + 0.5 * h * k2, u)
        k4 = unicycle_dynamics(x + h * k3, u)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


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


def test_linearization_matches_finite_differences_of_the_discrete_model():
    rng = np.random.default_rng(3)
    dt, eps = 0.05, 1e-6
    for _ in range(20):
        x = rng.uniform([-5, -5, -np.pi], [5, 5, np.pi])
        u = rng.uniform([-1, -2], [1, 2])
        a, b = linearize(x[None], u[None], dt)
        a_fd, b_fd = _finite_difference_jacobians(euler_step, x, u, dt, eps)
        np.testing.assert_allclose(a[0], a_fd, atol=1e-8)
        np.testing.assert_allclose(b[0], b_fd, atol=1e-8)


def test_linearization_is_the_seeds_a_and_b():
    v, th, t = 0.09, 0.7, 0.05
    a, b = linearize(np.array([[1.0, 2.0, th]]), np.array([[v, 0.3]]), t)
    np.testing.assert_allclose(a[0], [[1, 0, -v * np.sin(th) * t], [0, 1, v * np.cos(th) * t],
                                      [0, 0, 1]])
    np.testing.assert_allclose(b[0], [[np.cos(th) * t, 0], [np.sin(th) * t, 0], [0, t]])


def test_linearization_speed_clamp_keeps_heading_coupling():
    a, _ = linearize(np.zeros((3, 3)), np.array([[0.0, 0], [-0.01, 0], [0.5, 0]]), 0.1, 0.05)
    np.testing.assert_allclose(a[:, 1, 2], [0.005, -0.005, 0.05])


def test_rollout_equals_repeated_euler_steps_and_leaves_inputs_alone():
    rng = np.random.default_rng(0)
    x0 = np.array([1.0, -1.0, 0.5])
    u = rng.uniform(-1, 1, (30, 2))
    x0_copy, u_copy = x0.copy(), u.copy()
    out = rollout_euler(x0, u, 0.1)
    x = x0
    for k in range(30):
        x = euler_step(x, u[k], 0.1)
        np.testing.assert_allclose(out[k + 1], x, atol=1e-12)
    np.testing.assert_array_equal(x0, x0_copy)
    np.testing.assert_array_equal(u, u_copy)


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
        a, b = linearize_exact(x[None], u[None], dt)
        a_fd, b_fd = _finite_difference_jacobians(exact_step, x, u, dt, eps)
        np.testing.assert_allclose(a[0], a_fd, atol=1e-8)
        np.testing.assert_allclose(b[0], b_fd, atol=1e-8)


def test_exact_linearization_reduces_to_the_seeds_as_w_dt_goes_to_zero():
    x, u = np.array([[0.0, 0.0, 0.7]]), np.array([[0.5, 0.0]])
    for exact, seed in zip(linearize_exact(x, u, 0.05), linearize(x, u, 0.05)):
        np.testing.assert_allclose(exact[:, :, 0], seed[:, :, 0], atol=1e-12)
        np.testing.assert_allclose(exact[0][:, :2] if exact.shape[2] == 3 else exact[0][2],
                                   seed[0][:, :2] if seed.shape[2] == 3 else seed[0][2])


def test_exact_rollout_equals_repeated_exact_steps():
    rng = np.random.default_rng(2)
    x0 = np.array([1.0, -1.0, 0.5])
    u = rng.uniform(-2, 2, (40, 2))
    out = rollout_exact(x0, u, 0.1)
    x = x0
    for k in range(40):
        x = exact_step(x, u[k], 0.1)
        np.testing.assert_allclose(out[k + 1], x, atol=1e-12)


def test_fused_rollout_and_jacobians_equal_the_separate_ones():
    from mpc_follower.core.model import exact_jacobian_entries, rollout_exact_linearized
    rng = np.random.default_rng(4)
    x0 = np.array([0.5, -0.2, 3.0])
    u = rng.uniform([-1, -2], [1, 2], (25, 2))
    u[3, 0] = 0.0
    u[5, 1] = 0.0                      # straight: S = 1 exactly
    u[6, 1] = 1e-7                     # nearly straight: dS/dh from its series
    x, jac = rollout_exact_linearized(x0, u, 0.05, 0.05)
    assert jac.shape == (6, 25)
    np.testing.assert_allclose(x, rollout_exact(x0, u, 0.05), atol=1e-12)
    for fused, separate in zip(jac, exact_jacobian_entries(x[:-1, 2], u, 0.05, 0.05)):
        np.testing.assert_allclose(fused, separate, atol=1e-12)


def test_pairs_in_place_match_the_fused_rollout_and_the_forward_clamp_is_the_same():
    from mpc_follower.core.model import rollout_exact_linearized, rollout_exact_pairs
    rng = np.random.default_rng(5)
    x0 = np.array([0.3, 0.1, -2.5])
    u = rng.uniform([0.0, -2.0], [1.0, 2.0], (16, 2))
    u[2, 0] = 0.0                      # at rest: the speed clamp lifts it to min_speed
    u[4, 1] = 0.0
    x_ref, jac = rollout_exact_linearized(x0, u, 0.1, 0.05)
    for forward in (False, True):
        x = np.full((17, 3), np.nan)
        pairs = np.full((3, 16), np.nan, dtype=complex)
        rollout_exact_pairs(x0, u, 0.1, 0.05, x, pairs, forward)
        np.testing.assert_array_equal(x, x_ref)
        np.testing.assert_array_equal(pairs.real, jac[0::2])
        np.testing.assert_array_equal(pairs.imag, jac[1::2])
