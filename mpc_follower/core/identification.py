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
Drive-train identification: dead time, lag, gain, deadband and saturation per axis.

The model (``core.identification_model``), per axis (linear v, angular w)::

    measured(t) = accel_limit( lag_tau( gain * deadband_b( cmd(t - delay) ) ) )

Fit (``identify``): output error, i.e. the model is simulated and compared to the measured
twist at the odometry times. The gain enters linearly and is solved in closed form
everywhere. The cost ``J(delay, tau)`` is evaluated on a grid (delays
``min_delay..max_delay`` at the grid step ``h``; a small negative delay is allowed: odometry
stamped at the end of the base's cycle that applied a command received during it, or clocks
apart; taus ``0`` and geometric up to ``max_time_constant``). The deadband is piecewise
constant in the cost (it only matters which commanded magnitudes it cuts): it is chosen
among the middles of neighbouring command levels at the grid's best point, the grid is
evaluated again with it, and Nelder-Mead refines delay and tau. Then the acceleration
limits are fitted as well (Nelder-Mead, twice, over delay, tau, gain and the inverse limits,
started from the accelerations measured); they are kept where they act in the fit for at
least ``min_saturation_time`` and remove at least ``min_limit_improvement`` of the cost,
significantly (chi-square, two parameters).

Uncertainty (95 %): without limits, profile-likelihood intervals: the values whose profile
cost is within ``chi2(1, 0.95) * J_min / n_eff`` of the best. ``n_eff`` is the number of
samples corrected for the residuals' lag-1 autocorrelation ``rho`` (``n (1 - rho) / (1 +
rho)``); the delay interval is widened by half the grid step; the gain's is exact (the cost
is quadratic in it). With limits, the linearized (Gauss-Newton) intervals of the same
``n_eff``, widened by the grid step (the simulation's resolution). The shared delay is the
inverse-variance mean of the identified axes'.

Cannot tell (``AxisFit.identified`` False, with ``reason``), only where the data cannot
separate the parameters: too short a run, too little excitation (command std or too few
steps), no measured twist (all NaN, all zero, or a covariance saying unknown, see
``twist_known``), a fit that explains too little (``min_r_squared``), an interval that
reaches the end of the search range, or a gain not bounded away from zero. Residuals that
stay structured after the best model (a near-perfect fit of clean data is correlated too,
and is not refused) give a warning naming the likely cause instead (``AxisFit.warning``):
an acceleration limit where one was found, else a filtered twist or an unmodelled limit.
Not detected: a twist filtered by a short rolling mean (as ros2_control's
diff_drive_controller publishes it) whose noise is white after the filter: it looks like
extra dead time (about half the window) and is reported as such.

Commands that one sender of the excitation plan does not produce (``interleaved_commands``:
another publisher on the command topic) are counted and warned about; the fit is still of
what the base received.

The excitation plan and its safety checks are in ``core.excitation``, the simulated model in
``core.identification_model``, the report in ``tools.identify``. What stays here is one job,
the fit: the search, its intervals and its verdicts share the grid and the costs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Optional

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import minimize, minimize_scalar
from scipy.stats import chi2

from mpc_follower.core.excitation import interleaved_commands
from mpc_follower.core.identification_model import AxisProblem, held_command

FloatArray = NDArray[np.float64]

AXES = ('linear', 'angular')
UNITS = {'linear': 'm/s', 'angular': 'rad/s'}
CONFIDENCE = 0.95
# A twist covariance diagonal entry below 0 (the sensor_msgs "unknown" convention) or at
# least this ((m/s)^2 or (rad/s)^2: a std of 30 m/s, the "huge = not measured" convention
# of many drivers) says that axis of the twist is not measured.
UNKNOWN_COVARIANCE = 1e3
MAX_DEADBAND_CANDIDATES = 60
SATURATED = 0.9        # measured below this share of the demanded acceleration: try limits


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
    max_residual_autocorrelation: float = 0.5   # lag-1 above this, with more than
    max_unexplained: float = 0.01    # this normalized RMS residual: warned as structured
    min_saturation_time: float = 0.05   # s: an acceleration limit must act this long
    min_limit_improvement: float = 0.1  # share of the cost the limits must remove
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
    gain: float = math.nan           # measured / commanded, in steady state
    gain_interval: tuple[float, float] = (math.nan, math.nan)
    deadband: float = math.nan       # m/s or rad/s: commands below it do not move the base
    deadband_interval: tuple[float, float] = (math.nan, math.nan)
    smallest_command: float = math.nan   # the smallest nonzero |command| of the run
    saturation_accel: float = math.nan   # unit/s: where speeding up saturates (inf: not
    saturation_decel: float = math.nan   # seen up to demanded_*), braking the same
    demanded_accel: float = math.nan     # unit/s: the most the fit without limits asked
    demanded_decel: float = math.nan     # (speeding up, braking)
    rms_residual: float = math.nan   # m/s or rad/s
    nrms: float = math.nan           # rms residual / std of the measured twist
    r_squared: float = math.nan
    residual_autocorrelation: float = math.nan
    samples: int = 0
    max_accel: float = math.nan      # m/s^2 or rad/s^2: largest |d twist / dt| measured
    cmd_std: float = math.nan
    steps: int = 0                   # command changes counted
    model: str = ''                  # what was fitted, e.g. 'dead time, lag, gain, deadband'
    warning: str = ''                # where the model does not fit exactly: the likely cause

    @property
    def saturates(self) -> bool:
        """Return True if an acceleration limit was found on this axis."""
        return math.isfinite(self.saturation_accel) or math.isfinite(self.saturation_decel)


@dataclass(frozen=True)
class Identification:
    """Both axes and the shared delay (``delay`` NaN when no axis tells it)."""

    linear: AxisFit
    angular: AxisFit
    delay: float = math.nan          # s: shared by both identified axes
    delay_interval: tuple[float, float] = (math.nan, math.nan)
    duration: float = 0.0            # s: the fit window
    grid_step: float = math.nan      # s
    interleaved_commands: int = 0    # commands one plan sender does not send (see module)
    warnings: tuple[str, ...] = field(default_factory=tuple)

    @property
    def axes(self) -> tuple[AxisFit, AxisFit]:
        """Return (linear, angular)."""
        return self.linear, self.angular

    @property
    def identified(self) -> bool:
        """Return True when both axes are identified."""
        return self.linear.identified and self.angular.identified


# --------------------------------------------------------------------------- measures


def count_steps(u: FloatArray, threshold: float) -> int:
    """Return how many times the held command changes by more than ``threshold``."""
    changes = np.abs(np.diff(u))
    return int(np.count_nonzero(changes > threshold))


def twist_known(covariance_diagonal: ArrayLike) -> NDArray[np.bool_]:
    """Return, per sample, whether a twist covariance diagonal entry says it is measured."""
    c = np.asarray(covariance_diagonal, dtype=float)
    return np.isfinite(c) & (c >= 0.0) & (c < UNKNOWN_COVARIANCE)


def accelerations(t: FloatArray, y: FloatArray, window: float) -> tuple[FloatArray, FloatArray]:
    """
    Return ``(dy/dt, speeding up)`` over differences spanning at least ``window`` s.

    ``speeding up`` is True where ``|y|`` grows (or leaves zero).
    """
    if t.size < 2:
        return np.zeros(0), np.zeros(0, dtype=bool)
    spacing = float(np.median(np.diff(t)))
    m = max(1, int(math.ceil(window / max(spacing, 1e-9) / 2.0)))
    if t.size <= 2 * m:
        return np.zeros(0), np.zeros(0, dtype=bool)
    dt = t[2 * m:] - t[:-2 * m]
    ok = dt > 0.0
    rate = (y[2 * m:] - y[:-2 * m])[ok] / dt[ok]
    middle = y[m:-m][ok]
    return rate, rate * middle >= 0.0


def max_acceleration(t: FloatArray, y: FloatArray, window: float) -> float:
    """Return the largest |dy/dt| over differences spanning at least ``window`` s."""
    rate, _ = accelerations(t, y, window)
    return float(np.max(np.abs(rate))) if rate.size else math.nan


def _largest(values: FloatArray) -> float:
    return float(np.max(np.abs(values))) if values.size else math.nan


def _autocorrelation(r: FloatArray) -> float:
    r = r - r.mean()
    denominator = float(r @ r)
    return float(r[:-1] @ r[1:] / denominator) if denominator > 0.0 else 0.0


# --------------------------------------------------------------------------- the fit


@dataclass
class _Profile:
    """A fitted axis' delay and its standard deviation, kept for the shared delay."""

    delay: float
    std: float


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


def _deadband_candidates(levels: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """
    Return the deadbands worth trying and the range of each: ``(middle, low, high)``.

    A deadband between two neighbouring command levels cuts the same commands wherever it
    lies: 0 (nothing cut, up to the smallest level) and the middles of the levels up to
    half the largest, at most ``MAX_DEADBAND_CANDIDATES``.
    """
    if not levels.size:
        return np.zeros(1), np.zeros(1), np.zeros(1)
    index = np.flatnonzero(levels[:-1] <= 0.5 * levels[-1])
    if index.size + 1 > MAX_DEADBAND_CANDIDATES:
        index = index[np.unique(np.linspace(0, index.size - 1,
                                            MAX_DEADBAND_CANDIDATES - 1).astype(int))]
    low = np.concatenate([[0.0], levels[index]])
    high = np.concatenate([[levels[0]], levels[index + 1]])
    middle = np.concatenate([[0.0], (levels[index] + levels[index + 1]) / 2.0])
    return middle, low, high


def _scan_deadband(problem: AxisProblem, delay: float, tau: float,
                   candidates: FloatArray) -> FloatArray:
    u_mid = problem.held_mid(delay)
    return np.array([problem.fit(delay, tau, float(b), u_mid)[0] for b in candidates])


def _refine(problem: AxisProblem, start: tuple[float, float], width: float, h: float,
            s: IdentifySettings) -> tuple[float, float, float]:
    """Return (delay, tau, cost) refined by Nelder-Mead from ``start``."""
    def objective(x: FloatArray) -> float:
        d, tau = float(x[0]), float(x[1])
        if not (s.min_delay <= d <= s.max_delay and 0.0 <= tau <= s.max_time_constant):
            return math.inf
        return problem.cost(d, tau, width)

    d0, tau0 = start
    best = minimize(objective, [d0, tau0], method='Nelder-Mead',
                    options={'xatol': h / 20.0, 'fatol': 1e-12, 'maxiter': 400,
                             'initial_simplex': [[d0, tau0], [min(d0 + h, s.max_delay), tau0],
                                                 [d0, tau0 + max(h, 0.1 * tau0)]]})
    j0 = problem.cost(d0, tau0, width)
    if not float(best.fun) <= j0:
        return d0, tau0, j0
    return float(best.x[0]), float(best.x[1]), float(best.fun)


def _fit_limits(problem: AxisProblem, delay: float, tau: float, gain: float, width: float,
                start: tuple[float, float], s: IdentifySettings) -> Optional[dict]:
    """Return the fit with acceleration limits, or None if the search found nothing."""
    def unpack(x: FloatArray) -> Optional[tuple[float, ...]]:
        d, t, g, inv_up, inv_down = (float(v) for v in x)
        if not (s.min_delay <= d <= s.max_delay and 0.0 <= t <= s.max_time_constant
                and g > 0.0 and inv_up >= 0.0 and inv_down >= 0.0):
            return None
        return (d, t, g, 1.0 / inv_up if inv_up > 0.0 else math.inf,
                1.0 / inv_down if inv_down > 0.0 else math.inf)

    def objective(x: FloatArray) -> float:
        p = unpack(x)
        if p is None:
            return math.inf
        r = problem.predict_limited(p[0], p[1], p[2], width, p[3], p[4])[0] - problem.y
        return float(r @ r)

    x0 = np.array([delay, tau, gain, 1.0 / start[0], 1.0 / start[1]])
    simplex = [x0]
    for i, step in enumerate((2.0 * problem.h, max(0.02, 0.2 * tau), 0.05 * gain,
                              0.3 * x0[3], 0.3 * x0[4])):
        x = x0.copy()
        x[i] += step
        simplex.append(x)
    best = minimize(objective, x0, method='Nelder-Mead',
                    options={'xatol': 1e-4, 'fatol': 1e-12, 'maxiter': 800,
                             'initial_simplex': np.array(simplex)})
    p = unpack(best.x)
    if p is None or not math.isfinite(best.fun):
        return None
    _, up_time, down_time = problem.predict_limited(*p[:3], width, p[3], p[4])
    if max(up_time, down_time) < s.min_saturation_time:
        return None
    # Once more from there: Nelder-Mead in five dimensions stalls on a shrunken simplex.
    x1 = best.x
    steps = 0.1 * np.abs(x1) + np.array([2.0 * problem.h, 1e-3, 1e-3, 1e-3, 1e-3])
    simplex = [x1] + [x1 + np.eye(5)[i] * steps[i] for i in range(5)]
    again = minimize(objective, x1, method='Nelder-Mead',
                     options={'xatol': 1e-4, 'fatol': 1e-12, 'maxiter': 800,
                              'initial_simplex': np.array(simplex)})
    if again.fun < best.fun and unpack(again.x) is not None:
        best = again
        p = unpack(best.x)
        _, up_time, down_time = problem.predict_limited(*p[:3], width, p[3], p[4])
    accel = p[3] if up_time >= s.min_saturation_time else math.inf
    decel = p[4] if down_time >= s.min_saturation_time else math.inf
    return {'delay': p[0], 'time_constant': p[1], 'gain': p[2], 'accel': accel,
            'decel': decel, 'cost': float(best.fun)}


def _linearized_intervals(problem: AxisProblem, fit: dict, width: float, variance: float,
                          inflation: float) -> dict[str, tuple[float, float]]:
    """Return Gauss-Newton 95 % intervals of delay, tau and gain of the limited fit."""
    names = ('delay', 'time_constant', 'gain')
    p0 = [fit[n] for n in names]
    steps = (problem.h, max(1e-3, 0.05 * p0[1]), max(1e-3, 0.01 * p0[2]))
    base = problem.predict_limited(*p0, width, fit['accel'], fit['decel'])[0]
    columns = []
    for i, step in enumerate(steps):
        p = list(p0)
        p[i] += step
        columns.append((problem.predict_limited(*p, width, fit['accel'], fit['decel'])[0]
                        - base) / step)
    jac = np.column_stack(columns)
    cov = np.linalg.pinv(jac.T @ jac) * variance * inflation
    half = math.sqrt(chi2.ppf(CONFIDENCE, 1)) * np.sqrt(np.maximum(np.diag(cov), 0.0))
    return {n: (float(p0[i] - half[i]), float(p0[i] + half[i])) for i, n in enumerate(names)}


def _fit_axis(axis: str, cmd_t: FloatArray, cmd: FloatArray, t: FloatArray, y: FloatArray,
              h: float, s: IdentifySettings) -> tuple[AxisFit, Optional[_Profile]]:
    i = AXES.index(axis)
    unit = UNITS[axis]
    held = held_command(cmd_t, cmd, t, s.cmd_timeout)
    cmd_std = float(np.std(held))
    steps = count_steps(held, max(0.5 * cmd_std, 1e-9)) if cmd_std > 0.0 else 0
    finite = bool(np.all(np.isfinite(y)))
    rate, speeding = accelerations(t, y, s.accel_window) if finite else \
        (np.zeros(0), np.zeros(0, dtype=bool))
    base = {'axis': axis, 'samples': int(t.size), 'cmd_std': cmd_std, 'steps': steps,
            'max_accel': _largest(rate)}
    if not finite:
        return AxisFit(identified=False, reason='the measured twist is NaN', **base), None
    if cmd_std < s.min_cmd_std[i]:
        return AxisFit(identified=False, reason=(
            f'too little excitation: commanded {axis} velocity std {cmd_std:.3g} {unit} '
            f'< {s.min_cmd_std[i]:g} {unit}'), **base), None
    if steps < s.min_steps:
        return AxisFit(identified=False, reason=(
            f'too little excitation: {steps} command steps < {s.min_steps}'), **base), None
    if np.max(np.abs(y)) <= 1e-9:
        return AxisFit(identified=False, reason=(
            f'no measured {axis} twist (all zero) although it was commanded'), **base), None

    problem = AxisProblem(cmd_t, cmd, t, y, h, s.cmd_timeout)
    count = int(math.floor((s.max_delay - s.min_delay) / h + 1e-9)) + 1
    delays = s.min_delay + h * np.arange(count)
    taus = _tau_grid(s.max_time_constant, h)
    levels = problem.levels()
    candidates, band_low, band_high = _deadband_candidates(levels)

    # A coarse grid without deadband (every 4th delay, every 2nd tau), the deadband at its
    # best point, delay and tau refined with it (and again if the refined point prefers
    # another deadband); then the full grid with that deadband, for the profiles and to
    # check that the refined point is its best.
    coarse_delays, coarse_taus = delays[::4], taus[::2]
    coarse = problem.costs(coarse_delays, coarse_taus, 0.0)
    k, j = np.unravel_index(int(np.argmin(coarse)), coarse.shape)
    point = (float(coarse_delays[k]), float(coarse_taus[j]))
    width = float(candidates[int(np.argmin(_scan_deadband(problem, *point, candidates)))])
    for _ in range(2):
        delay, tau, j_min = _refine(problem, point, width, h, s)
        better = float(candidates[int(np.argmin(_scan_deadband(problem, delay, tau,
                                                               candidates)))])
        point = (delay, tau)
        if better == width:
            break
        width = better
    costs = problem.costs(delays, taus, width)
    k, j = np.unravel_index(int(np.argmin(costs)), costs.shape)
    if costs[k, j] < problem.cost(delay, tau, width):
        delay, tau, j_min = _refine(problem, (float(delays[k]), float(taus[j])), width, h, s)
    j_min, gain = problem.fit(delay, tau, width)
    response, _ = problem.basis(delay, tau, width)

    n = int(t.size)
    y_var = float(np.var(y))
    residual = problem.predict(delay, tau, gain, width) - y
    rho = min(max(_autocorrelation(residual), 0.0), 0.999)
    n_eff = max(2.0, n * (1.0 - rho) / (1.0 + rho))
    margin = chi2.ppf(CONFIDENCE, 1) * j_min / n_eff
    threshold = j_min + margin
    delay_profile = _refined_profile(costs, delays, taus, j_min + 50.0 * margin,
                                     lambda d, tau_: problem.cost(d, tau_, width))
    tau_profile = _refined_profile(costs.T, taus, delays, j_min + 50.0 * margin,
                                   lambda tau_, d: problem.cost(d, tau_, width))
    delay_iv = _interval(delays, delay_profile, threshold, delay, h, s.min_delay,
                         s.max_delay)
    tau_iv = _interval(taus, tau_profile, threshold, tau, 0.0, 0.0, s.max_time_constant)
    # Widen to the neighbouring grid taus: the grid is coarse there.
    lo_index = int(np.searchsorted(taus, tau_iv[0], side='left'))
    hi_index = int(np.searchsorted(taus, tau_iv[1], side='right'))
    tau_iv = (min(tau, float(taus[max(lo_index - 1, 0)])),
              max(tau, float(taus[min(hi_index, taus.size - 1)])))
    norm = float(response @ response)
    gain_half = math.sqrt(margin / norm) if norm > 0.0 else math.inf
    gain_iv = (gain - gain_half, gain + gain_half)
    inside = _scan_deadband(problem, delay, tau, candidates) <= threshold
    inside[int(np.argmin(np.abs(candidates - width)))] = True
    band_iv = (float(band_low[inside].min()), float(band_high[inside].max()))

    # Demanded accelerations: the unlimited model's largest change, speeding up and braking.
    grid_twist = problem.predict_grid(delay, tau, gain, width)
    change = np.diff(grid_twist) / h
    growing = change * grid_twist[:-1] >= 0.0
    demanded = (_largest(change[growing]), _largest(change[~growing]))
    measured = (_largest(rate[speeding]), _largest(rate[~speeding]))
    limits = (math.inf, math.inf)
    model = 'dead time, lag, gain, deadband'
    warning = ''
    # The limits are tried where the run measured less acceleration than the fit without
    # them asks for (somewhere: speeding up or braking).
    short = [m < SATURATED * d for m, d in zip(measured, demanded)]
    if all(math.isfinite(m) and m > 0.0 for m in measured) and any(short):
        limited = _fit_limits(problem, delay, tau, gain, width, measured, s)
        if limited is not None and (math.isfinite(limited['accel'])
                                    or math.isfinite(limited['decel'])):
            j_lim = limited['cost']
            significant = j_min - j_lim > chi2.ppf(CONFIDENCE, 2) * j_lim / n_eff
            if significant and j_lim <= (1.0 - s.min_limit_improvement) * j_min:
                accel, decel = limited['accel'], limited['decel']
                residual = problem.predict_limited(
                    limited['delay'], limited['time_constant'], limited['gain'], width,
                    accel, decel)[0] - y
                j_min = float(residual @ residual)
                rho = min(max(_autocorrelation(residual), 0.0), 0.999)
                n_eff = max(2.0, n * (1.0 - rho) / (1.0 + rho))
                ivs = _linearized_intervals(problem, limited, width, j_min / n,
                                            n / n_eff)
                delay, tau, gain = (limited['delay'], limited['time_constant'],
                                    limited['gain'])
                # Widened by the grid step: the simulation's resolution, which the
                # linearization does not see.
                delay_iv = (max(s.min_delay, ivs['delay'][0] - h),
                            min(s.max_delay, ivs['delay'][1] + h))
                tau_iv = (max(0.0, ivs['time_constant'][0] - h),
                          min(s.max_time_constant, ivs['time_constant'][1] + h))
                gain_iv = ivs['gain']
                limits = (accel, decel)
                model += ', acceleration limit'
                where = [f'{value:.2g} {unit}² {what}' for value, what in
                         ((accel, 'speeding up'), (decel, 'braking')) if math.isfinite(value)]
                warning = (f'acceleration-limited: the {axis} axis saturates at about '
                           f'{" and ".join(where)} (the dead time and lag alone do not fit '
                           'it: torque-limited motors or a velocity smoother)')
    variance = j_min / n
    r_squared = 1.0 - variance / y_var if y_var > 0.0 else math.nan
    nrms = math.sqrt(variance / y_var) if y_var > 0.0 else math.nan
    if rho > s.max_residual_autocorrelation and nrms > s.max_unexplained:
        warning = (warning + '; ' if warning else '') + (
            f'the {axis} residuals stay structured (lag-1 autocorrelation {rho:.2f}, '
            f'normalized RMS {nrms:.3f}): the base is not exactly this model (a filtered '
            'twist reads as extra dead time; or a limit or a second command source this run '
            'does not separate)')
    fit = {'delay': delay, 'delay_interval': delay_iv, 'time_constant': tau,
           'time_constant_interval': tau_iv, 'gain': gain, 'gain_interval': gain_iv,
           'deadband': width, 'deadband_interval': band_iv,
           'smallest_command': float(levels[0]) if levels.size else math.nan,
           'saturation_accel': limits[0], 'saturation_decel': limits[1],
           'demanded_accel': demanded[0], 'demanded_decel': demanded[1],
           'rms_residual': math.sqrt(variance), 'nrms': nrms, 'r_squared': r_squared,
           'residual_autocorrelation': rho, 'model': model, 'warning': warning, **base}
    reason = ''
    if not r_squared >= s.min_r_squared:
        reason = (f'the model explains too little of the measured {axis} twist '
                  f'(R² {r_squared:.2f} < {s.min_r_squared:g})')
    elif delay_iv[1] >= s.max_delay - 1e-9 or delay_iv[0] <= s.min_delay + 1e-9:
        reason = (f'the delay is not bounded within the search range {s.min_delay:g} .. '
                  f'{s.max_delay:g} s')
    elif tau_iv[1] >= s.max_time_constant - 1e-9:
        reason = (f'the time constant is not bounded within the search range (interval '
                  f'reaches {s.max_time_constant:g} s)')
    elif not gain_iv[0] > 0.0:
        reason = (f'the gain is not bounded away from 0 (95 % {gain_iv[0]:.3g} .. '
                  f'{gain_iv[1]:.3g})')
    half = (delay_iv[1] - delay_iv[0]) / 2.0
    profile = _Profile(delay=delay, std=max(half, 1e-6) / math.sqrt(chi2.ppf(CONFIDENCE, 1)))
    return AxisFit(identified=not reason, reason=reason, **fit), (None if reason else profile)


def identify(cmd_t: ArrayLike, cmd: ArrayLike, odom_t: ArrayLike, twist: ArrayLike,
             settings: IdentifySettings = IdentifySettings(),
             twist_covariance: Optional[ArrayLike] = None,
             window: tuple[Optional[float], Optional[float]] = (None, None)) -> Identification:
    """
    Fit dead time, lag, gain, deadband and acceleration limits of both axes to a run.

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
    in_window = (cmd_t >= start) & (cmd_t <= end)
    foreign = int(np.count_nonzero(interleaved_commands(cmd[in_window])))
    if foreign:
        warnings.append(
            f'{foreign} of {int(np.count_nonzero(in_window))} commands leave the value of '
            'the one before and the next goes back to it: excite does not send such '
            'commands, another publisher on the command topic did (a controller left '
            'running?); the fit is of what the base received, not of the excitation plan')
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
                              interleaved_commands=foreign, warnings=tuple(warnings))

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
        if fit.warning:
            warnings.append(fit.warning)

    delay, delay_iv = math.nan, (math.nan, math.nan)
    used = [p for p in profiles if p is not None]
    if used:
        weights = np.array([1.0 / p.std ** 2 for p in used])
        delay = float(np.average([p.delay for p in used], weights=weights))
        half = math.sqrt(chi2.ppf(CONFIDENCE, 1)) / math.sqrt(float(weights.sum()))
        delay_iv = (max(s.min_delay, delay - half), min(s.max_delay, delay + half))
    return Identification(fits[0], fits[1], delay=delay, delay_interval=delay_iv,
                          duration=duration, grid_step=h, interleaved_commands=foreign,
                          warnings=tuple(warnings))
