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
Benchmark the follower's tick time and tracking against a CasADi/IPOPT nonlinear MPC.

Timing: ``PathFollower.compute`` (projection, reference window, QP update and solve: the whole
tick) is timed with ``time.perf_counter_ns`` in closed loop with the exact zero-order-hold
unicycle, on one lap of the ``figure_eight`` scenario's path resampled to 1,000 and 100,000
points (``path_resolution`` is set to the point spacing, so the follower really holds that
many points), for horizons N = 10, 20, 50, 100; then the same with the NMPC baseline inside
the same follower. Each configuration is warmed up first (untimed ticks), then driven around
the lap ``--repeats`` times (``reset()`` in between); the goal tick is not counted.

Tracking: the shared ``seed`` and ``figure_eight`` scenarios (core.scenarios) run with the
linear MPC and with the NMPC; the cross-track error is measured by core.metrics against the
scenario's path, after the scenario's settle time.

The checks against the targets are computed from the numbers measured in this run and
printed with PASS/FAIL. Everything is printed as markdown tables (for the README).

``--versus TREE [TREE ...]`` compares source trees instead (a checkout of another commit, e.g.
``git worktree add /tmp/base 95c6e37``, and ``.``): the N = 20 lap on the 1,000-point path,
timed as above, in one subprocess per tree and round with ``PYTHONPATH`` at that tree, the
trees alternating (``--rounds``), so that all of them see the same machine load.

