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
ROS node processes: their environment, their DDS domain, starting and stopping them.

Shared by ``demo`` and the node tests (``test/ros_helpers.py``); imports no ROS module, so
it works without a ROS environment (the processes it starts bring their own).

* ``ros_env(domain_id)``: the environment of every ROS process: ``ROS_DOMAIN_ID``, DDS on
  this machine only (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, no ``ROS_STATIC_PEERS``),
  unbuffered Python output and ROS logging, no colours in logs. These win over the
  shell's environment and over any extra variables.
* ``allocate_domain_id()``: a ROS_DOMAIN_ID in 1..100 held exclusively (``fcntl.flock`` on
  ``/tmp/mpc_follower_domains/<id>.lock``) while a block runs, so that test runs under
  pytest-xdist, demos and other people's runs on the same machine never share a domain.
  Never the shell's ``ROS_DOMAIN_ID`` (where a real robot may listen to ``cmd_vel``), and
  never a domain on which DDS participants already run here (``busy_domains``: the UDP
  ports they bind, from ``/proc/net/udp*``). The lock file goes when it is released, the
  directory when it is empty.
* ``NodeProcess``: an installed console script run as its own process (own session, so
  its own process group) with ``--ros-args -p name:=value`` parameters (``format_param``),
  stdout and stderr captured to a log file; ``stop()`` sends SIGINT, waits, then SIGKILLs
  the process group, and returns the exit code.
"""

from __future__ import annotations

import contextlib
import ctypes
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
from typing import Any, Callable, IO, Iterator, Mapping, MutableMapping, Sequence

HARD_TIMEOUT = 60.0          # s: the longest any wait here lasts
STOP_TIMEOUT = 10.0          # s a process gets to exit after the stop signal
DOMAIN_LOCK_DIR = '/tmp/mpc_follower_domains'
DOMAIN_IDS = range(1, 101)
DDS_PORT_BASE = 7400         # RTPS well-known ports: PB
DDS_DOMAIN_GAIN = 250        # ... and DG, ports per domain
UDP_TABLES = ('/proc/net/udp', '/proc/net/udp6')
_PR_SET_PDEATHSIG = 1        # prctl option (linux/prctl.h)


class DomainBusyError(RuntimeError):
    """No ROS domain id (or not the requested one) could be locked in time."""


# --------------------------------------------------------------------------- environment


def localhost_dds(environ: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Keep DDS discovery on this machine in ``environ`` (changed in place, returned)."""
    environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    environ.pop('ROS_STATIC_PEERS', None)
    return environ


