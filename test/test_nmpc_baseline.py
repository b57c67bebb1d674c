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

"""Correctness of the CasADi/IPOPT NMPC baseline (no timing: benchmarks are not tests)."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from mpc_follower.core import PathFollower, paths, Status
from mpc_follower.core.closed_loop import run_closed_loop, run_scenario
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.mpc import LinearMpc, MpcProblem
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.tools.nmpc_baseline import CasadiNmpc


def straight_problem(cfg, x0, speed, heading=0.0, u_prev=(0.0, 0.0), start=(0.0, 0.0)):
    """Build a problem whose reference runs along a straight line from ``start`` at ``speed``."""
    n, dt = cfg.horizon, cfg.dt
    s = speed * dt * np.arange(n + 1)
    x_ref = np.column_stack([start[0] + s * math.cos(heading), start[1] + s * math.sin(heading),
                             np.full(n + 1, heading)])
    u_ref = np.tile([speed, 0.0], (n, 1))
    return MpcProblem(x0=np.asarray(x0, dtype=float), x_ref=x_ref, u_ref=u_ref,
                      u_prev=np.asarray(u_prev, dtype=float))


def rk4(x, u, dt):
    """Integrate the unicycle over dt with RK4 (written here independently of the module)."""
    def f(s):
        return np.array([u[0] * np.cos(s[2]), u[0] * np.sin(s[2]), u[1]])
    a = f(x)
    b = f(x + dt / 2 * a)
    c = f(x + dt / 2 * b)
    d = f(x + dt * c)
    return x + dt / 6 * (a + 2 * b + 2 * c + d)


def contract_cost(cfg, problem, u):
    """Evaluate the contract's cost of inputs u (N, 2) under RK4 from x0."""
    q = np.array(cfg.state_weights)
    r = np.array(cfg.input_weights)
    x = np.asarray(problem.x0, dtype=float)
    total = 0.0
    for k in range(cfg.horizon):
        x = rk4(x, u[k], cfg.dt)
        e = x - problem.x_ref[k + 1]
        w = q * (cfg.terminal_weight if k == cfg.horizon - 1 else 1.0)
        du = u[k] - problem.u_ref[k]
        total += float(w @ (e * e) + r @ (du * du))
    return total


def check_bounds(cfg, problem, u, tol=1e-6):
    """Assert every contract constraint on the planned inputs u (N, 2)."""
    assert np.all(u[:, 0] >= cfg.v_lower - tol)
    assert np.all(u[:, 0] <= cfg.max_linear_vel + tol)
    assert np.all(np.abs(u[:, 1]) <= cfg.max_angular_vel + tol)
    steps = np.diff(np.vstack([problem.u_prev, u]), axis=0)
    assert np.all(np.abs(steps[:, 0]) <= cfg.max_linear_accel * cfg.dt + tol)
    assert np.all(np.abs(steps[:, 1]) <= cfg.max_angular_accel * cfg.dt + tol)
    if cfg.max_wheel_speed > 0.0:
        wheel = np.abs(u[:, 0]) + np.abs(u[:, 1]) * cfg.wheel_separation / 2
        assert np.all(wheel <= cfg.max_wheel_speed + tol)


def test_zero_cost_optimum_is_the_reference():
    cfg = MpcConfig(horizon=10)
    problem = straight_problem(cfg, x0=(0.0, 0.0, 0.0), speed=0.5, u_prev=(0.5, 0.0))
    sol = CasadiNmpc(cfg).solve(problem)
    assert sol.ok, sol.status
    np.testing.assert_allclose(sol.u, problem.u_ref, atol=1e-5)
    np.testing.assert_allclose(sol.x, problem.x_ref, atol=1e-5)


def test_unreachable_speed_gives_the_acceleration_limited_ramp():
    # The reference runs away at 2 m/s; every v_k wants to be as large as allowed, so the
    # optimum is v_k = min(max_linear_vel, (k + 1) * max_linear_accel * dt) from rest.
    cfg = MpcConfig(horizon=20, max_linear_vel=0.8, desired_linear_vel=0.5,
                    max_linear_accel=1.0)
    problem = straight_problem(cfg, x0=(0.0, 0.0, 0.0), speed=2.0, u_prev=(0.0, 0.0))
    sol = CasadiNmpc(cfg).solve(problem)
    assert sol.ok, sol.status
    k = np.arange(cfg.horizon)
    expected = np.minimum(cfg.max_linear_vel, (k + 1) * cfg.max_linear_accel * cfg.dt)
    np.testing.assert_allclose(sol.u[:, 0], expected, atol=1e-5)
    np.testing.assert_allclose(sol.u[:, 1], 0.0, atol=1e-6)


