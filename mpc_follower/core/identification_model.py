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
The per-axis drive-train model that ``core.identification`` fits, simulated on a grid.

Per axis (linear v, angular w)::

    measured(t) = accel_limit( lag_tau( gain * deadband_b( cmd(t - delay) ) ) )

``cmd`` is held between messages (zero-order hold; a command older than ``cmd_timeout``
counts as zero, as a base with a command timeout stops; zero before the first command).
``deadband_b`` cuts a command with ``|cmd| < b`` to zero and passes the others unchanged (no
shift), as the plant of Nav2's Regulated Pure Pursuit latency benchmark. ``lag_tau`` is a
first-order lag (``tau = 0``: none), started from the measured twist at the first sample.
``accel_limit`` (optional) bounds the change of the lagged twist: by ``accel`` while ``|v|``
grows, by ``decel`` while it shrinks; after the lag, as ``core.sim`` applies
``max_linear_accel``.

The model is simulated on a uniform grid of step ``h``, the delayed command held over each
step at its value mid-step (``tau = 0``, no limit: the delayed command itself at the
odometry times), and interpolated to the odometry times. Without a limit the response is
linear in the gain: ``basis`` returns its two parts, and ``fit`` the least-squares gain in
closed form, so that the search runs over dead time, time constant and deadband only.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import lfilter

FloatArray = NDArray[np.float64]


def held_command(cmd_t: ArrayLike, cmd: ArrayLike, t: ArrayLike,
                 cmd_timeout: float = 0.0) -> FloatArray:
    """
    Return the zero-order-held command ``cmd`` (C,) sent at ``cmd_t`` (C,) at times ``t``.

    Zero before the first command and, with ``cmd_timeout`` > 0, once the last command is
    older than that.
    """
    cmd_t = np.asarray(cmd_t, dtype=float)
    cmd = np.asarray(cmd, dtype=float)
    t = np.asarray(t, dtype=float)
    index = np.searchsorted(cmd_t, t, side='right') - 1
    held = np.where(index >= 0, cmd[np.clip(index, 0, None)], 0.0) if cmd.size else \
        np.zeros_like(t)
    if cmd_timeout > 0.0 and cmd.size:
        age = t - cmd_t[np.clip(index, 0, None)]
        held = np.where(age > cmd_timeout, 0.0, held)
    return held


def deadband(u: ArrayLike, width: float) -> FloatArray:
    """Return ``u`` with every value of ``|u| < width`` set to zero (the others unchanged)."""
    u = np.asarray(u, dtype=float)
    return np.where(np.abs(u) < width, 0.0, u) if width > 0.0 else u


def lag_response(u: ArrayLike, h: float, tau: float, y0: float) -> FloatArray:
    """
    Return the first-order lag (time constant ``tau`` s) of ``u`` held over steps of ``h`` s.

    ``y[0] = y0``, ``y[k+1] = a y[k] + (1 - a) u[k]`` with ``a = exp(-h / tau)`` (exact for
    ``u`` constant over each step); ``tau = 0`` gives ``y[k+1] = u[k]``.
    """
    u = np.asarray(u, dtype=float)
    y = np.empty(u.size + 1)
    y[0] = y0
    if tau <= 0.0:
        y[1:] = u
        return y[:-1]
    a = math.exp(-h / tau)
    y[1:], _ = lfilter([1.0 - a], [1.0, -a], u, zi=[a * y0])
    return y[:-1]


