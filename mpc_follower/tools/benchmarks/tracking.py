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
Tracking: the cross-track error of the shared scenarios after their settle time.

The ``seed`` and ``figure_eight`` scenarios (core.scenarios) run in process with a given
solver; core.metrics measures the error against the scenario's path.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from mpc_follower.core.closed_loop import run_scenario
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.scenarios import make_scenario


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


def tracking_table(rows: Sequence[TrackingRow]) -> str:
    """Format the tracking rows as a markdown table."""
    lines = ['| scenario | solver | N | cross-track RMS mm | max mm | after s | samples | '
             'goal |', '|---|---|---:|---:|---:|---:|---:|---|']
    for r in rows:
        lines.append(f'| {r.scenario} | {r.solver} | {r.horizon} | {r.rms_m * 1e3:.3f} | '
                     f'{r.max_m * 1e3:.3f} | {r.settle_time:g} | {r.samples} | '
                     f'{"yes" if r.goal_reached else "NO"} |')
    return '\n'.join(lines)
