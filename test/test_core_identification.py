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
``core.identification`` on synthetic runs of plants with a known dead time and lag.

The plant here is written independently of the fit: a 1 ms Euler-exact lag of the held,
delayed command, optionally an acceleration limit after it, sampled at 50 Hz, optionally
a rolling mean of the noisy samples (ros2_control's diff_drive_controller), plus noise.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
import pytest

from mpc_follower.core.excitation import (blocked_by_scan, excitation_plan,
                                          interleaved_commands, leaves_area, plan_command,
                                          plan_duration, predicted_stop_pose, stopping_distance)
from mpc_follower.core.identification import identify
from mpc_follower.core.sim import SimParams, UnicycleSim

NOISE = (0.01, 0.02)   # twist noise std (m/s, rad/s)


def plan_commands(plan, rate: float = 20.0, accel: Optional[float] = None):
    """Return the commands (times s, (C, 2)) a node at ``rate`` Hz sends for ``plan``."""
    cmd_t = np.arange(0.0, plan_duration(plan), 1.0 / rate)
    cmd = np.zeros((cmd_t.size, 2))
    previous = (0.0, 0.0)
    for k, t in enumerate(cmd_t):
        previous = plan_command(plan, t, previous, 1.0 / rate, accel, accel)
        cmd[k] = previous
    return cmd_t, cmd


def plant(delay: float, tau: float, noise=NOISE, seed: int = 0, accel=None,
          window: int = 1, odom_rate: float = 50.0, plan=None, decel=None,
          gain=(1.0, 1.0), deadband=(0.0, 0.0), deadband_steps: bool = False,
          commands=None):
    """
    Return (cmd_t, cmd, odom_t, twist, poses) of a simulated run.

    Per axis: the held, delayed command, cut to zero below ``deadband``, times ``gain``,
    lagged, then its change limited by ``accel`` (|v| growing) and ``decel`` (shrinking,
    default ``accel``). The twist is sampled every 1 / odom_rate s; ``window`` > 1
    publishes the mean of the last ``window`` noisy samples instead. ``poses`` (K, 3)
    integrate the true twist. The default plan has no deadband staircase unless
    ``deadband_steps``; ``commands(cmd_t, cmd)`` changes the plan's commands (times sorted)
    before the base gets them.
    """
    rng = np.random.default_rng(seed)
    if plan is None:
        plan = excitation_plan(0.5, 1.5, step_duration=2.0, rest_duration=1.0,
                               area_radius=10.0, deadband_steps=deadband_steps)
    cmd_t, cmd = plan_commands(plan)
    if commands is not None:
        cmd_t, cmd = commands(cmd_t, cmd)
    dt = 1e-3
    ts = np.arange(int(round((plan_duration(plan) + 1.0) / dt))) * dt
    index = np.searchsorted(cmd_t, ts - delay, side='right') - 1
    up = None if accel is None else np.asarray(accel, dtype=float) * dt
    down = up if decel is None else np.asarray(decel, dtype=float) * dt
    u = np.zeros(2)
    out = np.zeros((ts.size, 2))
    pose = np.zeros(3)
    poses = np.zeros((ts.size, 3))
    for k in range(ts.size):
        c = cmd[index[k]] if index[k] >= 0 else np.zeros(2)
        c = np.where(np.abs(c) < np.asarray(deadband), 0.0, c) * np.asarray(gain)
        new = c if tau == 0.0 else u + (1.0 - math.exp(-dt / tau)) * (c - u)
        if up is not None:
            change = new - u
            bound = np.where(change * u >= 0.0, up, down)
            new = u + np.clip(change, -bound, bound)
        u = new
        out[k] = u
        pose = pose + dt * np.array([u[0] * math.cos(pose[2]), u[0] * math.sin(pose[2]), u[1]])
        poses[k] = pose
    step = int(round(1.0 / odom_rate / dt))
    samples = out[::step] + rng.normal(0.0, 1.0, out[::step].shape) * np.asarray(noise)
    if window > 1:
        kernel = np.ones(window) / window
        samples = np.column_stack([np.convolve(samples[:, i], kernel)[:samples.shape[0]]
                                   for i in range(2)])
    return cmd_t, cmd, ts[::step], samples, poses[::step]


def within(estimate: float, truth: float) -> bool:
    """Return True within 20 % or 0.02 s of the truth."""
    return abs(estimate - truth) <= max(0.2 * truth, 0.02)


@pytest.mark.parametrize('delay', [0.0, 0.05, 0.15, 0.3])
@pytest.mark.parametrize('tau', [0.0, 0.1, 0.25, 0.5])
def test_known_delay_and_lag_are_found(delay: float, tau: float) -> None:
    cmd_t, cmd, t, twist, _ = plant(delay, tau, seed=int(100 * delay + 10 * tau))
    result = identify(cmd_t, cmd, t, twist)
    assert result.identified, [f.reason for f in result.axes]
    for fit in result.axes:
        assert within(fit.delay, delay), fit
        assert within(fit.time_constant, tau), fit
        assert fit.r_squared > 0.95
        assert fit.time_constant_interval[0] <= tau <= fit.time_constant_interval[1], fit
    assert within(result.delay, delay)
    assert result.delay_interval[0] - 0.01 <= delay <= result.delay_interval[1] + 0.01


@pytest.mark.parametrize('name, kwargs', [
    ('accel limit', {'accel': (0.5, 2.0)}),
    ('mild accel limit', {'accel': (1.0, 3.0)}),
    ('rolling mean of 3', {'window': 3}),
    ('rolling mean of 5', {'window': 5}),
])
def test_unmodelled_plant_is_within_interval_warned_or_cannot_tell(name: str,
                                                                   kwargs: dict) -> None:
    delay, tau = 0.1, 0.2
    cmd_t, cmd, t, twist, _ = plant(delay, tau, **kwargs)
    result = identify(cmd_t, cmd, t, twist)
    for fit in result.axes:
        if fit.identified and 'filtered twist' not in fit.warning:
            assert fit.delay_interval[0] <= delay <= fit.delay_interval[1], (name, fit)
            assert fit.time_constant_interval[0] <= tau <= fit.time_constant_interval[1], \
                (name, fit)
        elif fit.identified:
            # A rolling mean reads as extra dead time, named in the warning.
            assert 'rolling' in name and fit.delay > delay, (name, fit)
        else:
            assert fit.reason, fit
    if not math.isnan(result.delay) and 'rolling' not in name:
        assert result.delay_interval[0] <= delay <= result.delay_interval[1]


def test_acceleration_limit_is_reported() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.1, 0.2, accel=(0.5, 2.0), noise=(0.0, 0.0))
    result = identify(cmd_t, cmd, t, twist)
    assert result.linear.max_accel == pytest.approx(0.5, rel=0.05)
    assert result.angular.max_accel == pytest.approx(2.0, rel=0.05)


