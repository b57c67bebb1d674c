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
The controller's parameters: the params file, descriptors, and run-time updates.

The node runs as its own process; parameters are read and set through its parameter
services (rcl_interfaces/srv/GetParameters, DescribeParameters, SetParameters,
SetParametersAtomically) from an in-process probe, as ``ros2 param`` would.
"""

from __future__ import annotations

import math
import os
import re
from typing import Any

from nav_msgs.msg import Path
import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import (DescribeParameters, GetParameters, SetParameters,
                                SetParametersAtomically)
from rclpy.parameter import Parameter, parameter_value_to_python
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from test_controller_node import (cmd, command_rate, controller_params,
                                  is_zero, LATCHED, line_ahead, path_msg, ProbeSim, report,
                                  stamp_ns, WAIT, wait_matched, wait_steady)
import yaml

from mpc_follower.core import MpcConfig
from mpc_follower.core.collision import CollisionConfig
from mpc_follower.core.paths import straight_line
from mpc_follower.nodes.controller import NodeSettings

PARAMS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..', 'config',
                           'mpc_follower.yaml')
MPC_FIELDS = {f['name']: f for f in MpcConfig.describe()}
NODE_FIELDS = {f['name']: f for f in NodeSettings.describe()}
SHAPE_FIELDS = {f['name']: f for f in CollisionConfig.describe()}
# The fields with a type, unit and range: MpcConfig's and the robot shape's.
TYPED_FIELDS = {**MPC_FIELDS, **SHAPE_FIELDS}
READ_ONLY = {name for name, f in NODE_FIELDS.items() if f['read_only']}


def load_params_file(path: str = PARAMS_FILE) -> dict[str, Any]:
    """Return the ros__parameters of the params file's single node entry."""
    with open(path) as f:
        doc = yaml.safe_load(f)
    assert list(doc) == ['/**'], f'expected one /** entry, got {list(doc)}'
    return doc['/**']['ros__parameters']


def get_parameters(probe: TestNode, node: str, names: list[str]) -> dict[str, Any]:
    """Return the values of ``names`` on ``node`` via its get_parameters service."""
    client = probe.node.create_client(GetParameters, f'/{node}/get_parameters')
    response = probe.call(client, GetParameters.Request(names=names))
    return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}


def set_parameters(probe: TestNode, node: str, values: dict[str, Any],
                   atomically: bool = False) -> list[Any]:
    """Set parameters on ``node`` via its (atomic) set-parameters service; return results."""
    srv = SetParametersAtomically if atomically else SetParameters
    suffix = 'set_parameters_atomically' if atomically else 'set_parameters'
    client = probe.node.create_client(srv, f'/{node}/{suffix}')
    request = srv.Request(parameters=[Parameter(k, value=v).to_parameter_msg()
                                      for k, v in values.items()])
    response = probe.call(client, request)
    return [response.result] if atomically else list(response.results)


def same_value(expected: Any, actual: Any) -> bool:
    """Compare a YAML value with a parameter value (arrays element-wise, floats exactly)."""
    if isinstance(expected, (list, tuple)):
        return len(expected) == len(actual) and all(
            same_value(e, a) for e, a in zip(expected, actual))
    return type(expected) is type(actual) and expected == actual


# --------------------------------------------------------------------------- the file