def ros_env(domain_id: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """
    Return os.environ, then ``extra``, then the ROS settings every node process needs.

    The ROS settings come last, so they win over both (a ``ROS_DOMAIN_ID`` exported in the
    shell, or carried by a copy of the environment in ``extra``, never moves a node to
    another domain): ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (DDS stays on
    this machine; ROS_STATIC_PEERS is removed), unbuffered Python output and ROS logging,
    and no colours in logs.
    """
    env = dict(os.environ)
    env.update(extra or {})
    env.update({
        'ROS_DOMAIN_ID': str(int(domain_id)),
        'PYTHONUNBUFFERED': '1',
        'RCUTILS_LOGGING_BUFFERED_STREAM': '0',
        'RCUTILS_COLORIZED_OUTPUT': '0',
    })
    localhost_dds(env)
    return env


# --------------------------------------------------------------------------- domains


def _bound_udp_ports(tables: Sequence[str] = UDP_TABLES) -> set[int]:
    """Return the local ports of every UDP socket on this machine (``/proc/net/udp*``)."""
    ports: set[int] = set()
    for table in tables:
        try:
            with open(table, encoding='ascii') as f:
                lines = f.read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1 and ':' in fields[1]:
                with contextlib.suppress(ValueError):
                    ports.add(int(fields[1].rsplit(':', 1)[1], 16))
    return ports


def dds_port_range(domain_id: int) -> range:
    """
    Return the UDP ports of DDS domain ``domain_id`` (RTPS well-known ports).

    Port base 7400, domain gain 250: every Fast DDS participant binds, on its domain,
    unicast discovery and user ports ``7410 + 250 d + 2 i`` and ``7411 + 250 d + 2 i``
    (i: its participant index) and, with multicast discovery, ``7400 + 250 d``; all in
    ``[7400 + 250 d, 7400 + 250 d + 249]``. For d in 1..100 the range stays below
    Linux's ephemeral ports (32768 and up), so no unrelated socket falls in it.
    """
    base = DDS_PORT_BASE + DDS_DOMAIN_GAIN * int(domain_id)
    return range(base, base + DDS_DOMAIN_GAIN)


def busy_domains(tables: Sequence[str] = UDP_TABLES) -> set[int]:
    """
    Return the domain ids (0..232) on which some DDS participant runs on this machine.

    Read from the UDP ports bound here (``dds_port_range``): with discovery on localhost
    that is every participant that could be seen. Participants in other network
    namespaces (containers) are not seen.
    """
    return {(port - DDS_PORT_BASE) // DDS_DOMAIN_GAIN
            for port in _bound_udp_ports(tables) if DDS_PORT_BASE <= port < 65536}


def shell_domain_id(environ: Mapping[str, str] | None = None) -> int | None:
    """Return the ROS_DOMAIN_ID of ``environ`` (default os.environ), None if unset or bad."""
    value = (os.environ if environ is None else environ).get('ROS_DOMAIN_ID', '').strip()
    try:
        return int(value)
    except ValueError:
        return None


def _lock_path(lock_dir: str, domain_id: int) -> str:
    return os.path.join(lock_dir, f'{domain_id}.lock')


def _lock_domain(domain_id: int, lock_dir: str) -> int | None:
    """
    Return the descriptor of the locked ``<lock_dir>/<id>.lock``, or None if taken.

    A lock file is unlinked when its holder releases it (``_release_domain``), so a lock
    taken on a file that was unlinked meanwhile is worthless: the lock counts only if the
    path still names the locked file afterwards.
    """
    path = _lock_path(lock_dir, domain_id)
    try:
        if not os.path.isdir(lock_dir):
            os.makedirs(lock_dir, exist_ok=True)
            with contextlib.suppress(OSError):
                os.chmod(lock_dir, 0o1777)      # shared by every user, like /tmp
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:     # the directory went away meanwhile, or is not ours: try later
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        if os.stat(path).st_ino != os.fstat(fd).st_ino:
            raise FileNotFoundError(path)
    except OSError as exc:
        os.close(fd)
        if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK, errno.ENOENT):
            return None
        raise
    with contextlib.suppress(OSError):
        os.fchmod(fd, 0o666)        # others may unlink it too (the directory is sticky)
    return fd


def _release_domain(fd: int, domain_id: int, lock_dir: str) -> None:
    """Unlink the lock file (still locked), unlock it; remove the directory once empty."""
    with contextlib.suppress(OSError):
        os.unlink(_lock_path(lock_dir, domain_id))
    fcntl.flock(fd, fcntl.LOCK_UN)
    os.close(fd)
    with contextlib.suppress(OSError):
        os.rmdir(lock_dir)          # fails while another id is held (or by another user)


@contextlib.contextmanager
def allocate_domain_id(timeout: float = HARD_TIMEOUT, requested: int | None = None,
                       lock_dir: str = DOMAIN_LOCK_DIR,
                       busy: Callable[[], set[int]] = busy_domains,
                       domain_ids: Sequence[int] = DOMAIN_IDS) -> Iterator[int]:
    """
    Hold an exclusive lock on a free ROS domain id while the block runs; yield the id.

    ``requested``: that id only (even the shell's, or one with participants: the caller
    asked for it). Else one of ``domain_ids`` (1..100) in a random order, never the shell's
    ``ROS_DOMAIN_ID`` (a robot may listen there) and none on which ``busy()`` sees DDS
    participants already. Tried again every 0.2 s until ``timeout`` s have passed (0:
    once), then DomainBusyError. The lock is an ``fcntl.flock`` on ``<lock_dir>/<id>.lock``:
    released when the block ends or the process dies; child processes do not inherit it.
    On release the file is unlinked and the directory removed once empty, so nothing is
    left in /tmp (a holder that died leaves its file, which the next holder reuses).
    """
    shell = shell_domain_id()
    ids = [int(requested)] if requested is not None else \
        [int(d) for d in domain_ids if d != shell]
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    deadline = time.monotonic() + timeout
    while True:
        taken = busy() if requested is None else set()
        for candidate in ids:
            if candidate in taken:
                continue
            fd = _lock_domain(candidate, lock_dir)
            if fd is None:
                continue
            try:
                yield candidate
            finally:
                _release_domain(fd, candidate, lock_dir)
            return
        if time.monotonic() >= deadline:
            what = f'ROS_DOMAIN_ID {requested} is' if requested is not None else (
                f'no ROS_DOMAIN_ID in {min(domain_ids)}..{max(domain_ids)} (but the '
                f"shell's {shell}) without DDS participants is")
            raise DomainBusyError(f'{what} free ({lock_dir}) after {timeout:g} s')
        time.sleep(0.2)


