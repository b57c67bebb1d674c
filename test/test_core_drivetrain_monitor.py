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
The drive-train monitor: its estimates against a known plant, and what it applies.

On ``core.sim`` with the RPP benchmark's legged plant (0.3 s dead time + 0.3 s lag on both
axes, angular gain 0.8, deadbands 0.05 m/s and 0.1 rad/s, motion noise 0.03 m/s and 0.05
rad/s), following the benchmark's S-curve told nothing: every estimate within 20 % of the truth
from 4 m of driving on. On the ideal plant: nothing applied, the commands bit-identical.
"""

import math

import numpy as np
import pytest

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain_monitor import (applied_config, AxisEstimate,
                                                  DriveTrainEstimate, DriveTrainMonitor,
                                                  mismatches, MonitoredDriveTrain,
                                                  MonitorSettings)
from mpc_follower.core.follow_path import speed_limited
from mpc_follower.core.follower import PathFollower
from mpc_follower.core.latency_benchmark import (CONTROL_DT, LEGGED, PLANT_SUBSTEPS, run,
                                                 s_curve_path, scenarios)
from mpc_follower.core.sim import SimParams, UnicycleSim
from mpc_follower.tools.rpp_benchmark import FollowerController, project_config, README

# The stated distance: from here on (m driven), every estimate is within 20 % of the truth.
CONVERGED_AFTER = 4.0


def drive(params: SimParams, cfg: MpcConfig, plan: np.ndarray, metres: float,
          start_yaw: float = 0.0):
    """Follow ``plan`` over the plant for ``metres`` of driving; yield (estimate, command)."""
    sim = UnicycleSim(params)
    sim.reset((plan[0, 0], plan[0, 1], start_yaw))
    follower = PathFollower(cfg)
    follower.set_path(plan[:, :2])
    monitor = MonitoredDriveTrain(cfg)
    h = CONTROL_DT / PLANT_SUBSTEPS
    for k in range(int(4 * metres / 0.5 / CONTROL_DT)):
        t = k * CONTROL_DT
        state = sim.state
        cmd = follower.compute(np.array(state.pose), twist=np.array(state.twist), stamp=t,
                               now=t)
        estimate = monitor.step(follower, t, cmd.u, state.twist, t)
        yield estimate, cmd, follower.config
        if estimate.distance >= metres:
            return
        for _ in range(PLANT_SUBSTEPS):
            sim.step(cmd.u, h)


def benchmark_config() -> MpcConfig:
    """Return the RPP benchmark's settings of this project (told nothing)."""
    return MpcConfig(desired_linear_vel=0.5, max_angular_vel=2.5, max_angular_accel=3.2,
                     xy_goal_tolerance=0.25, yaw_goal_tolerance=0.25)


def within(value: float, truth: float, share: float = 0.2) -> bool:
    return abs(value - truth) <= share * truth


def test_estimates_within_20_percent_of_the_legged_plant_after_4_m():
    truth = ((LEGGED.linear_delay, LEGGED.linear_time_constant, LEGGED.linear_gain),
             (LEGGED.angular_delay, LEGGED.angular_time_constant, LEGGED.angular_gain))
    checked = 0
    last = None
    for estimate, _, _ in drive(LEGGED.sim_params(), benchmark_config(), s_curve_path(), 8.0):
        last = estimate
        if estimate.distance < CONVERGED_AFTER:
            continue
        checked += 1
        for axis, (delay, tau, gain) in zip(estimate.axes, truth):
            assert within(axis.delay, delay), (estimate.distance, axis)
            assert within(axis.time_constant, tau), (estimate.distance, axis)
            assert within(axis.gain, gain), (estimate.distance, axis)
    assert last is not None and last.distance >= 8.0
    assert checked > 100


def test_the_estimate_is_applied_and_the_mismatch_worded():
    cfg = benchmark_config()
    applied = None
    for estimate, _, applied in drive(LEGGED.sim_params(), cfg, s_curve_path(), 4.0):
        pass
    assert within(applied.input_delay, 0.3) and within(applied.angular_time_constant, 0.3)
    assert within(applied.linear_time_constant, 0.3)
    words = mismatches(estimate, cfg)
    assert any(w.startswith('base lags 0.') and w.endswith('on w, configured 0') for w in words)
    assert any(w.startswith('base gain 0.') and 'on w' in w for w in words)
    assert mismatches(estimate, applied) == [w for w in words if 'gain' in w]


def test_nothing_applied_on_the_ideal_plant_commands_bit_identical():
    cfg = MpcConfig()
    off = cfg.replace(apply_drive_train_estimate=False)
    path = s_curve_path()
    params = SimParams()
    on_run = list(drive(params, cfg, path, 6.0))
    off_run = list(drive(params, off, path, 6.0))
    assert len(on_run) == len(off_run) > 100
    for (e_on, c_on, applied), (_, c_off, _) in zip(on_run, off_run):
        assert c_on.v == c_off.v and c_on.w == c_off.w
        assert applied == cfg
    linear, angular = on_run[-1][0].axes
    for axis in (linear, angular):
        assert axis.delay < 0.03 and axis.time_constant < 0.03
        assert abs(axis.gain - 1.0) < 0.02