def test_params_file_has_every_parameter_with_a_comment():
    """Every MpcConfig field and node parameter is in the file, commented, and valid."""
    params = load_params_file()
    assert set(params) == set(TYPED_FIELDS) | set(NODE_FIELDS), \
        set(params) ^ (set(TYPED_FIELDS) | set(NODE_FIELDS))
    cfg = MpcConfig.from_mapping({k: v for k, v in params.items() if k in MPC_FIELDS})
    NodeSettings(**{k: v for k, v in params.items() if k in NODE_FIELDS})
    shape = CollisionConfig.from_mapping({k: v for k, v in params.items()
                                          if k in SHAPE_FIELDS})
    assert shape == CollisionConfig()
    # Each value has the YAML type its ROS parameter is declared with (1.0, not 1).
    for name, value in params.items():
        default = TYPED_FIELDS[name]['default'] if name in TYPED_FIELDS else \
            NODE_FIELDS[name]['default']
        if isinstance(default, tuple):
            assert all(isinstance(v, float) for v in value), name
        else:
            assert type(value) is type(default), (name, value, default)
    assert cfg.as_dict() == {k: getattr(cfg, k) for k in MPC_FIELDS}
    # A comment line right above every parameter.
    with open(PARAMS_FILE) as f:
        lines = f.read().splitlines()
    for name in params:
        index = next(i for i, line in enumerate(lines)
                     if re.match(rf'^\s+{name}:', line))
        assert lines[index - 1].strip().startswith('#'), f'{name} has no comment above it'


def test_params_file_loads_and_descriptors(domain_id, node_processes, tmp_path):
    """
    The node takes every value from the file, also under a remapped name (``/**``).

    A second file with values differing from the defaults shows that they are really read.
    Descriptors: types, descriptions with units, ranges where min and max are fixed.
    """
    shipped = load_params_file()
    changed = dict(shipped, horizon=12, controller_frequency=25.0, desired_linear_vel=0.3,
                   state_weights=[5.0, 6.0, 0.5], input_weights=[0.2, 0.3],
                   allow_reversing=True, solver_eps=0.001, max_fallback_steps=5,
                   odom_timeout=0.8, enable_stamped_cmd_vel=True, path_durability='volatile',
                   odom_frame_id='odom', robot_base_frame='base_footprint',
                   publish_predictions=False, max_odom_latency=0.05)
    assert changed != shipped
    changed_file = tmp_path / 'changed.yaml'
    changed_file.write_text(yaml.safe_dump({'/**': {'ros__parameters': changed}}))
    node_processes.start('controller', ros_args=['--params-file', PARAMS_FILE])
    node_processes.start('controller', ros_args=['--params-file', str(changed_file),
                                                 '-r', '__node:=follower_b'])
    names = sorted(shipped)
    with TestNode(domain_id) as probe:
        for node, expected in (('mpc_follower', shipped), ('follower_b', changed)):
            values = get_parameters(probe, node, names)
            wrong = {n: (expected[n], values[n]) for n in names
                     if not same_value(expected[n], values[n])}
            assert not wrong, f'{node}: (file, node) differ: {wrong}'

        client = probe.node.create_client(DescribeParameters,
                                          '/mpc_follower/describe_parameters')
        descriptors = probe.call(client, DescribeParameters.Request(names=names)).descriptors
    for d in descriptors:
        assert d.description, d.name
        if d.name in NODE_FIELDS:
            assert d.read_only == (d.name in READ_ONLY), d.name
            continue
        field = TYPED_FIELDS[d.name]
        assert not d.read_only, d.name
        if field['unit']:
            assert f"[{field['unit']}]" in d.description, d.description
        expected_type = {'int': ParameterType.PARAMETER_INTEGER,
                         'float': ParameterType.PARAMETER_DOUBLE,
                         'bool': ParameterType.PARAMETER_BOOL,
                         'str': ParameterType.PARAMETER_STRING}.get(
                             field['type'], ParameterType.PARAMETER_DOUBLE_ARRAY)
        assert d.type == expected_type, d.name
        fixed = field['min'] is not None and field['max'] is not None
        ranges = list(d.integer_range) + list(d.floating_point_range)
        assert len(ranges) == (1 if fixed else 0), d.name
        if fixed:
            assert (ranges[0].from_value, ranges[0].to_value) == (field['min'], field['max'])


# --------------------------------------------------------------------------- run time