def sim_run(params: SimParams, plan=None):
    """Return (cmd_t, cmd, odom_t, twist) of ``core.sim`` driven through the plan at 20 Hz."""
    if plan is None:
        plan = excitation_plan(0.3, 1.0, step_duration=2.0, rest_duration=1.5,
                               area_radius=1.0)
    robot = UnicycleSim(params)
    cmd_t, cmds, odom_t, twists = [], [], [], []
    command = (0.0, 0.0)
    for k in range(int(round((plan_duration(plan) + 1.0) / 0.02))):
        if k % 5 == 0:
            command = plan_command(plan, k * 0.02, command, 0.05)
            cmd_t.append(k * 0.02)
            cmds.append(command)
        robot.step(np.array(command), 0.02)
        odom_t.append((k + 1) * 0.02)
        twists.append(robot.measure().twist)
    return np.array(cmd_t), np.array(cmds), np.array(odom_t), np.array(twists)


def show(name: str, result) -> None:
    """Print what was found per axis (``pytest -s`` shows it; docs/drive_train.md quotes it)."""
    print(f'\n[identify: {name}] shared delay {result.delay:.4f} s; ' + '; '.join(
        f'{f.axis}: delay {f.delay:.4f} s, tau {f.time_constant:.4f} s, gain {f.gain:.4f}, '
        f'deadband {f.deadband:.4g}, saturates at {f.saturation_accel:.3g} / '
        f'{f.saturation_decel:.3g}' for f in result.axes))


def test_clean_sim_is_identified_without_warning() -> None:
    # The project's own sim, noise off: a near-perfect fit whose residuals are correlated
    # (they are rounding and discretization) is identified, not refused.
    result = identify(*sim_run(SimParams(input_delay=0.1, actuator_time_constant=0.2)))
    show('clean sim', result)
    assert result.identified, [f.reason for f in result.axes]
    assert not result.warnings
    assert result.delay == pytest.approx(0.1, abs=0.01)
    for fit in result.axes:
        assert fit.r_squared > 0.999
        assert fit.time_constant == pytest.approx(0.2, rel=0.05)
        assert fit.gain == pytest.approx(1.0, rel=0.01)
        assert fit.deadband == 0.0
        assert not fit.saturates and fit.demanded_accel > 0.0


