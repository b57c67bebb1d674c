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

"""mpc_follower: linearized model predictive path following for differential-drive robots."""

from typing import Any


def __getattr__(name: str) -> Any:
    """
    Return ``__version__``, read from the installed metadata when first asked for.

    package.xml holds the version (setup.py reads it). Read lazily: ``importlib.metadata``
    costs about 40 ms of every node's start-up, and only the recorder and the tests ask.
    """
    if name != '__version__':
        raise AttributeError(f"module 'mpc_follower' has no attribute {name!r}")
    from importlib import metadata
    try:
        version = metadata.version('mpc_follower')
    except metadata.PackageNotFoundError:   # a source tree on sys.path, never installed
        version = '0+unknown'
    globals()['__version__'] = version
    return version
