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
Simulated differential-drive robot: unicycle kinematics with actuator effects and noise.

One ``UnicycleSim.step(cmd, dt)`` sends ``cmd`` at the present time. Per axis (v, then w), in
the order of a Hammerstein drive train (as Nav2's RPP latency benchmark models one):

1. deadband: a command of magnitude under ``linear_deadband`` / ``angular_deadband`` is cut
   to zero; one at or over it passes unshifted;
2. gain: times ``linear_gain`` / ``angular_gain`` (the actual over the commanded twist at
   steady state);
3. clamp to ``max_linear_vel`` / ``max_angular_vel``;
4. dead time: the command takes effect ``linear_delay`` / ``angular_delay`` s later (each by
   default ``input_delay``; until then the commands sent before it act, zero before the
   first). The step is split where the command in effect on either axis changes;
5. first-order lag towards it over each piece of h s, ``u += alpha (u_cmd - u)`` with the
   exact discretization ``alpha = 1 - exp(-h / tau)`` (``tau = 0``: no lag, ``alpha = 1``;
   tau of v and w: ``linear_time_constant``, ``angular_time_constant``, each by default
   ``actuator_time_constant``);
6. limit the change of the applied twist to ``max_*_accel * h`` (its shrinking towards zero
   to ``max_*_decel * h``, by default the acceleration's: a heavy base that brakes slower);
7. hold that twist over ``h`` and integrate the unicycle exactly (``core.model.exact_step``,
   in floats: ``exact_pose_step``).

(Stages 1-3 hold no state, so they act on the command in effect after the dead time, which is
the same.) A plant closer to continuous time: several short steps a control period.

Limits of 0 (or infinity) mean no limit; the defaults (gain 1, deadband 0, one dead time)
leave a stage out. The true state is never noisy: ``measure()`` returns a noisy copy
(gaussian, ``pose_noise_std`` on x, y, yaw and ``twist_noise_std`` on v, w) drawn from a
generator seeded with ``seed``, so runs are reproducible. ``motion_noise_std`` is noise on
the motion itself (a gait's sway, wheel slip): one draw per ``step`` on (v, w), added to the
twist that moves the pose over that step and to the twist reported, only while the robot
moves (applied |v| or |w| over 1e-3); the lag's state stays free of it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.drivetrain import InFlight, merged_segments
from mpc_follower.core.model import exact_pose_step, wrap_angle

FloatArray = NDArray[np.float64]

# An applied |v| (m/s) or |w| (rad/s) over this is moving: the motion noise acts.
MOVING = 1e-3


def _frozen(a: ArrayLike, n: int) -> FloatArray:
    out = np.array(a, dtype=float).reshape(n)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SimState:
    """
    One simulator sample: time (s), pose ``[x, y, yaw]`` and the twist ``(v, w)``.

    ``twist`` is what was actually applied over the last step (after limits and lag). The
    arrays are read-only.
    """

    t: float
    pose: FloatArray
    twist: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, 't', float(self.t))
        object.__setattr__(self, 'pose', _frozen(self.pose, 3))
        object.__setattr__(self, 'twist', _frozen(self.twist, 2))


@dataclass(frozen=True)
class SimParams:
    """Actuator and sensor model of the simulated robot (SI units; 0 disables a limit)."""

    max_linear_vel: float = 0.0
    max_angular_vel: float = 0.0
    max_linear_accel: float = 0.0
    max_angular_accel: float = 0.0
    actuator_time_constant: float = 0.0
    pose_noise_std: tuple[float, float, float] = (0.0, 0.0, 0.0)
    twist_noise_std: tuple[float, float] = (0.0, 0.0)
    seed: int | None = None
    input_delay: float = 0.0                       # s from a command to its effect
    linear_time_constant: float | None = None      # s; None: actuator_time_constant
    angular_time_constant: float | None = None     # s; None: actuator_time_constant
    linear_gain: float = 1.0                       # actual / commanded v at steady state
    angular_gain: float = 1.0                      # actual / commanded w at steady state
    linear_deadband: float = 0.0                   # m/s; |v| under it: no motion
    angular_deadband: float = 0.0                  # rad/s; |w| under it: no turn
    linear_delay: float | None = None              # s; None: input_delay
    angular_delay: float | None = None             # s; None: input_delay
    motion_noise_std: tuple[float, float] = (0.0, 0.0)   # on the motion of v, w while moving
    max_linear_decel: float = 0.0                  # m/s^2 braking |v|; 0: max_linear_accel
    max_angular_decel: float = 0.0                 # rad/s^2 braking |w|; 0: max_angular_accel

    def __post_init__(self) -> None:
        for name in ('max_linear_vel', 'max_angular_vel', 'max_linear_accel',
                     'max_angular_accel', 'actuator_time_constant', 'input_delay',
                     'linear_time_constant', 'angular_time_constant', 'linear_gain',
                     'angular_gain', 'linear_deadband', 'angular_deadband', 'linear_delay',
                     'angular_delay', 'max_linear_decel', 'max_angular_decel'):
            value = getattr(self, name)
            if value is None and name in _OPTIONAL:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{name}: must be a number, got {value!r}')
            value = float(value)
            if math.isnan(value) or value < 0.0:
                raise ValueError(f'{name}: must be >= 0, got {value!r}')
            if name not in _LIMITS and math.isinf(value):
                raise ValueError(f'{name}: must be finite, got {value!r}')
            if name in _GAINS and value == 0.0:
                raise ValueError(f'{name}: must be > 0, got {value!r}')
            object.__setattr__(self, name, value)
        object.__setattr__(self, 'pose_noise_std', _stds(self.pose_noise_std,
                                                         'pose_noise_std', 3))
        object.__setattr__(self, 'twist_noise_std', _stds(self.twist_noise_std,
                                                          'twist_noise_std', 2))
        object.__setattr__(self, 'motion_noise_std', _stds(self.motion_noise_std,
                                                           'motion_noise_std', 2))
        if self.seed is not None:
            if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) \
                    or self.seed < 0:
                raise ValueError(f'seed: must be an integer >= 0 or None, got {self.seed!r}')
            object.__setattr__(self, 'seed', int(self.seed))
        # What steady_state applies, per axis (v, w) in floats, made once: (deadband, gain,
        # |velocity| limit). UnicycleSim's steps use the same (_axis).
        object.__setattr__(self, '_steady_stages', tuple(
            (float(d), float(g), float(v))
            for d, g, v in zip(self.deadbands, self.gains, self.velocity_limits)))

    @property
    def time_constants(self) -> FloatArray:
        """``(tau of v, tau of w)`` of the first-order lag (s; 0: none)."""
        common = self.actuator_time_constant
        return np.array([common if tau is None else tau
                         for tau in (self.linear_time_constant, self.angular_time_constant)])

    @property
    def delays(self) -> FloatArray:
        """``(dead time of v, dead time of w)`` (s; ``input_delay`` where not set)."""
        common = self.input_delay
        return np.array([common if d is None else d
                         for d in (self.linear_delay, self.angular_delay)])

    @property
    def gains(self) -> FloatArray:
        """``(gain of v, gain of w)``: actual over commanded twist at steady state."""
        return np.array([self.linear_gain, self.angular_gain])

    @property
    def deadbands(self) -> FloatArray:
        """``(deadband of v, deadband of w)``: command magnitudes under them do not move."""
        return np.array([self.linear_deadband, self.angular_deadband])

    def steady_state(self, cmd: ArrayLike) -> FloatArray:
        """
        Return the twist a held command ``(v, w)`` settles to: deadband, gain, clamp.

        (Before the accelerations limit it; without lag the twist it takes at once.)
        """
        u = np.array(cmd, dtype=float).reshape(2)
        return np.array([_steady(float(c), *stages)
                         for c, stages in zip(u, self._steady_stages)])

    @property
    def velocity_limits(self) -> FloatArray:
        """``(max |v|, max |w|)`` with disabled limits as infinity."""
        return np.array([_limit(self.max_linear_vel), _limit(self.max_angular_vel)])

    @property
    def accel_limits(self) -> FloatArray:
        """``(max |dv/dt|, max |dw/dt|)`` with disabled limits as infinity."""
        return np.array([_limit(self.max_linear_accel), _limit(self.max_angular_accel)])

    @property
    def decel_limits(self) -> FloatArray:
        """``(max braking of |v|, of |w|)``: the decelerations, else the accelerations' limits."""
        return np.array([_limit(self.max_linear_decel or self.max_linear_accel),
                         _limit(self.max_angular_decel or self.max_angular_accel)])

    @property
    def pose_covariance(self) -> FloatArray:
        """Diagonal of the 6x6 odometry pose covariance (x, y, z, roll, pitch, yaw)."""
        sx, sy, syaw = self.pose_noise_std
        return np.array([sx * sx, sy * sy, 0.0, 0.0, 0.0, syaw * syaw])

    @property
    def twist_covariance(self) -> FloatArray:
        """Diagonal of the 6x6 odometry twist covariance (vx, vy, vz, wx, wy, wz)."""
        sv, sw = self.twist_noise_std
        return np.array([sv * sv, 0.0, 0.0, 0.0, 0.0, sw * sw])

    def replace(self, **changes: Any) -> 'SimParams':
        """Return a validated copy with ``changes`` applied."""
        return dataclasses.replace(self, **changes)


_LIMITS = ('max_linear_vel', 'max_angular_vel', 'max_linear_accel', 'max_angular_accel',
           'max_linear_decel', 'max_angular_decel')
_OPTIONAL = ('linear_time_constant', 'angular_time_constant', 'linear_delay', 'angular_delay')
_GAINS = ('linear_gain', 'angular_gain')


def _limit(value: float) -> float:
    return math.inf if value == 0.0 else value


def _stds(value: Any, name: str, n: int) -> tuple[float, ...]:
    try:
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    except (TypeError, ValueError):
        raise ValueError(f'{name}: must be a number or {n} numbers, got {value!r}') from None
    if not np.all(np.isfinite(a)) or np.any(a < 0.0):
        raise ValueError(f'{name}: must be finite and >= 0, got {value!r}')
    return tuple(float(v) for v in a)


def _steady(cmd: float, deadband: float, gain: float, vel: float) -> float:
    """Return one axis's steady twist for ``cmd``: deadband, gain, velocity limit."""
    target = 0.0 if abs(cmd) < deadband else cmd * gain
    return min(max(target, -vel), vel)


def _axis(u_prev: float, cmd: float, dt: float,
          consts: tuple[float, float, float, float, float, float]) -> float:
    """
    Return one axis's twist after ``dt`` s of command ``cmd`` from ``u_prev`` (the stages).

    Deadband, gain and velocity limit (``SimParams.steady_state``), the first-order lag
    towards that, the acceleration limit (the braking limit for a change towards zero),
    the velocity limit again. ``consts``: ``UnicycleSim._axes``' entry of the axis.
    """
    deadband, gain, vel, tau, accel, brake = consts
    target = _steady(cmd, deadband, gain, vel)
    u = u_prev - math.expm1(-dt / tau) * (target - u_prev) if tau > 0.0 else target
    lower = u_prev - (brake if u_prev > 0.0 else accel) * dt
    upper = u_prev + (brake if u_prev < 0.0 else accel) * dt
    u = min(max(u, lower), upper)
    return min(max(u, -vel), vel)


class UnicycleSim:
    """Exact unicycle under zero-order-hold commands, with limits, lag and odometry noise."""

    def __init__(self, params: SimParams | None = None,
                 initial_pose: ArrayLike = (0.0, 0.0, 0.0)) -> None:
        self._params = params if params is not None else SimParams()
        self._rng = np.random.default_rng(self._params.seed)
        # The stages' constants, made once (read-only): a step is called ten times a tick.
        p = self._params
        self._delays = tuple(float(d) for d in p.delays)
        # Per axis (v, w), in floats for _hold: (deadband, gain, |velocity| limit, lag time
        # constant, |acceleration| limit, |braking| limit).
        self._axes = tuple(
            (*stages, *(float(c) for c in consts)) for stages, consts in zip(
                p._steady_stages, zip(p.time_constants, p.accel_limits, p.decel_limits)))
        self.reset(initial_pose)

    @property
    def params(self) -> SimParams:
        """Return the actuator and sensor model."""
        return self._params

    @property
    def state(self) -> SimState:
        """Return the true state, without noise."""
        return self._state

    def reset(self, pose: ArrayLike = (0.0, 0.0, 0.0), t: float = 0.0) -> SimState:
        """Put the robot at rest at ``pose`` (yaw wrapped) at time ``t``; return the state."""
        p = np.array(pose, dtype=float).reshape(3)
        if not np.all(np.isfinite(p)):
            raise ValueError(f'pose: must be finite, got {p}')
        p[2] = wrap_angle(p[2])
        self._state = SimState(t=float(t), pose=p, twist=np.zeros(2))
        self._lag = self._state.twist             # the lag's state: the twist without noise
        self._pose = self._state.pose             # the pose a step moves (_hold, _moved)
        self._noise: FloatArray | None = None     # the last step's motion noise, if any
        self._sent = InFlight()                   # the commands sent, for the dead time
        return self._state

    def disturb(self, twist: ArrayLike) -> SimState:
        """Set the actual twist ``(v, w)`` now (a bump, a slip); return the state."""
        u = np.array(twist, dtype=float).reshape(2)
        if not np.all(np.isfinite(u)):
            raise ValueError(f'twist: must be finite, got {u}')
        self._state = SimState(t=self._state.t, pose=self._state.pose, twist=u)
        self._lag = self._state.twist
        return self._state

    def step(self, cmd: ArrayLike, dt: float) -> SimState:
        """
        Apply command ``(v, w)`` for ``dt`` seconds; return the new true state.

        Raises ``ValueError`` for a non-finite command or a ``dt`` that is not > 0 (the
        caller decides what a bad command means, e.g. stop).
        """
        u_cmd = np.array(cmd, dtype=float).reshape(2)
        dt = float(dt)
        if not np.all(np.isfinite(u_cmd)):
            raise ValueError(f'cmd: must be finite, got {u_cmd}')
        if not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f'dt: must be finite and > 0, got {dt!r}')
        t = self._state.t
        noise = self._motion_noise()
        delay_v, delay_w = self._delays
        self._pose = self._state.pose
        if delay_v == 0.0 and delay_w == 0.0:
            self._hold(u_cmd, dt, noise)
            return self._moved(t, dt)
        self._sent.add(t, float(u_cmd[0]), float(u_cmd[1]))
        if delay_v == delay_w:
            self._sent.prune(t, delay_v)
            pieces = self._sent.segments(t, t + dt, delay_v)
        else:
            self._sent.prune(t, max(delay_v, delay_w))
            pieces = merged_segments(self._sent.segments(t, t + dt, delay_v),
                                     self._sent.segments(t, t + dt, delay_w))
        for h, u in pieces:
            self._hold(np.array(u), h, noise)
        return self._moved(t, dt)

    def _moved(self, t: float, dt: float) -> SimState:
        """End a step: the clock at ``t + dt`` exactly, the reported twist with motion noise."""
        # The pieces' times add up to dt up to rounding: the clock moves by dt exactly.
        twist = self._lag
        if self._noise is not None and np.any(np.abs(twist) > MOVING):
            twist = twist + self._noise
        self._state = SimState(t=t + dt, pose=self._pose, twist=twist)
        return self._state

    def _motion_noise(self) -> FloatArray | None:
        """Draw this step's noise on the motion of (v, w); None where it is off."""
        std = self._params.motion_noise_std
        self._noise = None
        if any(std):
            self._noise = self._rng.normal(0.0, 1.0, 2) * np.asarray(std)
        return self._noise

    def _hold(self, u_cmd: FloatArray, dt: float, noise: FloatArray | None = None) -> None:
        """
        Apply the command in effect ``u_cmd`` for ``dt`` s (stages 1-3, lag, accel, step).

        Moves ``_pose`` and the lag's state ``_lag``; ``_moved`` makes the step's state of
        them. ``noise``: the step's motion noise, added to the twist the pose moves with
        while the robot moves; the twist kept (the lag's state) is without it. Per axis in
        floats (``_axis``): ten steps a tick, on two numbers each.
        """
        v, w = (_axis(float(u_prev), float(cmd), dt, consts)
                for u_prev, cmd, consts in zip(self._lag, u_cmd, self._axes))
        self._lag = np.array((v, w))
        if noise is not None and (abs(v) > MOVING or abs(w) > MOVING):
            v, w = v + float(noise[0]), w + float(noise[1])   # moves the pose, not kept
        x, y, yaw = exact_pose_step(*(float(c) for c in self._pose), v, w, dt)
        self._pose = np.array((x, y, wrap_angle(yaw)))

    def measure(self) -> SimState:
        """Return the state as odometry sees it: pose and twist plus gaussian noise."""
        p = self._params
        pose = np.array(self._state.pose, dtype=float)
        twist = np.array(self._state.twist, dtype=float)
        if any(p.pose_noise_std):
            pose = pose + self._rng.normal(0.0, 1.0, 3) * np.asarray(p.pose_noise_std)
            pose[2] = wrap_angle(pose[2])
        if any(p.twist_noise_std):
            twist = twist + self._rng.normal(0.0, 1.0, 2) * np.asarray(p.twist_noise_std)
        return SimState(t=self._state.t, pose=pose, twist=twist)
