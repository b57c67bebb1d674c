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
The linearized MPC of docs/method.md as a sparse QP, solved by OSQP with real-time iteration.

Each tick the unicycle is linearized (A(k), B(k) as in docs/method.md) about a nominal
trajectory: the previous plan shifted by one step and rolled out from the current state (on
the first tick, the reference inputs). The QP's variables are the deviations from that
nominal, ``z = [dx_1 .. dx_N, du_0 .. du_{N-1}]``, so the nominal trajectory is exactly
consistent (dx_0 = 0) and only the dynamics values, the linear cost and the bounds change
between ticks: OSQP is set up once per problem shape and updated every tick, warm-started.

The prediction model is the exact zero-order-hold discretization of the unicycle
(``model.exact_step``; the forward-Euler A(k), B(k) of docs/method.md are the first-order
part of its Jacobians: Euler's bias costs millimetres of cross-track error on curves). The
cost is docs/method.md's:
sum_{k=1..N} e_k' Q_k e_k + sum_{k=0..N-1} (u_k - u_ref_k)' R (u_k - u_ref_k),
e_k = x_k - x_ref_k with the heading error wrapped, Q_N = terminal_weight * Q.

With a drive-train lag (``cfg.lag_states``: ``linear_time_constant`` or
``angular_time_constant`` set) the state carries the actual (v, w) too, x = (x, y, yaw, v_a,
w_a), and u stays the commanded (v, w): v_a, w_a follow u with the exact first-order lag and
the unicycle moves with their mean over each step (``drivetrain``); the cost is on the pose
errors and the inputs, the bounds on the commands, as without a lag. An axis with tau = 0
keeps its state, equal to the last command and steering nothing.

Where every entry of the QP lives (variables, constraint rows, the tick's workspace) is one
table, ``qp_layout.QpLayout``; the QP itself is written out in ``LinearMpc.__init__``. The
problem and the answer every solver shares are ``mpc_problem``'s (re-exported here).
"""

from __future__ import annotations

import time

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain import lag_factors
from mpc_follower.core.model import exact_jacobian_pairs, rollout_exact_pairs, wrap_angle
from mpc_follower.core.mpc_problem import input_bounds, MpcProblem, MpcSolution, MpcSolver
from mpc_follower.core.osqp_qp import OsqpQp
from mpc_follower.core.qp_layout import Coo, csc_slots, NU, NX, NX_LAG, QpLayout

__all__ = ['input_bounds', 'LinearMpc', 'MpcProblem', 'MpcSolution', 'MpcSolver', 'NU', 'NX',
           'NX_LAG', 'QpLayout']

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _lag_map(a: FloatArray, c: FloatArray, n: int) -> FloatArray:
    """
    Return the first-order lag's rollout over n steps as one matrix M, (2 (2n+1), 2n+2).

    M @ [actual_0, u_0 .. u_{n-1}] (flattened, (v, w) pairs) is [actual_0 .. actual_n, mean_0
    .. mean_{n-1}] (flattened): per axis, actual_k = a^k actual_0 + sum_{i<k} a^(k-1-i) (1 - a)
    u_i and the mean twist over step k, mean_k = c u_k + (1 - c) actual_k.
    """
    k = np.arange(n + 1)[:, None]
    i = np.arange(n)[None, :]
    m = np.zeros((2 * n + 1, 2, n + 1, 2))            # (output row, axis, input, axis)
    for j, (aj, cj) in enumerate(zip(a.tolist(), c.tolist())):
        m[:n + 1, j, 0, j] = aj ** k[:, 0]
        m[:n + 1, j, 1:, j] = np.where(i < k, (1.0 - aj) * aj ** np.maximum(k - 1 - i, 0),
                                       0.0)
        m[n + 1:, j, :, j] = (1.0 - cj) * m[:n, j, :, j]
        m[n + 1 + np.arange(n), j, 1 + np.arange(n), j] += cj
    return m.reshape(2 * (2 * n + 1), 2 * (n + 1))


class LinearMpc:
    """Linearized MPC over horizon N, solved by OSQP with real-time iteration."""

    def __init__(self, cfg: MpcConfig) -> None:
        """Build the QP for ``cfg`` and set OSQP up on it."""
        self.cfg = cfg
        n = cfg.horizon
        self._n = n
        self._dt = cfg.dt
        self._u_lo, self._u_hi = input_bounds(cfg)
        self._rate = np.array(cfg.input_steps)
        self._reach = self._rate * np.arange(1, n + 1)[:, None]
        # Braking bounded otherwise than speeding up: the rate rows' bounds are per tick.
        self._asym = cfg.asymmetric_rates
        self._brake = np.array(cfg.decel_steps)
        reach_brake = self._brake * np.arange(1, n + 1)[:, None]
        # The nominal's reach from u_prev, by which axes brake: (v brakes, w brakes) -> (N, 2).
        self._reaches = {(bv, bw): np.column_stack([(reach_brake if bv else self._reach)[:, 0],
                                                    (reach_brake if bw else self._reach)[:, 1]])
                         for bv in (False, True) for bw in (False, True)}
        self._brake_extra = self._brake - self._rate
        self._wheel = cfg.max_wheel_speed > 0.0
        self._forward = cfg.v_lower >= 0.0            # no v < 0 in any nominal
        self._shift = np.minimum(np.arange(1, n + 1), n - 1)   # plan rows shifted by one
        self._half_b = 0.5 * cfg.wheel_separation
        self._lag = cfg.lag_states
        nx = NX_LAG if self._lag else NX
        self._nx = nx
        lag_a, lag_c = lag_factors(cfg.time_constants, cfg.dt)
        self._lag_a, self._lag_c = lag_a, lag_c
        if self._lag:
            self._lag_map = _lag_map(lag_a, lag_c, n)
            self._lag_in = np.empty(2 * (n + 1))       # [actual_0, u_0 .. u_{n-1}]
        lay = QpLayout(n, nx=nx, wheel=self._wheel, rate_bounds=self._asym)
        self._layout = lay
        self._nz, self._nc = lay.z.size, lay.rows.size
        self._box_v = lay.rows['box'].index()[:, 0]     # the box rows of v (speed limit)
        self._z_dx, self._z_du = lay.z['dx'].span, lay.z['du'].span
        dx, du = lay.z['dx'].index(), lay.z['du'].index()        # columns: (N, nx), (N, 2)
        dyn = lay.rows['dynamics'].index()
        pairs = lay.workspace['pairs'].index()                    # (3, N, 2)

        # The QP in z = [dx_1 .. dx_N, du_0 .. du_{N-1}] (deviations from the nominal):
        #   minimize   0.5 z' P z + q' z,  P = diag(Q_1 .. Q_N, R .. R),      (half the cost,
        #              q = [Q_k (x_nom_k - x_ref_k), R (u_nom_k - u_ref_k)]    less a constant)
        #   subject to dx_{k+1} - A_k dx_k - B_k du_k = 0                  (dynamics, dx_0 = 0)
        #              u_lo - u_nom_k <= du_k <= u_hi - u_nom_k             (box)
        #              -rate - (u_nom_k - u_nom_{k-1}) <= du_k - du_{k-1}
        #                  <= rate - (u_nom_k - u_nom_{k-1})                (rate; k = 0: u_prev)
        #              |(v_nom_k + dv_k) +- b/2 (w_nom_k + dw_k)| <= W      (wheel, if W > 0)
        # Only the values of A_k, B_k, q and the bounds change between ticks.
        a = Coo()
        a.add(dyn, dx, 1.0)                                     # dx_{k+1}
        a.add(dyn[1:, :NX], dx[:-1, :NX], -1.0)                 # -I of A_k, k >= 1
        cv, cw = lag_c.tolist()                     # the commands' shares of the mean twist
        a.add(dyn[:, 2], du[:, 1], -cfg.dt * cw)                # -B_k[2,1], constant
        # -A_k[0:2, 2] (k >= 1) and -B_k[0:2, :]: placeholders, their values each tick from
        # the pairs A[0,2] + i A[1,2], B[0,0] + i B[1,0], B[0,1] + i B[1,1] (real: row 0),
        # times a constant (the lag's shares of the mean twist: -1 without a lag).
        changing = [(dyn[1:, :2], dx[:-1, 2:3], pairs[0, 1:], -1.0),
                    (dyn[:, :2], du[:, 0:1], pairs[1], -cv),
                    (dyn[:, :2], du[:, 1:2], pairs[2], -cw)]
        if self._lag:
            # The actual twist: dva_{k+1} = a dva_k + (1 - a) du_k (per axis), and the mean
            # twist's (1 - c) share of it moves the pose like the command's share does.
            for j in range(NU):
                a.add(dyn[1:, NX + j], dx[:-1, NX + j], -lag_a[j])
                a.add(dyn[:, NX + j], du[:, j], -(1.0 - lag_a[j]))
            if cw < 1.0:
                a.add(dyn[1:, 2], dx[:-1, NX + 1], -cfg.dt * (1.0 - cw))
            changing += [(dyn[1:, :2], dx[:-1, NX + j:NX + j + 1], pairs[1 + j, 1:],
                          -(1.0 - lag_c[j])) for j in range(NU) if lag_c[j] < 1.0]
        for r, c, _, _ in changing:
            a.add(r, c, 0.0)
        box = lay.rows['box'].index()
        a.add(box, du, 1.0)                                     # du_k
        rate = lay.rows['rate'].index()
        a.add(rate, du, 1.0)                                    # du_k - du_{k-1}
        a.add(rate[1:], du[:-1], -1.0)
        if self._wheel:
            wheel = lay.rows['wheel'].index()                   # dv_k + b/2 dw_k, dv_k - b/2 dw_k
            a.add(wheel, du[:, :1], 1.0)
            a.add(wheel[:, 0], du[:, 1], self._half_b)
            a.add(wheel[:, 1], du[:, 1], -self._half_b)
        self._a_template = a.csc((self._nc, self._nz))
        self._slots = np.concatenate([csc_slots(self._a_template, r, c)
                                      for r, c, _, _ in changing])
        self._slot_source = np.concatenate([np.broadcast_arrays(src, r)[0].ravel()
                                            for r, _, src, _ in changing])
        self._slot_coef = np.concatenate([np.broadcast_arrays(np.float64(f), r)[0].ravel()
                                          for r, _, _, f in changing])

        q = np.zeros(nx)                            # no cost on the actual twist itself
        q[:NX] = cfg.state_weights
        q_diag = np.tile(q, (n, 1))
        q_diag[-1] *= cfg.terminal_weight
        self._q_diag = q_diag                                   # (N, nx)
        self._r_diag = np.tile(np.asarray(cfg.input_weights), (n, 1))
        p = sparse.diags(np.concatenate([q_diag.ravel(), self._r_diag.ravel()]), format='csc')
        if self._lag:
            p = self._lagged_cost(p)
        self._p = p

        self._y_shift = lay.shifted_rows()          # dual warm start shifted by one step

        # The solver is scaled once, for A with typical values of the changing entries: at
        # the cruise speed, half the turn rate, heading 45 degrees (both sine and cosine).
        typical = self._a_template.copy()
        w_typical = np.zeros(lay.workspace.size)
        pair_block = lay.workspace['pairs']
        w_typical[pair_block.span] = exact_jacobian_pairs(
            np.full(n, 0.25 * np.pi),
            np.tile([max(cfg.desired_linear_vel, cfg.min_approach_linear_velocity),
                     0.5 * cfg.max_angular_vel], (n, 1)),
            cfg.dt, cfg.min_approach_linear_velocity).view(float).ravel()
        typical.data[self._slots] = self._slot_coef * w_typical[self._slot_source]
        self._solver = OsqpQp(
            P=sparse.triu(p, format='csc'), q=np.zeros(self._nz), A=typical,
            lower=np.zeros(self._nc), upper=np.zeros(self._nc), eps=cfg.solver_eps,
            max_iter=cfg.solver_max_iter)
        self._build_map()
        self._mean_nom = self._w_u        # the nominal's mean actual twist (lag: its own)
        self._plan: FloatArray | None = None        # last accepted inputs (N, 2)
        self._y: FloatArray | None = None

    def _lagged_cost(self, p: sparse.csc_matrix) -> sparse.csc_matrix:
        """
        Return P with the input cost on the mean actual twist instead of the command.

        Under a lag the robot moves with the mean actual twist, c u_k + (1 - c) ua_k, and the
        reference's inputs are that twist: weighing the commands against them would charge
        the lead the commands need (millimetres on curves). So the input cost is
        (mean_k - u_ref_k)' R (mean_k - u_ref_k): R c^2 on du_k, R (1 - c)^2 on dua_k and
        R c (1 - c) between them (ua_0 is given: no term); c = 1 is the cost without a lag.
        """
        dx, du = self._layout.z['dx'].index(), self._layout.z['du'].index()
        c = self._lag_c
        cost = Coo()
        cost.add(du, du, self._r_diag * (c * c - 1.0))            # R c^2 in all, with p's R
        dua = dx[:-1, NX:]                                       # ua_k, k = 1..N-1
        r = self._r_diag[1:]
        cost.add(dua, dua, r * (1.0 - c) ** 2)
        cost.add(du[1:], dua, r * c * (1.0 - c))
        cost.add(dua, du[1:], r * c * (1.0 - c))
        return sparse.csc_matrix(p + cost.csc(p.shape))

    def _build_map(self) -> None:
        """
        Lay out the tick's data as one affine map from a workspace, with the scaling folded in.

        Every number the QP gets each tick (q, l, u and A's values) is an affine function of
        a few arrays the tick computes: the Jacobian pairs, the state and input errors of
        the nominal, the nominal inputs and the clamped last command. They are written into
        one workspace ``w`` (``QpLayout.workspace``, its last entry a constant 1), and the QP
        data are ``bincount(rows, w[cols] * coef)``: three array operations for all of it,
        the solver's equilibration (D, E) already in ``coef``. ``_unscaled`` holds the same
        map without it (for ``qp``).
        """
        lay, cfg = self._layout, self.cfg
        qp = self._solver
        d, e, a_factor = qp.d, qp.e, qp.a_factor
        ws = lay.workspace
        self._w = np.zeros(ws.size)
        w = self._w
        one = ws['one'].start
        w[one] = 1.0
        # The Jacobian pairs as model.rollout_exact_pairs writes them: (3, N) complex.
        self._w_pairs = w[ws['pairs'].span].view(complex).reshape(3, self._n)
        self._w_ex, self._w_eu = ws['e_x'].view(w), ws['e_u'].view(w)
        self._w_u, self._w_prev = ws['u_nom'].view(w), ws['u_prev'].view(w)
        if self._asym:
            self._w_rate_lo, self._w_rate_hi = ws['rate_lo'].view(w), ws['rate_hi'].view(w)
        out = lay.output(self._a_template.nnz)
        self._out_len = out.size
        self._out_q, self._out_lo = out['q'].span, out['lower'].span
        self._out_hi, self._out_ax = out['upper'].span, out['a'].span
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

        iq_x, iq_u = lay.z['dx'].index(), lay.z['du'].index()
        u_nom, u_prev = ws['u_nom'].index(), ws['u_prev'].index()
        # Linear cost: Q (x_nom - x_ref), R (u_nom - u_ref); the pose errors only.
        iq_x = iq_x[:, :NX]
        add(out['q'].start + iq_x, ws['e_x'].index()[:, :NX], self._q_diag[:, :NX], d[iq_x])
        if self._lag:
            # The input cost on the mean actual twist (``_lagged_cost``), e_u its errors.
            c = self._lag_c
            add(out['q'].start + iq_u, ws['e_u'].index(), self._r_diag * c, d[iq_u])
            dua = lay.z['dx'].index()[:-1, NX:]
            add(out['q'].start + dua, ws['e_u'].index()[1:], self._r_diag[1:] * (1.0 - c),
                d[dua])
        else:
            add(out['q'].start + iq_u, ws['e_u'].index(), self._r_diag, d[iq_u])
        u_before = np.vstack([u_prev[None, :], u_nom[:-1]])      # u_nom[k-1] or u_prev
        # (The terms of each bound are added in this order: the sums are bit for bit.)
        for bound_rows, sign in ((out['lower'], -1.0), (out['upper'], 1.0)):
            base = bound_rows.start
            # Input box: bound - u_nom.
            box = lay.rows['box'].index()
            bound = self._u_lo if sign < 0 else self._u_hi
            add(base + box, one, bound[None, :], e[box])
            add(base + box, u_nom, -1.0, e[box])
            # Rate: +-rate - (u_nom[k] - u_nom[k-1]), the first against the last command.
            rate = lay.rows['rate'].index()
            if self._asym:
                bounds = ws['rate_lo' if sign < 0 else 'rate_hi'].index()
                add(base + rate, bounds, 1.0, e[rate])
            else:
                add(base + rate, one, sign * self._rate[None, :], e[rate])
            add(base + rate, u_nom, -1.0, e[rate])
            add(base + rate, u_before, 1.0, e[rate])
            if self._wheel:
                # Wheels: +-max_wheel_speed - (v +- b/2 w).
                wheel = lay.rows['wheel'].index()
                add(base + wheel, one, sign * cfg.max_wheel_speed, e[wheel])
                add(base + wheel, u_nom[:, :1], -1.0, e[wheel])
                add(base + wheel, u_nom[:, 1:], -self._half_b * np.array([[1.0, -1.0]]),
                    e[wheel])
        # A's values: the fixed ones from the template, the changing ones -(Jacobian pairs).
        ax0 = out['a'].start
        fixed = np.ones(self._a_template.nnz, dtype=bool)
        fixed[self._slots] = False
        slots = np.flatnonzero(fixed & (self._a_template.data != 0.0))
        add(ax0 + slots, one, self._a_template.data[slots], a_factor[slots])
        add(ax0 + self._slots, self._slot_source, self._slot_coef, a_factor[self._slots])
        self._map_rows = np.concatenate(rows)
        self._map_cols = np.concatenate(cols)
        self._unscaled = np.concatenate(coef)
        self._coef = self._unscaled * np.concatenate(scale)
        self._terms = np.empty(len(self._coef))

    @property
    def layout(self) -> QpLayout:
        """Return where each entry of the QP lives."""
        return self._layout

    def reset(self) -> None:
        """Forget the previous plan and the warm start."""
        self._plan = None
        self._y = None

    def _clamped_prev(self, problem: MpcProblem) -> FloatArray:
        """Return the last command clamped to the input box (m/s, rad/s), in the workspace."""
        return np.minimum(np.maximum(problem.u_prev, self._u_lo, out=self._w_prev),
                          self._u_hi, out=self._w_prev)

    def _nominal_into(self, problem: MpcProblem) -> FloatArray:
        """
        Return x_nom (N+1, 3); u_nom, the clamped last command and the Jacobians go in ``w``.

        Real-time iteration: the nominal inputs (the last plan shifted, or the reference)
        rolled out from the measured state, so the nominal is exactly consistent with the
        model (dx_0 = 0, no residuals); the rollout and the Jacobians share one pass.
        """
        u = self._w_u
        if self._plan is None:
            u[...] = problem.u_ref
        else:
            np.take(self._plan, self._shift, axis=0, out=u)
        # Keep the nominal within reach of the last command under the acceleration bounds, so
        # that the QP starts from a feasible point (dx = 0, du = 0): one clamp to the
        # intersection of the reach and the box (both contain the clamped last command).
        u_prev = self._clamped_prev(problem)
        if self._asym:
            self._rate_bounds(u, u_prev)
        else:
            np.maximum(u, np.maximum(u_prev - self._reach, self._u_lo), out=u)
            np.minimum(u, np.minimum(u_prev + self._reach, self._u_hi), out=u)
        if problem.v_limit is not None:
            v_lo, v_hi = self._v_box(problem.v_limit)
            np.minimum(np.maximum(u[:, 0], v_lo, out=u[:, 0]), v_hi, out=u[:, 0])
        x0 = np.asarray(problem.x0, dtype=float)
        if self._lag:
            return self._lagged_nominal(x0, u, u_prev)
        x_nom = np.empty((self._n + 1, 3))
        rollout_exact_pairs(x0, u, self._dt, self.cfg.min_approach_linear_velocity, x_nom,
                            self._w_pairs, self._forward)
        return x_nom

    def _lagged_nominal(self, x0: FloatArray, u: FloatArray, u_prev: FloatArray
                        ) -> FloatArray:
        """
        Return x_nom (N+1, 5) under the lag: the actual twist, then the pose driven by its mean.

        ``x0`` (5,): the pose and the actual twist (a (3,) pose: the actual twist taken to be
        the clamped last command). The Jacobian pairs, at the mean twists, go in ``w``.
        """
        n = self._n
        x_nom = np.empty((n + 1, NX_LAG))
        lag_in = self._lag_in
        lag_in[:NU] = x0[NX:] if x0.shape[0] == NX_LAG else u_prev
        lag_in[NU:] = u.ravel()
        # One product for the actual twists (k = 0..N) and the mean twists (k < N).
        out = self._lag_map @ lag_in
        x_nom[:, NX:] = out[:2 * (n + 1)].reshape(n + 1, NU)
        mean = out[2 * (n + 1):].reshape(n, NU)
        self._mean_nom = mean
        # No v < 0 in the commands nor at the start: none in the mean twists (nonnegative
        # weights in the lag map).
        forward = self._forward and float(lag_in[0]) >= 0.0
        rollout_exact_pairs(x0[:NX], mean, self._dt, self.cfg.min_approach_linear_velocity,
                            x_nom[:, :NX], self._w_pairs, forward)
        return x_nom

    def _rate_bounds(self, u: FloatArray, u_prev: FloatArray) -> None:
        """
        Clamp the nominal ``u`` to its reach and write the rate rows' bounds, with braking.

        The rate bound of step k depends on the sign of the change relative to the speed's:
        linearized about the nominal, the speed before the step (u_nom[k-1]; u_prev for k = 0)
        decides. Moving forward (> 0) a fall is braking, bounded by the deceleration, a rise
        by the acceleration; moving backwards the other way round; at rest both rise and fall
        start a motion (the acceleration). Both bounds keep 0 inside, so holding the last
        command stays feasible; a plan that crosses zero is bounded by the nominal's signs,
        which the real-time iteration renews every tick. The nominal is first clamped to its
        reach from u_prev in the same way (braking before speeding up the other way ignored).
        """
        pv, pw = u_prev.tolist()
        up = self._reaches[(pv < 0.0, pw < 0.0)]        # braking where moving backwards
        down = self._reaches[(pv > 0.0, pw > 0.0)]      # braking where moving forwards
        np.maximum(u, np.maximum(u_prev - down, self._u_lo), out=u)
        np.minimum(u, np.minimum(u_prev + up, self._u_hi), out=u)
        # The bounds: acc + (brake - acc) where braking, as masks (cheaper than np.where).
        hi, lo = self._w_rate_hi, self._w_rate_lo
        np.multiply(u[:-1] < 0.0, self._brake_extra, out=hi[1:])
        np.multiply(u[:-1] > 0.0, self._brake_extra, out=lo[1:])
        hi[0] = (pv < 0.0) * self._brake_extra[0], (pw < 0.0) * self._brake_extra[1]
        lo[0] = (pv > 0.0) * self._brake_extra[0], (pw > 0.0) * self._brake_extra[1]
        hi += self._rate
        lo += self._rate
        np.negative(lo, out=lo)

    def qp(self, problem: MpcProblem) -> tuple[sparse.csc_matrix, FloatArray, sparse.csc_matrix,
                                               FloatArray, FloatArray, FloatArray, FloatArray]:
        """
        Build this tick's QP: P, q, A, l, u and the nominal (x_nom, u_nom) it is about.

        The QP minimizes 0.5 z'Pz + q'z subject to l <= Az <= u, z the deviations from the
        nominal (unscaled: as the problem is stated; rows and columns as ``layout`` says).
        Used by ``solve`` (scaled); public so that tests can solve it independently.
        """
        x_nom = self._nominal_into(problem)
        out = self._fill(problem, x_nom, scaled=False)
        p = self._p.copy()
        a = sparse.csc_matrix((out[self._out_ax].copy(), self._a_template.indices,
                               self._a_template.indptr), shape=self._a_template.shape)
        return (p, out[self._out_q].copy(), a, out[self._out_lo].copy(),
                out[self._out_hi].copy(), x_nom, self._w_u.copy())

    def _fill(self, problem: MpcProblem, x_nom: FloatArray, scaled: bool = True) -> FloatArray:
        """
        Return this tick's [q | l | u | A values], scaled for the solver (see ``_build_map``).

        The workspace holds the nominal inputs, the clamped last command and the Jacobian
        pairs already (``_nominal_into``): A(k), B(k) of the exact discretization at the
        nominal, |v| clamped from below so that the heading keeps steering the position.
        ``scaled=False``: the problem as stated, without the solver's scaling (for ``qp``).
        """
        # State errors with the heading wrapped, input errors.
        e_x = self._w_ex[:, :NX]                    # the pose errors (no cost on the rest)
        np.subtract(x_nom[1:, :NX], problem.x_ref[1:], out=e_x)
        heading = e_x[:, 2]
        wrap_angle(heading, out=heading)
        np.subtract(self._mean_nom, problem.u_ref, out=self._w_eu)
        terms = self._terms
        np.take(self._w, self._map_cols, out=terms)
        terms *= self._coef if scaled else self._unscaled
        out = np.bincount(self._map_rows, weights=terms, minlength=self._out_len)
        if problem.v_limit is not None:
            # The speed limit narrows v's box rows: bound - v_nom (times the row scaling).
            rows = self._box_v
            v_nom = self._w_u[:, 0]
            e = self._solver.e[rows] if scaled else 1.0
            v_lo, v_hi = self._v_box(problem.v_limit)
            out[self._out_lo.start + rows] = (v_lo - v_nom) * e
            out[self._out_hi.start + rows] = (v_hi - v_nom) * e
        return out

    def _v_box(self, v_limit: float) -> tuple[float, float]:
        """Return the bounds on v under a speed limit (m/s): the box narrowed to +-v_limit."""
        lo, hi = float(self._u_lo[0]), float(self._u_hi[0])
        limit = max(float(v_limit), 0.0)
        return min(max(lo, -limit), hi), max(min(hi, limit), lo)

    def solve(self, problem: MpcProblem) -> MpcSolution:
        """
        Linearize about the nominal, update the QP, solve it and return the plan.

        Parameters
        ----------
        problem : MpcProblem
            This tick's state, reference and last command.

        Returns
        -------
        MpcSolution
            The plan (inputs clamped to the box) and the QP's prediction when the solve is
            accepted (``osqp_qp.accepted``); otherwise ``ok`` False, the nominal, and the
            plan and warm start forgotten.

        """
        x_nom = self._nominal_into(problem)
        u_nom = self._w_u
        out = self._fill(problem, x_nom)
        start = time.perf_counter()
        y0 = self._y[self._y_shift] if self._y is not None else None
        res = self._solver.solve_scaled(out[self._out_q], out[self._out_lo],
                                        out[self._out_hi], out[self._out_ax], y0)
        elapsed = time.perf_counter() - start
        if res.ok:
            z = res.x
            u = u_nom + z[self._z_du].reshape(u_nom.shape)
            np.minimum(np.maximum(u, self._u_lo, out=u), self._u_hi, out=u)
            if problem.v_limit is not None:
                v_lo, v_hi = self._v_box(problem.v_limit)
                np.minimum(np.maximum(u[:, 0], v_lo, out=u[:, 0]), v_hi, out=u[:, 0])
            # The QP's own prediction: nominal plus the state deviations it solved for.
            x = x_nom
            x[0] = problem.x0 if len(problem.x0) == self._nx else x_nom[0]
            x[1:] += z[self._z_dx].reshape(x[1:].shape)
            self._plan = u
            self._y = res.y
        else:
            u, x = u_nom.copy(), x_nom
            self.reset()
        return MpcSolution(ok=res.ok, status=res.status, u=u, x=x, solve_time=elapsed,
                           iterations=res.iterations)
