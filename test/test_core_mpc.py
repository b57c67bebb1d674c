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

"""The linearized MPC's QP, checked against an independent solve and known optima."""

import os
import signal
import threading

import numpy as np
import pytest
from scipy import sparse
from scipy.optimize import minimize

from mpc_follower.core import LinearMpc, MpcConfig, MpcProblem
from mpc_follower.core.layout import Layout
from mpc_follower.core.model import exact_step, wrap_angle
from mpc_follower.core.mpc import QpLayout
from mpc_follower.core.osqp_qp import accepted, equilibrate, OsqpQp


def _reference(n, dt, v=0.5, w=0.4, x0=(0.0, 0.0, 0.0)):
    u_ref = np.tile([v, w], (n, 1))
    x = [np.array(x0, dtype=float)]
    for k in range(n):
        x.append(exact_step(x[-1], u_ref[k], dt))
    return np.array(x), u_ref


def _jacobians(x_nom, u_nom, dt, eps=1e-7):
    """Central differences of ``exact_step`` at each (x_nom[k], u_nom[k]): A_k, B_k."""
    jac_a, jac_b = [], []
    for x, u in zip(x_nom, u_nom):
        jac_a.append(np.column_stack([(exact_step(x + eps * e, u, dt)
                                       - exact_step(x - eps * e, u, dt)) / (2 * eps)
                                      for e in np.eye(3)]))
        jac_b.append(np.column_stack([(exact_step(x, u + eps * e, dt)
                                       - exact_step(x, u - eps * e, dt)) / (2 * eps)
                                      for e in np.eye(2)]))
    return jac_a, jac_b


def _independent_solution(cfg, problem, x_nom, u_nom):
    """Solve the same linearized problem by condensing it by hand and calling SLSQP."""
    n, dt = cfg.horizon, cfg.dt
    jac_a, jac_b = _jacobians(x_nom[:n], u_nom, dt)
    q = np.diag(cfg.state_weights)
    r = np.diag(cfg.input_weights)

    def predict(uf):
        u = uf.reshape(n, 2)
        dx, xs = np.zeros(3), []
        for k in range(n):
            dx = jac_a[k] @ dx + jac_b[k] @ (u[k] - u_nom[k])
            xs.append(x_nom[k + 1] + dx)
        return np.array(xs), u

    def cost(uf):
        xs, u = predict(uf)
        total = 0.0
        for k in range(n):
            e = xs[k] - problem.x_ref[k + 1]
            e[2] = wrap_angle(e[2])
            weight = cfg.terminal_weight if k == n - 1 else 1.0
            total += weight * e @ q @ e + (u[k] - problem.u_ref[k]) @ r @ (u[k] - problem.u_ref[k])
        return total

    rate = np.array([cfg.max_linear_accel, cfg.max_angular_accel]) * dt

    def rate_margin(uf):
        u = uf.reshape(n, 2)
        du = np.diff(np.vstack([problem.u_prev, u]), axis=0)
        return np.concatenate([(rate - du).ravel(), (rate + du).ravel()])

    cons = [{'type': 'ineq', 'fun': rate_margin}]
    if cfg.max_wheel_speed > 0:
        half = cfg.wheel_separation / 2

        def wheel_margin(uf):
            u = uf.reshape(n, 2)
            w = cfg.max_wheel_speed
            return np.concatenate([w - (u[:, 0] + half * u[:, 1]), w + (u[:, 0] + half * u[:, 1]),
                                   w - (u[:, 0] - half * u[:, 1]), w + (u[:, 0] - half * u[:, 1])])
        cons.append({'type': 'ineq', 'fun': wheel_margin})
    bounds = [(cfg.v_lower, cfg.max_linear_vel), (-cfg.max_angular_vel, cfg.max_angular_vel)] * n
    res = minimize(cost, np.clip(u_nom, -0.1, 0.1).ravel(), method='SLSQP', bounds=bounds,
                   constraints=cons, options={'ftol': 1e-12, 'maxiter': 500})
    assert res.success, res.message
    return res.x.reshape(n, 2), res.fun


