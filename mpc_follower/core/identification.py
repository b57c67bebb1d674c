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
Drive-train identification: dead time and first-order lag from commanded and measured twist.

The model, per axis (linear v, angular w)::

    measured(t) = lag_tau( cmd(t - delay) )

``cmd`` is held between messages (zero-order hold; a command older than ``cmd_timeout`` counts
as zero, as a base with a command timeout stops; zero before the first command) and
``lag_tau`` is a first-order lag with time constant ``tau >= 0`` (``tau = 0``: none), started
from the measured twist at the first sample of the fit window.

Fit (``identify``): output error, i.e. the model is simulated and compared to the measured
twist at the odometry times. The model is simulated on a uniform grid of step ``h`` (at most
``max_grid_step``, at most half the odometry spacing) with ``scipy.signal.lfilter``, the
delayed command held over each step at its value mid-step (``tau = 0``: the delayed command
itself at the odometry times). The sum of squared errors ``J(delay, tau)``
is evaluated on a grid (delays ``min_delay..max_delay`` at ``h``; a small negative delay
is allowed: odometry stamped at the end of the base's cycle that applied a command received
during it, or clocks apart), taus ``0`` and geometric up to
``max_time_constant``), then refined by Nelder-Mead from the best grid point.

Uncertainty: a profile-likelihood interval (95 %): the values whose profile cost is within
``chi2(1, 0.95) * J_min / n_eff`` of the best. ``n_eff`` is the number of samples corrected
for the residuals' lag-1 autocorrelation ``rho`` (``n (1 - rho) / (1 + rho)``), so that a
model that does not fit the plant (structured, correlated residuals) gets the wide interval
its little independent information warrants; the interval is widened by half the grid step.
The shared delay is the profile of the sum of both axes' costs, each divided by its own
residual variance.

