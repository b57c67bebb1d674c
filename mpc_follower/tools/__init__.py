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
Command-line tools of mpc_follower: demo, analyze, recover, benchmark, identify, tune.

Their console scripts (setup.py) enter here, at ``demo_script()`` and the like: the shell's
``ROS_DOMAIN_ID`` is checked first (``mpc_follower.ros_domain``, exit code 2 when Fast DDS
cannot take it), then the tool's module is imported and its ``main`` runs.
"""

from __future__ import annotations

import importlib

from mpc_follower.ros_domain import refuse_bad_domain


def tool_script(module: str) -> int:
    """Run ``mpc_follower.tools.<module>``'s ``main`` once the domain is checked."""
    refuse_bad_domain(module)
    return importlib.import_module(f'mpc_follower.tools.{module}').main()


def demo_script() -> int:
    """Console script ``demo``."""
    return tool_script('demo')


def analyze_script() -> int:
    """Console script ``analyze``."""
    return tool_script('analyze')


def recover_script() -> int:
    """Console script ``recover``."""
    return tool_script('recover')


def benchmark_script() -> int:
    """Console script ``benchmark``."""
    return tool_script('benchmark')


def identify_script() -> int:
    """Console script ``identify``."""
    return tool_script('identify')


def tune_script() -> int:
    """Console script ``tune`` (its module is the package ``tools.tune``)."""
    refuse_bad_domain('tune')
    return importlib.import_module('mpc_follower.tools.tune.cli').main()