@pytest.mark.parametrize('changes', [
    {},
    {'max_linear_accel': 0.5, 'max_angular_accel': 1.0},
    {'max_wheel_speed': 0.45, 'wheel_separation': 0.4},
    {'max_angular_vel': 0.3},
])
def test_qp_matches_an_independent_condensed_solve(changes):
    cfg = MpcConfig(horizon=8, solver_eps=1e-8, solver_max_iter=100000,
                    state_weights=(10.0, 10.0, 1.0), input_weights=(0.1, 0.1), **changes)
    x_ref, u_ref = _reference(cfg.horizon, cfg.dt)
    # The robot 20 cm to the left of the reference, turned 0.3 rad, moving at 0.4 m/s.
    problem = MpcProblem(x0=np.array([0.0, 0.2, 0.3]), x_ref=x_ref, u_ref=u_ref,
                         u_prev=np.array([0.4, 0.0]))
    mpc = LinearMpc(cfg)
    p, q, a, lo, hi, x_nom, u_nom = mpc.qp(problem)
    sol = mpc.solve(problem)
    assert sol.ok, sol.status
    u_ind, _ = _independent_solution(cfg, problem, x_nom, u_nom)
    np.testing.assert_allclose(sol.u, u_ind, atol=2e-4)
    # The QP's own data agree with its solution: constraints hold at the returned plan.
    z = np.concatenate([np.zeros(3 * cfg.horizon), (sol.u - u_nom).ravel()])
    # Recover the state deviations by simulating the QP's dynamics rows.
    n = cfg.horizon
    dense = a.toarray()
    dx = np.linalg.solve(dense[:3 * n, :3 * n], -dense[:3 * n, 3 * n:] @ z[3 * n:])
    z[:3 * n] = dx
    assert np.all(dense @ z >= lo - 1e-5) and np.all(dense @ z <= hi + 1e-5)


def test_known_optimum_on_a_consistent_reference_is_the_reference():
    cfg = MpcConfig(horizon=15, solver_eps=1e-7)
    x_ref, u_ref = _reference(cfg.horizon, cfg.dt, v=0.6, w=-0.5, x0=(1.0, 2.0, 0.4))
    sol = LinearMpc(cfg).solve(MpcProblem(x0=x_ref[0], x_ref=x_ref, u_ref=u_ref,
                                          u_prev=u_ref[0]))
    assert sol.ok
    np.testing.assert_allclose(sol.u, u_ref, atol=1e-5)
    np.testing.assert_allclose(sol.x, x_ref, atol=1e-5)


def test_saturates_at_the_speed_bound_and_respects_acceleration_from_the_last_command():
    cfg = MpcConfig(horizon=10, max_linear_vel=1.0, desired_linear_vel=1.0, max_linear_accel=2.0)
    x_ref, u_ref = _reference(cfg.horizon, cfg.dt, v=3.0, w=0.0)
    sol = LinearMpc(cfg).solve(MpcProblem(x0=np.zeros(3), x_ref=x_ref, u_ref=u_ref,
                                          u_prev=np.zeros(2)))
    assert sol.ok
    step = cfg.max_linear_accel * cfg.dt
    assert sol.u[0, 0] == pytest.approx(step, abs=1e-3)
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], sol.u[:, 0]]))) <= step + 1e-3)
    assert np.all(sol.u[:, 0] <= cfg.max_linear_vel + 1e-6)


def test_heading_error_is_wrapped():
    # Reference heading pi - 0.05, the robot at -pi + 0.05: 0.1 rad apart, not 2 pi - 0.1.
    cfg = MpcConfig(horizon=10)
    n = cfg.horizon
    x_ref = np.zeros((n + 1, 3))
    x_ref[:, 2] = np.pi - 0.05
    sol = LinearMpc(cfg).solve(MpcProblem(x0=np.array([0.0, 0.0, -np.pi + 0.05]), x_ref=x_ref,
                                          u_ref=np.zeros((n, 2)), u_prev=np.zeros(2)))
    assert sol.ok
    # The short way is down through -pi; the long way would ask for the full 2 rad/s.
    assert -1.0 < sol.u[0, 1] < 0.0
    assert np.all(np.abs(sol.u[:, 1]) < 1.0)


def test_an_answer_is_accepted_when_solved_and_finite():
    import osqp
    x = np.ones(3)
    assert accepted(osqp.SolverStatus.OSQP_SOLVED, x)
    assert accepted(osqp.SolverStatus.OSQP_SOLVED_INACCURATE, x)
    assert not accepted(osqp.SolverStatus.OSQP_MAX_ITER_REACHED, x)
    assert not accepted(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE, x)
    assert not accepted(osqp.SolverStatus.OSQP_SOLVED, None)
    assert not accepted(osqp.SolverStatus.OSQP_SOLVED, np.array([0.0, np.nan, 1.0]))


