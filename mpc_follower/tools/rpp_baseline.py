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
Nav2's Regulated Pure Pursuit with its latency compensation, re-implemented as a baseline.

Written in Python from ros-navigation/navigation2 (main, not in Jazzy), no code copied:
``regulated_pure_pursuit_controller.cpp`` (0cf74067, the benchmark's commit),
``latency_compensator.{hpp,cpp}`` (004c74d0, the README's), ``regulation_functions.hpp`` and
``nav2_util::getLookAheadPoint``. It runs in ``core.latency_benchmark``'s loop (a
``BenchmarkController``) on the benchmark's clock, so the compensator's times are sim time.

What it does each tick, as ``computeVelocityCommands`` does on the benchmark's settings:

1. the local plan into the robot's frame; with latency compensation, the robot's state when a
   turning command sent now takes effect is predicted through the commands in flight
   (``LatencyCompensator.predict``: the measured twist, each axis's dead time, lag, gain and
   deadband, 10 ms steps), the plan goes into that predicted frame and the part behind it is
   dropped; if that prediction carries the robot past the plan's end, it holds (zero);
2. the carrot at ``lookahead_dist`` along the plan (interpolated) and the arc's curvature to it;
3. at the goal position (the goal checker's): turn in place to the goal heading; else if the
   carrot is more than ``rotate_to_heading_min_angle`` off the heading: turn in place to it;
   a turn is at ``rotate_to_heading_angular_vel``, ramped at ``max_angular_accel`` from the
   last desired turn rate (the measured one without compensation) and slowed to stop on the
   heading, less the turn the lag still has in it (``rotate_stopping_speed``);
4. else v = ``max_linear_vel`` regulated by the curvature (under
   ``regulated_linear_scaling_min_radius``, not below ``regulated_linear_scaling_min_speed``)
   and slowed on the approach (the last ``approach_velocity_scaling_dist``, not below
   ``min_approach_linear_velocity``); w = v x curvature;
5. with ``invert_actuation``: the desired twist divided by the gains and bounded by the
   platform's limits over the gains; the angular command rounded out of the deadband (to its
   edge or zero), the linear one modulated between the edge and zero (sigma-delta) so that it
   averages to the desired speed; ``use_lead_compensation``: a lead that inverts the lag.

Left out, as the benchmark turns them off: collision checking, cost regulation, velocity-scaled
lookahead, the fixed curvature lookahead, the dynamic window, reversing and cancelling. Where
004c74d0's controller is not public here (its call of ``roundToDeadband`` /
``modulateDeadband``), the README of that commit says how (step 5).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field, replace
import math

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core.latency_benchmark import (BenchmarkScenario, CONTROL_DT, PlantModel,
                                                 Tick)
from mpc_follower.core.model import wrap_angle

FloatArray = NDArray[np.float64]

HISTORY_MARGIN = 1.0        # s kept beyond the longest dead time
MAX_HISTORY = 2000          # commands kept at most
INTEGRATION_DT = 0.01       # s, the prediction's longest step


@dataclass(frozen=True)
class AxisModel:
    """One axis's command response: deadband (cut) -> gain -> dead time -> first-order lag."""

    delay: float = 0.0          # s
    time_constant: float = 0.0  # s
    gain: float = 1.0
    deadband: float = 0.0

    def steady_state(self, command: float) -> float:
        """Return the velocity a held ``command`` settles to."""
        return 0.0 if abs(command) < self.deadband else self.gain * command

    @property
    def is_identity(self) -> bool:
        """Whether the axis does exactly and at once what it is told."""
        return (self.delay <= 0.0 and self.time_constant <= 0.0 and self.gain == 1.0
                and self.deadband <= 0.0)


@dataclass(frozen=True)
class PredictedState:
    """The predicted state, in the frame of the robot at the measurement (m, rad, m/s, rad/s)."""

    x: float = 0.0
    y: float = 0.0
    yaw: float = 0.0
    linear_vel: float = 0.0
    angular_vel: float = 0.0


def _alpha(tau: float, dt: float) -> float:
    return 1.0 - math.exp(-dt / tau) if tau > 0.0 else 1.0


