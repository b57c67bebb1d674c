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
The follower's tick time in closed loop: ``PathFollower.compute`` timed lap after lap.

``compute`` (projection, reference window, QP update and solve: the whole tick) is timed
with ``time.perf_counter_ns`` (and the thread's CPU time) in closed loop with the exact
zero-order-hold unicycle (or a ``UnicycleSim`` with a drive train, for the lag rows), after
``WARMUP_TICKS`` untimed ticks; the goal tick is not counted. ``TimingRow`` holds the
statistics of one configuration.
"""

from __future__ import annotations

from dataclasses import dataclass
import gc
import time
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.follower import Command, PathFollower, Status
from mpc_follower.core.model import exact_step
from mpc_follower.core.mpc import LinearMpc, MpcProblem, MpcSolution
from mpc_follower.core.sim import SimParams, UnicycleSim

FloatArray = NDArray[np.float64]

HORIZONS = (10, 20, 50, 100)
POINTS = (1000, 100000)
WARMUP_TICKS = 60
# The drive train of the lag rows (s): the controller is told it, the plant has it.
LAG_DELAY, LAG_TAU = 0.15, 0.25


@dataclass(frozen=True)
class TimingRow:
    """Tick-time statistics of one configuration (ms)."""

    solver: str
    horizon: int
    points: int
    ticks: int
    p50_ms: float
    p99_ms: float
    p99_steady_ms: float     # p99 without the first second of each lap (start from rest)
    cpu_p99_ms: float        # p99 of the thread's CPU time in the tick (no preemption)
    max_ms: float
    mean_ms: float
    solver_p50_ms: float     # MpcSolution.solve_time: the solver call only
    solver_p99_ms: float
    command_p50_ms: float    # Command.solve_time: the follower's own tick time
    iterations_p50: float    # solver iterations per tick
    iterations_max: int
    not_ok: int              # ticks with a status other than ok (fallback, failure)
    completed: float         # share of the lap driven before the goal (per repeat, min)


class TimedSolver:
    """Wrap a solver and record the solve time each ``MpcSolution`` reports."""

    def __init__(self, inner: Any) -> None:
        """Wrap ``inner`` (anything with ``solve`` and ``reset``)."""
        self.inner = inner
        self.times: list[float] = []

    def solve(self, problem: MpcProblem) -> MpcSolution:
        """Solve with the wrapped solver and record its solve time."""
        sol = self.inner.solve(problem)
        self.times.append(sol.solve_time)
        return sol

    def reset(self) -> None:
        """Reset the wrapped solver."""
        self.inner.reset()


def resample(path: FloatArray, points: int) -> FloatArray:
    """Resample a polyline (M, 2) to ``points`` points evenly spaced in arc length."""
    seg = np.hypot(*np.diff(path[:, :2], axis=0).T)
    s = np.concatenate(([0.0], np.cumsum(seg)))
    s_new = np.linspace(0.0, s[-1], points)
    return np.column_stack([np.interp(s_new, s, path[:, 0]), np.interp(s_new, s, path[:, 1])])


def path_length(path: FloatArray) -> float:
    """Return the arc length of a polyline (m)."""
    return float(np.hypot(*np.diff(path[:, :2], axis=0).T).sum())


def nmpc_factory() -> Callable[[MpcConfig], Any]:
    """Return the CasADi NMPC's constructor (imports casadi; ImportError if missing)."""
    from mpc_follower.tools.nmpc_baseline import CasadiNmpc, import_casadi
    import_casadi()
    return CasadiNmpc


def drive(follower: PathFollower, start: FloatArray, dt: float, max_ticks: int,
          record: list[tuple[int, int, Command]] | None = None,
          sim: SimParams | None = None) -> float:
    """
    Drive the exact unicycle from ``start`` until the goal; return the progress reached.

    With ``record``, the wall time of each ``compute`` (ns, perf_counter_ns), the CPU time
    of this thread in it (ns, thread_time_ns: leaves out preemption by other processes) and
    its Command are appended (the goal tick is not recorded). With ``sim``, the plant is a
    ``UnicycleSim`` (a drive train) and the follower gets its twist too.
    """
    x = start.copy()
    robot = UnicycleSim(sim, start) if sim is not None else None
    twist = None
    progress = 0.0
    stopped = 0
    for _ in range(max_ticks):
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        cmd = follower.compute(x) if robot is None else follower.compute(x, twist=twist)
        elapsed = time.perf_counter_ns() - t0
        cpu = time.thread_time_ns() - c0
        if cmd.status is Status.GOAL_REACHED:
            return cmd.path_length
        if record is not None:
            record.append((elapsed, cpu, cmd))
        progress = max(progress, cmd.progress)
        stopped = stopped + 1 if Status.is_stop(cmd.status) else 0
        if stopped > 20:
            break
        if robot is None:
            x = exact_step(x, cmd.u, dt)
        else:
            state = robot.step(cmd.u, dt)
            x, twist = np.array(state.pose), np.array(state.twist)
    return progress


def time_config(solver_name: str, make_solver: Callable[[MpcConfig], Any], cfg: MpcConfig,
                path: FloatArray, start: FloatArray, repeats: int,
                sim: SimParams | None = None) -> TimingRow:
    """Warm up, then time ``repeats`` closed-loop laps of one configuration (plant ``sim``)."""
    timed = TimedSolver(make_solver(cfg))
    follower = PathFollower(cfg, solver=timed)
    follower.set_path(path)
    length = path_length(path)
    max_ticks = int(3.0 * length / (cfg.desired_linear_vel * cfg.dt)) + 200
    drive(follower, start, cfg.dt, WARMUP_TICKS, sim=sim)
    record: list[tuple[int, int, Command]] = []
    steady: list[int] = []
    completed = 1.0
    timed.times.clear()
    skip = int(round(1.0 / cfg.dt))
    for _ in range(repeats):
        follower.reset()
        gc.collect()
        first = len(record)
        progress = drive(follower, start, cfg.dt, max_ticks, record, sim=sim)
        completed = min(completed, progress / length)
        steady.extend(r[0] for r in record[first + skip:])
    ms = np.array([r[0] for r in record], dtype=float) / 1e6
    cpu_ms = np.array([r[1] for r in record], dtype=float) / 1e6
    steady_ms = np.array(steady or [0], dtype=float) / 1e6
    solver_ms = np.array(timed.times or [0.0]) * 1e3
    iterations = np.array([r[2].iterations for r in record])
    return TimingRow(solver=solver_name, horizon=cfg.horizon, points=len(path),
                     ticks=len(ms), p50_ms=float(np.percentile(ms, 50)),
                     p99_ms=float(np.percentile(ms, 99)),
                     p99_steady_ms=float(np.percentile(steady_ms, 99)),
                     cpu_p99_ms=float(np.percentile(cpu_ms, 99)), max_ms=float(ms.max()),
                     mean_ms=float(ms.mean()), solver_p50_ms=float(np.median(solver_ms)),
                     solver_p99_ms=float(np.percentile(solver_ms, 99)),
                     command_p50_ms=float(np.median([r[2].solve_time for r in record])) * 1e3,
                     iterations_p50=float(np.median(iterations)),
                     iterations_max=int(iterations.max()),
                     not_ok=sum(r[2].status is not Status.OK for r in record),
                     completed=completed)


def lag_rows(cfg: MpcConfig, path: FloatArray, start: FloatArray, repeats: int
             ) -> list[TimingRow]:
    """Time ``cfg`` with the lag states on, without and with the dead time, plant alike."""
    rows = []
    for name, delay in (('linear+lag', 0.0), ('linear+delay+lag', LAG_DELAY)):
        lagged = cfg.replace(input_delay=delay, linear_time_constant=LAG_TAU,
                             angular_time_constant=LAG_TAU)
        sim = SimParams(input_delay=delay, actuator_time_constant=LAG_TAU)
        rows.append(time_config(name, LinearMpc, lagged, path, start, repeats, sim=sim))
    # Every drive-train option on (issue 16): per-axis dead times, lags, gains, deadbands,
    # braking bounded apart, the measured twist blended; the plant alike.
    full = cfg.replace(input_delay=LAG_DELAY, linear_delay=0.1, linear_time_constant=LAG_TAU,
                       angular_time_constant=LAG_TAU, linear_gain=0.9, angular_gain=0.8,
                       linear_deadband=0.02, angular_deadband=0.05,
                       max_linear_decel=0.5 * cfg.max_linear_accel,
                       max_angular_decel=0.5 * cfg.max_angular_accel)
    sim = SimParams(input_delay=LAG_DELAY, linear_delay=0.1, actuator_time_constant=LAG_TAU,
                    linear_gain=0.9, angular_gain=0.8, linear_deadband=0.02,
                    angular_deadband=0.05)
    rows.append(time_config('linear+drive-train', LinearMpc, full, path, start, repeats,
                            sim=sim))
    return rows


def estimate_lap_time(make_solver: Callable[[MpcConfig], Any], cfg: MpcConfig,
                      path: FloatArray, start: FloatArray) -> float:
    """Estimate the wall time of one lap (s) from a short untimed run."""
    follower = PathFollower(cfg, solver=make_solver(cfg))
    follower.set_path(path)
    drive(follower, start, cfg.dt, 5)
    t0 = time.perf_counter()
    drive(follower, start, cfg.dt, 20)
    per_tick = (time.perf_counter() - t0) / 20
    return per_tick * path_length(path) / (cfg.desired_linear_vel * cfg.dt)


def timing_table(rows: Sequence[TimingRow]) -> str:
    """Format the timing rows as a markdown table."""
    lines = ['| solver | N | path points | ticks | p50 ms | p99 ms | max ms | mean ms | '
             'p99 after 1 s | CPU p99 | solver p50 / p99 ms | iterations p50 / max | not ok | '
             'lap done |',
             '|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    for r in rows:
        lines.append(f'| {r.solver} | {r.horizon} | {r.points:,} | {r.ticks} | '
                     f'{r.p50_ms:.3f} | {r.p99_ms:.3f} | {r.max_ms:.3f} | {r.mean_ms:.3f} | '
                     f'{r.p99_steady_ms:.3f} | {r.cpu_p99_ms:.3f} | '
                     f'{r.solver_p50_ms:.3f} / {r.solver_p99_ms:.3f} | '
                     f'{r.iterations_p50:g} / {r.iterations_max} | {r.not_ok} | '
                     f'{100.0 * r.completed:.0f}% |')
    return '\n'.join(lines)