def test_steps_without_noise_are_recovered_closely():
    params = SimParams(linear_delay=0.2, angular_delay=0.35, linear_time_constant=0.4,
                       angular_time_constant=0.15, linear_gain=0.9, angular_gain=1.2,
                       max_linear_vel=2.0, max_angular_vel=3.0)
    sim = UnicycleSim(params)
    monitor = DriveTrainMonitor(MonitorSettings(period=0.05))
    rng = np.random.default_rng(1)
    cmd = np.zeros(2)
    for k in range(400):
        if k % 40 == 0:
            cmd = np.array([rng.uniform(0.2, 0.8), rng.uniform(-1.0, 1.0)])
        estimate = monitor.step(k * 0.05, cmd, sim.state.twist, k * 0.05)
        sim.step(cmd, 0.05)
    for axis, (delay, tau, gain) in zip(estimate.axes, ((0.2, 0.4, 0.9), (0.35, 0.15, 1.2))):
        assert axis.identified
        # The delay grid is 0.05 s, refined by a parabola through the best and its neighbours.
        assert axis.delay == pytest.approx(delay, abs=0.02), axis
        assert axis.time_constant == pytest.approx(tau, rel=0.1), axis
        assert axis.gain == pytest.approx(gain, rel=0.01), axis


def test_standing_still_identifies_nothing():
    monitor = DriveTrainMonitor()
    for k in range(200):
        estimate = monitor.step(k * 0.05, (0.0, 0.0), (0.0, 0.0), k * 0.05)
    assert not estimate.known
    assert not any(a.identified for a in estimate.axes)
    assert applied_config(MpcConfig(), estimate) == MpcConfig()
    assert mismatches(estimate, MpcConfig()) == []


def test_applied_config_hysteresis_and_floor():
    cfg = MpcConfig()
    axis = AxisEstimate(0.31, 0.29, 0.8, True, 100.0)
    estimate = DriveTrainEstimate(axis, axis, 100, 5.0)
    first = applied_config(cfg, estimate)
    assert (first.input_delay, first.linear_time_constant) == (0.31, 0.29)
    near = AxisEstimate(0.33, 0.27, 0.8, True, 100.0)
    assert applied_config(cfg, DriveTrainEstimate(near, near), first) == first
    tiny = AxisEstimate(0.02, 0.01, 1.0, True, 100.0)
    assert applied_config(cfg, DriveTrainEstimate(tiny, tiny)) == cfg
    assert math.isnan(AxisEstimate().delay)


def test_told_nothing_the_s_curve_finishes_ahead_of_uncompensated_rpp():
    """The defaults on the RPP benchmark's legged robot: 1.64 cm RMS against RPP's 5.9 cm."""
    s_curve = next(s for s in scenarios() if s.name == 's_curve')
    cfg = project_config()
    assert cfg.apply_drive_train_estimate and cfg.input_delay == 0.0
    result = run(s_curve, LEGGED, FollowerController(cfg, 'told nothing'))
    assert result.success
    assert result.rms_cte <= 0.01 * README[('s_curve', 'rms', 'uncompensated')]


def test_a_twist_that_does_not_follow_the_commands_identifies_nothing():
    monitor = DriveTrainMonitor()
    rng = np.random.default_rng(3)
    for k in range(400):
        t = k * 0.05
        command = (0.5 + 0.3 * math.sin(t), math.cos(2.0 * t))
        estimate = monitor.step(t, command, (0.4 + 0.01 * rng.normal(), 0.0), t)
    assert not estimate.known, estimate


class CountingFollower(PathFollower):
    """A follower that counts its rebuilds (a new configuration: a new QP, no warm start)."""

    rebuilds = 0

    def update_config(self, cfg: MpcConfig) -> None:
        if cfg != self.config:
            self.rebuilds += 1
        super().update_config(cfg)


def test_the_estimate_goes_on_top_of_a_speed_limit_and_rebuilds_only_when_it_changes():
    """
    The controller node's tick: the speed-limited base, with the estimate put in, each tick.

    Before the estimate and the speed limit were put in together, each undid the other: two
    QP rebuilds a tick (the warm start lost each time), and 30-60 ms of CPU at N = 20; and
    told per-axis dead times, the applied configuration put them back every second tick.
    """
    # Told per-axis dead times, which the one applied input_delay replaces.
    cfg = benchmark_config().replace(linear_delay=0.2, angular_delay=0.25)
    base = speed_limited(cfg, 0.3)
    assert base.desired_linear_vel == 0.3 < cfg.desired_linear_vel
    sim = UnicycleSim(LEGGED.sim_params())
    plan = s_curve_path()
    sim.reset((plan[0, 0], plan[0, 1], 0.0))
    follower = CountingFollower(base)
    follower.set_path(plan[:, :2])
    monitor = MonitoredDriveTrain(cfg)
    h = CONTROL_DT / PLANT_SUBSTEPS
    ticks = 600
    for k in range(ticks):
        t = k * CONTROL_DT
        # The start of the node's tick: the follower's configuration from the same two.
        target = monitor.applied(base, follower.config)
        if target is not follower.config:
            follower.update_config(target)
        state = sim.state
        cmd = follower.compute(np.array(state.pose), twist=np.array(state.twist), stamp=t,
                               now=t)
        monitor.step(follower, t, cmd.u, state.twist, t, base=base)
        for _ in range(PLANT_SUBSTEPS):
            sim.step(cmd.u, h)
    applied = follower.config
    assert applied.desired_linear_vel == 0.3                     # the limit stays
    assert within(applied.input_delay, 0.3) and within(applied.linear_time_constant, 0.3)
    assert applied.delays == (applied.input_delay, applied.input_delay)
    # A rebuild where the estimate moves beyond its tolerance (26 in these 600 ticks, as it
    # converges), not one or two a tick.
    assert 1 <= follower.rebuilds <= ticks / 10, follower.rebuilds
    # The same base and estimate: the same object (nothing validated, nothing rebuilt).
    assert monitor.applied(base, applied) is applied
    # Not applied: the base as it is.
    off = base.replace(apply_drive_train_estimate=False)
    assert monitor.applied(off, applied) is off
