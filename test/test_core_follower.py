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

"""PathFollower: statuses, the solver fallback, the last line of defence, configuration."""

import numpy as np
import pytest

from mpc_follower.core import LinearMpc, MpcConfig, MpcSolution, PathFollower, paths, Status


class ScriptedSolver:
    """A solver that fails, or answers garbage, when told to."""

    def __init__(self, cfg, script=None):
        self.inner = LinearMpc(cfg)
        self.script = list(script or [])
        self.resets = 0

    def reset(self):
        self.resets += 1
        self.inner.reset()

    def solve(self, problem):
        sol = self.inner.solve(problem)
        what = self.script.pop(0) if self.script else 'ok'
        if what == 'fail':
            return MpcSolution(ok=False, status='forced failure', u=sol.u, x=sol.x,
                               solve_time=0.0, iterations=0)
        if what in ('nan', 'huge'):
            bad = np.full_like(sol.u, np.nan if what == 'nan' else 1e9)
            return MpcSolution(ok=True, status='solved', u=bad, x=sol.x, solve_time=0.0,
                               iterations=1)
        return sol


def _follower(script=None, **changes):
    cfg = MpcConfig(**changes)
    f = PathFollower(cfg, solver=ScriptedSolver(cfg, script))
    f.set_path(paths.straight_line(length=10.0))
    return f


def test_no_path_and_invalid_poses_stop():
    f = PathFollower()
    cmd = f.compute([0.0, 0.0, 0.0])
    assert (cmd.v, cmd.w, cmd.status) == (0.0, 0.0, Status.NO_PATH)
    f.set_path(paths.straight_line())
    for pose in ([np.nan, 0, 0], [0, np.inf, 0], [0, 0, -np.inf], [1, 2], 'abc', None):
        cmd = f.compute(pose)
        assert (cmd.v, cmd.w, cmd.status) == (0.0, 0.0, Status.INVALID_POSE)
    assert f.compute([0.0, 0.0, 0.0]).status is Status.OK


def test_set_path_refuses_bad_paths_and_keeps_the_old_one():
    f = _follower()
    with pytest.raises(ValueError):
        f.set_path(np.array([[0.0, 0.0], [0.0, 0.0]]))
    assert f.compute([0.0, 0.0, 0.0]).status is Status.OK
    f.clear_path()
    assert f.compute([0.0, 0.0, 0.0]).status is Status.NO_PATH


def test_fallback_shifts_the_previous_plan_then_stops():
    f = _follower(script=['ok', 'ok', 'fail', 'fail', 'fail', 'fail', 'ok'],
                  max_fallback_steps=3)
    x = np.array([0.0, 0.05, 0.0])
    first = f.compute(x)
    second = f.compute(x)
    plan = second.predicted
    assert first.status is Status.OK and second.status is Status.OK and len(plan) > 0
    statuses = [f.compute(x).status for _ in range(4)]
    assert statuses == [Status.FALLBACK] * 3 + [Status.SOLVER_FAILED]
    failed = f.compute(x)
    assert failed.status is Status.OK


def test_fallback_commands_come_from_the_previous_plan():
    cfg = MpcConfig()
    solver = ScriptedSolver(cfg, ['ok', 'fail'])
    f = PathFollower(cfg, solver=solver)
    f.set_path(paths.straight_line(length=10.0))
    x = np.array([0.0, 0.05, 0.0])
    f.compute(x)
    plan = solver.inner._plan.copy()
    fb = f.compute(x)
    assert fb.status is Status.FALLBACK
    # The plan itself (the guard clips only within the QP's own tolerance).
    np.testing.assert_allclose([fb.v, fb.w], plan[1], atol=1e-4)


@pytest.mark.parametrize('what', ['nan', 'huge'])
def test_garbage_from_the_solver_never_reaches_the_command(what):
    cfg = MpcConfig()
    f = _follower(script=['ok', what, what])
    x = np.array([0.0, 0.1, 0.0])
    prev = f.compute(x)
    for _ in range(2):
        cmd = f.compute(x)
        assert np.isfinite(cmd.v) and np.isfinite(cmd.w)
        assert cfg.v_lower <= cmd.v <= cfg.max_linear_vel
        assert abs(cmd.w) <= cfg.max_angular_vel
        assert abs(cmd.v - prev.v) <= cfg.max_linear_accel * cfg.dt + 1e-12
        prev = cmd


def test_goal_reached_stops_and_stays_stopped_until_a_new_path():
    f = PathFollower(MpcConfig(xy_goal_tolerance=0.05))
    f.set_path(paths.straight_line(length=1.0))
    cmd = f.compute([1.0, 0.0, 0.0])
    assert cmd.status is Status.GOAL_REACHED and (cmd.v, cmd.w) == (0.0, 0.0)
    assert f.compute([0.5, 0.0, 0.0]).status is Status.GOAL_REACHED
    f.set_path(paths.straight_line(length=2.0))
    assert f.compute([1.0, 0.0, 0.0]).status is Status.OK


