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
Where the controller node's inputs become the core's: odometry, paths and TF in.

``ControllerInputs`` holds the latest valid odometry and the followed path as arrays
(``mpc_follower.conversions``), decides what is invalid (a non-finite pose, a path the
follower refuses, a path in another frame than odometry's when there is no TF) or stale
(``odom_age``), swaps in the follower prepared on a new path (``take_path``, from
``nodes/path_intake.py``) and gives the tick the core's inputs (``control_input``: the pose,
twist and stamp, with latency compensation; ``path_pose`` brings the pose into the path's
frame through TF). It keeps the commands sent (``sent``): the follower is told those that
were not its own answer, and a new path's follower is given those still in flight. It logs
through the node's logger; the rules are in ``docs/controller.md``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from rclpy.time import Time

from mpc_follower import conversions
from mpc_follower.conversions import OdometryReading
from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.model import exact_step
from mpc_follower.core.transforms import TransformBuffer
from mpc_follower.nodes.parameters import NodeSettings
from mpc_follower.nodes.path_intake import PreparedPath

REPEAT_LOG_PERIOD = 1.0   # s: the same refusal is logged at most this often
# Commands sent are kept this long beyond input_delay + max_odom_latency (s), for a new
# path's follower: its prediction starts from the commands in flight at the odometry's stamp.
COMMAND_HISTORY_MARGIN = 1.0
# An odometry stamp off the node clock by more than max_odom_latency is called a clock skew
# only when every odometry of at least SKEW_TICKS ticks over SKEW_PERSISTENCE s (node clock)
# is so: one late tick (a busy machine) makes one old stamp, a skew makes them all.
SKEW_TICKS = 5
SKEW_PERSISTENCE = 1.0


@dataclass(frozen=True)
class Odom:
    """The latest valid odometry."""

    pose: NDArray[np.float64]
    frame_id: str
    received: Time
    stamp_ns: int | None    # header.stamp in ns; None when unset (zero), negative or invalid
    twist: tuple[float, float] = (math.nan, math.nan)   # (v, w) measured; NaN: unknown


@dataclass(frozen=True)
class ControlInput:
    """What ``PathFollower.compute`` gets from odometry at a tick."""

    pose: NDArray[np.float64]       # odometry's pose (predicted to now without a drive train)
    twist: tuple[float, float]      # measured (v, w) at ``stamp``, NaN where unknown
    stamp: float | None             # s (node clock) when the pose was true; None: now


@dataclass(frozen=True)
class PathPose:
    """The robot's pose in the path's frame, or why there is none (a TF error)."""

    pose: NDArray[np.float64] | None
    tf_error: str = ''
    tf_age: float | None = None   # s since the oldest dynamic edge used was stamped