@pytest.mark.filterwarnings('ignore:delta_grad == 0.0')
def test_matches_an_independent_solver_on_a_nonlinear_problem():
    # Offset laterally and turned: heading and position errors interact through sin/cos.
    cfg = MpcConfig(horizon=6, controller_frequency=10.0, max_angular_vel=1.0,
                    max_angular_accel=3.0, state_weights=(10.0, 10.0, 1.0),
                    input_weights=(0.1, 0.1), terminal_weight=3.0)
    problem = straight_problem(cfg, x0=(0.0, 0.3, 0.6), speed=0.5, u_prev=(0.3, 0.2))
    sol = CasadiNmpc(cfg).solve(problem)
    assert sol.ok, sol.status

    n, dt = cfg.horizon, cfg.dt
    # Acceleration rows: D u - (u_prev at k = 0) within +- a dt, u flattened as [v0, w0, ...].
    d = np.eye(2 * n) - np.eye(2 * n, k=-2)
    offset = np.zeros(2 * n)
    offset[:2] = problem.u_prev
    limit = np.tile([cfg.max_linear_accel * dt, cfg.max_angular_accel * dt], n)
    bounds = [(cfg.v_lower, cfg.max_linear_vel), (-cfg.max_angular_vel, cfg.max_angular_vel)]
    ref = minimize(lambda z: contract_cost(cfg, problem, z.reshape(n, 2)),
                   np.tile(problem.u_prev, n), method='trust-constr',
                   bounds=bounds * n,
                   constraints=[LinearConstraint(d, offset - limit, offset + limit)],
                   options={'gtol': 1e-10, 'xtol': 1e-12, 'maxiter': 5000})
    u_ref_opt = ref.x.reshape(n, 2)
    # IPOPT stops a barrier's width inside active bounds: equal cost up to its tolerance.
    assert contract_cost(cfg, problem, sol.u) <= contract_cost(cfg, problem, u_ref_opt) * (
        1.0 + 1e-6)
    np.testing.assert_allclose(sol.u, u_ref_opt, atol=2e-3)
    # The prediction is the RK4 rollout of the plan, starting at x0.
    x = problem.x0.copy()
    np.testing.assert_allclose(sol.x[0], x)
    for k in range(n):
        x = rk4(x, sol.u[k], dt)
        np.testing.assert_allclose(sol.x[k + 1], x, atol=1e-7)


@pytest.mark.parametrize('reversing,wheel', [(False, 0.0), (True, 0.0), (False, 0.6)])
def test_plans_satisfy_every_bound_on_random_problems(reversing, wheel):
    cfg = MpcConfig(horizon=12, max_linear_vel=0.8, desired_linear_vel=0.5,
                    max_angular_vel=1.5, max_linear_accel=0.8, max_angular_accel=3.0,
                    allow_reversing=reversing, max_wheel_speed=wheel, wheel_separation=0.4)
    nmpc = CasadiNmpc(cfg)
    rng = np.random.default_rng(7)
    active = 0
    for _ in range(15):
        x0 = np.array([rng.normal(0, 0.5), rng.normal(0, 0.5), rng.uniform(-np.pi, np.pi)])
        heading = rng.uniform(-np.pi, np.pi)
        u_prev = np.array([rng.uniform(cfg.v_lower, 0.8), rng.uniform(-1, 1)])
        if wheel > 0.0:  # a feasible last command (else the problem is infeasible)
            u_prev *= min(1.0, wheel / (abs(u_prev[0]) + abs(u_prev[1]) * 0.2))
        problem = straight_problem(cfg, x0=x0, speed=rng.uniform(0.1, 1.5), heading=heading,
                                   u_prev=u_prev)
        # Align the reference yaw to x0's as the contract says.
        x_ref = problem.x_ref.copy()
        x_ref[:, 2] += 2 * np.pi * np.round((x0[2] - heading) / (2 * np.pi))
        problem = MpcProblem(x0=x0, x_ref=x_ref, u_ref=problem.u_ref, u_prev=problem.u_prev)
        nmpc.reset()
        sol = nmpc.solve(problem)
        assert sol.ok, sol.status
        assert sol.u.shape == (cfg.horizon, 2) and sol.x.shape == (cfg.horizon + 1, 3)
        check_bounds(cfg, problem, sol.u)
        active += np.any(np.abs(sol.u[:, 1]) > cfg.max_angular_vel - 1e-4)
    # The random problems are hard enough that some plans ride the bounds.
    assert active > 0


