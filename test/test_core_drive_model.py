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

"""Planning from what the base does (issue 16 section 2): twist, braking, drive train."""

import math

import numpy as np
import pytest

from mpc_follower.core import LinearMpc, MpcConfig, MpcProblem, PathFollower, paths, Status
from mpc_follower.core.closed_loop import run_closed_loop
from mpc_follower.core.sim import SimParams, UnicycleSim

DT = 0.05


def _straight(length: float = 6.0) -> np.ndarray:
    n = int(round(length / 0.02)) + 1
    return np.column_stack([np.linspace(0.0, length, n), np.zeros(n)])


# --------------------------------------------------------------------------- configuration

@pytest.mark.parametrize('name', ['max_linear_decel', 'max_angular_decel'])
def test_a_negative_deceleration_is_refused_saying_why(name):
    with pytest.raises(ValueError, match=f'{name}.*positive.*velocity_smoother'):
        MpcConfig(**{name: -0.5})


def test_the_decelerations_default_to_the_accelerations():
    cfg = MpcConfig()
    assert (cfg.linear_decel, cfg.angular_decel) == (cfg.max_linear_accel,
                                                     cfg.max_angular_accel)
    assert not cfg.asymmetric_rates
    assert MpcConfig(max_linear_decel=0.5).asymmetric_rates


def test_an_old_params_file_with_input_delay_alone_keeps_working():
    # input_delay stays: the default of both per-axis dead times (-1: not set).
    old = MpcConfig.from_mapping({'input_delay': 0.15, 'linear_time_constant': 0.1})
    assert old.delays == (0.15, 0.15) and old.plan_delay == 0.15
    assert MpcConfig(input_delay=0.15, angular_delay=0.3).delays == (0.15, 0.3)
    # ... and drives exactly as the same dead time given per axis.
    new = old.replace(linear_delay=0.15, angular_delay=0.15)
    sim = SimParams(input_delay=0.15, actuator_time_constant=0.1)
    a = run_closed_loop(old, paths.figure_eight(), (0.0, 0.0, math.pi / 4.0), 6.0, sim=sim)
    b = run_closed_loop(new, paths.figure_eight(), (0.0, 0.0, math.pi / 4.0), 6.0, sim=sim)
    np.testing.assert_array_equal(a.commands, b.commands)


# --------------------------------------------------------------------------- measured twist

def _held(cfg: MpcConfig, sim: SimParams = SimParams(), hold=(2.0, 3.0)):
    """Drive the straight path; the base is held (zero applied) over ``hold`` s."""
    follower = PathFollower(cfg)
    follower.set_path(_straight())
    robot = UnicycleSim(sim, (0.0, 0.0, 0.0))
    rows = []
    for k in range(int(round(4.0 / cfg.dt))):
        t = k * cfg.dt
        odom = robot.measure()
        cmd = follower.compute(odom.pose, twist=odom.twist, stamp=t, now=t)
        held = hold[0] <= t < hold[1]
        robot.step((0.0, 0.0) if held else cmd.u, cfg.dt)
        rows.append((t, cmd.v, float(odom.twist[0]), cmd))
    return rows


def test_a_held_base_is_followed_by_the_acceleration_bounds():
    # A collision monitor (or a base braking on its own) holds the robot for 1 s: the
    # commands start from the measured twist (blended), so they stay within reach of the
    # base's actual speed; told only its own commands, the controller keeps asking 0.5 m/s.
    cfg = MpcConfig()                                       # odom_twist_blend 0.5
    dv = cfg.max_linear_accel * cfg.dt
    rows = _held(cfg)
    during = [v for t, v, _, _ in rows if 2.5 <= t < 3.0]
    # The steady bound under a held base: u = (1 - b) u + dv, u = dv / b, reached from above
    # by (1 - b) a tick.
    assert max(during) <= 1.05 * dv / cfg.odom_twist_blend
    after = [(v, measured) for t, v, measured, _ in rows if 3.0 <= t < 3.5]
    for (v0, _), (v1, measured) in zip(after, after[1:]):
        assert v1 <= v0 + dv + 1e-9                         # speeds up at the acceleration
    blind = _held(cfg.replace(odom_twist_blend=0.0))
    assert min(v for t, v, _, _ in blind if 2.2 <= t < 3.0) > 0.45


