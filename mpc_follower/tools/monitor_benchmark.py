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
The drive-train monitor's figures: its estimates against the truth, its cost on the ideal plant.

``python -m mpc_follower.tools.monitor_benchmark`` prints (1) the estimates per axis against
distance driven on the RPP benchmark's legged plant (``core.latency_benchmark.LEGGED``) along
its S-curve, told nothing (the monitor applied, the default); (2) the figure-eight and the far
start on the ideal ``core.sim`` plant (its twist measured, noise off) with the monitor applied
and with it off: RMS cross-track after convergence, the convergence time, and whether the
commands are bit-identical; (3) the monitor's cost a tick beside the follower's (wall time,
median and p99 of one run). All else on sim time. See docs/rpp_benchmark.md.
"""

from __future__ import annotations

import argparse
import time
from typing import Iterator, Sequence

import numpy as np

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain_monitor import DriveTrainEstimate, MonitoredDriveTrain
from mpc_follower.core.follower import PathFollower, Status
from mpc_follower.core.latency_benchmark import (CONTROL_DT, LEGGED, PLANT_SUBSTEPS,
                                                 s_curve_path, SEED)
from mpc_follower.core.metrics import tracking_metrics
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim
from mpc_follower.tools.rpp_benchmark import project_config

DISTANCES = (0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0)   # m driven at which the estimates print


def _loop(params: SimParams, cfg: MpcConfig, path: np.ndarray, start: Sequence[float],
          duration: float, dt: float, substeps: int
          ) -> Iterator[tuple[float, np.ndarray, np.ndarray, DriveTrainEstimate, Status]]:
    """Follow ``path`` over ``core.sim``; yield (t, pose, command, estimate, status) a tick."""
    sim = UnicycleSim(params)
    sim.reset(start)
    follower = PathFollower(cfg)
    follower.set_path(path)
    monitor = MonitoredDriveTrain(cfg)
    for k in range(int(round(duration / dt))):
        t = k * dt
        state = sim.state
        pose = np.array(state.pose)
        cmd = follower.compute(pose, twist=np.array(state.twist), stamp=t, now=t)
        estimate = monitor.step(follower, t, cmd.u, state.twist, t)
        yield t, pose, cmd.u, estimate, cmd.status
        if cmd.status is Status.GOAL_REACHED:
            return
        for _ in range(substeps):
            sim.step(cmd.u, dt / substeps)


def estimate_rows(seed: int = SEED) -> list[str]:
    """Return the legged plant's estimates against distance driven (S-curve, told nothing)."""
    truth = (LEGGED.linear_delay, LEGGED.linear_time_constant, LEGGED.linear_gain,
             LEGGED.angular_delay, LEGGED.angular_time_constant, LEGGED.angular_gain)
    lines = [f'{"m":>5} {"t":>6}  {"v delay":>7} {"v tau":>6} {"v gain":>6}  {"w delay":>7} '
             f'{"w tau":>6} {"w gain":>6}  worst off',
             f'{"truth":>5} {"":>6}  ' + '  '.join(
                 ' '.join(f'{x:{w}.3f}' for x, w in zip(truth[i:i + 3], (7, 6, 6)))
                 for i in (0, 3))]
    marks = list(DISTANCES)
    for t, _, _, e, _ in _loop(LEGGED.sim_params(seed), project_config(), s_curve_path(),
                               (0.0, 0.0, 0.0), 60.0, CONTROL_DT, PLANT_SUBSTEPS):
        if not marks or e.distance < marks[0]:
            continue
        marks.pop(0)
        values = (e.linear.delay, e.linear.time_constant, e.linear.gain, e.angular.delay,
                  e.angular.time_constant, e.angular.gain)
        off = max((abs(v - x) / x for v, x in zip(values, truth)), key=lambda o: (o == o, o))
        lines.append(f'{e.distance:5.1f} {t:6.1f}  ' + '  '.join(
            ' '.join(f'{x:{w}.3f}' for x, w in zip(values[i:i + 3], (7, 6, 6)))
            for i in (0, 3)) + f'  {100 * off:5.1f} %')
    return lines


def ideal_rows() -> list[str]:
    """Return the figure-eight and far start on the ideal plant, the monitor on and off."""
    lines = [f'{"scenario":<13} {"monitor":<8} {"rms_conv_mm":>11} {"converged_s":>11} '
             f'{"goal":>5} {"ticks":>6}  identical']
    for name in ('figure_eight', 'far_start'):
        sc = make_scenario(name)
        runs = {}
        for label, cfg in (('applied', sc.config),
                           ('off', sc.config.replace(apply_drive_train_estimate=False))):
            rows = list(_loop(SimParams(), cfg, sc.path, sc.start, sc.duration, cfg.dt, 1))
            t = np.array([r[0] for r in rows])
            poses = np.array([r[1] for r in rows])
            m = tracking_metrics(t, poses, sc.path, goal_tolerance=cfg.xy_goal_tolerance)
            runs[label] = (np.array([r[2] for r in rows]), m, rows[-1][4])
        same = np.array_equal(runs['applied'][0], runs['off'][0])
        for label, (cmds, m, status) in runs.items():
            conv = m.convergence_time
            lines.append(f'{name:<13} {label:<8} {1000 * m.cross_track_rms_converged:11.3f} '
                         f'{conv if conv is not None else float("nan"):11.2f} '
                         f'{"yes" if status is Status.GOAL_REACHED else "no":>5} '
                         f'{len(cmds):6d}  {"yes" if same else "NO"}')
    return lines


def tick_cost() -> list[str]:
    """Return the monitor's step cost beside the follower's tick (the baseline), one run."""
    sc = make_scenario('figure_eight')
    cfg = sc.config
    sim = UnicycleSim(SimParams(input_delay=0.15, linear_time_constant=0.25,
                                angular_time_constant=0.25))
    sim.reset(sc.start)
    follower = PathFollower(cfg)
    follower.set_path(sc.path)
    monitor = MonitoredDriveTrain(cfg)
    ticks, steps = [], []
    for k in range(int(round(sc.duration / cfg.dt))):
        t = k * cfg.dt
        state = sim.state
        start = time.perf_counter()
        cmd = follower.compute(np.array(state.pose), twist=np.array(state.twist), stamp=t,
                               now=t)
        middle = time.perf_counter()
        monitor.step(follower, t, cmd.u, state.twist, t)
        ticks.append(middle - start)
        steps.append(time.perf_counter() - middle)
        if cmd.status is Status.GOAL_REACHED:
            break
        for _ in range(10):
            sim.step(cmd.u, cfg.dt / 10)
    lines = [f'{"per tick (figure-eight, 0.15 s + 0.25 s base)":<46} {"median us":>9} '
             f'{"p99 us":>8}']
    for label, values in (('follower.compute (baseline)', ticks),
                          ('monitor step (+ applied_config)', steps)):
        v = 1e6 * np.array(values)
        lines.append(f'{label:<46} {np.median(v):9.0f} {np.percentile(v, 99):8.0f}')
    return lines


def main(args: Sequence[str] | None = None) -> int:
    """Print the estimates against the truth, then the ideal plant's runs."""
    parser = argparse.ArgumentParser(prog='monitor_benchmark',
                                     description=__doc__.strip().split('\n\n')[0])
    parser.add_argument('--seed', type=int, default=SEED, help='seed of the plant noise')
    opts = parser.parse_args(args)
    print('\n'.join(estimate_rows(opts.seed)))
    print()
    print('\n'.join(ideal_rows()))
    print()
    print('\n'.join(tick_cost()))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
