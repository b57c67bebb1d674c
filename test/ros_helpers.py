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
Shared helpers for node tests: DDS domains, node processes and an in-process probe node.

Usage (``test/`` is on ``sys.path`` under pytest's default ``prepend`` import mode)::

    from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
    from ros_helpers import TestNode

    def test_odom(domain_id, node_processes):
        sim = node_processes.start('sim', params={'rate': 50.0})
        with TestNode(domain_id) as probe:
            odom = probe.subscribe(Odometry, 'odom')
            assert probe.wait_for(lambda: len(odom) >= 10), sim.output()
        assert sim.stop() == 0

* ``domain_id``: a ROS_DOMAIN_ID in 1..100 held exclusively (``fcntl.flock`` on
  ``/tmp/mpc_follower_domains/<id>.lock``, unlinked on release) for the test's duration, so
  that tests under pytest-xdist, demos and other people's runs on the same machine never
  share a domain; never the shell's ``ROS_DOMAIN_ID`` nor one with DDS participants.
* ``module_domain_id`` and ``module_node_processes``: the same, held for a whole test module
  (once per pytest-xdist worker that runs tests of it), for nodes several tests share.
* ``ros_env(domain_id)``: the environment every ROS process must get (DDS on localhost only,
  unbuffered logs); its domain wins over the shell's and over any ``env`` given.
* ROS log files: a node process's go to its test's ``tmp_path/ros_log``; everything else's
  to the session's folder (``conftest.py`` sets ``ROS_LOG_DIR``), never ``~/.ros/log``.
* ``node_processes.start``: this package's nodes are forked by the worker's fork server
  (``node_forkserver``: the imports, about 1 s of CPU a node on a slow machine, are done once;
  ``ForkedNodeProcess``); a node with an ``env`` of its own, a path, or in a test module with
  ``EXEC_NODES = True`` (start-up is its subject) is exec'd as users start it, and every node
  is with ``MPC_FOLLOWER_EXEC_NODES=1`` in the environment.
* ``NodeProcess`` / ``start_node``: an installed console script run as its own process with
  ``--ros-args``, stdout and stderr captured to a file; ``stop()`` sends SIGINT, waits, then
  SIGKILLs, and returns the exit code. Use it as a context manager or through the
  ``node_processes`` fixture so that teardown happens on failure too. ``start_node`` and the
  fixture start nodes with ``die_with_parent``: the kernel SIGTERMs them when the test
  process dies, even by SIGKILL (pass ``die_with_parent=True`` to a ``NodeProcess`` made
  directly, ``preexec_fn=DIE_WITH_PARENT`` to a ``subprocess`` call that runs long).
* ``TestNode``: an rclpy node on a private Context (no global init, no signal handlers), with
  ``wait_for`` / ``wait_for_subscribers`` / ``wait_for_publishers`` that spin until a condition
  holds or a deadline passes, ``subscribe`` collecting messages with receive times, ``call``
  (an idempotent service, sent again if its answer is lost) and ``wait_for_action_server``
  (before a first goal: until the server has matched the probe, so no goal is lost).

The domains, ``ros_env`` and ``NodeProcess`` (and ``allocate_domain_id``,
``find_executable``, ``format_param``) come from ``mpc_follower.tools.processes``, which
``demo`` uses too; they are re-exported here.

Every wait has a deadline (``HARD_TIMEOUT`` = 60 s by default); none sleeps a fixed time for
discovery.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from typing import Any, Callable, Iterator, Mapping, Sequence
import uuid

import node_forkserver
import pytest

from mpc_follower.tools.processes import (allocate_domain_id, die_with_parent_hook,
                                          DOMAIN_IDS, DOMAIN_LOCK_DIR, find_executable,
                                          format_param, HARD_TIMEOUT, localhost_dds,
                                          NodeProcess, ros_env)

__all__ = ['allocate_domain_id', 'DIE_WITH_PARENT', 'domain_id_fixture', 'DOMAIN_IDS',
           'DOMAIN_LOCK_DIR', 'find_executable', 'format_param', 'HARD_TIMEOUT',
           'module_domain_id_fixture', 'module_node_processes_fixture', 'node_processes_fixture',
           'NodeProcess', 'NodeProcesses', 'Received', 'ros_env', 'start_node', 'TestNode']

# preexec_fn of a subprocess a test starts: the kernel SIGTERMs it should the test die.
DIE_WITH_PARENT = die_with_parent_hook()
# The console scripts node_forkserver forks (by name, as the tests start them); none with
# MPC_FOLLOWER_EXEC_NODES=1 in the environment (every node exec'd, as before the server).
FORKABLE = set() if os.environ.get('MPC_FOLLOWER_EXEC_NODES') == '1' else \
    node_forkserver.scripts()


# --------------------------------------------------------------------------- domains


@pytest.fixture(name='domain_id')
def domain_id_fixture() -> Iterator[int]:
    """Yield a ROS_DOMAIN_ID that no other test on this machine uses meanwhile."""
    with allocate_domain_id(timeout=HARD_TIMEOUT) as domain:
        yield domain


@pytest.fixture(name='module_domain_id', scope='module')
def module_domain_id_fixture() -> Iterator[int]:
    """Yield a ROS_DOMAIN_ID held for a whole test module (per xdist worker)."""
    with allocate_domain_id(timeout=HARD_TIMEOUT) as domain:
        yield domain


# --------------------------------------------------------------------------- processes


def start_node(executable: str, domain_id: int, args: Sequence[str] = (),
               params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
               log_dir: str | None = None, env: Mapping[str, str] | None = None,
               cwd: str | None = None) -> NodeProcess:
    """Start console script ``executable`` as a node on ``domain_id``; return the process."""
    return NodeProcess(executable, domain_id, args=args, params=params, ros_args=ros_args,
                       log_dir=log_dir, env=env, cwd=cwd, die_with_parent=True).start()


class ForkedNodeProcess(NodeProcess):
    """
    A NodeProcess forked by this worker's ``node_forkserver`` instead of exec'd.

    The same command line, environment, working folder, log file, own session and death
    with the test process; the imports were done once, in the server. The signals go
    through the server, which is the node's parent (``ForkedChild``).
    """

    def start(self) -> 'NodeProcess':
        """Fork the node (output to ``log_path``) and return self."""
        self._log_file = open(self.log_path, 'wb')
        # The working folder an exec'd node would get: the given one, else this process's now.
        self.process = node_forkserver.SERVER.spawn(self.cmd, self.env,
                                                    str(self.cwd or os.getcwd()),
                                                    self._log_file.fileno())
        return self

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the process group (the server: only while it runs)."""
        if self.process is not None and self.returncode is None:
            self.process.signal_group(sig)

    def _wait_unreaped(self, timeout: float) -> bool:
        """Wait up to ``timeout`` s for the node to end (the server SIGKILLs its group)."""
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        return True

    def _signal_unreaped(self, sig: int) -> None:
        """Send ``sig`` to the node (through the server, which has not reaped it)."""
        self.process.send_signal(sig)


class NodeProcesses:
    """
    The processes of one test; ``stop_all()`` ends each (the fixture calls it).

    ``fork``: this package's nodes started without an ``env`` of their own are forked by the
    worker's ``node_forkserver`` (``ForkedNodeProcess``: the imports are done once); the
    rest, and every node of a module with ``EXEC_NODES = True``, are exec'd as users start
    them.
    """

    def __init__(self, domain_id: int, log_dir: str, fork: bool = True) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.fork = fork
        self.processes: list[NodeProcess] = []

    def start(self, executable: str, args: Sequence[str] = (),
              params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
              env: Mapping[str, str] | None = None, cwd: str | None = None) -> NodeProcess:
        """Start ``executable`` on this test's domain and remember it for teardown."""
        forked = self.fork and not env and executable in FORKABLE
        proc = (ForkedNodeProcess if forked else NodeProcess)(
            executable, self.domain_id, args=args, params=params, ros_args=ros_args,
            log_dir=self.log_dir, env=env, cwd=cwd, die_with_parent=True)
        self.processes.append(proc)
        return proc.start()

    def stop_all(self) -> dict[str, int]:
        """Stop every process still running (SIGINT, then SIGKILL); return exit codes."""
        codes = {}
        for proc in reversed(self.processes):
            codes[f'{proc.name}[{proc.pid}]'] = proc.stop()
        return codes

    def describe(self) -> str:
        """Return every process's command, exit code and output."""
        return '\n'.join(f'--- {p.name} ---\n{p.describe()}' for p in self.processes)


def _stopped_at_the_end(procs: NodeProcesses) -> Iterator[NodeProcesses]:
    """Yield ``procs``, then stop every process and print their output (a fixture's body)."""
    try:
        yield procs
    finally:
        procs.stop_all()
        if procs.processes:
            sys.stdout.write('\n' + procs.describe() + '\n')


@pytest.fixture(name='node_processes')
def node_processes_fixture(domain_id: int, tmp_path: Any,
                           request: pytest.FixtureRequest) -> Iterator[NodeProcesses]:
    """
    Yield a NodeProcesses on the test's domain; every process is stopped on teardown.

    The processes' output and ROS logs go to the test's ``tmp_path``; the output is
    printed at teardown, so a failing test shows it (with the domain the nodes really got).
    """
    procs = NodeProcesses(domain_id, str(tmp_path),
                          fork=not getattr(request.module, 'EXEC_NODES', False))
    yield from _stopped_at_the_end(procs)


@pytest.fixture(name='module_node_processes', scope='module')
def module_node_processes_fixture(module_domain_id: int,
                                  tmp_path_factory: pytest.TempPathFactory,
                                  request: pytest.FixtureRequest) -> Iterator[NodeProcesses]:
    """
    Yield a NodeProcesses on the module's domain, shared by the tests of one module.

    For nodes whose start-up several tests share (a module-scoped fixture of the test file
    starts them once per xdist worker): each test must then reset what it relies on. Every
    process is stopped when the module's last test on this worker is done; the output is
    printed then.
    """
    folder = tmp_path_factory.mktemp(request.module.__name__.rpartition('.')[2])
    procs = NodeProcesses(module_domain_id, str(folder),
                          fork=not getattr(request.module, 'EXEC_NODES', False))
    yield from _stopped_at_the_end(procs)


# --------------------------------------------------------------------------- probe node


class Received:
    """Messages a subscription received, with their receive times (time.monotonic)."""

    def __init__(self) -> None:
        self.messages: list[Any] = []
        self.times: list[float] = []
        self.subscription: Any = None

    def __call__(self, msg: Any) -> None:
        self.messages.append(msg)
        self.times.append(time.monotonic())

    def __len__(self) -> int:
        return len(self.messages)

    @property
    def last(self) -> Any:
        """Return the latest message (None if none came yet)."""
        return self.messages[-1] if self.messages else None

    def clear(self) -> None:
        """Forget what was received."""
        self.messages.clear()
        self.times.clear()


class TestNode:
    """
    An in-process rclpy node on its own Context, for probing nodes under test.

    rclpy is initialized on a private Context with ``domain_id`` and without signal
    handlers (pytest keeps its own); ``close()`` destroys everything.

    ``events``: the probe spins rclpy's EventsExecutor (``rclpy.experimental``, Jazzy; the
    SingleThreadedExecutor where it is missing): a message costs the probe about 130 us of
    CPU there against 210-350 us, and a lockstep test's probe takes thousands. False: the
    SingleThreadedExecutor, which the nodes spin (test_polled.py: polled subscriptions, whose
    never-called callback the EventsExecutor calls).
    """

    __test__ = False  # not a test class, despite the name

    def __init__(self, domain_id: int, name: str = 'test_probe',
                 parameter_overrides: Sequence[Any] | None = None, events: bool = True) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            EventsExecutor = None

        # rmw reads the discovery range at context creation: keep DDS on this machine.
        localhost_dds(os.environ)
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context,
                                      parameter_overrides=parameter_overrides)
        self.executor = (EventsExecutor or SingleThreadedExecutor)(context=self.context) \
            if events else SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def create_publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        """Create a publisher on the probe node."""
        return self.node.create_publisher(msg_type, topic, qos)

    def subscribe(self, msg_type: Any, topic: str, qos: Any = 10) -> Received:
        """Subscribe to ``topic`` and return the Received collecting its messages."""
        received = Received()
        received.subscription = self.node.create_subscription(msg_type, topic, received, qos)
        return received

    def spin_once(self, timeout: float = 0.05) -> None:
        """Process at most one pending callback, waiting up to ``timeout`` s."""
        self.executor.spin_once(timeout_sec=timeout)

    def spin_for(self, duration: float) -> None:
        """Spin for ``duration`` s (to collect messages over a window, not for discovery)."""
        deadline = time.monotonic() + duration
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def wait_for(self, predicate: Callable[[], bool], timeout: float = HARD_TIMEOUT) -> bool:
        """Spin until ``predicate()`` is true or ``timeout`` s pass; return the predicate."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return bool(predicate())
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait_for_subscribers(self, publisher: Any, count: int = 1,
                             timeout: float = HARD_TIMEOUT) -> bool:
        """Wait until ``publisher`` has at least ``count`` matched subscriptions."""
        return self.wait_for(lambda: publisher.get_subscription_count() >= count, timeout)

    def wait_for_publishers(self, subscription: Any, count: int = 1,
                            timeout: float = HARD_TIMEOUT) -> bool:
        """Wait until the topic of ``subscription`` (a Received or Subscription) has publishers."""
        sub = getattr(subscription, 'subscription', subscription)
        return self.wait_for(lambda: sub.get_publisher_count() >= count, timeout)

    def call(self, client: Any, request: Any, timeout: float = HARD_TIMEOUT,
             attempts: int = 4) -> Any:
        """
        Call a service with ``request`` and return the response (idempotent services only).

        A request that comes while the server has not yet matched the client's response
        reader is answered into the void (a DDS discovery race seen under load: "failed to
        send response (timeout)" in the server's log): the call is sent again, up to
        ``attempts`` times within ``timeout``.
        """
        assert self.wait_for(client.service_is_ready, timeout), f'{client.srv_name} not ready'
        for _ in range(attempts):
            future = client.call_async(request)
            if self.wait_for(future.done, timeout / attempts):
                return future.result()
            client.remove_pending_request(future)
        raise AssertionError(f'{client.srv_name}: no response in {attempts} attempts')

    def wait_for_action_server(self, client: Any, timeout: float = HARD_TIMEOUT) -> bool:
        """
        Wait until the server of the ActionClient ``client`` is ready and sees the probe.

        ``server_is_ready()`` says that the probe sees the server's endpoints, not that the
        server has matched the probe's response readers. A goal sent before then is
        answered into the void ("failed to send response (timeout)" in the server's log,
        seen under load), and a goal cannot be sent again. So the action's cancel service
        is called through a client made after ``client``, for a goal id that nobody has (no
        goal is touched), until it answers. The probe announces its readers to the server
        in the order they were made, so an answer means ``client``'s are matched too.
        """
        from action_msgs.srv import CancelGoal

        if not self.wait_for(client.server_is_ready, timeout):
            return False
        cancel = self.node.create_client(
            CancelGoal, f'{client._action_name}/_action/cancel_goal')
        try:
            request = CancelGoal.Request()
            request.goal_info.goal_id.uuid = list(uuid.uuid4().bytes)
            self.call(cancel, request, timeout, attempts=8)
        finally:
            self.node.destroy_client(cancel)
        return True

    def close(self) -> None:
        """Destroy the node and executor and shut the private context down."""
        with contextlib.suppress(Exception):
            self.executor.remove_node(self.node)
        with contextlib.suppress(Exception):
            self.node.destroy_node()
        with contextlib.suppress(Exception):
            self.executor.shutdown(timeout_sec=1.0)
        with contextlib.suppress(Exception):
            if self.context.ok():
                self.context.shutdown()

    def __enter__(self) -> 'TestNode':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