def limited_lag_response(u: ArrayLike, h: float, tau: float, y0: float, accel: float,
                         decel: float) -> tuple[FloatArray, float, float]:
    """
    Return the lag of ``u`` (as ``lag_response``) with its change per step limited.

    Each step the lag's change is clipped to ``accel * h`` where it moves away from zero
    (or from zero) and to ``decel * h`` where it moves towards zero (``inf``: no limit).
    Also returns how long (s) each limit acted. Between saturations the response is the
    linear lag (``lfilter``); only the saturated steps are stepped one by one.
    """
    u = np.asarray(u, dtype=float)
    n = u.size
    a = math.exp(-h / tau) if tau > 0.0 else 0.0
    up, down = accel * h, decel * h
    out = np.empty(n)
    y = float(y0)
    k = 0
    up_steps = down_steps = 0
    while k < n:
        free = lag_response(u[k:], h, tau, y)
        change = np.append(free[1:], a * free[-1] + (1.0 - a) * u[-1]) - free
        limit = np.where(change * free >= 0.0, up, down)
        over = np.flatnonzero(np.abs(change) > limit)
        if not over.size:
            out[k:] = free
            break
        j = int(over[0])
        out[k:k + j + 1] = free[:j + 1]
        y, k = float(free[j]), k + j
        first = True
        while k < n:      # saturated: step by step until the lag's change fits the limit
            dy = (1.0 - a) * (float(u[k]) - y)
            growing = dy * y >= 0.0
            bound = up if growing else down
            if abs(dy) <= bound and not first:
                break
            first = False
            out[k] = y
            if abs(dy) > bound:
                dy = math.copysign(bound, dy)
                if growing:
                    up_steps += 1
                else:
                    down_steps += 1
            y += dy
            k += 1
    return out, up_steps * h, down_steps * h


