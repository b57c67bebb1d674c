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
Subscriptions taken by the tick (nodes/polled.py), over DDS.

The executor never runs them (no callback, no wake-up), ``take`` returns every message that
came, oldest first, with its reception time, and ``QosWatch`` reports the publishers they
cannot hear (another type, incompatible QoS) once each. The probes spin the executor the nodes
spin (``events=False``: the EventsExecutor would call the never-called callback). The
controller's own use of them is tested through its behaviour everywhere else
(test_controller_node, test_tf_node, ...) and here: a wrong-typed odometry publisher and a
volatile ``/tf_static`` publisher are reported.
"""

from __future__ import annotations

import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data, QoSProfile,
                       ReliabilityPolicy)
from rclpy.serialization import serialize_message
from rclpy.time import Time
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from test_controller_node import (controller_params, LATCHED, LINE, path_msg, ProbeSim,
                                  WAIT, wait_matched)

from mpc_follower.nodes.polled import (PolledSubscription, QosWatch, received_time,
                                       TakenByTheTick, type_name)

DEPTH = 50
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                 reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)


def odometry(x: float) -> Odometry:
    """Return an odometry message at x."""
    msg = Odometry()
    msg.pose.pose.position.x = x
    return msg


def take_until(probe: TestNode, polled: PolledSubscription, count: int,
               timeout: float = WAIT) -> list:
    """Spin the probe and take from ``polled`` until ``count`` messages came (or timeout)."""
    taken: list = []
    deadline = time.monotonic() + timeout
    while len(taken) < count and time.monotonic() < deadline:
        probe.spin_once(0.01)
        got, error = polled.take()
        assert error is None, error
        taken.extend(got)
    return taken


def test_taken_in_order_with_reception_times_and_never_called(domain_id):
    """Every message waits for take (the callback group never runs), oldest first."""
    with TestNode(domain_id, events=False) as probe:
        polled = PolledSubscription(probe.node, Odometry, 'odom', QOS, TakenByTheTick())
        pub = probe.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        assert probe.wait_for_subscribers(pub, timeout=WAIT)
        assert polled.take() == ([], None)
        before = time.time_ns()
        for i in range(30):
            pub.publish(odometry(float(i)))
        # The executor spins meanwhile: a callback would raise (the group never executes).
        taken = take_until(probe, polled, 30)
        assert [m.pose.pose.position.x for m, _ in taken] == [float(i) for i in range(30)]
        stamps = [r for _, r in taken]
        assert all(before <= r <= time.time_ns() for r in stamps), stamps
        assert stamps == sorted(stamps)
        assert polled.topic == '/odom'
        assert polled.type_name == 'nav_msgs/msg/Odometry'
        # The queue holds at most its depth (KEEP_LAST): a take after a burst returns at most
        # that many, the newest, in order; the last one always comes.
        for i in range(3 * DEPTH):
            pub.publish(odometry(float(i)))
        probe.spin_for(0.5)
        first, error = polled.take()
        assert error is None and 0 < len(first) <= DEPTH, (len(first), error)
        taken = first
        while taken[-1][0].pose.pose.position.x < 3 * DEPTH - 1:
            more = take_until(probe, polled, 1)
            assert more, 'the last message of the burst never came'
            taken += more
        xs = [m.pose.pose.position.x for m, _ in taken]
        assert xs == sorted(xs) and xs[-1] == 3 * DEPTH - 1


def test_undeserializable_bytes_lose_no_other_message(domain_id):
    """
    Truncated bytes among good messages: the good ones come, in order, and the take goes on.

    Fast DDS drops what it cannot deserialize; where the take raises instead, the messages
    taken before are returned with the error and the rest come at the next take.
    """
    with TestNode(domain_id, events=False) as probe:
        polled = PolledSubscription(probe.node, Odometry, 'odom', QOS, TakenByTheTick())
        pub = probe.create_publisher(Odometry, 'odom', qos_profile_sensor_data)
        assert probe.wait_for_subscribers(pub, timeout=WAIT)
        pub.publish(odometry(0.0))
        pub.publish(serialize_message(odometry(1.0))[:40])   # truncated: cannot deserialize
        pub.publish(odometry(2.0))
        taken: list = []
        errors: list = []
        deadline = time.monotonic() + WAIT
        while not (taken and taken[-1][0].pose.pose.position.x == 2.0) and \
                time.monotonic() < deadline:
            probe.spin_once(0.01)
            got, error = polled.take()
            taken += got
            errors += [error] if error is not None else []
        assert [m.pose.pose.position.x for m, _ in taken] == [0.0, 2.0]
        assert len(errors) <= 1, errors


def test_received_time_on_the_node_clock():
    """The middleware's system-clock reception time, unless on simulated time or unknown."""
    now = Time(nanoseconds=2_000_000_000)
    assert received_time(1_500_000_000, now, sim_time=False).nanoseconds == 1_500_000_000
    assert received_time(1_500_000_000, now, sim_time=True) == now
    assert received_time(0, now, sim_time=False) == now
    assert received_time(2_500_000_000, now, sim_time=False) == now   # after the tick: now
    assert type_name(Path) == 'nav_msgs/msg/Path'


