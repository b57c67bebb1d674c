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
The drive train between a command and the wheels: a dead time, then a first-order lag.

A command (v, w) sent at t takes effect at t + ``input_delay`` (or per axis: v after
``linear_delay``, w after ``angular_delay``, ``InFlight.axis_segments``); from then on the actual
twist follows it with a first-order lag per axis, time constant tau (0: none, the actual
twist is the command). Over a step of h s with the effective command u held, the lag is
exact: actual' = a actual + (1 - a) u, a = exp(-h / tau); the pose moves with the mean
actual twist over the step, c u + (1 - c) actual, c = 1 - tau (1 - a) / h, held through
``model.exact_step`` (exact in the distance and the heading turned; in the position, to
second order in the change of the twist within the step). With tau = 0, a = 0 and c = 1:
the pose moves with the command itself, as without a lag.

The controller (``mpc``, ``follower``) and the simulated plant (``sim``) share this model.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


FloatArray = NDArray[np.float64]

# The most commands kept in flight (a tick's worth each; far beyond any dead time).
MAX_IN_FLIGHT = 512


def lag_factors(time_constants: ArrayLike, dt: float) -> tuple[FloatArray, FloatArray]:
    """
    Return the first-order lag's factors over a step of ``dt`` s, per axis.

    Parameters
    ----------
    time_constants : array_like, shape (2,)
        tau of v and of w (s); 0: no lag.
    dt : float
        Step (s), > 0.

    Returns
    -------
    a, c : ndarray, shape (2,)
        ``a`` = exp(-dt / tau), the actual twist's share of itself after the step (0 for
        tau = 0); ``c`` = 1 - tau (1 - a) / dt, the command's share of the mean actual twist
        over the step (1 for tau = 0).

    """
    tau = np.asarray(time_constants, dtype=float)
    a = np.zeros(tau.shape)
    c = np.ones(tau.shape)
    lag = tau > 0.0
    decay = -np.expm1(-dt / tau[lag])                 # 1 - a, accurate for dt << tau
    a[lag] = 1.0 - decay
    c[lag] = 1.0 - tau[lag] * decay / dt
    return a, c


def lag_step(actual: ArrayLike, command: ArrayLike, dt: float, time_constants: ArrayLike
             ) -> tuple[FloatArray, FloatArray]:
    """
    Return the actual twist after ``dt`` s of ``command`` and its mean over the step.

    ``actual``, ``command``: (v, w) in m/s, rad/s; ``time_constants``: (tau_v, tau_w) in s.
    Returns (after, mean), each (2,); with tau = 0 both are the command itself.
    """
    a, c = lag_factors(time_constants, dt)
    actual = np.asarray(actual, dtype=float)
    command = np.asarray(command, dtype=float)
    after = a * actual + (1.0 - a) * command
    mean = command + (1.0 - c) * (actual - command)
    return after, mean


class InFlight:
    """
    The commands sent, with their send times: which one is in effect when, after a dead time.

    A command sent at t is in effect from t + delay until the next one's t' + delay; before
    the first command known, the command in effect is zero (a robot told nothing stands).
    Times are seconds on any one clock (the caller's).
    """

    def __init__(self) -> None:
        """Start with no command sent."""
        self._t: list[float] = []
        self._u: list[tuple[float, float]] = []

    def __len__(self) -> int:
        """Return the number of commands held."""
        return len(self._t)

    def clear(self) -> None:
        """Forget every command."""
        self._t.clear()
        self._u.clear()

    def add(self, t: float, v: float, w: float) -> None:
        """
        Record that (v, w) was sent at ``t`` (s); replaces a command sent at the same time.

        A time before the latest one (a clock that went back) drops the later commands.
        """
        times = self._t
        if times and t <= times[-1]:
            i = bisect.bisect_left(times, t)
            del times[i:], self._u[i:]
        times.append(t)
        self._u.append((v, w))
        if len(times) > MAX_IN_FLIGHT:
            del times[0], self._u[0]

    def prune(self, t: float, delay: float) -> None:
        """Forget the commands whose effect ended before ``t`` (s)."""
        times = self._t
        i = bisect.bisect_right(times, t - delay) - 1        # the one in effect at t
        if i > 0:
            del times[:i], self._u[:i]

    def effective(self, t: float, delay: float) -> tuple[float, float]:
        """Return the command in effect at ``t`` (s): the last sent by t - delay, or zero."""
        i = bisect.bisect_right(self._t, t - delay) - 1
        return self._u[i] if i >= 0 else (0.0, 0.0)

    def segments(self, t0: float, t1: float, delay: float
                 ) -> list[tuple[float, tuple[float, float]]]:
        """
        Return the commands in effect over [t0, t1] (s): (duration, (v, w)) in time order.

        Empty when t1 <= t0; the durations add up to t1 - t0.
        """
        if not t1 > t0:
            return []
        times = self._t
        i = bisect.bisect_right(times, t0 - delay) - 1
        out: list[tuple[float, tuple[float, float]]] = []
        start, u = t0, (self._u[i] if i >= 0 else (0.0, 0.0))
        for j in range(i + 1, len(times)):
            switch = times[j] + delay
            if switch >= t1:
                break
            if switch > start:
                out.append((switch - start, u))
                start = switch
            u = self._u[j]
        out.append((t1 - start, u))
        return out

    def axis_segments(self, t0: float, t1: float, delays: tuple[float, float]
                      ) -> list[tuple[float, tuple[float, float]]]:
        """
        Return ``segments`` with a dead time per axis: v after ``delays[0]``, w after ``[1]``.

        Beyond the last command sent, an axis holds it (the one about to be sent is not known
        yet: the shorter dead time's axis is taken to keep its last command until then).
        """
        dv, dw = delays
        if dv == dw:
            return self.segments(t0, t1, dv)
        if not t1 > t0:
            return []
        return merged_segments(self.segments(t0, t1, dv), self.segments(t0, t1, dw))

    def axis_effective(self, t: float, delays: tuple[float, float]) -> tuple[float, float]:
        """Return ``effective`` with a dead time per axis (v after ``delays[0]``, w ``[1]``)."""
        dv, dw = delays
        if dv == dw:
            return self.effective(t, dv)
        return self.effective(t, dv)[0], self.effective(t, dw)[1]