Cannot tell (``AxisFit.identified`` False, with ``reason``): too short a run, too little
excitation (command std or too few steps), no measured twist (all NaN, all zero, or a
covariance saying unknown, see ``twist_known``), a fit that explains too little
(``min_r_squared``), residuals that are not white (lag-1 autocorrelation above
``max_residual_autocorrelation``: the plant is not this model, e.g. an acceleration limit
ramps the large steps, and its intervals would not be trusted), or an interval that reaches
the end of the search range. Not detected: a twist filtered by a short rolling mean (as
ros2_control's diff_drive_controller publishes it) whose noise is white after the filter:
it looks like extra dead time (about half the window) and is reported as such.

Also here: the excitation plan for the ``excite`` node (``excitation_plan``,
``plan_command``) and its safety predictions (``stopping_distance``,
``predicted_stop_pose``, ``leaves_area``, ``blocked_by_scan``); pure functions of their
parameters.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Optional, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar
from scipy.signal import lfilter
from scipy.stats import chi2

FloatArray = NDArray[np.float64]

AXES = ('linear', 'angular')
CONFIDENCE = 0.95
# A twist covariance diagonal entry below 0 (the sensor_msgs "unknown" convention) or at
# least this ((m/s)^2 or (rad/s)^2: a std of 30 m/s, the "huge = not measured" convention
# of many drivers) says that axis of the twist is not measured.
UNKNOWN_COVARIANCE = 1e3


@dataclass(frozen=True)
class IdentifySettings:
    """What the fit searches and what it needs to tell (times in s)."""

    max_delay: float = 0.5           # s: delays searched min_delay..max_delay
    min_delay: float = -0.1          # s: < 0 allows odometry stamped late (or a base that
    #                                  applies a command from its previous cycle on)
    max_time_constant: float = 2.0   # s: taus searched 0..max_time_constant
    max_grid_step: float = 0.005     # s: simulation step (and delay grid) at most
    cmd_timeout: float = 0.5         # s: a held command older than this counts as zero
    min_duration: float = 2.0        # s: shortest usable overlap of commands and odometry
    min_samples: int = 20            # odometry samples at least
    min_cmd_std: tuple[float, float] = (0.02, 0.05)   # (m/s, rad/s) command std at least
    min_steps: int = 2               # command changes of at least half the std, at least
    min_r_squared: float = 0.5       # the fit must explain this share of the variance
    max_residual_autocorrelation: float = 0.5   # lag-1, at the odometry spacing, at most
    accel_window: float = 0.1        # s: span of the differences for the accelerations

    def __post_init__(self) -> None:
        """Refuse settings the fit cannot use."""
        for name in ('max_delay', 'max_time_constant', 'max_grid_step', 'min_duration',
                     'accel_window'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name}: must be finite and > 0, got {value!r}')
        if not (math.isfinite(self.min_delay) and self.min_delay < self.max_delay):
            raise ValueError(f'min_delay: must be finite and < max_delay, got '
                             f'{self.min_delay!r}')
        if not math.isfinite(self.cmd_timeout):
            raise ValueError(f'cmd_timeout: must be finite (<= 0: never), got '
                             f'{self.cmd_timeout!r}')


@dataclass(frozen=True)
class AxisFit:
    """The fit of one axis; intervals are 95 % (s), figures in the axis' unit."""

    axis: str                        # 'linear' (m/s) or 'angular' (rad/s)
    identified: bool
    reason: str                      # why not ('' when identified)
    delay: float = math.nan          # s
    delay_interval: tuple[float, float] = (math.nan, math.nan)
    time_constant: float = math.nan  # s
    time_constant_interval: tuple[float, float] = (math.nan, math.nan)
    rms_residual: float = math.nan   # m/s or rad/s
    nrms: float = math.nan           # rms residual / std of the measured twist
    r_squared: float = math.nan
    residual_autocorrelation: float = math.nan
    samples: int = 0
    max_accel: float = math.nan      # m/s^2 or rad/s^2: largest |d twist / dt| measured
    cmd_std: float = math.nan
    steps: int = 0                   # command changes counted


@dataclass(frozen=True)
class Identification:
    """Both axes and the shared delay (``delay`` NaN when no axis tells it)."""

    linear: AxisFit
    angular: AxisFit
    delay: float = math.nan          # s: shared by both identified axes
    delay_interval: tuple[float, float] = (math.nan, math.nan)
    duration: float = 0.0            # s: the fit window
    grid_step: float = math.nan      # s
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def axes(self) -> tuple[AxisFit, AxisFit]:
        """Return (linear, angular)."""
        return self.linear, self.angular

    @property
    def identified(self) -> bool:
        """Return True when both axes are identified."""
        return self.linear.identified and self.angular.identified


# --------------------------------------------------------------------------- the model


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


class _AxisProblem:
    """The output-error cost of one axis on a fixed simulation grid."""

    def __init__(self, cmd_t: FloatArray, cmd: FloatArray, t: FloatArray, y: FloatArray,
                 h: float, cmd_timeout: float) -> None:
        self.cmd_t, self.cmd, self.t, self.y = cmd_t, cmd, t, y
        self.h = h
        self.cmd_timeout = cmd_timeout
        self.grid = t[0] + h * np.arange(int(math.ceil((t[-1] - t[0]) / h)) + 2)
        self.y0 = float(y[0])

    def _held(self, t: FloatArray, delay: float) -> FloatArray:
        return held_command(self.cmd_t, self.cmd, t - delay, self.cmd_timeout)

    def _response(self, u_mid: FloatArray, tau: float) -> FloatArray:
        """Return the lag of the command held over each grid step (sampled mid-step)."""
        return np.interp(self.t, self.grid, lag_response(u_mid, self.h, tau, self.y0))

    def predict(self, delay: float, tau: float) -> FloatArray:
        """Return the model's twist at the odometry times (s, s)."""
        if tau <= 0.0:
            return self._held(self.t, delay)
        return self._response(self._held(self.grid + self.h / 2.0, delay), tau)

    def cost(self, delay: float, tau: float) -> float:
        """Return the sum of squared errors of the model (s, s)."""
        r = self.predict(delay, tau) - self.y
        return float(r @ r)

    def costs(self, delays: FloatArray, taus: FloatArray) -> FloatArray:
        """Return the cost on the grid ``delays`` x ``taus`` (the delayed command once each)."""
        out = np.empty((delays.size, taus.size))
        for k, d in enumerate(delays):
            u_mid = self._held(self.grid + self.h / 2.0, d)
            for j, tau in enumerate(taus):
                r = (self._response(u_mid, tau) if tau > 0.0 else self._held(self.t, d)) \
                    - self.y
                out[k, j] = r @ r
        return out


def _tau_grid(max_tau: float, h: float) -> FloatArray:
    low = max(h / 2.0, 1e-3)
    return np.concatenate([[0.0], np.geomspace(low, max_tau, 48)])


def _interval(values: FloatArray, profile: FloatArray, threshold: float, best: float,
              pad: float, lower: float, upper: float) -> tuple[float, float]:
    """Return the range of ``values`` whose profile is within ``threshold``, and ``best``."""
    inside = np.append(values[profile <= threshold], best)
    return (max(lower, float(inside.min()) - pad), min(upper, float(inside.max()) + pad))


def _refined_profile(costs: FloatArray, values: FloatArray, others: FloatArray,
                     limit: float, cost: Callable[[float, float], float]) -> FloatArray:
    """
    Return min over the other parameter of the cost, per value of ``values``.

    ``costs[i, j]`` is the cost at ``(values[i], others[j])``; where that grid minimum is
    below ``limit`` it is refined by a bounded scalar search between the grid neighbours.
    """
    profile = costs.min(axis=1)
    for i in np.flatnonzero(profile <= limit):
        j = int(np.argmin(costs[i]))
        lo, hi = others[max(j - 1, 0)], others[min(j + 1, others.size - 1)]
        if hi <= lo:
            continue
        found = minimize_scalar(lambda o: cost(float(values[i]), float(o)), bounds=(lo, hi),
                                method='bounded', options={'xatol': 1e-4 * max(hi, 1e-3)})
        profile[i] = min(profile[i], float(found.fun))
    return profile


def _autocorrelation(r: FloatArray) -> float:
    r = r - r.mean()
    denominator = float(r @ r)
    return float(r[:-1] @ r[1:] / denominator) if denominator > 0.0 else 0.0


def max_acceleration(t: FloatArray, y: FloatArray, window: float) -> float:
    """Return the largest |dy/dt| over differences spanning at least ``window`` s."""
    if t.size < 2:
        return math.nan
    spacing = float(np.median(np.diff(t)))
    m = max(1, int(math.ceil(window / max(spacing, 1e-9) / 2.0)))
    if t.size <= 2 * m:
        return math.nan
    dt = t[2 * m:] - t[:-2 * m]
    ok = dt > 0.0
    return float(np.max(np.abs((y[2 * m:] - y[:-2 * m])[ok] / dt[ok]))) if ok.any() \
        else math.nan


def count_steps(u: FloatArray, threshold: float) -> int:
    """Return how many times the held command changes by more than ``threshold``."""
    changes = np.abs(np.diff(u))
    return int(np.count_nonzero(changes > threshold))


def twist_known(covariance_diagonal: ArrayLike) -> NDArray[np.bool_]:
    """Return, per sample, whether a twist covariance diagonal entry says it is measured."""
    c = np.asarray(covariance_diagonal, dtype=float)
    return np.isfinite(c) & (c >= 0.0) & (c < UNKNOWN_COVARIANCE)


# --------------------------------------------------------------------------- the fit


@dataclass
class _Profile:
    """A fitted axis' profile costs, kept for the shared delay."""

    delays: FloatArray
    delay_profile: FloatArray     # min over tau of J, per delay
    variance: float               # J_min / n
    n_eff: float


def _fit_axis(axis: str, cmd_t: FloatArray, cmd: FloatArray, t: FloatArray, y: FloatArray,
              h: float, s: IdentifySettings) -> tuple[AxisFit, Optional[_Profile]]:
    i = AXES.index(axis)
    held = held_command(cmd_t, cmd, t, s.cmd_timeout)
    cmd_std = float(np.std(held))
    steps = count_steps(held, max(0.5 * cmd_std, 1e-9)) if cmd_std > 0.0 else 0
    accel = max_acceleration(t, y, s.accel_window) if np.all(np.isfinite(y)) else math.nan
    base = {'axis': axis, 'samples': int(t.size), 'cmd_std': cmd_std, 'steps': steps,
            'max_accel': accel}
    if not np.all(np.isfinite(y)):
        return AxisFit(identified=False, reason='the measured twist is NaN', **base), None
    if cmd_std < s.min_cmd_std[i]:
        unit = 'm/s' if i == 0 else 'rad/s'
        return AxisFit(identified=False, reason=(
            f'too little excitation: commanded {axis} velocity std {cmd_std:.3g} {unit} '
            f'< {s.min_cmd_std[i]:g} {unit}'), **base), None
    if steps < s.min_steps:
        return AxisFit(identified=False, reason=(
            f'too little excitation: {steps} command steps < {s.min_steps}'), **base), None
    if np.max(np.abs(y)) <= 1e-9:
        return AxisFit(identified=False, reason=(
            f'no measured {axis} twist (all zero) although it was commanded'), **base), None

    problem = _AxisProblem(cmd_t, cmd, t, y, h, s.cmd_timeout)
    count = int(math.floor((s.max_delay - s.min_delay) / h + 1e-9)) + 1
    delays = s.min_delay + h * np.arange(count)
    taus = _tau_grid(s.max_time_constant, h)
    costs = problem.costs(delays, taus)
    k, j = np.unravel_index(int(np.argmin(costs)), costs.shape)

    def objective(x: FloatArray) -> float:
        d, tau = float(x[0]), float(x[1])
        if not (s.min_delay <= d <= s.max_delay and 0.0 <= tau <= s.max_time_constant):
            return math.inf
        return problem.cost(d, tau)

    best = minimize(objective, [delays[k], taus[j]], method='Nelder-Mead',
                    options={'xatol': h / 20.0, 'fatol': 1e-12, 'maxiter': 400,
                             'initial_simplex': [[delays[k], taus[j]],
                                                 [min(delays[k] + h, s.max_delay), taus[j]],
                                                 [delays[k], taus[j] + max(h, 0.1 * taus[j])]]})
    delay, tau = float(best.x[0]), float(best.x[1])
    j_min = float(best.fun)
    if not j_min <= costs[k, j]:
        delay, tau, j_min = float(delays[k]), float(taus[j]), float(costs[k, j])

    residual = problem.predict(delay, tau) - y
    n = int(t.size)
    variance = j_min / n
    y_var = float(np.var(y))
    r_squared = 1.0 - variance / y_var if y_var > 0.0 else math.nan
    rho = min(max(_autocorrelation(residual), 0.0), 0.999)
    n_eff = max(2.0, n * (1.0 - rho) / (1.0 + rho))
    margin = chi2.ppf(CONFIDENCE, 1) * j_min / n_eff
    threshold = j_min + margin
    delay_profile = _refined_profile(costs, delays, taus, j_min + 50.0 * margin,
                                     lambda d, tau: problem.cost(d, tau))
    tau_profile = _refined_profile(costs.T, taus, delays, j_min + 50.0 * margin,
                                   lambda tau, d: problem.cost(d, tau))
    delay_iv = _interval(delays, delay_profile, threshold, delay, h, s.min_delay,
                         s.max_delay)
    tau_iv = _interval(taus, tau_profile, threshold, tau, 0.0, 0.0, s.max_time_constant)
    # Widen to the neighbouring grid taus: the grid is coarse there.
    lo_index = int(np.searchsorted(taus, tau_iv[0], side='left'))
    hi_index = int(np.searchsorted(taus, tau_iv[1], side='right'))
    tau_iv = (min(tau, float(taus[max(lo_index - 1, 0)])),
              max(tau, float(taus[min(hi_index, taus.size - 1)])))
    fit = {'delay': delay, 'delay_interval': delay_iv, 'time_constant': tau,
           'time_constant_interval': tau_iv, 'rms_residual': math.sqrt(variance),
           'nrms': math.sqrt(variance / y_var) if y_var > 0.0 else math.nan,
           'r_squared': r_squared, 'residual_autocorrelation': rho, **base}
    reason = ''
    if not r_squared >= s.min_r_squared:
        reason = (f'the model explains too little of the measured {axis} twist '
                  f'(R² {r_squared:.2f} < {s.min_r_squared:g})')
    elif rho > s.max_residual_autocorrelation:
        reason = (f'the {axis} residuals are structured (lag-1 autocorrelation {rho:.2f} > '
                  f'{s.max_residual_autocorrelation:g}): the drive is not a dead time and a '
                  'first-order lag (e.g. an acceleration limit acts, or the twist is '
                  'filtered), so the fit is not trusted')
    elif delay_iv[1] >= s.max_delay - 1e-9 or delay_iv[0] <= s.min_delay + 1e-9:
        reason = (f'the delay is not bounded within the search range {s.min_delay:g} .. '
                  f'{s.max_delay:g} s')
    elif tau_iv[1] >= s.max_time_constant - 1e-9:
        reason = (f'the time constant is not bounded within the search range (interval '
                  f'reaches {s.max_time_constant:g} s)')
    profile = _Profile(delays=delays, delay_profile=delay_profile, variance=variance,
                       n_eff=n_eff)
    return AxisFit(identified=not reason, reason=reason, **fit), (None if reason else profile)


def identify(cmd_t: ArrayLike, cmd: ArrayLike, odom_t: ArrayLike, twist: ArrayLike,
             settings: IdentifySettings = IdentifySettings(),
             twist_covariance: Optional[ArrayLike] = None,
             window: tuple[Optional[float], Optional[float]] = (None, None)) -> Identification:
    """
    Fit dead time and lag time constants of both axes to a run.

    ``cmd_t`` (C,) s and ``cmd`` (C, 2) ``[v m/s, w rad/s]`` are the commands, ``odom_t``
    (K,) s and ``twist`` (K, 2) the measured twist, all on one clock. ``twist_covariance``
    (K, 2) is the diagonal of the twist covariance for v and w (``twist_known``), None if
    not known. ``window`` limits the fit to ``[start, end]`` on that clock (None: all).
    Never raises for bad data: an axis that cannot be told says why.
    """
    s = settings
    cmd_t = np.asarray(cmd_t, dtype=float).reshape(-1)
    cmd = np.asarray(cmd, dtype=float).reshape(-1, 2)
    odom_t = np.asarray(odom_t, dtype=float).reshape(-1)
    twist = np.asarray(twist, dtype=float).reshape(-1, 2)
    order = np.argsort(cmd_t, kind='stable')
    cmd_t, cmd = cmd_t[order], cmd[order]
    finite_cmd = np.all(np.isfinite(cmd), axis=1) & np.isfinite(cmd_t)
    warnings: list[str] = []
    if not np.all(finite_cmd):
        warnings.append(f'{int(np.count_nonzero(~finite_cmd))} non-finite commands left out')
        cmd_t, cmd = cmd_t[finite_cmd], cmd[finite_cmd]

    start = max(v for v in (window[0], odom_t[0] if odom_t.size else None,
                            cmd_t[0] if cmd_t.size else None) if v is not None) \
        if odom_t.size and cmd_t.size else 0.0
    end = min(v for v in (window[1], odom_t[-1] if odom_t.size else None) if v is not None) \
        if odom_t.size else 0.0
    keep = (odom_t >= start) & (odom_t <= end) & np.isfinite(odom_t)
    t_all = odom_t[keep]
    y_all = twist[keep]
    duration = float(end - start) if t_all.size else 0.0
    spacing = float(np.median(np.diff(t_all))) if t_all.size >= 2 else math.nan
    h = min(s.max_grid_step, spacing / 2.0) if spacing > 0.0 else s.max_grid_step
    if not cmd_t.size or not odom_t.size or t_all.size < s.min_samples \
            or duration < s.min_duration:
        reason = (f'too short: {t_all.size} odometry samples over {max(duration, 0.0):.2f} s '
                  f'where the commands and odometry overlap (need {s.min_samples} samples '
                  f'and {s.min_duration:g} s)')
        if not cmd_t.size:
            reason = 'no commands'
        fits = [AxisFit(axis=a, identified=False, reason=reason, samples=int(t_all.size))
                for a in AXES]
        return Identification(*fits, duration=max(duration, 0.0), grid_step=h,
                              warnings=tuple(warnings))

    fits, profiles = [], []
    known = np.ones_like(y_all, dtype=bool) if twist_covariance is None else \
        twist_known(np.asarray(twist_covariance, dtype=float).reshape(-1, 2)[keep])
    for i, axis in enumerate(AXES):
        if not np.any(known[:, i]):
            fits.append(AxisFit(axis=axis, identified=False, samples=int(t_all.size),
                                reason=f'the odometry covariance says the {axis} twist is '
                                       'not measured'))
            profiles.append(None)
            continue
        fit, profile = _fit_axis(axis, cmd_t, cmd[:, i], t_all[known[:, i]],
                                 y_all[known[:, i], i], h, s)
        fits.append(fit)
        profiles.append(profile)

    delay, delay_iv = math.nan, (math.nan, math.nan)
    used = [p for p in profiles if p is not None]
    if used:
        total = sum(p.delay_profile / p.variance for p in used)
        n_eff = sum(p.n_eff for p in used)
        delays = used[0].delays
        j_min = float(np.min(total))
        # Each term is about n_eff-distributed at its minimum: the same chi-square margin.
        threshold = j_min + chi2.ppf(CONFIDENCE, 1) * j_min / n_eff
        identified = [f for f in fits if f.identified]
        weights = [1.0 / max((f.delay_interval[1] - f.delay_interval[0]) ** 2, 1e-12)
                   for f in identified]
        delay = float(np.average([f.delay for f in identified], weights=weights))
        delay_iv = _interval(delays, total, threshold, delay, h, s.min_delay, s.max_delay)
    return Identification(fits[0], fits[1], delay=delay, delay_interval=delay_iv,
                          duration=duration, grid_step=h, warnings=tuple(warnings))


# --------------------------------------------------------------------------- excitation


@dataclass(frozen=True)
class Segment:
    """One piece of the excitation plan: hold (v, w) for ``duration`` s after ramping."""

    duration: float    # s
    v: float           # m/s
    w: float           # rad/s
    label: str = ''


def excitation_plan(max_linear_vel: float, max_angular_vel: float,
                    step_duration: float = 2.0, rest_duration: float = 1.5,
                    area_radius: float = 1.0,
                    max_linear_accel: Optional[float] = None) -> list[Segment]:
    """
    Return the plan of steps and turns that ``excite`` drives, within the limits and area.

    Linear: rest, forward steps ``0 -> a -> b -> 0`` (a = b / 2, b = the top speed), rest,
    the same backwards (so the robot comes back), rest. Angular, turning in place: ``+w/2,
    +w, 0, -w, -w/2, 0`` with rests, ``w = max_angular_vel``. The top speed is lowered so
    that one forward (or backward) pass, ramps with ``max_linear_accel`` included, stays
    within ``area_radius / 2`` of the start: the nominal path stays in half the area, the
    rest is margin for lag and stopping. Raises ValueError for limits that are not > 0.
    """
    for name, value in (('max_linear_vel', max_linear_vel),
                        ('max_angular_vel', max_angular_vel),
                        ('step_duration', step_duration), ('area_radius', area_radius)):
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f'{name}: must be finite and > 0, got {value!r}')
    if not math.isfinite(rest_duration) or rest_duration < 0.0:
        raise ValueError(f'rest_duration: must be finite and >= 0, got {rest_duration!r}')
    if max_linear_accel is not None and not (max_linear_accel > 0.0):
        raise ValueError(f'max_linear_accel: must be > 0 or None, got {max_linear_accel!r}')
    # One pass holds b/2 and b for a step each: 1.5 b T (plus the ramps' own distance,
    # bounded by b^2 / accel), at most area_radius / 2.
    extra = 0.0 if max_linear_accel is None else 1.0 / max_linear_accel
    b = max_linear_vel
    budget = area_radius / 2.0
    if 1.5 * b * step_duration + b * b * extra > budget:
        # Solve extra b^2 + 1.5 T b - budget = 0 for b.
        if extra > 0.0:
            b = (-1.5 * step_duration + math.sqrt((1.5 * step_duration) ** 2
                                                  + 4.0 * extra * budget)) / (2.0 * extra)
        else:
            b = budget / (1.5 * step_duration)
    w = max_angular_vel
    rest = Segment(rest_duration, 0.0, 0.0, 'rest')
    plan = [rest]
    for sign, name in ((1.0, 'forward'), (-1.0, 'backward')):
        plan += [Segment(step_duration, sign * b / 2.0, 0.0, f'{name} {b / 2.0:.3g} m/s'),
                 Segment(step_duration, sign * b, 0.0, f'{name} {b:.3g} m/s'), rest]
    for value in (w / 2.0, w, 0.0, -w, -w / 2.0, 0.0):
        duration = step_duration if value else rest_duration
        plan.append(Segment(duration, 0.0, value, f'turn {value:+.3g} rad/s' if value
                            else 'rest'))
    return [seg for seg in plan if seg.duration > 0.0]