def test_acceleration_limited_sim_gives_values_and_names_the_cause() -> None:
    # core.sim limits the change of the lagged twist (after the lag) at max_*_accel.
    truth = SimParams(input_delay=0.1, actuator_time_constant=0.2, max_linear_accel=0.5,
                      max_angular_accel=2.0, twist_noise_std=(0.005, 0.01), seed=4)
    plan = excitation_plan(0.6, 1.5, step_duration=2.0, rest_duration=1.5, area_radius=4.0)
    result = identify(*sim_run(truth, plan))
    show('acceleration-limited sim', result)
    assert result.identified, [f.reason for f in result.axes]
    assert within(result.delay, 0.1)
    for fit, limit in zip(result.axes, (0.5, 2.0)):
        assert within(fit.delay, 0.1) and within(fit.time_constant, 0.2), fit
        assert fit.saturation_accel == pytest.approx(limit, rel=0.2), fit
        assert fit.saturation_decel == pytest.approx(limit, rel=0.2), fit
        assert 'acceleration-limited' in fit.warning and f'{limit:.2g}' in fit.warning
    assert any('acceleration-limited' in w for w in result.warnings)


def test_braking_slower_than_speeding_up_is_told_apart() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.1, 0.2, accel=(1.0, 3.0), decel=(0.5, 1.5))
    result = identify(cmd_t, cmd, t, twist)
    assert result.identified, [f.reason for f in result.axes]
    for fit, (up, down) in zip(result.axes, ((1.0, 0.5), (3.0, 1.5))):
        assert within(fit.delay, 0.1) and within(fit.time_constant, 0.2), fit
        assert fit.saturation_decel == pytest.approx(down, rel=0.2), fit
        # Speeding up saturates or is not asked for beyond the limit.
        assert fit.saturation_accel == pytest.approx(up, rel=0.2) or \
            (math.isinf(fit.saturation_accel) and fit.demanded_accel < 1.2 * up), fit


def test_gain_and_deadband_are_found() -> None:
    # The plant of Nav2's RPP latency benchmark, per axis: deadband (cut, no shift), gain,
    # dead time, lag; the plan's small steps reveal the deadband.
    cmd_t, cmd, t, twist, _ = plant(0.1, 0.2, gain=(1.0, 0.8), deadband=(0.05, 0.1),
                                    deadband_steps=True)
    result = identify(cmd_t, cmd, t, twist)
    assert result.identified, [f.reason for f in result.axes]
    for fit, gain, band in zip(result.axes, (1.0, 0.8), (0.05, 0.1)):
        assert within(fit.delay, 0.1) and within(fit.time_constant, 0.2), fit
        assert fit.gain == pytest.approx(gain, rel=0.2), fit
        assert fit.gain_interval[0] <= gain <= fit.gain_interval[1], fit
        assert fit.deadband == pytest.approx(band, rel=0.2), fit
        assert fit.deadband_interval[0] <= band <= fit.deadband_interval[1], fit


def test_the_rpp_benchmark_plant_on_core_sim() -> None:
    # Nav2 RPP's latency benchmark robot (its README): 0.3 s dead time and 0.3 s lag on both
    # axes, angular gain 0.8, deadbands 0.05 m/s and 0.1 rad/s; here the linear dead time
    # differs, so that the per-axis delays are told apart.
    truth = SimParams(linear_delay=0.2, angular_delay=0.3, actuator_time_constant=0.3,
                      angular_gain=0.8, linear_deadband=0.05, angular_deadband=0.1,
                      twist_noise_std=(0.005, 0.01), seed=11)
    result = identify(*sim_run(truth))
    show('RPP benchmark plant', result)
    assert result.identified, [f.reason for f in result.axes]
    for fit, delay, gain, band in zip(result.axes, (0.2, 0.3), (1.0, 0.8), (0.05, 0.1)):
        assert within(fit.delay, delay) and within(fit.time_constant, 0.3), fit
        assert fit.gain == pytest.approx(gain, rel=0.2), fit
        assert fit.deadband == pytest.approx(band, rel=0.2), fit
        assert not fit.saturates and not fit.warning, fit


def test_no_small_commands_bound_the_deadband_only_from_above() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2)
    result = identify(cmd_t, cmd, t, twist)
    for fit in result.axes:
        assert fit.deadband == 0.0
        assert fit.deadband_interval == (0.0, pytest.approx(fit.smallest_command))