This module is the command line; the suites are ``tools.benchmarks`` (``tick_time``,
``tracking``, ``checks``, ``versus``, and ``measure``: the machine's figures). The names a
``--versus`` child imports from here (``make_scenario``, ``resample``, ``path_length``,
``time_config``) stay here for the trees of every commit since the tick-time table.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict
import json
import sys
import time
from typing import Sequence

import numpy as np

from mpc_follower.core.mpc import LinearMpc
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.tools.benchmarks.checks import checks_table, make_checks
from mpc_follower.tools.benchmarks.measure import environment, load_average
from mpc_follower.tools.benchmarks.tick_time import (estimate_lap_time, HORIZONS, LAG_DELAY,
                                                     lag_rows, LAG_TAU, nmpc_factory,
                                                     path_length, POINTS, resample,
                                                     time_config, timing_table, TimingRow,
                                                     WARMUP_TICKS)
from mpc_follower.tools.benchmarks.tracking import tracking, tracking_table, TrackingRow
from mpc_follower.tools.benchmarks.versus import versus

# What a --versus child of this tree imports from this module (see the module docstring).
__all__ = ['build_parser', 'main', 'make_scenario', 'path_length', 'resample', 'time_config']


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = argparse.ArgumentParser(
        prog='benchmark', description=__doc__.strip().split('\n\n')[0],
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument('--quick', action='store_true',
                        help='one lap per configuration and NMPC N <= 50 (about 30 s)')
    parser.add_argument('--repeats', type=int, default=6,
                        help='timed laps per configuration (--quick: 1)')
    parser.add_argument('--horizons', type=int, nargs='+', default=list(HORIZONS),
                        help='horizons N of the linear MPC')
    parser.add_argument('--nmpc-horizons', type=int, nargs='*', default=list(HORIZONS),
                        help='horizons N of the CasADi NMPC (none: skip it)')
    parser.add_argument('--points', type=int, nargs='+', default=list(POINTS),
                        help='path sizes (points) of the timing path')
    parser.add_argument('--nmpc-budget', type=float, default=60.0,
                        help='skip an NMPC horizon whose timed laps would take longer (s)')
    parser.add_argument('--no-tracking', action='store_true',
                        help='skip the tracking comparison')
    parser.add_argument('--no-lag', action='store_true',
                        help='skip the N = 20 rows with the drive-train lag states on '
                        f'(time constants {LAG_TAU:g} s; with and without a {LAG_DELAY:g} s '
                        'dead time; then every drive-train option on: per-axis dead times, '
                        'gains, deadbands, decelerations; the plant has them too)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--strict', action='store_true',
                        help='exit with status 1 when a check fails')
    parser.add_argument('--versus', metavar='TREE', nargs='+',
                        help='only compare the N = 20 tick time of these source trees')
    parser.add_argument('--rounds', type=int, default=5,
                        help='--versus: subprocesses per tree, alternating')
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Run the benchmark and print markdown tables; return the exit status."""
    opts = build_parser().parse_args(args)
    repeats = 1 if opts.quick else opts.repeats
    if opts.versus:
        versus(opts.versus, opts.rounds, repeats)
        return 0
    nmpc_horizons = [n for n in opts.nmpc_horizons if not (opts.quick and n > 50)]
    if repeats < 1 or any(n < 2 for n in opts.horizons + nmpc_horizons) or \
            any(m < 2 for m in opts.points):
        print('benchmark: --repeats must be >= 1, horizons >= 2 and points >= 2',
              file=sys.stderr)
        return 2
    t_start = time.perf_counter()
    make_nmpc = None
    notes: list[str] = []
    if nmpc_horizons or not opts.no_tracking:
        try:
            make_nmpc = nmpc_factory()
        except ImportError as exc:
            notes.append(f'NMPC skipped: {exc}')
            nmpc_horizons = []

    scenario = make_scenario('figure_eight')
    geometry = resample(scenario.path, 20001)  # one lap, dense: the same geometry for all
    length = path_length(geometry)
    start = np.asarray(scenario.start, dtype=float)
    env = environment()
    print('# mpc_follower benchmark\n')
    print(f'python {env["python"]}, numpy {env["numpy"]}, osqp {env["osqp"]}, casadi '
          f'{env["casadi"]}, {env["cpus"]} CPUs ({env["machine"]}); '
          f'{"--quick, " if opts.quick else ""}{repeats} timed lap(s) per configuration '
          f'after {WARMUP_TICKS} warm-up ticks.\n')
    print(f'Tick time of PathFollower.compute (perf_counter_ns, ms) in closed loop on one lap '
          f'of the figure-eight ({length:.2f} m, {scenario.config.desired_linear_vel:g} m/s, '
          f'dt {scenario.config.dt:g} s), path resampled to the given number of points '
          '(path_resolution = spacing). "solver" is the solver call alone '
          '(MpcSolution.solve_time); "p99 after 1 s" leaves out the first second of each lap '
          '(the start from rest); "CPU p99" is the p99 of the CPU time of the tick '
          '(thread_time_ns), which leaves out preemption by other processes; the checks use '
          'the wall-clock p99. "not ok": ticks with status fallback or worse. Load average at '
          f'start {load_average()}.\n', flush=True)

    rows: list[TimingRow] = []
    for m in opts.points:
        path = resample(geometry, m)
        spacing = length / (m - 1)
        for n in opts.horizons:
            cfg = scenario.config.replace(horizon=n, path_resolution=max(spacing, 1e-4))
            rows.append(time_config('linear', LinearMpc, cfg, path, start, repeats))
            if n == 20 and m == min(opts.points) and not opts.no_lag:
                rows.extend(lag_rows(cfg, path, start, repeats))
    few = min(opts.points)
    path = resample(geometry, few)
    for n in nmpc_horizons:
        cfg = scenario.config.replace(horizon=n, path_resolution=length / (few - 1))
        estimate = estimate_lap_time(make_nmpc, cfg, path, start)
        if estimate * repeats > opts.nmpc_budget:
            notes.append(f'NMPC N={n} skipped: about {estimate * repeats:.0f} s for {repeats} '
                         f'lap(s) > --nmpc-budget {opts.nmpc_budget:g} s')
            continue
        rows.append(time_config('nmpc', make_nmpc, cfg, path, start, repeats))
    print('## Tick time\n')
    print(timing_table(rows) + '\n', flush=True)

    track: list[TrackingRow] = []
    if not opts.no_tracking:
        for name in ('seed', 'figure_eight'):
            track.append(tracking(name, 'linear', LinearMpc))
            if make_nmpc is not None:
                track.append(tracking(name, 'nmpc', make_nmpc))
        print('## Tracking (cross-track error against the path, core.metrics, after the '
              "scenario's settle time)\n")
        print(tracking_table(track) + '\n')

    checks = make_checks(rows, track, opts.points, opts.horizons)
    print('## Checks\n')
    print(checks_table(checks) + '\n')
    for note in notes:
        print(f'- {note}')
    failed = sum(not c.passed for c in checks)
    elapsed = time.perf_counter() - t_start
    print(f'{len(checks) - failed} of {len(checks)} checks passed; '
          f'{sum(r.ticks for r in rows)} timed ticks; {elapsed:.0f} s; load average at end '
          f'{load_average()}.')
    if opts.json:
        with open(opts.json, 'w', encoding='utf-8') as f:
            json.dump({'environment': env, 'repeats': repeats, 'quick': opts.quick,
                       'timing': [asdict(r) for r in rows],
                       'tracking': [asdict(t) for t in track],
                       'checks': [asdict(c) for c in checks], 'notes': notes,
                       'elapsed_s': elapsed}, f, indent=2)
    return 1 if opts.strict and failed else 0


if __name__ == '__main__':
    sys.exit(main())
