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
The closed loop in one process: a PathFollower driving a simulated unicycle.

Used by the tests, the benchmark and plain-Python users to see what the controller does
without ROS. The plant defaults to the exact zero-order-hold unicycle; a ``sim.SimParams``
gives a drive train instead (a dead time, lags, limits, noise: ``sim.UnicycleSim``), and the
follower is then told the tick's time, the odometry's twist, and so the commands in flight.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.follower import PathFollower, Status
from mpc_follower.core.metrics import tracking_metrics, TrackingMetrics
from mpc_follower.core.model import exact_step
from mpc_follower.core.mpc import MpcSolver
from mpc_follower.core.scenarios import Scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

FloatArray = NDArray[np.float64]
Plant = Callable[[FloatArray, FloatArray, float], FloatArray]
# A tick's speed limit (m/s, None: none) from the time (s) and the robot's state.
SpeedLimit = Callable[[float, FloatArray], 'float | None']


@dataclass(frozen=True)
class ClosedLoopResult:
    """What happened in a closed-loop run."""

    t: FloatArray                 # (K+1,) time of each state (s)
    states: FloatArray            # (K+1, 3) robot states
    commands: FloatArray          # (K, 2) commands applied over [t_k, t_k+1)
    statuses: tuple[Status, ...]  # (K,)
    cross_track: FloatArray       # (K,) the follower's own signed cross-track error (m)
    tick_times: FloatArray        # (K,) whole-tick time of each compute call (s)
    iterations: FloatArray        # (K,) solver iterations
    goal_reached: bool
    metrics: TrackingMetrics      # of the states against the path

    def cross_track_rms_after(self, t_settle: float) -> float:
        """RMS of the follower's cross-track error over ticks after ``t_settle`` (m)."""
        sel = self.t[:-1] >= t_settle
        return float(np.sqrt(np.mean(self.cross_track[sel] ** 2))) if np.any(sel) else 0.0


def run_closed_loop(cfg: MpcConfig, path: ArrayLike, start: ArrayLike, duration: float,
                    solver: MpcSolver | None = None, plant: Plant = exact_step,
                    stop_at_goal: bool = True, sim: SimParams | None = None,
                    substeps: int = 1, *, goal_yaw: float | None = None,
                    speed_limit: SpeedLimit | None = None) -> ClosedLoopResult:
    """
    Drive ``plant`` from ``start`` along ``path`` with a ``PathFollower``, tick by tick.

    Parameters
    ----------
    cfg : MpcConfig
        The controller's configuration (its dt is the tick).
    path : array_like, shape (M, 2) or (M, 3)
        The path (m, m[, rad]).
    start : array_like, shape (3,)
        The robot's start state (m, m, rad).
    duration : float
        The most simulated time to run (s).
    solver : MpcSolver, optional
        The follower's solver (default: ``LinearMpc``).
    plant : callable
        ``plant(x, u, dt)``: the next state (default: the exact zero-order-hold unicycle).
    stop_at_goal : bool
        End the run at the tick that reports the goal.
    sim : SimParams, optional
        Drive a ``UnicycleSim`` with these parameters instead of ``plant``: each tick the
        follower gets its measured pose and twist, stamped with the tick's time (``now``),
        and the command is sent at that time (it takes effect after the sim's dead time).
    substeps : int
        With ``sim``: sim steps per tick (a plant closer to continuous time).
    goal_yaw : float, optional
        The goal heading (rad; ``PathFollower.set_path``); None: none.
    speed_limit : callable, optional
        ``speed_limit(t, x)``: each tick's speed limit (m/s, or None) for ``compute``.

    Returns
    -------
    ClosedLoopResult
        States, commands, statuses and tick figures of every tick, and tracking metrics.

    """
    follower = PathFollower(cfg, solver=solver)
    follower.set_path(path, goal_yaw=goal_yaw)
    x = np.asarray(start, dtype=float).copy()
    steps = int(round(duration / cfg.dt))
    states, cmds, statuses, cte, ticks, iters = [x], [], [], [], [], []
    robot = UnicycleSim(sim, x) if sim is not None else None
    for k in range(steps):
        limit = None if speed_limit is None else speed_limit(k * cfg.dt, x)
        if robot is None:
            cmd = follower.compute(x) if limit is None else \
                follower.compute(x, speed_limit=limit)
            x = np.asarray(plant(x, cmd.u, cfg.dt), dtype=float)
        else:
            odom = robot.measure()
            t = k * cfg.dt
            cmd = follower.compute(odom.pose, twist=odom.twist, stamp=t, now=t,
                                   speed_limit=limit)
            for _ in range(substeps):
                robot.step(cmd.u, cfg.dt / substeps)
            x = np.array(robot.state.pose)
        states.append(x)
        cmds.append(cmd.u)
        statuses.append(cmd.status)
        cte.append(cmd.cross_track_error)
        ticks.append(cmd.solve_time)
        iters.append(cmd.iterations)
        if stop_at_goal and cmd.status is Status.GOAL_REACHED:
            break
    states_arr = np.array(states)
    t = cfg.dt * np.arange(len(states_arr))
    metrics = tracking_metrics(t, states_arr, path, goal_tolerance=cfg.xy_goal_tolerance)
    return ClosedLoopResult(t=t, states=states_arr, commands=np.array(cmds).reshape(-1, 2),
                            statuses=tuple(statuses), cross_track=np.array(cte),
                            tick_times=np.array(ticks), iterations=np.array(iters),
                            goal_reached=follower.goal_reached, metrics=metrics)


def run_scenario(scenario: Scenario, solver: MpcSolver | None = None, plant: Plant = exact_step,
                 config: MpcConfig | None = None, sim: SimParams | None = None,
                 substeps: int = 1) -> ClosedLoopResult:
    """
    Run a scenario (``scenarios.make_scenario``) with ``run_closed_loop``.

    ``solver``, ``plant``, ``config``, ``sim`` and ``substeps`` replace the defaults and the
    scenario's own configuration; returns the ``ClosedLoopResult``.
    """
    return run_closed_loop(config or scenario.config, scenario.path, scenario.start,
                           scenario.duration, solver=solver, plant=plant, sim=sim,
                           substeps=substeps)
