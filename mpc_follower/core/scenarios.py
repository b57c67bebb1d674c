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
Named closed-loop scenarios: a path, a start pose, a configuration and a duration.

Shared by the tests, the benchmark and the demo so that they all run the same problems.
``OBSTACLE_SCENARIO_NAMES`` are for the demo's simulator only (the sim's obstacles and
laser; the in-process closed loop has no scan).
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from mpc_follower.core import paths
from mpc_follower.core.config import MpcConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Scenario:
    """A closed-loop run to reproduce."""

    name: str
    description: str
    path_shape: str          # a core.paths name (the path publisher's `shape`)
    path: FloatArray         # (M, 2) or (M, 3)
    start: tuple[float, float, float]
    config: MpcConfig
    duration: float          # s of simulated time that is ample to reach the goal
    settle_time: float       # s after which the robot is expected on the path
    # The demo's sim: obstacles (the sim's `obstacles` parameter, JSON) and other parameters.
    obstacles: str = ''
    sim_params: tuple[tuple[str, Any], ...] = ()
    # s of simulated time the robot stands blocked before the demo takes the obstacles away.
    clear_after_blocked: float | None = None


# A laser that sees all around (the sim's is 270 degrees): reversing needs to see behind, and
# so does a start facing away from the path (the turn towards it sweeps ground behind a
# 270-degree laser, which counts as occupied: the robot would wait until its plan no longer
# does; 2.1 s at the seed's start).
FULL_CIRCLE_LASER = (('scan_angle_min', -math.pi), ('scan_angle_max', math.pi * (1 - 1 / 360)),
                     ('scan_beams', 720))


def seed_config() -> MpcConfig:
    """
    Return the controller of docs/method.md's sine run: N = 6, Q = diag(1e3, 1e3, 1), R = I.

    With a smooth start (issue 16): the reference closes the 0.25 m offset in about 1 s
    (``path_approach_time``) and |v| stays within 1.5x the reference speed
    (``reference_speed_ratio``); without them these weights cut to the path at 2.2x the
    desired speed, arrive 0.7 rad off its heading and stop dead (docs/method.md).
    """
    return MpcConfig(horizon=6, controller_frequency=20.0, desired_linear_vel=0.09,
                     min_linear_vel=0.0, max_linear_vel=0.2, max_angular_vel=math.pi / 6.0,
                     state_weights=(1e3, 1e3, 1.0), input_weights=(1.0, 1.0),
                     path_approach_time=1.0, reference_speed_ratio=1.5)


def make_scenario(name: str) -> Scenario:
    """Build a named scenario (see ``SCENARIO_NAMES``)."""
    if name == 'seed':
        return Scenario(
            'seed', 'the sine-wave run of the original method description (docs/method.md): '
            'y = sin(x), x in [0, 14.4], 0.09 m/s, start (0, 0.25, pi/2)', 'sine',
            paths.sine_path(), (0.0, 0.25, math.pi / 2.0), seed_config(), 250.0, 20.0,
            sim_params=FULL_CIRCLE_LASER)
    if name == 'figure_eight':
        return Scenario('figure_eight', 'a self-crossing figure-eight at 0.5 m/s, N = 20',
                        'figure_eight', paths.figure_eight(), (0.0, 0.0, math.pi / 4.0),
                        MpcConfig(), 60.0, 3.0)
    if name == 'square':
        return Scenario('square', 'a 3 m square with 90 degree corners at 0.5 m/s', 'square',
                        paths.square(), (0.0, 0.0, 0.0), MpcConfig(), 60.0, 3.0)
    if name == 'far_start':
        return Scenario('far_start', 'a straight line, the robot 2.5 m off it facing backwards',
                        'straight_line', paths.straight_line(length=8.0),
                        (0.0, 2.5, math.pi), MpcConfig(), 60.0, 10.0,
                        sim_params=FULL_CIRCLE_LASER)
    if name == 'cusp':
        return Scenario('cusp', 'forward 3 m, then backwards along a quarter circle '
                        '(allow_reversing)', 'cusp', paths.cusp_path(), (0.0, 0.0, 0.0),
                        MpcConfig(allow_reversing=True), 60.0, 2.0,
                        sim_params=FULL_CIRCLE_LASER)
    if name == 'obstacle':
        box = {'type': 'box', 'x': 3.0, 'y': 0.0, 'width': 0.3, 'height': 0.6, 'yaw': 0.0}
        return Scenario('obstacle', 'a 6 m line at 0.5 m/s with a box across it at 3 m: the '
                        'robot stops before it; the box is taken away 3 s later and the robot '
                        'goes on', 'straight_line', paths.straight_line(length=6.0),
                        (0.0, 0.0, 0.0), MpcConfig(), 60.0, 3.0,
                        obstacles=json.dumps([box]), clear_after_blocked=3.0)
    raise ValueError(f'unknown scenario {name!r}; choose one of '
                     f'{SCENARIO_NAMES + OBSTACLE_SCENARIO_NAMES}')


SCENARIO_NAMES = ('seed', 'figure_eight', 'square', 'far_start', 'cusp')
OBSTACLE_SCENARIO_NAMES = ('obstacle',)