def test_qos_watch_reports_each_unheard_publisher_once(domain_id):
    """Another type and incompatible QoS are reported once per publisher, then not again."""
    with TestNode(domain_id, events=False) as probe, \
            TestNode(domain_id, 'other_process', events=False) as other:
        group = TakenByTheTick()
        watch = QosWatch(probe.node, period=0.0)
        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.TRANSIENT_LOCAL)
        watch.add(PolledSubscription(probe.node, Odometry, 'odom', QOS, group))
        watch.add(PolledSubscription(probe.node, Path, 'latched', reliable, group))
        probe.create_publisher(Odometry, 'odom', 10)           # heard: nothing to say
        other.create_publisher(Twist, 'odom', 10)              # another type (a participant
        # has one type per topic: another one publishes it)
        probe.create_publisher(Path, 'latched', QoSProfile(   # best effort, volatile
            depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
        warnings: list[str] = []
        assert probe.wait_for(lambda: warnings.extend(watch.check_next()) or
                              len(warnings) >= 2, WAIT), warnings
        for _ in range(10):
            warnings.extend(watch.check_next())
        assert len(warnings) == 2, warnings
        assert any("'/odom' offers the type 'geometry_msgs/msg/Twist'" in w for w in warnings)
        assert any("'/latched' offers incompatible QoS" in w for w in warnings)


@pytest.mark.timeout(120)
def test_controller_reports_publishers_its_tick_cannot_hear(domain_id, node_processes):
    """A Twist on odom and a volatile /tf_static are logged once each; the robot drives on."""
    tf2_msgs = pytest.importorskip('tf2_msgs.msg')
    with TestNode(domain_id, events=False) as probe, \
            TestNode(domain_id, 'other_process', events=False) as other:
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        path_pub.publish(path_msg(LINE))
        sim = ProbeSim(probe)
        proc = node_processes.start('controller', params=controller_params())
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        other.create_publisher(Twist, 'odom', 10)
        wrong_type = "'/odom' offers the type 'geometry_msgs/msg/Twist'"
        assert probe.wait_for(lambda: wrong_type in proc.output(), WAIT), proc.output()
        probe.create_publisher(tf2_msgs.TFMessage, '/tf_static', QoSProfile(depth=1))
        assert probe.wait_for(lambda: "'/tf_static' offers incompatible QoS" in proc.output(),
                              WAIT), proc.output()
        moving = len(sim.cmds.messages)
        assert probe.wait_for(lambda: any(abs(m.twist.linear.x) > 0.05
                                          for m in sim.cmds.messages[moving:]), WAIT)
        assert proc.output().count(wrong_type) == 1, proc.output()
