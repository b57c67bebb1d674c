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
time in lockstep: the sim publishes ``/clock`` and holds it at every controller tick until
the command stamped for that tick has come (``lockstep``, stamped ``cmd_vel`` both ways),
and every node uses ``use_sim_time:=true``. Every tick then gets its command however loaded
the machine is (a hold that outlasts ``lockstep_timeout`` would be logged and counted), and
the run goes as fast as the round trip allows. The sim steps at 20 Hz, one step a tick, as
the in-process loop does, so both runs see the same poses at the same ticks. The probe
records ``odom`` (stamped with simulated time), ``cmd_vel`` and the controller's
``/diagnostics`` (to cut the run at the goal).

The converged cross-track RMS (``core.metrics``: after the error stays under 5 cm for 2 s)
must match the in-process closed loop (``core.closed_loop``) on the same scenario, run on
the very path the controller received (after the message round trip), within
``RMS_TOLERANCE``, and the trajectories tick by tick within ``MAX_DEVIATION``: in lockstep
both see the same odometry at the same ticks.
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from lockstep_helpers import lockstep_sim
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

SIM_RATE = 20.0        # Hz of simulated time: one step per tick, as in process
# Lockstep makes the runs agree to 1e-13 m on an idle machine. Under load the controller
# may lose odometry (best effort) and predict from an older sample: that moves the run by
# up to millimetres at the start, hardly once it follows (the prediction then uses the
# command the sim applied).
RMS_TOLERANCE = 0.1    # relative
MAX_DEVIATION = 0.01   # m between the two trajectories at the same tick


