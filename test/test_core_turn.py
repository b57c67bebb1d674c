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
Turning in place to the path first, the lag-aware final turn, and a smooth start (issue 16 §2).

use_rotate_to_heading, rotate_to_heading_min_angle and rotate_to_heading_angular_vel (RPP's
names), the final turn that stops commanding early by the turn the lag still has in it, and
path_approach_time / reference_speed_ratio on the seed scenario's start; all in-process, on
sim time.
"""

import math
import sys

import numpy as np
import pytest

from mpc_follower.core import MpcConfig, PathFollower, paths, Phase, Status
from mpc_follower.core.closed_loop import run_closed_loop, run_scenario
from mpc_follower.core.config import LEGACY_0_3
from mpc_follower.core.model import exact_step, wrap_angle
from mpc_follower.core.phases import PhaseMachine, Situation
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams

SEED = make_scenario('seed')
ROTATE = {'use_rotate_to_heading': True}
# The seed's controller as in 0.3.0: no turn in place, no smooth start (config.LEGACY_0_3).
SEED_0_3 = SEED.config.replace(**LEGACY_0_3)


def _phases(cfg, path, start, ticks):
    """Return the follower's commands, phases and poses over ``ticks`` on the ideal plant."""
    f = PathFollower(cfg)
    f.set_path(path)
    x = np.asarray(start, dtype=float)
    cmds, phases, poses = [], [], [x]
    for _ in range(ticks):
        cmd = f.compute(x)
        x = exact_step(x, cmd.u, cfg.dt)
        cmds.append(cmd)
        phases.append(cmd.phase)
        poses.append(x)
    return cmds, phases, np.array(poses)


def test_the_seed_start_45_degrees_off_turns_in_place_first_deliberately():
    # The seed starts at (0, 0.25, pi/2) on y = sin(x): 45 degrees (0.78540 rad) off the
    # path's first pose, just above RPP's default threshold 0.785. The error is taken at the
    # robot's nearest point (x = 0.12, heading 0.78): 0.789 rad, above it too, deliberately:
    # it turns in place first.
    xs = np.linspace(0.0, 0.5, 50001)
    nearest = xs[np.argmin(xs ** 2 + (np.sin(xs) - 0.25) ** 2)]
    heading = math.atan(math.cos(nearest))
    error = math.pi / 2 - heading
    assert 0.785 < error < 0.795
    assert math.pi / 2 - math.pi / 4 > MpcConfig().rotate_to_heading_min_angle
    cfg = SEED_0_3.replace(**ROTATE)
    cmds, phases, poses = _phases(cfg, SEED.path, SEED.start, 200)
    turning = [k for k, p in enumerate(phases) if p is Phase.ROTATE_TO_PATH]
    assert turning == list(range(len(turning))) and len(turning) > 10
    assert all(cmds[k].v == 0.0 and cmds[k].w < 0.0 for k in turning)
    assert all(cmds[k].status is Status.OK for k in turning)
    # It hands over to the MPC within 0.1 rad of the path's heading and never turns in place
    # again on this path.
    assert abs(float(wrap_angle(poses[len(turning), 2] - heading))) <= 0.1
    assert phases[len(turning)] is Phase.TRACKING
    assert Phase.ROTATE_TO_PATH not in phases[len(turning):]
    # A threshold just above the error: the MPC turns while it drives from the first tick.
    above = cfg.replace(rotate_to_heading_min_angle=0.80)
    assert _phases(above, SEED.path, SEED.start, 5)[1] == [Phase.TRACKING] * 5
    # Off: never. On by default: the seed scenario turns first.
    assert Phase.ROTATE_TO_PATH not in _phases(SEED_0_3, SEED.path, SEED.start, 100)[1]
    assert SEED.config.use_rotate_to_heading
    assert _phases(SEED.config, SEED.path, SEED.start, 1)[1] == [Phase.ROTATE_TO_PATH]


