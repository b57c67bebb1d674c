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

"""The rosbag2 MCAP format this package writes: names, versions, encodings, sizes."""

from mcap.writer import LIBRARY_IDENTIFIER

from mpc_follower import __version__

ROS_DISTRO = 'jazzy'
METADATA_VERSION = 9
STORAGE_IDENTIFIER = 'mcap'
PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
SERIALIZATION_FORMAT = 'cdr'
METADATA_FILE = 'metadata.yaml'
LIBRARY = f'mpc_follower/{__version__}; {LIBRARY_IDENTIFIER}'
# Small chunks bound what a SIGKILL can lose (the chunk being filled) and what a reader must
# decompress at once; 64 KiB holds ~90 Odometry messages.
DEFAULT_CHUNK_SIZE = 64 * 1024
