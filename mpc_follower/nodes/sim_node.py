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
Simulated differential-drive robot node (``unicycle_sim``, console script ``sim``).

Subscribes ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped when ``cmd_vel_stamped``),
integrates the exact unicycle (``core.sim.UnicycleSim``) at ``rate`` Hz and publishes
``odom`` (nav_msgs/Odometry in ``odom_frame_id``, twist in ``base_frame_id``, covariances
from the noise std) every step, plus TF ``odom -> base_link`` on ``/tf`` when tf2_msgs is
installed (it is not on PyPI) and ``publish_tf`` is true.

Actuators (``core.sim.SimParams``): per axis a deadband (``linear_deadband`` /
``angular_deadband``) and a gain (``linear_gain`` / ``angular_gain``), a dead time
(``linear_delay`` / ``angular_delay``; < 0: ``input_delay``, the default of both) before a
command acts, then a first-order lag per axis (``linear_time_constant`` /
``angular_time_constant``; < 0: ``actuator_time_constant``, the default of both), then the
acceleration (braking: ``max_*_decel``) and velocity limits; ``motion_noise_std`` is noise
on the motion itself while moving.

The world (``nodes.sim_world``): obstacles (circles and boxes, the ``obstacles`` parameter
and ``obstacles_file``, movable at run time) published latched on ``~/obstacles``, a
ray-cast ``scan`` from the laser's mounting pose at ``scan_rate`` Hz of sim time (part of
the step on each scan period, so lockstep runs scan too), and a contact check of the
footprint each step, reported in ``/diagnostics`` and the log.

The robot stops when no command has come for ``cmd_timeout`` s (<= 0 disables the timeout;
a non-finite value is refused at start-up), as ros2_control's diff_drive_controller does.
A non-finite command is logged (throttled) and treated as a stop.

Time: simulated time advances by exactly ``1 / rate`` per step. By default it follows the
wall clock and odometry is stamped with ROS time. With ``publish_clock`` it is published on
``/clock`` (start at 0), odometry is stamped with it, and it runs ``real_time_factor`` times
faster than the wall clock (each wall period of ``1 / rate / real_time_factor`` advances it
by ``1 / rate``); other nodes then use ``use_sim_time:=true``. The step schedule is kept on
a steady clock and late ticks catch up (a few steps at most; a longer stall is skipped), so
the achieved rate does not drift with timer jitter. The command timeout is measured in
simulated time. This node is its own clock source: it never follows ``use_sim_time``.
Each step publishes odometry (and TF) first, then ``/clock``, so that a node on simulated
time has the odometry of a step when its clock reaches it. With ``clock_period`` > 0, only
the first step at or after each multiple of it publishes ``/clock``: a controller whose
period is ``clock_period`` still ticks at every one, and it is woken once a tick instead of
at every step (a 200 Hz sim and a 20 Hz controller: 20 wake-ups a simulated second, not
200). The lockstep tests run so.

