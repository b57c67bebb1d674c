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
The drive train per axis over DDS: the sim node runs it, the controller node is told it.

The figure-eight in lockstep (``lockstep_helpers``) with the real ``sim`` at ten steps a
tick: a base that drives 0.9 and turns 0.8 of its commands, ignores commands under 0.02 m/s
and 0.05 rad/s, has dead times of 0.05 s (v) and 0.15 s (w), lags of 0.2 s and brakes v at
0.5 m/s^2 (the sim node's parameters of the same names). Told all of it (the same
parameters), the controller reaches the goal and tracks within half the cross-track RMS of
the controller told only the lags and the common dead time.
"""

from __future__ import annotations

from lockstep_helpers import run_lockstep
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from test_controller_closed_loop import config_params
from test_drive_train_node import settled_rms

from mpc_follower.core.scenarios import make_scenario

SIM_RATE = 200.0              # Hz of simulated time: ten steps a tick
# s of wall time a run may take: a deadline only (on a loaded machine a run went at 0.17x
# real time: 21 s of simulated time in the 120 s of the default budget).
BUDGET = 600.0
LAGS = {'linear_time_constant': 0.2, 'angular_time_constant': 0.2, 'input_delay': 0.15}
DRIVE_TRAIN = {**LAGS, 'linear_delay': 0.05, 'linear_gain': 0.9, 'angular_gain': 0.8,
               'linear_deadband': 0.02, 'angular_deadband': 0.05, 'max_linear_decel': 0.5}


def test_the_node_told_the_drive_train_tracks_the_sim_nodes_base(domain_id, node_processes):
    scenario = make_scenario('figure_eight')
    base = config_params(scenario.config)
    results = {}
    for name, told in (('told all', DRIVE_TRAIN), ('told lags', LAGS)):
        run = run_lockstep(domain_id, node_processes, start=scenario.start,
                           dt=scenario.config.dt, controller={**base, **told},
                           path={'shape': scenario.path_shape}, sim=DRIVE_TRAIN,
                           sim_rate=SIM_RATE, duration=scenario.duration,
                           budget=BUDGET)
        node_processes.stop_all()
        results[name] = (run, settled_rms(run, scenario.settle_time))
    print('\n[drive model] figure-eight over DDS, cross-track RMS: ' + ', '.join(
        f'{name} {rms * 1e3:.2f} mm' for name, (_, rms) in results.items()))
    told_all, rms_all = results['told all']
    assert told_all.t_goal is not None
    assert rms_all < 0.5 * results['told lags'][1], results
