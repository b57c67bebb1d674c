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
The controller's configuration: one frozen, self-validating dataclass.

The field names are the controller node's ROS parameter names (Nav2's names where Nav2 has
one). Every field has a default; construction validates every field and raises ``ValueError``
naming the field and the reason.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Any, Mapping


def _desc(text: str, unit: str = '', lo: float | None = None, hi: float | None = None) -> dict:
    return {'description': text, 'unit': unit, 'min': lo, 'max': hi}


@dataclass(frozen=True)
class MpcConfig:
    """Parameters of the linearized-MPC path follower (SI units, radians)."""

    horizon: int = field(default=20, metadata=_desc(
        'prediction horizon N (steps)', 'steps', 2, 500))
    controller_frequency: float = field(default=20.0, metadata=_desc(
        'control rate; the prediction step is 1 / controller_frequency', 'Hz', 0.5, 1000.0))
    desired_linear_vel: float = field(default=0.5, metadata=_desc(
        'cruise speed along the path (before curvature and goal slow-downs)', 'm/s', 0.0))
    min_linear_vel: float = field(default=0.0, metadata=_desc(
        'lower bound on v when allow_reversing is false', 'm/s'))
    max_linear_vel: float = field(default=1.0, metadata=_desc(
        'upper bound on |v|', 'm/s', 0.0))
    max_angular_vel: float = field(default=2.0, metadata=_desc(
        'upper bound on |w|', 'rad/s', 0.0))
    max_linear_accel: float = field(default=1.0, metadata=_desc(
        'bound on |dv/dt| between consecutive inputs (and against the last command)',
        'm/s^2', 0.0))
    max_angular_accel: float = field(default=4.0, metadata=_desc(
        'bound on |dw/dt| between consecutive inputs', 'rad/s^2', 0.0))
    max_lateral_accel: float = field(default=1.0, metadata=_desc(
        'reference speed is limited so that v^2 * curvature stays below this', 'm/s^2', 0.0))
    min_approach_linear_velocity: float = field(default=0.05, metadata=_desc(
        'floor of the reference speed used to advance the reference window near the goal '
        'and at cusps, and of |v| in the linearization (keeps it controllable)', 'm/s', 0.0))
    state_weights: tuple[float, float, float] = field(default=(10.0, 10.0, 1.0), metadata=_desc(
        'diagonal of Q: weights on x, y and heading error', ''))
    input_weights: tuple[float, float] = field(default=(0.1, 0.1), metadata=_desc(
        'diagonal of R: weights on v - v_ref and w - w_ref', ''))
    terminal_weight: float = field(default=5.0, metadata=_desc(
        'multiplier of Q on the last predicted state', '', 0.0))
    xy_goal_tolerance: float = field(default=0.05, metadata=_desc(
        'the goal is reached within this distance of the path end', 'm', 1e-3))
    allow_reversing: bool = field(default=False, metadata=_desc(
        'drive backwards along path sections that go backwards (cusps); v >= -max_linear_vel'))
    wheel_separation: float = field(default=0.3, metadata=_desc(
        'distance between the wheels, used by the wheel-speed limit', 'm', 0.0))
    max_wheel_speed: float = field(default=0.0, metadata=_desc(
        'limit |v| + |w| * wheel_separation / 2 (0 disables the limit)', 'm/s', 0.0))
    path_resolution: float = field(default=0.02, metadata=_desc(
        'arc-length spacing at which the path is resampled on set_path', 'm', 1e-4))
    max_fallback_steps: int = field(default=3, metadata=_desc(
        'after a failed solve, apply the previous plan shifted by one step at most this many '
        'consecutive times, then stop', 'steps', 0, 100))
    solver_max_iter: int = field(default=4000, metadata=_desc(
        'OSQP iteration limit per tick', '', 10, 100000))
    solver_eps: float = field(default=1e-4, metadata=_desc(
        'OSQP absolute and relative tolerance', '', 1e-9, 1e-1))

    # --- The goal heading (issue 9) ---
    yaw_goal_tolerance: float = field(default=0.25, metadata=_desc(
        'at the goal position the robot turns in place to within this of the goal heading '
        "(the path's last orientation; none when every pose has the identity orientation)",
        'rad', 1e-3, math.pi))
    # --- Never a silent stall (issue 16): the goal checker and the progress watch ---
    trans_stopped_velocity: float = field(default=0.02, metadata=_desc(
        "the goal counts as reached only while odometry's |v| is at most this (the robot has "
        'stopped; without a measured twist, the last command decides); the final turn to '
        'the goal heading starts below it', 'm/s', 1e-4, 1.0))
    rot_stopped_velocity: float = field(default=0.05, metadata=_desc(
        "the goal counts as reached only while odometry's |w| is at most this", 'rad/s',
        1e-4, 2.0))
    required_movement_radius: float = field(default=0.5, metadata=_desc(
        'progress watch: the robot must move this far within movement_time_allowance (near '
        'the goal: come nearer to it), or it re-approaches the goal or stops with status '
        'no_progress', 'm', 1e-3, 100.0))
    movement_time_allowance: float = field(default=10.0, metadata=_desc(
        'progress watch: the time allowed to move required_movement_radius (0: no watch)',
        's', 0.0, 3600.0))
    # --- Turning in place to the path first (issue 16 §2; RPP's names and defaults) ---
    use_rotate_to_heading: bool = field(default=True, metadata=_desc(
        'at the start of a path, turn in place to the heading the path is driven with when '
        'the heading error exceeds rotate_to_heading_min_angle, then follow it; with '
        'allow_reversing too, a section driven backwards is turned to with the back first '
        '(false: the MPC turns while it drives)'))
    rotate_to_heading_angular_vel: float = field(default=1.8, metadata=_desc(
        'the fastest turn in place to the path (also bounded by max_angular_vel and the '
        'wheel-speed limit)', 'rad/s', 1e-3, 100.0))
    rotate_to_heading_min_angle: float = field(default=0.785, metadata=_desc(
        'use_rotate_to_heading: the heading error to the path above which the robot turns '
        'in place first', 'rad', 0.0, math.pi))
    # --- A smooth start (issue 16 §2): no cutting to the path far above the path's speed ---
    reference_speed_ratio: float = field(default=0.0, metadata=_desc(
        "bound on |v| as a multiple of the fastest reference speed in the tick's window "
        '(at least min_approach_linear_velocity; never asking more than max_linear_accel to '
        'brake): a robot off the path does not race to it at max_linear_vel and arrive at '
        'the wrong heading (0: no bound)', '', 0.0, 100.0))
    path_approach_time: float = field(default=0.0, metadata=_desc(
        "off the path, each window's reference closes the robot's offset across it "
        'exponentially with this time constant, heading included, instead of at once (0: '
        'the reference is the path itself)', 's', 0.0, 100.0))
    # The drive train's dynamics (all 0: the controller as without them, bit for bit).
    input_delay: float = field(default=0.0, metadata=_desc(
        'dead time between a command and its effect on the robot: the controller predicts '
        'the state at the time its command takes effect and plans from there', 's', 0.0, 2.0))
    linear_time_constant: float = field(default=0.0, metadata=_desc(
        'first-order lag from the commanded to the actual v (0: none); when set, the '
        'prediction model carries the actual v as a state', 's', 0.0, 10.0))
    angular_time_constant: float = field(default=0.0, metadata=_desc(
        'first-order lag from the commanded to the actual w (0: none); when set, the '
        'prediction model carries the actual w as a state', 's', 0.0, 10.0))
    # --- The drive-train monitor (issue 16, section 3) ---
    apply_drive_train_estimate: bool = field(default=True, metadata=_desc(
        "put the drive-train monitor's identified dead time and lags "
        '(core.drivetrain_monitor, from the commands sent and the odometry twist) in place of '
        'input_delay and the time constants as the robot drives; false: the configured ones '
        'stay (the monitor still reports on /diagnostics)'))

    # --- Plan from what the base does (issue 16 section 2): the measured twist, braking, and
    # the drive train per axis (each at its off value: the controller as before, bit for bit).
    odom_twist_blend: float = field(default=0.5, metadata=_desc(
        "the filter gain of odometry's twist at the start of each plan: the start twist is the "
        'prediction + this * (measured - prediction) (0: the prediction alone, as without '
        'odometry; 1: the measurement alone); the lag states start from it, and without a lag '
        'the acceleration bounds do (a base that brakes slower than planned is seen at the '
        'next tick); 0.5 passes a third of the noise variance and halves a disturbance a tick',
        '', 0.0, 1.0))
    max_linear_decel: float = field(default=0.0, metadata=_desc(
        'bound on the braking rate of v (|v| shrinking), a positive magnitude (0: '
        'max_linear_accel)', 'm/s^2', 0.0))
    max_angular_decel: float = field(default=0.0, metadata=_desc(
        'bound on the braking rate of w (|w| shrinking), a positive magnitude (0: '
        'max_angular_accel)', 'rad/s^2', 0.0))
    linear_gain: float = field(default=1.0, metadata=_desc(
        "the base's actual over commanded v at steady state: the command sent is the planned "
        'v / linear_gain', '', 0.05, 20.0))
    angular_gain: float = field(default=1.0, metadata=_desc(
        "the base's actual over commanded w at steady state: the command sent is the planned "
        'w / angular_gain', '', 0.05, 20.0))
    linear_deadband: float = field(default=0.0, metadata=_desc(
        'commands |v| under it do not move the base: a planned command inside it is sent as '
        'the nearer of 0 and the edge (the prediction keeps what the base does)', 'm/s', 0.0,
        1.0))
    angular_deadband: float = field(default=0.0, metadata=_desc(
        'commands |w| under it do not turn the base: a planned command inside it is sent as '
        'the nearer of 0 and the edge', 'rad/s', 0.0, 2.0))
    linear_delay: float = field(default=-1.0, metadata=_desc(
        'dead time of v (s); < 0: input_delay', 's', None, 2.0))
    angular_delay: float = field(default=-1.0, metadata=_desc(
        'dead time of w (s); < 0: input_delay', 's', None, 2.0))

    def __post_init__(self) -> None:
        # Coerce sequences (ROS parameters arrive as lists) and ints given as floats.
        object.__setattr__(self, 'state_weights', _tuple(self, 'state_weights', 3))
        object.__setattr__(self, 'input_weights', _tuple(self, 'input_weights', 2))
        for name in ('max_linear_decel', 'max_angular_decel'):
            value = getattr(self, name)
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0.0:
                raise ValueError(
                    f'{name}: must be a positive magnitude (0: the acceleration), got {value!r}; '
                    "RPP's and velocity_smoother's files give decelerations as negative "
                    'numbers: drop the sign')
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if f.type == 'int':
                if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                        float(value) != int(value):
                    raise ValueError(f'{f.name}: must be an integer, got {value!r}')
                object.__setattr__(self, f.name, int(value))
            elif f.type == 'float':
                if isinstance(value, bool) or not isinstance(value, (int, float)):
                    raise ValueError(f'{f.name}: must be a number, got {value!r}')
                if not math.isfinite(value):
                    raise ValueError(f'{f.name}: must be finite, got {value!r}')
                object.__setattr__(self, f.name, float(value))
            elif f.type == 'bool' and not isinstance(value, bool):
                raise ValueError(f'{f.name}: must be true or false, got {value!r}')
            lo, hi = f.metadata.get('min'), f.metadata.get('max')
            if lo is not None and getattr(self, f.name) < lo:
                raise ValueError(f'{f.name}: must be >= {lo}, got {value!r}')
            if hi is not None and getattr(self, f.name) > hi:
                raise ValueError(f'{f.name}: must be <= {hi}, got {value!r}')
        positive = ('desired_linear_vel', 'max_linear_vel', 'max_angular_vel',
                    'max_linear_accel', 'max_angular_accel', 'max_lateral_accel',
                    'min_approach_linear_velocity')
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise ValueError(f'{name}: must be > 0, got {getattr(self, name)!r}')
        if self.min_linear_vel > self.max_linear_vel:
            raise ValueError(
                f'min_linear_vel: must be <= max_linear_vel ({self.max_linear_vel}), '
                f'got {self.min_linear_vel}')
        if self.min_linear_vel < -self.max_linear_vel:
            raise ValueError(
                f'min_linear_vel: must be >= -max_linear_vel ({-self.max_linear_vel}), '
                f'got {self.min_linear_vel}')
        if self.desired_linear_vel > self.max_linear_vel:
            raise ValueError(
                f'desired_linear_vel: must be <= max_linear_vel ({self.max_linear_vel}), '
                f'got {self.desired_linear_vel}')
        if not self.allow_reversing and self.desired_linear_vel < self.min_linear_vel:
            raise ValueError(
                f'desired_linear_vel: must be >= min_linear_vel ({self.min_linear_vel}), '
                f'got {self.desired_linear_vel}')
        if self.min_approach_linear_velocity > self.max_linear_vel:
            raise ValueError(
                'min_approach_linear_velocity: must be <= max_linear_vel '
                f'({self.max_linear_vel}), got {self.min_approach_linear_velocity}')
        if any(w < 0.0 for w in self.state_weights):
            raise ValueError(f'state_weights: must all be >= 0, got {self.state_weights}')
        if self.state_weights[0] + self.state_weights[1] <= 0.0:
            raise ValueError('state_weights: the x and y weights must not both be 0')
        if any(w <= 0.0 for w in self.input_weights):
            raise ValueError(f'input_weights: must all be > 0, got {self.input_weights}')
        if 0.0 < self.reference_speed_ratio < 1.0:
            raise ValueError('reference_speed_ratio: must be 0 (no bound) or >= 1, got '
                             f'{self.reference_speed_ratio!r}')
        if self.max_wheel_speed > 0.0 and self.wheel_separation <= 0.0:
            raise ValueError('wheel_separation: must be > 0 when max_wheel_speed is set')

    @property
    def dt(self) -> float:
        """Prediction step (s): one controller period."""
        return 1.0 / self.controller_frequency

    @property
    def input_steps(self) -> tuple[float, float]:
        """Return the largest change of (v, w) in one step: the accelerations times dt."""
        return (self.max_linear_accel * self.dt, self.max_angular_accel * self.dt)

    @property
    def decel_steps(self) -> tuple[float, float]:
        """Return the largest braking change of (v, w) in one step: the decelerations times dt."""
        return (self.linear_decel * self.dt, self.angular_decel * self.dt)

    @property
    def linear_decel(self) -> float:
        """Return the braking bound of v in force (m/s^2): max_linear_decel, 0: the accel."""
        return self.max_linear_decel or self.max_linear_accel

    @property
    def angular_decel(self) -> float:
        """Return the braking bound of w in force (rad/s^2): max_angular_decel, 0: the accel."""
        return self.max_angular_decel or self.max_angular_accel

    @property
    def asymmetric_rates(self) -> bool:
        """Whether braking is bounded otherwise than speeding up on either axis."""
        return (self.linear_decel != self.max_linear_accel or
                self.angular_decel != self.max_angular_accel)

    @property
    def delays(self) -> tuple[float, float]:
        """Return the dead times (s) of v and w: linear_delay, angular_delay (< 0: input_delay)."""
        d = self.input_delay
        return (d if self.linear_delay < 0.0 else self.linear_delay,
                d if self.angular_delay < 0.0 else self.angular_delay)

    @property
    def plan_delay(self) -> float:
        """Return the dead time the plan starts after (s): the longer of the two axes'."""
        return max(self.delays)

    @property
    def gains(self) -> tuple[float, float]:
        """Return the base's steady-state gains of v and w (actual over commanded)."""
        return (self.linear_gain, self.angular_gain)

    @property
    def deadbands(self) -> tuple[float, float]:
        """Return the deadbands of v and w (m/s, rad/s): commands under them do not move."""
        return (self.linear_deadband, self.angular_deadband)

    @property
    def shapes_commands(self) -> bool:
        """Whether a gain or a deadband is set: the command sent differs from the plan."""
        return (self.linear_gain != 1.0 or self.angular_gain != 1.0 or
                self.linear_deadband > 0.0 or self.angular_deadband > 0.0)

    @property
    def time_constants(self) -> tuple[float, float]:
        """Return the first-order lags (s) of the actual v and w behind the commanded."""
        return (self.linear_time_constant, self.angular_time_constant)

    @property
    def lag_states(self) -> bool:
        """Whether the prediction model carries the actual (v, w) as states (a lag is set)."""
        return self.linear_time_constant > 0.0 or self.angular_time_constant > 0.0

    @property
    def v_lower(self) -> float:
        """Lower bound on v actually used by the QP."""
        return -self.max_linear_vel if self.allow_reversing else self.min_linear_vel

    def replace(self, **changes: Any) -> 'MpcConfig':
        """Return a validated copy with ``changes`` applied (this one is unchanged)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f'{sorted(unknown)[0]}: not an MpcConfig field')
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'MpcConfig':
        """Build from a mapping of field names (unknown keys raise ``ValueError``)."""
        return cls().replace(**dict(values))

    def as_dict(self) -> dict[str, Any]:
        """Field values by name (tuples stay tuples)."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    @staticmethod
    def describe() -> list[dict[str, Any]]:
        """Per field: name, default, type name, description, unit, min and max (for docs/ROS)."""
        out = []
        for f in dataclasses.fields(MpcConfig):
            out.append({'name': f.name, 'default': f.default, 'type': f.type, **f.metadata})
        return out


