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

"""A dead time between command and effect: the commands in flight and the predicted start."""

import math

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, PathFollower, paths, Status
from mpc_follower.core.closed_loop import run_scenario
from mpc_follower.core.drivetrain import InFlight
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.model import exact_step, wrap_angle
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

DELAY, TAU = 0.15, 0.25
SUBSTEPS = 10          # the plant: ten sim steps a tick, closer to continuous time


def settled_cross_track(scenario, result):
    """Return the RMS and max of the true cross-track error after the settle time (m)."""
    e = tracking_errors(result.states, scenario.path).cross_track
    e = e[result.t >= scenario.settle_time]
    return float(np.sqrt(np.mean(e * e))), float(np.max(np.abs(e)))


def test_in_flight_says_which_command_acts_when():
    sent = InFlight()
    assert sent.effective(1.0, 0.1) == (0.0, 0.0)          # nothing sent: standing
    for k, v in enumerate((0.1, 0.2, 0.3)):
        sent.add(0.05 * k, v, -v)
    # Sent at 0, 0.05, 0.1; in effect 0.12 s later: over [0.1, 0.3] nothing acts until
    # 0.12, then the first until 0.17, the second until 0.22, the third after.
    segments = sent.segments(0.1, 0.3, 0.12)
    assert [u for _, u in segments] == [(0.0, 0.0), (0.1, -0.1), (0.2, -0.2), (0.3, -0.3)]
    np.testing.assert_allclose([h for h, _ in segments], [0.02, 0.05, 0.05, 0.08])
    assert sent.segments(0.3, 0.3, 0.12) == []
    sent.add(0.05, 9.0, 9.0)                 # the same time again: replaces, drops later
    assert len(sent) == 2 and sent.effective(0.2, 0.12) == (9.0, 9.0)
    sent.prune(0.3, 0.12)                    # the one in effect at 0.3 is kept
    assert len(sent) == 1 and sent.effective(0.3, 0.12) == (9.0, 9.0)


def test_config_takes_the_drive_train_and_validates_it():
    cfg = MpcConfig(input_delay=0.1, linear_time_constant=0.2)
    assert cfg.time_constants == (0.2, 0.0) and cfg.lag_states
    assert not MpcConfig(input_delay=0.1).lag_states
    for name in ('input_delay', 'linear_time_constant', 'angular_time_constant'):
        with pytest.raises(ValueError, match=name):
            MpcConfig(**{name: -0.01})


def test_timed_calls_with_nothing_to_predict_give_the_same_commands():
    # All three at 0 and the odometry stamped at the tick: exactly the untimed controller
    # (the twist unused: odom_twist_blend 0; its use, test_core_drive_model).
    plain, timed = PathFollower(), PathFollower(MpcConfig(odom_twist_blend=0.0))
    path = paths.figure_eight()
    plain.set_path(path)
    timed.set_path(path)
    x = np.array([0.0, 0.05, math.pi / 4.0])
    for k in range(200):
        a = plain.compute(x)
        b = timed.compute(x, twist=(0.3, 0.1), stamp=0.05 * k, now=0.05 * k)
        assert (a.v, a.w, a.status) == (b.v, b.w, b.status)
        np.testing.assert_array_equal(a.predicted, b.predicted)
        assert b.in_flight.shape == (0, 3) and b.predicted_twist.shape == (0, 2)
        x = exact_step(x, a.u, 0.05)


def test_an_old_stamp_is_predicted_to_the_tick_with_the_command_in_flight():
    # Latency compensation is part of the one prediction: odometry 30 ms old is driven on
    # with the command that was acting then (the node's predict_pose, for one command).
    follower = PathFollower()
    follower.set_path(paths.straight_line(length=5.0))
    pose = np.array([0.0, 0.02, 0.1])
    first = follower.compute(pose, now=0.0)
    assert first.status is Status.OK and first.v > 0.0
    second = follower.compute(pose, stamp=0.08, now=0.11)
    expected = exact_step(pose, first.u, 0.03)
    np.testing.assert_allclose(second.predicted[0], expected, atol=1e-12)
    np.testing.assert_allclose(second.in_flight[-1], expected, atol=1e-12)


def test_commands_sent_by_others_are_in_flight_too():
    # A zero the node sent instead of the follower's answer (stale odometry, a blocked way)
    # is what acts: the predicted start is where that command takes the robot.
    cfg = MpcConfig(input_delay=0.1)
    told, moving = PathFollower(cfg), PathFollower(cfg)
    for f in (told, moving):
        f.set_path(paths.straight_line(length=5.0))
    pose = np.array([0.0, 0.0, 0.0])
    for k in range(3):
        told.compute(pose, now=0.05 * k)
        told.commanded(0.05 * k, 0.0, 0.0)            # the node published a stop instead
        moving.compute(pose, now=0.05 * k)
    a = told.compute(pose, now=0.15)
    b = moving.compute(pose, now=0.15)
    np.testing.assert_allclose(a.predicted[0], pose, atol=1e-12)   # stood still all along
    assert b.predicted[0][0] > 1e-3                    # its own answers move it on
    with pytest.raises(ValueError, match='finite'):
        told.commanded(0.2, math.nan, 0.0)