def with_zeros_between(cmd_t, cmd):
    """Return the commands with zeros 25 ms after each of commands 40 to 200 (8 s)."""
    other_t = cmd_t[40:200] + 0.025
    both_t = np.concatenate([cmd_t, other_t])
    order = np.argsort(both_t, kind='stable')
    return both_t[order], np.concatenate([cmd, np.zeros((other_t.size, 2))])[order]


def test_a_second_publisher_is_flagged() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2)
    assert not identify(cmd_t, cmd, t, twist).interleaved_commands
    # A controller left running publishes zeros between excite's commands.
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2, commands=with_zeros_between)
    result = identify(cmd_t, cmd, t, twist)
    assert result.interleaved_commands >= 100
    assert any('another publisher' in w for w in result.warnings)


def test_constant_command_cannot_tell() -> None:
    t = np.arange(0.0, 10.0, 0.02)
    cmd_t = np.arange(0.0, 10.0, 0.05)
    cmd = np.column_stack([np.full(cmd_t.size, 0.3), np.zeros(cmd_t.size)])
    twist = np.column_stack([np.full(t.size, 0.3), np.zeros(t.size)])
    result = identify(cmd_t, cmd, t, twist)
    assert not result.linear.identified and not result.angular.identified
    assert 'excitation' in result.linear.reason
    assert 'excitation' in result.angular.reason
    assert math.isnan(result.delay)


def test_one_axis_unexcited_other_identified() -> None:
    plan = excitation_plan(0.5, 1.5, step_duration=2.0, rest_duration=1.0, area_radius=10.0)
    plan = [seg for seg in plan if seg.w == 0.0]        # no turns
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2, plan=plan)
    result = identify(cmd_t, cmd, t, twist)
    assert result.linear.identified
    assert within(result.linear.time_constant, 0.2)
    assert not result.angular.identified and 'excitation' in result.angular.reason
    assert within(result.delay, 0.05)


@pytest.mark.parametrize('what', ['zeros', 'nan', 'covariance'])
def test_no_twist_cannot_tell(what: str) -> None:
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2)
    covariance = None
    if what == 'zeros':
        twist = np.zeros_like(twist)
    elif what == 'nan':
        twist = np.full_like(twist, np.nan)
    else:
        covariance = np.full_like(twist, -1.0)
    result = identify(cmd_t, cmd, t, twist, twist_covariance=covariance)
    for fit in result.axes:
        assert not fit.identified
        assert ('twist' in fit.reason), fit.reason


def test_too_short_cannot_tell() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2)
    keep = t < 1.0
    result = identify(cmd_t, cmd, t[keep], twist[keep])
    assert not result.identified
    assert all('too short' in f.reason for f in result.axes)
    result = identify(cmd_t, cmd, t, twist, window=(3.0, 4.0))
    assert all('too short' in f.reason for f in result.axes)


def test_window_limits_the_fit() -> None:
    cmd_t, cmd, t, twist, _ = plant(0.05, 0.2)
    result = identify(cmd_t, cmd, t, twist, window=(0.0, 12.0))     # linear steps only
    assert result.duration == pytest.approx(12.0)
    assert result.linear.identified and not result.angular.identified


# --------------------------------------------------------------------------- excitation


@pytest.mark.parametrize('v, w, accel, radius', [
    (0.3, 1.0, None, 1.0), (1.0, 2.0, None, 0.5), (0.5, 1.0, 0.5, 1.0), (2.0, 3.0, 1.0, 0.3)])
def test_plan_stays_within_limits_and_area(v: float, w: float, accel, radius: float) -> None:
    plan = excitation_plan(v, w, step_duration=2.0, rest_duration=1.0, area_radius=radius,
                           max_linear_accel=accel)
    assert all(abs(seg.v) <= v + 1e-12 and abs(seg.w) <= w + 1e-12 for seg in plan)
    assert any(seg.v > 0 for seg in plan) and any(seg.v < 0 for seg in plan)
    assert any(seg.w > 0 for seg in plan) and any(seg.w < 0 for seg in plan)
    assert max(abs(seg.w) for seg in plan) == pytest.approx(w)
    # Drive it (unicycle, commands ramped at accel): it stays within half the area.
    dt = 0.01
    pose = np.zeros(3)
    cmd = (0.0, 0.0)
    farthest = 0.0
    for k in range(int(plan_duration(plan) / dt) + 200):
        new = plan_command(plan, k * dt, cmd, dt, accel, None)
        if accel is not None:
            assert abs(new[0] - cmd[0]) <= accel * dt + 1e-12
        cmd = new
        pose = pose + dt * np.array([cmd[0] * math.cos(pose[2]), cmd[0] * math.sin(pose[2]),
                                     cmd[1]])
        farthest = max(farthest, float(np.hypot(pose[0], pose[1])))
    assert cmd == (0.0, 0.0)
    assert farthest <= radius / 2.0 + 1e-6
    assert np.hypot(pose[0], pose[1]) < 1e-6           # back at the start


