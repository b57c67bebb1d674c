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
The controller node's drive-train monitor: fed each tick, on /diagnostics, warned in the log.

``core.drivetrain_monitor.MonitoredDriveTrain`` takes each published command with the latest
odometry twist (at its stamp where that is within ``STAMP_TRUST`` of its reception, else at its
reception: the node clock of the commands), and applies its estimate to the follower where
``apply_drive_train_estimate`` is true, on top of the node's configuration with the speed
limit in it (``applied``: the node's tick sets the follower's configuration from the same two,
so neither undoes the other). ``values`` gives the diagnostics; a difference from the
configured drive train is warned at most every ``WARN_PERIOD``.
"""

from __future__ import annotations

import math
import time
from typing import Any

from mpc_follower.core import MpcConfig, PathFollower
from mpc_follower.core.drivetrain_monitor import (DriveTrainEstimate, mismatches,
                                                  MonitoredDriveTrain)
from mpc_follower.nodes.controller_inputs import Odom

WARN_PERIOD = 10.0    # s (monotonic): the mismatch warning at most this often
STAMP_TRUST = 0.5     # s: an odometry stamp further off its reception time is not used


class DriveTrainWatch:
    """The monitor of one controller node: ``step`` a tick, ``values`` for the diagnostics."""

    def __init__(self, cfg: MpcConfig, logger: Any) -> None:
        """Watch for the configured ``cfg``; warn on ``logger``."""
        self._monitored = MonitoredDriveTrain(cfg)
        self._log = logger
        self._warned = -math.inf
        self._last_odom: Odom | None = None
        self.estimate = DriveTrainEstimate()
        self.mismatch: list[str] = []

    def configure(self, cfg: MpcConfig) -> None:
        """Take a new configuration (a parameter update)."""
        self._monitored.configure(cfg)

    def applied(self, base: MpcConfig, current: MpcConfig) -> MpcConfig:
        """Return the configuration for the follower: ``base`` with the estimate, if applied."""
        return self._monitored.applied(base, current)

    def step(self, follower: PathFollower, t: float, v: float, w: float,
             odom: Odom | None, base: MpcConfig | None = None) -> None:
        """
        Take the command (v, w) published at ``t`` (s, node clock) and the latest odometry.

        ``base``: the configuration the estimate is put in (the node's, with the speed limit
        in it; default the configured one).
        """
        twist = stamp = None
        if odom is not None and odom is not self._last_odom:
            self._last_odom = odom
            received = odom.received.nanoseconds * 1e-9
            stamp = received
            if odom.stamp_ns is not None and abs(odom.stamp_ns * 1e-9 - received) <= STAMP_TRUST:
                stamp = odom.stamp_ns * 1e-9
            twist = odom.twist
        cfg = self._monitored.cfg
        self.estimate = self._monitored.step(follower, t, (v, w), twist, stamp, base)
        self.mismatch = mismatches(self.estimate, cfg)
        now = time.monotonic()
        if self.mismatch and now - self._warned >= WARN_PERIOD:
            self._warned = now
            applied = follower.config
            what = (f'applied: dead times {applied.delays[0]:g} / {applied.delays[1]:g} s, '
                    f'time constants {applied.linear_time_constant:g} / '
                    f'{applied.angular_time_constant:g} s'
                    if cfg.apply_drive_train_estimate else
                    'not applied (apply_drive_train_estimate is false)')
            joined = '; '.join(self.mismatch)
            self._log.warning(f'the drive train is not the configured one: {joined} ({what})')

    def values(self, follower: PathFollower) -> dict[str, Any]:
        """Return the diagnostics: the estimates per axis, the mismatches, what is applied."""
        out: dict[str, Any] = {}
        for name, axis in zip(('linear', 'angular'), self.estimate.axes):
            out[f'{name}_delay_estimate'] = axis.delay
            out[f'{name}_time_constant_estimate'] = axis.time_constant
            out[f'{name}_gain_estimate'] = axis.gain
            out[f'{name}_drive_train_identified'] = axis.identified
        applied = follower.config
        out['drive_train_distance'] = self.estimate.distance
        out['drive_train_mismatch'] = '; '.join(self.mismatch)
        for k, name in enumerate(('linear', 'angular')):
            out[f'{name}_delay_applied'] = applied.delays[k]
            out[f'{name}_time_constant_applied'] = applied.time_constants[k]
        return out
