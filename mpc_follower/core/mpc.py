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
The linearized MPC as a sparse QP, solved by OSQP with real-time iteration.

Each tick the unicycle is linearized (as the seed's A(k), B(k)) about a nominal trajectory: the
previous plan shifted by one step and rolled out from the current state (on the first tick,
the reference inputs). The QP's variables are the deviations from that nominal,
``z = [dx_1 .. dx_N, du_0 .. du_{N-1}]``, so the nominal trajectory is exactly consistent
(dx_0 = 0) and only the dynamics values, the linear cost and the bounds change between ticks:
OSQP is set up once per problem shape and ``update()``-d every tick, warm-started.

The prediction model is the exact zero-order-hold discretization of the unicycle (the seed
uses forward Euler, whose A(k), B(k) are its first-order part; Euler's bias costs millimetres
of cross-track error on curves). The cost is the seed's:
sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} (u_k - u_ref_k)' R (u_k - u_ref_k),
e_k = x_k - x_ref_k with the heading error wrapped, Q_N = terminal_weight * Q.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import time

import numpy as np
from numpy.typing import ArrayLike, NDArray
import osqp
from scipy import sparse

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.model import (entries_from_pairs, exact_jacobian_entries,
                                     exact_jacobian_pairs, exact_step, rollout_exact_pairs,
                                     wrap_angle)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_ACCEPTED = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}


@dataclass(frozen=True)
class MpcProblem:
    """One tick's problem: where the robot is, where it should be, what it did last."""

    x0: FloatArray           # (3,) current state, yaw in (-pi, pi]
    x_ref: FloatArray        # (N+1, 3) reference states, yaw unwrapped and aligned to x0
    u_ref: FloatArray        # (N, 2) reference inputs
    u_prev: FloatArray       # (2,) last applied command


@dataclass(frozen=True)
class MpcSolution:
    """A solver's answer."""

    ok: bool                 # converged to an acceptable solution
    status: str              # the solver's own status text
    u: FloatArray            # (N, 2) planned inputs
    x: FloatArray            # (N+1, 3) predicted states, x[0] == x0
    solve_time: float        # seconds in the solver
    iterations: int


def solver_status_ok(status_val: int) -> bool:
    """Whether an OSQP status value is an acceptable solution (the one place this is decided)."""
    return status_val in _ACCEPTED


def input_bounds(cfg: MpcConfig) -> tuple[FloatArray, FloatArray]:
    """Return the box bounds (lower, upper) on u = [v, w]."""
    return (np.array([cfg.v_lower, -cfg.max_angular_vel]),
            np.array([cfg.max_linear_vel, cfg.max_angular_vel]))


