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
The drive-train monitor: the dead time, lag and gain per axis, estimated while driving.

From the commands sent and the odometry twist, per axis (v, w), the model of
``core.drivetrain`` with a gain: ``measured(t) = gain * lag_tau(cmd(t - delay))``.

How (``DriveTrainMonitor.step``, one call a tick): an output-error fit on a lattice, windowed
by exponential forgetting (the sums take every sample, the fit runs every ``fit_every``).
For every lattice point (delay, tau) the unit-gain model is simulated recursively from the
commands sent (the command in effect at the middle of each odometry interval, ``delay``
earlier; the lag's exact factor over the interval), and three forgetting sums are kept: x^2,
x y and y^2 (x the model, y the measured twist). The gain is then in closed form,
``Sxy / Sxx``, and the cost ``Syy - Sxy^2 / Sxx``; the best lattice point is refined by a
parabola through its neighbours (the delay on its grid of one sample period, tau on its
geometric grid). Why not the offline fit (``core.identification``) on a sliding window: that
one searches a 5 ms grid with Nelder-Mead per call (tens of milliseconds and more), where
this is a few vectorized updates of about 1300 numbers a sample; the recursive sums also
keep the excitation of a step as long as the window lasts, not as long as a buffer.

When an estimate counts (``AxisEstimate.identified``): the data must tell the lattice apart,
i.e. the median lattice cost is at least ``min_contrast`` times the best one's share per
sample above it (an F-like ratio), the model's output has carried at least ``min_level`` RMS,
the best delay and tau are not the lattice's last, the fit explains at least
``min_explained`` of the twist's variance about its mean (a twist that does not follow the
commands looks like a long lag), and the gain is within ``gain_range``. Otherwise the last
identified values are held (driving at a constant speed excites nothing: the window forgets
the last step, and the estimate stays what that step told).

Not modelled: the deadband and the clamp (commands inside a deadband read as a slightly
lower gain), acceleration limits (read as extra lag). ``applied_config`` puts the estimates
into an ``MpcConfig`` (dead time and lags; the gain once the configuration has one), with a
hysteresis so that the controller is not rebuilt each tick; ``mismatches`` words the
differences from the configured drive train.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.core.config import MpcConfig

FloatArray = NDArray[np.float64]

AXES = ('linear', 'angular')
UNITS = ('m/s', 'rad/s')


@dataclass(frozen=True)
class MonitorSettings:
    """What the monitor searches and when it trusts its estimate (s, m/s, rad/s)."""

    period: float = 0.05                # s: the odometry interval expected; the delay grid
    max_delay: float = 1.0              # s: delays searched 0..max_delay
    min_time_constant: float = 0.02     # s: the smallest non-zero tau of the lattice
    max_time_constant: float = 2.0      # s: the largest
    time_constants: int = 31            # taus of the lattice besides 0 (geometric)
    window: float = 30.0                # s: the forgetting's time constant
    min_contrast: float = 30.0          # median cost over the best, in best-cost-per-sample
    min_level: tuple[float, float] = (0.05, 0.1)   # RMS of the model's output at least
    max_gap: float = 0.5                # s: a longer odometry interval restarts the sums
    gain_range: tuple[float, float] = (0.25, 4.0)  # a gain outside: not a drive train's
    fit_every: int = 4                  # samples between fits (the sums take every one)
    min_explained: float = 0.5          # share of the twist's variance the fit must explain

    def __post_init__(self) -> None:
        """Refuse settings the monitor cannot use."""
        for name in ('period', 'max_delay', 'min_time_constant', 'max_time_constant',
                     'window', 'min_contrast', 'max_gap'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name}: must be finite and > 0, got {value!r}')
        if self.max_time_constant <= self.min_time_constant:
            raise ValueError('max_time_constant: must be > min_time_constant')
        if self.time_constants < 2:
            raise ValueError(f'time_constants: must be >= 2, got {self.time_constants}')
        if self.fit_every < 1:
            raise ValueError(f'fit_every: must be >= 1, got {self.fit_every}')


