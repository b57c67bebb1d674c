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
The lifecycle controller over DDS, driven as nav2_lifecycle_manager drives controller_server.

``sim`` (lockstep, stamped ``cmd_vel``) and ``lifecycle_controller`` (named
``controller_server``, as Nav2's bringup names it) run as processes on simulated time. The
probe is the lifecycle manager's side: ``change_state`` / ``get_state``
(lifecycle_msgs/srv/ChangeState, GetState), a FollowPath ActionClient on the nav2_msgs built
here, and the other end of the bond: upstream's ``bondpy`` run from its source
(``test/third_party/bond_core``, unmodified), with the manager's settings (heartbeat period 0.1 s,
timeout ``bond_timeout`` 4.0 s). Asserted: states, goal answers, results, what reaches
``cmd_vel`` and in which order, what the graph holds, the bond's events; never a wall-clock
duration.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
from typing import Any

from action_msgs.msg import GoalStatus
from geometry_msgs.msg import TwistStamped
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from lockstep_helpers import lockstep_sim, stamp_s
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.action import ActionClient
from rclpy.lifecycle import TransitionCallbackReturn
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode

from mpc_follower import conversions

FollowPath = pytest.importorskip('nav2_msgs.action').FollowPath
Status = pytest.importorskip('bond.msg').Status
sys.path[:0] = [os.path.join(os.path.dirname(__file__), 'third_party', 'bond_core', name)
                for name in ('bondpy', 'smclib')]
bondpy = pytest.importorskip('bondpy.bondpy')

WAIT = 60.0           # s of wall time: deadline of every wait (the machine may be loaded)
ATTEMPTS = 4          # ChangeState requests sent before a transition counts as unanswered
# The primary state each transition of these tests ends in.
TARGET = {Transition.TRANSITION_CONFIGURE: State.PRIMARY_STATE_INACTIVE,
          Transition.TRANSITION_ACTIVATE: State.PRIMARY_STATE_ACTIVE,
          Transition.TRANSITION_DEACTIVATE: State.PRIMARY_STATE_INACTIVE,
          Transition.TRANSITION_CLEANUP: State.PRIMARY_STATE_UNCONFIGURED,
          Transition.TRANSITION_ACTIVE_SHUTDOWN: State.PRIMARY_STATE_FINALIZED,
          Transition.TRANSITION_INACTIVE_SHUTDOWN: State.PRIMARY_STATE_FINALIZED,
          Transition.TRANSITION_UNCONFIGURED_SHUTDOWN: State.PRIMARY_STATE_FINALIZED}