# --------------------------------------------------------------------------- command lines


def find_executable(name: str) -> str:
    """
    Return the path of console script ``name``: this Python's scripts folder, else PATH.

    An absolute ``name`` is returned as it is. Raises FileNotFoundError.
    """
    if os.path.isabs(name):
        return name
    for folder in (sysconfig.get_path('scripts'), os.path.dirname(sys.executable)):
        path = os.path.join(folder, name)
        if os.path.isfile(path) and os.access(path, os.X_OK):
            return path
    found = shutil.which(name)
    if found is None:
        raise FileNotFoundError(f'console script {name!r} not found '
                                '(is mpc_follower installed?)')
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


def node_command(executable: str, args: Sequence[str] = (),
                 params: Mapping[str, Any] | None = None,
                 ros_args: Sequence[str] = ()) -> list[str]:
    """
    Return the command line of a node: ``executable args --ros-args -p ... ros_args``.

    The ``-p`` parameters come before ``ros_args``, so a ``--params-file`` there wins for
    the parameters both set (the later assignment wins). No ``--ros-args`` without either.
    """
    ros: list[str] = []
    for key, value in (params or {}).items():
        ros += ['-p', f'{key}:={format_param(value)}']
    ros += list(ros_args)
    return [find_executable(executable), *args, *(['--ros-args', *ros] if ros else [])]


# --------------------------------------------------------------------------- processes


def die_with_parent_hook() -> Callable[[], None] | None:
    """
    Return a ``preexec_fn`` that has the kernel SIGTERM the child when its parent dies.

    "Parent" is the thread that started the child: a child started from a thread that ends
    before the process gets its SIGTERM then. Called in a process itself, the hook has that
    process SIGTERMed when the thread that started it ends (the test workers do that).

    ``prctl`` is looked up here, in the parent: a child forked from a multi-threaded parent
    (the DDS threads) must not load libraries or resolve symbols before it execs, so the
    returned closure only calls the function it was given. None where there is no prctl.
    """
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    prctl.argtypes = (ctypes.c_int, ctypes.c_ulong)
    prctl.restype = ctypes.c_int
    option, sig = _PR_SET_PDEATHSIG, int(signal.SIGTERM)

    def hook() -> None:
        prctl(option, sig)

    return hook