def test_with_a_lag_the_lag_states_start_from_the_blend():
    tau = 0.2
    cfg = MpcConfig(linear_time_constant=tau, angular_time_constant=tau)
    sim = SimParams(actuator_time_constant=tau)
    rows = _held(cfg, sim)
    # The first tick of the hold measures less than was predicted: the plan's actual v
    # starts half-way between (blend 0.5), then follows the measurement down.
    k = next(i for i, (t, *_) in enumerate(rows) if t >= 2.0 - 1e-9) + 1
    measured, cmd = rows[k][2], rows[k][3]
    predicted_before = rows[k - 1][3].predicted_twist[1, 0]
    start = cmd.predicted_twist[0, 0]
    assert measured < predicted_before - 0.05
    assert math.isclose(start, predicted_before + 0.5 * (measured - predicted_before),
                        abs_tol=0.01)
    # Held on, the start follows it down; a fixed-gain blend under a lasting mismatch (the
    # commands say 0.7 m/s, the base does 0.04) settles between the two (0.19 m/s here).
    starts = [r[3].predicted_twist[0, 0] for r in rows[k:k + 10]]
    assert starts[-1] < 0.5 * predicted_before


def test_odometry_noise_reaches_the_command_within_a_fifth_of_its_std():
    # Twist noise of 0.05 m/s and 0.1 rad/s on an ideal base: with the blend at 0.5 the
    # commands differ from the noise-free run's by under 0.2 of the noise (RMS per axis;
    # measured 0.13 and 0.15); the measurement taken outright passes 0.52 and 0.26.
    std = np.array([0.05, 0.1])

    def commands(blend, noise):
        cfg = MpcConfig(odom_twist_blend=blend)
        sim = SimParams(twist_noise_std=tuple(noise), seed=3)
        return run_closed_loop(cfg, paths.figure_eight(), (0.0, 0.0, math.pi / 4.0), 15.0,
                               sim=sim).commands

    for blend, bound in ((0.5, 0.2), (1.0, None)):
        a, b = commands(blend, (0.0, 0.0)), commands(blend, std)
        n = min(len(a), len(b))
        rms = np.sqrt(np.mean((b[:n] - a[:n]) ** 2, axis=0)) / std
        if bound is not None:
            assert np.all(rms < bound), rms
        else:
            assert rms[0] > 0.2                               # the filter is what bounds it


# --------------------------------------------------------------------------- braking

def test_the_qp_brakes_at_the_deceleration_and_speeds_up_at_the_acceleration():
    n = 20
    cfg = MpcConfig(max_linear_decel=0.5)            # speeding up at 1.0 m/s^2
    problem = MpcProblem(x0=np.zeros(3), x_ref=np.zeros((n + 1, 3)), u_ref=np.zeros((n, 2)),
                         u_prev=np.array([0.5, 0.0]))
    brake = LinearMpc(cfg).solve(problem)
    assert brake.ok
    v = np.concatenate(([0.5], brake.u[:, 0]))
    falls = -np.diff(v)
    assert falls.max() <= 0.5 * DT + 1e-4 and falls.max() > 0.5 * DT - 1e-3
    symmetric = LinearMpc(MpcConfig()).solve(problem)
    assert 0.5 - symmetric.u[0, 0] > 0.5 * DT + 1e-3        # without it: harder braking
    # From rest, speeding up is bounded by the acceleration, not the deceleration.
    go = MpcProblem(x0=np.zeros(3), x_ref=np.column_stack([np.linspace(0, 1, n + 1),
                                                           np.zeros((n + 1, 2))]),
                    u_ref=np.tile([1.0, 0.0], (n, 1)), u_prev=np.zeros(2))
    rises = np.diff(np.concatenate(([0.0], LinearMpc(cfg).solve(go).u[:, 0])))
    assert 0.5 * DT + 1e-3 < rises.max() <= 1.0 * DT + 1e-4


def test_a_follower_told_the_deceleration_keeps_it_and_reaches_the_goal():
    cfg = MpcConfig(max_linear_decel=0.3, xy_goal_tolerance=0.05)
    run = run_closed_loop(cfg, _straight(3.0), (0.0, 0.0, 0.0), 30.0)
    assert run.statuses[-1] is Status.GOAL_REACHED
    v = np.concatenate(([0.0], run.commands[:, 0]))
    change = np.diff(v)
    braking = change[(v[:-1] > 0.0) & (change < 0.0)]
    assert -braking.min() <= 0.3 * DT + 1e-9
    assert change.max() > 0.3 * DT + 1e-6                  # it still speeds up at 1.0
    assert np.hypot(*(run.states[-1, :2] - (3.0, 0.0))) <= 0.05


@pytest.mark.parametrize('told', [False, True])
def test_a_heavy_base_that_brakes_at_half_the_planned_rate_reaches_the_goal(told):
    # The sim speeds up and brakes at 0.5 m/s^2, the controller plans 1.0 (or is told 0.5):
    # the progress watch and the re-approach (core.phases) bring it to the goal either way.
    cfg = MpcConfig(max_linear_accel=1.0, max_linear_decel=0.5 if told else 0.0)
    run = run_closed_loop(cfg, _straight(), (0.0, 0.0, 0.0), 40.0,
                          sim=SimParams(max_linear_accel=0.5))
    assert run.statuses[-1] is Status.GOAL_REACHED
    assert np.hypot(*(run.states[-1, :2] - (6.0, 0.0))) <= cfg.xy_goal_tolerance


