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
Late ticks: a controller set to 20 Hz that gets to run at 14 Hz still reaches the goal.

A busy computer delays the controller's timer; its model still steps 0.05 s a tick. Here
the sim runs in lockstep (``lockstep_helpers``) with holds every 1/14 s of simulated time,
so the controller (``controller_frequency`` 20, ``use_sim_time``) ticks once per hold: 14
commands per simulated second, each planned as if the next came 0.05 s later. The
figure-eight and the seed path must reach the goal. The tests count the commands per
simulated second, so that a run that did not tick late cannot pass.
"""

from __future__ import annotations

from lockstep_helpers import LockstepRun, run_lockstep
import numpy as np
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from test_controller_closed_loop import config_params

from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.scenarios import make_scenario

LATE_RATE = 14.0      # Hz of simulated time: the ticks the controller gets


def commands_per_second(run: LockstepRun) -> float:
    """Return the commands per simulated second from the start to the goal."""
    assert run.t_goal is not None
    inside = (run.cmd_t >= run.t_start) & (run.cmd_t <= run.t_goal)
    return float(np.count_nonzero(inside)) / (run.t_goal - run.t_start)


@pytest.mark.parametrize('name', ['figure_eight', 'seed'])
def test_late_ticks_still_reach_the_goal(name, domain_id, node_processes):
    """At 14 ticks per simulated second instead of 20, the run still reaches the goal."""
    scenario = make_scenario(name)
    assert scenario.config.controller_frequency == 20.0
    run = run_lockstep(domain_id, node_processes, start=scenario.start, dt=1.0 / LATE_RATE,
                       controller=config_params(scenario.config),
                       path={'shape': scenario.path_shape},
                       sim=dict(scenario.sim_params), sim_rate=LATE_RATE,
                       budget=600.0, duration=scenario.duration)
    assert run.t_goal is not None, f'goal not reached in {scenario.duration} s\n' \
        f'{run.statuses[-5:]}'
    rate = commands_per_second(run)
    errors = tracking_errors(run.poses, run.path).cross_track
    rms = float(np.sqrt(np.mean(errors[run.settled(scenario.settle_time)] ** 2)))
    print(f'\n[late ticks] {name}: {rate:.1f} commands per simulated second, goal at '
          f'{run.t_goal - run.t_start:.1f} s, cross-track RMS {rms * 1e3:.2f} mm')
    assert abs(rate - LATE_RATE) <= 1.0, rate
    assert all(status != 'no_progress' for _, status in run.statuses)