def test_the_phase_machine_turns_to_the_path_once_per_path():
    m = PhaseMachine(MpcConfig(**ROTATE))
    # A stop first (blocked) does not use up the start.
    assert m.step(Situation(blocked=True, path_heading_error=2.0)).status is Status.BLOCKED
    d = m.step(Situation(path_heading_error=2.0))
    assert (d.phase, d.status) == (Phase.ROTATE_TO_PATH, Status.OK)
    assert m.step(Situation(path_heading_error=0.5)).phase is Phase.ROTATE_TO_PATH
    assert m.step(Situation(path_heading_error=0.05)).phase is Phase.TRACKING
    # Handed over: a large error later is the MPC's (a cut-in to the path), until a new path.
    assert m.step(Situation(path_heading_error=2.0)).phase is Phase.TRACKING
    m.reset()
    assert m.step(Situation(path_heading_error=-2.0)).phase is Phase.ROTATE_TO_PATH
    # Not within the goal's tolerance, not below the threshold, not when not asked (None).
    for s in (Situation(near_end=True, to_goal=0.01, path_heading_error=2.0),
              Situation(path_heading_error=0.7), Situation()):
        m.reset()
        assert m.step(s).phase in (Phase.APPROACH, Phase.TRACKING)


def test_the_turn_in_place_is_bounded_by_rotate_to_heading_angular_vel():
    cfg = MpcConfig(**ROTATE, rotate_to_heading_angular_vel=0.6)
    cmds, phases, _ = _phases(cfg, paths.straight_line(), (0.0, 0.0, 2.0), 200)
    turning = [c for c, p in zip(cmds, phases) if p is Phase.ROTATE_TO_PATH]
    assert turning and max(abs(c.w) for c in turning) == pytest.approx(0.6)
    steps = np.diff([0.0] + [c.w for c in turning])
    assert np.all(np.abs(steps) <= cfg.max_angular_accel * cfg.dt + 1e-9)


def test_a_far_start_facing_backwards_turns_in_place_then_converges():
    # 2.5 m off a straight line, facing against it: it turns in place by pi to the path's
    # heading (standing: v = 0), then the MPC drives it onto the path.
    sc = make_scenario('far_start')
    cfg = sc.config.replace(**ROTATE)
    result = run_scenario(sc, config=cfg)
    cmds, phases, poses = _phases(cfg, sc.path, sc.start, 60)
    turning = [k for k, p in enumerate(phases) if p is Phase.ROTATE_TO_PATH]
    assert turning == list(range(len(turning)))
    assert all(cmds[k].v == 0.0 for k in turning)
    assert np.allclose(poses[:len(turning) + 1, :2], [sc.start[:2]])
    assert abs(float(wrap_angle(poses[len(turning), 2]))) <= 0.1
    # Converged (< 5 cm for good) within 4 s of the 3.6 s without the turn in place.
    m = result.metrics
    assert m.convergence_time is not None and m.convergence_time <= 3.6 + 4.0
    assert result.goal_reached


def test_with_reversing_a_section_driven_backwards_is_turned_to_back_first():
    # allow_reversing with use_rotate_to_heading (RPP refuses the pair): a path along +x whose
    # poses face -x is driven backwards, so a robot facing +x turns round to face -x first.
    x = np.linspace(0.0, 3.0, 61)
    path = np.column_stack([x, np.zeros_like(x), np.full_like(x, math.pi)])
    cfg = MpcConfig(allow_reversing=True, **ROTATE)
    cmds, phases, poses = _phases(cfg, path, (0.0, 0.0, 0.0), 120)
    n = phases.index(Phase.TRACKING)
    assert n > 10 and set(phases[:n]) == {Phase.ROTATE_TO_PATH}
    assert abs(float(wrap_angle(poses[n, 2] - math.pi))) <= 0.1
    assert min(c.v for c in cmds[n:]) < -0.1 and max(c.v for c in cmds) <= 1e-9
    # Facing -x already: no turn, backwards at once.
    assert _phases(cfg, path, (0.0, 0.0, math.pi), 3)[1] == [Phase.TRACKING] * 3


def _final_turn():
    """
    Run a 2 m row ending 90 deg left, on a base with 0.4 s dead time and 0.4 s lags, told.

    Before the turn allowed for the lag (main at 7f7cfd1) this overshot by 16 deg.
    """
    plant = SimParams(input_delay=0.4, linear_time_constant=0.4, angular_time_constant=0.4)
    cfg = MpcConfig(xy_goal_tolerance=0.1, input_delay=0.4, linear_time_constant=0.4,
                    angular_time_constant=0.4)
    result = run_closed_loop(cfg, paths.straight_line(length=2.0), (0.0, 0.0, 0.0), 40.0,
                             sim=plant, substeps=5, goal_yaw=math.pi / 2,
                             stop_at_goal=False)
    turn = np.array([s is Status.ROTATING_TO_GOAL for s in result.statuses])
    assert turn.any()
    first = int(np.argmax(turn))
    yaw = np.unwrap(result.states[first:, 2])
    return result, first, float(np.max(yaw) - math.pi / 2)


