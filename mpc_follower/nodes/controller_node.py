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

A thin rclpy adapter around ``mpc_follower.core.PathFollower`` (all the math): its
parameters are in ``nodes/parameters.py``, its inputs become the core's in
``nodes/controller_inputs.py`` (messages via ``mpc_follower.conversions``), paths are taken in
off the executor's thread by ``nodes/path_intake.py`` and TF comes in through
``nodes/tf_listener.py``. Odometry, scans and transforms are taken at each tick, oldest first
(``nodes/polled.py``): the executor wakes for the timer, not for every message. The MPC runs
in the path's frame: odometry's pose is brought into it through TF at every tick. Topics,
parameters and what the node does in each failure case (status, zero velocity, log):
``docs/controller.md`` and ``controller --help``. The console script's module, which imports
no rclpy (the help, ``main``), is ``controller``.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid, Odometry, Path
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, qos_profile_sensor_data,
                       QoSPolicyKind, QoSProfile, ReliabilityPolicy)
from rclpy.time import Time
from sensor_msgs.msg import LaserScan

from mpc_follower import conversions
from mpc_follower.core import Command, MpcConfig, PathFollower, Status
from mpc_follower.core.transforms import TransformBuffer
from mpc_follower.nodes.controller import ODOM_DEPTH
from mpc_follower.nodes.controller_inputs import (ControlInput, ControllerInputs, PathPose,
                                                  predict_pose, stamp_nanoseconds)
from mpc_follower.nodes.costmap_input import CostmapInput
from mpc_follower.nodes.drive_train_watch import DriveTrainWatch
from mpc_follower.nodes.follow_path_server import FollowPathServer
from mpc_follower.nodes.log_gate import GatedLogger
from mpc_follower.nodes.parameters import (coerce_to_declared, ControllerParameters,
                                           NodeSettings)
from mpc_follower.nodes.path_intake import PathIntake
from mpc_follower.nodes.polled import PolledSubscription, QosWatch, received_time
from mpc_follower.nodes.polled import TakenByTheTick
from mpc_follower.nodes.scan_input import (NO_COSTMAP, NO_SCAN, ScanCheck, ScanInput,
                                           STALE_COSTMAP, STALE_SCAN, tighter)
from mpc_follower.nodes.tf_listener import TF_MISSING, TfListener

__all__ = ['ControllerNode', 'predict_pose', 'stamp_nanoseconds']

NODE_NAME = 'mpc_follower'
DIAGNOSTICS_PERIOD = 0.1  # s: /diagnostics every this long (every tick below 10 Hz)
REPEAT_LOG_PERIOD = 1.0   # s: the same callback error is logged at most this often
QOS_LOG_PERIOD = 5.0      # s: an incompatible-QoS warning (per policy) at most this often
STOP_ACK_TIMEOUT = 0.5    # s to wait for subscribers to acknowledge the final zero command
OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels
# Odometry waits for the tick in the reader's queue: deep enough for 200 Hz odometry at 4 Hz.
ODOM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=ODOM_DEPTH,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)
# The costmap: reliable, the latest only; volatile matches Nav2's transient-local publisher.
COSTMAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