class AxisProblem:
    """One axis' commands and measured twist, and the model's output-error cost on them."""

    def __init__(self, cmd_t: FloatArray, cmd: FloatArray, t: FloatArray, y: FloatArray,
                 h: float, cmd_timeout: float) -> None:
        self.cmd_t, self.cmd, self.t, self.y = cmd_t, cmd, t, y
        self.h = h
        self.cmd_timeout = cmd_timeout
        self.grid = t[0] + h * np.arange(int(math.ceil((t[-1] - t[0]) / h)) + 2)
        self.y0 = float(y[0])
        self._decay: dict[float, FloatArray] = {}

    def held_mid(self, delay: float) -> FloatArray:
        """Return the delayed command mid-step of each grid step."""
        return held_command(self.cmd_t, self.cmd, self.grid + self.h / 2.0 - delay,
                            self.cmd_timeout)

    def held_at_samples(self, delay: float) -> FloatArray:
        """Return the delayed command at the odometry times."""
        return held_command(self.cmd_t, self.cmd, self.t - delay, self.cmd_timeout)

    def levels(self) -> FloatArray:
        """Return the distinct nonzero command magnitudes, sorted."""
        magnitudes = np.abs(self.cmd[np.isfinite(self.cmd)])
        return np.unique(np.round(magnitudes[magnitudes > 0.0], 9))

    def basis(self, delay: float, tau: float, width: float,
              u_mid: Optional[FloatArray] = None) -> tuple[FloatArray, FloatArray]:
        """
        Return ``(L, D)``: the model at the odometry times is ``D + gain * L``.

        ``L`` is the response of unit gain from rest, ``D`` the decay of the first sample's
        twist (zero without a lag). ``u_mid``: ``held_mid(delay)``, if known.
        """
        if tau <= 0.0:
            return deadband(self.held_at_samples(delay), width), np.zeros_like(self.t)
        u = deadband(self.held_mid(delay) if u_mid is None else u_mid, width)
        a = math.exp(-self.h / tau)
        lagged = np.empty(u.size)
        lagged[0] = 0.0
        lagged[1:] = lfilter([1.0 - a], [1.0, -a], u[:-1])
        decay = self._decay.get(tau)
        if decay is None:
            decay = self._decay.setdefault(tau, self.y0 * np.exp(-(self.t - self.grid[0]) / tau))
        return np.interp(self.t, self.grid, lagged), decay

    def fit(self, delay: float, tau: float, width: float,
            u_mid: Optional[FloatArray] = None) -> tuple[float, float]:
        """Return ``(cost, gain)``: the least sum of squared errors over the gain."""
        response, decay = self.basis(delay, tau, width, u_mid)
        r = self.y - decay
        norm = float(response @ response)
        gain = float(response @ r) / norm if norm > 0.0 else 0.0
        e = r - gain * response
        return float(e @ e), gain

    def cost(self, delay: float, tau: float, width: float) -> float:
        """Return the least sum of squared errors over the gain."""
        return self.fit(delay, tau, width)[0]

    def costs(self, delays: FloatArray, taus: FloatArray, width: float) -> FloatArray:
        """
        Return the cost on the grid ``delays`` x ``taus`` (as ``cost`` at each point).

        Delays evenly spaced by a whole number of grid steps (as ``identify`` searches)
        delay one held command by whole steps: per tau, one lag of the command held over
        the longest span serves every delay whose command is still zero before its start
        (the lag of zeros is exactly zero, so its slice is that delay's lag from rest).
        The other points are simulated one by one.
        """
        delays = np.asarray(delays, dtype=float)
        out = np.full((delays.size, taus.size), np.nan)
        fast = self._shifted_costs(delays, taus, width, out)
        for k, d in enumerate(delays):
            if fast[k] and np.all(taus > 0.0):
                continue
            u_mid = self.held_mid(d)
            for j, tau in enumerate(taus):
                if not (fast[k] and tau > 0.0):
                    out[k, j] = self.fit(d, tau, width, u_mid)[0]
        return out

    def _shifted_costs(self, delays: FloatArray, taus: FloatArray, width: float,
                       out: FloatArray) -> NDArray[np.bool_]:
        """Fill ``out`` where the shifted lag applies (taus > 0); return those delays."""
        fast = np.zeros(delays.size, dtype=bool)
        if delays.size < 2:
            return fast
        step = float(delays[1] - delays[0]) / self.h
        shift = int(round(step))
        spacing = np.diff(delays)
        if shift < 1 or not np.allclose(spacing, shift * self.h, rtol=0.0, atol=1e-9 * self.h):
            return fast
        size = self.grid.size
        starts = shift * (delays.size - 1 - np.arange(delays.size))
        longest = self.grid[0] + self.h / 2.0 - float(delays[-1]) + \
            self.h * np.arange(size + starts[0])
        u = deadband(held_command(self.cmd_t, self.cmd, longest, self.cmd_timeout), width)
        moving = np.flatnonzero(u)
        first = int(moving[0]) if moving.size else u.size
        fast = starts <= first
        rows = np.flatnonzero(fast)
        if not rows.size:
            return fast
        # np.interp's arithmetic at the odometry times, on every delay's slice at once.
        j = np.clip(np.searchsorted(self.grid, self.t, side='right') - 1, 0, size - 2)
        dx = self.t - self.grid[j]
        span = self.grid[j + 1] - self.grid[j]
        index = starts[rows][:, None] + j[None, :]
        for c, tau in enumerate(taus):
            if tau <= 0.0:
                continue
            a = math.exp(-self.h / tau)
            lagged = np.empty(u.size)
            lagged[0] = 0.0
            lagged[1:] = lfilter([1.0 - a], [1.0, -a], u[:-1])
            low, high = lagged[index], lagged[index + 1]
            responses = (high - low) / span * dx + low
            decay = self._decay.get(tau)
            if decay is None:
                decay = self._decay.setdefault(
                    tau, self.y0 * np.exp(-(self.t - self.grid[0]) / tau))
            r = self.y - decay
            for row, response in zip(rows, responses):
                norm = float(response @ response)
                gain = float(response @ r) / norm if norm > 0.0 else 0.0
                e = r - gain * response
                out[row, c] = float(e @ e)
        return fast

    def predict(self, delay: float, tau: float, gain: float, width: float) -> FloatArray:
        """Return the model's twist at the odometry times, without acceleration limit."""
        response, decay = self.basis(delay, tau, width)
        return decay + gain * response

    def predict_grid(self, delay: float, tau: float, gain: float, width: float) -> FloatArray:
        """Return the model's twist on the grid, without acceleration limit."""
        u = gain * deadband(self.held_mid(delay), width)
        return lag_response(u, self.h, tau, self.y0)

    def predict_limited(self, delay: float, tau: float, gain: float, width: float,
                        accel: float, decel: float) -> tuple[FloatArray, float, float]:
        """Return the limited model's twist at the odometry times, and how long each acted."""
        u = gain * deadband(self.held_mid(delay), width)
        grid, up, down = limited_lag_response(u, self.h, tau, self.y0, accel, decel)
        return np.interp(self.t, self.grid, grid), up, down
