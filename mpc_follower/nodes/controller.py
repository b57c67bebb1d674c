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
The ``mpc_follower`` controller node: odometry + path in, velocity commands out.

A thin rclpy adapter around ``mpc_follower.core.PathFollower`` (all the math) and
``mpc_follower.conversions`` (all the message handling).

Topics:

* ``odom`` (nav_msgs/Odometry, subscribed best effort: matches reliable and best-effort
  publishers).
* ``path`` (nav_msgs/Path, reliable; durability from ``path_durability``: with
  'transient_local' (default) a latched path is received on connection, but a *volatile*
  publisher does not match (DDS rule: the publisher must offer at least the durability the
  subscription requests; the node logs a warning naming the fix when this happens); with
  'volatile' every reliable publisher matches but latched history is missed).
* ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped in ``robot_base_frame`` when
  ``enable_stamped_cmd_vel`` is true), published on every tick.
* ``~/predicted_path`` and ``~/reference_path`` (nav_msgs/Path) when ``publish_predictions``.
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, one status: level, message and the
  key/values status (the core's ``Status`` value, or without a command 'no_odometry',
  'stale_odometry' or 'controller_error'), solve_time, cross_track_error, progress,
  path_length, odom_age, ..., and the bounds in use: max_linear_vel, min_linear_vel (the
  lower bound applied, i.e. -max_linear_vel with allow_reversing), max_angular_vel,
  max_linear_accel, max_angular_accel) every k-th tick, k = round(controller_frequency /
  10 Hz) (every tick below 10 Hz).

Every tick (a timer at ``controller_frequency`` on the node's clock, so ``use_sim_time``
works) publishes exactly one command. On simulated time the node therefore publishes
nothing while ``/clock`` stands still. Choices made for safety:

* Zero velocity is published at the controller rate whenever the node is not following a
  path (before any odometry or path arrives too): a base that expects a command heartbeat
  keeps getting one and stays still.
* Odometry is stale when the node clock says more than ``odom_timeout`` passed since it was
  *received* (not by its stamp: other machines' clocks and bag replays make stamps
  unreliable); stale odometry gives zero velocity until fresh odometry arrives.
* Latency compensation (``latency_compensation``) does use the stamp: the pose is predicted
  forward by the stamp's age with the last command, only when that age is in
  (0, ``max_odom_latency``]. An unset (zero) or negative stamp is not used; a stamp more
  than ``max_odom_latency`` off the node clock is not used and logged (throttled) as a
  likely clock skew or ``use_sim_time`` mismatch.
* An exception in a subscription callback (a malformed message, a bug) is logged
  (throttled) and the message ignored; the node keeps running.
* Odometry with a non-finite pose, or in another frame than ``odom_frame_id`` (when set), is
  ignored (never stored as the latest).
* An empty path stops and forgets the path. A refused path (not finite, fewer than two
  distinct points, or a ``frame_id`` other than odometry's) is logged with the reason and
  also forgets the previous path: the sender wanted something else, so continuing the old
  path would be a guess. A path with an empty ``frame_id`` is taken to be in odometry's frame
  (with a warning). The frame is checked again on every tick (the path may arrive before the
  first odometry, and odometry's frame may change). The same path again (same frame and
  points, e.g. republished periodically) is ignored, so progress and a reached goal are
  kept; to drive the same path again, publish an empty path first.
* Goal reached: zero velocity, logged once per path. A failed solve applies the core's
  fallback (the previous plan shifted, ``Status.FALLBACK``), then stops
  (``Status.SOLVER_FAILED``), logged throttled. An exception out of the core (a bug) is
  logged and gives zero velocity; the node keeps running.
* SIGINT and SIGTERM publish a zero command (and wait up to ``STOP_ACK_TIMEOUT`` for
  reliable subscribers to acknowledge it) before the node exits with code 0; during start-up
  (imports, ``rclpy.init``, construction) they end it with code 0 too, without a traceback
  (see ``mpc_follower.nodes``).
* Invalid parameters at start-up (a bad value, combination or type) end the node with the
  reason and exit code 1.

Parameter changes are validated by ``MpcConfig`` (and the node's own rules for the node-only
parameters) in the set-parameters callback and applied between ticks.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
import sys
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from numpy.typing import NDArray
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                ParameterType, SetParametersResult)
import rclpy
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data,
                       QoSPolicyKind, QoSProfile, ReliabilityPolicy)