def test_warm_start_across_the_yaw_wrap_gives_the_cold_solution():
    # Driving along -x (yaw = pi): x0's yaw wraps from +pi to -pi between two ticks.
    cfg = MpcConfig(horizon=15)
    nmpc, fresh = CasadiNmpc(cfg), CasadiNmpc(cfg)
    # Turning left (w >= 0.5 - max_angular_accel * dt > 0) from just below yaw = pi.
    first = straight_problem(cfg, x0=(0.0, 0.05, np.pi - 0.005), speed=0.5, heading=np.pi,
                             u_prev=(0.5, 0.5))
    sol = nmpc.solve(first)
    assert sol.ok, sol.status
    x1 = rk4(first.x0, sol.u[0], cfg.dt)
    x1[2] = x1[2] - 2 * np.pi if x1[2] > np.pi else x1[2]
    second = straight_problem(cfg, x0=x1, speed=0.5, heading=-np.pi, u_prev=sol.u[0],
                              start=(x1[0], 0.0))
    if x1[2] > 0:  # the step did not cross the wrap: keep the test about the wrap
        pytest.fail(f'expected the yaw to wrap, got {x1[2]}')
    warm = nmpc.solve(second)
    cold = fresh.solve(second)
    assert warm.ok and cold.ok
    # The shifted plan, moved by -2 pi with x0, is a good start (a guess 2 pi off is not).
    assert warm.iterations <= cold.iterations
    np.testing.assert_allclose(warm.u, cold.u, atol=1e-4)
    np.testing.assert_allclose(warm.x[:, 2], cold.x[:, 2], atol=1e-4)


def test_reset_forgets_the_warm_start():
    cfg = MpcConfig(horizon=10)
    nmpc = CasadiNmpc(cfg)
    problem = straight_problem(cfg, x0=(0.0, 0.2, 0.1), speed=0.5, u_prev=(0.2, 0.0))
    first = nmpc.solve(problem)
    nmpc.solve(straight_problem(cfg, x0=(0.3, -0.4, -1.0), speed=0.3))
    nmpc.reset()
    again = nmpc.solve(problem)
    assert again.ok
    np.testing.assert_allclose(again.u, first.u, atol=1e-8)
    assert again.iterations == first.iterations


@pytest.mark.parametrize('bad', ['x0', 'x_ref', 'u_ref', 'u_prev'])
def test_non_finite_problem_fails_with_finite_arrays(bad):
    cfg = MpcConfig(horizon=8)
    nmpc = CasadiNmpc(cfg)
    good = straight_problem(cfg, x0=(0.0, 0.1, 0.0), speed=0.5)
    assert nmpc.solve(good).ok
    fields = {'x0': good.x0, 'x_ref': good.x_ref, 'u_ref': good.u_ref, 'u_prev': good.u_prev}
    arr = fields[bad].copy()
    arr.flat[0] = np.nan if bad != 'u_ref' else np.inf
    fields[bad] = arr
    sol = nmpc.solve(MpcProblem(**fields))
    assert not sol.ok
    assert np.isfinite(sol.u).all() and np.isfinite(sol.x).all()
    assert np.isfinite(sol.solve_time)
    # The bad tick did not poison the solver.
    after = nmpc.solve(good)
    assert after.ok and np.isfinite(after.u).all()


def test_far_and_extreme_problems_stay_finite():
    cfg = MpcConfig(horizon=10)
    nmpc = CasadiNmpc(cfg)
    for x0, speed in [((1e3, -1e3, 3.0), 1.0), ((0.0, 50.0, -3.1), 0.01),
                      ((1e-9, 0.0, 0.0), 0.0)]:
        sol = nmpc.solve(straight_problem(cfg, x0=x0, speed=speed))
        assert np.isfinite(sol.u).all() and np.isfinite(sol.x).all()
        check_bounds(cfg, straight_problem(cfg, x0=x0, speed=speed), sol.u)


def test_shape_mismatch_is_a_value_error():
    nmpc = CasadiNmpc(MpcConfig(horizon=8))
    problem = straight_problem(MpcConfig(horizon=9), x0=(0.0, 0.0, 0.0), speed=0.5)
    with pytest.raises(ValueError, match='x_ref'):
        nmpc.solve(problem)


def test_linear_mpc_and_nmpc_agree_on_a_near_linear_problem():
    # On the path, 1 cm off and 0.03 rad turned: the linearization is almost exact and Euler
    # and RK4 nearly agree on a straight line, so both solvers find nearly the same plan.
    cfg = MpcConfig(horizon=20)
    for x0 in [(0.0, 0.01, 0.0), (0.0, 0.0, 0.03)]:
        problem = straight_problem(cfg, x0=x0, speed=0.5, u_prev=(0.5, 0.0))
        lin = LinearMpc(cfg).solve(problem)
        nl = CasadiNmpc(cfg).solve(problem)
        assert lin.ok and nl.ok
        # Both steer back, by about 0.1 rad/s, within 5 % of each other; v within 5 mm/s
        # (the NMPC slows down a little while turning, a second-order effect).
        assert nl.u[0, 1] < -0.05
        assert abs(lin.u[0, 1] - nl.u[0, 1]) <= 0.05 * abs(nl.u[0, 1])
        assert abs(lin.u[0, 0] - nl.u[0, 0]) <= 5e-3
        np.testing.assert_allclose(lin.u[:, 1], nl.u[:, 1], atol=5e-3)
        np.testing.assert_allclose(lin.x, nl.x, atol=1e-3)


