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
A fork server for the node tests: node processes forked from one that imported them once.

A node process spends most of its start-up importing (numpy, scipy, osqp, rclpy, the
messages, the node's module: about 1 s of CPU for a controller on a slow 2-core machine,
0.4 s on a fast one), and the node tests start about 270 of them. This server, one per
pytest worker (started at the first node a test starts through ``ros_helpers``), imports
the node modules once and forks each node from itself: the child runs the same console
script entry point (``mpc_follower.nodes.*_script``), with its own arguments, environment,
working folder and log file, in a session (process group) of its own, as ``NodeProcess``
starts it. What the child does not share with an exec'd node: the interpreter's start-up
and the imports (done before the fork, with the server's environment), and its command
line in ``/proc`` (the server's). So the tests of start-up itself (signals during the
imports, the console scripts, an installed workspace) and every node started with an
``env`` of its own exec as users do (``ros_helpers.NodeProcesses``).

No ROS context exists before the fork (``rclpy.init`` runs in the child), so the server has
no DDS thread; it is single-threaded and forks safely.

Protocol, one Unix stream connection per child: the client sends one JSON line (``argv``,
``env``, ``cwd``) with the log file's descriptor (``SCM_RIGHTS``); the server answers
``pid N``, then ``exit CODE`` once the child has ended (negative: killed by that signal, as
``subprocess``). The client may send ``kill SIG GROUP`` lines: the server signals the child
(``GROUP`` 1: its process group) only while it has not reaped it, so a pid is never signalled
after its reuse. When a child ends, the server SIGKILLs what is left of its process group
before reaping it, so that nothing the node started outlives it.

Nothing outlives the run: the server is SIGTERMed by the kernel when its pytest worker dies
(``PR_SET_PDEATHSIG``), and then SIGTERMs every child, as the kernel does an exec'd node of a
dead test process; each child is SIGTERMed by the kernel when the server dies, even by
SIGKILL.
"""

from __future__ import annotations

import array
import atexit
import importlib
import importlib.metadata
import json
import os
import pkgutil
import selectors
import signal
import socket
import sys
import threading
import time
import traceback
from typing import Any

from mpc_follower.tools.processes import die_with_parent_hook, HARD_TIMEOUT

PACKAGE = 'mpc_follower'
READY = b'ready\n'


# --------------------------------------------------------------------------- server


def entry_points() -> dict[str, Any]:
    """Return console script name -> entry point function, for this package's nodes."""
    found = {}
    for ep in importlib.metadata.entry_points(group='console_scripts'):
        if ep.value.startswith(f'{PACKAGE}.nodes:'):
            found[ep.name] = ep.load()
    return found


def preload() -> None:
    """Import every node module (and with them rclpy, the messages, numpy, scipy, osqp)."""
    nodes = importlib.import_module(f'{PACKAGE}.nodes')
    for info in pkgutil.iter_modules(nodes.__path__):
        try:
            importlib.import_module(f'{PACKAGE}.nodes.{info.name}')
        except ImportError:      # e.g. no tf2_msgs here: that node module imports in the child
            pass


def _recv_request(conn: socket.socket) -> tuple[dict[str, Any], int]:
    """Return the JSON request and the log file descriptor sent with it."""
    fds = array.array('i')
    data = b''
    while not data.endswith(b'\n'):
        msg, ancdata, _, _ = conn.recvmsg(1 << 20, socket.CMSG_LEN(fds.itemsize))
        if not msg:
            raise ConnectionError('the client closed before its request')
        data += msg
        for level, kind, payload in ancdata:
            if level == socket.SOL_SOCKET and kind == socket.SCM_RIGHTS:
                fds.frombytes(payload[:len(payload) - len(payload) % fds.itemsize])
    if len(fds) != 1:
        raise ConnectionError(f'{len(fds)} file descriptors with the request, not 1')
    return json.loads(data), fds[0]


def _run_child(request: dict[str, Any], log_fd: int, scripts: dict[str, Any],
               server_pid: int, closing: list[Any]) -> None:
    """In the forked child: become the node process of ``request``; never returns."""
    code = 1
    try:
        os.setsid()
        hook = die_with_parent_hook()
        if hook is not None:
            hook()
        if os.getppid() != server_pid:      # the server died before the hook was set
            os._exit(1)
        signal.set_wakeup_fd(-1)
        for sig in (signal.SIGCHLD, signal.SIGTERM, signal.SIGPIPE):
            signal.signal(sig, signal.SIG_DFL)
        signal.signal(signal.SIGPIPE, signal.SIG_IGN)      # as Python's own start-up
        signal.signal(signal.SIGINT, signal.default_int_handler)
        for item in closing:
            item.close()
        devnull = os.open(os.devnull, os.O_RDONLY)
        os.dup2(devnull, 0)
        os.dup2(log_fd, 1)
        os.dup2(log_fd, 2)
        os.close(devnull)
        os.close(log_fd)
        if request.get('cwd'):
            os.chdir(request['cwd'])
        os.environ.clear()
        os.environ.update(request['env'])
        sys.argv = list(request['argv'])
        atexit._clear()
        script = scripts[os.path.basename(sys.argv[0])]
        try:
            result = script()
            code = 0 if result is None else int(result)
        except SystemExit as stop:
            if stop.code is None or isinstance(stop.code, int):
                code = stop.code or 0
            else:
                print(stop.code, file=sys.stderr)
                code = 1
        except KeyboardInterrupt:
            traceback.print_exc()
            code = 128 + signal.SIGINT
        except BaseException:       # noqa: B902 - as the interpreter reports it
            traceback.print_exc()
            code = 1
        atexit._run_exitfuncs()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


class _Child:
    """The server's side of one forked node: its pid and its client's connection."""

    def __init__(self, pid: int, conn: socket.socket) -> None:
        self.pid = pid
        self.conn = conn
        self.buffer = b''
        self.open = True          # the connection is registered (its client still there)


def serve(path: str) -> None:
    """Listen on Unix socket ``path``; fork a node for each request; never returns."""
    scripts = entry_points()
    preload()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(path)
    listener.listen(64)
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    os.set_blocking(wake_r, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda *_: None)     # wakes the selector up
    children: dict[int, _Child] = {}

    def end(signum: int, frame: Any) -> None:
        # What the kernel does to an exec'd node when its test process dies (die_with_parent):
        # SIGTERM, on which a node stops cleanly (the recorder closes its bag).
        for child in children.values():
            try:
                os.kill(child.pid, signal.SIGTERM)
            except OSError:
                pass
        remove_socket(path)             # the client cannot, when its worker was killed
        os._exit(0)

    signal.signal(signal.SIGTERM, end)
    signal.signal(signal.SIGINT, end)
    sel = selectors.DefaultSelector()
    sel.register(listener, selectors.EVENT_READ, 'listen')
    sel.register(wake_r, selectors.EVENT_READ, 'wake')
    server_pid = os.getpid()
    sys.stdout.buffer.write(READY)
    sys.stdout.flush()

    def reap() -> None:
        for pid, child in list(children.items()):
            try:
                info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
            except ChildProcessError:
                info = None
            if info is None:
                continue
            try:
                os.killpg(pid, signal.SIGKILL)     # what it left (its group id is still its pid)
            except OSError:
                pass
            _, status = os.waitpid(pid, 0)
            del children[pid]
            if child.open:
                try:
                    child.conn.sendall(f'exit {os.waitstatus_to_exitcode(status)}\n'.encode())
                except OSError:
                    pass
                sel.unregister(child.conn)
            child.conn.close()

    while True:
        for key, _ in sel.select(timeout=1.0):
            if key.data == 'wake':
                try:
                    os.read(wake_r, 4096)
                except BlockingIOError:
                    pass
            elif key.data == 'listen':
                conn, _ = listener.accept()
                try:
                    request, log_fd = _recv_request(conn)
                except (ConnectionError, OSError, ValueError) as error:
                    print(f'node_forkserver: bad request: {error}', file=sys.stderr)
                    conn.close()
                    continue
                pid = os.fork()
                if pid == 0:
                    os.close(wake_r)
                    os.close(wake_w)
                    _run_child(request, log_fd, scripts, server_pid,
                               [sel, listener, conn, *[c.conn for c in children.values()]])
                os.close(log_fd)
                children[pid] = _Child(pid, conn)
                sel.register(conn, selectors.EVENT_READ, children[pid])
                conn.sendall(f'pid {pid}\n'.encode())
            else:
                child = key.data
                try:
                    data = child.conn.recv(4096)
                except OSError:
                    data = b''
                if not data:               # the client is gone: end its node
                    sel.unregister(child.conn)
                    child.open = False
                    try:
                        os.killpg(child.pid, signal.SIGKILL)
                    except OSError:
                        pass
                    continue
                child.buffer += data
                while b'\n' in child.buffer:
                    line, child.buffer = child.buffer.split(b'\n', 1)
                    _, sig, group = line.decode().split()
                    if child.pid in children:
                        try:
                            if group == '1':
                                os.killpg(child.pid, int(sig))
                            else:
                                os.kill(child.pid, int(sig))
                        except OSError:
                            pass
        reap()


# --------------------------------------------------------------------------- client


class ForkedChild:
    """
    A node forked by the server, with the part of ``subprocess.Popen`` NodeProcess uses.

    ``pid``, ``returncode``, ``poll()``, ``wait(timeout)``, ``send_signal(sig)``, and
    ``signal_group(sig)`` (the process group: no ``os.killpg`` from here).
    """

    def __init__(self, conn: socket.socket, pid: int) -> None:
        self._conn = conn
        self._buffer = b''
        self.pid = pid
        self.returncode: int | None = None

    def _read(self, timeout: float | None) -> None:
        self._conn.settimeout(timeout)
        try:
            data = self._conn.recv(4096)
        except (socket.timeout, BlockingIOError):
            return
        except OSError:
            data = b''
        if not data:       # the server is gone: its children got SIGTERM from the kernel
            if self.returncode is None:
                self.returncode = -signal.SIGTERM
            return
        self._buffer += data
        while b'\n' in self._buffer:
            line, self._buffer = self._buffer.split(b'\n', 1)
            word, value = line.decode().split()
            if word == 'exit':
                self.returncode = int(value)
                self._conn.close()

    def poll(self) -> int | None:
        """Return the exit code if the node has ended, else None."""
        if self.returncode is None:
            self._read(0.0)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        """Wait for the node to end; raise ``subprocess.TimeoutExpired`` after ``timeout``."""
        import subprocess
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.returncode is None:
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                raise subprocess.TimeoutExpired(str(self.pid), timeout)
            self._read(left)
        return self.returncode

    def _send(self, sig: int, group: bool) -> None:
        if self.returncode is None:
            try:
                self._conn.sendall(f'kill {int(sig)} {int(group)}\n'.encode())
            except OSError:
                pass

    def send_signal(self, sig: int) -> None:
        """Signal the node (if the server has not reaped it)."""
        self._send(sig, False)

    def signal_group(self, sig: int) -> None:
        """Signal the node's process group (if the server has not reaped its leader)."""
        self._send(sig, True)


class ForkServer:
    """The server process of this pytest worker, started on the first ``spawn``."""

    def __init__(self) -> None:
        self._process: Any = None
        self._path = ''
        self._lock = threading.Lock()

    def _start(self) -> None:
        import subprocess
        import tempfile
        self._remove_socket()             # a server that died: its folder
        folder = tempfile.mkdtemp(prefix='mpc_follower_forkserver_')
        self._path = os.path.join(folder, 'socket')
        env = dict(os.environ, PYTHONUNBUFFERED='1')
        self._process = subprocess.Popen(
            [sys.executable, __file__, self._path], stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE, env=env, preexec_fn=die_with_parent_hook())
        ready = self._process.stdout.readline()    # after the imports
        if ready != READY:
            raise RuntimeError(f'node fork server did not start ({ready!r}, exit '
                               f'{self._process.poll()})')

    def spawn(self, argv: list[str], env: dict[str, str], cwd: str | None,
              log_fd: int) -> ForkedChild:
        """Fork a node running ``argv`` (a console script of this package); return it."""
        with self._lock:
            if self._process is None or self._process.poll() is not None:
                self._start()
        conn = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        conn.settimeout(HARD_TIMEOUT)
        conn.connect(self._path)
        request = json.dumps({'argv': argv, 'env': env, 'cwd': cwd}).encode() + b'\n'
        conn.sendmsg([request], [(socket.SOL_SOCKET, socket.SCM_RIGHTS,
                                  array.array('i', [log_fd]))])
        line = b''
        while not line.endswith(b'\n'):
            data = conn.recv(1)
            if not data:
                raise RuntimeError('node fork server closed the connection')
            line += data
        word, pid = line.decode().split()
        assert word == 'pid', line
        return ForkedChild(conn, int(pid))

    @property
    def pid(self) -> int | None:
        """Return the server's process id (None before the first spawn)."""
        return None if self._process is None else self._process.pid

    def close(self) -> None:
        """End the server (and with it any node still running)."""
        if self._process is not None and self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=10.0)
            except Exception:      # noqa: B902 - ends the session; nothing else to do
                self._process.kill()
        self._remove_socket()

    def _remove_socket(self) -> None:
        if self._path:
            remove_socket(self._path)
            self._path = ''


def remove_socket(path: str) -> None:
    """Remove the server's socket ``path`` and its folder, if they are still there."""
    for remove, item in ((os.unlink, path), (os.rmdir, os.path.dirname(path))):
        try:
            remove(item)
        except OSError:
            pass


SERVER = ForkServer()
atexit.register(SERVER.close)      # the end of the pytest worker: the server (and any node)


def scripts() -> set[str]:
    """Return the console scripts the server can fork (this package's nodes)."""
    return {ep.name for ep in importlib.metadata.entry_points(group='console_scripts')
            if ep.value.startswith(f'{PACKAGE}.nodes:')}


if __name__ == '__main__':
    serve(sys.argv[1])
