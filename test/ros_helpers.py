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
  ``/tmp/mpc_follower_domains/<id>.lock``) for the test's duration, so that tests under
  pytest-xdist and other people's runs on the same machine never share a domain.
* ``ros_env(domain_id)``: the environment every ROS process must get (DDS on localhost only,
  unbuffered logs).
* ``NodeProcess`` / ``start_node``: an installed console script run as its own process with
  ``--ros-args``, stdout and stderr captured to a file; ``stop()`` sends SIGINT, waits, then
  SIGKILLs, and returns the exit code. Use it as a context manager or through the
  ``node_processes`` fixture so that teardown happens on failure too.
* ``TestNode``: an rclpy node on a private Context (no global init, no signal handlers), with
  ``wait_for`` / ``wait_for_subscribers`` / ``wait_for_publishers`` that spin until a condition
  holds or a deadline passes, and ``subscribe`` collecting messages with receive times.

Every wait has a deadline (``HARD_TIMEOUT`` = 60 s by default); none sleeps a fixed time for
discovery.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import sysconfig
import tempfile
import time
from typing import Any, Callable, Iterator, Mapping, Sequence

import pytest

HARD_TIMEOUT = 60.0
DOMAIN_LOCK_DIR = '/tmp/mpc_follower_domains'
DOMAIN_IDS = range(1, 101)


# --------------------------------------------------------------------------- domains


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """
    Return os.environ plus the ROS settings every test process needs.

    Sets ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (DDS stays on this machine),
    unbuffered Python output and ROS logging, and no colours in logs.
    """
    env = dict(os.environ)
    env.update({
        'ROS_DOMAIN_ID': str(int(domain_id)),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'PYTHONUNBUFFERED': '1',
        'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
        'RCUTILS_COLORIZED_OUTPUT': '0',
    })
    env.pop('ROS_STATIC_PEERS', None)
    if extra:
        env.update(extra)
    return env


@contextlib.contextmanager
def allocate_domain_id(timeout: float = HARD_TIMEOUT) -> Iterator[int]:
    """
    Hold an exclusive lock on a free ROS domain id in 1..100 while the block runs.

    The lock is an ``fcntl.flock`` on ``DOMAIN_LOCK_DIR/<id>.lock``: it is released when the
    block ends or the process dies, and child processes do not inherit it.
    """
    os.makedirs(DOMAIN_LOCK_DIR, exist_ok=True)
    with contextlib.suppress(OSError):
        os.chmod(DOMAIN_LOCK_DIR, 0o1777)
    ids = list(DOMAIN_IDS)
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    deadline = time.monotonic() + timeout
    while True:
        for candidate in ids:
            path = os.path.join(DOMAIN_LOCK_DIR, f'{candidate}.lock')
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
            except OSError:
                continue
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    continue
                raise
            try:
                yield candidate
            finally:
                fcntl.flock(fd, fcntl.LOCK_UN)
                os.close(fd)
            return
        if time.monotonic() > deadline:
            raise RuntimeError(f'no free ROS domain id in {DOMAIN_LOCK_DIR} after {timeout} s')
        time.sleep(0.2)


@pytest.fixture(name='domain_id')
def domain_id_fixture() -> Iterator[int]:
    """Yield a ROS_DOMAIN_ID that no other test on this machine uses meanwhile."""
    with allocate_domain_id() as domain:
        yield domain


# --------------------------------------------------------------------------- processes


def find_executable(name: str) -> str:
    """Return the path of console script ``name``: the venv's scripts dir, else PATH."""
    if os.path.isabs(name):
        return name
    candidates = [os.path.join(sysconfig.get_path('scripts'), name),
                  os.path.join(os.path.dirname(sys.executable), name)]
    for path in candidates:
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'console script {name!r} not found (is the package installed?)')
    return found