def _tuple(cfg: MpcConfig, name: str, n: int) -> tuple:
    value = getattr(cfg, name)
    try:
        items = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f'{name}: must be a sequence of {n} numbers, got {value!r}') from None
    if len(items) != n:
        raise ValueError(f'{name}: must have {n} values, got {len(items)}')
    if not all(math.isfinite(v) for v in items):
        raise ValueError(f'{name}: must be finite, got {items}')
    return items


# The values of the parameters added since 0.3.0 that give back 0.3.0's controller, bit for
# bit on the scenarios of ``core.scenarios`` (test/test_core_golden.py against
# test/data/golden_commands.npz, recorded before them); ``MpcConfig(**LEGACY_0_3)`` or
# ``cfg.replace(**LEGACY_0_3)``. The other new parameters are off by default already
# (max_*_decel 0, gains 1, deadbands 0, per-axis delays -1, reference_speed_ratio 0,
# path_approach_time 0); they are listed too, so that a scenario setting them is put back.
LEGACY_0_3: Mapping[str, Any] = {
    'use_rotate_to_heading': False, 'apply_drive_train_estimate': False,
    'odom_twist_blend': 0.0, 'max_linear_decel': 0.0, 'max_angular_decel': 0.0,
    'linear_gain': 1.0, 'angular_gain': 1.0, 'linear_deadband': 0.0, 'angular_deadband': 0.0,
    'linear_delay': -1.0, 'angular_delay': -1.0, 'reference_speed_ratio': 0.0,
    'path_approach_time': 0.0}
