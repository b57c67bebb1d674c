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
``format_quantity``: a measured figure as text, in a unit that suits its size.

Lengths (given in m) print in mm below 1 cm, in cm below 1 m and in m above; times (given in
s) in ms below 1 s and in s above; angles (given in rad) in degrees. Every figure has three
significant digits (all the digits before the point of a larger one) and at most three
decimals, never an exponent: what rounds to zero at three decimals but is not zero prints as
``< 0.001`` of the smallest unit.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

# Base unit -> (the factor to a smaller unit, its name, the base value from which it is used)
# from the largest to the smallest unit.
_SCALES: dict[str, tuple[tuple[float, str, float], ...]] = {
    'm': ((1.0, 'm', 1.0), (100.0, 'cm', 0.01), (1000.0, 'mm', 0.0)),
    's': ((1.0, 's', 1.0), (1000.0, 'ms', 0.0)),
    'rad': ((180.0 / math.pi, 'deg', 0.0),),
}
_MAX_DECIMALS = 3


def format_quantity(value: Optional[float | int | bool], unit: str = '',
                    digits: int = 3) -> str:
    """
    Return a figure as text with its unit: ``'12.0 cm'``, ``'< 0.001 ms'``, ``'192 s'``.

    ``value`` is in the base unit ``unit``: ``'m'`` (printed in mm, cm or m), ``'s'`` (ms or
    s), ``'rad'`` (deg), or any other unit (``'Hz'``, ``'m/s'``, ``''``...), printed as it
    is. It has ``digits`` significant digits (at most three decimals, no exponent). None or
    a non-finite value prints as ``'-'``, a bool as ``'yes'``/``'no'``, an integer in a
    unit without scales (a count) exactly.
    """
    if value is None:
        return '-'
    if isinstance(value, (bool, np.bool_)):
        return 'yes' if value else 'no'
    scales = _SCALES.get(unit)
    if isinstance(value, (int, np.integer)) and scales is None:
        return _with_unit(str(int(value)), unit)
    number = float(value)
    if not math.isfinite(number):
        return '-'
    if number == 0.0:
        return _with_unit('0', scales[0][1] if scales else unit)
    factor, shown = 1.0, unit
    if scales is not None:
        rounded = abs(float(f'{number:.{digits}g}'))
        factor, shown = next((f, name) for f, name, lowest in scales if rounded >= lowest)
    scaled = number * factor
    magnitude = abs(float(f'{scaled:.{digits}g}'))
    decimals = min(_MAX_DECIMALS, max(0, digits - 1 - math.floor(math.log10(magnitude))))
    text = f'{scaled:.{decimals}f}'
    if float(text) == 0.0:
        text = '< 0.001' if scaled > 0.0 else '> -0.001'
    return _with_unit(text, shown)


def _with_unit(text: str, unit: str) -> str:
    return f'{text} {unit}' if unit else text
