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
Path intake off the executor's thread: serialized paths in, prepared followers out.

The controller subscribes ``path`` with ``raw=True``: rclpy then hands over the CDR bytes
instead of turning every pose into Python objects (about 16 us a pose on the executor's
thread, 1.6 s for 100,000 poses). ``PathIntake.submit`` (executor thread) leaves the bytes to
a worker thread, which reads them with numpy (``conversions.path_cdr_to_array``), compares
them with the path followed (the same path republished is not a new one) and prepares a new
``PathFollower`` on the path (``set_path``: the resampling and speed profile, tens of ms for
100,000 poses). The tick takes the latest result (``take``) and swaps the follower in
between two ticks, so the follower is only ever used from the tick, and commands keep
coming while a big path is taken in.

A fresh follower with the path set is what ``set_path`` on the old one gives: progress,
goal state, fallback plan and warm start all start over, and the node passes the last
command to every ``compute`` (the acceleration bounds start from it) and gives the new
follower the commands still in flight (``ControllerInputs.take_path``). The goal heading is
the path's last orientation, none when every pose has the identity orientation
(``conversions.path_goal_yaw``); a path is the same as another when its frame, points and
goal heading are.

Only the latest path waiting counts: one sent while another is being prepared replaces it.
The interpreter's switch interval is set to 1 ms (``GIL_SWITCH_INTERVAL``; Python's default
is 5 ms): the tick then waits at most about a millisecond for the GIL while the worker runs
(measured: a 2 ms ticker's largest gap 15 ms at 5 ms, 3 ms at 1 ms, for a 100,000-pose path).
"""

from __future__ import annotations

from dataclasses import dataclass
import sys
import threading
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from mpc_follower import conversions
from mpc_follower.core import PathFollower

FloatArray = NDArray[np.float64]
GIL_SWITCH_INTERVAL = 0.001   # s
# A serialized path up to this size (about 5,000 poses; parsed and prepared in about a
# millisecond) is taken in on the caller's thread, so the next tick follows it; larger ones
# go to the worker, and the command stream goes on meanwhile.
SYNC_BYTES = 400_000


@dataclass(frozen=True)
class PreparedPath:
    """
    A path taken in: its points, frame, and a follower on it (or why not).

    ``follower`` is None for an empty path, a malformed message (``malformed``), a path the
    follower refuses (``error``) or the path followed already (``same``: nothing to prepare).
    """

    points: FloatArray
    frame_id: str
    goal_yaw: float | None = None     # rad; None: no goal heading
    follower: PathFollower | None = None
    error: str = ''
    malformed: str = ''
    same: bool = False

    @property
    def empty(self) -> bool:
        """Return whether the path has no poses."""
        return not self.malformed and self.points.shape[0] == 0

    def same_as(self, frame_id: str | None, points: FloatArray | None,
                goal_yaw: float | None) -> bool:
        """Return whether this is the path (frame, points, goal heading) given."""
        return points is not None and frame_id == self.frame_id and \
            goal_yaw == self.goal_yaw and np.array_equal(points, self.points)


# (frame, points, goal heading) of the path followed; (None, None, None): none.
Current = Callable[[], tuple[str | None, FloatArray | None, float | None]]


class PathIntake:
    """
    A worker thread preparing followers from serialized paths; ``take`` from the tick.

    ``make_follower()`` returns a follower with the configuration in use (called on the
    worker); ``current()`` returns (frame, points, goal heading) of the path followed now
    (None, None, None: none), to recognize the same path republished.
    """

    def __init__(self, make_follower: Callable[[], PathFollower], current: Current) -> None:
        self._make_follower = make_follower
        self._current = current
        self._lock = threading.Condition()
        self._waiting: tuple[int, bytes] | None = None
        self._ready: PreparedPath | None = None
        self._seq = 0                 # submissions so far
        self._ready_seq = 0           # the submission ``_ready`` (or the last taken) came from
        self._busy = False
        self._closed = False
        self.taken_in = 0             # paths prepared (for diagnostics and tests)
        sys.setswitchinterval(min(sys.getswitchinterval(), GIL_SWITCH_INTERVAL))
        self._thread = threading.Thread(target=self._run, name='path_intake', daemon=True)
        self._thread.start()

    def submit(self, data: bytes) -> None:
        """
        Take in a serialized Path: here if it is small (``SYNC_BYTES``), else on the worker.

        The latest submission wins: a large path still being prepared when a later one is
        taken in is dropped.
        """
        with self._lock:
            self._seq += 1
            seq = self._seq
            if len(data) > SYNC_BYTES:
                self._waiting = (seq, bytes(data))
                self._lock.notify()
                return
            self._waiting = None
            pending = self._ready
        self._store(seq, self._prepare(bytes(data), pending))

    def _store(self, seq: int, result: PreparedPath | None) -> None:
        """Keep ``result`` for the tick unless a later submission was stored already."""
        if result is None:
            return
        with self._lock:
            if seq < self._ready_seq:
                return
            self._ready, self._ready_seq = result, seq
            self.taken_in += 1

    def take(self) -> PreparedPath | None:
        """Return the latest prepared path since the last call (None: none)."""
        with self._lock:
            ready, self._ready = self._ready, None
        return ready

    def idle(self) -> bool:
        """Return whether nothing is waiting, being prepared or ready."""
        with self._lock:
            return self._waiting is None and not self._busy and self._ready is None

    def close(self, timeout: float = 1.0) -> None:
        """Stop the worker (a path being prepared is finished first, up to ``timeout``)."""
        with self._lock:
            self._closed = True
            self._lock.notify()
        self._thread.join(timeout)

    def _run(self) -> None:
        while True:
            with self._lock:
                while self._waiting is None and not self._closed:
                    self._lock.wait()
                if self._closed:
                    return
                (seq, data), self._waiting = self._waiting, None
                self._busy = True
                pending = self._ready
            try:
                result = self._prepare(data, pending)
            finally:
                with self._lock:
                    self._busy = False
            self._store(seq, result)

    def _prepare(self, data: bytes, pending: PreparedPath | None) -> PreparedPath | None:
        """Read and prepare one path; None when it is the path already waiting for the tick."""
        try:
            points, frame = conversions.path_cdr_to_array(data)
        except ValueError as exc:
            return PreparedPath(np.zeros((0, 2)), '', malformed=str(exc))
        if points.shape[0] == 0:
            return PreparedPath(points, frame)
        goal_yaw = conversions.path_goal_yaw(points)
        if pending is not None:
            if pending.same_as(frame, points, goal_yaw):
                return None      # the tick has not taken it yet: it stands
        elif PreparedPath(points, frame, goal_yaw).same_as(*self._current()):
            return PreparedPath(points, frame, goal_yaw, same=True)
        follower = self._make_follower()
        try:
            follower.set_path(points, goal_yaw=goal_yaw)
        except ValueError as exc:
            return PreparedPath(points, frame, goal_yaw, error=str(exc))
        return PreparedPath(points, frame, goal_yaw, follower=follower)