def plan_duration(plan: Sequence[Segment]) -> float:
    """Return the plan's total duration (s)."""
    return float(sum(seg.duration for seg in plan))


def plan_segment(plan: Sequence[Segment], t: float) -> Optional[int]:
    """Return the index of the segment running at ``t`` s from the start, None after."""
    edge = 0.0
    for index, seg in enumerate(plan):
        edge += seg.duration
        if t < edge:
            return index
    return None


def plan_command(plan: Sequence[Segment], t: float, previous: tuple[float, float],
                 dt: float, max_linear_accel: Optional[float] = None,
                 max_angular_accel: Optional[float] = None) -> tuple[float, float]:
    """
    Return the command at ``t`` s: the running segment's, ramped from ``previous``.

    With an acceleration limit (None: steps) the command moves towards the segment's value
    by at most ``accel * dt``; after the plan it is zero (ramped down the same way).
    """
    index = plan_segment(plan, t)
    target = (0.0, 0.0) if index is None else (plan[index].v, plan[index].w)
    out = []
    for goal, prev, accel in zip(target, previous, (max_linear_accel, max_angular_accel)):
        if accel is None or accel <= 0.0:
            out.append(float(goal))
        else:
            step = accel * dt
            out.append(float(min(max(goal, prev - step), prev + step)))
    return out[0], out[1]