DT = 0.05             # s: controller period (20 Hz) and lockstep period
IDLE_HOLD = 1.0       # s of wall time: the longest lockstep hold (quiet: real time after two)
NAME = 'controller_server'
DEEP = QoSProfile(depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
CONTROLLER = {'use_sim_time': True, 'enable_stamped_cmd_vel': True,
              'use_collision_detection': False, 'desired_linear_vel': 0.5,
              'max_linear_vel': 1.0, 'max_linear_accel': 1.0}
MANAGER_HEARTBEAT_PERIOD = 0.1   # s: nav2_lifecycle_manager's bond (createBondConnection)
BOND_TIMEOUT = 4.0               # s: nav2_lifecycle_manager's default bond_timeout


def line(length: float, start: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Return (M, 2) points of a straight line along x from ``start``."""
    s = np.linspace(0.0, length, int(round(length / 0.05)) + 1)
    return np.column_stack([start[0] + s, np.full_like(s, start[1])])


class Manager:
    """The lifecycle manager's side of the controller: transitions, goals, commands, bond."""

    def __init__(self, probe: TestNode, node_processes: Any, **params: Any) -> None:
        self.probe = probe
        self.processes = node_processes
        self.odom = probe.subscribe(Odometry, 'odom', 10_000)
        self.cmds = probe.subscribe(TwistStamped, 'cmd_vel', 10_000)
        self.bond_msgs = probe.subscribe(Status, 'bond', 10_000)
        self.change = probe.node.create_client(ChangeState, f'/{NAME}/change_state')
        self.get = probe.node.create_client(GetState, f'/{NAME}/get_state')
        self.client = ActionClient(probe.node, FollowPath, 'follow_path')
        self.sim = node_processes.start('sim', params=lockstep_sim(
            (0.0, 0.0, 0.0), DT, 1.0 / DT, lockstep_timeout=IDLE_HOLD))
        assert probe.wait_for(lambda: len(self.odom) > 0, WAIT), node_processes.describe()
        self.controller = node_processes.start(
            'lifecycle_controller', params={**CONTROLLER, **params},
            ros_args=('-r', f'__node:={NAME}'))
        assert probe.wait_for(lambda: self.change.service_is_ready() and
                              self.get.service_is_ready(), WAIT), node_processes.describe()

    def state(self) -> int:
        """Return the controller's primary state id (GetState, sent again if unanswered)."""
        return self.probe.call(self.get, GetState.Request(), WAIT).current_state.id

    def transition(self, transition: int) -> None:
        """
        Ask for ``transition`` (ChangeState) and check it succeeded.

        A response can be lost to a discovery race (``TestNode.call``); ChangeState is not
        idempotent, so an unanswered request is sent again only if the state shows that it
        did not take effect.
        """
        request = ChangeState.Request(transition=Transition(id=transition))
        for _ in range(ATTEMPTS):
            future = self.change.call_async(request)
            if self.probe.wait_for(future.done, WAIT / ATTEMPTS):
                assert future.result().success, (transition, self.processes.describe())
                return
            self.change.remove_pending_request(future)
            if self.state() == TARGET[transition]:
                return      # done: only the response was lost
        raise AssertionError(f'no response to transition {transition}\n'
                             f'{self.processes.describe()}')

    def now(self) -> float:
        """Return the latest odometry stamp (s of simulated time)."""
        return stamp_s(self.odom.last)

    def wait_sim(self, seconds: float) -> None:
        """Wait until ``seconds`` of simulated time have passed."""
        until = self.now() + seconds
        assert self.probe.wait_for(lambda: self.now() >= until, WAIT), \
            self.processes.describe()

    def send(self, points: np.ndarray) -> Any:
        """Send a goal; return its goal handle (accepted or not)."""
        assert self.probe.wait_for_action_server(self.client, WAIT), self.processes.describe()
        future = self.client.send_goal_async(FollowPath.Goal(
            path=conversions.array_to_path(points, 'odom')))
        assert self.probe.wait_for(future.done, WAIT), self.processes.describe()
        return future.result()

    def result(self, handle: Any) -> Any:
        """Wait for the goal's result; return it (status and FollowPath result)."""
        future = handle.get_result_async()
        assert self.probe.wait_for(future.done, WAIT), self.processes.describe()
        return future.result()

    def commands(self) -> np.ndarray:
        """Return the (v, w) commands received so far."""
        return np.array([conversions.twist_to_cmd(m) for m in self.cmds.messages]).reshape(-1, 2)

    def ours(self, peer: 'BondPeer', since: int = 0) -> list[Any]:
        """Return the controller's bond messages among those received from ``since`` on."""
        return [m for m in self.bond_msgs.messages[since:]
                if m.id == NAME and m.instance_id != peer.bond.instance_id]

    def controller_topics(self) -> tuple[set[str], set[str]]:
        """Return the topics the controller node publishes and subscribes to (the graph)."""
        graph = self.probe.node
        pubs = {name for name, _ in graph.get_publisher_names_and_types_by_node(NAME, '/')}
        subs = {name for name, _ in graph.get_subscriber_names_and_types_by_node(NAME, '/')}
        return pubs, subs

    def has_action_server(self) -> bool:
        """Return whether the graph has a ``/follow_path`` action server (its status topic)."""
        return self.probe.node.count_publishers('/follow_path/_action/status') > 0


class BondPeer:
    """The lifecycle manager's end of the bond: upstream's bondpy on the probe node."""

    def __init__(self, probe: TestNode) -> None:
        # bondpy's heartbeat and timeouts run on threads of its own; its subscription is
        # taken while the probe spins (every wait of the test spins it).
        self.formed = threading.Event()
        self.broken = threading.Event()
        self.bond = bondpy.Bond(probe.node, 'bond', NAME, on_broken=self.broken.set,
                                on_formed=self.formed.set)
        self.bond.heartbeat_period = MANAGER_HEARTBEAT_PERIOD
        self.bond.heartbeat_timeout = BOND_TIMEOUT

    def __enter__(self) -> 'BondPeer':
        self.bond.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.bond.shutdown()


@pytest.fixture(name='manager')
def manager_fixture(domain_id, node_processes):
    """Yield a Manager with the sim and the (unconfigured) lifecycle controller running."""
    with TestNode(domain_id, name='lifecycle_manager_probe') as probe:
        yield Manager(probe, node_processes)


def test_transitions_goals_and_cmd_vel_as_controller_server(manager):
    """Each state answers goals as Nav2's; deactivate aborts with a zero; cleanup is clean."""
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    # Unconfigured: no action server, nothing on cmd_vel, no subscriptions of the controller.
    manager.wait_sim(1.0)
    assert not manager.has_action_server()
    assert manager.cmds.subscription.get_publisher_count() == 0
    pubs, subs = manager.controller_topics()
    assert '/cmd_vel' not in pubs and '/odom' not in subs, (pubs, subs)
    assert '/parameter_events' in pubs and f'/{NAME}/transition_event' in pubs, pubs

    # Inactive: the server is there and rejects goals; still nothing on cmd_vel.
    manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert manager.probe.wait_for_action_server(manager.client, WAIT)
    assert not manager.send(line(3.0)).accepted
    manager.wait_sim(1.0)
    assert len(manager.cmds) == 0
    assert not [m for m in manager.bond_msgs.messages if m.id == NAME], 'a bond while inactive'

    # Active: goals accepted and followed.
    manager.transition(Transition.TRANSITION_ACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_ACTIVE
    handle = manager.send(line(6.0))
    assert handle.accepted
    assert manager.probe.wait_for(lambda: manager.commands()[:, 0].max(initial=0.0) > 0.3,
                                  WAIT), manager.processes.describe()

    # Deactivate: the goal ABORTED with code 0 (as Nav2's SimpleActionServer), a zero last.
    manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    result = manager.result(handle)
    assert result.status == GoalStatus.STATUS_ABORTED, result
    assert result.result.error_code == FollowPath.Result.NONE, result.result
    assert manager.probe.wait_for(lambda: np.all(manager.commands()[-1] == 0.0), WAIT)
    moving_count = len(manager.cmds)
    manager.wait_sim(1.0)
    u = manager.commands()
    assert np.all(u[-1] == 0.0), u[-3:]
    assert u[-2, 0] > 0.3, 'the robot was driving until the deactivation'
    assert len(u) == moving_count, 'commands after the deactivation'
    assert not manager.send(line(3.0)).accepted

    # Cleanup: the server, cmd_vel and the controller's subscriptions are gone.
    manager.transition(Transition.TRANSITION_CLEANUP)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED

    def clean() -> bool:
        pubs, subs = manager.controller_topics()
        return (not manager.has_action_server() and '/cmd_vel' not in pubs
                and not {'/odom', '/path', '/scan', '/tf'} & subs)
    assert manager.probe.wait_for(clean, WAIT), manager.controller_topics()

    # Configured and activated again, it follows a goal to its end.
    manager.transition(Transition.TRANSITION_CONFIGURE)
    manager.transition(Transition.TRANSITION_ACTIVATE)
    x, y, _ = conversions.odometry_to_pose(manager.odom.last)
    handle = manager.send(line(1.0, start=(x, y)))
    assert handle.accepted
    result = manager.result(handle)
    assert result.status == GoalStatus.STATUS_SUCCEEDED, result

    # Shutdown from active: finalized, with a zero.
    count = len(manager.cmds)
    manager.transition(Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert manager.state() == State.PRIMARY_STATE_FINALIZED
    assert manager.probe.wait_for(lambda: len(manager.cmds) > count, WAIT)
    assert np.all(manager.commands()[-1] == 0.0)
    assert manager.controller.stop() == 0, manager.controller.describe()


def test_the_bond_forms_at_activate_beats_breaks_at_deactivate(manager):
    """bondpy, as the manager's end: formed after activate, kept, broken by deactivate."""
    probe = manager.probe
    manager.transition(Transition.TRANSITION_CONFIGURE)
    with BondPeer(probe) as peer:
        manager.wait_sim(1.0)
        assert not peer.formed.is_set(), 'a bond with an inactive node'
        manager.transition(Transition.TRANSITION_ACTIVATE)
        assert probe.wait_for(peer.formed.is_set, WAIT), manager.processes.describe()
        # Kept past the peer's heartbeat timeout: the heartbeats come.
        beats = len(manager.bond_msgs)
        probe.spin_for(BOND_TIMEOUT + 1.0)
        assert not peer.broken.is_set(), manager.processes.describe()
        ours = manager.ours(peer, beats)
        assert ours and all(m.active for m in ours)
        assert {(round(m.heartbeat_period, 3), round(m.heartbeat_timeout, 3))
                for m in ours} == {(0.1, 4.0)}
        manager.transition(Transition.TRANSITION_DEACTIVATE)
        assert probe.wait_for(peer.broken.is_set, WAIT), manager.processes.describe()
        # The peer (bondpy, a subscription of its own) may see it before the probe's does.
        assert probe.wait_for(lambda: any(not m.active for m in manager.ours(peer, beats)),
                              WAIT), 'no break message'
        assert manager.probe.wait_for(lambda: manager.bond_msgs.subscription
                                      .get_publisher_count() == 1, WAIT), 'the bond stays'


def test_the_bond_is_lost_when_the_node_is_killed(manager):
    """SIGKILL: no break message, the peer's heartbeat timeout breaks the bond."""
    probe = manager.probe
    manager.transition(Transition.TRANSITION_CONFIGURE)
    manager.transition(Transition.TRANSITION_ACTIVATE)
    with BondPeer(probe) as peer:
        assert probe.wait_for(peer.formed.is_set, WAIT), manager.processes.describe()
        # bondpy (as bondcpp) arms its heartbeat timeout at the sister's second heartbeat.
        formed_at = len(manager.bond_msgs)
        assert probe.wait_for(lambda: len(manager.ours(peer, formed_at)) >= 5, WAIT)
        manager.controller.send_signal(signal.SIGKILL)
        assert manager.controller.wait() == -signal.SIGKILL
        assert probe.wait_for(peer.broken.is_set, WAIT), 'the peer never saw the bond broken'
        assert all(m.active for m in manager.ours(peer)), 'a break message from a killed node'


def test_sigint_while_following_deactivates_first(manager):
    """SIGINT while a goal runs: a zero last on cmd_vel, the bond broken by a message, exit 0."""
    probe = manager.probe
    manager.transition(Transition.TRANSITION_CONFIGURE)
    manager.transition(Transition.TRANSITION_ACTIVATE)
    with BondPeer(probe) as peer:
        assert probe.wait_for(peer.formed.is_set, WAIT), manager.processes.describe()
        # Long enough to be running at the SIGINT: the lockstep sim runs as fast as the
        # controller answers (in CI once 60 m in 5 s of wall time: 25x real time), and once
        # beside two hogs a 6 m goal had ended before it came.
        handle = manager.send(line(400.0))
        assert handle.accepted
        result = handle.get_result_async()   # asked now: the server ends with the process
        assert probe.wait_for(lambda: manager.commands()[:, 0].max(initial=0.0) > 0.3, WAIT)
        assert manager.controller.stop(sig=signal.SIGINT) == 0, manager.controller.describe()
        assert probe.wait_for(result.done, WAIT), manager.controller.describe()
        assert result.result().status == GoalStatus.STATUS_ABORTED, result.result()
        assert probe.wait_for(lambda: np.all(manager.commands()[-1] == 0.0), WAIT)
        assert probe.wait_for(peer.broken.is_set, WAIT)
        assert not manager.ours(peer)[-1].active, 'broken by a message, not by the timeout'


def test_autostart_node_activates_without_a_manager(domain_id, node_processes):
    """autostart_node (as nav2_util's): active on its own, goals followed to SUCCEEDED."""
    with TestNode(domain_id, name='lifecycle_manager_probe') as probe:
        manager = Manager(probe, node_processes, autostart_node=True)
        assert probe.wait_for(lambda: manager.state() == State.PRIMARY_STATE_ACTIVE, WAIT)
        handle = manager.send(line(1.0))     # once the server has matched the probe
        assert handle.accepted
        result = manager.result(handle)
        assert result.status == GoalStatus.STATUS_SUCCEEDED, result


def test_cleanup_and_shutdown_leave_nothing_behind(domain_id):
    """In one process: after cleanup, and after shutdown, the node has what it started with."""
    from mpc_follower.nodes.lifecycle_controller import LifecycleControllerNode

    def entities(node: Any) -> tuple[int, ...]:
        return tuple(len(list(getattr(node, kind))) for kind in
                     ('publishers', 'subscriptions', 'timers', 'clients', 'services', 'guards'))

    def threads() -> set[str]:
        return {t.name for t in threading.enumerate()}

    with TestNode(domain_id) as probe:
        node = LifecycleControllerNode(context=probe.context)
        try:
            start, start_threads = entities(node), threads()
            for _ in range(2):   # configure and activate again after a cleanup
                assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
                assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
                assert entities(node) != start and 'follow_path' in threads()
                assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
                assert node.trigger_cleanup() == TransitionCallbackReturn.SUCCESS
                assert entities(node) == start
                assert threads() <= start_threads, threads() - start_threads
            assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
            assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS
            assert node.trigger_shutdown() == TransitionCallbackReturn.SUCCESS
            assert entities(node) == start
            assert threads() <= start_threads, threads() - start_threads
        finally:
            node.destroy_node()
