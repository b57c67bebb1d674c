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
The search space: which MpcConfig values a trial sets, and within which bounds.

Dimensions (an Optuna parameter each, named after the MpcConfig field they set):

=====================  ==================  ==============================================
name                   default bounds      sets
=====================  ==================  ==============================================
state_weights.xy       0.1 .. 1000, log    ``state_weights[0]`` and ``[1]`` (x and y alike:
                                           the world frame's axes are not the path's)
state_weights.yaw      0.01 .. 100, log    ``state_weights[2]``
input_weights.v        0.001 .. 10, log    ``input_weights[0]``
input_weights.w        0.001 .. 10, log    ``input_weights[1]``
terminal_weight        0.1 .. 100, log     ``terminal_weight``
horizon                5 .. 40 (integer)   ``horizon``
desired_linear_vel     not searched        ``desired_linear_vel`` (give bounds to search it)
=====================  ==================  ==============================================

A ``--space`` YAML file changes any of them: ``NAME: {low: L, high: H, log: true|false}``
(bounds; ``log`` defaults to the default's, or false), ``NAME: VALUE`` (fixed at that value)
or ``NAME: null`` (not searched: the params file's value).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, Optional


from mpc_follower.core.config import MpcConfig
from mpc_follower.tools.tune.inputs import InputError, read_yaml_mapping


@dataclass(frozen=True)
class Dimension:
    """One searched value: its name, bounds, scale and whether it is an integer."""

    name: str
    low: float
    high: float
    log: bool = False
    integer: bool = False


DEFAULT_DIMENSIONS = (
    Dimension('state_weights.xy', 0.1, 1000.0, log=True),
    Dimension('state_weights.yaw', 0.01, 100.0, log=True),
    Dimension('input_weights.v', 0.001, 10.0, log=True),
    Dimension('input_weights.w', 0.001, 10.0, log=True),
    Dimension('terminal_weight', 0.1, 100.0, log=True),
    Dimension('horizon', 5, 40, integer=True),
)
NAMES = tuple(d.name for d in DEFAULT_DIMENSIONS) + ('desired_linear_vel',)


@dataclass(frozen=True)
class SearchSpace:
    """The searched dimensions and the values fixed by the space file."""

    dimensions: tuple[Dimension, ...]
    fixed: Mapping[str, float]

    def suggest(self, trial: Any) -> dict[str, float]:
        """Ask an Optuna trial for one value per dimension; return every set value."""
        values = dict(self.fixed)
        for d in self.dimensions:
            if d.integer:
                values[d.name] = trial.suggest_int(d.name, int(d.low), int(d.high),
                                                   log=d.log)
            else:
                values[d.name] = trial.suggest_float(d.name, d.low, d.high, log=d.log)
        return values

    def contains(self, values: Mapping[str, float]) -> bool:
        """Whether the searched values lie within the bounds (the defaults, for trial 0)."""
        return all(d.low <= values[d.name] <= d.high for d in self.dimensions)

    def describe(self) -> str:
        """One line per dimension."""
        lines = [f'  {d.name:<20} {d.low:g} .. {d.high:g}' + (' log' if d.log else '')
                 + (' integer' if d.integer else '') for d in self.dimensions]
        lines += [f'  {name:<20} fixed at {value:g}' for name, value in self.fixed.items()]
        return '\n'.join(lines)


def values_of(cfg: MpcConfig) -> dict[str, float]:
    """Return the space's values of a configuration (every name in ``NAMES``)."""
    return {'state_weights.xy': cfg.state_weights[0], 'state_weights.yaw': cfg.state_weights[2],
            'input_weights.v': cfg.input_weights[0], 'input_weights.w': cfg.input_weights[1],
            'terminal_weight': cfg.terminal_weight, 'horizon': cfg.horizon,
            'desired_linear_vel': cfg.desired_linear_vel}


def apply(base: MpcConfig, values: Mapping[str, float]) -> MpcConfig:
    """Return ``base`` with the space's values set (``ValueError`` if MpcConfig refuses)."""
    v = {**values_of(base), **values}
    return base.replace(
        state_weights=(v['state_weights.xy'], v['state_weights.xy'], v['state_weights.yaw']),
        input_weights=(v['input_weights.v'], v['input_weights.w']),
        terminal_weight=v['terminal_weight'], horizon=int(round(v['horizon'])),
        desired_linear_vel=v['desired_linear_vel'])


def _dimension(name: str, entry: Mapping[str, Any], default: Optional[Dimension],
               source: str) -> Dimension:
    unknown = set(entry) - {'low', 'high', 'log'}
    if unknown or 'low' not in entry or 'high' not in entry:
        raise InputError(f'{source}: {name}: expected {{low: L, high: H[, log: true]}}')
    try:
        low, high = float(entry['low']), float(entry['high'])
    except (TypeError, ValueError):
        raise InputError(f'{source}: {name}: low and high must be numbers') from None
    log = bool(entry.get('log', default.log if default else False))
    integer = name == 'horizon'
    if not (math.isfinite(low) and math.isfinite(high)) or low > high:
        raise InputError(f'{source}: {name}: need finite low <= high, got {low}, {high}')
    if log and low <= 0.0:
        raise InputError(f'{source}: {name}: a log scale needs low > 0, got {low}')
    if integer and (low != int(low) or high != int(high)):
        raise InputError(f'{source}: horizon: bounds must be integers')
    return Dimension(name, low, high, log, integer)


def load_space(path: Optional[Path], base: MpcConfig) -> SearchSpace:
    """Return the default space changed by the ``--space`` file (None: the default)."""
    dims = {d.name: d for d in DEFAULT_DIMENSIONS}
    fixed: dict[str, float] = {}
    source = str(path)
    if path is not None:
        for name, entry in read_yaml_mapping(path, 'dimensions').items():
            if name not in NAMES:
                raise InputError(f'{path}: {name}: not a dimension; choose among '
                                 f'{", ".join(NAMES)}')
            if entry is None:
                dims.pop(name, None)
            elif isinstance(entry, Mapping):
                dims[name] = _dimension(name, entry, dims.get(name), source)
            elif isinstance(entry, (int, float)) and not isinstance(entry, bool):
                dims.pop(name, None)
                fixed[name] = float(entry)
            else:
                raise InputError(f'{path}: {name}: expected bounds, a value or null')
    space = SearchSpace(tuple(dims.values()), fixed)
    # Both ends of every bound must make a configuration MpcConfig accepts.
    for d in space.dimensions:
        for value in (d.low, d.high):
            try:
                apply(base, {**fixed, d.name: value})
            except ValueError as exc:
                raise InputError(f'{source}: {d.name} = {value:g}: {exc}') from None
    try:
        apply(base, fixed)
    except ValueError as exc:
        raise InputError(f'{source}: {exc}') from None
    return space