class LatencyCompensator:
    """
    A Smith predictor over the commands sent, and the shaping of a command through the model.

    Times are seconds on the caller's clock (here the benchmark's sim time).
    """

    def __init__(self, linear: AxisModel, angular: AxisModel) -> None:
        """Take the two axes' models."""
        self.linear = linear
        self.angular = angular
        self._stamps: list[float] = []
        self._cmds: list[tuple[float, float]] = []
        self._residual = 0.0          # the linear deadband modulation's carried error

    def reset(self) -> None:
        """Forget the commands and the deadband modulation's error."""
        self._stamps.clear()
        self._cmds.clear()
        self._residual = 0.0

    def record(self, t: float, v: float, w: float) -> None:
        """Record the command (v, w) sent at ``t``; a clock that went back clears the history."""
        if self._stamps and t < self._stamps[-1]:
            self.reset_history()
        if self._stamps and t == self._stamps[-1]:
            self._cmds[-1] = (v, w)
        else:
            self._stamps.append(t)
            self._cmds.append((v, w))
        oldest = t - max(self.linear.delay, self.angular.delay) - HISTORY_MARGIN
        while len(self._stamps) >= 2 and (self._stamps[1] <= oldest
                                          or len(self._stamps) > MAX_HISTORY):
            del self._stamps[0], self._cmds[0]

    def reset_history(self) -> None:
        """Forget the commands only."""
        self._stamps.clear()
        self._cmds.clear()

    def command_at(self, t: float, delay: float) -> tuple[float, float] | None:
        """Return the command acting at ``t`` after ``delay`` (sent by t - delay), or None."""
        i = bisect.bisect_right(self._stamps, t - delay + 1e-9) - 1
        return self._cmds[i] if i >= 0 else None

    def predict(self, twist: tuple[float, float], measurement_time: float,
                now: float) -> PredictedState:
        """
        Predict the state when a turning command sent at ``now`` takes effect.

        From the measured ``twist`` at ``measurement_time``, over the pose's age plus the
        angular dead time; each axis replays its own commands in flight (without one, it holds
        its velocity).
        """
        v, w = float(twist[0]), float(twist[1])
        horizon = max(0.0, now - measurement_time) + self.angular.delay
        if horizon <= 0.0:
            return PredictedState(linear_vel=v, angular_vel=w)
        steps = math.ceil(horizon / INTEGRATION_DT)
        dt = horizon / steps
        a_lin = _alpha(self.linear.time_constant, dt)
        a_ang = _alpha(self.angular.time_constant, dt)
        x = y = yaw = 0.0
        for i in range(steps):
            t = measurement_time + i * dt
            target_v, target_w = v, w
            cmd = self.command_at(t, self.linear.delay)
            if cmd is not None:
                target_v = self.linear.steady_state(cmd[0])
            cmd = self.command_at(t, self.angular.delay)
            if cmd is not None:
                target_w = self.angular.steady_state(cmd[1])
            v_new = v + a_lin * (target_v - v)
            w_new = w + a_ang * (target_w - w)
            v_avg = 0.5 * (v + v_new)
            w_avg = 0.5 * (w + w_new)
            yaw_mid = yaw + 0.5 * w_avg * dt
            x += v_avg * math.cos(yaw_mid) * dt
            y += v_avg * math.sin(yaw_mid) * dt
            yaw += w_avg * dt
            v, w = v_new, w_new
        return PredictedState(x, y, yaw, v, w)

    @staticmethod
    def shape_command(desired: float, predicted: float, model: AxisModel, horizon: float,
                      use_lead: bool, invert_gain: bool, allow_sign_change: bool) -> float:
        """
        Return the command that best gives ``desired`` through ``model`` (not its deadband).

        The lead solves the lag's response over ``horizon`` from ``predicted`` for a held
        command; unless ``allow_sign_change``, never a command against ``desired`` (zero is
        the strongest brake).
        """
        if desired == 0.0:
            return 0.0
        target = desired
        if use_lead and model.time_constant > 0.0 and horizon > 0.0:
            decay = math.exp(-horizon / model.time_constant)
            target = (desired - predicted * decay) / (1.0 - decay)
        if not allow_sign_change and target * desired <= 0.0:
            return 0.0
        if invert_gain and model.gain > 0.0:
            return target / model.gain
        return target

    @staticmethod
    def round_to_deadband(command: float, deadband: float) -> float:
        """Return a command inside the deadband rounded to its edge or zero, whichever nearer."""
        if abs(command) >= deadband:
            return command
        return math.copysign(deadband, command) if abs(command) >= 0.5 * deadband else 0.0

    def modulate_deadband(self, command: float, deadband: float) -> float:
        """
        Return a command inside the deadband as its edge or zero, carrying the rounding error.

        The outputs average to the command (sigma-delta); never of the opposite sign.
        """
        if command == 0.0 or abs(command) >= deadband:
            self._residual = 0.0
            return command
        target = command + self._residual
        out = math.copysign(deadband, target) if abs(target) >= 0.5 * deadband else 0.0
        if out * command < 0.0:
            out = 0.0
        self._residual = min(max(target - out, -deadband), deadband)
        return out

    @staticmethod
    def rotate_stopping_speed(angle_remaining: float, accel: float, time_constant: float = 0.0,
                              current_speed: float = 0.0) -> float:
        """
        Return the fastest turn rate that still stops within ``angle_remaining`` (rad/s).

        Braking at ``accel`` through a lag of ``time_constant`` from ``current_speed`` turns
        w^2 / (2 accel) + tau w0 further.
        """
        if accel <= 0.0:
            return 0.0
        lag_angle = 0.0
        if time_constant > 0.0:
            lag_angle = time_constant * math.copysign(1.0, angle_remaining) * current_speed
        return math.sqrt(2.0 * accel * max(0.0, abs(angle_remaining) - lag_angle))