class ControllerInputs:
    """The latest odometry and path of the controller node, checked, as the core takes them."""

    def __init__(self, follower: PathFollower, settings: NodeSettings, logger: Any,
                 tf: TransformBuffer | None = None, tf_missing: str = '') -> None:
        self.follower = follower        # replaced by the one prepared on each new path
        self.settings = settings        # replaced by the node when parameters change
        self._log = logger
        self.tf = tf                    # None: no TF (tf2_msgs missing, ``tf_missing`` says)
        self.tf_missing = tf_missing
        self.odom: Odom | None = None
        self.odom_invalid = ''          # why the latest odometry is unusable ('' = usable)
        self.path_frame: str | None = None   # frame of the followed path ('' = odometry's)
        self.path_points: NDArray[np.float64] | None = None   # as given to set_path
        self.path_goal_yaw: float | None = None   # the followed path's goal heading (rad)
        # The commands sent (t in s on the node clock, v, w), the latest last.
        self._sent: deque[tuple[float, float, float]] = deque()
        self.path_error = ''            # why the last path was refused ('' = not refused)
        # Odometry stamps off the node clock: since when (node clock, s) and for how many
        # ticks in a row, and the smallest offset of that run (None: the latest was not off).
        self._skew: tuple[float, int, float] | None = None
        self._same_after_goal_logged = False    # the same path after the goal: logged once
        self._last_refusal: tuple[str, float] = ('', -math.inf)   # (reason, monotonic time)

    def odom_frame(self) -> str:
        """Return odometry's frame: ``odom_frame_id`` if set, else the latest odometry's."""
        if self.settings.odom_frame_id:
            return self.settings.odom_frame_id
        return self.odom.frame_id if self.odom is not None else ''

    def current_path(self) -> tuple[str | None, NDArray[np.float64] | None, float | None]:
        """Return (frame, points, goal heading) of the followed path (None, None, None: none)."""
        return self.path_frame, self.path_points, self.path_goal_yaw

    # ------------------------------------------------------------------ messages

    def on_odom(self, msg: OdometryReading, now: Time) -> None:
        """
        Keep ``msg`` as the latest odometry (received ``now``) unless it is invalid.

        A non-finite pose means the estimate is broken: the odometry is invalid (the tick
        stops) until a finite one arrives. Odometry in another frame than ``odom_frame_id``
        is ignored.
        """
        pose = msg.pose
        x, y, yaw = pose.tolist()
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(yaw)):
            self.odom_invalid = f'odometry with a non-finite pose {pose.tolist()}'
            self._log.warning(f'{self.odom_invalid}: stopping until finite odometry arrives',
                              throttle_duration_sec=2.0)
            return
        frame = msg.frame_id
        expected = self.settings.odom_frame_id
        if expected and frame and frame != expected:
            self._log.warning(
                f"ignoring odometry in frame '{frame}': odom_frame_id is '{expected}'",
                throttle_duration_sec=2.0)
            return
        if self.odom_invalid:
            self._log.info('finite odometry again', throttle_duration_sec=1.0)
            self.odom_invalid = ''
        self.odom = Odom(pose=pose, frame_id=frame or expected, received=now,
                         stamp_ns=msg.stamp_ns, twist=msg.twist)

    def take_path(self, prepared: PreparedPath, cfg: MpcConfig) -> bool:
        """Follow a path taken in, or stop (empty, refused); return whether it is new."""
        if prepared.malformed:
            self._log.error(f'ignoring a malformed path message: {prepared.malformed}',
                            throttle_duration_sec=REPEAT_LOG_PERIOD)
            return False
        points, frame = prepared.points, prepared.frame_id
        if prepared.empty:
            self.forget_path()
            self.path_error = ''
            self._log.info('received an empty path: stopping', throttle_duration_sec=1.0)
            return False
        if prepared.same_as(*self.current_path()):
            # The same path again (republished): keep progress and goal state. A publisher
            # that republishes at a rate must not start the robot over after the goal.
            if self.follower.goal_reached and not self._same_after_goal_logged:
                self._same_after_goal_logged = True
                self._log.info(
                    'the same path again after its goal was reached: ignored, the robot '
                    'stays (a path republished must not start it over). To drive it again, '
                    'publish an empty path first (path_publisher --ros-args -p empty:=true), '
                    'then the path; or publish a different one')
            return False
        if not frame:
            self._log.warning("path has an empty frame_id: taking it to be in odometry's frame",
                              throttle_duration_sec=5.0)
        reason = self.frame_refusal(frame)
        if reason:
            self.refuse_path(reason)
            return False
        follower = prepared.follower
        error = prepared.error
        if follower is None and not error:
            # Taken for the path followed, which the tick has forgotten meanwhile.
            follower = PathFollower(cfg)
            try:
                follower.set_path(points, goal_yaw=prepared.goal_yaw)
            except ValueError as exc:
                error = str(exc)
        if error:
            self.refuse_path(error)
            return False
        if follower.config != cfg:   # parameters changed while it was prepared
            follower.update_config(cfg)
        for t, v, w in self._sent:   # the commands in flight carry over
            follower.commanded(t, v, w)
        self.follower = follower
        self.path_frame = frame
        self.path_points = points
        self.path_goal_yaw = prepared.goal_yaw
        self.path_error = ''
        self._same_after_goal_logged = False
        self._log.info(f'following a new path of {points.shape[0]} poses'
                       + (f" in '{frame}'" if frame else ''), throttle_duration_sec=1.0)
        return True

    def forget_path(self) -> None:
        """Stop following: the follower and the inputs forget the path."""
        self.follower.clear_path()
        self.path_frame = None
        self.path_points = None
        self.path_goal_yaw = None

    def refuse_path(self, reason: str) -> None:
        """Forget the path (stop) and remember why."""
        self.forget_path()
        self.path_error = reason
        # Throttled per reason (rclpy throttles per call site, which would hide a new reason).
        now = time.monotonic()
        if reason != self._last_refusal[0] or now - self._last_refusal[1] >= REPEAT_LOG_PERIOD:
            self._last_refusal = (reason, now)
            self._log.error(f'path refused, stopping: {reason}')

    def frame_refusal(self, path_frame: str | None) -> str:
        """Return why a path in ``path_frame`` cannot be followed ('' = it can)."""
        expected = self.odom_frame()
        if self.tf is None and path_frame and expected and \
                path_frame.lstrip('/') != expected.lstrip('/'):
            return frame_mismatch(path_frame, expected, self.tf_missing)
        return ''

    # ------------------------------------------------------------------ tick

    def odom_age(self, now: Time) -> float | None:
        """Return how long ago (node clock) the latest odometry came, None if none came."""
        if self.odom is None:
            return None
        return (now - self.odom.received).nanoseconds * 1e-9

    def fresh(self, odom_age: float | None) -> bool:
        """Return whether odometry of this age is usable (within ``odom_timeout``)."""
        return odom_age is not None and 0.0 <= odom_age <= self.settings.odom_timeout

    def check_path_frame(self) -> None:
        """Without TF: refuse the followed path if it is not (or no longer) in odometry's frame."""
        reason = self.frame_refusal(self.path_frame)
        if reason:
            self.refuse_path(reason)

    def path_pose(self, pose: NDArray[np.float64], now_s: float) -> PathPose:
        """
        Return odometry's ``pose`` in the path's frame, through TF when the frames differ.

        The latest transform path <- odometry is used; a dynamic edge on the chain older
        than ``transform_timeout`` on the node clock (``now_s``), an unknown frame or a
        broken chain is a TF error. A path in odometry's own frame needs no TF.
        """
        path_frame = (self.path_frame or '').lstrip('/')
        odom_frame = self.odom_frame().lstrip('/')
        if not path_frame or path_frame == odom_frame or self.tf is None:
            return PathPose(pose)
        if not odom_frame:
            return PathPose(None, f"odometry has no frame_id: no TF lookup into '{path_frame}' "
                                  'possible (set odom_frame_id)')
        result = self.tf.lookup(path_frame, odom_frame, now=now_s)
        if not result.ok:
            return PathPose(None, result.error)
        age = None if result.stamp is None else now_s - result.stamp
        return PathPose(result.transform.pose_2d(pose), '', age)

    def control_input(self, now: Time, last_command: tuple[float, float],
                      cfg: MpcConfig) -> ControlInput:
        """
        Return the core's inputs from the latest odometry at the tick ``now``.

        Odometry is sampled up to a sim or driver period before the tick; at 0.5 m/s 20 ms of
        that is a centimetre. Latency compensation uses the message stamp (the time the pose
        was true) and only when its age on the node's clock is in (0, max_odom_latency]; a
        stamp further off is not used. That is logged as a clock skew (other clocks,
        use_sim_time on one side only) when it persists (``SKEW_TICKS`` ticks over
        ``SKEW_PERSISTENCE`` s) measured against the odometry's reception, not the tick: a
        tick that a busy machine runs late sees an old stamp once, a skew sees them all.
        Without a drive-train model (``input_delay`` and both lags 0) the pose is driven to
        ``now`` with the last command (``predict_pose``) and the stamp is None; with one, the
        stamp goes to the core, whose one prediction runs from it through the commands in
        flight to when the command takes effect (None: the pose is taken as now's).
        """
        odom = self.odom
        stamp, age = None, 0.0
        if self.settings.latency_compensation and odom.stamp_ns is not None:
            age = (now.nanoseconds - odom.stamp_ns) * 1e-9
            limit = self.settings.max_odom_latency
            self._check_skew(now.nanoseconds * 1e-9,
                             (odom.received.nanoseconds - odom.stamp_ns) * 1e-9, limit)
            if -limit <= age <= limit and age > 0.0:
                stamp = odom.stamp_ns * 1e-9
        if cfg.input_delay == 0.0 and not cfg.lag_states:
            pose = odom.pose if stamp is None else predict_pose(
                odom.pose, last_command, age, self.settings.max_odom_latency)
            return ControlInput(pose, odom.twist, None)
        return ControlInput(odom.pose, odom.twist, stamp)

    def _check_skew(self, now_s: float, offset: float, limit: float) -> None:
        """Warn (throttled) when odometry's reception-to-stamp ``offset`` stays off."""
        if -limit <= offset <= limit:
            self._skew = None
            return
        if self._skew is None or (self._skew[2] > 0.0) != (offset > 0.0):
            self._skew = (now_s, 0, offset)     # a new run (or the other way off)
        since, ticks, smallest = self._skew
        smallest = min(smallest, offset, key=abs)
        self._skew = (since, ticks + 1, smallest)
        if ticks + 1 >= SKEW_TICKS and now_s - since >= SKEW_PERSISTENCE:
            self._log.warning(
                f'odometry stamps have been {abs(smallest):.3f} s or more off the node clock '
                f"({'older' if smallest > 0.0 else 'newer'} than their reception) for "
                f'{now_s - since:.1f} s (clock skew? use_sim_time mismatch?): no latency '
                f'compensation (max_odom_latency {limit:g} s)', throttle_duration_sec=5.0)

    # ------------------------------------------------------------------ commands sent

    def sent(self, t: float, v: float, w: float, answer: bool) -> None:
        """
        Record the command (v, w) published at ``t`` (s, node clock).

        ``answer``: it is the follower's own answer of this tick (which the follower records
        itself); otherwise the follower is told (``commanded``). Commands older than
        ``input_delay + max_odom_latency`` and a margin are forgotten; a clock that went
        back drops the later ones.
        """
        sent = self._sent
        while sent and sent[-1][0] >= t:
            sent.pop()
        sent.append((t, v, w))
        keep = (self.follower.config.input_delay + self.settings.max_odom_latency
                + COMMAND_HISTORY_MARGIN)
        while len(sent) > 1 and sent[1][0] <= t - keep:
            sent.popleft()
        if not answer:
            self.follower.commanded(t, v, w)


def predict_pose(pose: NDArray[np.float64], command: tuple[float, float], age: float,
                 max_latency: float) -> NDArray[np.float64]:
    """
    Return ``pose`` driven ``age`` s further with ``command`` when 0 < age <= max_latency.

    Otherwise (no age, a stamp from the future or older than ``max_latency``) the pose is
    returned unchanged: extrapolating by a clock offset would move it by a guess.
    """
    if not 0.0 < age <= max_latency:
        return pose
    return exact_step(pose, np.asarray(command, dtype=float), age)


def stamp_nanoseconds(stamp: Any) -> int | None:
    """Return a ``builtin_interfaces/Time`` as ``conversions.stamp_to_nanoseconds`` does."""
    try:
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    except (AttributeError, TypeError, ValueError):
        return None
    return conversions.stamp_to_nanoseconds(sec, nanosec)


def frame_mismatch(path_frame: str, odom_frame: str, why: str = '') -> str:
    """Return the refusal reason for a path not in odometry's frame when there is no TF."""
    return (f"path frame_id '{path_frame}' is not the odometry frame '{odom_frame}' "
            f"({why or 'no TF here'}: publish the path in the odometry frame)")