def test_path_follower_with_the_nmpc_tracks_a_straight_line():
    cfg = MpcConfig(horizon=15)
    path = paths.straight_line(length=4.0, heading=0.4)
    start = (0.0, 0.3, 0.8)   # 0.3 m left of the line, turned 0.4 rad away from it
    res = run_closed_loop(cfg, path, start, duration=20.0, solver=CasadiNmpc(cfg))
    assert res.goal_reached
    assert set(res.statuses[:-1]) == {Status.OK}
    errors = np.abs(tracking_errors(res.states, path).cross_track)
    settled = res.t >= 3.0
    assert errors[0] > 0.25
    assert np.max(errors[settled]) < 5e-3
    lo = np.array([cfg.v_lower, -cfg.max_angular_vel])
    hi = np.array([cfg.max_linear_vel, cfg.max_angular_vel])
    assert np.all(res.commands >= lo - 1e-9) and np.all(res.commands <= hi + 1e-9)
    # The acceleration bounds hold up to the goal (the goal tick itself commands a stop).
    assert res.statuses[-1] is Status.GOAL_REACHED
    steps = np.abs(np.diff(res.commands[:-1], axis=0))
    assert np.all(steps <= np.array([cfg.max_linear_accel, cfg.max_angular_accel]) * cfg.dt
                  + 1e-9)
    assert np.isfinite(res.commands).all()


def test_nmpc_tracks_the_figure_eight_scenario_through_the_follower():
    scenario = make_scenario('figure_eight')
    res = run_scenario(scenario, solver=CasadiNmpc(scenario.config))
    assert res.goal_reached
    errors = np.abs(tracking_errors(res.states, scenario.path).cross_track)
    assert np.sqrt(np.mean(errors[res.t >= scenario.settle_time] ** 2)) < 1e-3


def test_update_config_rebuilds_the_nmpc_for_the_new_horizon():
    cfg = MpcConfig(horizon=10)
    follower = PathFollower(cfg, solver=CasadiNmpc(cfg))
    follower.set_path(paths.straight_line(length=3.0))
    assert follower.compute((0.0, 0.05, 0.0)).predicted.shape == (11, 3)
    follower.update_config(cfg.replace(horizon=25, max_wheel_speed=0.6))
    cmd = follower.compute((0.02, 0.05, 0.0))
    assert cmd.status is Status.OK
    assert cmd.predicted.shape == (26, 3) and cmd.reference.shape == (26, 3)


@pytest.mark.timeout(330)
def test_benchmark_command_prints_the_tables_and_checks(tmp_path):
    # A smoke test of the console script, kept short (two horizons, small paths, no tracking).
    out = tmp_path / 'bench.json'
    script = os.path.join(os.path.dirname(sys.executable), 'benchmark')
    args = ['--quick', '--horizons', '10', '20', '--nmpc-horizons', '20', '--points', '500',
            '2000', '--no-tracking', '--no-lag', '--json', str(out)]
    proc = subprocess.run([script if os.path.exists(script) else 'benchmark', *args],
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert proc.returncode == 0, proc.stderr
    text = proc.stdout
    assert '| solver | N | path points | ticks | p50 ms | p99 ms | max ms | mean ms |' in text
    assert '## Checks' in text
    assert 'N=20, 500 pts: linear tick p99 <= NMPC tick p99' in text
    data = json.loads(out.read_text())
    rows = {(r['solver'], r['horizon'], r['points']) for r in data['timing']}
    assert rows == {('linear', 10, 500), ('linear', 20, 500), ('linear', 10, 2000),
                    ('linear', 20, 2000), ('nmpc', 20, 500)}
    for r in data['timing']:
        assert r['ticks'] > 100 and r['completed'] > 0.99 and r['not_ok'] == 0
        assert 0.0 < r['p50_ms'] <= r['p99_ms'] <= r['max_ms']
    checks = data['checks']
    assert checks and all(c['passed'] == (c['measured'] <= c['limit']) for c in checks)
    # Each check is printed with its verdict.
    for c in checks:
        assert f'| {"PASS" if c["passed"] else "FAIL"} | {c["name"]} |' in text
