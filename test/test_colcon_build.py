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
Build the package with colcon in a scratch workspace, as a ROS user would, and run it.

The repository is copied (not linked: nothing is written into the source tree) to
``<tmp>/src/mpc_follower``; ``colcon build`` runs with the venv first on PATH. The install
space must hold the executables under ``lib/mpc_follower`` (where ``ros2 run`` looks), the
package manifest, params file and launch file under ``share/mpc_follower``, and be found
through the ament index once its setup script is sourced. Then the installed sim, path
publisher and controller run together from the install space on their own ROS domain.
"""

import importlib.util
import os
import pathlib
import shutil
import subprocess
import sys
import sysconfig

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from ros_helpers import DIE_WITH_PARENT, TestNode
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401

from mpc_follower.conversions import odometry_to_pose

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = 'mpc_follower'
EXECUTABLES = ('controller', 'sim', 'path_publisher', 'recorder')
SHARE_FILES = ('package.xml', 'config/mpc_follower.yaml', 'config/nav2_params.yaml',
               'launch/follow_path.launch.py')
EXCLUDE = ('.venv', '.venv*', 'build', 'install', 'log', 'bags', '.git', '__pycache__',
           '*.egg-info', '.pytest_cache', '.hypothesis', 'out')
BUILD_TIMEOUT = 120.0


def clean_env(home: pathlib.Path) -> dict:
    """Return the environment of a fresh shell with the venv first on PATH."""
    env = dict(os.environ)
    for name in ('AMENT_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH',
                 'PYTHONPATH'):
        env.pop(name, None)
    env['PATH'] = sysconfig.get_path('scripts') + os.pathsep + env.get('PATH', '')
    env['COLCON_HOME'] = str(home)
    return env


def sourced_env(workspace: pathlib.Path, env: dict) -> dict:
    """Return the environment after sourcing the install space's setup script in bash."""
    install = workspace / 'install'
    # colcon writes setup.bash only with the colcon-bash extension; setup.sh always.
    script = install / 'setup.bash'
    if not script.exists():
        script = install / 'setup.sh'
    out = subprocess.run(['bash', '-c', f'. "{script}" && env -0'], env=env, check=True,
                         capture_output=True, timeout=60)
    return dict(line.split('=', 1) for line in out.stdout.decode().split('\0') if '=' in line)


@pytest.fixture(scope='module')
def workspace(tmp_path_factory):
    """Build a scratch workspace; yield it and its environment; remove it afterwards."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    try:
        shutil.copytree(ROOT, ws / 'src' / PACKAGE, ignore=shutil.ignore_patterns(*EXCLUDE))
        env = clean_env(ws / 'colcon_home')
        result = subprocess.run(
            ['colcon', 'build', '--base-paths', 'src'], cwd=ws, env=env, capture_output=True,
            text=True, timeout=BUILD_TIMEOUT, preexec_fn=DIE_WITH_PARENT)
        assert result.returncode == 0, \
            f'colcon build failed:\n{result.stdout}\n{result.stderr}'
        yield ws, env
    finally:
        shutil.rmtree(ws, ignore_errors=True)


def test_colcon_build_installs_executables_and_share_files(workspace):
    ws, _ = workspace
    prefix = ws / 'install' / PACKAGE
    venv_python = pathlib.Path(sys.executable).resolve()
    for name in EXECUTABLES:
        exe = prefix / 'lib' / PACKAGE / name
        assert exe.is_file(), f'{exe} missing'
        assert os.access(exe, os.X_OK), f'{exe} not executable'
        shebang = exe.read_text().splitlines()[0]
        assert shebang.startswith('#!'), shebang
        interpreter = pathlib.Path(shebang[2:].split()[0])
        assert interpreter.parent == pathlib.Path(sysconfig.get_path('scripts')), shebang
        assert interpreter.resolve() == venv_python, shebang
    for rel in SHARE_FILES:
        assert (prefix / 'share' / PACKAGE / rel).is_file(), f'share/{PACKAGE}/{rel} missing'
    assert (prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE).is_file()


def test_ament_index_finds_the_installed_package(workspace):
    ws, env = workspace
    env = sourced_env(ws, env)
    code = (
        'from ament_index_python.packages import get_package_prefix, '
        'get_package_share_directory\n'
        'import os\n'
        'import mpc_follower.nodes.sim as sim\n'
        f'prefix = get_package_prefix("{PACKAGE}")\n'
        f'print(prefix)\n'
        f'print(get_package_share_directory("{PACKAGE}"))\n'
        f'print(os.path.realpath(os.path.join(prefix, "lib", "{PACKAGE}", "controller")))\n'
        'print(sim.__file__)\n')
    # Run outside the source tree: with -c, the working directory comes first on sys.path.
    out = subprocess.run([sys.executable, '-c', code], env=env, cwd=ws, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    prefix, share, controller, module = out.stdout.split()
    install = (ws / 'install' / PACKAGE).resolve()
    assert pathlib.Path(prefix).resolve() == install
    assert pathlib.Path(share).resolve() == install / 'share' / PACKAGE
    assert pathlib.Path(controller) == install / 'lib' / PACKAGE / 'controller'
    assert os.access(controller, os.X_OK)
    # The sourced environment imports the installed copy, not the editable source tree.
    assert pathlib.Path(module).resolve().is_relative_to(install), module


def test_installed_nodes_run_and_stop_cleanly(workspace, domain_id, node_processes):
    ws, env = workspace
    # The sourced environment is a whole copy of this one, a shell's ROS_DOMAIN_ID included:
    # the test's domain must win over it (ros_env), or the probe below would see nothing.
    env = sourced_env(ws, env)
    prefix = ws / 'install' / PACKAGE
    lib, share = prefix / 'lib' / PACKAGE, prefix / 'share' / PACKAGE
    with_controller = importlib.util.find_spec('mpc_follower.nodes.controller') is not None
    sim = node_processes.start(str(lib / 'sim'), env=env, cwd=ws)
    assert sim.domain_id == domain_id, sim.describe()
    path = node_processes.start(str(lib / 'path_publisher'), env=env, cwd=ws, params={
        'shape': 'straight_line', 'shape_params': '{length: 3.0}'})
    controller = None
    if with_controller:
        controller = node_processes.start(
            str(lib / 'controller'), env=env, cwd=ws,
            ros_args=['--params-file', str(share / 'config' / 'mpc_follower.yaml')])
    with TestNode(domain_id) as probe:
        odom = probe.subscribe(Odometry, 'odom')
        cmd = probe.subscribe(Twist, 'cmd_vel')
        assert probe.wait_for(lambda: len(odom) >= 10, 30), sim.describe()
        if controller is not None:
            # The installed controller follows the installed path publisher's line.
            assert probe.wait_for(
                lambda: len(cmd) > 0 and odometry_to_pose(odom.last)[0] > 0.2, 30), \
                controller.describe()
            assert np.all(np.isfinite([m.linear.x for m in cmd.messages]))
        probe.spin_for(0.5)
    codes = {p.name: p.stop() for p in node_processes.processes}
    assert all(code == 0 for code in codes.values()), node_processes.describe()
    assert path.returncode == 0
    if not with_controller:
        pytest.skip('mpc_follower/nodes/controller.py does not exist yet: controller not run')
