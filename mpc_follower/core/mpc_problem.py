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
The MPC's problem and answer: what a tick asks a solver and what it gets back.

``MpcProblem`` and ``MpcSolution`` are the interface of every solver ``PathFollower`` can use
(``MpcSolver``: ``LinearMpc``, the NMPC baseline, a test's stub); ``input_bounds`` is the box
on the inputs every one of them keeps to.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.config import MpcConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MpcProblem:
    """One tick's problem: where the robot is, where it should be, what it did last."""

    x0: FloatArray           # (3,) current state (m, m, rad), yaw in [-pi, pi); with lag
    #                          states (cfg.lag_states) (5,): and the actual (v, w) (m/s, rad/s)
    x_ref: FloatArray        # (N+1, 3) reference states, yaw unwrapped and aligned to x0
    u_ref: FloatArray        # (N, 2) reference inputs (m/s, rad/s)
    u_prev: FloatArray       # (2,) last applied command (m/s, rad/s)
    # This tick's bound on |v| at every step (m/s; issue 10's speed limit), or None: the
    # configured box alone. The caller keeps u_prev's v within one acceleration step of it
    # (PathFollower does), or the QP is infeasible.
    v_limit: float | None = None


@dataclass(frozen=True)
class MpcSolution:
    """A solver's answer."""

    ok: bool                 # converged to an acceptable solution
    status: str              # the solver's own status text
    u: FloatArray            # (N, 2) planned inputs (m/s, rad/s)
    x: FloatArray            # (N+1, nx) predicted states, x[0] == x0 (nx: 3, or 5 with lag)
    solve_time: float        # seconds in the solver
    iterations: int


class MpcSolver(Protocol):
    """
    What ``PathFollower`` needs of a solver (``LinearMpc``, or any other: ``solver=``).

    ``PathFollower.update_config`` rebuilds it as ``type(solver)(cfg)``.
    """

    def solve(self, problem: MpcProblem) -> MpcSolution:
        """Return the plan for one tick's problem."""

    def reset(self) -> None:
        """Forget any warm start."""


def input_bounds(cfg: MpcConfig) -> tuple[FloatArray, FloatArray]:
    """
    Return the box bounds on u = [v, w].

    Returns
    -------
    lower, upper : ndarray, shape (2,)
        [v_lower, -max_angular_vel] and [max_linear_vel, max_angular_vel] (m/s, rad/s).

    """
    return (np.array([cfg.v_lower, -cfg.max_angular_vel]),
            np.array([cfg.max_linear_vel, cfg.max_angular_vel]))
