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
numpy + osqp core of mpc_follower: no ROS imports here (a test enforces it).

The names below are imported from their modules when first asked for (``from
mpc_follower.core import MpcConfig`` imports ``core.config`` only): a module of the core,
``core.config`` for ``controller --help``, comes without the MPC's scipy and osqp.
"""

from __future__ import annotations

import importlib
from typing import Any

# Name -> the core module it comes from.
_MODULES = {
    'MpcConfig': 'config',
    'Command': 'follower', 'PathFollower': 'follower', 'Status': 'follower',
    'LinearMpc': 'mpc', 'MpcProblem': 'mpc', 'MpcSolution': 'mpc', 'MpcSolver': 'mpc',
    'Phase': 'phases',
}

__all__ = sorted(_MODULES)


def __getattr__(name: str) -> Any:
    """Return one of ``__all__``, importing its module."""
    if name not in _MODULES:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(f'{__name__}.{_MODULES[name]}'), name)
    globals()[name] = value
    return value
