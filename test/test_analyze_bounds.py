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

"""``analyze``'s bounds are on the commands sent: the planned bounds over the gain."""

import numpy as np
import pytest

from mpc_follower.tools.analysis.metrics import bound_violations, resolve_bounds

DIAGNOSTICS = [{'max_linear_vel': '0.5', 'min_linear_vel': '0.0', 'max_angular_vel': '2.5',
                'linear_gain': '0.8', 'angular_gain': '0.8'}]


def test_a_gain_below_one_raises_the_bound_on_the_command_sent():
    bounds = resolve_bounds(DIAGNOSTICS, {})
    assert bounds['max_linear_vel'] == pytest.approx(0.625)
    assert bounds['max_angular_vel'] == pytest.approx(3.125)
    assert bounds['linear_gain'] == pytest.approx(0.8)
    # 0.6 m/s sent makes 0.48 m/s on this base, within the planned 0.5: not beyond.
    sent = np.array([[0.6, 3.0], [0.65, 0.0], [0.1, -3.2]])
    viol = bound_violations(sent, bounds)
    assert (viol['linear'], viol['angular'], viol['total']) == (1, 1, 2)


def test_without_gains_the_bounds_are_the_planned_ones():
    plain = [{k: v for k, v in DIAGNOSTICS[0].items() if not k.endswith('_gain')}]
    bounds = resolve_bounds(plain, {})
    assert (bounds['max_linear_vel'], bounds['linear_gain']) == (0.5, 1.0)
    # Given values win over the diagnostics, the gains included.
    given = resolve_bounds(DIAGNOSTICS, {'max_linear_vel': 1.0, 'linear_gain': 0.5})
    assert given['max_linear_vel'] == pytest.approx(2.0)
    assert given['source'] == 'diagnostics + options'