from rclpy.time import Time

from mpc_follower import conversions
from mpc_follower.core import Command, MpcConfig, PathFollower, Status
from mpc_follower.core.model import exact_step
from mpc_follower.nodes.runner import float_overrides, run_node

NODE_NAME = 'mpc_follower'
DIAGNOSTICS_PERIOD = 0.1  # s: /diagnostics every this long (every tick below 10 Hz)
REPEAT_LOG_PERIOD = 1.0   # s: the same refusal is logged at most this often
QOS_LOG_PERIOD = 5.0      # s: an incompatible-QoS warning (per policy) at most this often
STOP_ACK_TIMEOUT = 0.5    # s to wait for subscribers to acknowledge the final zero command
PATH_DURABILITIES = ('transient_local', 'volatile')
OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels

# ROS parameter type of each MpcConfig field type name (MpcConfig.describe()['type']).
_ROS_TYPES = {
    'int': ParameterType.PARAMETER_INTEGER,
    'float': ParameterType.PARAMETER_DOUBLE,
    'bool': ParameterType.PARAMETER_BOOL,
    'str': ParameterType.PARAMETER_STRING,
}


@dataclass(frozen=True)
class NodeSettings:
    """The controller node's own parameters (everything that is not an MpcConfig field)."""

    odom_timeout: float = 0.5
    enable_stamped_cmd_vel: bool = False
    path_durability: str = 'transient_local'
    odom_frame_id: str = ''
    robot_base_frame: str = 'base_link'
    publish_predictions: bool = True
    latency_compensation: bool = True
    max_odom_latency: float = 0.1

    def __post_init__(self) -> None:
        for name in ('odom_timeout', 'max_odom_latency'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and not isinstance(value, bool)
                    and math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name}: must be a finite number > 0 s, got {value!r}')
        if self.path_durability not in PATH_DURABILITIES:
            raise ValueError(f'path_durability: must be one of {list(PATH_DURABILITIES)}, '
                             f'got {self.path_durability!r}')

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Per node parameter: name, default, description, read_only (for declaration/docs)."""
        return [
            {'name': 'odom_timeout', 'default': 0.5, 'read_only': False,
             'description': 'odometry received longer ago than this (node clock) is stale: '
                            'zero velocity until fresh odometry arrives [s], > 0'},
            {'name': 'enable_stamped_cmd_vel', 'default': False, 'read_only': True,
             'description': 'publish cmd_vel as geometry_msgs/TwistStamped instead of Twist'},
            {'name': 'path_durability', 'default': 'transient_local', 'read_only': True,
             'description': "durability of the path subscription: 'transient_local' receives "
                            'a latched path but does not match volatile publishers; '
                            "'volatile' matches every publisher but misses latched paths"},
            {'name': 'odom_frame_id', 'default': '', 'read_only': False,
             'description': 'if set, odometry in another frame is ignored and paths must be '
                            "in this frame; if empty, the frame is odometry's header.frame_id"},
            {'name': 'robot_base_frame', 'default': 'base_link', 'read_only': False,
             'description': 'header.frame_id of stamped cmd_vel (enable_stamped_cmd_vel)'},
            {'name': 'publish_predictions', 'default': True, 'read_only': False,
             'description': 'publish ~/predicted_path and ~/reference_path every tick'},
            {'name': 'latency_compensation', 'default': True, 'read_only': False,
             'description': 'predict the odometry pose forward to the tick time (by its '
                            'header.stamp age, when that is between 0 and max_odom_latency) '
                            'with the last command, before computing the next one'},
            {'name': 'max_odom_latency', 'default': 0.1, 'read_only': False,
             'description': 'latency compensation only for odometry stamps at most this old '
                            '(node clock); an older or future stamp is not extrapolated and '
                            'is reported as clock skew [s], > 0'},
        ]


@dataclass(frozen=True)
class _Odom:
    """The latest valid odometry."""

    pose: NDArray[np.float64]
    frame_id: str
    received: Time
    stamp_ns: int | None    # header.stamp in ns; None when unset (zero), negative or invalid


def _ros_type(type_name: str) -> int:
    """Return the ROS parameter type of an MpcConfig field type name."""
    if type_name in _ROS_TYPES:
        return _ROS_TYPES[type_name]
    if type_name.startswith('tuple[float'):
        return ParameterType.PARAMETER_DOUBLE_ARRAY
    raise TypeError(f'no ROS parameter type for MpcConfig field type {type_name!r}')


def mpc_parameter_descriptor(field: dict[str, Any]) -> ParameterDescriptor:
    """Return the ParameterDescriptor of one ``MpcConfig.describe()`` entry."""
    ros_type = _ros_type(field['type'])
    unit = field.get('unit') or ''
    description = field.get('description', '') + (f' [{unit}]' if unit else '')
    lo, hi = field.get('min'), field.get('max')
    constraints = []
    if lo is not None:
        constraints.append(f'>= {lo}')
    if hi is not None:
        constraints.append(f'<= {hi}')
    constraints.append('validated together with the other fields by MpcConfig')
    descriptor = ParameterDescriptor(name=field['name'], type=ros_type, description=description,
                                     additional_constraints='; '.join(constraints))
    if lo is not None and hi is not None:
        if ros_type == ParameterType.PARAMETER_INTEGER:
            descriptor.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi),
                                                     step=1)]
        elif ros_type == ParameterType.PARAMETER_DOUBLE:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(lo), to_value=float(hi), step=0.0)]
    return descriptor


def _parameter_value(value: Any) -> Any:
    """Return a declared default as a ROS-typed value (tuples become lists of floats)."""
    if isinstance(value, tuple):
        return [float(v) for v in value]
    return value


class ControllerNode(Node):
    """Follow the latest path with MPC, driving ``cmd_vel`` from ``odom``."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._mpc_fields = [f['name'] for f in MpcConfig.describe()]
        self._node_fields = [f['name'] for f in NodeSettings.describe()]
        self._declare_parameters()
        self._cfg = MpcConfig.from_mapping(
            {name: self.get_parameter(name).value for name in self._mpc_fields})
        self._settings = NodeSettings(
            **{name: self.get_parameter(name).value for name in self._node_fields})
        self._pending_cfg: MpcConfig | None = None
        self._pending_settings: NodeSettings | None = None
        self._follower = PathFollower(self._cfg)

        self._odom: _Odom | None = None
        self._odom_fresh = False        # for logging transitions only
        self._path_frame: str | None = None   # frame of the followed path ('' = odometry's)
        self._path_points: NDArray[np.float64] | None = None   # as given to set_path
        self._path_error = ''           # why the last path was refused ('' = not refused)
        self._last_refusal: tuple[str, float] = ('', -math.inf)   # (reason, monotonic time)
        self._goal_logged = False
        self._predictions_cleared = True
        self._ticks = 0
        self._last_command: tuple[float, float] = (0.0, 0.0)

        stamped = self._settings.enable_stamped_cmd_vel
        self._cmd_pub = self.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel', 10)
        latest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
        self._predicted_pub = self.create_publisher(Path, '~/predicted_path', latest)
        self._reference_pub = self.create_publisher(Path, '~/reference_path', latest)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, '/diagnostics', 10)

        self._callback_errors: dict[str, float] = {}   # callback name -> monotonic time logged
        self._qos_logged: dict[Any, float] = {}        # QoS policy kind -> monotonic time logged
        self.create_subscription(Odometry, 'odom', self._guarded(self._on_odom),
                                 qos_profile_sensor_data)
        durability = (DurabilityPolicy.TRANSIENT_LOCAL
                      if self._settings.path_durability == 'transient_local'
                      else DurabilityPolicy.VOLATILE)
        path_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.RELIABLE, durability=durability)
        self.create_subscription(
            Path, 'path', self._guarded(self._on_path), path_qos,
            event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=self._guarded(self._on_path_qos)))

        self.add_pre_set_parameters_callback(self._coerce_parameters)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._timer = self.create_timer(self._cfg.dt, self._on_tick)
        self.get_logger().info(
            f'ready: {self._cfg.controller_frequency:g} Hz, horizon {self._cfg.horizon}, '
            f'desired_linear_vel {self._cfg.desired_linear_vel:g} m/s, path durability '
            f'{self._settings.path_durability}, cmd_vel as '
            f'{"TwistStamped" if stamped else "Twist"}; publishing zero until a path and '
            'odometry arrive')

    # ------------------------------------------------------------------ parameters

    def _declare_parameters(self) -> None:
        float_overrides(self, {f['name']: f['default']
                               for f in MpcConfig.describe() + NodeSettings.describe()})
        for field in MpcConfig.describe():
            self.declare_parameter(field['name'], _parameter_value(field['default']),
                                   mpc_parameter_descriptor(field))
        for field in NodeSettings.describe():
            value = field['default']
            ros_type = Parameter.Type.from_parameter_value(value).value
            self.declare_parameter(field['name'], value, ParameterDescriptor(
                name=field['name'], type=ros_type, description=field['description'],
                read_only=field['read_only']))

    def _coerce_parameters(self, parameters: list[Parameter]) -> list[Parameter]:
        """Accept integers for double parameters (``1`` for ``1.0``), as users type them."""
        out = []
        for p in parameters:
            if self.has_parameter(p.name):
                want = self.describe_parameter(p.name).type
                if p.type_ == Parameter.Type.INTEGER and \
                        want == ParameterType.PARAMETER_DOUBLE:
                    p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
                elif p.type_ == Parameter.Type.INTEGER_ARRAY and \
                        want == ParameterType.PARAMETER_DOUBLE_ARRAY:
                    p = Parameter(p.name, Parameter.Type.DOUBLE_ARRAY,
                                  [float(v) for v in p.value])
            out.append(p)
        return out

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a parameter update as a whole; store it for the next tick if valid."""
        mpc_changes = {p.name: p.value for p in parameters if p.name in self._mpc_fields}
        node_changes = {p.name: p.value for p in parameters if p.name in self._node_fields}
        try:
            cfg = (self._pending_cfg or self._cfg).replace(**mpc_changes) \
                if mpc_changes else None
            settings = replace(self._pending_settings or self._settings, **node_changes) \
                if node_changes else None
        except (ValueError, TypeError) as exc:
            self.get_logger().warning(f'refused parameter update: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        if cfg is not None:
            self._pending_cfg = cfg
        if settings is not None:
            self._pending_settings = settings
        return SetParametersResult(successful=True)

    def _apply_pending(self) -> None:
        """Swap in parameter updates accepted since the last tick (called first in a tick)."""
        if self._pending_settings is not None:
            self._settings, self._pending_settings = self._pending_settings, None
            self.get_logger().info(f'applied node parameters: {self._settings}')
        if self._pending_cfg is None:
            return
        cfg, self._pending_cfg = self._pending_cfg, None
        old = self._cfg.as_dict()
        changed = {k: v for k, v in cfg.as_dict().items() if old[k] != v}
        try:
            self._follower.update_config(cfg)
        except ValueError as exc:   # not expected: cfg is validated
            self.get_logger().error(f'could not apply parameters {changed}: {exc}')
            return
        if cfg.controller_frequency != self._cfg.controller_frequency:
            self._timer.timer_period_ns = int(round(cfg.dt * 1e9))
        self._cfg = cfg
        if changed:
            self.get_logger().info(f'applied parameters: {changed}')

    # ------------------------------------------------------------------ inputs

    def _guarded(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """Return ``callback`` logging (throttled per callback) and ignoring any exception."""
        name = callback.__name__

        def run(msg: Any) -> None:
            try:
                callback(msg)
            except Exception as exc:  # a bad message or a bug must not end the node
                now = time.monotonic()
                if now - self._callback_errors.get(name, -math.inf) >= REPEAT_LOG_PERIOD:
                    self._callback_errors[name] = now
                    self.get_logger().error(
                        f'{name}: ignoring the message after an error: '
                        f'{type(exc).__name__}: {exc}')
        return run

    def _odom_frame(self) -> str:
        """Return odometry's frame: ``odom_frame_id`` if set, else the latest odometry's."""
        if self._settings.odom_frame_id:
            return self._settings.odom_frame_id
        return self._odom.frame_id if self._odom is not None else ''

    def _on_odom(self, msg: Odometry) -> None:
        pose = conversions.odometry_to_pose(msg)
        if not np.all(np.isfinite(pose)):
            self.get_logger().warning(
                f'ignoring odometry with a non-finite pose {pose.tolist()}',
                throttle_duration_sec=2.0)
            return
        frame = msg.header.frame_id
        expected = self._settings.odom_frame_id
        if expected and frame and frame != expected:
            self.get_logger().warning(
                f"ignoring odometry in frame '{frame}': odom_frame_id is '{expected}'",
                throttle_duration_sec=2.0)
            return
        self._odom = _Odom(pose=pose, frame_id=frame or expected,
                           received=self.get_clock().now(),
                           stamp_ns=stamp_nanoseconds(msg.header.stamp))

    def _on_path(self, msg: Path) -> None:
        points, frame = conversions.path_to_array(msg)
        if points.shape[0] == 0:
            self._forget_path()
            self._path_error = ''
            self.get_logger().info('received an empty path: stopping',
                                   throttle_duration_sec=1.0)
            return
        if self._path_points is not None and frame == self._path_frame and \
                np.array_equal(points, self._path_points):
            return   # the same path again (republished): keep progress and goal state
        if not frame:
            self.get_logger().warning(
                "path has an empty frame_id: taking it to be in odometry's frame",
                throttle_duration_sec=5.0)
        expected = self._odom_frame()
        if frame and expected and frame != expected:
            self._refuse_path(frame_mismatch(frame, expected))
            return
        try:
            self._follower.set_path(points)
        except ValueError as exc:
            self._refuse_path(str(exc))
            return
        self._path_frame = frame
        self._path_points = points
        self._path_error = ''
        self._goal_logged = False
        self.get_logger().info(f'following a new path of {points.shape[0]} poses'
                               + (f" in '{frame}'" if frame else ''),
                               throttle_duration_sec=1.0)

    def _forget_path(self) -> None:
        """Stop following: the follower and the node forget the path."""
        self._follower.clear_path()
        self._path_frame = None
        self._path_points = None

    def _refuse_path(self, reason: str) -> None:
        """Forget the path (stop) and remember why."""
        self._forget_path()
        self._path_error = reason
        # Throttled per reason (rclpy throttles per call site, which would hide a new reason).
        now = time.monotonic()
        if reason != self._last_refusal[0] or now - self._last_refusal[1] >= REPEAT_LOG_PERIOD:
            self._last_refusal = (reason, now)
            self.get_logger().error(f'path refused, stopping: {reason}')

    def _on_path_qos(self, event: Any) -> None:
        kind = getattr(event.last_policy_kind, 'value', event.last_policy_kind)
        topic = self.resolve_topic_name('path')
        if kind == QoSPolicyKind.RELIABILITY.value:
            advice = ('the path subscription is reliable, a best-effort publisher does not '
                      'match: publish the path reliable')
        elif kind == QoSPolicyKind.DURABILITY.value:
            advice = (f"with path_durability '{self._settings.path_durability}' a volatile "
                      'publisher does not match: publish the path transient_local or set '
                      "path_durability:='volatile'")
        else:
            advice = (f'the path subscription is reliable, depth 1, '
                      f'{self._settings.path_durability}: make the publisher compatible')
        # Throttled per policy (rclpy throttles per call site: one policy would hide another).
        now = time.monotonic()
        if now - self._qos_logged.get(kind, -math.inf) < QOS_LOG_PERIOD:
            return
        self._qos_logged[kind] = now
        try:
            name = QoSPolicyKind(kind).name
        except ValueError:
            name = str(kind)
        self.get_logger().warning(
            f"a publisher on '{topic}' has incompatible QoS (policy {name}); {advice}")

    # ------------------------------------------------------------------ tick

    def _on_tick(self) -> None:
        self._apply_pending()
        now = self.get_clock().now()
        odom_age = None
        if self._odom is not None:
            odom_age = (now - self._odom.received).nanoseconds * 1e-9
        fresh = odom_age is not None and 0.0 <= odom_age <= self._settings.odom_timeout
        expected = self._odom_frame()
        if self._path_frame and expected and self._path_frame != expected:
            self._refuse_path(frame_mismatch(self._path_frame, expected))

        cmd: Command | None = None
        # The diagnostics 'status' when there is no Command.
        idle = 'no_odometry' if odom_age is None else 'stale_odometry'
        if not fresh:
            level, message = self._odom_problem(odom_age)
        else:
            if not self._odom_fresh and odom_age is not None:
                self.get_logger().info('odometry is fresh: controlling',
                                       throttle_duration_sec=1.0)
            try:
                # The acceleration bounds start from what was published last (zero after a
                # stale-odometry stop, for instance), not from the follower's last answer.
                cmd = self._follower.compute(self._control_pose(now),
                                             last_command=self._last_command)
            except Exception as exc:  # a bug must stop the robot, not end the node
                self.get_logger().error(
                    f'controller error, publishing zero: {type(exc).__name__}: {exc}',
                    throttle_duration_sec=1.0)
                level, message = ERROR, f'controller error: {type(exc).__name__}: {exc}'
                idle = 'controller_error'
            else:
                level, message = self._report(cmd)
        self._odom_fresh = fresh

        v, w = (cmd.v, cmd.w) if cmd is not None and not Status.is_stop(cmd.status) \
            else (0.0, 0.0)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().error(f'non-finite command ({v}, {w}) replaced by zero',
                                    throttle_duration_sec=1.0)
            v, w = 0.0, 0.0
            level, message = ERROR, 'non-finite command replaced by zero'
        self.publish_command(v, w, now)
        self._publish_predictions(cmd, now)
        self._publish_diagnostics(level, message, cmd, odom_age, now, idle)

    def _control_pose(self, now: Time) -> NDArray[np.float64]:
        """
        Return the pose to control from: odometry predicted to ``now`` with the last command.

        Odometry is sampled up to a sim or driver period before the tick; at 0.5 m/s 20 ms of
        that is a centimetre. The prediction uses the message stamp (the time the pose was
        true) and only when its age on the node's clock is in (0, max_odom_latency]; a stamp
        further off (other clocks, use_sim_time on one side only) is logged, not used.
        """
        pose = self._odom.pose
        if not self._settings.latency_compensation or self._odom.stamp_ns is None:
            return pose
        age = (now.nanoseconds - self._odom.stamp_ns) * 1e-9
        limit = self._settings.max_odom_latency
        if age > limit or age < -limit:
            self.get_logger().warning(
                f'odometry stamp is {age:.3f} s off the node clock (clock skew? use_sim_time '
                f'mismatch?): no latency compensation (max_odom_latency {limit:g} s)',
                throttle_duration_sec=5.0)
        return predict_pose(pose, self._last_command, age, limit)

    def _odom_problem(self, odom_age: float | None) -> tuple[int, str]:
        """Log and describe why there is no usable odometry."""
        if odom_age is None:
            self.get_logger().info('waiting for odometry on '
                                   f"'{self.resolve_topic_name('odom')}'",
                                   throttle_duration_sec=10.0)
            return WARN, 'waiting for odometry'
        if odom_age < 0.0:
            message = 'odometry received after the node clock time (the clock jumped back)'
        else:
            message = (f'odometry is {odom_age:.2f} s old (odom_timeout '
                       f'{self._settings.odom_timeout:g} s)')
        if self._odom_fresh:
            self.get_logger().warning(f'{message}: stopping', throttle_duration_sec=1.0)
        else:
            self.get_logger().warning(f'{message}: stopped', throttle_duration_sec=5.0)
        return WARN, message

    def _report(self, cmd: Command) -> tuple[int, str]:
        """Log (throttled) what a command's status means; return diagnostic level and text."""
        status = cmd.status
        log = self.get_logger()
        if status == Status.OK:
            return OK, 'following the path'
        if status == Status.GOAL_REACHED:
            if not self._goal_logged:
                log.info(f'goal reached (cross-track error {cmd.cross_track_error:.3f} m)')
                self._goal_logged = True
            return OK, 'goal reached'
        if status == Status.NO_PATH:
            if self._path_error:
                return ERROR, f'path refused: {self._path_error}'
            log.info(f"waiting for a path on '{self.resolve_topic_name('path')}'",
                     throttle_duration_sec=10.0)
            return OK, 'waiting for a path'
        if status == Status.FALLBACK:
            log.warning('MPC solve failed: applying the previous plan shifted by one step',
                        throttle_duration_sec=1.0)
            return WARN, 'solver failed: previous plan'
        if status == Status.SOLVER_FAILED:
            log.error('MPC solve failed and the fallback is exhausted: stopping',
                      throttle_duration_sec=1.0)
            return ERROR, 'solver failed: stopped'
        log.error(f'controller stopped: {status.value}', throttle_duration_sec=1.0)
        return ERROR, f'stopped: {status.value}'

    # ------------------------------------------------------------------ outputs

    def publish_command(self, v: float, w: float, now: Time | None = None) -> None:
        """Publish one velocity command (Twist or TwistStamped)."""
        if self._settings.enable_stamped_cmd_vel:
            stamp = now if now is not None else self.get_clock().now()
            msg = conversions.cmd_to_twist_stamped(v, w, stamp, self._settings.robot_base_frame)
        else:
            msg = conversions.cmd_to_twist(v, w)
        self._cmd_pub.publish(msg)
        self._last_command = (v, w)

    def stop(self, timeout: float = STOP_ACK_TIMEOUT) -> bool:
        """Publish a zero command; wait up to ``timeout`` s for subscribers to acknowledge it."""
        self.publish_command(0.0, 0.0)
        return self._cmd_pub.wait_for_all_acked(Duration(seconds=timeout))

    def _publish_predictions(self, cmd: Command | None, now: Time) -> None:
        if not self._settings.publish_predictions:
            return
        frame = self._path_frame or self._odom_frame() or 'odom'
        if cmd is not None and cmd.predicted.size and cmd.status != Status.NO_PATH:
            self._predicted_pub.publish(conversions.array_to_path(cmd.predicted, frame, now))
            self._reference_pub.publish(conversions.array_to_path(cmd.reference, frame, now))
            self._predictions_cleared = False
        elif not self._predictions_cleared:
            # Clear RViz/Foxglove displays once when the node stops following.
            empty = conversions.array_to_path(np.zeros((0, 3)), frame, now)
            self._predicted_pub.publish(empty)
            self._reference_pub.publish(empty)
            self._predictions_cleared = True

    def _publish_diagnostics(self, level: int, message: str, cmd: Command | None,
                             odom_age: float | None, now: Time, idle: str) -> None:
        # Every k-th tick (a tick count, not clock differences, so timer jitter cannot skip).
        every = max(1, round(self._cfg.controller_frequency * DIAGNOSTICS_PERIOD))
        self._ticks += 1
        if self._ticks % every != 1 % every:
            return
        nan = math.nan
        values = {
            'status': cmd.status.value if cmd is not None else idle,
            'solve_time': cmd.solve_time if cmd is not None else nan,
            'cross_track_error': cmd.cross_track_error if cmd is not None else nan,
            'progress': cmd.progress if cmd is not None else nan,
            'path_length': cmd.path_length if cmd is not None else nan,
            'odom_age': odom_age if odom_age is not None else nan,
            'iterations': cmd.iterations if cmd is not None else 0,
            'v': self._last_command[0],
            'w': self._last_command[1],
            'odom_frame': self._odom_frame(),
            'path_frame': self._path_frame if self._path_frame is not None else '',
            'path_error': self._path_error,
            'controller_frequency': self._cfg.controller_frequency,
            # The bounds the QP applies now (tools/analyze.py reads them, BOUND_KEYS):
            # min_linear_vel is the lower bound used, -max_linear_vel when reversing.
            'max_linear_vel': self._cfg.max_linear_vel,
            'min_linear_vel': self._cfg.v_lower,
            'max_angular_vel': self._cfg.max_angular_vel,
            'max_linear_accel': self._cfg.max_linear_accel,
            'max_angular_accel': self._cfg.max_angular_accel,
        }
        self._diagnostics_pub.publish(conversions.diagnostic_array(
            level, f'{self.get_name()}: path follower', message, values, now))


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
    """
    Return a ``builtin_interfaces/Time`` as integer nanoseconds, or None if it is not usable.

    None for an unset (zero) stamp, a negative ``sec`` or ``nanosec`` >= 1e9: such stamps
    say nothing about when the pose was true (``Time.from_msg`` raises on negative ones).
    """
    try:
        sec, nanosec = int(stamp.sec), int(stamp.nanosec)
    except (AttributeError, TypeError, ValueError):
        return None
    if sec < 0 or not 0 <= nanosec < 1_000_000_000 or (sec == 0 and nanosec == 0):
        return None
    return sec * 1_000_000_000 + nanosec


def frame_mismatch(path_frame: str, odom_frame: str) -> str:
    """Return the refusal reason for a path not in odometry's frame."""
    return (f"path frame_id '{path_frame}' is not the odometry frame '{odom_frame}' "
            '(no tf here: publish the path in the odometry frame)')


def main(args: list[str] | None = None) -> int:
    """Run the controller node until SIGINT/SIGTERM; publish a zero command on the way out."""
    def fail(exc: BaseException) -> None:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid parameters: {exc}')

    def stop(node: ControllerNode, signum: int | None) -> None:
        if not rclpy.ok():
            return
        acked = node.stop()
        node.get_logger().info(
            'shutting down' + (f' on signal {signum}' if signum is not None else '')
            + ': published zero velocity'
            + (' (acknowledged by every subscriber)' if acked else ''))

    return run_node(ControllerNode, args, errors=(ValueError, TypeError, ParameterException),
                    on_error=fail, on_stop=stop)


if __name__ == '__main__':
    sys.exit(main())
