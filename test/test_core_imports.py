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

"""The core is ROS-free: it imports neither rclpy nor any message package."""

import ast
import pathlib
import subprocess
import sys

CORE = pathlib.Path(__file__).resolve().parents[1] / 'mpc_follower' / 'core'
ALLOWED = {'numpy', 'scipy', 'osqp', 'mpc_follower', '__future__'}


def test_core_sources_import_only_numpy_scipy_osqp_and_the_stdlib():
    for source in sorted(CORE.glob('*.py')):
        tree = ast.parse(source.read_text(), str(source))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module]
            for name in names:
                top = name.split('.')[0]
                assert top in ALLOWED or top in sys.stdlib_module_names, \
                    f'{source.name} imports {name}'
                if name.startswith('mpc_follower'):
                    assert name.startswith('mpc_follower.core'), f'{source.name} imports {name}'


def test_importing_every_core_module_loads_no_ros():
    code = (
        'import importlib, pkgutil, sys\n'
        'import mpc_follower.core as c\n'
        'for m in pkgutil.iter_modules(c.__path__):\n'
        '    importlib.import_module("mpc_follower.core." + m.name)\n'
        'bad = [m for m in sys.modules if m.split(".")[0] == "rclpy" or '
        'm.split(".")[0].endswith("_msgs") or m.startswith("matplotlib")]\n'
        'print(bad)\n'
        'sys.exit(1 if bad else 0)\n')
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