def stopping_distance(v: float, stop_latency: float,
                      max_linear_accel: Optional[float] = None) -> float:
    """
    Return how far (m) a base at ``v`` m/s goes after a zero command.

    ``stop_latency`` s of travel at ``v`` (dead time and lag, before they are identified)
    plus ``v^2 / (2 accel)`` when the base brakes at ``max_linear_accel``.
    """
    distance = abs(v) * stop_latency
    if max_linear_accel is not None and max_linear_accel > 0.0:
        distance += v * v / (2.0 * max_linear_accel)
    return float(distance)


def predicted_stop_pose(pose: ArrayLike, v: float, w: float, stop_latency: float,
                        max_linear_accel: Optional[float] = None) -> FloatArray:
    """Return the pose one stopping distance ahead along the arc of ``(v, w)``."""
    x, y, yaw = (float(c) for c in np.asarray(pose, dtype=float).reshape(3))
    distance = math.copysign(stopping_distance(v, stop_latency, max_linear_accel), v)
    if abs(v) < 1e-9:
        return np.array([x, y, yaw + w * stop_latency])
    turn = w / v * distance
    if abs(turn) < 1e-9:
        return np.array([x + distance * math.cos(yaw), y + distance * math.sin(yaw), yaw])
    radius = distance / turn
    return np.array([x + radius * (math.sin(yaw + turn) - math.sin(yaw)),
                     y - radius * (math.cos(yaw + turn) - math.cos(yaw)), yaw + turn])


