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
The whole drive-train story in process: excite a lagging base, identify it, track with that.

A base with a 0.15 s dead time and 0.25 s lags (noisy odometry twist at 50 Hz) is driven
through ``excitation_plan`` at 20 Hz; ``identify`` fits the recorded commands and twist; the
figure-eight is then tracked with the values it found. The tracking must be within three
times that of the same path without delay and lag (issue 11), and the estimates within 20 %
or 0.02 s of the truth.
"""

import numpy as np

from mpc_follower.core.closed_loop import run_scenario
from mpc_follower.core.excitation import excitation_plan, plan_command, plan_duration
from mpc_follower.core.identification import identify
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.core.sim import SimParams, UnicycleSim

DELAY, LAG = 0.15, 0.25
CMD_DT, SIM_DT = 0.05, 0.02     # s: 20 Hz commands, 50 Hz odometry


def excite_and_record(params: SimParams) -> tuple[np.ndarray, ...]:
    """Drive the plan on the sim; return command times, commands, odometry times, twists."""
    plan = excitation_plan(0.3, 1.0, step_duration=2.0, rest_duration=1.5, area_radius=1.0)
    robot = UnicycleSim(params)
    cmd_t, cmds, odom_t, twists = [], [], [], []
    command, t = (0.0, 0.0), 0.0
    for k in range(int(round((plan_duration(plan) + 1.0) / SIM_DT))):
        t = k * SIM_DT
        if k % int(round(CMD_DT / SIM_DT)) == 0:
            command = plan_command(plan, t, command, CMD_DT)
            cmd_t.append(t)
            cmds.append(command)
        robot.step(np.array(command), SIM_DT)
        odom = robot.measure()
        odom_t.append(t + SIM_DT)
        twists.append(odom.twist)
    return np.array(cmd_t), np.array(cmds), np.array(odom_t), np.array(twists)


def test_tracking_with_the_values_identify_found():
    base = SimParams(input_delay=DELAY, linear_time_constant=LAG, angular_time_constant=LAG,
                     twist_noise_std=(0.01, 0.02), seed=7)
    found = identify(*excite_and_record(base))
    assert found.identified, found
    delay = max(0.0, found.delay)
    taus = found.linear.time_constant, found.angular.time_constant
    print(f'\n[identified] delay {delay:.3f} s, time constants {taus[0]:.3f} / '
          f'{taus[1]:.3f} s (truth {DELAY} / {LAG} / {LAG})')
    assert abs(delay - DELAY) <= max(0.2 * DELAY, 0.02)
    for tau in taus:
        assert abs(tau - LAG) <= max(0.2 * LAG, 0.02)

    scenario = make_scenario('figure_eight')
    plant = SimParams(input_delay=DELAY, linear_time_constant=LAG, angular_time_constant=LAG)
    ideal = run_scenario(scenario, sim=SimParams(), substeps=10)
    told = run_scenario(scenario, sim=plant, substeps=10, config=scenario.config.replace(
        input_delay=delay, linear_time_constant=taus[0], angular_time_constant=taus[1]))
    rms_ideal = ideal.cross_track_rms_after(scenario.settle_time)
    rms_told = told.cross_track_rms_after(scenario.settle_time)
    print(f'[identified] figure-eight cross-track RMS: {rms_told * 1e3:.3f} mm with the '
          f'identified values, {rms_ideal * 1e3:.3f} mm without delay and lag')
    assert told.goal_reached
    assert rms_told <= 3.0 * rms_ideal, (rms_told, rms_ideal)
