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
Nonlinear MPC baseline: CasADi + IPOPT, multiple shooting, RK4 unicycle.

``CasadiNmpc`` has the interface of ``LinearMpc`` (``solve(MpcProblem) -> MpcSolution`` and
``reset()``), so ``PathFollower(cfg, solver=CasadiNmpc(cfg))`` runs the same reference window,
goal and fallback logic with a nonlinear MPC inside. It is the benchmark's reference: the
controller a user would otherwise pick, configured to be fast and robust, not crippled.

Formulation (same cost and constraints as the contract):

* decision variables z = [X_0, U_0, X_1, U_1, ..., U_{N-1}, X_N] (stage-interleaved, which
  keeps the KKT matrix banded for MUMPS); parameters x0, x_ref, u_ref, u_prev, so the NLP and
  its derivatives are built once per configuration;
* X_0 == x0; X_{k+1} == RK4(X_k, U_k, dt) (one RK4 step of the continuous unicycle per
  interval, inputs held constant);
* cost sum_{k=1..N} e_k^T Q_k e_k + sum_{k=0..N-1} (U_k - u_ref_k)^T R (U_k - u_ref_k) with
  Q_N = terminal_weight * Q. The heading error is the plain difference yaw_k - yaw_ref_k: the
  reference yaw is unwrapped and aligned to x0's, and X_0 == x0 makes the predicted yaw
  continuous from there, so the plain difference *is* the wrapped error whenever it is below
  pi. It keeps the cost quadratic in the states (as in the linear MPC, a like-for-like
  comparison); 2 (1 - cos e) would be non-convex, with a vanishing gradient at e = pi;
* v in [v_lower, max_linear_vel], |w| <= max_angular_vel (variable bounds);
  |U_k - U_{k-1}| <= (max_linear_accel, max_angular_accel) dt with U_{-1} = u_prev;
  if max_wheel_speed > 0: |v +- w wheel_separation / 2| <= max_wheel_speed (two linear
  two-sided rows, equivalent to |v| + |w| wheel_separation / 2 <= max_wheel_speed).

IPOPT (exact Hessian, MUMPS) is warm-started from the previous solution shifted by one step
(primal variables and multipliers) with a small initial barrier parameter and IPOPT's adaptive
barrier update; after a reset or a failed solve it starts from the reference, and a
warm-started solve that fails is retried once from the reference within the same tick (the
time of both counts).

casadi is a test-only dependency: it is imported when a ``CasadiNmpc`` is built, so that this
module (and the package) imports without it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.mpc import MpcProblem, MpcSolution

FloatArray = NDArray[np.float64]

#: IPOPT return statuses counted as a usable solution.
OK_STATUSES = ('Solve_Succeeded', 'Solved_To_Acceptable_Level')


def import_casadi() -> Any:
    """Import casadi, or raise ImportError saying how to install it."""
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            'CasadiNmpc needs casadi (a test-only dependency of mpc_follower): '
            'pip install casadi, or pip install -r requirements-test.txt') from exc
    return casadi


