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

from importlib import metadata

# package.xml holds the version (setup.py reads it); the installed metadata carries it here.
try:
    __version__ = metadata.version('mpc_follower')
except metadata.PackageNotFoundError:   # a source tree on sys.path, never installed
    __version__ = '0+unknown'