def leaves_area(pose: ArrayLike, start: ArrayLike, v: float, w: float, area_radius: float,
                stop_latency: float, max_linear_accel: Optional[float] = None) -> bool:
    """
    Return True if stopping from ``(v, w)`` at ``pose`` would end outside the area.

    The area is the circle of ``area_radius`` m around ``start`` (x, y). A command that
    moves towards the centre is allowed even from outside (to come back).
    """
    ahead = predicted_stop_pose(pose, v, w, stop_latency, max_linear_accel)
    centre = np.asarray(start, dtype=float).reshape(-1)[:2]
    here = float(np.hypot(*(np.asarray(pose, dtype=float)[:2] - centre)))
    there = float(np.hypot(*(ahead[:2] - centre)))
    return there > area_radius and there > here - 1e-9


def blocked_by_scan(ranges: ArrayLike, angle_min: float, angle_increment: float,
                    range_min: float, range_max: float, v: float, clearance: float,
                    half_angle: float = math.pi / 4.0) -> bool:
    """
    Return True if a finite scan point lies within ``clearance`` m in the direction of motion.

    The direction is the scanner's +x for ``v`` > 0 and -x for ``v`` < 0 (the scanner is
    taken as aligned with the base); points within ``half_angle`` rad of it count. Turning
    in place (``v`` = 0) checks nothing. Points outside ``[range_min, range_max]`` are
    ignored, as the LaserScan message says they are invalid.
    """
    if abs(v) < 1e-9:
        return False
    r = np.asarray(ranges, dtype=float).reshape(-1)
    angles = angle_min + angle_increment * np.arange(r.size)
    heading = 0.0 if v > 0.0 else math.pi
    off = np.abs(np.angle(np.exp(1j * (angles - heading))))
    valid = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    return bool(np.any(valid & (off <= half_angle) & (r < clearance)))
