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
The MPC's QP laid out: where every variable and constraint row lives, and its sparse build.

``QpLayout`` is the one table of offsets (``LinearMpc`` writes the QP out from it); ``Coo``
gathers a sparse matrix's entries block by block, and ``csc_slots`` finds where entries are
stored, so that the tick updates the values in place.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import sparse

from mpc_follower.core.layout import Layout

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

NX = 3          # pose states per step: x, y, yaw
NU = 2          # inputs per step: v, w
NX_LAG = 5      # states per step with the drive train's lag: x, y, yaw, v_actual, w_actual


class QpLayout:
    """
    Where every entry of the MPC's QP lives: one table, every offset derived from it.

    ``z`` (the variables): ``dx`` (N, nx) the state deviations dx_1..dx_N, then ``du``
    (N, nu) the input deviations du_0..du_{N-1}.
    ``rows`` (the constraints l <= A z <= u), each block (N, width), one row group per step:
    ``dynamics`` (N, nx), ``box`` (N, nu), ``rate`` (N, nu), ``wheel`` (N, 2) when the wheel
    limit is set, then ``extra_rows`` in the order given.
    ``workspace`` (the numbers the tick computes, the input of the per-tick affine map):
    ``pairs`` (3, N, 2) the Jacobian pairs of ``model.exact_jacobian_pairs`` as (real, imag)
    floats (first: viewed as complex), ``e_x`` (N, nx) the nominal's state errors, ``e_u``
    (N, nu) its input errors, ``u_nom`` (N, nu), ``u_prev`` (nu,) the clamped last command,
    ``one`` (1,) the constant 1; with ``rate_bounds`` (braking bounded apart, issue 16) then
    ``rate_lo``, ``rate_hi`` (N, nu), the rate rows' bounds of the tick.
    """

    def __init__(self, horizon: int, nx: int = NX, nu: int = NU, wheel: bool = False,
                 extra_rows: tuple[tuple[str, int], ...] = (), rate_bounds: bool = False
                 ) -> None:
        """Lay the QP out for ``horizon`` steps; ``extra_rows``: (name, rows per step)."""
        n = horizon
        self.horizon, self.nx, self.nu = n, nx, nu
        self.z = Layout([('dx', (n, nx)), ('du', (n, nu))])
        self.rows = Layout([('dynamics', (n, nx)), ('box', (n, nu)), ('rate', (n, nu))]
                           + ([('wheel', (n, 2))] if wheel else [])
                           + [(name, (n, width)) for name, width in extra_rows])
        self.workspace = Layout([('pairs', (3, n, 2)), ('e_x', (n, nx)), ('e_u', (n, nu)),
                                 ('u_nom', (n, nu)), ('u_prev', nu), ('one', 1)]
                                + ([('rate_lo', (n, nu)), ('rate_hi', (n, nu))]
                                   if rate_bounds else []))

    def output(self, a_nnz: int) -> Layout:
        """Return the affine map's output: ``q`` (nz), ``lower``, ``upper`` (nc), ``a`` values."""
        return Layout([('q', self.z.size), ('lower', self.rows.size),
                       ('upper', self.rows.size), ('a', a_nnz)])

    def shifted_rows(self) -> IntArray:
        """Return, for each row, the same row one step later (the last step: itself)."""
        shift = np.arange(self.rows.size)
        for block in self.rows:
            idx = block.index()
            shift[idx[:-1]] = idx[1:]
        return shift


class Coo:
    """Entries (row, column, value) of a sparse matrix, gathered block by block."""

    def __init__(self) -> None:
        self.rows: list[IntArray] = []
        self.cols: list[IntArray] = []
        self.vals: list[FloatArray] = []

    def add(self, r: ArrayLike, c: ArrayLike, v: ArrayLike) -> None:
        """Add entries at rows ``r`` and columns ``c`` (broadcast), of values ``v``."""
        r, c, v = np.broadcast_arrays(np.asarray(r), np.asarray(c), np.asarray(v, dtype=float))
        self.rows.append(r.ravel())
        self.cols.append(c.ravel())
        self.vals.append(v.ravel())

    def csc(self, shape: tuple[int, int]) -> sparse.csc_matrix:
        """Return the matrix in CSC, every entry stored (zeros too, as placeholders)."""
        rows, cols = np.concatenate(self.rows), np.concatenate(self.cols)
        vals = np.concatenate(self.vals)
        tags = np.arange(1, len(rows) + 1, dtype=float)          # nonzero: all kept
        tagged = sparse.csc_matrix((tags, (rows, cols)), shape=shape)
        order = tagged.data.astype(np.int64) - 1                 # CSC slot -> entry
        return sparse.csc_matrix((vals[order], tagged.indices.copy(), tagged.indptr.copy()),
                                 shape=shape)


def csc_slots(a: sparse.csc_matrix, rows: ArrayLike, cols: ArrayLike) -> IntArray:
    """Return where entries (rows, cols) (broadcast, flattened) are stored in ``a.data``."""
    rows, cols = (x.ravel() for x in np.broadcast_arrays(np.asarray(rows), np.asarray(cols)))
    stored_cols = np.repeat(np.arange(a.shape[1]), np.diff(a.indptr))
    keys = stored_cols * a.shape[0] + a.indices                 # ascending in canonical CSC
    want = cols * a.shape[0] + rows
    slots = np.searchsorted(keys, want)
    if np.any(slots >= len(keys)) or np.any(keys[np.minimum(slots, len(keys) - 1)] != want):
        raise ValueError('csc_slots: an entry is not stored')
    return slots
