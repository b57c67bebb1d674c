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
Subscriptions whose messages the controller's tick takes, instead of one callback each.

rclpy's executor builds its wait set afresh at every wake-up, walking every subscription,
timer, service and QoS event handler of the node in Python (about 0.2 ms here with the
controller's interface), and it wakes once per message. The controller needs odometry, scans
and transforms only at its ticks, so those subscriptions sit in a callback group the executor
never runs (``TakenByTheTick``): their messages wait in the reader's queue (up to its QoS
depth) and each tick takes all of them, oldest first (``PolledSubscription.take``). The
executor then wakes for the timer (and for paths, parameter requests and ``/clock``) only:
the node does the same work on the same messages, without 50 wake-ups a second for
odometry, 10 for scans and one per ``/tf`` message.

Such subscriptions have no QoS event handlers (they would never run either): ``QosWatch``
checks their publishers on the graph instead, one topic every ``CHECK_PERIOD`` (a graph
query is about 45 us), and warns once per publisher that offers incompatible QoS or another
type, as rclpy's default handlers do (a second or so later than they would).
"""

from __future__ import annotations

import math
import time
from typing import Any

from rclpy.callback_groups import CallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import qos_check_compatible, QoSCompatibility, QoSProfile
from rclpy.time import Time

CHECK_PERIOD = 0.2   # s (monotonic) between two topics' checks in QosWatch


class TakenByTheTick(CallbackGroup):
    """A callback group the executor never runs: its subscriptions are taken by the tick."""

    def can_execute(self, entity: Any) -> bool:
        """Return False: the executor leaves these entities out of its wait set."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Return False: nothing of this group is ever executed by an executor."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Do nothing (nothing began)."""


class PolledSubscription:
    """A subscription on ``node`` whose messages ``take`` returns (no callback, no wake-up)."""

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile,
                 group: TakenByTheTick, raw: bool = False) -> None:
        self.msg_type = msg_type
        self.qos = qos
        self.type_name = type_name(msg_type)
        self.subscription = node.create_subscription(
            msg_type, topic, _never_called, qos, callback_group=group, raw=raw,
            event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))
        # More than the queue can hold is never waiting: a bound that ends a tick's take
        # while a fast publisher keeps sending.
        self._limit = 2 * max(qos.depth, 1)

    @property
    def topic(self) -> str:
        """Return the resolved topic name."""
        return self.subscription.topic_name

    def take(self) -> tuple[list[tuple[Any, int]], Exception | None]:
        """
        Return the messages waiting, oldest first, each with its reception time; and an error.

        The reception time is the system clock's (ns, from the middleware; 0 when it does
        not say): Fast DDS gives the arrival, Cyclone DDS the take (up to a tick later).
        A message that cannot be taken (deserialization) ends the take: the messages taken
        before it are returned with the exception, the rest wait for the next take.
        """
        taken: list[tuple[Any, int]] = []
        sub = self.subscription
        try:
            with sub.handle:
                while len(taken) < self._limit:
                    got = sub.handle.take_message(self.msg_type, sub.raw)
                    if got is None:
                        break
                    msg, info = got
                    taken.append((msg, int(info.get('received_timestamp') or 0)))
        except Exception as exc:  # returned to the caller, which logs it
            return taken, exc
        return taken, None


def received_time(received_ns: int, now: Time, sim_time: bool) -> Time:
    """
    Return when a message taken at ``now`` arrived, on the node clock.

    The middleware's reception time is on the system clock: it is the node clock's unless
    the node runs on simulated time (``sim_time``), where the tick's time stands for it
    (a message taken at a tick came in since the previous one).
    """
    if sim_time or not 0 < received_ns <= now.nanoseconds:
        return now
    return Time(nanoseconds=received_ns, clock_type=now.clock_type)


def type_name(msg_type: Any) -> str:
    """Return a message class's ROS type name, e.g. ``nav_msgs/msg/Odometry``."""
    package = msg_type.__module__.split('.')[0]
    return f'{package}/msg/{msg_type.__name__}'


class QosWatch:
    """Warn (once per publisher) of publishers that the polled subscriptions cannot hear."""

    def __init__(self, node: Node, period: float = CHECK_PERIOD) -> None:
        self._node = node
        self._period = period
        self._last = -math.inf
        self._subscriptions: list[PolledSubscription] = []
        self._next = 0
        self._warned: set[tuple[tuple[int, ...], str, str]] = set()

    def add(self, subscription: PolledSubscription) -> PolledSubscription:
        """Watch the publishers of ``subscription``'s topic; return it."""
        self._subscriptions.append(subscription)
        return subscription

    def check_next(self) -> list[str]:
        """Check the next topic's publishers (one a period); log and return new warnings."""
        now = time.monotonic()
        if not self._subscriptions or now - self._last < self._period:
            return []
        self._last = now
        sub = self._subscriptions[self._next % len(self._subscriptions)]
        self._next += 1
        warnings = []
        for info in self._node.get_publishers_info_by_topic(sub.topic):
            gid = tuple(info.endpoint_gid)
            if info.topic_type != sub.type_name:
                key, text = 'type', (f"a publisher on '{sub.topic}' offers the type "
                                     f"'{info.topic_type}', not '{sub.type_name}': no messages "
                                     'will be received from it')
            else:
                compatible, reason = qos_check_compatible(info.qos_profile, sub.qos)
                if compatible != QoSCompatibility.ERROR:
                    continue
                reason = reason.strip().removeprefix('ERROR: ').rstrip(';')
                key, text = 'qos', (f"a publisher on '{sub.topic}' offers incompatible QoS "
                                    f'({reason}): no messages will be received from it')
            if (gid, sub.topic, key) not in self._warned:
                self._warned.add((gid, sub.topic, key))
                self._node.get_logger().warning(text)
                warnings.append(text)
        return warnings


def _never_called(msg: Any) -> None:   # pragma: no cover - the group is never executed
    raise AssertionError('a polled subscription has no callback')
