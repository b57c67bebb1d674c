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
One end of a bond (bond/msg/Status on a topic), Nav2's heartbeat with its lifecycle manager.

The protocol as bondcpp implements it (ros/bond_core, branch ros2, ``bondcpp/src/bond.cpp``
and ``bond/BondSM.sm``), so that either of bondcpp and bondpy is the other end. Each end
publishes its Status (``id`` the bond's, ``instance_id`` its own, ``active``) every
``heartbeat_period`` s while waiting for its sister or alive, and ``active: false`` every
``DEAD_PUBLISH_PERIOD`` while it waits for the sister to acknowledge a break. States:

- waiting: the sister's first active Status forms the bond (alive); none within
  ``connect_timeout`` s, or an inactive one, is death;
- alive: each active Status of the sister resets the heartbeat timeout; an inactive one, or
  (unless ``disable_heartbeat_timeout``) none within ``heartbeat_timeout`` s, is death; a
  break sends ``active: false`` and waits for the sister's;
- awaiting the sister's death: her inactive Status, or ``disconnect_timeout`` s, is death;
- dead: final; the timers stop.

One difference: the heartbeat timeout is armed when the bond forms (bondcpp and bondpy arm it
at the sister's second heartbeat, so a sister that dies after one is never timed out).

As nav2_util::LifecycleNode (navigation2 1.3.13) uses it: the bond id is the node's name, the
period is ``bond_heartbeat_period`` (0.1 s), the timeout it announces 4.0 s, and the server
end never times out on the manager (``disable_heartbeat_timeout``): the manager watches the
server, not the reverse. The timers run on the steady clock (bondcpp's wall timers), never
on simulated time, in the node's executor: no thread of its own.
"""

from __future__ import annotations

from typing import Any, Callable
import uuid

from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

try:
    from bond.msg import Status
    BOND_MISSING = ''
except ImportError as exc:   # not on PyPI: scripts/setup.sh builds it (interfaces/bond)
    Status = None
    BOND_MISSING = f'no bond: the bond package is not installed ({exc})'

# bond/msg/Constants (bond_core, ros2), in seconds.
DEAD_PUBLISH_PERIOD = 0.05
DEFAULT_CONNECT_TIMEOUT = 10.0
DEFAULT_HEARTBEAT_TIMEOUT = 4.0
DEFAULT_DISCONNECT_TIMEOUT = 2.0
DEFAULT_HEARTBEAT_PERIOD = 1.0
# As bondcpp's publisher (rclcpp::QoS(KeepLast(5))) and subscription (rclcpp::QoS(100)).
PUBLISH_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                         reliability=ReliabilityPolicy.RELIABLE)
SUBSCRIBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                           reliability=ReliabilityPolicy.RELIABLE)
BREAK_ACK_TIMEOUT = 0.1   # s: bondcpp's destructor waits this long for the break to go out

WAITING, ALIVE, AWAIT_SISTER_DEATH, DEAD = ('waiting_for_sister', 'alive',
                                            'await_sister_death', 'dead')


class Bond:
    """
    One end of the bond ``bond_id`` on ``topic``, on ``node``'s executor.

    ``on_formed()`` / ``on_broken()``: called once when the bond forms / breaks.
    """

    def __init__(self, node: Node, topic: str, bond_id: str, *,
                 heartbeat_period: float = DEFAULT_HEARTBEAT_PERIOD,
                 heartbeat_timeout: float = DEFAULT_HEARTBEAT_TIMEOUT,
                 connect_timeout: float = DEFAULT_CONNECT_TIMEOUT,
                 disconnect_timeout: float = DEFAULT_DISCONNECT_TIMEOUT,
                 disable_heartbeat_timeout: bool = False,
                 on_formed: Callable[[], None] | None = None,
                 on_broken: Callable[[], None] | None = None) -> None:
        if Status is None:
            raise RuntimeError(BOND_MISSING)
        self._node = node
        self.bond_id = bond_id
        self.instance_id = str(uuid.uuid4())
        self.heartbeat_period = float(heartbeat_period)
        self.heartbeat_timeout = float(heartbeat_timeout)
        self._connect_timeout = float(connect_timeout)
        self._disconnect_timeout = float(disconnect_timeout)
        self._disable_heartbeat_timeout = disable_heartbeat_timeout
        self._on_formed = on_formed
        self._on_broken = on_broken
        self.state = WAITING
        self._sister: str | None = None
        self._sister_died_first = False
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._pub = node.create_publisher(Status, topic, PUBLISH_QOS)
        self._sub = node.create_subscription(Status, topic, self._on_status, SUBSCRIBE_QOS)
        self._timers: dict[str, Any] = {}
        self._destroyed = False

    # ------------------------------------------------------------------ timers

    def _start_timer(self, name: str, period: float, callback: Callable[[], None]) -> None:
        """(Re)start the steady-clock timer ``name``."""
        self._cancel_timer(name)
        self._timers[name] = self._node.create_timer(period, callback, clock=self._steady)

    def _cancel_timer(self, name: str) -> None:
        timer = self._timers.pop(name, None)
        if timer is not None:
            self._node.destroy_timer(timer)

    def _once(self, name: str, event: Callable[[], None]) -> Callable[[], None]:
        """Return a timer callback that fires ``event`` once (a timeout, not a period)."""
        def fire() -> None:
            self._cancel_timer(name)
            event()
        return fire

    # ------------------------------------------------------------------ the protocol

    def start(self) -> None:
        """Publish the heartbeat and wait for the sister (``connect_timeout``)."""
        self._start_timer('connect', self._connect_timeout,
                          self._once('connect', self._on_connect_timeout))
        self._start_timer('publish', self.heartbeat_period, self._publish_heartbeat)
        self._publish(True)

    def _publish(self, active: bool) -> None:
        msg = Status(id=self.bond_id, instance_id=self.instance_id, active=active,
                     heartbeat_timeout=self.heartbeat_timeout,
                     heartbeat_period=self.heartbeat_period)
        msg.header.stamp = self._steady.now().to_msg()
        self._pub.publish(msg)

    def _publish_heartbeat(self) -> None:
        if self.state in (WAITING, ALIVE):
            self._publish(True)
        elif self.state == AWAIT_SISTER_DEATH:
            self._publish(False)
        else:
            self._cancel_timer('publish')

    def _on_status(self, msg: Any) -> None:
        """Take a Status: the sister's only (same id, another instance)."""
        if self._destroyed or msg.id != self.bond_id or msg.instance_id == self.instance_id:
            return
        if self._sister is None:
            self._sister = msg.instance_id
        elif msg.instance_id != self._sister:
            self._node.get_logger().error(
                f"more than two ends on the bond '{self.bond_id}': ignoring instance "
                f'{msg.instance_id}', throttle_duration_sec=5.0)
            return
        if msg.active:
            if self.state == WAITING:
                self._cancel_timer('connect')
                self.state = ALIVE
                self._heartbeat()
                if self._on_formed is not None:
                    self._on_formed()
            elif self.state == ALIVE:
                self._heartbeat()
            return
        if self.state in (WAITING, ALIVE):
            self._sister_died_first = True
            self._death()
            self._publish(False)    # the immediate acknowledgement of the sister's death
        elif self.state == AWAIT_SISTER_DEATH:
            self._death()

    def _heartbeat(self) -> None:
        if not self._disable_heartbeat_timeout:
            self._start_timer('heartbeat', self.heartbeat_timeout,
                              self._once('heartbeat', self._on_heartbeat_timeout))

    def _on_connect_timeout(self) -> None:
        if self.state == WAITING:
            self._node.get_logger().warning(
                f"bond '{self.bond_id}': no sister within {self._connect_timeout:g} s")
            self._death()

    def _on_heartbeat_timeout(self) -> None:
        if self.state == ALIVE:
            self._node.get_logger().error(
                f"bond '{self.bond_id}': no heartbeat within {self.heartbeat_timeout:g} s")
            self._death()

    def _on_disconnect_timeout(self) -> None:
        if self.state == AWAIT_SISTER_DEATH:
            self._death()

    def _death(self) -> None:
        self.state = DEAD
        for name in ('connect', 'heartbeat', 'disconnect'):
            self._cancel_timer(name)
        if self._on_broken is not None:
            self._on_broken()

    def break_bond(self) -> None:
        """Tell the sister the bond is broken (``active: false``) and wait for her answer."""
        if self.state == DEAD:
            return
        if self.state == ALIVE:
            self.state = AWAIT_SISTER_DEATH
            self._cancel_timer('heartbeat')
            self._start_timer('disconnect', self._disconnect_timeout,
                              self._once('disconnect', self._on_disconnect_timeout))
            self._start_timer('publish', DEAD_PUBLISH_PERIOD, self._publish_heartbeat)
        elif self.state == WAITING:
            self._death()
        self._publish(False)

    @property
    def formed(self) -> bool:
        """Return whether the bond has formed and is not broken yet."""
        return self.state == ALIVE

    def destroy(self) -> None:
        """Break the bond (as bondcpp's destructor: the break goes out), then destroy it all."""
        if self._destroyed:
            return
        self.break_bond()
        self._pub.wait_for_all_acked(Duration(seconds=BREAK_ACK_TIMEOUT))
        self._destroyed = True
        for name in list(self._timers):
            self._cancel_timer(name)
        self._node.destroy_subscription(self._sub)
        self._node.destroy_publisher(self._pub)