def test_the_final_turn_lands_on_the_goal_heading_with_the_lag_told():
    result, first, overshoot = _final_turn()
    assert result.goal_reached
    assert math.degrees(overshoot) <= 0.1
    # The final turn started once the robot had stopped on the path (no turning while moving).
    assert abs(result.commands[first - 1, 0]) <= 0.05


#: Drive trains the stop must land through (plant, then the controller told it): 0.4 s dead
#: time and 0.4 s lags; RPP's legged robot without its noise (0.3 s + 0.3 s, angular gain 0.8,
#: deadbands 0.05 m/s and 0.1 rad/s) at 0.5 m/s.
_LAGGED = {'input_delay': 0.4, 'linear_time_constant': 0.4, 'angular_time_constant': 0.4}
_LEGGED = {'linear_delay': 0.3, 'angular_delay': 0.3, 'linear_time_constant': 0.3,
           'angular_time_constant': 0.3, 'angular_gain': 0.8, 'linear_deadband': 0.05,
           'angular_deadband': 0.1}


@pytest.mark.parametrize('drive, speed', [(_LAGGED, None), (_LEGGED, 0.5)],
                         ids=['0.4s+0.4s', 'legged'])
def test_the_stop_lands_on_the_goal_through_the_dead_time_and_the_lag(drive, speed):
    """
    The robot comes to rest on the path's end, not past it, the drive train told.

    Before the stop allowed for the lag's coast (main at 9c73a31) it came to rest 48 mm past
    the goal at 0.4 s + 0.4 s and 22 mm past it on the legged robot (the final turn then
    turned there).
    """
    plant = SimParams(max_angular_vel=2.5, **drive)
    cfg = MpcConfig(**drive) if speed is None else MpcConfig(
        desired_linear_vel=speed, max_angular_vel=2.5, max_angular_accel=3.2, **drive)
    length = 3.0
    result = run_closed_loop(cfg, paths.straight_line(length=length), (0.0, 0.0, 0.0), 40.0,
                             sim=plant, substeps=5, goal_yaw=math.pi / 2,
                             stop_at_goal=False)
    assert result.goal_reached
    along = result.states[:, 0] - length
    turn = np.array([s is Status.ROTATING_TO_GOAL for s in result.statuses])
    first = int(np.argmax(turn))
    assert turn.any() and first > 0
    # Never past the goal by more than 2 mm, at rest within 1 cm of it when the turn starts,
    # and within 5 mm at the end.
    assert float(np.max(along)) <= 0.002
    assert abs(float(along[first])) <= 0.01
    assert math.hypot(float(along[-1]), float(result.states[-1, 1])) <= 0.005


def _start_figures(cfg):
    """Return the seed start's largest v and, once v first passed half the desired, its least."""
    result = run_scenario(SEED, config=cfg)
    v = result.commands[:int(SEED.settle_time / cfg.dt), 0]
    first = int(np.argmax(v > 0.5 * cfg.desired_linear_vel))
    return result, float(v.max()), float(v[first:].min())


def test_the_seed_start_is_smooth_with_path_approach_time_and_reference_speed_ratio():
    vd = SEED.config.desired_linear_vel
    cfg = SEED_0_3.replace(path_approach_time=1.0, reference_speed_ratio=1.5)
    assert (SEED.config.path_approach_time, SEED.config.reference_speed_ratio) == (1.0, 1.5)
    for cfg in (cfg, SEED.config):
        result, top, least = _start_figures(cfg)
        # No spike above 1.5x the desired speed, no stop and creep once moving.
        assert top <= 1.5 * vd + 1e-9
        assert least >= 0.5 * vd
        assert result.goal_reached and result.metrics.convergence_time <= 10.0
    # Without them: 2.2x the desired speed, then down to 0.2x (the dead stop at 3.7 s).
    _, top, least = _start_figures(SEED_0_3)
    assert top > 2.0 * vd and least < 0.25 * vd


def test_reference_speed_ratio_below_one_is_refused():
    with pytest.raises(ValueError, match='reference_speed_ratio'):
        MpcConfig(reference_speed_ratio=0.5)
    assert MpcConfig(reference_speed_ratio=1.0).reference_speed_ratio == 1.0