class LinearMpc:
    """Linearized MPC over horizon N, solved by OSQP with real-time iteration."""

    def __init__(self, cfg: MpcConfig) -> None:
        self.cfg = cfg
        n = cfg.horizon
        self._n = n
        self._dt = cfg.dt
        self._u_lo, self._u_hi = input_bounds(cfg)
        self._rate = np.array(cfg.input_steps)
        self._reach = self._rate * np.arange(1, n + 1)[:, None]
        self._wheel = cfg.max_wheel_speed > 0.0
        self._forward = cfg.v_lower >= 0.0            # no v < 0 in any nominal
        self._shift = np.minimum(np.arange(1, n + 1), n - 1)   # plan rows shifted by one
        self._half_b = 0.5 * cfg.wheel_separation
        nx, nu = 3 * n, 2 * n
        self._nz = nx + nu
        ix = np.arange(nx).reshape(n, 3)          # column of dx_{k+1}[j]
        iu = nx + np.arange(nu).reshape(n, 2)     # column of du_k[j]

        # Constraint matrix in COO; the entries that change each tick get tags.
        rows, cols, vals = [], [], []

        def add(r, c, v):
            r, c = np.broadcast_arrays(np.asarray(r), np.asarray(c))
            rows.append(r.ravel())
            cols.append(c.ravel())
            vals.append(np.broadcast_to(np.asarray(v, dtype=float), r.shape).ravel())

        # Dynamics rows (3N): dx_{k+1} - A_k dx_k - B_k du_k = 0.
        dyn = np.arange(nx).reshape(n, 3)
        add(dyn, ix, 1.0)
        add(dyn[1:], ix[:-1], -1.0)                            # -I part of A_k, k >= 1
        n_fixed = sum(len(r) for r in rows)
        # Changing: A_k[0,2], A_k[1,2] (k >= 1) and B_k[0:2, 0:2] (all k).
        add(dyn[1:, 0], ix[:-1, 2], 0.0)
        add(dyn[1:, 1], ix[:-1, 2], 0.0)
        add(dyn[:, 0], iu[:, 0], 0.0)
        add(dyn[:, 1], iu[:, 0], 0.0)
        add(dyn[:, 0], iu[:, 1], 0.0)
        add(dyn[:, 1], iu[:, 1], 0.0)
        add(dyn[:, 2], iu[:, 1], -cfg.dt)                      # -B_k[2,1], constant
        r0 = nx
        # Input box rows (2N).
        box = r0 + np.arange(nu).reshape(n, 2)
        add(box, iu, 1.0)
        r0 += nu
        # Rate rows (2N): du_k - du_{k-1}; k = 0 against the last command.
        rate = r0 + np.arange(nu).reshape(n, 2)
        add(rate, iu, 1.0)
        add(rate[1:], iu[:-1], -1.0)
        r0 += nu
        row_step = [(0, nx, 3), (nx, nx + nu, 2), (nx + nu, r0, 2)]
        if self._wheel:
            # Wheel rows (2N): v + b/2 w and v - b/2 w within +-max_wheel_speed.
            wheel = r0 + np.arange(nu).reshape(n, 2)
            add(wheel, iu[:, :1], 1.0)
            add(wheel[:, 0], iu[:, 1], self._half_b)
            add(wheel[:, 1], iu[:, 1], -self._half_b)
            row_step.append((r0, r0 + nu, 2))
            r0 += nu
        self._nc = r0
        all_rows = np.concatenate(rows)
        all_cols = np.concatenate(cols)
        all_vals = np.concatenate(vals)
        tags = np.arange(1, len(all_rows) + 1, dtype=float)
        tagged = sparse.csc_matrix((tags, (all_rows, all_cols)), shape=(self._nc, self._nz))
        order = tagged.data.astype(np.int64) - 1               # CSC slot -> COO entry
        self._a_template = sparse.csc_matrix(
            (all_vals[order], tagged.indices.copy(), tagged.indptr.copy()),
            shape=(self._nc, self._nz))
        slot_of = np.empty(len(order), dtype=np.int64)
        slot_of[order] = np.arange(len(order))
        m = n - 1
        base = n_fixed
        self._slot_a02 = slot_of[base:base + m]
        self._slot_a12 = slot_of[base + m:base + 2 * m]
        self._slot_b00 = slot_of[base + 2 * m:base + 2 * m + n]
        self._slot_b10 = slot_of[base + 2 * m + n:base + 2 * m + 2 * n]
        self._slot_b01 = slot_of[base + 2 * m + 2 * n:base + 2 * m + 3 * n]
        self._slot_b11 = slot_of[base + 2 * m + 3 * n:base + 2 * m + 4 * n]
        # The changing entries (all negated: -A_k, -B_k) gathered from the (6, N) Jacobian
        # entries of model.exact_jacobian_entries in one go; A's exist for k >= 1 only.
        self._slots = np.concatenate([self._slot_a02, self._slot_a12, self._slot_b00,
                                      self._slot_b10, self._slot_b01, self._slot_b11])
        flat = np.arange(6 * n).reshape(6, n)
        self._jac_take = np.concatenate([flat[0, 1:], flat[1, 1:], flat[2:].ravel()])

        q = np.asarray(cfg.state_weights)
        q_diag = np.tile(q, (n, 1))
        q_diag[-1] *= cfg.terminal_weight
        self._q_diag = q_diag                                   # (N, 3)
        self._r_diag = np.tile(np.asarray(cfg.input_weights), (n, 1))
        p = sparse.diags(np.concatenate([q_diag.ravel(), self._r_diag.ravel()]), format='csc')

        # Dual warm start shifted by one step, block by block.
        shift = np.arange(self._nc)
        for lo, hi, step in row_step:
            nxt = np.arange(lo, hi) + step
            nxt[nxt >= hi] -= step
            shift[lo:hi] = nxt
        self._y_shift = shift

        # The solver is scaled once, for A with typical values of the changing entries: at
        # the cruise speed, half the turn rate, heading 45 degrees (both sine and cosine).
        typical = self._a_template.copy()
        typical.data[self._slots] = -exact_jacobian_entries(
            np.full(n, 0.25 * np.pi),
            np.tile([max(cfg.desired_linear_vel, cfg.min_approach_linear_velocity),
                     0.5 * cfg.max_angular_vel], (n, 1)),
            cfg.dt, cfg.min_approach_linear_velocity).ravel()[self._jac_take]
        self._solver = OsqpQp(
            P=sparse.triu(p, format='csc'), q=np.zeros(self._nz), A=typical,
            lower=np.zeros(self._nc), upper=np.zeros(self._nc), eps=cfg.solver_eps,
            max_iter=cfg.solver_max_iter)
        self._build_map()
        self._plan: FloatArray | None = None        # last accepted inputs (N, 2)
        self._consistent_nominal = True
        self._y: FloatArray | None = None

    def _build_map(self) -> None:
        """
        Lay out the tick's data as one affine map from a workspace, with the scaling folded in.

        Every number the QP gets each tick (q, l, u and A's values) is an affine function of
        a few arrays the tick computes: the Jacobian entries, the state and input errors of
        the nominal, the nominal inputs and the clamped last command. They are written into
        one workspace ``w`` (its last entry a constant 1), and the QP data are
        ``bincount(rows, w[cols] * coef)``: three array operations for all of it, the solver's
        equilibration (D, E) already in ``coef``. ``_unscaled`` holds the same map without
        it (for ``qp``).
        """
        n, nx, nu, nz, nc = self._n, 3 * self._n, 2 * self._n, self._nz, self._nc
        qp = self._solver
        d, e, a_factor = qp.d, qp.e, qp.a_factor
        w_jac, w_ex, w_eu, w_u, w_prev = 0, 6 * n, 9 * n, 11 * n, 13 * n
        one = 13 * n + 2
        self._w = np.zeros(one + 1)
        self._w[one] = 1.0
        w = self._w
        # The Jacobian entries as model.rollout_exact_pairs writes them: (3, N) complex,
        # real and imaginary parts interleaved.
        self._w_pairs = w[w_jac:w_ex].view(complex).reshape(3, n)
        self._w_ex = w[w_ex:w_eu].reshape(n, 3)
        self._w_eu = w[w_eu:w_u].reshape(n, 2)
        self._w_u = w[w_u:w_prev].reshape(n, 2)
        self._w_prev = w[w_prev:one]
        lo0, hi0, ax0 = nz, nz + nc, nz + 2 * nc
        self._out_len = ax0 + self._a_template.nnz
        self._out_q, self._out_lo, self._out_hi = (slice(0, nz), slice(lo0, hi0),
                                                   slice(hi0, ax0))
        self._out_ax = slice(ax0, self._out_len)
        rows: list[IntArray] = []
        cols: list[IntArray] = []
        coef: list[FloatArray] = []            # unscaled coefficients
        scale: list[FloatArray] = []           # the scaling of each output row

        def add(out: ArrayLike, col: ArrayLike, c: ArrayLike, factor: ArrayLike) -> None:
            out, col, c, factor = np.broadcast_arrays(out, col, c, factor)
            rows.append(out.ravel())
            cols.append(col.ravel())
            coef.append(c.ravel().astype(float))
            scale.append(factor.ravel().astype(float))

        k = np.arange(n)[:, None]
        j2 = np.arange(2)[None, :]
        iq_x = np.arange(nx).reshape(n, 3)
        iq_u = nx + np.arange(nu).reshape(n, 2)
        # Linear cost: Q (x_nom - x_ref), R (u_nom - u_ref).
        add(iq_x, w_ex + iq_x, self._q_diag, d[iq_x])
        add(iq_u, w_eu + 2 * k + j2, self._r_diag, d[iq_u])
        u_col = w_u + 2 * k + j2                                 # u_nom[k, j]
        prev_col = np.where(k > 0, u_col - 2, w_prev + j2)       # u_nom[k-1, j] or u_prev[j]
        for base, sign in ((lo0, -1.0), (hi0, 1.0)):
            # Input box: bound - u_nom.
            box = nx + 2 * k + j2
            bound = self._u_lo if sign < 0 else self._u_hi
            add(base + box, one, bound[None, :], e[box])
            add(base + box, u_col, -1.0, e[box])
            # Rate: +-rate - (u_nom[k] - u_nom[k-1]), the first against the last command.
            rate = nx + nu + 2 * k + j2
            add(base + rate, one, sign * self._rate[None, :], e[rate])
            add(base + rate, u_col, -1.0, e[rate])
            add(base + rate, prev_col, 1.0, e[rate])
            if self._wheel:
                # Wheels: +-max_wheel_speed - (v +- b/2 w).
                wheel = nx + 2 * nu + 2 * k + j2
                add(base + wheel, one, sign * self.cfg.max_wheel_speed, e[wheel])
                add(base + wheel, w_u + 2 * k, -1.0, e[wheel])
                add(base + wheel, w_u + 2 * k + 1, -self._half_b * np.array([[1.0, -1.0]]),
                    e[wheel])
        # A's values: the fixed ones from the template, the changing ones -jac.
        fixed = np.ones(self._a_template.nnz, dtype=bool)
        fixed[self._slots] = False
        slots = np.flatnonzero(fixed & (self._a_template.data != 0.0))
        add(ax0 + slots, one, self._a_template.data[slots], a_factor[slots])
        row, step = np.divmod(self._jac_take, n)                # (6, N) entry -> pair layout
        pair_col = (row // 2) * 2 * n + 2 * step + row % 2
        add(ax0 + self._slots, w_jac + pair_col, -1.0, a_factor[self._slots])
        self._map_rows = np.concatenate(rows)
        self._map_cols = np.concatenate(cols)
        self._unscaled = np.concatenate(coef)
        self._coef = self._unscaled * np.concatenate(scale)
        self._terms = np.empty(len(self._coef))

    def reset(self) -> None:
        """Forget the previous plan and the warm start."""
        self._plan = None
        self._y = None

    def nominal_inputs(self, problem: MpcProblem) -> FloatArray:
        """Return the inputs to linearize about: the last plan shifted, or the reference."""
        return self._nominal_inputs_into(problem, np.empty((self._n, 2)))

    def _nominal_inputs_into(self, problem: MpcProblem, u: FloatArray) -> FloatArray:
        if self._plan is None:
            u[...] = problem.u_ref
        else:
            np.take(self._plan, self._shift, axis=0, out=u)
        # Keep the nominal within reach of the last command under the acceleration bounds, so
        # that the QP starts from a feasible point (dx = 0, du = 0): one clamp to the
        # intersection of the reach and the box (both contain the clamped last command).
        u_prev = self._clamped_prev(problem)
        np.maximum(u, np.maximum(u_prev - self._reach, self._u_lo), out=u)
        return np.minimum(u, np.minimum(u_prev + self._reach, self._u_hi), out=u)

    def _clamped_prev(self, problem: MpcProblem) -> FloatArray:
        """Return the last command clamped to the input box, in the workspace."""
        return np.minimum(np.maximum(problem.u_prev, self._u_lo, out=self._w_prev),
                          self._u_hi, out=self._w_prev)

    def nominal(self, problem: MpcProblem) -> tuple[FloatArray, FloatArray, FloatArray]:
        """
        Return the trajectory to linearize about and its Jacobian entries.

        That is x_nom (N+1, 3), u_nom (N, 2) and the (6, N) entries of
        ``model.exact_jacobian_entries`` along them. Real-time iteration: the nominal inputs
        rolled out from the measured state, so the nominal is exactly consistent with the
        model (dx_0 = 0, no residuals); the rollout and the Jacobians share one pass.
        """
        x_nom = self._nominal_into(problem)
        return x_nom, self._w_u.copy(), entries_from_pairs(self._w_pairs)

    def _nominal_into(self, problem: MpcProblem) -> FloatArray:
        """Return x_nom; u_nom, the clamped last command and the Jacobians go to the workspace."""
        u_nom = self._nominal_inputs_into(problem, self._w_u)
        x_nom = np.empty((self._n + 1, 3))
        rollout_exact_pairs(np.asarray(problem.x0, dtype=float), u_nom, self._dt,
                            self.cfg.min_approach_linear_velocity, x_nom, self._w_pairs,
                            self._forward)
        return x_nom

    def qp(self, problem: MpcProblem) -> tuple[sparse.csc_matrix, FloatArray, sparse.csc_matrix,
                                               FloatArray, FloatArray, FloatArray, FloatArray]:
        """
        Build this tick's QP: P, q, A, l, u and the nominal (x_nom, u_nom) it is about.

        The QP minimizes 0.5 z'Pz + q'z subject to l <= Az <= u, z the deviations from the
        nominal (unscaled: as the problem is stated). Used by ``solve`` (scaled); public so
        that tests can solve it independently.
        """
        x_nom = self._nominal_into(problem)
        out = self._fill(problem, x_nom, scaled=False)
        p = sparse.diags(np.concatenate([self._q_diag.ravel(), self._r_diag.ravel()]),
                         format='csc')
        a = sparse.csc_matrix((out[self._out_ax].copy(), self._a_template.indices,
                               self._a_template.indptr), shape=self._a_template.shape)
        return (p, out[self._out_q].copy(), a, out[self._out_lo].copy(),
                out[self._out_hi].copy(), x_nom, self._w_u.copy())

    def _fill(self, problem: MpcProblem, x_nom: FloatArray, scaled: bool = True) -> FloatArray:
        """
        Return this tick's [q | l | u | A values], scaled for the solver (see ``_build_map``).

        The workspace holds the nominal inputs, the clamped last command and the Jacobian
        entries already (``_nominal_into``): A(k), B(k) of the exact discretization at the
        nominal (``model.linearize_exact``; the seed's forward-Euler ones are its first-order
        part), |v| clamped from below so that the heading keeps steering the position.
        ``scaled=False``: the problem as stated, without the solver's scaling (for ``qp``).
        """
        # State errors with the heading wrapped, input errors.
        e_x = self._w_ex
        np.subtract(x_nom[1:], problem.x_ref[1:], out=e_x)
        heading = e_x[:, 2]
        heading += np.pi
        np.remainder(heading, 2.0 * np.pi, out=heading)
        heading -= np.pi
        u_nom = self._w_u
        np.subtract(u_nom, problem.u_ref, out=self._w_eu)
        terms = self._terms
        np.take(self._w, self._map_cols, out=terms)
        terms *= self._coef if scaled else self._unscaled
        out = np.bincount(self._map_rows, weights=terms, minlength=self._out_len)
        if not self._consistent_nominal:
            # dx_{k+1} = A_k dx_k + B_k du_k + r_k, r_k = f(x_nom_k, u_nom_k) - x_nom_{k+1};
            # with dx_0 = x0 - x_nom_0 known, A_0 dx_0 moves into the first rows' bounds.
            # (The consistent nominal of real-time iteration has r = 0 and dx_0 = 0: those
            # bounds stay zero.)
            nx = 3 * self._n
            res = exact_step(x_nom[:-1], u_nom, self._dt) - x_nom[1:]
            dx0 = problem.x0 - x_nom[0]
            dx0[2] = wrap_angle(dx0[2])
            a0 = complex(self._w_pairs[0, 0])                 # A_0[0,2] + i A_0[1,2]
            res[0] += dx0 + np.array([a0.real * dx0[2], a0.imag * dx0[2], 0.0])
            rows = res.ravel() * self._solver.e[:nx] if scaled else res.ravel()
            lo0, hi0 = self._out_lo.start, self._out_hi.start
            out[lo0:lo0 + nx] = rows
            out[hi0:hi0 + nx] = rows
        return out

    def solve(self, problem: MpcProblem) -> MpcSolution:
        """Linearize about the nominal, update the QP, solve it and return the plan."""
        x_nom = self._nominal_into(problem)
        u_nom = self._w_u
        out = self._fill(problem, x_nom)
        start = time.perf_counter()
        y0 = self._y[self._y_shift] if self._y is not None else None
        status_val, status, iterations, z, y = self._solver.solve_scaled(
            out[self._out_q], out[self._out_lo], out[self._out_hi], out[self._out_ax], y0)
        elapsed = time.perf_counter() - start
        # One sum is finite exactly when every entry is (NaN and inf propagate).
        ok = solver_status_ok(status_val) and z is not None and math.isfinite(float(z.sum()))
        if ok:
            nx = 3 * self._n
            u = u_nom + z[nx:].reshape(self._n, 2)
            np.minimum(np.maximum(u, self._u_lo, out=u), self._u_hi, out=u)
            # The QP's own prediction: nominal plus the state deviations it solved for.
            x = x_nom
            x[0] = problem.x0
            x[1:] += z[:nx].reshape(self._n, 3)
            self._plan = u
            self._y = y
        else:
            u, x = u_nom.copy(), x_nom
            self.reset()
        return MpcSolution(ok=ok, status=status, u=u, x=x, solve_time=elapsed,
                           iterations=iterations)


def equilibrate(P: sparse.csc_matrix, A: sparse.csc_matrix, iterations: int = 10
                ) -> tuple[FloatArray, FloatArray]:
    """
    Ruiz equilibration of the QP's KKT matrix, as OSQP does it, without its cost scaling.

    Returns (D, E): the scaled problem is D P D, D q, E A D, E l, E u, and its solution x~
    gives x = D x~. Column and row norms are clipped to [1e-4, 1e4], zero norms count as 1.
    (OSQP also scales the cost by the norms of P and q; with q changing every tick that does
    not hold still, and without it the benchmark's ticks all converge in 10 iterations.)
    """
    p = sparse.csc_matrix(P + sparse.triu(P, k=1).T)     # full symmetric P from its triangle
    a = sparse.csc_matrix(A)
    n, m = p.shape[0], a.shape[0]
    d, e = np.ones(n), np.ones(m)

    def safe(norms: FloatArray) -> FloatArray:
        return np.minimum(np.where(norms < 1e-4, 1.0, norms), 1e4)

    for _ in range(iterations):
        col = abs(p).max(axis=0).toarray().ravel()
        if m:
            col = np.maximum(col, abs(a).max(axis=0).toarray().ravel())
            e_step = 1.0 / np.sqrt(safe(abs(a).max(axis=1).toarray().ravel()))
        else:
            e_step = np.ones(0)
        d_step = 1.0 / np.sqrt(safe(col))
        p = sparse.diags(d_step) @ p @ sparse.diags(d_step)
        a = sparse.diags(e_step) @ a @ sparse.diags(d_step)
        d *= d_step
        e *= e_step
    return d, e


class OsqpQp:
    """
    One OSQP problem, set up once; each ``solve`` updates q, l, u and A's values, then solves.

    Scaling: OSQP would redo its Ruiz equilibration on every matrix update (that was 30 of the
    37 us of ``update_data_mat`` at N = 20, every tick). Here it is done once, at setup, for
    the A given there (``equilibrate``), and applied to each tick's data by elementwise
    products; OSQP itself runs unscaled on the scaled problem, so its tolerances apply to
    the scaled residuals. The A values change each tick but stay of the same size.

    OSQP's Python wrapper costs about 40 us a tick beyond the solver itself (it rebuilds an
    info namespace, clamps the bounds and caches data for derivatives on every call), as much
    as the solve at N = 20. Where the wrapper exposes its extension solver (OSQP 1.x does, as
    ``OSQP._solver``), this talks to it directly; otherwise it uses the public ``update`` /
    ``warm_start`` / ``solve``. The two paths give the same iterates (a test checks).
    """

    def __init__(self, P: sparse.csc_matrix, q: FloatArray, A: sparse.csc_matrix,
                 lower: FloatArray, upper: FloatArray, eps: float, max_iter: int,
                 direct: bool = True) -> None:
        P = sparse.csc_matrix(P)
        A = sparse.csc_matrix(A)
        d, e = equilibrate(P, A)
        self._d, self._e = d, e
        cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
        self._a_factor = e[A.indices] * d[cols]              # per stored entry of A (CSC)
        p_cols = np.repeat(np.arange(P.shape[1]), np.diff(P.indptr))
        p_scaled = sparse.csc_matrix((d[P.indices] * P.data * d[p_cols], P.indices,
                                      P.indptr), shape=P.shape)
        a_scaled = sparse.csc_matrix((A.data * self._a_factor, A.indices, A.indptr),
                                     shape=A.shape)
        self._osqp = osqp.OSQP()
        self._osqp.setup(P=p_scaled, q=d * q, A=a_scaled, l=e * lower, u=e * upper,
                         verbose=False, warm_starting=True, polishing=False, eps_abs=eps,
                         eps_rel=eps, max_iter=max_iter, check_termination=10,
                         adaptive_rho=True, scaling=0)
        ext = getattr(self._osqp, '_solver', None)
        self._ext = ext if direct and all(
            hasattr(ext, name) for name in ('update_data_vec', 'update_data_mat', 'warm_start',
                                            'solve', 'info', 'solution')) else None
        self._y_zero = np.zeros(A.shape[0])
        self._x_zero = np.zeros(A.shape[1])

    @property
    def direct(self) -> bool:
        """Whether the extension solver is used directly."""
        return self._ext is not None

    @property
    def d(self) -> FloatArray:
        """Return the variables' scaling D (x = D x~)."""
        return self._d

    @property
    def e(self) -> FloatArray:
        """Return the constraints' scaling E (rows of A, l and u times E)."""
        return self._e

    @property
    def a_factor(self) -> FloatArray:
        """Return the scaling of each stored entry of A (CSC order): E_i D_j."""
        return self._a_factor

    def solve(self, q: FloatArray, lower: FloatArray, upper: FloatArray, ax: FloatArray,
              x0: FloatArray, y0: FloatArray | None
              ) -> tuple[int, str, int, FloatArray | None, FloatArray | None]:
        """
        Update, warm-start from (x0, y0) and solve: status value and text, iterations, x, y.

        q, l, u, A's values and x are the problem's own (unscaled); y is the scaled problem's
        (what to hand back, shifted or not, as the next warm start).
        """
        return self.solve_scaled(self._d * q, self._e * lower, self._e * upper,
                                 ax * self._a_factor, y0, x0 / self._d)

    def solve_scaled(self, q: FloatArray, lower: FloatArray, upper: FloatArray,
                     ax: FloatArray, y0: FloatArray | None, x0: FloatArray | None = None
                     ) -> tuple[int, str, int, FloatArray | None, FloatArray | None]:
        """
        Return ``solve`` for data already scaled (D q, E l, E u, A's values times ``a_factor``).

        ``x0`` is scaled too (x~ = x / D; None: zero); the x returned is the problem's own.
        """
        y0 = self._y_zero if y0 is None else y0
        x0 = self._x_zero if x0 is None else x0
        ext = self._ext
        if ext is not None:
            ext.update_data_vec(q=q, l=lower, u=upper)
            ext.update_data_mat(P_x=None, P_i=None, A_x=ax, A_i=None)
            ext.warm_start(x0, y0)
            ext.solve()
            info, sol = ext.info, ext.solution
            # y is kept for the next warm start: a copy (x is scaled into a new array).
            return (int(info.status_val), str(info.status), int(info.iter),
                    self._d * np.asarray(sol.x), np.array(sol.y))
        self._osqp.update(q=q, l=lower, u=upper, Ax=ax)
        self._osqp.warm_start(x=x0, y=y0)
        res = self._osqp.solve(raise_error=False)
        return (int(res.info.status_val), str(res.info.status), int(res.info.iter),
                None if res.x is None else self._d * np.asarray(res.x),
                None if res.y is None else np.array(res.y))


class ReferenceLinearizedMpc(LinearMpc):
    """
    The seed's method, for comparison only: linearized about the reference, never the plan.

    The same QP, but every tick the model is linearized about (x_ref, u_ref) and the robot's
    offset from the reference enters as dx_0. Far from the path, or facing away from it, this
    linearization is wrong where it matters and the robot does not converge (see the tests);
    ``LinearMpc`` (real-time iteration) does.
    """

    def __init__(self, cfg: MpcConfig) -> None:
        super().__init__(cfg)
        self._consistent_nominal = False

    def _nominal_into(self, problem: MpcProblem) -> FloatArray:
        """Linearize about the reference itself: return x_ref; u_ref and its Jacobians go in."""
        self._clamped_prev(problem)
        u_ref = np.minimum(np.maximum(problem.u_ref, self._u_lo), self._u_hi, out=self._w_u)
        x_ref = np.array(problem.x_ref, dtype=float)
        self._w_pairs[...] = exact_jacobian_pairs(x_ref[:-1, 2], u_ref, self._dt,
                                                  self.cfg.min_approach_linear_velocity)
        return x_ref