def test_set_parameters_refused_and_applied(domain_id, node_processes):
    """Invalid updates are refused with the field in the reason; valid ones take effect."""
    proc = node_processes.start('controller', params=controller_params())
    node = 'mpc_follower'
    with TestNode(domain_id) as probe:
        sim = ProbeSim(probe)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        wait_matched(probe, proc, [sim.odom_pub, path_pub], [sim.cmds])
        path_pub.publish(path_msg(straight_line(length=60.0, points=600)))

        def cruising(speed: float) -> bool:
            return wait_steady(probe, sim.cmds, lambda m: abs(cmd(m)[0] - speed) < 0.01,
                               count=10, timeout=30.0)

        assert cruising(0.3), proc.output()
        before = get_parameters(probe, node, sorted(TYPED_FIELDS) + sorted(NODE_FIELDS))

        refused = [
            ({'desired_linear_vel': 0.8}, 'desired_linear_vel'),    # > max_linear_vel
            ({'max_linear_vel': 0.2}, 'max_linear_vel'),            # < desired_linear_vel
            ({'horizon': 1}, 'horizon'),                             # descriptor range
            ({'controller_frequency': math.inf}, 'controller_frequency'),
            ({'input_weights': [0.0, 0.1]}, 'input_weights'),
            ({'state_weights': [1.0, 2.0]}, 'state_weights'),        # wrong length
            ({'odom_timeout': -1.0}, 'odom_timeout'),
            ({'odom_timeout': 0.0}, 'odom_timeout'),
            ({'max_odom_latency': 0.0}, 'max_odom_latency'),
            ({'max_odom_latency': math.nan}, 'max_odom_latency'),
            ({'path_durability': 'volatile'}, 'path_durability'),    # read-only
            ({'enable_stamped_cmd_vel': True}, 'enable_stamped_cmd_vel'),
            ({'robot_radius': 0.0}, 'robot_radius'),
            ({'collision_margin': -0.1}, 'collision_margin'),
            ({'footprint': '[[0.3, 0.2], [0.3]]'}, 'footprint'),
            ({'scan_timeout': 0.0}, 'scan_timeout'),
        ]
        for update, field in refused:
            result, = set_parameters(probe, node, update)
            print(f'[controller] refused {update}: {result.reason!r}')
            assert not result.successful, update
            assert field in result.reason, (update, result.reason)
        assert get_parameters(probe, node, sorted(before)) == before
        assert cruising(0.3)

        # A good update takes effect on cmd_vel.
        t_set = sim.t_ns
        result, = set_parameters(probe, node, {'desired_linear_vel': 0.15})
        assert result.successful, result.reason
        assert cruising(0.15), proc.output()
        report('desired_linear_vel 0.3 -> 0.15: cruising at the new speed after (sim time)',
               (sim.t_ns - t_set) * 1e-9)

        # A new robot shape is applied (and reported) at the next tick.
        result, = set_parameters(probe, node, {'footprint': '[[0.3, 0.2], [0.3, -0.2], '
                                               '[-0.2, -0.2], [-0.2, 0.2]]'})
        assert result.successful, result.reason
        assert probe.wait_for(lambda: 'applied the robot shape' in proc.output(), WAIT)

        # An integer for a double parameter is accepted as that double.
        result, = set_parameters(probe, node, {'max_linear_vel': 1})
        assert result.successful, result.reason
        assert get_parameters(probe, node, ['max_linear_vel']) == {'max_linear_vel': 1.0}

        # Atomically: valid together although the first alone would be refused.
        result, = set_parameters(probe, node, {'desired_linear_vel': 1.2, 'max_linear_vel': 1.5},
                                 atomically=True)
        assert result.successful, result.reason
        result, = set_parameters(probe, node, {'desired_linear_vel': 0.4})
        assert result.successful, result.reason
        assert cruising(0.4)

        # The rate follows controller_frequency: commands per simulated second. The probe
        # steps by the new period from now on (its lockstep holds at the controller's ticks).
        result, = set_parameters(probe, node, {'controller_frequency': 10.0})
        assert result.successful, result.reason
        sim.period_ns = 100_000_000
        assert sim.wait_sim(1.0), proc.output()
        since = sim.t_ns
        assert sim.wait_sim(2.0), proc.output()
        until = sim.t_ns - sim.period_ns
        assert probe.wait_for(lambda: stamp_ns(sim.cmds.last) >= until, WAIT)
        rate = command_rate(sim.cmds, since, until)
        report('command rate after controller_frequency 20 -> 10 Hz, per simulated second',
               rate, 'Hz')
        assert rate == pytest.approx(10.0)
        assert cruising(0.4)

        # odom_frame_id set at run time: odometry in 'odom' is now ignored, and the path in
        # 'odom' has no transform to 'base_odom' (a TF error): zero.
        result, = set_parameters(probe, node, {'odom_frame_id': 'base_odom'})
        assert result.successful, result.reason
        assert wait_steady(probe, sim.cmds, is_zero, count=5, timeout=30.0), proc.output()
        assert probe.wait_for(lambda: "ignoring odometry in frame 'odom'" in proc.output() and
                              "TF error: target frame 'odom' is unknown to TF"
                              in proc.output(), 30.0), proc.output()
        # Back to odometry's own frame: the path was kept through the TF error; it drives on.
        result, = set_parameters(probe, node, {'odom_frame_id': ''})
        assert result.successful, result.reason
        assert cruising(0.4), proc.output()
        path_pub.publish(path_msg(line_ahead(sim.pose, 20.0)))
        assert cruising(0.4), proc.output()
        assert np.all(np.isfinite([cmd(m) for m in sim.cmds.messages]))
        assert proc.running(), proc.describe()


