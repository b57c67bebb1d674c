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
The controller as a managed lifecycle node, as nav2_lifecycle_manager drives controller_server.

Console script ``lifecycle_controller``: the controller node of ``nodes/controller.py``
(same parameters, topics and action) as an ``rclpy.lifecycle`` node, with Nav2's bond. An
entry point, not a parameter: the kind of node (its ``change_state`` / ``get_state``
services) is fixed when the node is built, before its parameters are read. The plain
``controller`` stays as it is for users without Nav2. The states, as controller_server's
(navigation2 1.3.13):

- unconfigured (the start): the parameters are declared (and can be set); nothing else
  exists: no subscriptions, no ``cmd_vel``, no ``follow_path`` server;
- configure: everything of the plain node is created, the tick's timer stopped: inactive;
- inactive: ``follow_path`` goals are rejected, nothing is published on ``cmd_vel``;
- activate: goals accepted, the tick runs, and the bond with the lifecycle manager is
  created (``bond_heartbeat_period`` > 0);
- deactivate: the running goal ends ABORTED with code 0 (CANCELED where a cancel was
  asked), a zero on ``cmd_vel``, the tick stops, the bond is broken;
- cleanup: what configure created is destroyed (subscriptions, publishers, timers, the
  ``follow_path`` server and its thread, the path intake's worker): unconfigured again;
- shutdown (from any state), SIGINT/SIGTERM, or the node destroyed: deactivate and clean up
  first where needed, as nav2_util::LifecycleNode's pre-shutdown does.

With ``autostart_node`` (read-only, default false, as nav2_util's) it configures and
activates itself at the start, for a robot without a lifecycle manager.

The bond (``nodes/bond.py``): id the node's name, on topic ``bond``, a heartbeat every
``bond_heartbeat_period`` s (read-only, Nav2's default 0.1; 0 turns it off), announced timeout
4.0 s; this end never times out on the manager, as nav2_util's.
"""

from __future__ import annotations

from typing import Any

from lifecycle_msgs.msg import State
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from mpc_follower.nodes.bond import Bond, BOND_MISSING
from mpc_follower.nodes.controller_node import ControllerNode, STOP_ACK_TIMEOUT

__all__ = ['LifecycleControllerNode']

BOND_TOPIC = 'bond'
BOND_HEARTBEAT_PERIOD = 0.1   # s: nav2_util::LifecycleNode's default bond_heartbeat_period
BOND_HEARTBEAT_TIMEOUT = 4.0  # s: what nav2_util::LifecycleNode sets (the manager's own rules)


class LifecycleControllerNode(ControllerNode, LifecycleNode):
    """The controller node, configured and activated through its lifecycle transitions."""

    CONFIGURE_AT_START = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._configured = False
        self._active = False
        self._bond: Bond | None = None
        self._made: dict[str, list[Any]] = {}   # what configure created, by kind
        self.bond_heartbeat_period = float(self.declare_parameter(
            'bond_heartbeat_period', BOND_HEARTBEAT_PERIOD, ParameterDescriptor(
                description='s between two bond heartbeats to the lifecycle manager '
                            '(0: no bond)', read_only=True)).value)
        autostart = bool(self.declare_parameter('autostart_node', False, ParameterDescriptor(
            description='configure and activate on its own at the start, without a '
                        'lifecycle manager', read_only=True)).value)
        if autostart:   # once spinning: the transitions' callbacks need the node built
            self._autostart = self.create_timer(0.0, self._start_on_its_own,
                                                clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            'lifecycle node: unconfigured, ' + ('configuring and activating on its own '
                                                '(autostart_node)' if autostart else
                                                'waiting for its transitions (configure, '
                                                'activate) from a lifecycle manager'))

    def _start_on_its_own(self) -> None:
        """Configure and activate (``autostart_node``), as nav2_util::LifecycleNode does."""
        self.destroy_timer(self._autostart)
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart_node: configure failed')
        elif self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            self.get_logger().error('autostart_node: activate failed')

    # ------------------------------------------------------------------ transitions

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Create what the plain node has, the tick stopped: inactive."""
        before = self._entities()
        try:
            self._configure()
        except Exception as exc:   # bad parameters, a bug: stay unconfigured, say why
            self.get_logger().error(f'configure failed: {type(exc).__name__}: {exc}')
            self._made = self._created_since(before)
            self._destroy_made()
            return TransitionCallbackReturn.FAILURE
        self._timer.cancel()
        self._made = self._created_since(before)
        self._configured = True
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Accept goals, start the tick, create the bond."""
        self._follow_path.accepting = True
        self._timer.reset()
        self._active = True
        self._create_bond()
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """End the goal (ABORTED, code 0), publish a zero, stop the tick, break the bond."""
        self._deactivate()
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created: unconfigured."""
        self._cleanup()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Deactivate and clean up first where needed."""
        self._deactivate()
        self._cleanup()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop and destroy everything; unconfigured again (a transition raised)."""
        self._deactivate()
        self._cleanup()
        return TransitionCallbackReturn.SUCCESS

    # ------------------------------------------------------------------ the work

    def _deactivate(self) -> None:
        if not self._active:
            return
        self._active = False
        self._follow_path.deactivate('the controller was deactivated')
        self.publish_command(0.0, 0.0)
        self._timer.cancel()
        self._destroy_bond()

    def _cleanup(self) -> None:
        if not self._configured:
            return
        self._configured = False
        self._follow_path.close()
        self._intake.close()
        self._destroy_made()

    def _create_bond(self) -> None:
        if self.bond_heartbeat_period <= 0.0:
            return
        if BOND_MISSING:
            self.get_logger().warning(f'{BOND_MISSING}: set bond_timeout: 0.0 in the '
                                      "lifecycle manager's parameters")
            return
        self.get_logger().info(f'creating bond ({self.get_name()}) to the lifecycle manager')
        self._bond = Bond(self, BOND_TOPIC, self.get_name(),
                          heartbeat_period=self.bond_heartbeat_period,
                          heartbeat_timeout=BOND_HEARTBEAT_TIMEOUT,
                          disable_heartbeat_timeout=True)
        self._bond.start()

    def _destroy_bond(self) -> None:
        if self._bond is not None:
            self.get_logger().info(f'destroying bond ({self.get_name()}) to the lifecycle '
                                   'manager')
            self._bond.destroy()
            self._bond = None

    # What configure creates, destroyed by cleanup: found as the difference of the node's
    # entities, so that a publisher or subscription added to the controller later is too.
    _KINDS = {'subscriptions': 'destroy_subscription', 'publishers': 'destroy_publisher',
              'timers': 'destroy_timer', 'clients': 'destroy_client',
              'services': 'destroy_service', 'guards': 'destroy_guard_condition'}

    def _entities(self) -> dict[str, list[Any]]:
        return {kind: list(getattr(self, kind)) for kind in self._KINDS}

    def _created_since(self, before: dict[str, list[Any]]) -> dict[str, list[Any]]:
        now = self._entities()
        return {kind: [e for e in now[kind] if not any(e is b for b in before[kind])]
                for kind in self._KINDS}

    def _destroy_made(self) -> None:
        for kind, entities in self._made.items():
            for entity in entities:
                getattr(self, self._KINDS[kind])(entity)
        self._made = {}

    # ------------------------------------------------------------------ the end

    def stop(self, timeout: float = STOP_ACK_TIMEOUT) -> bool:
        """Deactivate (a zero, acknowledged within ``timeout`` s) and clean up, as Nav2's."""
        acked = True
        if self._active:
            self.trigger_deactivate()
            acked = self._cmd_pub.wait_for_all_acked(Duration(seconds=timeout))
        if self._configured:
            self.trigger_cleanup()
        return acked

    def destroy_node(self) -> None:
        """Deactivate and clean up where needed, then destroy the node."""
        self._deactivate()
        self._cleanup()
        LifecycleNode.destroy_node(self)

    @property
    def lifecycle_state(self) -> int:
        """Return the primary state's id (lifecycle_msgs/State), from the node's own flags."""
        if self._active:
            return State.PRIMARY_STATE_ACTIVE
        return State.PRIMARY_STATE_INACTIVE if self._configured \
            else State.PRIMARY_STATE_UNCONFIGURED