def test_solve_does_not_modify_its_inputs():
    cfg = MpcConfig(horizon=6)
    x_ref, u_ref = _reference(cfg.horizon, cfg.dt)
    problem = MpcProblem(x0=np.array([0.0, 0.1, 0.0]), x_ref=x_ref, u_ref=u_ref,
                         u_prev=np.zeros(2))
    copies = [x.copy() for x in (problem.x0, problem.x_ref, problem.u_ref, problem.u_prev)]
    LinearMpc(cfg).solve(problem)
    for before, after in zip(copies, (problem.x0, problem.x_ref, problem.u_ref, problem.u_prev)):
        np.testing.assert_array_equal(before, after)


def test_direct_and_public_osqp_paths_agree():
    cfg = MpcConfig(horizon=12)
    x_ref, u_ref = _reference(cfg.horizon, cfg.dt)
    problem = MpcProblem(x0=np.array([0.0, 0.2, 0.3]), x_ref=x_ref, u_ref=u_ref,
                         u_prev=np.array([0.4, 0.0]))
    p, q, a, lo, hi, _, _ = LinearMpc(cfg).qp(problem)
    answers = []
    for direct in (True, False):
        qp = OsqpQp(p, np.zeros_like(q), a, lo, hi, eps=1e-6, max_iter=10000, direct=direct)
        assert qp.direct is direct
        answers.append(qp.solve(q, lo, hi, a.data, np.zeros(len(q)), None))
    first, second = answers
    assert (first.ok, first.status, first.iterations) == \
        (second.ok, second.status, second.iterations) == (True, 'solved', first.iterations)
    np.testing.assert_allclose(first.x, second.x, atol=1e-12)
    np.testing.assert_allclose(first.y, second.y, atol=1e-12)


@pytest.mark.parametrize('direct', [True, False])
def test_a_sigint_during_a_solve_reaches_the_process_handler(direct):
    """OSQP catches SIGINT while it solves; the handler of the process gets it all the same."""
    # A QP that OSQP does not finish for a long time (a tolerance it cannot reach): the
    # signal, 50 ms after the solves begin, lands inside one.
    n = 300
    m = sparse.random(n, n, 0.05, random_state=1)
    p = sparse.triu(m @ m.T + sparse.eye(n)).tocsc()
    a = sparse.vstack([sparse.eye(n), sparse.random(n, n, 0.05, random_state=2)]).tocsc()
    q, lo, hi = np.random.default_rng(0).normal(size=n), -np.ones(2 * n), np.ones(2 * n)
    qp = OsqpQp(p, q, a, lo, hi, eps=1e-15, max_iter=10**8, direct=direct)
    got = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    landed = 0
    try:
        for _ in range(5):
            got.clear()
            sender = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
            sender.start()
            results = []
            while not got and not any(r.status == 'interrupted' for r in results):
                results.append(qp.solve(q, lo, hi, a.data, np.zeros(n), None))
            sender.join()
            assert got == [signal.SIGINT], [r.status for r in results]
            if results and results[-1].status == 'interrupted':
                landed += 1
                assert not results[-1].ok
    finally:
        signal.signal(signal.SIGINT, previous)
    assert landed >= 1, 'no signal came during a solve'


def test_equilibration_evens_out_a_badly_scaled_kkt_matrix():
    from scipy import sparse
    rng = np.random.default_rng(3)
    p = sparse.diags(10.0 ** rng.uniform(-4, 4, 8), format='csc')
    a = sparse.random(6, 8, density=0.6, random_state=4, format='csc')
    a.data *= 10.0 ** rng.uniform(-4, 4, a.nnz)
    d, e = equilibrate(sparse.triu(p, format='csc'), a)
    kkt = sparse.bmat([[sparse.diags(d) @ p @ sparse.diags(d), None],
                       [sparse.diags(e) @ a @ sparse.diags(d), None]]).tocsc()
    cols = abs(kkt).max(axis=0).toarray().ravel()
    rows = abs(sparse.diags(e) @ a @ sparse.diags(d)).max(axis=1).toarray().ravel()
    before = np.concatenate([abs(sparse.vstack([p, a])).max(axis=0).toarray().ravel(),
                             abs(a).max(axis=1).toarray().ravel()])
    after = np.concatenate([cols, rows[rows > 0]])
    assert before.max() / before.min() > 1e2
    assert after.max() / after.min() < 3.0
    assert np.all(d > 0) and np.all(e > 0)