def test_the_sim_brakes_at_its_deceleration():
    robot = UnicycleSim(SimParams(max_linear_accel=1.0, max_linear_decel=0.25))
    for _ in range(10):
        robot.step((0.5, 0.0), 0.05)
    assert math.isclose(float(robot.state.twist[0]), 0.5)
    robot.step((0.0, 0.0), 0.2)
    assert math.isclose(float(robot.state.twist[0]), 0.45)
    with pytest.raises(ValueError, match='max_linear_decel'):
        SimParams(max_linear_decel=-1.0)


# --------------------------------------------------------------------------- gain, deadband

def test_the_gain_is_divided_out_of_the_command():
    # The base turns 0.8 and drives 0.9 of what it is told: told so, the controller tracks
    # as on an ideal base; the commands are the plan over the gains.
    sim = SimParams(linear_gain=0.9, angular_gain=0.8)
    start = (0.0, 0.0, math.pi / 4.0)
    ideal = run_closed_loop(MpcConfig(), paths.figure_eight(), start, 12.0)
    told_cfg = MpcConfig(linear_gain=0.9, angular_gain=0.8)
    told = run_closed_loop(told_cfg, paths.figure_eight(), start, 12.0, sim=sim)
    blind = run_closed_loop(MpcConfig(), paths.figure_eight(), start, 12.0, sim=sim)
    assert told.cross_track_rms_after(4.0) < 0.5 * blind.cross_track_rms_after(4.0)
    assert told.cross_track_rms_after(4.0) < ideal.cross_track_rms_after(4.0) + 1e-3
    first = PathFollower(told_cfg)
    plain = PathFollower()
    for f in (first, plain):
        f.set_path(paths.figure_eight())
    a, b = first.compute(start), plain.compute(start)
    assert math.isclose(a.v, b.v / 0.9) and math.isclose(a.w, b.w / 0.8)


def test_a_command_inside_the_deadband_goes_to_the_nearer_of_zero_and_the_edge():
    bands = (0.05, 0.1)
    sim = SimParams(linear_deadband=bands[0], angular_deadband=bands[1])
    cfg = MpcConfig(linear_deadband=bands[0], angular_deadband=bands[1])
    run = run_closed_loop(cfg, paths.figure_eight(), (0.0, 0.0, math.pi / 4.0), 30.0, sim=sim)
    for axis, band in enumerate(bands):
        sent = np.abs(run.commands[:, axis])
        inside = (sent > 0.0) & (sent < band - 1e-12)
        assert not inside.any()                            # never a command the base ignores
        assert np.any(np.isclose(sent, band))              # small ones raised to the edge
    assert run.statuses[-1] is Status.GOAL_REACHED
    assert run.cross_track_rms_after(4.0) < 0.02


def test_per_axis_dead_times_are_predicted_each_on_its_own():
    sim = SimParams(linear_delay=0.05, angular_delay=0.25)
    start = (0.0, 0.0, math.pi / 4.0)
    per_axis = run_closed_loop(MpcConfig(linear_delay=0.05, angular_delay=0.25),
                               paths.figure_eight(), start, 15.0, sim=sim)
    common = run_closed_loop(MpcConfig(input_delay=0.05), paths.figure_eight(), start, 15.0,
                             sim=sim)
    assert per_axis.cross_track_rms_after(4.0) < 0.7 * common.cross_track_rms_after(4.0)


def test_told_the_whole_drive_train_it_beats_rpp_compensated_on_the_s_curve():
    # RPP's latency benchmark (core.latency_benchmark): the legged plant, gain 0.8 on w,
    # deadbands, dead time and lags, motion noise. Told it all, under RPP's compensated
    # 0.9 cm RMS (0.25 cm measured, seed 42); told the dead time and lags alone, 1.54 cm.
    from mpc_follower.core.latency_benchmark import LEGGED, run, scenarios
    from mpc_follower.tools.rpp_benchmark import FollowerController, project_config, TOLD_ALL

    s_curve = next(s for s in scenarios() if s.name == 's_curve')
    told_all = run(s_curve, LEGGED, FollowerController(project_config(LEGGED, True), TOLD_ALL))
    lags = run(s_curve, LEGGED, FollowerController(project_config(LEGGED), 'told'))
    assert told_all.success and lags.success
    assert told_all.rms_cte < 0.009
    assert told_all.rms_cte < 0.5 * lags.rms_cte