def test_invalid_start_up_parameters_stop_the_node_with_the_reason(node_processes):
    """An invalid value, combination or type at start-up: exit code 1 naming the field."""
    cases = [
        ({'desired_linear_vel': 2.0}, 'desired_linear_vel: must be <= max_linear_vel'),
        ({'horizon': 20.5}, "parameter 'horizon'"),
        ({'path_durability': 'latched'}, 'path_durability: must be one of'),
        ({'odom_timeout': -0.1}, 'odom_timeout: must be'),
        ({'max_odom_latency': -0.1}, 'max_odom_latency: must be'),
    ]
    procs = [(node_processes.start('controller', params=params), text)
             for params, text in cases]
    for proc, text in procs:
        assert proc.wait(WAIT) == 1, proc.describe()
        assert text in proc.output(), proc.describe()


def test_integer_start_up_values_for_float_parameters(domain_id, node_processes):
    """``-p max_linear_vel:=1`` (an INTEGER) starts the node and gives the float 1.0."""
    proc = node_processes.start('controller', params=controller_params(
        max_linear_vel=1, odom_timeout=1, max_odom_latency=0, state_weights=[10, 10, 1]))
    # max_odom_latency 0 is still refused (after the conversion): proves the value is read.
    assert proc.wait(WAIT) == 1, proc.describe()
    assert 'max_odom_latency: must be' in proc.output(), proc.describe()
    proc = node_processes.start('controller', params=controller_params(
        max_linear_vel=1, odom_timeout=1, state_weights=[10, 10, 1]))
    with TestNode(domain_id) as probe:
        names = ['max_linear_vel', 'odom_timeout', 'state_weights']
        assert probe.wait_for(lambda: '/mpc_follower' in [
            f'{ns.rstrip("/")}/{n}' for n, ns in probe.node.get_node_names_and_namespaces()],
            WAIT), proc.describe()
        values = get_parameters(probe, 'mpc_follower', names)
        assert values == {'max_linear_vel': 1.0, 'odom_timeout': 1.0,
                          'state_weights': [10.0, 10.0, 1.0]}, values
        assert isinstance(values['max_linear_vel'], float)
        assert all(isinstance(v, float) for v in values['state_weights'])
        assert proc.running(), proc.describe()
    assert proc.stop() == 0, proc.describe()
