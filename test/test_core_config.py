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

"""MpcConfig: defaults, validation with reasons, immutability."""

import dataclasses
import math

import pytest

from mpc_follower.core import MpcConfig


def test_defaults_are_valid_and_every_field_is_described():
    cfg = MpcConfig()
    assert cfg.dt == pytest.approx(1.0 / cfg.controller_frequency)
    described = {d['name']: d for d in MpcConfig.describe()}
    assert set(described) == {f.name for f in dataclasses.fields(MpcConfig)}
    assert all(d['description'] for d in described.values())


def test_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        MpcConfig().horizon = 3


@pytest.mark.parametrize('changes, field', [
    ({'horizon': 1}, 'horizon'),
    ({'horizon': 2.5}, 'horizon'),
    ({'controller_frequency': 0.0}, 'controller_frequency'),
    ({'controller_frequency': math.nan}, 'controller_frequency'),
    ({'desired_linear_vel': 0.0}, 'desired_linear_vel'),
    ({'desired_linear_vel': 2.0}, 'desired_linear_vel'),
    ({'max_linear_vel': -1.0}, 'max_linear_vel'),
    ({'min_linear_vel': 0.8, 'desired_linear_vel': 0.5}, 'desired_linear_vel'),
    ({'min_linear_vel': 2.0}, 'min_linear_vel'),
    ({'max_angular_vel': 0.0}, 'max_angular_vel'),
    ({'max_linear_accel': math.inf}, 'max_linear_accel'),
    ({'state_weights': (1.0, 2.0)}, 'state_weights'),
    ({'state_weights': (1.0, 2.0, -1.0)}, 'state_weights'),
    ({'state_weights': (0.0, 0.0, 1.0)}, 'state_weights'),
    ({'state_weights': 'abc'}, 'state_weights'),
    ({'input_weights': (0.0, 1.0)}, 'input_weights'),
    ({'terminal_weight': -1.0}, 'terminal_weight'),
    ({'xy_goal_tolerance': -0.1}, 'xy_goal_tolerance'),
    ({'xy_goal_tolerance': 0.0}, 'xy_goal_tolerance'),
    ({'allow_reversing': 'yes'}, 'allow_reversing'),
    ({'max_wheel_speed': 1.0, 'wheel_separation': 0.0}, 'wheel_separation'),
    ({'path_resolution': 0.0}, 'path_resolution'),
    ({'solver_eps': 1.0}, 'solver_eps'),
])
def test_invalid_values_are_refused_with_the_field_named(changes, field):
    with pytest.raises(ValueError, match=f'^{field}: '):
        MpcConfig(**changes)


def test_replace_validates_and_leaves_the_original_alone():
    cfg = MpcConfig()
    new = cfg.replace(horizon=30, state_weights=[1, 2, 3])
    assert new.horizon == 30 and new.state_weights == (1.0, 2.0, 3.0)
    assert cfg.horizon == 20
    with pytest.raises(ValueError, match='^bogus: '):
        cfg.replace(bogus=1)
    with pytest.raises(ValueError, match='^horizon: '):
        cfg.replace(horizon=0)


def test_from_mapping_round_trip():
    cfg = MpcConfig(horizon=7, allow_reversing=True)
    assert MpcConfig.from_mapping(cfg.as_dict()) == cfg


def test_reversing_lowers_the_speed_bound():
    assert MpcConfig().v_lower == 0.0
    assert MpcConfig(allow_reversing=True, max_linear_vel=0.7).v_lower == -0.7