@pytest.mark.parametrize('changes', [
    {},
    {'max_wheel_speed': 0.45, 'wheel_separation': 0.4},
    {'allow_reversing': True},
])
def test_qp_data_are_the_stated_problem(changes):
    # The per-tick data come from one affine map with the solver's scaling folded in; the
    # unscaled problem it gives must be the one the module states, entry by entry.
    cfg = MpcConfig(horizon=7, max_linear_accel=0.8, max_angular_accel=2.0, **changes)
    n, dt = cfg.horizon, cfg.dt
    x_ref, u_ref = _reference(n, dt, v=0.45, w=0.6)
    x_ref[3:, 2] += 2.0 * np.pi                      # headings that need wrapping
    mpc = LinearMpc(cfg)
    problem = MpcProblem(x0=np.array([0.05, -0.1, 0.2]), x_ref=x_ref, u_ref=u_ref,
                         u_prev=np.array([0.3, -0.2]))
    mpc.solve(problem)                               # a plan to shift: a nominal != u_ref
    p, q, a, lo, hi, x_nom, u_nom = mpc.qp(problem)
    assert not np.allclose(u_nom, np.clip(u_ref, -cfg.max_angular_vel, cfg.max_angular_vel))
    e = x_nom[1:] - x_ref[1:]
    e[:, 2] = wrap_angle(e[:, 2])
    weights = np.tile(cfg.state_weights, (n, 1))
    weights[-1] *= cfg.terminal_weight
    z, rows = mpc.layout.z, mpc.layout.rows
    np.testing.assert_allclose(z['dx'].view(q), weights * e, atol=1e-12)
    np.testing.assert_allclose(z['du'].view(q), np.array(cfg.input_weights) * (u_nom - u_ref),
                               atol=1e-12)

    def bounds(name):
        return rows[name].view(lo), rows[name].view(hi)

    assert all(np.all(b == 0.0) for b in bounds('dynamics'))
    u_lo = np.array([cfg.v_lower, -cfg.max_angular_vel])
    u_hi = np.array([cfg.max_linear_vel, cfg.max_angular_vel])
    np.testing.assert_allclose(bounds('box'), [u_lo - u_nom, u_hi - u_nom], atol=1e-12)
    change = np.diff(np.vstack([np.clip(problem.u_prev, u_lo, u_hi), u_nom]), axis=0)
    rate = np.array(cfg.input_steps)
    np.testing.assert_allclose(bounds('rate'), [-rate - change, rate - change], atol=1e-12)
    if cfg.max_wheel_speed > 0.0:
        half = cfg.wheel_separation / 2.0
        comb = np.column_stack([u_nom[:, 0] + half * u_nom[:, 1],
                                u_nom[:, 0] - half * u_nom[:, 1]])
        np.testing.assert_allclose(bounds('wheel'), [-cfg.max_wheel_speed - comb,
                                                     cfg.max_wheel_speed - comb], atol=1e-12)
    else:
        assert 'wheel' not in rows
    assert len(lo) == rows.size == sum(b.size for b in rows)
    # Dynamics rows: dx_{k+1} - A_k dx_k - B_k du_k = 0, with the exact model's Jacobians.
    jac_a, jac_b = _jacobians(x_nom[:-1], u_nom, dt)
    dense = a.toarray()
    dyn, dx, du = rows['dynamics'].index(), z['dx'].index(), z['du'].index()
    for k in range(n):
        np.testing.assert_allclose(dense[np.ix_(dyn[k], dx[k])], np.eye(3), atol=1e-12)
        if k > 0:
            np.testing.assert_allclose(dense[np.ix_(dyn[k], dx[k - 1])], -jac_a[k], atol=1e-8)
        np.testing.assert_allclose(dense[np.ix_(dyn[k], du[k])], -jac_b[k], atol=1e-8)


def test_layout_takes_more_states_and_extra_row_blocks():
    # The seams: five states a step and an extra row block move offsets, nothing else.
    lay = QpLayout(4, nx=5, wheel=True, extra_rows=(('obstacle', 3),))
    assert [b.name for b in lay.z] == ['dx', 'du'] and lay.z.size == 4 * (5 + 2)
    assert lay.z['du'].start == 20 and lay.z['du'].index()[1, 0] == 22
    names = [b.name for b in lay.rows]
    assert names == ['dynamics', 'box', 'rate', 'wheel', 'obstacle']
    starts = [lay.rows[name].start for name in names]
    assert starts == [0, 20, 28, 36, 44] and lay.rows.size == 56
    assert lay.workspace['e_x'].shape == (4, 5)
    shift = lay.shifted_rows()
    obstacle = lay.rows['obstacle'].index()
    np.testing.assert_array_equal(shift[obstacle], np.vstack([obstacle[1:], obstacle[-1:]]))
    with pytest.raises(ValueError, match='twice'):
        Layout([('a', 2), ('a', 3)])
