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

"""The simulated drive train, stage by stage: deadband, gain, clamp, dead time per axis, noise."""

import math

import numpy as np
import pytest

from mpc_follower.core.sim import SimParams, UnicycleSim

DT = 0.01


def twists(params: SimParams, cmds, dt: float = DT) -> np.ndarray:
    """Send ``cmds`` one a step; return the applied twist after each step."""
    sim = UnicycleSim(params)
    return np.array([sim.step(u, dt).twist for u in cmds])


def test_deadband_cuts_to_zero_inside_and_passes_unshifted_outside():
    p = SimParams(linear_deadband=0.05, angular_deadband=0.1)
    out = twists(p, [(0.049, 0.099), (0.05, 0.1), (-0.3, -0.7), (-0.049, 0.0999)])
    np.testing.assert_array_equal(out, [[0.0, 0.0], [0.05, 0.1], [-0.3, -0.7], [0.0, 0.0]])


def test_gain_scales_each_axis_after_the_deadband():
    p = SimParams(linear_gain=0.5, angular_gain=0.8, angular_deadband=0.1)
    out = twists(p, [(0.4, 1.0), (-0.2, 0.09), (0.0, -0.2)])
    np.testing.assert_allclose(out, [[0.2, 0.8], [-0.1, 0.0], [0.0, -0.16]], rtol=1e-15)


def test_clamp_comes_after_the_gain():
    p = SimParams(linear_gain=2.0, angular_gain=0.5, max_linear_vel=1.0, max_angular_vel=2.5)
    out = twists(p, [(0.6, 4.0), (-0.4, -6.0), (0.3, -5.0)])
    np.testing.assert_allclose(out, [[1.0, 2.0], [-0.8, -2.5], [0.6, -2.5]], rtol=1e-15)


def test_per_axis_dead_time_delays_each_axis_by_its_own():
    p = SimParams(linear_delay=0.055, angular_delay=0.125)
    steps = 30
    out = twists(p, [(0.5, 1.0)] * steps)
    t_end = DT * np.arange(1, steps + 1)
    # The twist after a step is the one in effect at its end.
    v_on = t_end > 0.055
    w_on = t_end > 0.125
    np.testing.assert_array_equal(out[:, 0], np.where(v_on, 0.5, 0.0))
    np.testing.assert_array_equal(out[:, 1], np.where(w_on, 1.0, 0.0))


def test_per_axis_dead_time_moves_the_pose_with_each_axis_in_effect():
    """A step split inside: v starts at 0.03 s, w at 0.07 s, within one 0.1 s step."""
    sim = UnicycleSim(SimParams(linear_delay=0.03, angular_delay=0.07))
    state = sim.step((1.0, 2.0), 0.1)
    # 0.04 s straight at 1 m/s, then 0.03 s on the arc of (1, 2).
    x, y, yaw = 0.04, 0.0, 0.0
    r, h = 1.0 / 2.0, 0.03
    x += r * math.sin(2.0 * h)
    y += r * (1.0 - math.cos(2.0 * h))
    yaw += 2.0 * h
    np.testing.assert_allclose(state.pose, [x, y, yaw], atol=1e-12)
    assert state.t == pytest.approx(0.1, abs=1e-15)


def test_input_delay_is_the_default_of_both_axes():
    common = SimParams(input_delay=0.2)
    assert list(common.delays) == [0.2, 0.2]
    assert list(SimParams(input_delay=0.2, angular_delay=0.0).delays) == [0.2, 0.0]
    cmds = [(0.3 + 0.01 * k, math.sin(k)) for k in range(80)]
    old = twists(common, cmds)
    same = twists(SimParams(input_delay=0.7, linear_delay=0.2, angular_delay=0.2), cmds)
    np.testing.assert_array_equal(old, same)


def test_the_stages_in_order_then_the_lag():
    """Deadband, gain and clamp set the lag's target; the dead time delays it."""
    tau, delay = 0.3, 0.3
    p = SimParams(linear_deadband=0.05, angular_deadband=0.1, angular_gain=0.8,
                  max_linear_vel=1.0, max_angular_vel=2.5, input_delay=delay,
                  actuator_time_constant=tau)
    steps = 200
    out = twists(p, [(0.5, 1.5)] * steps)
    t_end = DT * np.arange(1, steps + 1)
    target = np.array([0.5, 1.2])
    expected = np.where((t_end > delay + 1e-9)[:, None],
                        target * (1.0 - np.exp(-(t_end - delay)[:, None] / tau)), 0.0)
    np.testing.assert_allclose(out, expected, atol=1e-9)
    # Under the deadbands nothing moves, however long.
    assert not np.any(twists(p, [(0.04, 0.09)] * 100))


def test_defaults_leave_every_stage_out():
    p = SimParams()
    assert list(p.gains) == [1.0, 1.0] and list(p.deadbands) == [0.0, 0.0]
    cmds = [(0.01 * k - 0.2, -0.03 * k + 0.5) for k in range(40)]
    np.testing.assert_array_equal(twists(p, cmds), cmds)


def test_motion_noise_moves_the_robot_only_while_it_moves_and_is_reproducible():
    p = SimParams(motion_noise_std=(0.03, 0.05), seed=7)
    still = UnicycleSim(p)
    for _ in range(50):
        state = still.step((0.0, 0.0), DT)
    np.testing.assert_array_equal(state.pose, [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(state.twist, [0.0, 0.0])

    a, b, clean = UnicycleSim(p), UnicycleSim(p), UnicycleSim(SimParams())
    for _ in range(200):
        sa, sb, sc = a.step((0.5, 0.2), DT), b.step((0.5, 0.2), DT), clean.step((0.5, 0.2), DT)
    np.testing.assert_array_equal(sa.pose, sb.pose)
    assert 1e-4 < np.linalg.norm(sa.pose[:2] - sc.pose[:2]) < 0.05
    # The reported twist carries the step's noise; the lag's state behind it does not.
    assert 0.0 < abs(sa.twist[0] - 0.5) < 0.2


def test_motion_noise_leaves_the_lag_state_clean():
    tau = 0.2
    noisy = UnicycleSim(SimParams(actuator_time_constant=tau, motion_noise_std=(0.05, 0.0),
                                  seed=3))
    clean = UnicycleSim(SimParams(actuator_time_constant=tau))
    for _ in range(100):
        sn, sc = noisy.step((1.0, 0.0), DT), clean.step((1.0, 0.0), DT)
    assert 0.0 < abs(sn.twist[0] - sc.twist[0]) < 0.25
    # Stopped, the reported twist is the lag's state alone: the same as without noise, to the
    # bit, so the noise never fed the lag.
    for _ in range(300):
        sn, sc = noisy.step((0.0, 0.0), DT), clean.step((0.0, 0.0), DT)
    assert abs(sc.twist[0]) < 1e-3
    np.testing.assert_array_equal(sn.twist, sc.twist)


@pytest.mark.parametrize('kwargs', [
    {'linear_gain': 0.0}, {'angular_gain': -1.0}, {'linear_gain': math.inf},
    {'linear_deadband': -0.1}, {'angular_deadband': math.nan}, {'linear_delay': -0.1},
    {'angular_delay': math.inf}, {'motion_noise_std': (0.1, -0.1)}, {'angular_gain': True}])
def test_new_params_validate(kwargs):
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        SimParams(**kwargs)