Lockstep (``lockstep``, needs ``publish_clock``; for tests and reproducible runs): the sim
holds ``/clock`` at every boundary ``k * lockstep_period`` of simulated time (``k >= 1``; the
first step at or after it when the period is not a whole number of steps) until the command
for that tick has come, applies it and runs on to the next boundary at once; so a controller
on ``use_sim_time`` whose period is ``lockstep_period`` ticks once per hold, and every tick's
command is applied over its tick however loaded the machine is (odometry still goes best
effort to a controller that subscribes it so). The command for a tick is a TwistStamped
stamped at or after the boundary (the controller's ``enable_stamped_cmd_vel`` stamps with
its clock, i.e. the held time; a zero stamp counts as unstamped), or with Twist the first
command that comes while the clock is held. An older command is applied but does not end
the hold. A hold ends anyway after ``lockstep_timeout`` s of wall time: logged (throttled)
and counted; the count is logged at exit. Until the first command ever came (the controller
is not up yet), a hold lasts one period of wall time divided by ``real_time_factor`` and is
not counted; that first command ends the hold it comes in whatever its stamp (on a loaded
machine it may come a hold late, for the tick before: lockstep starts there). A controller
that goes quiet (Nav2's, between goals) would slow the clock to one tick per
``lockstep_timeout``: after ``QUIET_TIMEOUTS`` holds in a row timed out, the sim runs as before
the first command (a hold lasts one period of wall time divided by ``real_time_factor``, not
counted) until a command comes, which ends the hold whatever its stamp and restores lockstep
(both logged). A single late tick is still waited for, as before. Between holds
the sim does not wait. While it holds it sleeps: it wakes for a command, or for the timer
that ends the hold (restarted at each hold), never to poll.

Command pacing (``command_pacing`` > 0, with ``publish_clock``, not in lockstep; off by
default, so that a test can still make a controller's ticks late): the sim does not step
while the latest command is ``command_pacing`` s of simulated time old or older, and goes on
when the next one comes, on a schedule restarted from then (no burst to catch up). So a
controller on ``use_sim_time`` that a busy machine starves slows the simulated clock down
instead of falling behind it, as no robot's world would run ahead of its controller. Until
the first command came, and after a hold of ``pacing_timeout`` s of wall time (logged; the
controller may be gone) until the next one, the sim does not pace. The holds are counted
and logged at exit.
"""

from __future__ import annotations

import math
import time
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.time import Time
from rosgraph_msgs.msg import Clock as ClockMsg

from mpc_follower.cdr import planar_odometry_cdr, planar_tf_cdr
from mpc_follower.conversions import to_time_msg, twist_to_cmd
from mpc_follower.core.sim import SimParams, UnicycleSim
from mpc_follower.nodes.parameters import float_overrides
from mpc_follower.nodes.sim import PARAMETERS
from mpc_follower.nodes.sim_world import SimWorld

try:  # tf2_msgs comes with a ROS install, not with the PyPI wheels.
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None


def _covariance_values(diagonal: Any) -> tuple[float, ...]:
    """Return the 36 row-major values of the 6x6 covariance with ``diagonal``."""
    return tuple(float(v) for v in np.diag(np.asarray(diagonal, dtype=float)).ravel())


# At most this many steps are run in one timer callback to catch up after a late tick.
MAX_CATCH_UP_STEPS = 5
# s: a lockstep hold ends on the timer restarted with it; it fires at the hold's timeout,
# on the same monotonic clock, give or take rounding.
HOLD_SLACK = 1e-3
# Lockstep holds in a row that time out before the sim takes its controller for quiet.
QUIET_TIMEOUTS = 2


def _axis_tau(value: float) -> float | None:
    """Return a per-axis time constant or delay parameter for SimParams (< 0: the common one)."""
    return None if float(value) < 0.0 else float(value)


class UnicycleSimNode(Node):
    """ROS adapter of ``UnicycleSim``: cmd_vel in, odom (and /clock, /tf) out."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('unicycle_sim', **kwargs)
        float_overrides(self, {name: default for name, default, _ in PARAMETERS})
        for name, default, text in PARAMETERS:
            dynamic = name in ('odom_noise_std', 'odom_twist_noise_std', 'motion_noise_std')
            self.declare_parameter(name, default, ParameterDescriptor(
                description=text, dynamic_typing=dynamic))
        p = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        rate = float(p['rate'])
        if not math.isfinite(rate) or rate <= 0.0:
            raise ValueError(f'rate: must be > 0 Hz, got {rate!r}')
        rtf = float(p['real_time_factor'])
        if not math.isfinite(rtf) or rtf <= 0.0:
            raise ValueError(f'real_time_factor: must be > 0, got {rtf!r}')
        self._lockstep = bool(p['lockstep'])
        if self._lockstep and not p['publish_clock']:
            raise ValueError('lockstep: needs publish_clock:=true')
        period = float(p['lockstep_period'])
        if not math.isfinite(period) or period <= 0.0:
            raise ValueError(f'lockstep_period: must be > 0 s, got {period!r}')
        self._lockstep_timeout = float(p['lockstep_timeout'])
        if not math.isfinite(self._lockstep_timeout) or self._lockstep_timeout <= 0.0:
            raise ValueError(f'lockstep_timeout: must be > 0 s, got '
                             f'{self._lockstep_timeout!r}')
        self._period_ns = int(round(period * 1e9))
        self._pacing = float(p['command_pacing'])
        if not math.isfinite(self._pacing) or self._pacing < 0.0:
            raise ValueError(f'command_pacing: must be >= 0 s (0 = off), got {self._pacing!r}')
        if self._pacing > 0.0 and (self._lockstep or not p['publish_clock']):
            raise ValueError('command_pacing: needs publish_clock:=true and lockstep:=false')
        self._pacing_timeout = float(p['pacing_timeout'])
        if not math.isfinite(self._pacing_timeout) or self._pacing_timeout <= 0.0:
            raise ValueError(f'pacing_timeout: must be > 0 s, got {self._pacing_timeout!r}')
        if not p['publish_clock'] and rtf != 1.0:
            self.get_logger().warning(
                'real_time_factor only applies with publish_clock:=true; running at 1.0')
            rtf = 1.0
        seed = int(p['noise_seed'])
        params = SimParams(
            max_linear_vel=p['max_linear_vel'], max_angular_vel=p['max_angular_vel'],
            max_linear_accel=p['max_linear_accel'],
            max_angular_accel=p['max_angular_accel'],
            actuator_time_constant=p['actuator_time_constant'],
            linear_time_constant=_axis_tau(p['linear_time_constant']),
            angular_time_constant=_axis_tau(p['angular_time_constant']),
            input_delay=p['input_delay'],
            max_linear_decel=p['max_linear_decel'], max_angular_decel=p['max_angular_decel'],
            linear_gain=p['linear_gain'], angular_gain=p['angular_gain'],
            linear_deadband=p['linear_deadband'], angular_deadband=p['angular_deadband'],
            linear_delay=_axis_tau(p['linear_delay']),
            angular_delay=_axis_tau(p['angular_delay']),
            motion_noise_std=p['motion_noise_std'],
            pose_noise_std=p['odom_noise_std'], twist_noise_std=p['odom_twist_noise_std'],
            seed=seed if seed >= 0 else None)
        self._sim = UnicycleSim(params, (p['initial_x'], p['initial_y'], p['initial_yaw']))
        self._rate = rate
        self._dt = 1.0 / rate
        self._rtf = rtf
        self._cmd_timeout = float(p['cmd_timeout'])
        if not math.isfinite(self._cmd_timeout):
            raise ValueError(f'cmd_timeout: must be finite (<= 0 disables the timeout), '
                             f'got {self._cmd_timeout!r}')
        self._publish_clock = bool(p['publish_clock'])
        clock_period = float(p['clock_period'])
        if not math.isfinite(clock_period) or clock_period < 0.0:
            raise ValueError(f'clock_period: must be >= 0 s (0 = every step), got '
                             f'{clock_period!r}')
        self._clock_period_ns = int(round(clock_period * 1e9))
        self._clock_k = 0       # the last multiple of clock_period published (0: the start)
        self._odom_frame = str(p['odom_frame_id'])
        self._base_frame = str(p['base_frame_id'])
        # 36 row-major values each (Odometry's covariances), written as they are each step.
        self._pose_cov = _covariance_values(params.pose_covariance)
        self._twist_cov = _covariance_values(params.twist_covariance)

        self._target = np.zeros(2)
        self._last_cmd_step: int | None = None
        self._timed_out = True
        self._steps = 0
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._resync()
        # Lockstep: the boundary held at (ns of sim time; None while not holding), when the
        # hold began (monotonic), the last boundary index held, holds and timeouts so far.
        self._hold_ns: int | None = None
        self._hold_since = 0.0
        self._held_k = 0
        self._commanded = False
        # The controller is quiet (held at real time), and the timed-out holds in a row.
        self._quiet = False
        self._timeouts_in_a_row = 0
        self.lockstep_holds = 0
        self.lockstep_timeouts = 0
        self.quiet_stretches = 0
        # Command pacing: when the current hold began (monotonic; None: not holding),
        # whether pacing is on (off until a command came, and after a hold timed out).
        self._pace_since: float | None = None
        self._pacing_on = False
        self.pacing_holds = 0
        self.pacing_held = 0.0      # s (wall) held in all

        self._odom_pub = self.create_publisher(Odometry, 'odom', 10)
        self._clock_pub = self.create_publisher(ClockMsg, '/clock', 10) \
            if self._publish_clock else None
        self._tf_pub = None
        if p['publish_tf']:
            if TFMessage is not None:
                self._tf_pub = self.create_publisher(TFMessage, '/tf', 10)
            else:
                self.get_logger().info('tf2_msgs is not installed: not publishing /tf')
        self._world = SimWorld(self, p, seed, self._stamp)
        cmd_type = TwistStamped if p['cmd_vel_stamped'] else Twist
        self._cmd_sub = self.create_subscription(cmd_type, 'cmd_vel', self._on_cmd, 10)
        self._cmd_stamped = cmd_type is TwistStamped
        # In lockstep the timer only starts the first period and ends holds that time out: it
        # fires once a hold's time is up (restarted at each hold), at first every period of
        # wall time divided by real_time_factor, from the first command on lockstep_timeout.
        timer_period = self._period_ns * 1e-9 / self._rtf if self._lockstep \
            else self._dt / self._rtf
        self._timer = self.create_timer(timer_period, self._on_timer, clock=self._steady)
        if self._lockstep:
            timing = (f'publishing /clock in lockstep: held every {period:g} s of sim time '
                      f'until the command for it comes (at most {self._lockstep_timeout:g} s)')
        elif self._publish_clock:
            timing = f'publishing /clock at {rtf:g}x real time' + (
                f', held while the latest cmd_vel is {self._pacing:g} s old'
                if self._pacing > 0.0 else '')
        else:
            timing = 'wall-clock time'
        self.get_logger().info(
            f'unicycle sim at {rate:g} Hz, start pose '
            f'({p["initial_x"]:g}, {p["initial_y"]:g}, {p["initial_yaw"]:g}), '
            f'cmd_vel as {cmd_type.__name__}, cmd_timeout {self._cmd_timeout:g} s, '
            + timing + f'; {self._world.summary()}')
        self._world.start(self._stamp())

    @property
    def sim_time(self) -> float:
        """Return the simulated time (s) since start."""
        return self._steps * self._dt

    def _resync(self) -> None:
        """Restart the wall schedule from now (at start, and after a long stall)."""
        self._base_wall = time.monotonic()
        self._base_steps = self._steps
        self._base_ros_ns = self.get_clock().now().nanoseconds

    def _step_ns(self) -> int:
        """Return the simulated time of the current step (ns)."""
        return int(round(self._steps * 1e9 / self._rate))

    def _stamp_ns(self) -> int:
        """Return the stamp of the current step (ns): simulated or ROS time."""
        if self._publish_clock:
            return self._step_ns()
        return self._base_ros_ns + int(round((self._steps - self._base_steps) * 1e9
                                             / self._rate))

    def _stamp(self) -> Any:
        """Return the stamp of the current step as a message: simulated or ROS time."""
        return to_time_msg(Time(nanoseconds=self._stamp_ns()))

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        cmd = np.array(twist_to_cmd(msg))
        if not np.all(np.isfinite(cmd)):
            self.get_logger().warning(
                f'ignoring non-finite cmd_vel (v={cmd[0]}, w={cmd[1]}): stopping',
                throttle_duration_sec=1.0)
            cmd = np.zeros(2)
        self._target = cmd
        self._last_cmd_step = self._steps
        self._timed_out = False
        self._pacing_on = self._pacing > 0.0
        if self._hold_ns is not None and self._ends_hold(msg):
            if not self._commanded or self._quiet:
                what = 'commands again' if self._commanded else 'first command'
                self.get_logger().info(
                    f'lockstep: {what} at {self._hold_ns * 1e-9:.3f} s of sim time')
                self._timer.timer_period_ns = int(round(self._lockstep_timeout * 1e9))
            self._commanded = True
            self._quiet = False
            self._timeouts_in_a_row = 0
            self._hold_ns = None
            self._advance()

    def _ends_hold(self, msg: Twist | TwistStamped) -> bool:
        """Return whether ``msg`` is the command for the tick held at (or the first one)."""
        if not self._cmd_stamped or not self._commanded or self._quiet:
            return True
        stamp = msg.header.stamp
        ns = int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)
        return ns == 0 or ns >= self._hold_ns

    def _advance(self) -> None:
        """Lockstep: run steps up to the next boundary of ``lockstep_period``, then hold."""
        while self._hold_ns is None:
            self._run_step()
            k = self._step_ns() // self._period_ns
            if k > self._held_k:
                self._held_k = k
                self._hold_ns = k * self._period_ns
                self._hold_since = time.monotonic()
                self._timer.reset()     # it fires when this hold's time is up
                self.lockstep_holds += 1

    def _check_hold(self) -> None:
        """Lockstep: end a hold that lasted ``lockstep_timeout`` (counted once commanded)."""
        if self._hold_ns is None:
            self._advance()     # the first period
            return
        # Until the first command, and while the controller is quiet, at real_time_factor.
        waiting = self._commanded and not self._quiet
        timeout = self._lockstep_timeout if waiting else self._period_ns * 1e-9 / self._rtf
        if time.monotonic() - self._hold_since < timeout - HOLD_SLACK:
            return
        if waiting:
            self.lockstep_timeouts += 1
            self._timeouts_in_a_row += 1
            self.get_logger().warning(
                f'lockstep: no cmd_vel for the tick at {self._hold_ns * 1e-9:.3f} s of sim '
                f'time within {self._lockstep_timeout:g} s: stepping on '
                f'({self.lockstep_timeouts} so far)', throttle_duration_sec=1.0)
            if self._timeouts_in_a_row >= QUIET_TIMEOUTS:
                self._quiet = True
                self.quiet_stretches += 1
                self._timer.timer_period_ns = int(round(self._period_ns / self._rtf))
                self.get_logger().info(
                    f'lockstep: no cmd_vel for {QUIET_TIMEOUTS} ticks in a row: the '
                    f'controller is quiet; stepping at {self._rtf:g}x real time until a '
                    f'command comes')
        self._hold_ns = None
        self._advance()

    @property
    def world(self) -> SimWorld:
        """Return the obstacles, scan and contact part of the sim."""
        return self._world

    @property
    def lockstep(self) -> bool:
        """Return whether the sim runs in lockstep."""
        return self._lockstep

    @property
    def paced(self) -> bool:
        """Return whether the sim paces its clock by the commands (``command_pacing``)."""
        return self._pacing > 0.0

    def pacing_summary(self) -> str:
        """Return the command pacing counts (for the log at exit)."""
        return (f'command pacing: {self.pacing_holds} holds, {self.pacing_held:.3f} s of wall '
                f'time held, sim time {self.sim_time:.3f} s')

    def _pacing_hold(self) -> bool:
        """Command pacing: return whether to hold the clock now (the command is too old)."""
        if not self._pacing_on:
            return False
        now = time.monotonic()
        if (self._steps - self._last_cmd_step) * self._dt < self._pacing - 1e-9:
            if self._pace_since is not None:
                self.pacing_held += now - self._pace_since
                self._pace_since = None
            return False
        if self._pace_since is None:
            self._pace_since = now
            self.pacing_holds += 1
        elif now - self._pace_since >= self._pacing_timeout:
            self.pacing_held += now - self._pace_since
            self._pace_since = None
            self._pacing_on = False
            self.get_logger().warning(
                f'command pacing: no cmd_vel for {self._pacing_timeout:g} s of wall time at '
                f'{self.sim_time:.3f} s of sim time: running on unpaced until the next one')
            return False
        self._resync()      # when the command comes, the schedule starts from then
        return True

    def lockstep_summary(self) -> str:
        """Return the lockstep counts (for the log at exit)."""
        return (f'lockstep: {self.lockstep_holds} holds, {self.lockstep_timeouts} timeouts, '
                f'{self.quiet_stretches} quiet stretches at real time, '
                f'sim time {self.sim_time:.3f} s')

    def _command(self) -> np.ndarray:
        """Return the command to apply this step (zero after the command timeout)."""
        if self._last_cmd_step is None:
            return np.zeros(2)
        age = (self._steps - self._last_cmd_step) * self._dt
        if self._cmd_timeout > 0.0 and age >= self._cmd_timeout - 1e-9:
            if not self._timed_out:
                self._timed_out = True
                self.get_logger().info(
                    f'no cmd_vel for {self._cmd_timeout:g} s: stopping')
            return np.zeros(2)
        return self._target

    def _on_timer(self) -> None:
        if self._lockstep:
            self._check_hold()
            return
        if self._pacing_hold():
            return
        elapsed = time.monotonic() - self._base_wall
        due = self._base_steps + int(elapsed * self._rate * self._rtf)
        if due - self._steps > MAX_CATCH_UP_STEPS:
            # Skip a long stall instead of bursting through it.
            self._run_step()
            self._resync()
            return
        while self._steps < due and not self._pacing_hold():
            self._run_step()

    def _run_step(self) -> None:
        self._sim.step(self._command(), self._dt)
        self._steps += 1
        stamp_ns = self._stamp_ns()
        measured = self._sim.measure()
        # Both written as their bytes (``cdr``): made as messages, they were most of a step.
        self._odom_pub.publish(planar_odometry_cdr(
            measured.pose, measured.twist, stamp_ns, self._odom_frame, self._base_frame,
            self._pose_cov, self._twist_cov))
        if self._tf_pub is not None:
            self._tf_pub.publish(planar_tf_cdr(measured.pose, stamp_ns, self._odom_frame,
                                               self._base_frame))
        stamp = to_time_msg(Time(nanoseconds=stamp_ns))
        self._world.step(self._step_ns(), stamp, self._sim.state.pose)
        if self._clock_pub is not None and self._clock_due():
            self._clock_pub.publish(ClockMsg(clock=stamp))

    def _clock_due(self) -> bool:
        """Return whether this step publishes /clock (every step, or one per clock_period)."""
        if self._clock_period_ns <= 0:
            return True
        k = self._step_ns() // self._clock_period_ns
        if k <= self._clock_k:
            return False
        self._clock_k = k
        return True
