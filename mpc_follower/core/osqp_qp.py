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
One QP solved by OSQP, set up once and updated every tick, with its own Ruiz equilibration.

The QP is OSQP's: minimize 0.5 x'Px + q'x subject to l <= Ax <= u. ``OsqpQp`` holds it, with
the equilibration (``equilibrate``) done once at setup and applied to each tick's data, and
``accepted`` is the one place an OSQP answer is judged usable.

Ctrl-C: OSQP's C solver catches SIGINT while it solves (it prints "Solver interrupted" and
ends with status ``OSQP_SIGINT``), so the process's own handler never sees it: a node stopped
by SIGINT during a solve went on following its path (test_lifecycle, once in CI).
``OsqpQp`` raises the signal again after such a solve, for whatever handler the process has:
a node's stop flag, or Python's KeyboardInterrupt in a plain script.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import signal

import numpy as np
from numpy.typing import NDArray
import osqp
from scipy import sparse

FloatArray = NDArray[np.float64]

_ACCEPTED = {osqp.SolverStatus.OSQP_SOLVED, osqp.SolverStatus.OSQP_SOLVED_INACCURATE}
_INTERRUPTED = osqp.SolverStatus.OSQP_SIGINT   # a SIGINT came during the solve (see above)


def accepted(status_val: int, x: FloatArray | None) -> bool:
    """
    Whether an OSQP answer can be used: an accepted status and a finite solution.

    Parameters
    ----------
    status_val : int
        OSQP's status value (``osqp.SolverStatus``): solved, or solved inaccurately.
    x : ndarray or None
        The primal solution OSQP returned (None: none).

    Returns
    -------
    bool
        True when the status is accepted and every entry of ``x`` is finite.

    """
    # One sum is finite exactly when every entry is (NaN and inf propagate).
    return status_val in _ACCEPTED and x is not None and math.isfinite(float(x.sum()))


@dataclass(slots=True)
class QpResult:
    """OSQP's answer to one solve (not frozen: one is made every tick, and frozen costs 4x)."""

    ok: bool                   # ``accepted``: usable
    status: str                # OSQP's status text
    iterations: int
    x: FloatArray | None       # the problem's own (unscaled) primal solution
    y: FloatArray | None       # the scaled problem's duals (the next warm start)


def equilibrate(P: sparse.csc_matrix, A: sparse.csc_matrix, iterations: int = 10
                ) -> tuple[FloatArray, FloatArray]:
    """
    Ruiz equilibration of the QP's KKT matrix, as OSQP does it, without its cost scaling.

    The scaled problem is D P D, D q, E A D, E l, E u, and its solution x~ gives x = D x~.
    Column and row norms are clipped to [1e-4, 1e4], zero norms count as 1. (OSQP also scales
    the cost by the norms of P and q; with q changing every tick that does not hold still,
    and without it the benchmark's ticks all converge in 10 iterations.)

    Parameters
    ----------
    P : sparse matrix, shape (n, n)
        The cost's upper triangle.
    A : sparse matrix, shape (m, n)
        The constraint matrix.
    iterations : int
        Ruiz iterations.

    Returns
    -------
    D : ndarray, shape (n,)
        The variables' scaling.
    E : ndarray, shape (m,)
        The constraints' scaling.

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
        """
        Equilibrate the QP (P the cost's upper triangle) and set OSQP up on it.

        ``eps`` is OSQP's absolute and relative tolerance (of the scaled residuals),
        ``max_iter`` its iteration limit; ``direct=False`` forces the public wrapper path.
        """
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
              x0: FloatArray, y0: FloatArray | None) -> QpResult:
        """
        Update, warm-start from (x0, y0) and solve.

        q, l, u, A's values (CSC order) and x0 are the problem's own (unscaled); y0 is the
        scaled problem's (as ``QpResult.y`` hands it back; None: zero).
        """
        return self.solve_scaled(self._d * q, self._e * lower, self._e * upper,
                                 ax * self._a_factor, y0, x0 / self._d)

    def solve_scaled(self, q: FloatArray, lower: FloatArray, upper: FloatArray,
                     ax: FloatArray, y0: FloatArray | None, x0: FloatArray | None = None
                     ) -> QpResult:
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
            x, y = self._d * np.asarray(sol.x), np.array(sol.y)
            status_val, status, iterations = int(info.status_val), str(info.status), info.iter
        else:
            self._osqp.update(q=q, l=lower, u=upper, Ax=ax)
            self._osqp.warm_start(x=x0, y=y0)
            res = self._osqp.solve(raise_error=False)
            x = None if res.x is None else self._d * np.asarray(res.x)
            y = None if res.y is None else np.array(res.y)
            status_val, status, iterations = (int(res.info.status_val), str(res.info.status),
                                              res.info.iter)
        if status_val == _INTERRUPTED:
            signal.raise_signal(signal.SIGINT)   # OSQP took it: for the process's own handler
        return QpResult(ok=accepted(status_val, x), status=status, iterations=int(iterations),
                        x=x, y=y)
