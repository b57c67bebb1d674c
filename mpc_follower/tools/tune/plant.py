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
The plants a trial runs on: the drive train's values and their 95 % intervals, sampled.

A plant is a ``core.sim.SimParams``; which fields exist is read from that dataclass, so
whatever the sim models (dead time, lags, and gains, deadbands and per-axis delays where it
has them) can be given. The nominal plant takes the params file's drive-train values (what
the controller is told, e.g. what ``identify`` measured), then the ``--plant`` file's and the
``--plant-value`` flags' values. A field given with an interval is varied: plant 0 is the
nominal one, the others a Latin hypercube over the intervals (uniform within each), drawn
once from the seed, so that every trial runs the same plants (common random numbers: two
trials differ by their parameters only). Noise, where the plant has any, is seeded per plant.

``--plant`` file: ``NAME: VALUE`` or ``NAME: {value: V, interval: [LO, HI]}`` per SimParams
field. ``--plant-value NAME=V`` or ``NAME=V,LO,HI``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from mpc_follower.core.sim import SimParams
from mpc_follower.tools.tune.inputs import InputError, read_yaml_mapping

# The controller's drive-train parameters that are also the plant's (same names), those of
# them that this version of core.sim has.
DRIVE_TRAIN_NAMES = tuple(
    name for name in ('input_delay', 'linear_time_constant', 'angular_time_constant',
                      'linear_gain', 'angular_gain', 'linear_deadband', 'angular_deadband',
                      'linear_delay', 'angular_delay')
    if name in {f.name for f in dataclasses.fields(SimParams)})
SIM_FIELDS = {f.name: f for f in dataclasses.fields(SimParams)}


@dataclass(frozen=True)
class PlantSpec:
    """The nominal plant's values and the varied fields' 95 % intervals."""

    values: Mapping[str, Any]                          # SimParams field -> nominal value
    intervals: Mapping[str, tuple[float, float]]       # varied field -> (lo, hi)

    def nominal(self) -> SimParams:
        """Return the nominal plant."""
        return SimParams(**dict(self.values))

    def describe(self) -> str:
        """One line: each value, with its interval where varied."""
        parts = []
        for name, value in self.values.items():
            iv = self.intervals.get(name)
            parts.append(f'{name} {value:g}' + (f' [{iv[0]:g}, {iv[1]:g}]' if iv else '')
                         if isinstance(value, (int, float)) else f'{name} {value}')
        return ', '.join(parts) or 'the ideal unicycle'


def _number(value: Any, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise InputError(f'{what}: must be a finite number, got {value!r}')
    return float(value)


def _entry(name: str, value: Any, source: str, values: dict, intervals: dict) -> None:
    if name not in SIM_FIELDS:
        raise InputError(f'{source}: {name}: not a plant field; the sim has '
                         f'{", ".join(SIM_FIELDS)}')
    if isinstance(value, Mapping):
        unknown = set(value) - {'value', 'interval'}
        if unknown or 'value' not in value:
            raise InputError(f'{source}: {name}: expected {{value: V, interval: [LO, HI]}}')
        nominal = _number(value['value'], f'{source}: {name}')
        values[name] = nominal
        if value.get('interval') is not None:
            iv = value['interval']
            if not isinstance(iv, (list, tuple)) or len(iv) != 2:
                raise InputError(f'{source}: {name}: interval must be [LO, HI]')
            lo, hi = (_number(v, f'{source}: {name}: interval') for v in iv)
            if not lo <= nominal <= hi:
                raise InputError(f'{source}: {name}: the interval [{lo:g}, {hi:g}] must hold '
                                 f'the value {nominal:g}')
            if hi > lo:
                intervals[name] = (lo, hi)
            else:
                intervals.pop(name, None)
    else:
        values[name] = value
        intervals.pop(name, None)


def parse_plant_value(text: str) -> tuple[str, Any]:
    """Parse ``NAME=V`` or ``NAME=V,LO,HI`` into a ``--plant`` file entry."""
    name, sep, rest = text.partition('=')
    numbers = rest.split(',')
    try:
        parsed = [float(v) for v in numbers]
    except ValueError:
        parsed = []
    if not sep or not name.strip() or len(parsed) not in (1, 3):
        raise InputError(f'--plant-value {text!r}: expected NAME=VALUE or NAME=VALUE,LO,HI')
    if len(parsed) == 1:
        return name.strip(), parsed[0]
    return name.strip(), {'value': parsed[0], 'interval': parsed[1:]}


def plant_spec(told: Mapping[str, Any], plant_file: Optional[Path] = None,
               flags: Sequence[str] = ()) -> PlantSpec:
    """
    Build the plant: the drive train ``told`` (params file), then the file, then the flags.

    Raises ``InputError`` for an unknown field, a bad interval or values SimParams refuses.
    """
    values: dict[str, Any] = {k: v for k, v in told.items() if k in DRIVE_TRAIN_NAMES}
    intervals: dict[str, tuple[float, float]] = {}
    if plant_file is not None:
        for name, value in read_yaml_mapping(plant_file, 'plant fields').items():
            _entry(str(name), value, str(plant_file), values, intervals)
    for text in flags:
        name, value = parse_plant_value(text)
        _entry(name, value, '--plant-value', values, intervals)
    spec = PlantSpec(values, intervals)
    try:
        spec.nominal()
        for name, (lo, hi) in intervals.items():
            SimParams(**{**values, name: lo})
            SimParams(**{**values, name: hi})
    except (TypeError, ValueError) as exc:
        raise InputError(f'plant: {exc}') from None
    return spec


def sample_plants(spec: PlantSpec, count: int, seed: int) -> tuple[SimParams, ...]:
    """
    Return ``count`` plants: the nominal one, then a Latin hypercube over the intervals.

    Without intervals every plant would be the same: one plant is returned then. Plants
    with noise get seeds ``seed + i`` unless the spec fixes one.
    """
    rng = np.random.default_rng(seed)
    names = sorted(spec.intervals)
    n = max(1, count) if names else 1
    cells = np.column_stack([rng.permutation(n - 1) for _ in names]) if names and n > 1 \
        else np.zeros((max(n - 1, 0), len(names)))
    unit = (cells + rng.random(cells.shape)) / max(n - 1, 1)
    plants = []
    for i in range(n):
        values = dict(spec.values)
        if i > 0:
            for j, name in enumerate(names):
                lo, hi = spec.intervals[name]
                values[name] = float(lo + unit[i - 1, j] * (hi - lo))
        if 'seed' in SIM_FIELDS and values.get('seed') is None:
            values['seed'] = seed + i
        plants.append(SimParams(**values))
    return tuple(plants)
