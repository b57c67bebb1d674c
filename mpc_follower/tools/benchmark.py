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
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
import gc
import json
import os
import platform
import subprocess
import sys
import time
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.closed_loop import run_scenario
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.follower import Command, PathFollower, Status
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.model import exact_step
from mpc_follower.core.mpc import LinearMpc, MpcProblem, MpcSolution
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

FloatArray = NDArray[np.float64]

HORIZONS = (10, 20, 50, 100)
POINTS = (1000, 100000)
WARMUP_TICKS = 60
# Targets (see the checks).
TARGET_N20_RATIO = 1.0  # linear p99 <= NMPC p99 at N = 20 (the 10x target is retired)
TARGET_N20_MS = 0.5              # linear p99 <= 0.5 ms at N = 20
TARGET_N50_MS = 1.0              # linear p99 <= 1 ms at N = 50
LINEAR_SLACK = 1.25              # p50(N_max) / p50(N_min) <= (N_max / N_min) * slack
PATH_RATIO = 1.2                 # p50(100,000 points) / p50(1,000 points) <= 1.2
RMS_RESOLUTION_REL = 0.01       # tracking "no worse": within 1 % of the NMPC RMS ...
RMS_RESOLUTION_ABS = 1e-6       # ... or 1 um (m), whichever is larger
LAG_RATIO = 1.3                  # p50 with the lag states on / off at N = 20 <= 1.3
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


@dataclass(frozen=True)
class TrackingRow:
    """Cross-track error of one controller on one scenario after its settle time (m)."""

    scenario: str
    solver: str
    horizon: int
    rms_m: float
    max_m: float
    settle_time: float
    samples: int
    goal_reached: bool


@dataclass(frozen=True)
class Check:
    """One target, checked against this run's numbers."""

    name: str
    measured: float
    limit: float
    passed: bool
    detail: str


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


def tracking(scenario_name: str, solver_name: str, make_solver: Callable[[MpcConfig], Any]
             ) -> TrackingRow:
    """Run a shared scenario and measure its cross-track error after the settle time."""
    scenario = make_scenario(scenario_name)
    result = run_scenario(scenario, solver=make_solver(scenario.config))
    errors = tracking_errors(result.states, scenario.path).cross_track
    sel = result.t >= scenario.settle_time
    e = errors[sel]
    return TrackingRow(scenario=scenario_name, solver=solver_name,
                       horizon=scenario.config.horizon,
                       rms_m=float(np.sqrt(np.mean(e * e))) if e.size else float('nan'),
                       max_m=float(np.max(np.abs(e))) if e.size else float('nan'),
                       settle_time=scenario.settle_time, samples=int(e.size),
                       goal_reached=bool(result.goal_reached))


def find(rows: Sequence[TimingRow], solver: str, horizon: int, points: int
         ) -> TimingRow | None:
    """Return the row of a configuration, or None if it was not run."""
    for row in rows:
        if (row.solver, row.horizon, row.points) == (solver, horizon, points):
            return row
    return None


