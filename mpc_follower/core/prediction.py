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
The robot's state when a command takes effect: the pose driven through the commands in flight.

With a dead time (``input_delay``, or per axis ``linear_delay`` / ``angular_delay``: the plan
starts after the longer, ``cfg.plan_delay``), a drive-train lag (``cfg.lag_states``) or an
odometry stamp before the tick, the follower plans from the state predicted at ``now +
plan_delay``: the measured pose (and actual twist) at its stamp, driven through every command
sent since (``drivetrain.predict``; the axis of the shorter dead time holds its last command
beyond it). ``StatePredictor`` keeps those commands, as the motion they produce (after the
deadband and the gain), and the last estimate of the actual twist between ticks.

The actual twist at the stamp is a filter of measurement and prediction: the prediction (the
last estimate driven through the commands since) plus ``odom_twist_blend`` times the
measured twist's difference from it, per axis where the measurement is finite (1: the
measurement outright; 0: the prediction alone). ``twist_correction`` gives the same
correction without a lag, for the acceleration bounds' start.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.config import MpcConfig
from mpc_follower.core.drivetrain import InFlight, predict

FloatArray = NDArray[np.float64]


def _empty() -> FloatArray:
    return np.zeros((0, 3))


class StatePredictor:
    """The commands in flight and the actual twist's estimate, and the prediction from them."""

    def __init__(self) -> None:
        """Start with no command in flight and no estimate."""
        self.in_flight = InFlight()
        self._twist_estimate: tuple[float, FloatArray] | None = None   # (time, actual twist)

    def commanded(self, t: float, v: float, w: float) -> None:
        """Record that (v, w) was sent at ``t`` (s); one at the same ``t`` replaces it."""
        self.in_flight.add(t, v, w)

    def predict(self, cfg: MpcConfig, pose: FloatArray, twist: ArrayLike | None,
                t_pose: float, t_now: float) -> tuple[FloatArray, FloatArray]:
        """
        Return the state when this tick's command takes effect, and the poses on the way.

        The robot's pose (and, with a lag, its actual twist) at ``t_pose`` is driven through
        the commands in flight to ``t_now + input_delay``: a (3,) pose, or with lag states
        (5,) [pose, actual v, w]; the poses at the end of each integration step (K, 3).
        """
        delays, taus = cfg.delays, cfg.time_constants
        delay = max(delays)
        flight = self.in_flight
        estimate = self._twist_estimate
        flight.prune(t_pose if estimate is None else min(t_pose, estimate[0]), delay)
        actual = self._actual_twist(cfg, twist, t_pose) if cfg.lag_states else np.zeros(2)
        segments = flight.axis_segments(t_pose, t_now + delay, delays)
        if not segments:                        # the pose is of now and no dead time: as is
            x, actual_end, poses = pose, actual, _empty()
        else:
            x, actual_end, poses = predict(pose, actual, segments, taus, cfg.dt)
            if not all(map(math.isfinite, x.tolist() + actual_end.tolist())):   # np.all: 8 us
                x, actual_end, poses = pose, actual, _empty()
        if not cfg.lag_states:
            return x, poses
        return np.concatenate([x, actual_end]), poses

    def _actual_twist(self, cfg: MpcConfig, twist: ArrayLike | None,
                      t_pose: float) -> FloatArray:
        """
        Return the actual (v, w) at ``t_pose``: measured where finite, else predicted.

        The prediction runs the lag from the last estimate through the commands sent (no
        estimate yet: the command in effect then, zero if none); the result is the next
        estimate.
        """
        measured = np.full(2, np.nan)
        if twist is not None:
            try:
                measured = np.asarray(twist, dtype=float).reshape(2)
            except (TypeError, ValueError):
                pass
        mv, mw = measured.tolist()
        blend = cfg.odom_twist_blend
        if blend == 1.0 and math.isfinite(mv) and math.isfinite(mw):
            # Measured in full and trusted outright: no prediction needed.
            actual = np.array([mv, mw])
            self._twist_estimate = (t_pose, actual)
            return actual
        delays, taus = cfg.delays, cfg.time_constants
        estimate = self._twist_estimate
        if estimate is None:
            guess = np.array(self.in_flight.axis_effective(t_pose, delays), dtype=float)
        elif estimate[0] < t_pose:
            segments = self.in_flight.axis_segments(estimate[0], t_pose, delays)
            guess = predict(np.zeros(3), estimate[1], segments, taus, cfg.dt)[1]
        else:
            guess = estimate[1]
        finite = np.isfinite(measured)
        actual = np.where(finite, guess + blend * (np.where(finite, measured, 0.0) - guess),
                          guess)
        self._twist_estimate = (t_pose, actual)
        return actual

    def twist_correction(self, cfg: MpcConfig, twist: ArrayLike | None,
                         t_pose: float) -> FloatArray | None:
        """
        Return ``odom_twist_blend`` times (measured - the command in effect at ``t_pose``).

        Without a lag, the base's twist is the command in effect (after the dead time): a
        measured twist that differs from it (a base braking slower than planned, a smoother
        or a collision monitor in between) moves the acceleration bounds' start by this. None
        where nothing is measured (or the blend is 0); 0 per axis where not finite.
        """
        if twist is None or cfg.odom_twist_blend == 0.0:
            return None
        try:
            measured = np.asarray(twist, dtype=float).reshape(2)
        except (TypeError, ValueError):
            return None
        finite = np.isfinite(measured)
        if not finite.any():
            return None
        effective = np.array(self.in_flight.axis_effective(t_pose, cfg.delays))
        return np.where(finite, cfg.odom_twist_blend * (np.where(finite, measured, 0.0)
                                                        - effective), 0.0)
