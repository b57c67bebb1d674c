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
For comparison only: the MPC linearized about the reference, as docs/method.md first states it.

The same QP as ``LinearMpc``, but every tick the model is linearized about (x_ref, u_ref),
never the plan, and the robot's offset from the reference enters as dx_0. Far from the path,
or facing away from it, this linearization is wrong where it matters and the robot does not
converge (``test_core_closed_loop``); ``LinearMpc`` (real-time iteration) does.
"""

from __future__ import annotations

import numpy as np

from mpc_follower.core.model import exact_jacobian_pairs, exact_step, wrap_angle
from mpc_follower.core.mpc import FloatArray, LinearMpc, MpcProblem


class ReferenceLinearizedMpc(LinearMpc):
    """``LinearMpc`` linearized about the reference: a nominal that is not consistent."""

    def _nominal_into(self, problem: MpcProblem) -> FloatArray:
        """Linearize about the reference itself: return x_ref; u_ref and its Jacobians go in."""
        self._clamped_prev(problem)
        u_ref = np.minimum(np.maximum(problem.u_ref, self._u_lo), self._u_hi, out=self._w_u)
        x_ref = np.array(problem.x_ref, dtype=float)
        self._w_pairs[...] = exact_jacobian_pairs(x_ref[:-1, 2], u_ref, self._dt,
                                                  self.cfg.min_approach_linear_velocity)
        return x_ref

    def _fill(self, problem: MpcProblem, x_nom: FloatArray, scaled: bool = True) -> FloatArray:
        """
        Return ``LinearMpc._fill`` with the dynamics rows' residuals in their bounds.

        dx_{k+1} = A_k dx_k + B_k du_k + r_k, r_k = f(x_nom_k, u_nom_k) - x_nom_{k+1}; with
        dx_0 = x0 - x_nom_0 known, A_0 dx_0 moves into the first rows' bounds too. (The
        consistent nominal of real-time iteration has r = 0 and dx_0 = 0: bounds zero.)
        """
        out = super()._fill(problem, x_nom, scaled)
        u_nom = self._w_u
        res = exact_step(x_nom[:-1], u_nom, self._dt) - x_nom[1:]
        dx0 = problem.x0 - x_nom[0]
        dx0[2] = wrap_angle(dx0[2])
        a0 = complex(self._w_pairs[0, 0])                 # A_0[0,2] + i A_0[1,2]
        res[0] += dx0 + np.array([a0.real * dx0[2], a0.imag * dx0[2], 0.0])
        dyn = self.layout.rows['dynamics']
        rows = res.ravel() * self._solver.e[dyn.span] if scaled else res.ravel()
        out[self._out_lo][dyn.span] = rows
        out[self._out_hi][dyn.span] = rows
        return out
