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
The launch file, read as source (launch / launch_ros are not on PyPI, so it cannot run).

It must compile, start only executables that setup.py installs, pass the sim and the path
publisher only parameters they declare, use only launch arguments it declares, and point at
a params file that exists and is installed. Where launch_ros is installed, it is also built.
"""

import ast
import glob
import importlib.util
import pathlib
import py_compile

import pytest

from mpc_follower.nodes import path_publisher, sim

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'follow_path.launch.py'


def call_name(node):
    f = node.func
    return f.id if isinstance(f, ast.Name) else getattr(f, 'attr', '')


def keyword(node, name):
    return next((k.value for k in node.keywords if k.arg == name), None)


def tree():
    return ast.parse(LAUNCH_FILE.read_text(), str(LAUNCH_FILE))


def value(node):
    """Evaluate a literal, or the name of a module-level string constant of the file."""
    if isinstance(node, ast.Name):
        for stmt in tree().body:
            if isinstance(stmt, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == node.id for t in stmt.targets):
                return ast.literal_eval(stmt.value)
        raise AssertionError(f'{node.id} is not a module-level constant')
    return ast.literal_eval(node)


def calls(name):
    return [n for n in ast.walk(tree()) if isinstance(n, ast.Call) and call_name(n) == name]


def launch_nodes():
    nodes = {}
    for call in calls('Node'):
        assert value(keyword(call, 'package')) == 'mpc_follower'
        nodes[value(keyword(call, 'executable'))] = call
    return nodes


def console_scripts():
    setup = ast.parse((ROOT / 'setup.py').read_text())
    for call in ast.walk(setup):
        if isinstance(call, ast.Call) and call_name(call) == 'setup':
            entry_points = ast.literal_eval(keyword(call, 'entry_points'))
            return {s.split('=')[0].strip() for s in entry_points['console_scripts']}
    raise AssertionError('no setup() call in setup.py')


def test_launch_file_compiles(tmp_path):
    py_compile.compile(str(LAUNCH_FILE), cfile=str(tmp_path / 'launch.pyc'), doraise=True)
    functions = [n.name for n in tree().body if isinstance(n, ast.FunctionDef)]
    assert 'generate_launch_description' in functions


def test_launch_file_starts_installed_executables():
    nodes = launch_nodes()
    assert set(nodes) == {'sim', 'path_publisher', 'controller', 'recorder'}
    assert set(nodes) <= console_scripts()
    # The recorder only runs with record:=true.
    condition = keyword(nodes['recorder'], 'condition')
    assert condition is not None and 'record' in ast.dump(condition)


def declared_arguments():
    args = {}
    for node in ast.walk(tree()):
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == 'ARGUMENTS' for t in node.targets):
            for item in node.value.elts:
                name, default, _ = (e.value if isinstance(e, ast.Constant) else None
                                    for e in item.elts)
                args[name] = default
    return args


def test_launch_arguments_are_declared_and_used():
    declared = declared_arguments()
    assert {'use_sim_time', 'shape', 'params_file', 'record'} <= set(declared)
    used = {ast.literal_eval(c.args[0]) for c in calls('LaunchConfiguration')}
    assert used == set(declared), (used ^ set(declared))


def node_parameter_names(call):
    names = set()
    params = keyword(call, 'parameters')
    for item in params.elts if params is not None else ():
        if isinstance(item, ast.Dict):
            names |= {ast.literal_eval(k) for k in item.keys}
    return names


def test_sim_and_path_publisher_get_only_parameters_they_declare():
    nodes = launch_nodes()
    sim_params = node_parameter_names(nodes['sim'])
    assert sim_params <= {name for name, _, _ in sim.PARAMETERS}
    assert 'publish_clock' in sim_params
    pp_params = node_parameter_names(nodes['path_publisher'])
    assert pp_params - {'use_sim_time'} <= {name for name, _, _ in path_publisher.PARAMETERS}
    assert {'shape', 'file'} <= pp_params
    # The params file matches every node: it must reach the controller only.
    for executable in ('sim', 'path_publisher', 'recorder'):
        assert 'params_file' not in ast.dump(keyword(nodes[executable], 'parameters'))
    assert 'params_file' in ast.dump(keyword(nodes['controller'], 'parameters'))


def parameter_value(call, name):
    """Return the ast node given to parameter ``name`` of a launch Node (a variable followed)."""
    params = keyword(call, 'parameters')
    found = [v for item in (params.elts if params is not None else ())
             if isinstance(item, ast.Dict)
             for k, v in zip(item.keys, item.values) if ast.literal_eval(k) == name]
    assert len(found) == 1, (name, [ast.dump(v) for v in found])
    node = found[0]
    if isinstance(node, ast.Name):
        values = [n.value for n in ast.walk(tree()) if isinstance(n, ast.Assign) and
                  any(isinstance(t, ast.Name) and t.id == node.id for t in n.targets)]
        assert len(values) == 1, f'{node.id} is not assigned exactly once'
        node = values[0]
    return node


def test_stamped_cmd_vel_sets_both_the_sim_and_the_controller():
    assert declared_arguments().get('stamped_cmd_vel') == 'false'
    assert 'cmd_vel_stamped' in {name for name, _, _ in sim.PARAMETERS}
    nodes = launch_nodes()
    for executable, name in (('sim', 'cmd_vel_stamped'),
                             ('controller', 'enable_stamped_cmd_vel')):
        node = parameter_value(nodes[executable], name)
        assert isinstance(node, ast.Call) and call_name(node) == 'ParameterValue', \
            ast.dump(node)
        configs = [c for c in ast.walk(node) if isinstance(c, ast.Call)
                   and call_name(c) == 'LaunchConfiguration']
        assert [ast.literal_eval(c.args[0]) for c in configs] == ['stamped_cmd_vel'], \
            ast.dump(node)
        value_type = keyword(node, 'value_type')
        assert isinstance(value_type, ast.Name) and value_type.id == 'bool', ast.dump(node)


def test_default_params_file_exists_and_is_installed():
    joins = calls('PathJoinSubstitution')
    assert len(joins) == 1
    parts = [ast.literal_eval(e) for e in joins[0].args[0].elts[1:]]
    assert parts == ['config', 'mpc_follower.yaml']
    assert (ROOT.joinpath(*parts)).is_file()
    # setup.py installs config/*.yaml and launch/*.launch.py into share/mpc_follower.
    setup_text = (ROOT / 'setup.py').read_text()
    assert "glob('config/*.yaml')" in setup_text
    assert "glob('launch/*.launch.py')" in setup_text
    assert 'config/mpc_follower.yaml' in glob.glob('config/*.yaml', root_dir=ROOT)
    assert 'launch/follow_path.launch.py' in glob.glob('launch/*.launch.py', root_dir=ROOT)


def test_launch_description_builds_where_launch_ros_exists():
    pytest.importorskip('launch_ros')
    spec = importlib.util.spec_from_file_location('follow_path_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    names = {a.name for a in description.get_launch_arguments()}
    assert names == set(declared_arguments())