def config_params(cfg) -> dict:
    """Return an MpcConfig as controller parameters (tuples as lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in cfg.as_dict().items()}


@pytest.mark.parametrize('name', ['seed', 'figure_eight'])
def test_closed_loop_over_dds_matches_in_process(name, domain_id, node_processes):
    """Track the scenario through three processes as well as the in-process core does."""
    scenario = make_scenario(name)
    tick_ns = int(round(scenario.config.dt * 1e9))
    with TestNode(domain_id) as probe:
        # Deep reader queues: DDS fills them while the probe's executor lags behind.
        odom = probe.subscribe(Odometry, 'odom', 10_000)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 10_000)
        path = probe.subscribe(Path, 'path', LATCHED)
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        # The sim and the controller start together (their start-ups overlap); the record
        # starts at the start: the probe subscribed first, and the path comes once it hears
        # all three.
        sim = node_processes.start('sim', params=lockstep_sim(scenario.start,
                                                              scenario.config.dt, SIM_RATE))
        controller = node_processes.start('controller', params={
            **config_params(scenario.config), 'use_sim_time': True,
            'enable_stamped_cmd_vel': True, 'use_collision_detection': False})
        procs = [sim]
        assert probe.wait_for(lambda: len(odom) > 0, WAIT), node_processes.describe()
        # The probe hears the controller before the path starts the run (in lockstep the
        # run takes a few seconds only: a late match would miss most of it).
        assert probe.wait_for_publishers(cmds, timeout=WAIT), controller.describe()
        assert probe.wait_for_publishers(diag, timeout=WAIT), controller.describe()
        procs += [controller,
                  node_processes.start('path_publisher', params={'shape': scenario.path_shape})]
        assert probe.wait_for(lambda: path.last is not None, WAIT), node_processes.describe()
        received_path, _ = conversions.path_to_array(path.last)
        # A deadline only: each tick is a round trip of a few milliseconds.
        budget = scenario.duration + 2 * WAIT

        def goal() -> bool:
            return diag.last is not None and \
                diagnostics_of(diag.last)[2].get('status') == 'goal_reached'

        reached = probe.wait_for(lambda: goal() or not all(p.running() for p in procs),
                                 budget) and goal()
        assert reached, f'goal not reached\n{node_processes.describe()}'
        t_goal = conversions.time_msg_to_seconds(diag.last.header.stamp)
        # What DDS delivered up to the goal, taken from the queues too.
        assert probe.wait_for(lambda: conversions.time_msg_to_seconds(
            odom.last.header.stamp) >= t_goal and conversions.time_msg_to_seconds(
            cmds.last.header.stamp) >= t_goal, WAIT), node_processes.describe()
    assert sim.stop() == 0, sim.describe()
    summary = next((line.split('lockstep: ')[-1] for line in sim.output().splitlines()
                    if ' holds, ' in line), None)
    assert summary is not None, sim.describe()

    # Each command stamped with its tick of simulated time, one per tick (the probe, not in
    # the loop, may miss some under load), from the controller's first tick (its timer may
    # fire twice on its first clock) to the goal.
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                       for m in cmds.messages])
    stamps = stamps[stamps >= stamps[0] + 2 * tick_ns]
    assert stamps.size > 0.2 * scenario.duration / scenario.config.dt, stamps.size
    np.testing.assert_array_equal(stamps % tick_ns, 0)
    assert np.all(np.diff(stamps) > 0), 'a tick commanded twice'

    # Odometry at the ticks (the in-process loop's samples; under load the probe may miss
    # some, so both runs are measured on the ticks it has).
    odom_ns = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                        for m in odom.messages])
    at_tick = odom_ns % tick_ns == 0
    odom_ns = odom_ns[at_tick]
    poses = np.array([conversions.odometry_to_pose(m)
                      for m, tick in zip(odom.messages, at_tick) if tick])
    twists = np.array([conversions.odometry_to_twist(m)
                       for m, tick in zip(odom.messages, at_tick) if tick])
    ref = run_closed_loop(scenario.config, received_path, scenario.start, scenario.duration)
    core = ref.metrics
    # The tick the run started at: the twist of the first moving sample is the command of
    # the tick before it, one of the in-process run's first commands, which ramp up v by
    # the acceleration bound each tick.
    moving = np.nonzero(np.any(twists != 0.0, axis=1))[0]
    assert moving.size, 'the robot never moved'
    first = moving[0]
    lag = int(np.argmin(np.abs(ref.commands[:20, 0] - twists[first, 0])))
    assert abs(ref.commands[lag, 0] - twists[first, 0]) < 1e-6, (twists[first], lag)
    k = (odom_ns - odom_ns[first]) // tick_ns + lag + 1
    sel = (k >= 0) & (k < len(ref.states)) & (odom_ns * 1e-9 <= t_goal)
    assert np.count_nonzero(sel) > 0.2 * len(ref.states), (np.count_nonzero(sel), len(ref.t))
    dds = tracking_metrics(odom_ns[sel] * 1e-9, poses[sel], received_path,
                           goal_tolerance=scenario.config.xy_goal_tolerance)
    same_ticks = tracking_metrics(ref.t[k[sel]], ref.states[k[sel]], received_path,
                                  goal_tolerance=scenario.config.xy_goal_tolerance)
    # The same trajectory, tick by tick (odometry is a pose after a round trip in doubles).
    deviation = float(np.max(np.hypot(*(poses[sel, :2] - ref.states[k[sel], :2]).T)))

    print(f'\n[controller] closed loop {name} over DDS (lockstep, '
          f'{dds.duration:.1f} s sim; {summary}):')
    for label, m in (('DDS', dds), ('in-process', same_ticks), ('all ticks', core)):
        print(f'[controller]   {label:10s} cross-track RMS converged '
              f'{m.cross_track_rms_converged * 1e3:.3f} mm, max converged '
              f'{m.cross_track_max_converged * 1e3:.2f} mm, RMS overall '
              f'{m.cross_track_rms * 1e3:.2f} mm, converged after {m.convergence_time:.2f} s, '
              f'duration {m.duration:.1f} s, goal {m.goal_reached}')
    report(f'{name} RMS ratio DDS / in-process',
           dds.cross_track_rms_converged / core.cross_track_rms_converged, '')
    print(f'[controller] {name} largest distance between the DDS and in-process '
          f'trajectories over {np.count_nonzero(sel)} ticks: {deviation:.1e} m')

    assert ref.goal_reached and core.goal_reached
    assert dds.goal_reached, dds
    assert dds.cross_track_rms_converged is not None
    assert abs(dds.cross_track_rms_converged - same_ticks.cross_track_rms_converged) <= \
        RMS_TOLERANCE * same_ticks.cross_track_rms_converged, (dds, same_ticks)
    assert deviation < MAX_DEVIATION, deviation
    # Both runs drive the whole path in about the same time.
    assert abs(dds.time_to_goal - core.time_to_goal) < 0.05 * core.time_to_goal + 1.0, \
        (dds.time_to_goal, core.time_to_goal)
