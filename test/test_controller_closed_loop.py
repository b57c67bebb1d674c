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
Closed loop over DDS: ``controller`` + ``sim`` + ``path_publisher``, three processes.

Each scenario (``core.scenarios``: the seed's sine and the figure-eight) runs on simulated
time: the sim publishes ``/clock`` at ``REAL_TIME_FACTOR`` times real time (4x for the
seed, 2x for the figure-eight) and every node uses ``use_sim_time:=true``, so the seed's
~195 s run takes under a minute of wall time and
the controller still ticks at 20 Hz of simulated time. The probe records ``odom`` (stamped
with simulated time) and the controller's ``/diagnostics`` (to cut the run at the goal).

The converged cross-track RMS (``core.metrics``: after the error stays under 5 cm for 2 s)
must be within 20 % of the in-process closed loop (``core.closed_loop``) on the same
scenario, run on the very path the controller received (after the message round trip).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from test_controller_node import diagnostics_of, LATCHED, report, WAIT

from mpc_follower import conversions
from mpc_follower.core.closed_loop import run_closed_loop
from mpc_follower.core.metrics import tracking_metrics
from mpc_follower.core.scenarios import make_scenario

# Simulated time runs this many times faster than the wall clock. The figure-eight's ticks
# are the tightest (0.5 m/s, N = 20): at 2x a tick has 25 ms of wall time, enough on a
# loaded 2-core machine running the other tests beside it.
REAL_TIME_FACTOR = {'seed': 4.0, 'figure_eight': 2.0}
SIM_RATE = 50.0        # Hz of simulated time
RMS_TOLERANCE = 0.2    # relative


def config_params(cfg) -> dict:
    """Return an MpcConfig as controller parameters (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.as_dict().items()}


@pytest.mark.parametrize('name', ['seed', 'figure_eight'])
def test_closed_loop_over_dds_matches_in_process(name, domain_id, node_processes):
    """Track the scenario through three processes as well as the in-process core does."""
    scenario = make_scenario(name)
    rtf = REAL_TIME_FACTOR[name]
    x0, y0, yaw0 = scenario.start
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom', 100)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 50)
        path = probe.subscribe(Path, 'path', LATCHED)
        cmds = probe.subscribe(Twist, 'cmd_vel', 100)
        # The sim first, and the probe hearing it, so that the record starts at the start.
        procs = [node_processes.start('sim', params={
            'initial_x': x0, 'initial_y': y0, 'initial_yaw': yaw0, 'rate': SIM_RATE,
            'publish_clock': True, 'real_time_factor': rtf})]
        assert probe.wait_for(lambda: len(odom) > 0, WAIT), node_processes.describe()
        procs += [
            node_processes.start('path_publisher', params={'shape': scenario.path_shape}),
            node_processes.start('controller', params={
                **config_params(scenario.config), 'use_sim_time': True}),
        ]
        assert probe.wait_for(lambda: path.last is not None, WAIT), node_processes.describe()
        received_path, _ = conversions.path_to_array(path.last)
        wall_start = time.monotonic()
        budget = scenario.duration / rtf + 2 * WAIT

        def goal() -> bool:
            return diag.last is not None and \
                diagnostics_of(diag.last)[2].get('status') == 'goal_reached'

        reached = probe.wait_for(lambda: goal() or not all(p.running() for p in procs),
                                 budget) and goal()
        wall = time.monotonic() - wall_start
        assert reached, f'goal not reached in {wall:.0f} s\n{node_processes.describe()}'
        t_goal = conversions.time_msg_to_seconds(diag.last.header.stamp)

    # Commands per second of simulated time, between two diagnostics (stamped on sim time).
    first, last = len(diag) // 10, len(diag) - 1
    sim_span = conversions.time_msg_to_seconds(diag.messages[last].header.stamp) - \
        conversions.time_msg_to_seconds(diag.messages[first].header.stamp)
    n_cmds = sum(diag.times[first] < t <= diag.times[last] for t in cmds.times)
    rate = n_cmds / sim_span
    report(f'{name}: command rate on sim time x{rtf:g} (controller_frequency '
           f'{scenario.config.controller_frequency:g} Hz)', rate, 'Hz')
    assert abs(rate - scenario.config.controller_frequency) < \
        0.1 * scenario.config.controller_frequency, f'{rate:.2f} Hz'

    t = np.array([conversions.time_msg_to_seconds(m.header.stamp) for m in odom.messages])
    poses = np.array([conversions.odometry_to_pose(m) for m in odom.messages])
    # From the last sample at the start pose (the sim runs before the controller starts)
    # to the goal (the in-process run stops there too).
    moved = np.nonzero(np.any(np.abs(poses - scenario.start) > 1e-6, axis=1))[0]
    assert moved.size, 'the robot never moved'
    keep = (np.arange(t.size) >= max(moved[0] - 1, 0)) & (t <= t_goal)
    dds = tracking_metrics(t[keep], poses[keep], received_path,
                           goal_tolerance=scenario.config.xy_goal_tolerance)
    ref = run_closed_loop(scenario.config, received_path, scenario.start, scenario.duration)
    core = ref.metrics

    print(f'\n[controller] closed loop {name} over DDS (sim time x{rtf:g}, '
          f'{wall:.1f} s wall, {dds.duration:.1f} s sim):')
    for label, m in (('DDS', dds), ('in-process', core)):
        print(f'[controller]   {label:10s} cross-track RMS converged '
              f'{m.cross_track_rms_converged * 1e3:.3f} mm, max converged '
              f'{m.cross_track_max_converged * 1e3:.2f} mm, RMS overall '
              f'{m.cross_track_rms * 1e3:.2f} mm, converged after {m.convergence_time:.2f} s, '
              f'duration {m.duration:.1f} s, goal {m.goal_reached}')
    report(f'{name} RMS ratio DDS / in-process',
           dds.cross_track_rms_converged / core.cross_track_rms_converged, '')

    assert ref.goal_reached and core.goal_reached
    assert dds.goal_reached, dds
    assert dds.cross_track_rms_converged is not None
    assert abs(dds.cross_track_rms_converged - core.cross_track_rms_converged) <= \
        RMS_TOLERANCE * core.cross_track_rms_converged, (dds, core)
    # Both runs drive the whole path in about the same time.
    assert abs(dds.time_to_goal - core.time_to_goal) < 0.05 * core.time_to_goal + 1.0, \
        (dds.time_to_goal, core.time_to_goal)