@dataclass(frozen=True)
class LatencyCompensation:
    """RPP's ``latency_compensation.*`` parameters."""

    enabled: bool = False
    use_lead_compensation: bool = False
    invert_actuation: bool = False
    linear: AxisModel = AxisModel()
    angular: AxisModel = AxisModel()


@dataclass(frozen=True)
class RppParams:
    """The RPP parameters the benchmark sets, and RPP's defaults of the ones it uses."""

    max_linear_vel: float = 0.5
    max_angular_vel: float = 2.5
    lookahead_dist: float = 0.6
    rotate_to_heading_angular_vel: float = 1.8
    max_angular_accel: float = 3.2
    use_rotate_to_heading: bool = True
    rotate_to_heading_min_angle: float = 0.785
    use_regulated_linear_velocity_scaling: bool = True
    regulated_linear_scaling_min_radius: float = 0.9
    regulated_linear_scaling_min_speed: float = 0.25
    min_approach_linear_velocity: float = 0.05
    approach_velocity_scaling_dist: float = 0.6
    controller_frequency: float = 1.0 / CONTROL_DT
    latency_compensation: LatencyCompensation = field(default_factory=LatencyCompensation)


@dataclass(frozen=True)
class RppVariant:
    """A controller row of the benchmark: compensation on or off, lookahead, delay error."""

    name: str
    enabled: bool = False
    lead: bool = False
    invert: bool = False
    lookahead_dist: float = 0.6
    delay_error: float = 1.0      # the controller's dead time over the plant's


BASELINE = RppVariant('baseline')
PREDICT = RppVariant('predict', enabled=True)
COMP = RppVariant('predict+invert', enabled=True, invert=True)
BASELINE_TIGHT = RppVariant('baseline_L0.3', lookahead_dist=0.3)
COMP_TIGHT = RppVariant('comp_L0.3', enabled=True, invert=True, lookahead_dist=0.3)
COMP_DELAY_ERROR = RppVariant('comp_L0.45_d-30%', enabled=True, invert=True,
                              lookahead_dist=0.45, delay_error=0.7)
COMP_LEAD = RppVariant('comp+lead', enabled=True, lead=True, invert=True)
#: The benchmark's rows, in its order (``COMP_LEAD`` only in the full run).
VARIANTS = (BASELINE, PREDICT, COMP, BASELINE_TIGHT, COMP_TIGHT, COMP_DELAY_ERROR)


def rpp_params(plant: PlantModel, variant: RppVariant) -> RppParams:
    """Return RPP's parameters for ``variant`` told ``plant``'s drive train (as the benchmark)."""
    linear = AxisModel(plant.linear_delay * variant.delay_error, plant.linear_time_constant,
                       plant.linear_gain, plant.linear_deadband)
    angular = AxisModel(plant.angular_delay * variant.delay_error, plant.angular_time_constant,
                        plant.angular_gain, plant.angular_deadband)
    lc = LatencyCompensation(variant.enabled, variant.lead, variant.invert, linear, angular)
    return replace(RppParams(), lookahead_dist=variant.lookahead_dist, latency_compensation=lc)


