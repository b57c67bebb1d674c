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
The controller node's ``follow_path`` action server (nav2_msgs/action/FollowPath) and speed limit.

Nav2's controller_server interface beside the ``path`` topic; the rules (codes, plugin
names, the speed limit's arithmetic) are in ``core/follow_path.py``, the behaviour in
docs/nav2.md.

Threads. The action server and the ``speed_limit`` subscription live on a node of their own
(``<node>_follow_path``, in the controller's namespace, on the system clock even with
``use_sim_time``: it reads no time, and a ``/clock`` subscription there made the executor
spin; the names are the controller's resolved ones) in a reentrant callback group, spun by a
multi-threaded executor on a thread of its own: a goal is accepted, and a cancel request
answered, without waiting on the control loop, while the controller node stays on its
single-threaded executor (cheaper: a multi-threaded executor there costs 1.2x the floor's
CPU against 0.97x, ``tools/footprint.py --only defaults``). Each goal's
execute callback checks the goal (plugin names, the path: ``INVALID_PATH`` for an empty,
non-finite or degenerate one) and prepares a follower on its path off the tick, then leaves
the goal for the tick and waits (blocked, on an event) until the tick ends it. A goal that
comes while another waits for the tick ends that one at once (ABORTED, code 0): at most two
execute callbacks wait at a time. Everything else happens on the tick (``take``,
``before_publish``, ``after_publish``): a new goal replaces the path followed without a stop
(the follower is new, the last command and the commands in flight carry over), the one it
replaces ends ABORTED with code 0 (as Nav2's), feedback goes out every tick, a cancel is a
zero and CANCELED, the goal a zero and SUCCEEDED, a failure a zero and ABORTED with its code.

Modes. The node is in action mode from its first goal until a path comes on the topic
(which ends a running goal, ABORTED with code 0): in action mode nothing is published on
``cmd_vel`` while no goal runs, as controller_server does; in topic mode (the start) the
node publishes every tick, zeros while not following.

``nav2_msgs`` is built here by ``scripts/setup.sh`` (interfaces/nav2_msgs) or comes from a
ROS install; without it (``NAV2_MISSING``) there is no action server and no speed limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import threading
import time
from typing import Any, Callable

import rclpy
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mpc_follower import conversions
from mpc_follower.core import Command, MpcConfig, PathFollower, Status
from mpc_follower.core import follow_path as rules
from mpc_follower.nodes.controller_inputs import ControllerInputs
from mpc_follower.nodes.path_intake import PreparedPath

try:
    from nav2_msgs.action import FollowPath
    from nav2_msgs.msg import SpeedLimit
    NAV2_MISSING = ''
except ImportError as exc:   # the PyPI wheels have no nav2_msgs: scripts/setup.sh builds it
    FollowPath = SpeedLimit = None
    NAV2_MISSING = f'no follow_path action: the nav2_msgs package is not installed ({exc})'

ACTION_NAME = 'follow_path'
# The feedback, one a tick, reliable and deep: a client slow to acknowledge (a starved
# process) gets each one up to 1,000 behind (50 s at 20 Hz). With rclpy's default depth of 10,
# a client beside two CPU hogs received 58 of 297 ticks' feedback.
FEEDBACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                          reliability=ReliabilityPolicy.RELIABLE)
# As controller_server's speed_limit subscription (rclcpp::QoS(10)): reliable, volatile.
SPEED_LIMIT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
SUCCEEDED, CANCELED, ABORTED = 'succeeded', 'canceled', 'aborted'
# The side node's executor: its callbacks, the execute callbacks waiting (at most two) and
# one to spare.
THREADS = 4
SPIN_PERIOD = 0.1   # s: the side executor's longest wait, to notice the end
# At close: the longest wait (s) for the goals' execute calls to return, and the executor's
# spin periods after the last return (rclpy sends a result from a task its executor runs
# after the call; a starved process beside CPU hogs once lost a result at shutdown).
DRAIN_TIMEOUT, DRAIN_SPINS = 2.0, 3


@dataclass(eq=False)
class _Goal:
    """One accepted goal: its handle, its prepared path (or why not) and its end."""

    handle: Any
    prepared: PreparedPath | None = None
    refused: rules.Outcome | None = None
    distance: float = math.nan            # m: the last distance_to_goal fed back
    done: threading.Event = field(default_factory=threading.Event)
    result: Any = None


class FollowPathServer:
    """
    ``follow_path`` and ``speed_limit`` of the controller node; the tick calls the hooks.

    ``inputs``: the node's ControllerInputs (the follower and path in use); ``config()``:
    the configuration in use (the declared one); ``publish_zero()``: publish one zero
    command now; ``accepting``: whether goals are accepted from the start (a lifecycle node
    accepts them only while active).
    """

    def __init__(self, node: Node, inputs: ControllerInputs, config: Callable[[], MpcConfig],
                 publish_zero: Callable[[], None], speed_limit_topic: str,
                 controllers: tuple[str, ...] = (rules.CONTROLLER_ID,),
                 goal_checkers: tuple[str, ...] = (rules.GOAL_CHECKER_ID,),
                 progress_checkers: tuple[str, ...] = (rules.PROGRESS_CHECKER_ID,),
                 accepting: bool = True) -> None:
        self._node = node
        self._log = node.get_logger()
        self._inputs = inputs
        self._config = config
        self._publish_zero = publish_zero
        self._plugins = (controllers, goal_checkers, progress_checkers)
        self._lock = threading.Lock()
        self._pending: _Goal | None = None     # accepted and checked, for the next tick
        self._active: _Goal | None = None      # the goal the tick follows (tick thread only)
        self._closed = False
        self._spinning = True                  # the side executor spins (False at close)
        self._executing = 0                    # execute calls in flight (``_lock``)
        self._returned = threading.Condition(self._lock)
        self._last_return = -math.inf          # time.monotonic() of the last execute's return
        self._zero = False                     # a goal ended at this tick: publish a zero
        self._limit: tuple[float, bool] | None = None   # the latest SpeedLimit (value, %)
        # ((configuration, limit), the configuration limited): the last one worked out.
        self._limited: tuple[Any, MpcConfig | None] = (None, None)
        self.action_mode = False               # a goal came last (not a topic path)
        self.accepting = accepting             # False: goals rejected (a lifecycle: inactive)
        self.enabled = not NAV2_MISSING
        if not self.enabled:
            self._log.info(NAV2_MISSING)
            return
        # The controller's own command-line remappings and namespace resolve the names.
        action = node.resolve_topic_name(ACTION_NAME)
        topic = node.resolve_topic_name(speed_limit_topic)
        # On the system clock whatever use_sim_time is: nothing here reads its clock, and a
        # /clock subscription in the multi-threaded executor cost about 25 ms of CPU per
        # message (it spins while the message waits for a worker thread).
        self._side = rclpy.create_node(
            f'{node.get_name()}_follow_path', namespace=node.get_namespace(),
            context=node.context, use_global_arguments=False,
            start_parameter_services=False, parameter_overrides=[Parameter(
                'use_sim_time', value=False)])
        group = ReentrantCallbackGroup()
        self._server = ActionServer(
            self._side, FollowPath, action, execute_callback=self._execute,
            goal_callback=self._on_goal, cancel_callback=self._on_cancel,
            feedback_pub_qos_profile=FEEDBACK_QOS, callback_group=group)
        self._side.create_subscription(SpeedLimit, topic, self._on_speed_limit,
                                       SPEED_LIMIT_QOS, callback_group=group)
        self._executor = MultiThreadedExecutor(num_threads=THREADS, context=node.context)
        self._executor.add_node(self._side)
        self._spinner = threading.Thread(target=self._spin, name='follow_path', daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        """Spin the side node until ``close``."""
        try:
            while self._spinning and self._executor.context.ok():
                self._executor.spin_once(timeout_sec=SPIN_PERIOD)
        except ExternalShutdownException:
            pass

    # ------------------------------------------------------------------ executor threads

    def _on_goal(self, goal: Any) -> GoalResponse:
        """Accept every goal at once (as Nav2's: a bad one ends with its code) unless inactive."""
        if not self.accepting:
            self._log.info('follow_path: the controller is inactive: rejecting the goal')
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    def _on_cancel(self, handle: Any) -> CancelResponse:
        """Accept every cancel request at once: the next tick stops and ends the goal."""
        return CancelResponse.ACCEPT

    def _on_speed_limit(self, msg: Any) -> None:
        """Keep the latest SpeedLimit (refusing a negative or non-finite one)."""
        try:
            rules.speed_cap(1.0, msg.speed_limit, msg.percentage)
        except ValueError as exc:
            self._log.warning(f'ignoring a speed limit: {exc}', throttle_duration_sec=1.0)
            return
        limit = (float(msg.speed_limit), bool(msg.percentage))
        with self._lock:
            changed, self._limit = self._limit != limit, limit
        if changed:
            self._log.info('speed limit removed' if limit[0] == 0.0 else
                           f'speed limit {limit[0]:g}' + (' %' if limit[1] else ' m/s'))

    def limited_config(self) -> MpcConfig:
        """Return the configuration in use with the speed limit applied (kept: one a tick)."""
        cfg = self._config()
        with self._lock:
            limit = self._limit
        if limit is None:
            return cfg
        key, limited = self._limited
        if key != (cfg, limit):
            limited = rules.speed_limited(cfg, rules.speed_cap(cfg.desired_linear_vel, *limit))
            self._limited = ((cfg, limit), limited)
        return limited

    def _execute(self, handle: Any) -> Any:
        """Check and prepare the goal, leave it to the tick, wait until it ends."""
        with self._lock:
            self._executing += 1
        try:
            return self._execute_goal(handle)
        finally:
            with self._lock:
                self._executing -= 1
                self._last_return = time.monotonic()
                self._returned.notify_all()

    def _execute_goal(self, handle: Any) -> Any:
        """Run ``_execute``'s goal: return its result when it has ended."""
        goal = _Goal(handle)
        request = handle.request
        goal.refused = rules.plugin_error(request.controller_id, request.goal_checker_id,
                                          request.progress_checker_id, *self._plugins)
        if goal.refused is None:
            goal.prepared, goal.refused = self._prepare(request.path)
        with self._lock:
            closed, inactive = self._closed, not self.accepting
            older, self._pending = (None, None) if closed or inactive else (self._pending, goal)
        if closed:
            self._end(goal, ABORTED, rules.Outcome(rules.UNKNOWN, 'the controller stopped'))
        elif inactive:   # deactivated while the goal was prepared
            self._end(goal, ABORTED, rules.Outcome(rules.NONE, 'the controller is inactive'))
        if older is not None:
            self._end(older, ABORTED, rules.Outcome(rules.NONE, 'preempted by a newer goal'))
        goal.done.wait()
        return goal.result

    def _prepare(self, path: Any) -> tuple[PreparedPath | None, rules.Outcome | None]:
        """Return the goal's path with a follower on it, or why it is invalid (103)."""
        try:
            points, frame = conversions.path_to_array(path)
        except (ValueError, TypeError) as exc:
            return None, rules.Outcome(rules.INVALID_PATH, f'the path cannot be read: {exc}')
        if points.shape[0] == 0:
            return None, rules.Outcome(rules.INVALID_PATH, 'the path is empty')
        goal_yaw = conversions.path_goal_yaw(points)
        follower = PathFollower(self.limited_config())
        try:
            follower.set_path(points, goal_yaw=goal_yaw)
        except ValueError as exc:
            return None, rules.Outcome(rules.INVALID_PATH, f'invalid path: {exc}')
        return PreparedPath(points, frame, goal_yaw, follower=follower), None

    def _end(self, goal: _Goal, how: str, outcome: rules.Outcome) -> None:
        """End ``goal`` (SUCCEEDED, CANCELED or ABORTED) with ``outcome``; free its thread."""
        handle = goal.handle
        try:
            if how == SUCCEEDED:
                handle.succeed()
            elif how == CANCELED:
                handle.canceled()
            else:
                handle.abort()
        except Exception as exc:   # a state the client changed meanwhile: the result stands
            self._log.warning(f'follow_path: could not set the goal {how}: {exc}')
        goal.result = FollowPath.Result(error_code=outcome.code, error_msg=outcome.message)
        text = f'follow_path goal {how}' + (f' (code {outcome.code})' if outcome.code else '') \
            + (f': {outcome.message}' if outcome.message else '')
        if how == ABORTED and outcome.code:
            self._log.error(text)
        else:
            self._log.info(text)
        goal.done.set()

    # ------------------------------------------------------------------ the tick

    def take(self, topic_path: PreparedPath | None) -> bool:
        """
        At the start of a tick, after the topic's path: swap in a new goal.

        The speed limit is ``limited_config``, which the node's tick then gives the follower
        (with the drive-train estimate in it).

        ``topic_path``: what the path intake handed the tick (None: nothing); a new path on
        the topic ends the running goal and the action mode. Returns whether a goal's path
        is followed from this tick on.
        """
        started = False
        if topic_path is not None and not topic_path.same and not topic_path.malformed:
            self.action_mode = False
            if self._active is not None:
                self._finish(ABORTED, rules.Outcome(rules.NONE, 'superseded by a path on '
                                                    'the path topic'), forget=False)
        if self.enabled:
            with self._lock:
                goal, self._pending = self._pending, None
            if goal is not None:
                started = self._start(goal)
        return started

    def _start(self, goal: _Goal) -> bool:
        """Follow ``goal``'s path from now on (the running goal ends, code 0)."""
        self.action_mode = True
        if self._active is not None:
            self._finish(ABORTED, rules.Outcome(rules.NONE, 'preempted by a newer goal'),
                         forget=False)
        if goal.handle.is_cancel_requested:
            self._inputs.forget_path()
            self._zero = True
            self._end(goal, CANCELED, rules.Outcome(rules.NONE))
            return False
        if goal.refused is not None:
            self._inputs.forget_path()
            self._zero = True
            self._end(goal, ABORTED, goal.refused)
            return False
        # Afresh even when the path is the one followed: the inputs forget it first.
        self._inputs.forget_path()
        if not self._inputs.take_path(goal.prepared, self.limited_config()):
            self._zero = True
            self._end(goal, ABORTED, rules.Outcome(
                rules.TF_ERROR, self._inputs.path_error or "the path's frame cannot be used"))
            return False
        self._active = goal
        return True

    def before_publish(self, v: float, w: float) -> tuple[bool, float, float]:
        """Return whether to publish this tick's command, and the command (v, w)."""
        if self._zero:
            self._zero = False
            return True, 0.0, 0.0
        if self._active is not None and self._active.handle.is_cancel_requested:
            return True, 0.0, 0.0
        if self.action_mode and self._active is None:
            return False, v, w
        return True, v, w

    def after_publish(self, cmd: Command | None, idle: str, message: str,
                      published: tuple[float, float] | None) -> None:
        """
        After the tick's command: feedback, or end the goal (succeeded, canceled, failed).

        ``cmd``: the follower's answer (None: none, ``idle`` says why); ``published``: the
        command published (None: nothing was).
        """
        goal = self._active
        if goal is None:
            return
        if goal.handle.is_cancel_requested:
            # A cancel that came between this tick's command and now: the zero first still.
            if published is not None and published != (0.0, 0.0):
                self._publish_zero()
            self._finish(CANCELED, rules.Outcome(rules.NONE))
            return
        status = cmd.status.value if cmd is not None else idle
        if cmd is not None and cmd.status == Status.GOAL_REACHED:
            self._finish(SUCCEEDED, rules.Outcome(rules.NONE))
            return
        outcome = rules.failure(status, message)
        if outcome is not None:
            if published is not None and published != (0.0, 0.0):
                self._publish_zero()
            self._finish(ABORTED, outcome)
            return
        if cmd is not None and cmd.path_length > 0.0:
            goal.distance = max(cmd.path_length - cmd.progress, 0.0)
        elif math.isnan(goal.distance) and goal.prepared is not None:
            goal.distance = goal.prepared.follower.reference_path.length
        feedback = FollowPath.Feedback(
            distance_to_goal=goal.distance if math.isfinite(goal.distance) else 0.0,
            speed=abs(published[0]) if published is not None else 0.0)
        goal.handle.publish_feedback(feedback)

    def _finish(self, how: str, outcome: rules.Outcome, forget: bool = True) -> None:
        """End the running goal; ``forget``: the controller stops following its path."""
        goal, self._active = self._active, None
        if forget:
            self._inputs.forget_path()
        self._end(goal, how, outcome)

    def deactivate(self, message: str) -> None:
        """
        Reject goals from now on; end the running and the waiting one (on the tick's thread).

        As Nav2's SimpleActionServer deactivates: ABORTED with code 0 (CANCELED where a
        cancel was requested); the controller stops following the goal's path.
        """
        with self._lock:
            self.accepting = False
            pending, self._pending = self._pending, None
        outcome = rules.Outcome(rules.NONE, message)
        for goal in (pending, self._active):
            if goal is not None:
                self._end(goal, CANCELED if goal.handle.is_cancel_requested else ABORTED,
                          outcome)
        if self._active is not None:
            self._active = None
            self._inputs.forget_path()

    def close(self) -> None:
        """End every goal (ABORTED, UNKNOWN), stop the side node's thread, destroy it."""
        with self._lock:
            closed, self._closed = self._closed, True
            pending, self._pending = self._pending, None
        if closed or not self.enabled:
            return
        stopped = rules.Outcome(rules.UNKNOWN, 'the controller stopped')
        if pending is not None:
            self._end(pending, ABORTED, stopped)
        if self._active is not None:
            self._finish(ABORTED, stopped, forget=False)
        # The results go out before the server goes (a client waiting for one gets it):
        # every execute call returns, then the executor spins on to send their results.
        with self._lock:
            self._returned.wait_for(lambda: self._executing == 0, DRAIN_TIMEOUT)
            last_return = self._last_return
        time.sleep(max(0.0, last_return + DRAIN_SPINS * SPIN_PERIOD - time.monotonic()))
        self._spinning = False
        self._spinner.join(2.0 * SPIN_PERIOD + 1.0)
        self._executor.shutdown(timeout_sec=1.0)
        self._server.destroy()
        self._side.destroy_node()
