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
The shell's ``ROS_DOMAIN_ID``, checked by every console script before rclpy starts.

Fast DDS computes its UDP ports from the domain (7400 + 250 * domain + ...): above 232 they
pass 65535 with the default settings, and a node dies inside the middleware with "Calculated
port number is too high". A console script refuses such a domain, and one that is not a
whole number, with one line on stderr and exit code 2 (as a bad command-line argument),
before it imports rclpy. Unset or empty is ROS's default domain (0) and fine.

Imports nothing heavy: the check runs first in every console script.
"""

from __future__ import annotations

import os
import re
import sys
from typing import Mapping

DOMAIN_ENV = 'ROS_DOMAIN_ID'
MAX_DOMAIN_ID = 232     # the highest domain whose Fast DDS default ports fit in 16 bits
BAD_DOMAIN_EXIT = 2     # as argparse's exit code for a bad argument


def domain_problem(environ: Mapping[str, str] | None = None) -> str:
    """Return why ``ROS_DOMAIN_ID`` of ``environ`` (default os.environ) is refused, or ''."""
    value = (os.environ if environ is None else environ).get(DOMAIN_ENV, '')
    if value == '':
        return ''
    if not re.fullmatch(r'[0-9]+', value):
        return (f'{DOMAIN_ENV}={value!r} is not a domain id: a whole number from 0 to '
                f'{MAX_DOMAIN_ID} (or unset for 0)')
    if int(value) > MAX_DOMAIN_ID:
        return (f'{DOMAIN_ENV}={value} is too high: Fast DDS takes 0 to {MAX_DOMAIN_ID} '
                f'(its ports would pass 65535); export one in that range')
    return ''


def refuse_bad_domain(prog: str, environ: Mapping[str, str] | None = None) -> None:
    """Exit with ``BAD_DOMAIN_EXIT`` and one line ``<prog>: <reason>`` if the domain is bad."""
    problem = domain_problem(environ)
    if problem:
        print(f'{prog}: {problem}', file=sys.stderr, flush=True)
        raise SystemExit(BAD_DOMAIN_EXIT)
