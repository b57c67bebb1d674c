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
What every benchmark reports besides its figures: the machine, and how busy it was.

Figures are medians and 99th percentiles of one run, against a baseline timed in the same
run; the versions and CPUs say what ran them, the load average at the start and at the end
how many other processes shared the CPUs meanwhile.
"""

from __future__ import annotations

import os
import platform
from typing import Any

import numpy as np


def load_average() -> str:
    """Return the 1-minute load average as text (other processes share the CPUs)."""
    try:
        return f'{os.getloadavg()[0]:.2f}'
    except OSError:  # pragma: no cover - not on every platform
        return '?'


def environment() -> dict[str, Any]:
    """Versions and machine, for the record."""
    import osqp
    info = {'python': platform.python_version(), 'machine': platform.machine(),
            'cpus': os.cpu_count(), 'numpy': np.__version__,
            'osqp': getattr(osqp, '__version__', '?')}
    try:
        import casadi
        info['casadi'] = casadi.__version__
    except ImportError:
        info['casadi'] = None
    return info