class NodeProcess:
    """
    A ROS node run as its own process (own session and process group) from a console script.

    Output (stdout and stderr, interleaved) goes to ``log_path``: ``log_dir/log_name``, or a
    new unique ``<name>_*.log`` in ``log_dir`` (default: a new temporary folder, removed
    when the process is stopped); ROS's own log files go to ``log_dir/ros_log`` unless
    ``env`` sets ``ROS_LOG_DIR``. The environment is ``ros_env(domain_id, env)``: ``env``
    cannot change the domain nor the discovery range.
    ``die_with_parent``: the kernel sends the node SIGTERM should this process (the thread that
    called ``start``) die, even by SIGKILL (Linux).
    ``stop()`` always ends the process: a signal, wait, then SIGKILL to its process group.
    """

    def __init__(self, executable: str, domain_id: int, args: Sequence[str] = (),
                 params: Mapping[str, Any] | None = None, ros_args: Sequence[str] = (),
                 log_dir: str | os.PathLike | None = None, env: Mapping[str, str] | None = None,
                 name: str | None = None, cwd: str | os.PathLike | None = None, *,
                 log_name: str | None = None, die_with_parent: bool = False) -> None:
        self.cmd = node_command(executable, args, params, ros_args)
        self.executable = self.cmd[0]
        self.name = name or os.path.basename(executable)
        self.cwd = cwd
        self.die_with_parent = die_with_parent
        self._own_log_dir = log_dir is None
        log_dir = str(log_dir) if log_dir is not None else \
            tempfile.mkdtemp(prefix='mpc_follower_node_')
        os.makedirs(log_dir, exist_ok=True)
        self.log_dir = log_dir
        if log_name is not None:
            self.log_path = os.path.join(log_dir, log_name)
        else:
            fd, self.log_path = tempfile.mkstemp(prefix=f'{self.name}_', suffix='.log',
                                                 dir=log_dir)
            os.close(fd)
        self.env = ros_env(domain_id, {'ROS_LOG_DIR': os.path.join(log_dir, 'ros_log'),
                                       **(env or {})})
        self.domain_id = int(self.env['ROS_DOMAIN_ID'])     # what the process really gets
        self._log_file: IO[bytes] | None = None
        self.process: subprocess.Popen | None = None
        self.returncode: int | None = None

    def start(self) -> 'NodeProcess':
        """Start the process (output to ``log_path``) and return self."""
        self._log_file = open(self.log_path, 'wb')
        self.process = subprocess.Popen(
            self.cmd, stdin=subprocess.DEVNULL, stdout=self._log_file,
            stderr=subprocess.STDOUT, env=self.env, cwd=self.cwd, start_new_session=True,
            preexec_fn=die_with_parent_hook() if self.die_with_parent else None)
        return self

    @property
    def pid(self) -> int:
        """Return the process id (also its process group id)."""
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

    def signal_group(self, sig: int) -> None:
        """Send ``sig`` to the process group (if its leader has not been reaped yet)."""
        if self.process is not None and self.returncode is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.process.pid, sig)

    def _wait_unreaped(self, timeout: float) -> bool:
        """
        Wait up to ``timeout`` s for the process to exit, leaving it unreaped (a zombie).

        While it is a zombie its pid (the process group id) cannot be reused, so the group
        can still be killed safely. Return whether it exited.
        """
        assert self.process is not None, 'not started'
        deadline = time.monotonic() + timeout
        while True:
            try:
                info = os.waitid(os.P_PID, self.process.pid,
                                 os.WEXITED | os.WNOHANG | os.WNOWAIT)
            except ChildProcessError:       # already reaped
                return True
            if info is not None:
                return True
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.02)

    def kill(self) -> int:
        """
        SIGKILL the process group and reap the process; return its exit code.

        The group is killed once, before the leader is reaped (its pid is still ours then);
        once the process has been reaped (here, by ``wait`` or ``poll``) the pid may belong
        to another process already, so only the cached exit code is returned.
        """
        if self.process is None or self.returncode is not None:
            return self.returncode if self.returncode is not None else 0
        self.signal_group(signal.SIGKILL)
        try:
            self.process.wait(timeout=HARD_TIMEOUT)
        except subprocess.TimeoutExpired:   # not reaped (stuck in the kernel): report -9
            return -signal.SIGKILL
        self._finish(self.process.returncode)
        return self.returncode

    def remove_log_dir(self) -> None:
        """Remove the temporary log folder made for this process (none given), once ended."""
        if self._own_log_dir and self.returncode is not None:
            shutil.rmtree(self.log_dir, ignore_errors=True)
            self._own_log_dir = False

    def stop(self, timeout: float = STOP_TIMEOUT, sig: int = signal.SIGINT,
             group: bool = False) -> int:
        """
        End the process: ``sig``, wait ``timeout`` s, then SIGKILL; return the exit code.

        ``sig`` goes to the process (``group``: to its whole process group). The group is
        SIGKILLed at the end in any case, so that nothing the process started outlives it.
        A process that had to be killed returns -9 (negative signal number).
        """
        if self.process is None:
            return self.returncode if self.returncode is not None else 0
        if self.returncode is None and not self._wait_unreaped(0.0):
            if group:
                self.signal_group(sig)
            else:
                self._signal_unreaped(sig)
            self._wait_unreaped(timeout)
        return self.kill()

    def _signal_unreaped(self, sig: int) -> None:
        """Send ``sig`` to the process, which ``_wait_unreaped`` found not yet reaped."""
        with contextlib.suppress(ProcessLookupError):
            os.kill(self.process.pid, sig)    # our unreaped child: still its pid

    def _finish(self, code: int) -> None:
        self.returncode = code
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None

    def output(self) -> str:
        """Return everything the process wrote so far (stdout and stderr)."""
        try:
            with open(self.log_path, 'rb') as f:
                return f.read().decode('utf-8', errors='replace')
        except OSError:
            return ''

    def tail(self, lines: int = 15) -> str:
        """Return the last ``lines`` lines of the output."""
        return '\n'.join(self.output().splitlines()[-lines:])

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
        return (f'$ {" ".join(self.cmd)}\n(ROS_DOMAIN_ID={self.env["ROS_DOMAIN_ID"]}, '
                f'exit code {self.returncode})\n{self.output()}')

    def __enter__(self) -> 'NodeProcess':
        if self.process is None:
            self.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
        if exc[0] is not None:
            sys.stdout.write(f'\n--- {self.name} ---\n{self.describe()}\n')
        self.remove_log_dir()