def rk4_step(x: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """One RK4 step of the unicycle with u held constant (numpy; the NLP's model)."""
    def f(s: FloatArray) -> FloatArray:
        return np.array([u[0] * math.cos(s[2]), u[0] * math.sin(s[2]), u[1]])
    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class CasadiNmpc:
    """Nonlinear MPC solved by IPOPT through CasADi (same interface as ``LinearMpc``)."""

    def __init__(self, cfg: MpcConfig, max_iter: int = 100, tol: float = 1e-6,
                 warm_start_duals: bool = True) -> None:
        """
        Build the NLP and the IPOPT solver for ``cfg`` (once; ``solve`` only sets values).

        ``max_iter`` and ``tol`` are IPOPT's; the acceptable level is ``100 * tol``.
        ``warm_start_duals`` also warm-starts the multipliers (IPOPT's warm_start_init_point).
        """
        ca = import_casadi()
        self._cfg = cfg
        self._n = n = cfg.horizon
        self._dt = dt = cfg.dt
        self._warm_duals = warm_start_duals
        self._has_wheel = cfg.max_wheel_speed > 0.0
        nx, nu = 3, 2
        self._nz = nz = (n + 1) * nx + n * nu
        # Index arrays of X (n+1, 3) and U (n, 2) inside z.
        stage = np.arange(n + 1)[:, None] * (nx + nu)
        self._ix = stage + np.arange(nx)
        self._iu = stage[:n] + nx + np.arange(nu)

        z = ca.SX.sym('z', nz)
        p_x0 = ca.SX.sym('x0', nx)
        p_xref = ca.SX.sym('x_ref', (n + 1) * nx)
        p_uref = ca.SX.sym('u_ref', n * nu)
        p_uprev = ca.SX.sym('u_prev', nu)
        p = ca.vertcat(p_x0, p_xref, p_uref, p_uprev)

        xs, us = ca.SX.sym('xs', nx), ca.SX.sym('us', nu)

        def f(s: Any) -> Any:
            return ca.vertcat(us[0] * ca.cos(s[2]), us[0] * ca.sin(s[2]), us[1])
        k1 = f(xs)
        k2 = f(xs + 0.5 * dt * k1)
        k3 = f(xs + 0.5 * dt * k2)
        k4 = f(xs + dt * k3)
        rk4 = ca.Function('rk4', [xs, us], [xs + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)])

        def xk(k: int) -> Any:
            return z[int(self._ix[k, 0]):int(self._ix[k, 0]) + nx]

        def uk(k: int) -> Any:
            return z[int(self._iu[k, 0]):int(self._iu[k, 0]) + nu]

        q = np.asarray(cfg.state_weights, dtype=float)
        r = np.asarray(cfg.input_weights, dtype=float)
        half_track = 0.5 * cfg.wheel_separation
        du_max = np.array(cfg.input_steps)
        cost = 0
        g, lbg, ubg = [xk(0) - p_x0], [0.0] * nx, [0.0] * nx
        for k in range(n):
            x_next, u = xk(k + 1), uk(k)
            e = x_next - p_xref[(k + 1) * nx:(k + 2) * nx]
            weight = q * (cfg.terminal_weight if k == n - 1 else 1.0)
            cost += ca.dot(weight * e, e)
            du = u - p_uref[k * nu:(k + 1) * nu]
            cost += ca.dot(r * du, du)
            g.append(x_next - rk4(xk(k), u))
            lbg += [0.0] * nx
            ubg += [0.0] * nx
            g.append(u - (p_uprev if k == 0 else uk(k - 1)))
            lbg += list(-du_max)
            ubg += list(du_max)
            if self._has_wheel:
                g.append(ca.vertcat(u[0] + half_track * u[1], u[0] - half_track * u[1]))
                lbg += [-cfg.max_wheel_speed] * 2
                ubg += [cfg.max_wheel_speed] * 2
        g = ca.vertcat(*g)
        # Rows of g per stage (after the 3 rows of the initial-state equality).
        self._ng_stage = nx + nu + (2 if self._has_wheel else 0)
        self._lbg = np.array(lbg)
        self._ubg = np.array(ubg)
        lbz = np.full(nz, -np.inf)
        ubz = np.full(nz, np.inf)
        lbz[self._iu[:, 0]] = cfg.v_lower
        ubz[self._iu[:, 0]] = cfg.max_linear_vel
        lbz[self._iu[:, 1]] = -cfg.max_angular_vel
        ubz[self._iu[:, 1]] = cfg.max_angular_vel
        self._lbz, self._ubz = lbz, ubz

        ipopt = {
            'print_level': 0,
            'sb': 'yes',
            'linear_solver': 'mumps',
            'max_iter': int(max_iter),
            'tol': float(tol),
            'acceptable_tol': 100.0 * float(tol),
            'acceptable_iter': 5,
        }
        self._solver = ca.nlpsol('nmpc', 'ipopt', {'x': z, 'p': p, 'f': cost, 'g': g},
                                 {'ipopt': ipopt, 'print_time': False})
        if warm_start_duals:
            # Started next to the solution: a small barrier parameter, and the adaptive
            # barrier update (about 1 iteration per tick instead of 3 on the scenarios).
            warm = dict(ipopt, warm_start_init_point='yes', mu_init=1e-4,
                        mu_strategy='adaptive', warm_start_bound_push=1e-6,
                        warm_start_mult_bound_push=1e-6)
            self._solver_warm = ca.nlpsol(
                'nmpc_warm', 'ipopt', {'x': z, 'p': p, 'f': cost, 'g': g},
                {'ipopt': warm, 'print_time': False})
        else:
            self._solver_warm = self._solver
        self._prev: dict[str, FloatArray] | None = None

    @property
    def config(self) -> MpcConfig:
        """Return the configuration this solver was built for."""
        return self._cfg

    def reset(self) -> None:
        """Forget the warm start (the next solve starts from the reference)."""
        self._prev = None

    def solve(self, problem: MpcProblem) -> MpcSolution:
        """Solve the NLP for one tick; never returns non-finite arrays."""
        n = self._n
        x0 = np.asarray(problem.x0, dtype=float).reshape(3)
        x_ref = np.asarray(problem.x_ref, dtype=float)
        u_ref = np.asarray(problem.u_ref, dtype=float)
        u_prev = np.asarray(problem.u_prev, dtype=float).reshape(2)
        if x_ref.shape != (n + 1, 3) or u_ref.shape != (n, 2):
            raise ValueError(f'problem: expected x_ref ({n + 1}, 3) and u_ref ({n}, 2), got '
                             f'{x_ref.shape} and {u_ref.shape}')
        if not all(np.isfinite(a).all() for a in (x0, x_ref, u_ref, u_prev)):
            self._prev = None
            return self._failed(x0, u_prev, 'non-finite problem', 0.0, 0)
        # As LinearMpc: the acceleration bounds start from the last command clipped to the box.
        u_prev = np.clip(u_prev, self._lbz[self._iu[0]], self._ubz[self._iu[0]])
        p = np.concatenate([x0, x_ref.ravel(), u_ref.ravel(), u_prev])
        args: dict[str, Any] = {'p': p, 'lbx': self._lbz, 'ubx': self._ubz,
                                'lbg': self._lbg, 'ubg': self._ubg}
        solver = self._solver
        if self._prev is None:
            args['x0'] = self._cold_guess(x0, x_ref, u_ref)
        else:
            args['x0'] = self._shifted_guess(x0)
            if self._warm_duals:
                args['lam_x0'], args['lam_g0'] = self._shifted_duals()
                solver = self._solver_warm
        t0 = time.perf_counter()
        out, status, iterations = self._call(solver, args)
        if status not in OK_STATUSES and solver is not self._solver:
            # A warm start can mislead IPOPT after a jump of the reference: retry cold once
            # (the retry's time and iterations count too).
            args['x0'] = self._cold_guess(x0, x_ref, u_ref)
            args.pop('lam_x0')
            args.pop('lam_g0')
            out, status, more = self._call(self._solver, args)
            iterations += more
        elapsed = time.perf_counter() - t0
        zs = np.asarray(out['x'], dtype=float).ravel() if out is not None else None
        if status not in OK_STATUSES or not np.isfinite(zs).all():
            self._prev = None
            return self._failed(x0, u_prev, status, elapsed, iterations)
        self._prev = {'z': zs,
                      'lam_x': np.asarray(out['lam_x'], dtype=float).ravel(),
                      'lam_g': np.asarray(out['lam_g'], dtype=float).ravel()}
        x = zs[self._ix].copy()
        x[0] = x0
        # IPOPT relaxes bounds by ~1e-8 (bound_relax_factor): return the plan inside them.
        u = np.clip(zs[self._iu], self._lbz[self._iu], self._ubz[self._iu])
        return MpcSolution(ok=True, status=status, u=u, x=x, solve_time=elapsed,
                           iterations=iterations)

    @staticmethod
    def _call(solver: Any, args: dict[str, Any]) -> tuple[Any, str, int]:
        """Run IPOPT; return (result or None, return status, iterations)."""
        try:
            out = solver(**args)
        except RuntimeError as exc:  # casadi raises on evaluation errors
            return None, f'exception: {exc}', 0
        stats = solver.stats()
        return out, str(stats.get('return_status', 'unknown')), int(stats.get('iter_count', 0))

    def _cold_guess(self, x0: FloatArray, x_ref: FloatArray, u_ref: FloatArray) -> FloatArray:
        z = np.empty(self._nz)
        xg = x_ref.copy()
        xg[0] = x0
        z[self._ix] = xg
        z[self._iu] = np.clip(u_ref, self._lbz[self._iu], self._ubz[self._iu])
        return z

    def _shifted_guess(self, x0: FloatArray) -> FloatArray:
        prev = self._prev['z']
        xp, up = prev[self._ix], prev[self._iu]
        xg = np.vstack([xp[1:], rk4_step(xp[-1], up[-1], self._dt)])
        # x0's yaw is wrapped: move the guess by the same multiple of 2 pi.
        xg[:, 2] += 2.0 * np.pi * np.round((x0[2] - xg[0, 2]) / (2.0 * np.pi))
        xg[0] = x0
        z = np.empty(self._nz)
        z[self._ix] = xg
        z[self._iu] = np.vstack([up[1:], up[-1:]])
        return z

    def _shifted_duals(self) -> tuple[FloatArray, FloatArray]:
        lam_x, lam_g = self._prev['lam_x'], self._prev['lam_g']
        lx = np.empty_like(lam_x)
        lx[self._ix] = np.vstack([lam_x[self._ix][1:], lam_x[self._ix][-1:]])
        lx[self._iu] = np.vstack([lam_x[self._iu][1:], lam_x[self._iu][-1:]])
        m = self._ng_stage
        stages = lam_g[3:].reshape(self._n, m)
        lg = np.concatenate([lam_g[:3], stages[1:].ravel(), stages[-1]])
        return lx, lg

    def _failed(self, x0: FloatArray, u_prev: FloatArray, status: str, elapsed: float,
                iterations: int) -> MpcSolution:
        """Return a finite plan flagged as failed (ok=False): brake from u_prev within bounds."""
        cfg, n = self._cfg, self._n
        lo, hi = self._lbz[self._iu[0]], self._ubz[self._iu[0]]
        step = np.array(cfg.input_steps)
        u = np.empty((n, 2))
        prev = np.nan_to_num(u_prev, nan=0.0, posinf=0.0, neginf=0.0)
        for k in range(n):
            prev = np.clip(prev - np.clip(prev, -step, step), lo, hi)
            u[k] = prev
        x = np.empty((n + 1, 3))
        x[0] = np.nan_to_num(x0, nan=0.0, posinf=0.0, neginf=0.0)
        for k in range(n):
            x[k + 1] = rk4_step(x[k], u[k], self._dt)
        return MpcSolution(ok=False, status=status, u=u, x=x, solve_time=elapsed,
                           iterations=iterations)
