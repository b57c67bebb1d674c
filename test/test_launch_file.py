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
The launch file, run: it must describe the graph of ``mpc_follower.graph``, as ``demo`` does.

launch and launch_ros are not on PyPI, so where they are missing the file runs against
stand-ins that record what it builds (``Node(...)`` keyword arguments, launch arguments,
substitutions). It must start only executables that setup.py installs, with the graph's
node names and remappings, pass the sim and the path publisher only parameters they
declare, the params file to the controller only, use exactly the launch arguments it
declares, and point at a params file that exists and is installed. Where launch_ros is
installed, the real description is built too.
"""

import ast
import glob
import importlib.util
import pathlib
import sys
import types

import pytest

from mpc_follower import graph
from mpc_follower.core.scenarios import make_scenario
from mpc_follower.nodes import path_publisher, sim
from mpc_follower.tools import demo

ROOT = pathlib.Path(__file__).resolve().parents[1]
LAUNCH_FILE = ROOT / 'launch' / 'follow_path.launch.py'


class Recorded:
    """A stand-in for a launch class: remembers its arguments; equal if they are."""

    created: list = []

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs
        Recorded.created.append(self)

    def __eq__(self, other):
        return type(self) is type(other) and (self.args, self.kwargs) == (other.args,
                                                                          other.kwargs)

    def __repr__(self):
        return f'{type(self).__name__}{self.args}{self.kwargs}'


STAND_INS = {
    'launch': ['LaunchDescription'],
    'launch.actions': ['DeclareLaunchArgument'],
    'launch.conditions': ['IfCondition'],
    'launch.substitutions': ['LaunchConfiguration', 'PathJoinSubstitution'],
    'launch_ros': [],
    'launch_ros.actions': ['Node'],
    'launch_ros.parameter_descriptions': ['ParameterValue'],
    'launch_ros.substitutions': ['FindPackageShare'],
}


def stand_in(name):
    return next(getattr(sys.modules[m], name) for m, names in STAND_INS.items()
                if name in names)


def load_launch_file():
    spec = importlib.util.spec_from_file_location('follow_path_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def described(monkeypatch):
    """Return the launch file's module and its description, built with the stand-ins."""
    for module_name, names in STAND_INS.items():
        module = types.ModuleType(module_name)
        for name in names:
            setattr(module, name, type(name, (Recorded,), {}))
        monkeypatch.setitem(sys.modules, module_name, module)
    Recorded.created = []
    module = load_launch_file()
    description = module.generate_launch_description()
    return module, description


def nodes_of(description):
    (entities,) = description.args
    return {n.kwargs['executable']: n for n in entities if type(n).__name__ == 'Node'}


def params_of(node):
    """Return the node's parameter mapping (and whatever else its parameter list holds)."""
    dicts = [p for p in node.kwargs['parameters'] if isinstance(p, dict)]
    assert len(dicts) == 1, node
    return dicts[0], [p for p in node.kwargs['parameters'] if not isinstance(p, dict)]


def console_scripts():
    setup = ast.parse((ROOT / 'setup.py').read_text())
    for call in ast.walk(setup):
        if isinstance(call, ast.Call) and getattr(call.func, 'id', '') == 'setup':
            entry_points = next(ast.literal_eval(k.value) for k in call.keywords
                                if k.arg == 'entry_points')
            return {s.split('=')[0].strip() for s in entry_points['console_scripts']}
    raise AssertionError('no setup() call in setup.py')


def test_launch_file_starts_the_graph_nodes(described):
    _, description = described
    nodes = nodes_of(description)
    assert set(nodes) == set(graph.NODES) == {'sim', 'path_publisher', 'controller',
                                              'recorder'}
    assert set(nodes) <= console_scripts()
    for executable, node in nodes.items():
        spec = graph.NODES[executable]
        assert node.kwargs['package'] == graph.PACKAGE == 'mpc_follower'
        assert node.kwargs['name'] == spec.name
        assert node.kwargs['remappings'] == list(spec.remappings)
    assert nodes['sim'].kwargs['name'] == 'unicycle_sim'
    assert nodes['controller'].kwargs['name'] == 'mpc_follower'
    # The recorder only runs with record:=true.
    record = stand_in('IfCondition')(stand_in('LaunchConfiguration')('record'))
    assert nodes['recorder'].kwargs['condition'] == record
    assert all(n.kwargs['condition'] is None for e, n in nodes.items() if e != 'recorder')