def test_the_predicted_start_is_where_the_robot_is_when_the_command_acts():
    # The plant the controller models (dead time and lags): the first predicted pose of each
    # tick is the true pose input_delay later, to the sim's own discretization.
    cfg = MpcConfig(input_delay=DELAY, linear_time_constant=TAU, angular_time_constant=TAU)
    robot = UnicycleSim(SimParams(input_delay=DELAY, actuator_time_constant=TAU),
                        (0.0, 0.0, math.pi / 4.0))
    follower = PathFollower(cfg)
    follower.set_path(paths.figure_eight())
    lead = round(DELAY / cfg.dt)
    predicted, true = [], []
    for k in range(300):
        odom = robot.measure()
        cmd = follower.compute(odom.pose, twist=odom.twist, stamp=k * cfg.dt, now=k * cfg.dt)
        predicted.append(cmd.predicted[0])
        on_the_way = cmd.in_flight[-1].copy()
        on_the_way[2] = wrap_angle(on_the_way[2])
        np.testing.assert_allclose(on_the_way, cmd.predicted[0], atol=1e-12)
        assert cmd.predicted_twist.shape == (cfg.horizon + 1, 2)
        true.append(np.array(robot.state.pose))
        for _ in range(SUBSTEPS):
            robot.step(cmd.u, cfg.dt / SUBSTEPS)
    err = np.array(predicted[:-lead]) - np.array(true[lead:])
    assert np.abs(err[:, :2]).max() < 1e-3            # m (the sim's steps of 5 ms)
    # ... and without the prediction the start would be a tick's travel and more off.
    err_none = np.array(true[:-lead]) - np.array(true[lead:])
    assert np.abs(err_none[:, :2]).max() > 0.05


def side_by_side(name):
    """Cross-track after settling: ideal plant, unaware and aware controller, on ``name``."""
    plant = SimParams(input_delay=DELAY, actuator_time_constant=TAU)
    sc = make_scenario(name)
    aware = sc.config.replace(input_delay=DELAY, linear_time_constant=TAU,
                              angular_time_constant=TAU)
    runs = {'no delay, no lag': run_scenario(sc, sim=SimParams(), substeps=SUBSTEPS),
            'unaware': run_scenario(sc, sim=plant, substeps=SUBSTEPS),
            'aware': run_scenario(sc, config=aware, sim=plant, substeps=SUBSTEPS)}
    rows = {label: (*settled_cross_track(sc, r), r.goal_reached, r.commands, r.statuses)
            for label, r in runs.items()}
    print(f'\ncross-track after settling, dead time {DELAY} s, lag {TAU} s (v and w):')
    print('  ' + name + ': ' + ';  '.join(
        f'{label} {rms * 1e3:.3f} mm RMS, {top * 1e3:.2f} mm max'
        + ('' if goal else ' (goal not reached)')
        for label, (rms, top, goal, _, _) in rows.items()))
    return rows


# One path a test (not both in a module fixture): pytest-xdist runs the two on two workers.
@pytest.mark.parametrize('name', ['figure_eight', 'seed'])
def test_told_the_drive_train_it_tracks_within_twice_the_ideal(name):
    rows = side_by_side(name)
    ideal, unaware, aware = (rows[k] for k in ('no delay, no lag', 'unaware', 'aware'))
    assert aware[2] and ideal[2]                     # both reach the goal
    assert aware[0] <= 2.0 * ideal[0]
    # Unaware, the same controller does many times worse (today's figure).
    assert unaware[0] > 5.0 * aware[0]
    cfg = make_scenario(name).config
    commands, statuses = aware[3], aware[4]
    assert all(s in (Status.OK, Status.GOAL_REACHED) for s in statuses)
    steps = np.abs(np.diff(np.vstack([[0.0, 0.0], commands]), axis=0))
    assert np.all(steps[:, 0] <= cfg.max_linear_accel * cfg.dt + 1e-9)
    assert np.all(steps[:, 1] <= cfg.max_angular_accel * cfg.dt + 1e-9)


def test_told_values_20_percent_too_large_it_keeps_most_of_the_gain():
    """A dead time and lags told 20 % too large: far better than not told at all."""
    sc = make_scenario('figure_eight')
    plant = SimParams(input_delay=DELAY, actuator_time_constant=TAU)
    told = sc.config.replace(input_delay=1.2 * DELAY, linear_time_constant=1.2 * TAU,
                             angular_time_constant=1.2 * TAU)
    perturbed = run_scenario(sc, config=told, sim=plant, substeps=SUBSTEPS)
    unaware = run_scenario(sc, sim=plant, substeps=SUBSTEPS)
    assert perturbed.goal_reached
    # 2.8 mm against 161 mm RMS after settling (over DDS, where the node test once ran this
    # too: 2.34 mm against 17.6 mm).
    assert settled_cross_track(sc, perturbed)[0] <= 0.2 * settled_cross_track(sc, unaware)[0]
