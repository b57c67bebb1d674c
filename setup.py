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

from glob import glob
import os
from xml.etree import ElementTree

from setuptools import find_packages, setup

package_name = 'mpc_follower'


def package_version() -> str:
    """Return the version of package.xml: the one source (colcon and ROS read that file)."""
    here = os.path.dirname(os.path.abspath(__file__))
    return ElementTree.parse(os.path.join(here, 'package.xml')).getroot().findtext('version')


setup(
    name=package_name,
    version=package_version(),
    packages=find_packages(exclude=['test']),
    # The packages sit at the top of the source tree, said explicitly: an editable install
    # (scripts/setup.sh) is then a plain .pth file of this folder. Without it setuptools
    # (< 80) installs a meta path finder for the flat layout and prints its "Editable
    # installation ... !!" BuildBackendWarning block on every setup.
    package_dir={'': '.'},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + package_name]),
        ('share/' + package_name, ['package.xml', 'README.md']),
        (os.path.join('share', package_name, 'config'), glob('config/*.yaml')),
        (os.path.join('share', package_name, 'launch'), glob('launch/*.launch.py')),
    ],
    # The ROS 2 Python packages (rclpy, *_msgs) are deliberately absent: they come from the
    # ROS installation (apt, or the ros-jazzy-* wheels of the README's setup), and a pip
    # requirement here would shadow a system rclpy.
    install_requires=['setuptools', 'numpy', 'scipy', 'osqp>=1.0', 'mcap>=1.6', 'PyYAML',
                      'matplotlib'],
    zip_safe=True,
    maintainer='mpc_follower maintainers',
    maintainer_email='maintainers@mpc-follower.org',
    description='Linearized MPC path follower for differential-drive robots (ROS 2 Jazzy).',
    license='Apache-2.0',
    extras_require={
        'test': ['pytest', 'hypothesis', 'flake8', 'pydocstyle', 'rosbags',
                 'mcap-ros2-support', 'casadi'],
        # `tune` (mpc_follower/tools/tune): the search over weights and horizon.
        'tune': ['optuna>=4'],
    },
    entry_points={
        'console_scripts': [
            'controller = mpc_follower.nodes:controller_script',
            'lifecycle_controller = mpc_follower.nodes:lifecycle_controller_script',
            'sim = mpc_follower.nodes:sim_script',
            'path_publisher = mpc_follower.nodes:path_publisher_script',
            'recorder = mpc_follower.nodes:recorder_script',
            'recover = mpc_follower.tools:recover_script',
            'analyze = mpc_follower.tools:analyze_script',
            'demo = mpc_follower.tools:demo_script',
            'benchmark = mpc_follower.tools:benchmark_script',
            'identify = mpc_follower.tools:identify_script',
            'excite = mpc_follower.nodes:excite_script',
            'tune = mpc_follower.tools:tune_script',
        ],
    },
)