def make_checks(rows: Sequence[TimingRow], track: Sequence[TrackingRow],
                points: Sequence[int], horizons: Sequence[int]) -> list[Check]:
    """Compute every target's check from this run's rows."""
    checks: list[Check] = []

    def add(name: str, measured: float, limit: float, detail: str) -> None:
        checks.append(Check(name, measured, limit, bool(measured <= limit), detail))

    few = min(points)
    lin20, nl20 = find(rows, 'linear', 20, few), find(rows, 'nmpc', 20, few)
    if lin20 is not None and nl20 is not None:
        limit = nl20.p99_ms / TARGET_N20_RATIO
        add(f'N=20, {few} pts: linear tick p99 <= NMPC tick p99',
            lin20.p99_ms, limit,
            f'{lin20.p99_ms:.3f} ms vs {nl20.p99_ms:.3f} ms '
            f'(NMPC / linear = {nl20.p99_ms / lin20.p99_ms:.1f}x; on CPU time '
            f'{lin20.cpu_p99_ms:.3f} vs {nl20.cpu_p99_ms:.3f} ms = '
            f'{nl20.cpu_p99_ms / lin20.cpu_p99_ms:.1f}x)')
    for n, target in ((20, TARGET_N20_MS), (50, TARGET_N50_MS)):
        for m in points:
            row = find(rows, 'linear', n, m)
            if row is not None:
                add(f'N={n}, {m} pts: linear tick p99 <= {target:g} ms', row.p99_ms, target,
                    f'{row.p99_ms:.3f} ms (CPU time p99 {row.cpu_p99_ms:.3f} ms)')
    lo_n, hi_n = min(horizons), max(horizons)
    if hi_n > lo_n:
        limit = hi_n / lo_n * LINEAR_SLACK
        for m in points:
            a, b = find(rows, 'linear', lo_n, m), find(rows, 'linear', hi_n, m)
            if a is not None and b is not None:
                ratio = b.p50_ms / a.p50_ms
                add(f'{m} pts: cost at most linear in N: p50(N={hi_n}) / p50(N={lo_n}) <= '
                    f'{hi_n}/{lo_n} x {LINEAR_SLACK:g} = {limit:g}', ratio, limit,
                    f'{b.p50_ms:.3f} / {a.p50_ms:.3f} = {ratio:.2f}')
    many = max(points)
    if many > few:
        for n in horizons:
            a, b = find(rows, 'linear', n, few), find(rows, 'linear', n, many)
            if a is not None and b is not None:
                ratio = b.p50_ms / a.p50_ms
                add(f'N={n}: p50({many} pts) / p50({few} pts) <= {PATH_RATIO:g}', ratio,
                    PATH_RATIO, f'{b.p50_ms:.3f} / {a.p50_ms:.3f} = {ratio:.2f}')
    plain = find(rows, 'linear', 20, few)
    for name in ('linear+lag', 'linear+delay+lag'):
        row = find(rows, name, 20, few)
        if plain is not None and row is not None:
            ratio = row.p50_ms / plain.p50_ms
            add(f'N=20, {few} pts: {name} tick p50 / linear tick p50 <= {LAG_RATIO:g}', ratio,
                LAG_RATIO, f'{row.p50_ms:.3f} / {plain.p50_ms:.3f} = {ratio:.2f}')
    by = {(t.scenario, t.solver): t for t in track}
    for scenario in sorted({t.scenario for t in track}):
        lin, nl = by.get((scenario, 'linear')), by.get((scenario, 'nmpc'))
        if lin is None or nl is None:
            continue
        missed = '' if lin.goal_reached else ', the linear MPC missed the goal'
        # "No worse" up to what a measurement of this kind resolves: 1 % of the NMPC's RMS
        # or 1 um, whichever is larger (both controllers reach the same optimum within ~20 nm
        # on the figure-eight, where that is the cost's own trade-off, not a solver's error).
        allowed = nl.rms_m + max(RMS_RESOLUTION_REL * nl.rms_m, RMS_RESOLUTION_ABS)
        add(f'{scenario}: linear cross-track RMS <= NMPC RMS (after {lin.settle_time:g} s; '
            f'within 1 % or 1 um)',
            lin.rms_m if lin.goal_reached else float('inf'), allowed,
            f'{lin.rms_m * 1e3:.4f} mm vs {nl.rms_m * 1e3:.4f} mm (linear / NMPC = '
            f'{lin.rms_m / nl.rms_m:.3f}x){missed}')
    return checks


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


def tracking_table(rows: Sequence[TrackingRow]) -> str:
    """Format the tracking rows as a markdown table."""
    lines = ['| scenario | solver | N | cross-track RMS mm | max mm | after s | samples | '
             'goal |', '|---|---|---:|---:|---:|---:|---:|---|']
    for r in rows:
        lines.append(f'| {r.scenario} | {r.solver} | {r.horizon} | {r.rms_m * 1e3:.3f} | '
                     f'{r.max_m * 1e3:.3f} | {r.settle_time:g} | {r.samples} | '
                     f'{"yes" if r.goal_reached else "NO"} |')
    return '\n'.join(lines)


def checks_table(checks: Sequence[Check]) -> str:
    """Format the checks as a markdown table with PASS/FAIL."""
    lines = ['| result | target | measured |', '|---|---|---|']
    for c in checks:
        lines.append(f'| {"PASS" if c.passed else "FAIL"} | {c.name} | {c.detail} |')
    return '\n'.join(lines)


def load_average() -> str:
    """Return the 1-minute load average as text (other processes share the CPUs)."""
    try:
        return f'{os.getloadavg()[0]:.2f}'
    except OSError:  # pragma: no cover - not on every platform
        return '?'