def format_param(value: Any) -> str:
    """
    Format a parameter value for ``-p name:=value`` keeping its ROS type.

    Floats keep a decimal point (so a float parameter never arrives as an integer), strings
    are quoted (so '1' or 'true' or '{...}' stay strings), lists become YAML flow lists.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(format_param(v) for v in value) + ']'
    raise TypeError(f'unsupported parameter value {value!r}')


class NodeProcess:
    """
    A ROS node run as its own process from an installed console script.

    Output (stdout and stderr, interleaved) goes to ``log_path``. ``stop()`` always ends the
    process: SIGINT, wait ``timeout``, then SIGKILL to its process group.
    """

    def __init__(self, executable: str, domain_id: int, args: Sequence[str] = (),
                 params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
                 log_dir: str | None = None, env: Mapping[str, str] | None = None,
                 name: str | None = None, cwd: str | None = None) -> None:
        self.executable = find_executable(executable)
        self.name = name or os.path.basename(executable)
        self.domain_id = domain_id
        cmd = [self.executable, *args]
        ros = list(ros_args)
        for key, value in (params or {}).items():
            ros += ['-p', f'{key}:={format_param(value)}']
        if ros:
            cmd += ['--ros-args', *ros]
        self.cmd = cmd
        self.cwd = cwd
        if log_dir is None:
            log_dir = tempfile.mkdtemp(prefix='mpc_follower_node_')
        os.makedirs(log_dir, exist_ok=True)
        fd, self.log_path = tempfile.mkstemp(prefix=f'{self.name}_', suffix='.log', dir=log_dir)
        os.close(fd)
        ros_log_dir = os.path.join(log_dir, 'ros_log')
        self.env = ros_env(domain_id, {'ROS_LOG_DIR': ros_log_dir, **(env or {})})
        self._log_file = None
        self.process: subprocess.Popen | None = None
        self.returncode: int | None = None

    def start(self) -> 'NodeProcess':
        """Start the process (output to ``log_path``) and return self."""
        self._log_file = open(self.log_path, 'wb')
        self.process = subprocess.Popen(
            self.cmd, stdin=subprocess.DEVNULL, stdout=self._log_file,
            stderr=subprocess.STDOUT, env=self.env, cwd=self.cwd, start_new_session=True)
        return self

    @property
    def pid(self) -> int:
        """Process id."""
        assert self.process is not None, 'not started'
        return self.process.pid

    def poll(self) -> int | None:
        """Return the exit code if the process has ended, else None."""
        if self.process is None:
            return self.returncode
        code = self.process.poll()
        if code is not None:
            self._finish(code)
        return code

    def running(self) -> bool:
        """Return whether the process is still running."""
        return self.process is not None and self.poll() is None

    def wait(self, timeout: float = HARD_TIMEOUT) -> int | None:
        """Wait for the process to end by itself; return its exit code or None on timeout."""
        assert self.process is not None, 'not started'
        try:
            code = self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None
        self._finish(code)
        return code

    def send_signal(self, sig: int) -> None:
        """Send ``sig`` to the process if it still runs."""
        if self.running():
            with contextlib.suppress(ProcessLookupError):
                self.process.send_signal(sig)

    def stop(self, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
        """
        End the process: ``sig``, wait ``timeout`` s, then SIGKILL; return the exit code.

        A process that had to be killed returns -9 (negative signal number).
        """
        if self.process is None:
            return self.returncode if self.returncode is not None else 0
        if self.poll() is None:
            self.send_signal(sig)
            code = self.wait(timeout)
            if code is None:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(self.process.pid, signal.SIGKILL)
                with contextlib.suppress(ProcessLookupError):
                    self.process.kill()
                self.process.wait(timeout=HARD_TIMEOUT)
                self._finish(self.process.returncode)
        # Children in its session (none expected) must not outlive it either.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.process.pid, signal.SIGKILL)
        return self.returncode

    def _finish(self, code: int) -> None:
        self.returncode = code
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def output(self) -> str:
        """Return everything the process wrote so far (stdout and stderr)."""
        with open(self.log_path, 'rb') as f:
            return f.read().decode('utf-8', errors='replace')

    def wait_for_output(self, text: str, timeout: float = HARD_TIMEOUT) -> bool:
        """Wait until ``text`` appears in the output (or the process ends); return found."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.output():
                return True
            if not self.running():
                return text in self.output()
            time.sleep(0.05)
        return False

    def describe(self) -> str:
        """Return the command, exit code and output, for assertion messages."""
        return (f'$ {" ".join(self.cmd)}\n(ROS_DOMAIN_ID={self.domain_id}, '
                f'exit code {self.returncode})\n{self.output()}')

    def __enter__(self) -> 'NodeProcess':
        if self.process is None:
            self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
        if exc[0] is not None:
            sys.stdout.write(f'\n--- {self.name} ---\n{self.describe()}\n')


def start_node(executable: str, domain_id: int, args: Sequence[str] = (),
               params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
               log_dir: str | None = None, env: Mapping[str, str] | None = None,
               cwd: str | None = None) -> NodeProcess:
    """Start console script ``executable`` as a node on ``domain_id``; return the process."""
    return NodeProcess(executable, domain_id, args=args, params=params, ros_args=ros_args,
                       log_dir=log_dir, env=env, cwd=cwd).start()


class NodeProcesses:
    """The processes of one test; ``stop_all()`` ends each (the fixture calls it)."""

    def __init__(self, domain_id: int, log_dir: str) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.processes: list[NodeProcess] = []

    def start(self, executable: str, args: Sequence[str] = (),
              params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
              env: Mapping[str, str] | None = None, cwd: str | None = None) -> NodeProcess:
        """Start ``executable`` on this test's domain and remember it for teardown."""
        proc = NodeProcess(executable, self.domain_id, args=args, params=params,
                           ros_args=ros_args, log_dir=self.log_dir, env=env, cwd=cwd)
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


@pytest.fixture(name='node_processes')
def node_processes_fixture(domain_id: int, tmp_path: Any) -> Iterator[NodeProcesses]:
    """
    Yield a NodeProcesses on the test's domain; every process is stopped on teardown.

    The processes' output is printed at teardown, so a failing test shows it.
    """
    procs = NodeProcesses(domain_id, str(tmp_path))
    try:
        yield procs
    finally:
        procs.stop_all()
        if procs.processes:
            sys.stdout.write('\n' + procs.describe() + '\n')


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
    """

    __test__ = False  # not a test class, despite the name

    def __init__(self, domain_id: int, name: str = 'test_probe',
                 parameter_overrides: Sequence[Any] | None = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions

        # rmw reads the discovery range at context creation: keep DDS on this machine.
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_STATIC_PEERS', None)
        self.domain_id = domain_id
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context,
                                      parameter_overrides=parameter_overrides)
        self.executor = SingleThreadedExecutor(context=self.context)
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
