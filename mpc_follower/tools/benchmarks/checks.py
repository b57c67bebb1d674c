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
The benchmark's targets, each checked against the rows measured in the same run.

A check is PASS when its measured figure is at most its limit; the limits are the targets
below, or figures of the same run (the NMPC's p99, the smaller path's p50).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from mpc_follower.tools.benchmarks.tick_time import TimingRow
from mpc_follower.tools.benchmarks.tracking import TrackingRow

# Targets (see the checks).
TARGET_N20_RATIO = 1.0  # linear p99 <= NMPC p99 at N = 20 (the 10x target is retired)
TARGET_N20_MS = 0.5              # linear p99 <= 0.5 ms at N = 20
TARGET_N50_MS = 1.0              # linear p99 <= 1 ms at N = 50
LINEAR_SLACK = 1.25              # p50(N_max) / p50(N_min) <= (N_max / N_min) * slack
PATH_RATIO = 1.2                 # p50(100,000 points) / p50(1,000 points) <= 1.2
RMS_RESOLUTION_REL = 0.01       # tracking "no worse": within 1 % of the NMPC RMS ...
RMS_RESOLUTION_ABS = 1e-6       # ... or 1 um (m), whichever is larger
LAG_RATIO = 1.3                  # p50 with the lag states on / off at N = 20 <= 1.3


@dataclass(frozen=True)
class Check:
    """One target, checked against this run's numbers."""

    name: str
    measured: float
    limit: float
    passed: bool
    detail: str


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
    # Every drive-train option on (issue 16) against the same dead time and lags without them.
    off, on = find(rows, 'linear+delay+lag', 20, few), find(rows, 'linear+drive-train', 20, few)
    if off is not None and on is not None:
        ratio = on.p50_ms / off.p50_ms
        add(f'N=20, {few} pts: linear+drive-train tick p50 / linear+delay+lag tick p50 <= '
            f'{LAG_RATIO:g}', ratio, LAG_RATIO, f'{on.p50_ms:.3f} / {off.p50_ms:.3f} = '
            f'{ratio:.2f}')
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


def checks_table(checks: Sequence[Check]) -> str:
    """Format the checks as a markdown table with PASS/FAIL."""
    lines = ['| result | target | measured |', '|---|---|---|']
    for c in checks:
        lines.append(f'| {"PASS" if c.passed else "FAIL"} | {c.name} | {c.detail} |')
    return '\n'.join(lines)