def rpp_swath() -> None:
    """Print the swath of RPP's latency benchmark: RMS, first 5 s RMS, final-turn overshoot."""
    from mpc_follower.core.latency_benchmark import LEGGED, run, scenarios
    from mpc_follower.tools.rpp_benchmark import (FollowerController, OVERSHOOT_PLANT,
                                                  project_config, rpp)
    from mpc_follower.tools.rpp_baseline import COMP_TIGHT

    swath = {s.name: s for s in scenarios()}['swath']
    runs = [('RPP comp_L0.3', LEGGED, rpp(LEGGED, COMP_TIGHT))]
    for plant in (LEGGED, OVERSHOOT_PLANT):
        for label, changes in (('told', {}), ('told, turning in place first', ROTATE)):
            cfg = project_config(plant).replace(**changes)
            runs.append((label, plant, FollowerController(cfg, label)))
    for label, plant, controller in runs:
        r = run(swath, plant, controller)
        trace = r.trace
        first = trace[:, 0] <= trace[0, 0] + 5.0
        rms5 = math.sqrt(float(np.mean(trace[first, 8] ** 2)))
        print(f'swath {plant.name:14s} {label:30s} finished {r.success}, RMS '
              f'{r.rms_cte * 100:.2f} cm, first 5 s {rms5 * 100:.2f} cm, final-turn overshoot '
              f'{math.degrees(r.goal_overshoot):.2f} deg, {r.final_xy_error * 100:.1f} cm from '
              'the goal')


def main() -> None:
    """Print the figures of docs/method.md: the seed's start, the far start, the figure-eight."""
    if '--rpp' in sys.argv[1:]:
        rpp_swath()
        return
    rows = [('seed', {}), ('seed', {'reference_speed_ratio': 1.5}),
            ('seed', {'path_approach_time': 1.0}),
            ('seed', {'path_approach_time': 1.0, 'reference_speed_ratio': 1.5}),
            ('seed', ROTATE), ('far_start', {}), ('far_start', ROTATE),
            ('far_start', {'path_approach_time': 1.0, 'reference_speed_ratio': 1.5}),
            ('far_start', {**ROTATE, 'path_approach_time': 1.0, 'reference_speed_ratio': 1.5}),
            ('figure_eight', {}),
            ('figure_eight', {'path_approach_time': 1.0, 'reference_speed_ratio': 1.5})]
    for name, changes in rows:
        sc = make_scenario(name)
        cfg = sc.config.replace(**changes)
        result = run_scenario(sc, config=cfg)
        vd = cfg.desired_linear_vel
        v = result.commands[:int(sc.settle_time / cfg.dt), 0]
        first = int(np.argmax(v > 0.5 * vd))
        least = first + int(np.argmin(v[first:]))
        m = result.metrics
        print(f'{name:12s} {str(changes):75s} v max {v.max() / vd:.2f}x, least once moving '
              f'{v[least] / vd:.2f}x at {least * cfg.dt:.2f} s, converged after '
              f'{m.convergence_time:.2f} s, RMS converged {m.cross_track_rms_converged * 1e3:.3f}'
              f' mm, after {sc.settle_time:g} s '
              f'{result.cross_track_rms_after(sc.settle_time) * 1e3:.3f} mm')


if __name__ == '__main__':
    main()


@pytest.mark.parametrize('lag', [0.3, 0.4])
def test_the_re_approach_lands_on_the_goal_through_the_dead_time_and_the_lag(lag):
    """
    From 0.6 m past the goal, facing away, it turns and drives back once, and stops on it.

    Before the re-approach allowed for the lag (main at 9c73a31) it drove back 8 to 13 cm
    past the goal, four times over, and took 11.5 to 12.4 s.
    """
    drive = {'input_delay': lag, 'linear_time_constant': lag, 'angular_time_constant': lag}
    length = 2.0
    result = run_closed_loop(MpcConfig(**drive), paths.straight_line(length=length),
                             (length + 0.6, 0.0, 0.0), 20.0, sim=SimParams(**drive),
                             substeps=5)
    assert result.goal_reached
    assert Status.RE_APPROACHING in result.statuses
    along = result.states[:, 0] - length
    assert float(np.min(along)) >= -0.005
    assert math.hypot(float(along[-1]), float(result.states[-1, 1])) <= 0.005
    driving = (result.commands[:, 0] > 0.01).astype(int)
    assert int(np.sum(np.diff(driving) == 1)) <= 2
    assert len(result.statuses) * MpcConfig().dt <= 8.0
