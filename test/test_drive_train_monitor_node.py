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
The controller node's drive-train monitor over DDS: on /diagnostics, warned, applied.

The figure-eight in lockstep (``lockstep_helpers``) with the real ``sim`` at ten steps a
tick, for ``DRIVEN`` s of simulated time (most of the figure; the goal is not awaited). A
base with 0.15 s dead time and 0.25 s lag on both axes, the controller told nothing (its
defaults: the estimate applied): the diagnostics carry the estimates (within 20 % of the
truth) and the mismatch, the log warns, and the estimate is applied. The ideal base: no
mismatch, nothing applied (``assert_nothing_applied``, asserted on the ideal run of
test_drive_train_node.py, to the goal: the same nodes on the same base, started once).
"""

from __future__ import annotations

from lockstep_helpers import LockstepRun, run_lockstep
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from test_controller_closed_loop import config_params

from mpc_follower.core.scenarios import make_scenario

DELAY, LAG = 0.15, 0.25       # s: the simulated base's dead time and lag (both axes)
SIM_RATE = 200.0              # Hz of simulated time
DRIVEN = 20.0                 # s of simulated time from the path on


def within(text: str, truth: float, share: float = 0.2) -> bool:
    return abs(float(text) - truth) <= share * truth


def assert_nothing_applied(run: LockstepRun) -> None:
    """Assert that the monitor found the base as configured: no mismatch, nothing applied."""
    d = run.last_diagnostics
    assert d['drive_train_mismatch'] == '', d
    assert float(d['angular_delay_applied']) == 0.0, d
    assert float(d['linear_time_constant_applied']) == 0.0, d
    assert float(d['angular_time_constant_applied']) == 0.0, d
    assert 'the drive train is not the configured one' not in run.controller_output


def test_the_monitor_reports_warns_and_applies(domain_id, node_processes):
    scenario = make_scenario('figure_eight')
    base = config_params(scenario.config)
    assert base['apply_drive_train_estimate'] is True
    lagging = run_lockstep(domain_id, node_processes, start=scenario.start,
                           dt=scenario.config.dt, controller=base,
                           path={'shape': scenario.path_shape},
                           sim={'input_delay': DELAY, 'linear_time_constant': LAG,
                                'angular_time_constant': LAG},
                           sim_rate=SIM_RATE, duration=DRIVEN, budget=600.0)
    print(f'\n[monitor] lagging base: {lagging.last_diagnostics}')
    d = lagging.last_diagnostics
    for axis in ('linear', 'angular'):
        assert within(d[f'{axis}_delay_estimate'], DELAY), d
        assert within(d[f'{axis}_time_constant_estimate'], LAG), d
        assert abs(float(d[f'{axis}_gain_estimate']) - 1.0) < 0.1, d
    assert 'base lags 0.2' in d['drive_train_mismatch'], d
    assert 'configured 0' in d['drive_train_mismatch'], d
    assert within(d['angular_delay_applied'], DELAY), d
    assert within(d['angular_time_constant_applied'], LAG), d
    assert 'the drive train is not the configured one: ' in lagging.controller_output
    assert '(applied: dead times 0.1' in lagging.controller_output