def test_plan_drives_small_steps_for_the_deadband() -> None:
    plan = excitation_plan(0.3, 1.0, step_duration=2.0, rest_duration=1.5, area_radius=1.0)
    small_v = sorted({abs(seg.v) for seg in plan if 0.0 < abs(seg.v) < 0.1})
    small_w = sorted({abs(seg.w) for seg in plan if 0.0 < abs(seg.w) < 0.35})
    # Both directions, levels from 3 % of the top speed, neighbours at most 1.5x apart.
    assert small_v[0] <= 0.01 and small_w[0] <= 0.03
    for levels in (small_v, small_w):
        assert len(levels) >= 5
        assert max(b / a for a, b in zip(levels, levels[1:])) <= 1.5
    assert any(seg.v < 0.0 and abs(seg.v) == small_v[0] for seg in plan)
    assert any(seg.w < 0.0 and abs(seg.w) == small_w[0] for seg in plan)
    assert len(excitation_plan(0.3, 1.0, deadband_steps=False)) < len(plan)


@pytest.mark.parametrize('accel', [None, 0.5])
def test_a_plan_alone_has_no_interleaved_commands(accel) -> None:
    plan = excitation_plan(0.3, 1.0, step_duration=2.0, rest_duration=1.5, area_radius=1.0)
    _, cmd = plan_commands(plan, accel=accel)
    assert not np.any(interleaved_commands(cmd))
    cmd[100] = [0.0, 0.3]                     # one message of another sender
    assert np.flatnonzero(interleaved_commands(cmd)).tolist() == [100]


def test_plan_refuses_bad_limits() -> None:
    for bad in ({'max_linear_vel': 0.0, 'max_angular_vel': 1.0},
                {'max_linear_vel': 0.3, 'max_angular_vel': math.nan},
                {'max_linear_vel': 0.3, 'max_angular_vel': 1.0, 'area_radius': -1.0}):
        with pytest.raises(ValueError):
            excitation_plan(**bad)


def test_stop_prediction_and_area() -> None:
    assert stopping_distance(0.4, 0.5) == pytest.approx(0.2)
    assert stopping_distance(-0.4, 0.5, 1.0) == pytest.approx(0.2 + 0.08)
    ahead = predicted_stop_pose([0.0, 0.0, math.pi / 2], 0.4, 0.0, 0.5)
    assert ahead == pytest.approx([0.0, 0.2, math.pi / 2])
    arc = predicted_stop_pose([0.0, 0.0, 0.0], 0.5, 0.5, 1.0)   # radius 1, 0.5 rad of arc
    assert arc == pytest.approx([math.sin(0.5), 1.0 - math.cos(0.5), 0.5])
    start = [0.0, 0.0, 0.0]
    assert not leaves_area([0.5, 0.0, 0.0], start, 0.4, 0.0, 1.0, 0.5)
    assert leaves_area([0.85, 0.0, 0.0], start, 0.4, 0.0, 1.0, 0.5)
    assert not leaves_area([0.85, 0.0, 0.0], start, -0.4, 0.0, 1.0, 0.5)   # coming back
    assert not leaves_area([0.95, 0.0, 0.0], start, 0.0, 1.0, 1.0, 0.5)    # turning in place


def test_scan_blocks_only_ahead() -> None:
    kwargs = {'angle_min': -math.pi, 'angle_increment': 2 * math.pi / 360,
              'range_min': 0.05, 'range_max': 10.0}
    ahead = np.full(360, math.inf)
    ahead[180] = 0.4                       # angle 0: ahead
    assert blocked_by_scan(ahead, v=0.3, clearance=0.5, **kwargs)
    assert not blocked_by_scan(ahead, v=-0.3, clearance=0.5, **kwargs)
    assert not blocked_by_scan(ahead, v=0.3, clearance=0.3, **kwargs)
    assert not blocked_by_scan(ahead, v=0.0, clearance=0.5, **kwargs)
    behind = np.full(360, math.nan)
    behind[0] = 0.4                        # angle -pi: behind
    assert blocked_by_scan(behind, v=-0.3, clearance=0.5, **kwargs)
    assert not blocked_by_scan(behind, v=0.3, clearance=0.5, **kwargs)
    ahead[180] = 0.01                      # below range_min: invalid
    assert not blocked_by_scan(ahead, v=0.3, clearance=0.5, **kwargs)