def merged_segments(linear: list[tuple[float, tuple[float, float]]],
                    angular: list[tuple[float, tuple[float, float]]]
                    ) -> list[tuple[float, tuple[float, float]]]:
    """
    Merge two axes' ``InFlight.segments`` over one span into (duration, (v, w)) pieces.

    v comes from ``linear``'s command in effect, w from ``angular``'s; a piece ends wherever
    either changes. (Plain Python: a few pieces a tick.)
    """
    out: list[tuple[float, tuple[float, float]]] = []
    i = j = 0
    left_v, left_w = linear[0][0], angular[0][0]
    while i < len(linear) and j < len(angular):
        h = min(left_v, left_w)
        if h > 0.0:
            out.append((h, (linear[i][1][0], angular[j][1][1])))
        left_v -= h
        left_w -= h
        if left_v <= 0.0:
            i += 1
            left_v = linear[i][0] if i < len(linear) else 0.0
        if left_w <= 0.0:
            j += 1
            left_w = angular[j][0] if j < len(angular) else 0.0
    return out


def predict(pose: ArrayLike, actual: ArrayLike, segments: list[tuple[float, tuple[float, float]]],
            time_constants: tuple[float, float], max_step: float
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Drive the drive train and the unicycle through ``segments`` (``InFlight.segments``).

    Parameters
    ----------
    pose : array_like, shape (3,)
        Start pose (m, m, rad).
    actual : array_like, shape (2,)
        Start actual twist (m/s, rad/s); unused where tau is 0.
    segments : list of (duration, (v, w))
        The commands in effect, in time order (s; m/s, rad/s).
    time_constants : (float, float)
        tau of v and w (s).
    max_step : float
        The longest step of the integration where a lag is set (s; a segment is split into
        equal steps no longer than this); without a lag each segment is one exact step.

    Returns
    -------
    pose : ndarray, shape (3,)
        The pose at the end (yaw not wrapped).
    actual : ndarray, shape (2,)
        The actual twist at the end (the last command where tau is 0).
    poses : ndarray, shape (K, 3)
        The pose at the end of each step, the last one included.

    """
    x, y, yaw = np.asarray(pose, dtype=float).reshape(3).tolist()
    va, wa = np.asarray(actual, dtype=float).reshape(2).tolist()
    if not segments:
        return np.array([x, y, yaw]), np.array([va, wa]), np.empty((0, 3))
    tv, tw = (float(t) for t in time_constants)
    lagged = tv > 0.0 or tw > 0.0
    poses = []
    # Scalar arithmetic: a few steps a tick, where numpy's per-call cost would dominate.
    for duration, (v, w) in segments:
        pieces = max(1, math.ceil(duration / max_step - 1e-9)) if lagged else 1
        h = duration / pieces
        av, cv = _factors(tv, h)
        aw, cw = _factors(tw, h)
        for _ in range(pieces):
            if lagged:
                mv, mw = v + (1.0 - cv) * (va - v), w + (1.0 - cw) * (wa - w)
                va, wa = av * va + (1.0 - av) * v, aw * wa + (1.0 - aw) * w
            else:
                mv, mw = va, wa = v, w
            # model.exact_step for one pose: a chord of the arc along the mean heading.
            half = 0.5 * mw * h
            chord = mv * h * (math.sin(half) / half if half != 0.0 else 1.0)
            mid = yaw + half
            x += chord * math.cos(mid)
            y += chord * math.sin(mid)
            yaw += mw * h
            poses.append((x, y, yaw))
    return np.array([x, y, yaw]), np.array([va, wa]), np.array(poses).reshape(-1, 3)


def _factors(tau: float, dt: float) -> tuple[float, float]:
    """Return ``lag_factors`` of one axis as floats: (a, c)."""
    if tau <= 0.0:
        return 0.0, 1.0
    decay = -math.expm1(-dt / tau)
    return 1.0 - decay, 1.0 - tau * decay / dt
