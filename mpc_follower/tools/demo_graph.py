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
What ``demo`` runs: the scenario, each node's parameters, the topics recorded.

``demo_scenario`` gives a scenario of ``DEMO_SCENARIOS`` (the core's, and the demo's own
``map_frame``) and the path publisher's values for it; ``controller_config`` merges a
``--params-file`` into the scenario's configuration (validated before anything starts);
``node_specs`` gives each node of ``mpc_follower.graph`` its parameters for the run (the sim
is the clock, every other node follows it). Imports no ROS module.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np
import yaml

from mpc_follower import graph
from mpc_follower.core.config import MpcConfig
from mpc_follower.core.scenarios import (make_scenario, OBSTACLE_SCENARIO_NAMES, Scenario,
                                         SCENARIO_NAMES)

CONTROLLER_NODE = graph.CONTROLLER.name
RECORDED_TOPICS = ['/odom', '/path', '/cmd_vel', f'/{CONTROLLER_NODE}/predicted_path',
                   f'/{CONTROLLER_NODE}/reference_path', '/diagnostics']
PATH_TOPIC = '/path'
# Topics the recorder must be subscribed to before the path publisher starts (the robot
# moves once the controller has a path): all but the latched path.
START_TOPICS = tuple(t for t in RECORDED_TOPICS if t != '/path')
# Recorded too, once they have a publisher (the sim's world: its laser, obstacles, mounting).
WORLD_TOPICS = ['/scan', '/unicycle_sim/obstacles', '/tf_static']
# s (wall) the sim holds its clock for a late command at most (then it runs on until the
# next one): a controller starved that long is still there; one that died ends the run anyway.
PACING_TIMEOUT = 5.0
# The core's scenarios (with obstacles: for the sim only), and the demo's own: the
# figure-eight in the map frame, corrected.
DEMO_SCENARIOS = (*SCENARIO_NAMES, *OBSTACLE_SCENARIO_NAMES, 'map_frame')


class DemoError(RuntimeError):
    """The demo cannot run (bad option, a node failed or never came up)."""


# --------------------------------------------------------------------------- parameters


def demo_scenario(name: str) -> tuple[Scenario, dict[str, Any]]:
    """
    Return a scenario of ``DEMO_SCENARIOS`` and the path publisher's own values for it.

    ``map_frame``: the figure-eight in ``map``, ``map -> odom`` corrected half-way through
    the expected run (path length / desired_linear_vel, on the path publisher's clock, which
    starts when the robot does).
    """
    if name != 'map_frame':
        return make_scenario(name), {}
    base = make_scenario('figure_eight')
    length = float(np.sum(np.hypot(*np.diff(base.path[:, :2], axis=0).T)))
    run_time = length / base.config.desired_linear_vel
    scenario = dataclasses.replace(
        base, name='map_frame',
        description=f'{base.description}, the path in {graph.MAP_FRAME} (map -> odom from '
                    f'the path publisher), corrected by {list(graph.MAP_CORRECTION)} after '
                    f'{0.5 * run_time:.1f} s')
    return scenario, graph.map_frame(round(0.5 * run_time, 3))


def params_file_values(path: Path, node: str = CONTROLLER_NODE) -> dict[str, Any]:
    """Return the parameters a ROS params file gives node ``node`` (``/**`` and by name)."""
    try:
        document = yaml.safe_load(Path(path).read_text(encoding='utf-8'))
    except (OSError, yaml.YAMLError) as exc:
        raise DemoError(f'--params-file {path}: {exc}') from None
    if not isinstance(document, Mapping):
        raise DemoError(f'--params-file {path}: not a ROS parameters file (a mapping)')
    values: dict[str, Any] = {}
    for key in ('/**', '**', node, f'/{node}'):     # later (more specific) keys win
        section = document.get(key)
        if isinstance(section, Mapping) and isinstance(section.get('ros__parameters'),
                                                       Mapping):
            values.update(section['ros__parameters'])
    return values


def controller_config(scenario: Scenario, params_file: Optional[Path]) -> MpcConfig:
    """Return the scenario's configuration with a params file's MpcConfig values merged in."""
    if params_file is None:
        return scenario.config
    fields = {f['name'] for f in MpcConfig.describe()}
    changes = {k: v for k, v in params_file_values(params_file).items() if k in fields}
    try:
        return MpcConfig.from_mapping({**scenario.config.as_dict(), **changes})
    except (TypeError, ValueError) as exc:
        raise DemoError(f'--params-file {params_file}: {exc}') from None


def write_path_csv(points: np.ndarray, target: Path) -> Path:
    """Write path points (M, 2) or (M, 3) as the path publisher's CSV (x, y[, yaw])."""
    header = 'x,y' + (',yaw' if points.shape[1] == 3 else '')
    np.savetxt(target, points, delimiter=',', header=header, comments='', fmt='%.17g')
    return target


def sim_rate(cfg: MpcConfig) -> float:
    """
    Return a sim rate (Hz) of which the controller period is a whole number of steps.

    On simulated time the controller's timer can only fire on /clock updates (one per sim
    step): with 20 ms steps a 50 ms period would alternate 40 and 60 ms.
    """
    return cfg.controller_frequency * max(2, math.ceil(40.0 / cfg.controller_frequency))


def command_pacing(cfg: MpcConfig) -> float:
    """
    Return the sim's ``command_pacing`` (s): one controller period.

    A controller that a busy machine starves slows the simulated clock down instead of
    falling behind it (ticks skipped, commands late, the robot stopped by ``cmd_timeout``):
    the sim does not run past a tick's time until the previous tick's command has come, so
    after the first command no tick is skipped however loaded the machine is.
    """
    return 1.0 / cfg.controller_frequency


def node_specs(scenario: Scenario, cfg: MpcConfig, rtf: float, path_csv: Path, output: Path,
               bag_name: str, path_publisher: Optional[Mapping[str, Any]] = None
               ) -> dict[str, tuple[graph.GraphNode, dict]]:
    """
    Return each node of the graph (``mpc_follower.graph``) and its parameters, by executable.

    The sim is the clock (``/clock`` at ``rtf`` times real time, also for ``--real-time``
    with ``rtf`` 1, held while the controller's commands are late: ``command_pacing``);
    every other node runs on it. Plain ``Twist`` on ``cmd_vel``.
    ``path_publisher``: the path publisher's own values (``demo_scenario``; over the
    defaults: the path file in ``odom``).
    """
    x, y, yaw = scenario.start
    controller = {k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.as_dict().items()}
    values = {
        graph.RECORDER: {'topics': RECORDED_TOPICS + WORLD_TOPICS, 'output_dir': str(output),
                         'bag_name': bag_name},
        graph.CONTROLLER: controller,
        graph.SIM: {'initial_x': float(x), 'initial_y': float(y), 'initial_yaw': float(yaw),
                    'rate': sim_rate(cfg), 'real_time_factor': rtf, 'cmd_timeout': 0.5,
                    'command_pacing': command_pacing(cfg), 'pacing_timeout': PACING_TIMEOUT,
                    'obstacles': scenario.obstacles, **dict(scenario.sim_params)},
        graph.PATH_PUBLISHER: {'file': str(path_csv), 'frame_id': 'odom',
                               **(path_publisher or {})},
    }
    return {node.executable: (node, node.parameters(True, False, **values[node]))
            for node in graph.NODES.values()}