class ControllerNode(Node):
    """Follow the latest path with MPC, driving ``cmd_vel`` from ``odom``."""

    # False in the lifecycle node (nodes/lifecycle_controller.py): it configures on request.
    CONFIGURE_AT_START = True

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self._params = ControllerParameters(self)
        self.add_pre_set_parameters_callback(coerce_to_declared(self))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.CONFIGURE_AT_START:
            self._configure()

    def _configure(self) -> None:
        """Create the inputs, the outputs, the follow_path server and the tick's timer."""
        tf = None if TF_MISSING else TransformBuffer(self._settings.transform_timeout)
        self._inputs = ControllerInputs(PathFollower(self._cfg), self._settings,
                                        self.get_logger(), tf, TF_MISSING)
        # Odometry, scans and TF are taken by the tick (nodes/polled.py), their publishers'
        # QoS and types checked on the graph (a topic every polled.CHECK_PERIOD).
        self._callback_errors: dict[str, float] = {}   # callback name -> monotonic time logged
        polled = TakenByTheTick()
        self._qos_watch = QosWatch(self)
        self._tf_listener = TfListener(self, tf, polled, self._qos_watch) \
            if tf is not None else None
        self._take_tf = self._guarded(self._take_transforms)
        self._check_qos = self._guarded(self._qos_watch.check_next)
        self._scan = ScanInput(self._params.collision, self.get_logger(), tf, TF_MISSING)
        self._scan_check = ScanCheck('')

        self._odom_fresh = False        # for logging transitions only
        self._goal_logged = False
        self._turn_logged = False       # 'turning to the goal heading' logged for this path
        self._tf_failing = False        # for logging the recovery once
        self._predictions_cleared = True
        self._ticks = 0
        self._last_command: tuple[float, float] = (0.0, 0.0)
        # The drive-train monitor (issue 16, section 3): estimates, applies, warns.
        self._drive_train = DriveTrainWatch(self._cfg, self.get_logger())

        stamped = self._settings.enable_stamped_cmd_vel
        self._cmd_pub = self.create_publisher(TwistStamped if stamped else Twist, 'cmd_vel', 10)
        latest = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)
        self._predicted_pub = self.create_publisher(Path, '~/predicted_path', latest)
        self._reference_pub = self.create_publisher(Path, '~/reference_path', latest)
        self._diagnostics_pub = self.create_publisher(
            DiagnosticArray, '/diagnostics', 10)

        self._qos_logged: dict[Any, float] = {}        # QoS policy kind -> monotonic time logged
        # Odometry raw, read with struct (conversions.odometry_cdr_reading): ~4 us, not ~40.
        self._odom_sub = self._qos_watch.add(
            PolledSubscription(self, Odometry, self._settings.odom_topic, ODOM_QOS, polled,
                               raw=True))
        self._scan_sub = self._qos_watch.add(
            PolledSubscription(self, LaserScan, 'scan', qos_profile_sensor_data, polled))
        self._take_odom = self._guarded(self._on_odom)
        self._take_scan = self._guarded(self._on_scan)
        # Nav2's local costmap as an obstacle source beside the scan (observation_sources).
        self._costmap: CostmapInput | None = None
        self._polled = [(self._odom_sub, self._take_odom), (self._scan_sub, self._take_scan)]
        if self._settings.uses('costmap'):
            self._costmap = CostmapInput(self._params.collision, self.get_logger(), tf,
                                         TF_MISSING)
            costmap_sub = self._qos_watch.add(PolledSubscription(
                self, OccupancyGrid, self._settings.local_costmap_topic, COSTMAP_QOS, polled))
            self._polled.append((costmap_sub, self._guarded(self._costmap.on_costmap)))
        durability = (DurabilityPolicy.TRANSIENT_LOCAL
                      if self._settings.path_durability == 'transient_local'
                      else DurabilityPolicy.VOLATILE)
        path_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                              reliability=ReliabilityPolicy.RELIABLE, durability=durability)
        # Serialized (raw), read with numpy: small paths here, large ones on the intake's worker.
        self._intake = PathIntake(lambda: PathFollower(self._cfg), self._inputs.current_path)
        self.create_subscription(
            Path, 'path', self._guarded(self._on_path), path_qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(
                incompatible_qos=self._guarded(self._on_path_qos)))

        # follow_path (nav2_msgs/action/FollowPath) and speed_limit, answered off the tick.
        nav2 = self._params.nav2   # the plugin names of Nav2's layout, or its defaults
        self._follow_path = FollowPathServer(self, self._inputs, lambda: self._cfg,
                                             lambda: self.publish_command(0.0, 0.0),
                                             self._settings.speed_limit_topic,
                                             nav2.controllers, nav2.goal_checkers,
                                             nav2.progress_checkers,
                                             accepting=self.CONFIGURE_AT_START)
        self._timer = self.create_timer(self._cfg.dt, self._on_tick)
        self.get_logger().info(
            f'ready: {self._cfg.controller_frequency:g} Hz, horizon {self._cfg.horizon}, '
            f'desired_linear_vel {self._cfg.desired_linear_vel:g} m/s, path durability '
            f'{self._settings.path_durability}, cmd_vel as '
            f'{"TwistStamped" if stamped else "Twist"}; '
            + (f'{TF_MISSING}; ' if TF_MISSING else 'paths in any frame through TF; ')
            + 'publishing zero until a path and odometry arrive')

    def get_logger(self) -> GatedLogger:
        """Return the node's logger, its throttled calls dropped before rclpy's caller lookup."""
        gated = self.__dict__.get('_gated_logger')
        if gated is None:   # the idle tick logs throttled: rclpy's lookup was 70 % of it
            gated = self._gated_logger = GatedLogger(super().get_logger())
        return gated

    def destroy_node(self) -> None:
        """End the goals, stop the path intake's worker, then destroy the node."""
        self._follow_path.close()
        self._intake.close()
        super().destroy_node()

    # ------------------------------------------------------------------ parameters

    @property
    def _cfg(self) -> MpcConfig:
        """Return the MpcConfig in use."""
        return self._params.cfg

    @property
    def _follower(self) -> PathFollower:
        """Return the follower in use (a new one with each new path)."""
        return self._inputs.follower

    @property
    def _settings(self) -> NodeSettings:
        """Return the node settings in use."""
        return self._params.settings

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate a parameter update as a whole; store it for the next tick if valid."""
        reason = self._params.propose(parameters)
        if reason:
            self.get_logger().warning(f'refused parameter update: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def _apply_pending(self) -> None:
        """Swap in parameter updates accepted since the last tick (called first in a tick)."""
        cfg, settings = self._params.take_pending()
        collision = self._params.take_pending_collision()
        if collision is not None:
            self._params.collision = collision
            self._scan.set_config(collision)
            if self._costmap is not None:
                self._costmap.set_config(collision)
            self.get_logger().info(f'applied the robot shape: {collision}')
        if settings is not None:
            self._params.settings = self._inputs.settings = settings
            if self._inputs.tf is not None:
                self._inputs.tf.transform_timeout = settings.transform_timeout
            self.get_logger().info(f'applied node parameters: {self._settings}')
        if cfg is None:
            return
        old = self._cfg.as_dict()
        changed = {k: v for k, v in cfg.as_dict().items() if old[k] != v}
        try:
            self._follower.update_config(cfg)
        except ValueError as exc:   # not expected: cfg is validated
            self.get_logger().error(f'could not apply parameters {changed}: {exc}')
            return
        if cfg.controller_frequency != self._cfg.controller_frequency:
            self._timer.timer_period_ns = int(round(cfg.dt * 1e9))
        self._params.cfg = cfg
        self._drive_train.configure(cfg)
        if changed:
            self.get_logger().info(f'applied parameters: {changed}')

    # ------------------------------------------------------------------ inputs

    def _guarded(self, callback: Callable[..., None]) -> Callable[..., None]:
        """Return ``callback`` logging (throttled per callback) and ignoring any exception."""
        name = callback.__name__

        def run(*args: Any) -> None:
            try:
                callback(*args)
            except Exception as exc:  # a bad message or a bug must not end the node
                self._log_repeated(name, f'{name}: ignoring the message after an error: '
                                   f'{type(exc).__name__}: {exc}')
        return run

    def _log_repeated(self, key: str, text: str) -> None:
        """Log an error, at most every REPEAT_LOG_PERIOD per ``key``."""
        now = time.monotonic()
        if now - self._callback_errors.get(key, -math.inf) >= REPEAT_LOG_PERIOD:
            self._callback_errors[key] = now
            self.get_logger().error(text)

    def _take_inputs(self, now: Time) -> None:
        """Take the transforms, odometry and scans that came since the last tick, in order."""
        sim_time = self.get_clock().ros_time_is_active
        self._take_tf()
        for polled, take in self._polled:
            taken, error = polled.take()
            for msg, received in taken:
                take(msg, received_time(received, now, sim_time))
            if error is not None:   # a message that cannot be deserialized
                self._log_repeated(f'take {polled.topic}', f"'{polled.topic}': ignoring a "
                                   f'message that cannot be taken: {type(error).__name__}: '
                                   f'{error}')
        self._check_qos()

    def _take_transforms(self) -> None:
        if self._tf_listener is not None:
            self._tf_listener.take()

    def _on_odom(self, data: bytes, received: Time) -> None:
        previous = self._inputs.odom
        self._inputs.on_odom(conversions.odometry_cdr_reading(data), received)
        odom = self._inputs.odom
        if odom is not None and odom is not previous:
            t = odom.received.nanoseconds if odom.stamp_ns is None else odom.stamp_ns
            self._scan.on_odom(t * 1e-9, odom.pose)

    def _on_scan(self, msg: LaserScan, received: Time) -> None:
        self._scan.on_scan(msg, received)

    def _on_path(self, data: bytes) -> None:
        self._intake.submit(data)

    def _take_path(self) -> None:
        """Swap in the path the intake prepared since the last tick, if any."""
        prepared = self._intake.take()
        if prepared is not None and self._inputs.take_path(prepared, self._cfg):
            self._goal_logged = self._turn_logged = False
        if self._follow_path.take(prepared):   # a goal's path
            self._goal_logged = self._turn_logged = False
        # The follower's configuration: the node's, with the speed limit (follow_path) and
        # the drive-train estimate (the monitor) in it. A change rebuilds the QP, so the
        # two are put in together, each tick the same object while neither changes.
        follower = self._follower
        cfg = self._drive_train.applied(self._follow_path.limited_config(), follower.config)
        if cfg is not follower.config:
            follower.update_config(cfg)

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
        self._take_path()
        now = self.get_clock().now()
        self._take_inputs(now)
        odom_age = self._inputs.odom_age(now)
        fresh = self._inputs.fresh(odom_age)
        self._inputs.check_path_frame()

        cmd: Command | None = None
        where = PathPose(None)
        self._scan_check = ScanCheck('')
        # The diagnostics 'status' when there is no Command.
        idle = 'no_odometry' if odom_age is None else 'stale_odometry'
        if self._inputs.odom_invalid:
            level, message, idle = ERROR, self._inputs.odom_invalid, 'invalid_odometry'
        elif not fresh:
            level, message = self._odom_problem(odom_age)
        else:
            if not self._odom_fresh and odom_age is not None:
                self.get_logger().info('odometry is fresh: controlling',
                                       throttle_duration_sec=1.0)
            # The acceleration bounds start from what was published last (zero after a
            # stale-odometry stop, for instance), not from the follower's last answer.
            given = self._inputs.control_input(now, self._last_command, self._cfg)
            where = self._inputs.path_pose(given.pose, now.nanoseconds * 1e-9)
            if where.tf_error:
                level, message, idle = ERROR, f'TF error: {where.tf_error}', 'tf_error'
                self.get_logger().error(f'{message}: stopping', throttle_duration_sec=1.0)
                self._tf_failing = True
            else:
                if self._tf_failing:
                    self.get_logger().info('TF lookup succeeds again: controlling')
                    self._tf_failing = False
                check = self._check_scan(where.pose, now)
                if check.stop:
                    level, message, idle = self._scan_problem(check)
                else:
                    cmd, level, message, idle = self._compute(where.pose, given, now,
                                                              check.speed_limit)
        self._odom_fresh = fresh

        v, w = (cmd.v, cmd.w) if cmd is not None and not Status.is_stop(cmd.status) \
            else (0.0, 0.0)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.get_logger().error(f'non-finite command ({v}, {w}) replaced by zero',
                                    throttle_duration_sec=1.0)
            v, w = 0.0, 0.0
            level, message = ERROR, 'non-finite command replaced by zero'
        publish, v, w = self._follow_path.before_publish(v, w)   # action mode: idle quiet
        if publish:
            self.publish_command(v, w, now)
            # The follower's prediction runs through every command sent: it is told those
            # that are not its own answer of this tick (a stop for stale odometry, TF error).
            self._inputs.sent(now.nanoseconds * 1e-9, v, w,
                              answer=cmd is not None and (v, w) == (cmd.v, cmd.w))
            self._drive_train.step(self._follower, now.nanoseconds * 1e-9, v, w,
                                   self._inputs.odom if fresh else None,
                                   self._follow_path.limited_config())
        self._follow_path.after_publish(cmd, idle, message, (v, w) if publish else None)
        self._publish_predictions(cmd, now)
        self._publish_diagnostics(level, message, cmd, odom_age, now, idle, where)

    def _check_scan(self, pose: Any, now: Time) -> ScanCheck:
        """Return this tick's obstacle check (kept for the diagnostics)."""
        follower = self._follower
        inputs = self._inputs
        args = (now.nanoseconds * 1e-9, pose, follower, self._cfg, self._settings,
                self._last_command[0], inputs.odom_frame(), inputs.path_frame or '')
        # The sources of observation_sources; the one that binds is kept.
        checks = [self._scan.check(*args)] if self._settings.uses('scan') else []
        if self._costmap is not None:
            checks.append(self._costmap.check(*args))
        self._scan_check = tighter(checks)
        if follower.reference_path is None or follower.goal_reached:
            return ScanCheck('')     # not driving: the follower's own status says why
        return self._scan_check

    def _scan_problem(self, check: ScanCheck) -> tuple[int, str, str]:
        """Log (throttled) why there is no usable scan; return level, message, status."""
        log = self.get_logger()
        if check.status in (NO_SCAN, NO_COSTMAP):
            log.warning(f'{check.message}: not moving', throttle_duration_sec=10.0)
            return WARN, check.message, check.status
        log.error(f'{check.message}: stopping', throttle_duration_sec=1.0)
        return ERROR if check.status not in (STALE_SCAN, STALE_COSTMAP) else WARN, \
            check.message, check.status

    def _compute(self, pose: Any, given: ControlInput, now: Time,
                 speed_limit: float | None = None) -> tuple[Command | None, int, str, str]:
        """Return the follower's command (None on an error), level, message, idle status."""
        try:
            cmd = self._follower.compute(pose, last_command=self._last_command,
                                         twist=given.twist, stamp=given.stamp,
                                         now=now.nanoseconds * 1e-9, speed_limit=speed_limit)
        except Exception as exc:  # a bug must stop the robot, not end the node
            self.get_logger().error(
                f'controller error, publishing zero: {type(exc).__name__}: {exc}',
                throttle_duration_sec=1.0)
            return None, ERROR, f'controller error: {type(exc).__name__}: {exc}', \
                'controller_error'
        level, message = self._report(cmd)
        return cmd, level, message, ''

    def _odom_problem(self, odom_age: float | None) -> tuple[int, str]:
        """Log and describe why there is no usable odometry."""
        if odom_age is None:
            self.get_logger().info('waiting for odometry on '
                                   f"'{self.resolve_topic_name(self._settings.odom_topic)}'",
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
        if status == Status.ROTATING_TO_GOAL:
            if not self._turn_logged:
                log.info('at the goal position: turning to the goal heading')
                self._turn_logged = True
            return OK, 'turning to the goal heading'
        if status == Status.NO_PATH:
            if self._inputs.path_error:
                return ERROR, f'path refused: {self._inputs.path_error}'
            log.info(f"waiting for a path on '{self.resolve_topic_name('path')}'",
                     throttle_duration_sec=10.0)
            return OK, 'waiting for a path'
        if status == Status.RE_APPROACHING:
            log.warning('the goal was passed or missed: re-approaching it',
                        throttle_duration_sec=5.0)
            return WARN, 'goal passed or missed: re-approaching it'
        if status == Status.NO_PROGRESS:
            log.error(f'no progress, stopped: {cmd.reason}', throttle_duration_sec=5.0)
            return ERROR, f'no progress: {cmd.reason}'
        if status == Status.BLOCKED:
            result = self._scan_check.result
            near = f'{result.clearance:.3f} m' if result is not None else 'unknown'
            text = f'blocked: an obstacle on the way, nearest point {near} from the footprint'
            log.warning(f'{text}: stopped until the way clears', throttle_duration_sec=2.0)
            return WARN, text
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
        """Publish one velocity command (Twist or TwistStamped, serialized with struct)."""
        stamp_ns = None
        if self._settings.enable_stamped_cmd_vel:
            stamp_ns = (now if now is not None else self.get_clock().now()).nanoseconds
        self._cmd_pub.publish(conversions.cmd_to_twist_cdr(v, w, stamp_ns,
                                                           self._settings.robot_base_frame))
        self._last_command = (v, w)

    def stop(self, timeout: float = STOP_ACK_TIMEOUT) -> bool:
        """Publish a zero command; wait up to ``timeout`` s for subscribers to acknowledge it."""
        self._follow_path.close()
        self.publish_command(0.0, 0.0)
        return self._cmd_pub.wait_for_all_acked(Duration(seconds=timeout))

    def _publish_predictions(self, cmd: Command | None, now: Time) -> None:
        # Serialized with numpy (conversions.array_to_path_cdr): no Python object per pose.
        if not self._settings.publish_predictions:
            return
        frame = self._inputs.path_frame or self._inputs.odom_frame() or 'odom'
        stamp = now.nanoseconds
        if cmd is not None and cmd.predicted.size and cmd.status != Status.NO_PATH:
            # From odometry through the commands in flight (dead time, lag) to the plan.
            predicted = np.concatenate([cmd.in_flight, cmd.predicted]) if cmd.in_flight.size \
                else cmd.predicted
            self._predicted_pub.publish(conversions.array_to_path_cdr(predicted, frame, stamp))
            self._reference_pub.publish(conversions.array_to_path_cdr(cmd.reference, frame,
                                                                      stamp))
            self._predictions_cleared = False
        elif not self._predictions_cleared:
            # Clear RViz/Foxglove displays once when the node stops following.
            empty = conversions.array_to_path_cdr(np.zeros((0, 3)), frame, stamp)
            self._predicted_pub.publish(empty)
            self._reference_pub.publish(empty)
            self._predictions_cleared = True

    def _publish_diagnostics(self, level: int, message: str, cmd: Command | None,
                             odom_age: float | None, now: Time, idle: str,
                             where: PathPose) -> None:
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
            'odom_frame': self._inputs.odom_frame(),
            'path_frame': self._inputs.path_frame if self._inputs.path_frame is not None
            else '',
            'path_error': self._inputs.path_error,
            'tf_error': where.tf_error,
            'tf_age': where.tf_age if where.tf_age is not None else nan,
            'controller_frequency': self._cfg.controller_frequency,
            # The bounds the QP applies now (tools/analyze.py reads them, BOUND_KEYS):
            # min_linear_vel is the lower bound used, -max_linear_vel when reversing.
            'max_linear_vel': self._cfg.max_linear_vel,
            'min_linear_vel': self._cfg.v_lower,
            'max_angular_vel': self._cfg.max_angular_vel,
            'max_linear_accel': self._cfg.max_linear_accel,
            'max_angular_accel': self._cfg.max_angular_accel,
            # Commands are sent over these (so are the bounds on them, for analyze).
            'linear_gain': self._cfg.linear_gain,
            'angular_gain': self._cfg.angular_gain,
            **self._collision_values(),
            **self._drive_train.values(self._follower),
        }
        self._diagnostics_pub.publish(conversions.diagnostic_array_bytes(
            level, f'{self.get_name()}: path follower', message, values, now.nanoseconds))

    def _collision_values(self) -> dict[str, Any]:
        """Return the obstacle check's diagnostics (tools/analyze.py reads robot_radius)."""
        check, nan = self._scan_check, math.nan
        result = check.result
        shape = self._scan.config
        return {
            'collision_detection': self._settings.use_collision_detection,
            'collision_status': check.status or 'unchecked',
            'collision_message': check.message,
            'clearance': result.clearance if result is not None else nan,
            'free_distance': result.free_distance if result is not None else nan,
            'allowed_speed': result.allowed_speed if result is not None else nan,
            'unseen': result.unseen if result is not None else False,
            'scan_age': self._scan_age(),
            'scan_period': self._scan.period,
            'robot_radius': shape.radius,
            'footprint': shape.footprint,
            'collision_margin': shape.collision_margin,
            **self._costmap_values(),
        }

    def _scan_age(self) -> float:
        """Return the latest scan's age (s; NaN: none yet, or the scan is no source)."""
        if not self._settings.uses('scan'):
            return math.nan
        age = self._scan.age(self.get_clock().now().nanoseconds * 1e-9)
        return age if age is not None else math.nan

    def _costmap_values(self) -> dict[str, Any]:
        """Return the costmap source's diagnostics (with 'costmap' in observation_sources)."""
        if self._costmap is None:
            return {}
        age = self._costmap.age(self.get_clock().now().nanoseconds * 1e-9)
        return {'collision_source': self._scan_check.source,
                'costmap_age': age if age is not None else math.nan,
                'costmap_period': self._costmap.period}
