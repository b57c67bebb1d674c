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
Dead time and lag over DDS: the controller node told the drive train, or not.

The figure-eight (``core.scenarios``) in lockstep (``lockstep_helpers``) with the real
``sim`` at ten steps a tick: a base with a 0.15 s dead time and a 0.25 s first-order lag on
both axes (``input_delay``, ``linear_time_constant``, ``angular_time_constant`` of the sim).
The controller told the true values (the same three parameters) must track within twice the
cross-track RMS of the same harness without delay and lag (after the scenario's settling
time, to the goal); not told (the parameters 0) it does worse. The figures of the three runs
are printed side by side (``pytest -s``). What the drive-train model does with values that
are off is a property of the core, tested in process where a run costs a tenth: told the
values ``identify`` finds (test_core_identified_tracking.py), told values 20 % too large
(test_core_delay.py).

The run without delay and lag has the drive-train monitor on (the controller's default), and
is also the monitor's ideal base of test_drive_train_monitor_node.py: no mismatch, nothing
applied (so its commands are those of the monitor off), checked at the goal (one run instead of
two start-ups and runs of the same nodes).
"""

from __future__ import annotations

from lockstep_helpers import LockstepRun, run_lockstep
import numpy as np
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from test_controller_closed_loop import config_params
from test_drive_train_monitor_node import assert_nothing_applied

from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.metrics import tracking_errors
from mpc_follower.core.paths import straight_line
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.nodes.controller_inputs import ControllerInputs
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.path_intake import PreparedPath

DELAY, LAG = 0.15, 0.25       # s: the simulated base's dead time and lag (both axes)
# Ten sim steps a tick: the base closer to continuous time, as the core's test_core_delay.py
# runs it (one step a tick would stair-case the lag the controller models continuously:
# there the aware run is 1.68 mm, eight times the ideal, in process and over DDS alike).
SIM_RATE = 200.0              # Hz of simulated time
# s of wall time a run may take: a deadline only (on a loaded machine a run went at 0.17x
# real time: 21 s of simulated time in the 120 s of the default budget).
BUDGET = 600.0


def drive_train(delay: float, lag: float) -> dict[str, float]:
    """Return the three drive-train parameters (sim and controller use the same names)."""
    return {'input_delay': delay, 'linear_time_constant': lag, 'angular_time_constant': lag}


def settled_rms(run: LockstepRun, settle_time: float) -> float:
    """Return the cross-track RMS (m) from ``settle_time`` s after the start to the goal."""
    errors = tracking_errors(run.poses, run.path).cross_track
    return float(np.sqrt(np.mean(errors[run.settled(settle_time)] ** 2)))


def test_the_node_compensates_delay_and_lag(domain_id, node_processes):
    """Told the drive train, the node tracks the lagging base about as well as an ideal one."""
    scenario = make_scenario('figure_eight')
    # The configured drive train alone (the monitor's estimate not applied): told against
    # not told (test_drive_train_monitor_node.py runs the default, the estimate applied).
    base = config_params(scenario.config.replace(apply_drive_train_estimate=False))
    # The ideal base with the default (the estimate applied): the monitor finds nothing to
    # apply there (asserted at the goal), so it drives as with the estimate off.
    monitored = config_params(scenario.config)
    assert monitored['apply_drive_train_estimate'] is True
    lagging = drive_train(DELAY, LAG)
    runs = {
        'no delay/lag': (monitored, {}),
        'aware': ({**base, **lagging}, lagging),
        'unaware': (base, lagging),
    }
    results: dict[str, tuple[LockstepRun, float]] = {}
    for name, (controller, sim) in runs.items():
        run = run_lockstep(domain_id, node_processes, start=scenario.start,
                           dt=scenario.config.dt, controller=controller,
                           path={'shape': scenario.path_shape}, sim=sim,
                           sim_rate=SIM_RATE, duration=scenario.duration,
                           budget=BUDGET)
        node_processes.stop_all()
        results[name] = (run, settled_rms(run, scenario.settle_time))

    print(f'\n[drive train] figure-eight over DDS in lockstep, base with dead time {DELAY} s '
          f'and lag {LAG} s (v and w); cross-track RMS from {scenario.settle_time:g} s:')
    for name, (run, value) in results.items():
        goal = f'goal at {run.t_goal - run.t_start:.1f} s' if run.t_goal is not None \
            else 'goal not reached'
        print(f'[drive train]   {name:13s} {value * 1e3:7.2f} mm  ({goal})')

    # The monitor on the ideal base: no mismatch, nothing applied, not warned.
    assert_nothing_applied(results['no delay/lag'][0])
    ideal = results['no delay/lag'][1]
    aware = results['aware'][1]
    assert results['no delay/lag'][0].t_goal is not None
    assert results['aware'][0].t_goal is not None
    assert aware <= 2.0 * ideal, (aware, ideal)
    assert results['unaware'][1] > aware, (results['unaware'][1], aware)


class _Log:
    """A logger that takes every call."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def test_the_commands_in_flight_carry_over_to_a_new_paths_follower():
    """A new path's follower predicts through the commands the node sent before it came."""
    cfg = MpcConfig(input_delay=DELAY, linear_time_constant=LAG, angular_time_constant=LAG)
    first, second = straight_line(length=5.0), straight_line(length=6.0)
    inputs = ControllerInputs(PathFollower(cfg), NodeSettings(), _Log())
    inputs.follower.set_path(first)
    sent = [(0.05 * k, 0.02 * k, 0.01 * k) for k in range(60)]   # 3 s of commands
    for t, v, w in sent:
        inputs.sent(t, v, w, answer=False)
    follower = PathFollower(cfg)
    follower.set_path(second)
    assert inputs.take_path(PreparedPath(second, 'odom', follower=follower), cfg)
    assert inputs.follower is follower
    pose, now = np.array([0.5, 0.0, 0.0]), 3.0
    carried = follower.compute(pose, twist=(1.0, 0.5), stamp=now - 0.05, now=now)
    # The same follower told every command sent: the same prediction, to the bit.
    told = PathFollower(cfg)
    told.set_path(second)
    for t, v, w in sent:
        told.commanded(t, v, w)
    expected = told.compute(pose, twist=(1.0, 0.5), stamp=now - 0.05, now=now)
    np.testing.assert_array_equal(carried.in_flight, expected.in_flight)
    assert (carried.v, carried.w) == (expected.v, expected.w)
    # Driven ahead by the commands in flight (not from rest): the dead time's travel.
    assert carried.in_flight[-1, 0] - pose[0] > 0.1
    # Without them (a fresh follower) the prediction differs.
    fresh = PathFollower(cfg)
    fresh.set_path(second)
    assert not np.array_equal(fresh.compute(pose, twist=(1.0, 0.5), stamp=now - 0.05,
                                            now=now).in_flight, carried.in_flight)
