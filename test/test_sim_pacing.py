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
The sim's command pacing over DDS: a late controller holds the simulated clock.

A probe plays a controller that answers late: after each command it sleeps (wall clock)
before it reads ``/clock`` again and sends the next. With ``command_pacing`` the sim's clock
never runs further than that from the command last sent; without it (the default, so tests
of late ticks can make them) the clock runs on by the sleep times the real-time factor.
Asserted on simulated time, not on wall-clock durations.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import Twist
import pytest
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from rosgraph_msgs.msg import Clock

from mpc_follower.conversions import time_msg_to_seconds

RATE = 40.0                # Hz of the sim: a step is 25 ms of simulated time
PACING = 0.1               # s of simulated time
RTF = 8.0
LATE = 0.1                 # s (wall) the probe's controller takes to answer: 0.8 s of sim time
ANSWERS = 15
QUIET = 0.02               # s (wall) without a /clock message: the queue is read


def late_controller_leads(domain_id: int, node_processes, **params) -> list[float]:
    """Return, per command, how far the clock ran past the clock seen when it was sent."""
    sim = node_processes.start('sim', params={
        'rate': RATE, 'publish_clock': True, 'real_time_factor': RTF, 'cmd_timeout': 0.0,
        'publish_scan': False, **params})
    leads = []
    with TestNode(domain_id) as probe:
        clock = probe.subscribe(Clock, '/clock', 1000)
        pub = probe.create_publisher(Twist, 'cmd_vel', 10)
        assert probe.wait_for_subscribers(pub, 1, 60), sim.describe()
        assert probe.wait_for(lambda: len(clock) >= 5, 60), sim.describe()
        sent_at = None
        for _ in range(ANSWERS + 1):
            # Read what came: until nothing more comes for QUIET s (at most a second).
            for _ in range(int(1.0 / QUIET)):
                before = len(clock)
                probe.spin_for(QUIET)
                if len(clock) == before:
                    break
            seen = time_msg_to_seconds(clock.last.clock)
            if sent_at is not None:
                leads.append(seen - sent_at)
            pub.publish(Twist())
            sent_at = seen
            time.sleep(LATE)       # the controller is late: nothing is read meanwhile
    assert sim.stop() == 0, sim.describe()
    return leads


def test_a_paced_sim_holds_its_clock_for_a_late_controller(domain_id, node_processes):
    leads = late_controller_leads(domain_id, node_processes, command_pacing=PACING,
                                  pacing_timeout=30.0)
    print('clock ahead of the last command, paced (s of sim time):', leads)
    assert len(leads) == ANSWERS
    # From the second command on (the first came while the sim did not pace yet): received
    # at most a pacing after it was sent (the sim held meanwhile), then held again a pacing
    # after that, a step of slack each.
    assert max(leads[1:]) <= 2 * PACING + 2 / RATE + 1e-6, leads
    assert min(leads) >= 0.0


def test_an_unpaced_sim_runs_ahead_of_a_late_controller(domain_id, node_processes):
    leads = late_controller_leads(domain_id, node_processes)
    print('clock ahead of the last command, unpaced (s of sim time):', leads)
    # The default: late ticks stay late (0.8 s of sim time a sleep at full speed).
    assert max(leads) > 2 * PACING + 2 / RATE, leads


@pytest.mark.parametrize('params, reason', [
    ({'command_pacing': 0.1, 'lockstep': True, 'publish_clock': True},
     'command_pacing: needs publish_clock:=true and lockstep:=false'),
    ({'command_pacing': -1.0, 'publish_clock': True}, 'command_pacing: must be >= 0'),
])
def test_pacing_parameters_are_checked(domain_id, node_processes, params, reason):
    sim = node_processes.start('sim', params=params)
    assert sim.wait(timeout=60.0) == 1, sim.describe()
    assert reason in sim.output(), sim.describe()
