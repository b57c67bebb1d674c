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

With a dead time (``input_delay``), a drive-train lag (``cfg.lag_states``) or an odometry
stamp before the tick, the follower plans from the state predicted at ``now + input_delay``:
the measured pose (and actual twist) at its stamp, driven through every command sent since
(``drivetrain.predict``). ``StatePredictor`` keeps those commands and the last estimate of
the actual twist between ticks.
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
        delay, taus = cfg.input_delay, cfg.time_constants
        flight = self.in_flight
        estimate = self._twist_estimate
        flight.prune(t_pose if estimate is None else min(t_pose, estimate[0]), delay)
        actual = self._actual_twist(cfg, twist, t_pose) if cfg.lag_states else np.zeros(2)
        segments = flight.segments(t_pose, t_now + delay, delay)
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
        if math.isfinite(mv) and math.isfinite(mw):
            # Measured in full: no prediction needed (the usual tick with odometry's twist).
            actual = np.array([mv, mw])
            self._twist_estimate = (t_pose, actual)
            return actual
        delay, taus = cfg.input_delay, cfg.time_constants
        estimate = self._twist_estimate
        if estimate is None:
            guess = np.array(self.in_flight.effective(t_pose, delay), dtype=float)
        elif estimate[0] < t_pose:
            segments = self.in_flight.segments(estimate[0], t_pose, delay)
            guess = predict(np.zeros(3), estimate[1], segments, taus, cfg.dt)[1]
        else:
            guess = estimate[1]
        actual = np.where(np.isfinite(measured), measured, guess)
        self._twist_estimate = (t_pose, actual)
        return actual