def test_closed_path_start_is_not_the_goal():
    f = PathFollower()
    f.set_path(paths.circle())
    assert f.compute([0.0, 0.0, 0.0]).status is Status.OK


def test_update_config_applies_and_keeps_progress():
    f = _follower()
    x = np.array([2.0, 0.0, 0.0])
    for _ in range(30):
        cmd = f.compute(x)
    assert cmd.v == pytest.approx(0.5, abs=0.02)
    f.update_config(f.config.replace(desired_linear_vel=0.2, horizon=12))
    assert f.config.horizon == 12
    for _ in range(30):
        cmd = f.compute(x)
    assert cmd.progress == pytest.approx(2.0, abs=0.01)
    assert cmd.v == pytest.approx(0.2, abs=0.02)
    assert len(cmd.predicted) == 13


def test_command_reports_what_the_controller_saw():
    f = _follower()
    cmd = f.compute([3.0, 0.2, 0.0])
    assert cmd.cross_track_error == pytest.approx(0.2)
    assert cmd.progress == pytest.approx(3.0)
    assert cmd.path_length == pytest.approx(10.0)
    assert cmd.predicted.shape == (21, 3) and cmd.reference.shape == (21, 3)
    assert cmd.solve_time > 0 and cmd.iterations > 0


def test_last_command_anchors_the_acceleration_bound():
    cfg = MpcConfig()
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=10.0))
    x = np.array([1.0, 0.0, 0.0])
    for _ in range(40):
        cruising = f.compute(x)
    assert cruising.v == pytest.approx(0.5, abs=0.01)
    # The robot was stopped by someone else (stale odometry): start again from zero.
    resumed = f.compute(x, last_command=(0.0, 0.0))
    assert 0.0 < resumed.v <= cfg.max_linear_accel * cfg.dt + 1e-9
    # Garbage is ignored: the bound then starts from the follower's own last answer.
    again = f.compute(x, last_command=(np.nan, 0.0))
    assert again.v <= resumed.v + cfg.max_linear_accel * cfg.dt + 1e-9


def test_reference_speeds_up_from_rest_and_from_an_outside_stop():
    cfg = MpcConfig(desired_linear_vel=0.5, max_linear_accel=1.0)
    f = PathFollower(cfg)
    f.set_path(paths.straight_line(length=10.0))
    a_dt2 = 0.8 * cfg.max_linear_accel * cfg.dt ** 2      # planning share, per step squared
    k = np.arange(1, cfg.horizon + 1)
    first = f.compute([1.0, 0.0, 0.0])
    # From rest, the reference is one the robot can drive: step k covers at most a (k+1) dt^2.
    assert np.all(np.diff(first.reference[:, 0]) <= a_dt2 * k + 1e-12)
    x = np.array([1.0, 0.0, 0.0])
    for _ in range(40):
        cruising = f.compute(x)
        x = x + [cruising.v * cfg.dt, 0.0, 0.0]
    np.testing.assert_allclose(np.diff(cruising.reference[:, 0]), 0.5 * cfg.dt, rtol=1e-9)
    resumed = f.compute(x, last_command=(0.0, 0.0))
    assert np.all(np.diff(resumed.reference[:, 0]) <= a_dt2 * k + 1e-12)


def test_passing_back_its_own_commands_changes_nothing():
    # A node hands the follower what it last published; when that is the follower's own
    # answer, the run is the same as without it (the reference speed is not held back).
    from mpc_follower.core.model import exact_step
    cfg = MpcConfig(max_angular_vel=1.0)
    runs = []
    for pass_back in (False, True):
        f = PathFollower(cfg)
        f.set_path(paths.square())
        x, last, cmds = np.zeros(3), None, []
        for _ in range(400):
            cmd = f.compute(x, last_command=last if pass_back else None)
            last = (cmd.v, cmd.w)
            cmds.append(last)
            x = exact_step(x, cmd.u, cfg.dt)
        runs.append(np.array(cmds))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_toggling_reversing_mid_path_keeps_following():
    from mpc_follower.core.model import exact_step
    cfg = MpcConfig(allow_reversing=True)
    f = PathFollower(cfg)
    f.set_path(paths.cusp_path())
    x = np.array([0.0, 0.0, 0.0])
    for _ in range(2000):                     # drive until it reverses: past the cusp
        cmd = f.compute(x)
        x = exact_step(x, cmd.u, cfg.dt)
        if cmd.v < -0.05:
            break
    assert cmd.v < -0.05
    for changes in ({'allow_reversing': False}, {'allow_reversing': True}):
        f.update_config(f.config.replace(**changes))
        cmd = f.compute(x)
        assert np.isfinite(cmd.v) and cmd.status in (Status.OK, Status.FALLBACK)