# --------------------------------------------------------------------------- path helpers

def _to_frame(poses: FloatArray, x: float, y: float, yaw: float) -> FloatArray:
    """Express poses (K, 3) in the frame at (x, y, yaw)."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = poses[:, 0] - x, poses[:, 1] - y
    out = np.empty_like(poses)
    out[:, 0] = c * dx + s * dy
    out[:, 1] = -s * dx + c * dy
    out[:, 2] = wrap_angle(poses[:, 2] - yaw)
    return out


def _path_length(poses: FloatArray) -> float:
    if len(poses) < 2:
        return 0.0
    return float(np.sum(np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))))


def _past_end(poses: FloatArray) -> bool:
    """Whether the origin is past the plan's end, along its last segment's direction."""
    if len(poses) < 2:
        return False
    end, prev = poses[-1, :2], poses[-2, :2]
    return float(-end[0] * (end[0] - prev[0]) - end[1] * (end[1] - prev[1])) > 0.0


def _drop_behind(poses: FloatArray, prediction: PredictedState) -> FloatArray:
    """Drop the plan behind the origin, searched as far as the prediction moved (keep 2)."""
    if len(poses) <= 2:
        return poses
    search = 2.0 * math.hypot(prediction.x, prediction.y) + 0.5
    along = np.cumsum(np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1])))
    beyond = np.flatnonzero(along > search)
    end = int(beyond[0]) + 1 if len(beyond) else len(poses)
    d = np.hypot(poses[:end, 0], poses[:end, 1])
    closest = end - 1 - int(np.argmin(d[::-1]))
    if closest == len(poses) - 1:
        closest -= 1
    return poses[closest:]


def lookahead_point(lookahead: float, poses: FloatArray) -> tuple[float, float]:
    """
    Return the carrot: the point ``lookahead`` m along the plan (interpolated), or its end.

    As ``nav2_util::getLookAheadPoint`` without interpolation past the goal.
    """
    seg = np.hypot(np.diff(poses[:, 0]), np.diff(poses[:, 1]))
    along = np.cumsum(seg)
    hit = np.flatnonzero(along >= lookahead)
    if not len(hit):
        return float(poses[-1, 0]), float(poses[-1, 1])
    i = int(hit[0]) + 1                            # the first pose at or past the lookahead
    before = float(along[i - 2]) if i >= 2 else 0.0
    ratio = (lookahead - before) / float(seg[i - 1])
    p0, p1 = poses[i - 1, :2], poses[i, :2]
    return float(p0[0] + ratio * (p1[0] - p0[0])), float(p0[1] + ratio * (p1[1] - p0[1]))


def curvature_to(x: float, y: float) -> float:
    """Return the curvature of the arc from the origin, heading x, through (x, y) (1/m)."""
    d2 = x * x + y * y
    return 2.0 * y / d2 if d2 > 0.001 else 0.0


# --------------------------------------------------------------------------- controller

class RegulatedPurePursuit:
    """RPP in the benchmark's loop (``core.latency_benchmark.BenchmarkController``)."""

    def __init__(self, params: RppParams | None = None, name: str = 'rpp') -> None:
        """Take the parameters; ``name`` labels the benchmark's row."""
        self.params = params if params is not None else RppParams()
        self.name = name
        lc = self.params.latency_compensation
        self.compensator = LatencyCompensator(lc.linear, lc.angular)
        self._dt = 1.0 / self.params.controller_frequency
        self.reset()

    def reset(self, scenario: BenchmarkScenario | None = None) -> None:
        """Forget the last commands and the commands in flight."""
        self._last_desired = (0.0, 0.0)
        self.compensator.reset()

    def compute(self, tick: Tick) -> tuple[float, float]:
        """Return the command (v, w) for ``tick``."""
        p = self.params
        lc = p.latency_compensation
        x, y, yaw = (float(c) for c in tick.pose)
        plan = _to_frame(np.asarray(tick.local_plan, dtype=float), x, y, yaw)
        now = tick.t
        speed = (float(tick.twist[0]), float(tick.twist[1]))
        tracking = speed
        prediction = PredictedState(linear_vel=speed[0], angular_vel=speed[1])
        hold = False
        if lc.enabled:
            prediction = self.compensator.predict(speed, now, now)
            hold = not _past_end(plan)
            plan = _drop_behind(_to_frame(plan, prediction.x, prediction.y, prediction.yaw),
                                prediction)
            hold = hold and _past_end(plan)
            tracking = (prediction.linear_vel, prediction.angular_vel)

        carrot = lookahead_point(p.lookahead_dist, plan)
        curvature = curvature_to(*carrot)
        base_w, tau = tracking[1], 0.0
        if lc.enabled:
            base_w, tau = self._last_desired[1], lc.angular.time_constant

        if p.use_rotate_to_heading and tick.checker.is_goal_xy_reached(tick.pose, tick.goal,
                                                                       tick.local_plan):
            linear, angular = self._rotate(float(plan[-1, 2]), base_w, tau, tracking[1])
        elif hold:
            linear, angular = 0.0, 0.0
        elif p.use_rotate_to_heading and \
                abs(math.atan2(carrot[1], carrot[0])) > p.rotate_to_heading_min_angle:
            linear, angular = self._rotate(math.atan2(carrot[1], carrot[0]), base_w, tau,
                                           tracking[1])
        else:
            linear = self._regulated_speed(curvature, plan)
            angular = linear * curvature

        cmd_v, cmd_w = linear, angular
        if lc.enabled and (lc.use_lead_compensation or lc.invert_actuation):
            cmd_v = LatencyCompensator.shape_command(
                linear, prediction.linear_vel, lc.linear, max(self._dt, lc.linear.time_constant),
                lc.use_lead_compensation, lc.invert_actuation, False)
            cmd_w = LatencyCompensator.shape_command(
                angular, prediction.angular_vel, lc.angular,
                max(self._dt, lc.angular.time_constant), lc.use_lead_compensation,
                lc.invert_actuation, True)
            lin_gain = lc.linear.gain if lc.invert_actuation else 1.0
            ang_gain = lc.angular.gain if lc.invert_actuation else 1.0
            lin_limit = max(abs(linear), p.max_linear_vel) / lin_gain
            ang_limit = max(abs(angular), p.max_angular_vel) / ang_gain
            cmd_v = min(max(cmd_v, -lin_limit), lin_limit)
            cmd_w = min(max(cmd_w, -ang_limit), ang_limit)
            if lc.invert_actuation:
                cmd_w = LatencyCompensator.round_to_deadband(cmd_w, lc.angular.deadband)
                cmd_v = self.compensator.modulate_deadband(cmd_v, lc.linear.deadband)

        self._last_desired = (linear, angular)
        self.compensator.record(now, cmd_v, cmd_w)
        return cmd_v, cmd_w

    def _rotate(self, angle: float, base_w: float, tau: float, robot_w: float
                ) -> tuple[float, float]:
        """Turn in place towards ``angle`` (rad): ramped from ``base_w``, stopping on it."""
        p = self.params
        sign = 1.0 if angle > 0.0 else -1.0
        w = sign * p.rotate_to_heading_angular_vel
        step = p.max_angular_accel * self._dt
        w = min(max(w, base_w - step), base_w + step)
        stop = LatencyCompensator.rotate_stopping_speed(angle, p.max_angular_accel, tau, robot_w)
        if abs(w) > stop:
            w = sign * stop
        return 0.0, w

    def _regulated_speed(self, curvature: float, plan: FloatArray) -> float:
        """Return v regulated by the curvature and slowed on the approach to the goal."""
        p = self.params
        v = p.max_linear_vel
        if p.use_regulated_linear_velocity_scaling and curvature != 0.0:
            radius = abs(1.0 / curvature)
            r_min = p.regulated_linear_scaling_min_radius
            if radius < r_min:
                v = v * (1.0 - abs(radius - r_min) / r_min)
        v = max(v, p.regulated_linear_scaling_min_speed)
        if _path_length(plan) < p.approach_velocity_scaling_dist:
            scale = math.hypot(plan[-1, 0], plan[-1, 1]) / p.approach_velocity_scaling_dist
            v = min(v, max(v * scale, p.min_approach_linear_velocity))
        return min(max(abs(v), 0.0), p.max_linear_vel)