@dataclass(frozen=True)
class AxisEstimate:
    """One axis's drive train as estimated (s, s, ratio); NaN until first identified."""

    delay: float = math.nan
    time_constant: float = math.nan
    gain: float = math.nan
    identified: bool = False         # this tick's data tell the lattice apart
    contrast: float = 0.0            # the ratio ``identified`` tests (higher: sharper)


@dataclass(frozen=True)
class DriveTrainEstimate:
    """The monitor's answer of a tick: both axes and how much it has seen."""

    linear: AxisEstimate = field(default_factory=AxisEstimate)
    angular: AxisEstimate = field(default_factory=AxisEstimate)
    samples: int = 0                 # odometry samples used
    distance: float = 0.0            # m driven while monitored (|v| dt of the measured twist)

    @property
    def axes(self) -> tuple[AxisEstimate, AxisEstimate]:
        """Return (linear, angular)."""
        return self.linear, self.angular

    @property
    def known(self) -> bool:
        """Whether either axis has ever been identified (its values are not NaN)."""
        return any(math.isfinite(a.delay) for a in self.axes)


class DriveTrainMonitor:
    """Estimate the drive train per axis from commands and odometry; one ``step`` a tick."""

    def __init__(self, settings: MonitorSettings | None = None) -> None:
        """Monitor with ``settings`` (default ``MonitorSettings()``)."""
        s = settings if settings is not None else MonitorSettings()
        self.settings = s
        n = int(math.floor(s.max_delay / s.period + 1e-9)) + 1
        self._delays = s.period * np.arange(n)
        self._taus = np.concatenate(([0.0], np.geomspace(s.min_time_constant,
                                                         s.max_time_constant,
                                                         s.time_constants)))
        self._cmd_t: list[float] = []
        self._cmd_u: list[tuple[float, float]] = []
        self.reset()

    def reset(self) -> None:
        """Forget every command, sample and estimate."""
        shape = (2, len(self._delays), len(self._taus))
        self._x = np.zeros(shape)
        self._sxx = np.zeros(shape)
        self._sxy = np.zeros(shape)
        self._syy = np.zeros(2)
        self._sy = np.zeros(2)
        self._n = 0.0                     # forgetting-weighted number of samples
        self._stamp: float | None = None
        self._cmd_t.clear()
        self._cmd_u.clear()
        self._samples = 0
        self._distance = 0.0
        self._held = (AxisEstimate(), AxisEstimate())
        self.estimate = DriveTrainEstimate()

    def step(self, t: float, command: ArrayLike, twist: ArrayLike | None = None,
             stamp: float | None = None) -> DriveTrainEstimate:
        """
        Take a tick: the odometry twist measured at ``stamp``, then the command sent at ``t``.

        ``twist`` (v, w) in m/s, rad/s (None or non-finite: no sample this tick); ``stamp``
        defaults to ``t``; a stamp not after the last one used adds no sample. ``command``
        (v, w) is what was sent at ``t`` (s, the same clock). Returns the estimate.
        """
        if twist is not None:
            y = np.asarray(twist, dtype=float).reshape(2)
            ts = float(t if stamp is None else stamp)
            if np.all(np.isfinite(y)) and math.isfinite(ts):
                self._sample(ts, y)
        u = np.asarray(command, dtype=float).reshape(2)
        if np.all(np.isfinite(u)) and math.isfinite(float(t)):
            self._command(float(t), float(u[0]), float(u[1]))
        return self.estimate

    def _command(self, t: float, v: float, w: float) -> None:
        times = self._cmd_t
        while times and t <= times[-1]:
            times.pop()
            self._cmd_u.pop()
        times.append(t)
        self._cmd_u.append((v, w))
        # Keep what the longest delay can still reach from the last sample on.
        oldest = (self._stamp if self._stamp is not None else t) - self.settings.max_delay \
            - 2.0 * self.settings.max_gap
        while len(times) > 2 and times[1] < oldest:
            del times[0], self._cmd_u[0]

    def _inputs(self, t_mid: float) -> FloatArray:
        """Return the commands in effect at ``t_mid`` minus each delay, (2, n_delays)."""
        if not self._cmd_t:
            return np.zeros((2, len(self._delays)))
        idx = np.searchsorted(np.asarray(self._cmd_t), t_mid - self._delays, 'right') - 1
        u = np.asarray(self._cmd_u)[np.maximum(idx, 0)].T
        return np.where(idx >= 0, u, 0.0)

    def _sample(self, ts: float, y: FloatArray) -> None:
        s = self.settings
        last = self._stamp
        if last is not None and ts <= last:
            return
        self._stamp = ts
        if last is None:
            return                       # the first sample only starts the clock
        dt = ts - last
        if dt > s.max_gap:
            self._restart()
            return
        u = self._inputs(0.5 * (last + ts))                         # (2, nD)
        a = np.zeros(len(self._taus))
        a[1:] = np.exp(-dt / self._taus[1:])
        self._x = a * self._x + (1.0 - a) * u[:, :, None]
        lam = math.exp(-dt / s.window)
        x = self._x
        self._sxx = lam * self._sxx + x * x
        self._sxy = lam * self._sxy + x * y[:, None, None]
        self._syy = lam * self._syy + y * y
        self._sy = lam * self._sy + y
        self._n = lam * self._n + 1.0
        self._samples += 1
        self._distance += abs(float(y[0])) * dt
        if self._samples % s.fit_every == 0:
            self._held = tuple(self._fit(i, held) for i, held in enumerate(self._held))
        self.estimate = DriveTrainEstimate(self._held[0], self._held[1], self._samples,
                                           self._distance)

    def _restart(self) -> None:
        """Forget the sums after a gap (the model states are kept: commands continue)."""
        self._sxx[:] = 0.0
        self._sxy[:] = 0.0
        self._syy[:] = 0.0
        self._sy[:] = 0.0
        self._n = 0.0

    def _fit(self, axis: int, held: AxisEstimate) -> AxisEstimate:
        """Return the axis's estimate: this tick's fit where identified, else ``held``."""
        s = self.settings
        sxx, sxy, syy = self._sxx[axis], self._sxy[axis], float(self._syy[axis])
        with np.errstate(divide='ignore', invalid='ignore'):
            cost = np.where(sxx > 1e-12, syy - sxy * sxy / sxx, syy)
        cost = np.maximum(cost, 0.0)
        i, j = np.unravel_index(int(np.argmin(cost)), cost.shape)
        best = float(cost[i, j])
        n = max(self._n, 1.0)
        floor = 1e-12 * max(syy, 1e-12)
        flat = cost.ravel()
        median = float(np.partition(flat, len(flat) // 2)[len(flat) // 2])
        contrast = (median - best) / (best / n + floor)
        level = math.sqrt(float(sxx[i, j]) / n)
        # Against the twist's own mean (a model that knows nothing of the commands).
        spread = max(syy - float(self._sy[axis]) ** 2 / n, 0.0)
        explained = 1.0 - best / spread if spread > floor else 0.0
        gain = float(sxy[i, j] / sxx[i, j]) if sxx[i, j] > 1e-12 else 0.0
        identified = (self._samples >= 8 and contrast >= s.min_contrast
                      and level >= s.min_level[axis] and i < len(self._delays) - 1
                      and j < len(self._taus) - 1 and explained >= s.min_explained
                      and s.gain_range[0] <= gain <= s.gain_range[1])
        if not identified:
            return AxisEstimate(held.delay, held.time_constant, held.gain, False, contrast)
        delay = float(self._delays[i]) + s.period * _vertex(cost[:, j], i)
        if j == 0:
            tau = 0.0 if cost[i, 1] >= cost[i, 0] else self._taus[1]
        else:
            # The geometric lattice is uniform in log tau; tau 0 counts as one step below.
            k = _vertex(cost[i, 1:], j - 1) if j >= 1 else 0.0
            tau = float(self._taus[j]) * (self._taus[2] / self._taus[1]) ** k
        return AxisEstimate(max(delay, 0.0), float(tau), gain, True, contrast)


def _vertex(values: FloatArray, i: int) -> float:
    """Return the offset (-0.5..0.5) of the parabola's vertex through values[i-1..i+1]."""
    if i <= 0 or i >= len(values) - 1:
        return 0.0
    lo, mid, hi = float(values[i - 1]), float(values[i]), float(values[i + 1])
    curve = lo - 2.0 * mid + hi
    if curve <= 0.0:
        return 0.0
    return float(min(max(0.5 * (lo - hi) / curve, -0.5), 0.5))


# The estimates are applied only where they differ from what is in force by more than this
# (s, and a share), so that the controller is rebuilt only on a real change; smaller dead
# times and lags than ``APPLY_MIN`` count as none (the ideal plant keeps its configuration).
APPLY_TOLERANCE = (0.03, 0.15)
APPLY_MIN = 0.03


def _settled(new: float, current: float) -> float:
    """Return ``current`` where ``new`` is within the tolerance of it, else ``new``."""
    new = new if new >= APPLY_MIN else 0.0
    if abs(new - current) <= max(APPLY_TOLERANCE[0], APPLY_TOLERANCE[1] * current):
        return current
    return round(new, 3)


def applied_config(cfg: MpcConfig, estimate: DriveTrainEstimate,
                   current: MpcConfig | None = None) -> MpcConfig:
    """
    Return ``cfg`` with the identified drive train put in: dead time and lags.

    ``input_delay`` takes the angular axis's delay (the one dead time this model has; the
    linear axis's where the angular one is unknown); each time constant its axis's. Values
    within ``APPLY_TOLERANCE`` of ``current`` (the configuration in force, default ``cfg``)
    keep it; values under ``APPLY_MIN`` count as 0. An axis never identified keeps ``cfg``'s.
    Configured per-axis dead times (``linear_delay`` / ``angular_delay`` >= 0) give way to
    the applied ``input_delay``. The gains are estimated and reported, not applied (applied
    with the per-axis dead times, they made the untold S-curve of the RPP benchmark worse:
    10.9 cm against 1.5).
    """
    changes = _applied_values(cfg, estimate, cfg if current is None else current)
    return cfg.replace(**changes) if changes else cfg


def _applied_values(cfg: MpcConfig, estimate: DriveTrainEstimate, current: MpcConfig
                    ) -> dict[str, float]:
    """Return the drive-train fields ``applied_config`` sets (those of identified axes)."""
    lin, ang = estimate.linear, estimate.angular
    changes = {}
    source = ang if math.isfinite(ang.delay) else lin
    if math.isfinite(source.delay):
        changes['input_delay'] = _settled(min(source.delay, 2.0), current.input_delay)
        # The one dead time applied to both axes: per-axis ones configured give way to it.
        # (Those of ``cfg``: ``current`` has them at -1 once applied; asked of it, every
        # second tick put them back, and each tick rebuilt the QP.)
        changes.update({f'{axis}_delay': -1.0 for axis in ('linear', 'angular')
                        if getattr(cfg, f'{axis}_delay') >= 0.0})
    if math.isfinite(lin.time_constant):
        changes['linear_time_constant'] = _settled(lin.time_constant,
                                                   current.linear_time_constant)
    if math.isfinite(ang.time_constant):
        changes['angular_time_constant'] = _settled(ang.time_constant,
                                                    current.angular_time_constant)
    return changes


# A difference from the configured drive train is worth a warning beyond these (s and a
# share; a gain's share).
WARN_TOLERANCE = (0.05, 0.2)
WARN_GAIN = 0.1


def mismatches(estimate: DriveTrainEstimate, cfg: MpcConfig) -> list[str]:
    """
    Return where the identified drive train differs from ``cfg``'s, one phrase each.

    For example ``'base lags 0.30 s on v, configured 0'``; empty where it agrees or nothing
    is identified yet.
    """
    out = []
    told_gain = cfg.gains
    for k, (axis, e) in enumerate(zip(('v', 'w'), estimate.axes)):
        if not math.isfinite(e.delay):
            continue
        checks = (('a dead time of', e.delay, cfg.delays[k]),
                  ('lags', e.time_constant, cfg.time_constants[k]))
        for what, found, told in checks:
            if abs(found - told) > max(WARN_TOLERANCE[0], WARN_TOLERANCE[1] * told):
                out.append(f'base has {what} {found:.2f} s on {axis}, configured {told:g}'
                           if what != 'lags' else
                           f'base lags {found:.2f} s on {axis}, configured {told:g}')
        if abs(e.gain - told_gain[k]) > WARN_GAIN * told_gain[k]:
            out.append(f'base gain {e.gain:.2f} on {axis}, configured {told_gain[k]:g}')
    return out


class MonitoredDriveTrain:
    """
    The monitor beside a follower: each tick it takes the tick, and applies the estimate.

    Where ``cfg.apply_drive_train_estimate`` is true, the follower (anything with ``config``
    and ``update_config``, a ``PathFollower``) is given ``applied`` of a base configuration
    each tick: the configured ``cfg``, or the one given (the controller node's, with a
    speed limit in it). The same base and estimate give the same object, so
    ``update_config`` (a new QP, its warm start lost) runs only when the result changes.
    """

    def __init__(self, cfg: MpcConfig, settings: MonitorSettings | None = None) -> None:
        """Monitor for the configured ``cfg`` (its dt is the delay grid by default)."""
        self.cfg = cfg
        self.monitor = DriveTrainMonitor(
            settings if settings is not None else MonitorSettings(period=cfg.dt))
        self.estimate = DriveTrainEstimate()
        # The last applied: (base, the values put in, the configuration they made).
        self._applied: tuple[MpcConfig, dict[str, float], MpcConfig] | None = None

    def configure(self, cfg: MpcConfig) -> None:
        """Take a new configured ``cfg`` (the estimate is kept)."""
        self.cfg = cfg

    def applied(self, base: MpcConfig, current: MpcConfig) -> MpcConfig:
        """
        Return ``base`` with the estimate put in (``applied_config``; ``current``: in force).

        ``base`` itself where the estimate is not applied (``apply_drive_train_estimate``
        false) or not known yet. A base and values equal to the last call's return the same
        object as then (no validation a tick).
        """
        if not base.apply_drive_train_estimate or not self.estimate.known:
            return base
        values = _applied_values(base, self.estimate, current)
        if self._applied is not None:
            last_base, last_values, last = self._applied
            if (last_base is base or last_base == base) and last_values == values:
                return last
        result = base.replace(**values) if values else base
        self._applied = (base, values, result)
        return result

    def step(self, follower: object, t: float, command: ArrayLike,
             twist: ArrayLike | None = None, stamp: float | None = None,
             base: MpcConfig | None = None) -> DriveTrainEstimate:
        """
        Take the tick (``DriveTrainMonitor.step``); apply the estimate to ``follower``.

        ``base``: the configuration to put the estimate in (default: the configured one).
        Where the estimate is not applied or not known yet, the follower is left as it is.
        """
        self.estimate = self.monitor.step(t, command, twist, stamp)
        base = self.cfg if base is None else base
        if base.apply_drive_train_estimate and self.estimate.known:
            current = follower.config                        # type: ignore[attr-defined]
            target = self.applied(base, current)
            if target is not current:
                follower.update_config(target)               # type: ignore[attr-defined]
        return self.estimate