def test_demo_runs_the_same_graph(described, tmp_path):
    """The demo's nodes: the same executables, names, remappings, clock and stamping keys."""
    _, description = described
    launched = nodes_of(description)
    specs = demo.node_specs(make_scenario('seed'), make_scenario('seed').config, 4.0,
                            tmp_path / 'p.csv', tmp_path, 'bag')
    assert set(specs) == set(launched)
    for executable, (node, params) in specs.items():
        assert node is graph.NODES[executable]
        assert node.ros_args()[:2] == ['-r', f'__node:={launched[executable].kwargs["name"]}']
        shared = set(node.parameters(True, False))
        assert shared <= set(params) and shared <= set(params_of(launched[executable])[0])
    assert specs['sim'][1]['publish_clock'] is True and 'use_sim_time' not in specs['sim'][1]
    assert all(p['use_sim_time'] is True for e, (_, p) in specs.items() if e != 'sim')


def declared_arguments(module):
    return {name: default for name, default, _ in module.ARGUMENTS}


def test_launch_arguments_are_declared_and_used(described):
    module, description = described
    declared = declared_arguments(module)
    assert {'use_sim_time', 'shape', 'params_file', 'record'} <= set(declared)
    built = [a.args[0] for a in description.args[0]
             if type(a).__name__ == 'DeclareLaunchArgument']
    assert built == list(declared)
    used = {c.args[0] for c in Recorded.created if type(c).__name__ == 'LaunchConfiguration'}
    assert used == set(declared), (used ^ set(declared))


def test_sim_and_path_publisher_get_only_parameters_they_declare(described):
    _, description = described
    nodes = nodes_of(description)
    sim_params, sim_other = params_of(nodes['sim'])
    assert set(sim_params) <= {name for name, _, _ in sim.PARAMETERS}
    assert 'publish_clock' in sim_params and not sim_other
    pp_params, pp_other = params_of(nodes['path_publisher'])
    assert set(pp_params) - {'use_sim_time'} <= {name for name, _, _ in path_publisher.PARAMETERS}
    assert {'shape', 'file'} <= set(pp_params) and not pp_other
    # The params file matches every node: it must reach the controller only.
    params_file = stand_in('LaunchConfiguration')('params_file')
    for executable in ('sim', 'path_publisher', 'recorder'):
        assert params_file not in nodes[executable].kwargs['parameters']
    assert params_of(nodes['controller'])[1] == [params_file]


def test_stamped_cmd_vel_sets_both_the_sim_and_the_controller(described):
    module, description = described
    assert declared_arguments(module).get('stamped_cmd_vel') == 'false'
    assert 'cmd_vel_stamped' in {name for name, _, _ in sim.PARAMETERS}
    nodes = nodes_of(description)
    switch = stand_in('ParameterValue')(stand_in('LaunchConfiguration')('stamped_cmd_vel'),
                                        value_type=bool)
    assert params_of(nodes['sim'])[0]['cmd_vel_stamped'] == switch
    assert params_of(nodes['controller'])[0]['enable_stamped_cmd_vel'] == switch


def test_default_params_file_exists_and_is_installed(described):
    module, _ = described
    default = declared_arguments(module)['params_file']
    assert default is None
    joins = [c for c in Recorded.created if type(c).__name__ == 'PathJoinSubstitution']
    assert len(joins) == 1
    share, *parts = joins[0].args[0]
    assert share == stand_in('FindPackageShare')('mpc_follower')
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
    module = load_launch_file()
    description = module.generate_launch_description()
    names = {a.name for a in description.get_launch_arguments()}
    assert names == set(declared_arguments(module))