def environment() -> dict[str, Any]:
    """Versions and machine, for the record."""
    import osqp
    info = {'python': platform.python_version(), 'machine': platform.machine(),
            'cpus': os.cpu_count(), 'numpy': np.__version__,
            'osqp': getattr(osqp, '__version__', '?')}
    try:
        import casadi
        info['casadi'] = casadi.__version__
    except ImportError:
        info['casadi'] = None
    return info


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
                        'dead time; the plant has them too)')
    parser.add_argument('--json', metavar='FILE', help='also write the results as JSON')
    parser.add_argument('--strict', action='store_true',
                        help='exit with status 1 when a check fails')
    parser.add_argument('--versus', metavar='TREE', nargs='+',
                        help='only compare the N = 20 tick time of these source trees')
    parser.add_argument('--rounds', type=int, default=5,
                        help='--versus: subprocesses per tree, alternating')
    return parser


# One timed lap (as in ``main``) in a subprocess: uses only what benchmark.py has had since
# the tick-time table first appeared, so that older trees can run it too.
_VERSUS_CHILD = """
import json, sys
from dataclasses import asdict
import numpy as np
import mpc_follower
from mpc_follower.core.mpc import LinearMpc
from mpc_follower.tools import benchmark as b
horizon, points, repeats = (int(a) for a in sys.argv[1:4])
sc = b.make_scenario('figure_eight')
geometry = b.resample(sc.path, 20001)
spacing = b.path_length(geometry) / (points - 1)
cfg = sc.config.replace(horizon=horizon, path_resolution=max(spacing, 1e-4))
row = b.time_config('linear', LinearMpc, cfg, b.resample(geometry, points),
                    np.asarray(sc.start, dtype=float), repeats)
print(json.dumps({'source': mpc_follower.__file__, **asdict(row)}))
"""


def versus(trees: Sequence[str], rounds: int, repeats: int, horizon: int = 20,
           points: int = 1000) -> list[list[dict[str, Any]]]:
    """
    Time the same lap for each source tree, alternating; print and return each tree's rows.

    Parameters
    ----------
    trees : sequence of str
        The source trees (directories holding ``mpc_follower/``).
    rounds : int
        Subprocesses per tree; the trees take turns within each round.
    repeats : int
        Timed laps per subprocess.
    horizon : int
        The horizon N timed.
    points : int
        The timing path's number of points.

    Returns
    -------
    list of list of dict
        Per tree, one dict per round: ``TimingRow``'s fields (ms) and the ``source`` file
        imported (to show which tree ran).

    """
    results: list[list[dict[str, Any]]] = [[] for _ in trees]
    for r in range(rounds):
        for i, tree in enumerate(trees):
            root = os.path.abspath(tree)
            env = dict(os.environ, PYTHONPATH=root)
            out = subprocess.run(
                [sys.executable, '-c', _VERSUS_CHILD, str(horizon), str(points), str(repeats)],
                env=env, cwd=root, capture_output=True, text=True, check=True).stdout
            row = json.loads(out.strip().splitlines()[-1])
            results[i].append(row)
            print(f'round {r + 1} {tree}: p50 {row["p50_ms"]:.4f} ms, p99 {row["p99_ms"]:.4f} '
                  f'ms, CPU p99 {row["cpu_p99_ms"]:.4f} ms ({row["ticks"]} ticks, '
                  f'{row["source"]})', flush=True)
    print(f'\nN = {horizon}, {points} points, {rounds} rounds x {repeats} laps; median over '
          'rounds:\n\n| tree | p50 (ms) | p99 (ms) | CPU p99 (ms) |\n|---|---|---|---|')
    for tree, rows in zip(trees, results):
        figures = (np.median([r[key] for r in rows]) for key in ('p50_ms', 'p99_ms', 'cpu_p99_ms'))
        print(f'| {tree} | ' + ' | '.join(f'{f:.4f}' for f in figures) + ' |')
    return results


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


def lag_rows(cfg: MpcConfig, path: FloatArray, start: FloatArray, repeats: int
             ) -> list[TimingRow]:
    """Time ``cfg`` with the lag states on, without and with the dead time, plant alike."""
    rows = []
    for name, delay in (('linear+lag', 0.0), ('linear+delay+lag', LAG_DELAY)):
        lagged = cfg.replace(input_delay=delay, linear_time_constant=LAG_TAU,
                             angular_time_constant=LAG_TAU)
        sim = SimParams(input_delay=delay, actuator_time_constant=LAG_TAU)
        rows.append(time_config(name, LinearMpc, lagged, path, start, repeats, sim=sim))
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


if __name__ == '__main__':
    sys.exit(main())
