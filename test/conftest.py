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
Test session settings: ROS's own log files go to the session's temporary folder.

Every ROS process of a test run (the in-process probe nodes, the node processes, the
command-line tools the tests start) writes its ROS log files under pytest's temporary
folder instead of ``~/.ros/log``. Node processes started through ``ros_helpers`` log to
their test's own ``tmp_path`` (``NodeProcess`` sets ``ROS_LOG_DIR`` there); this is the
default for everything else. Nodes a user starts outside the tests keep ROS's default.
"""

import os
from typing import Iterator

import pytest


@pytest.fixture(scope='session', autouse=True)
def ros_log_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Point ``ROS_LOG_DIR`` at a session folder for the whole test run; restore it after."""
    folder = str(tmp_path_factory.mktemp('ros_log'))
    previous = os.environ.get('ROS_LOG_DIR')
    os.environ['ROS_LOG_DIR'] = folder
    try:
        yield folder
    finally:
        if previous is None:
            os.environ.pop('ROS_LOG_DIR', None)
        else:
            os.environ['ROS_LOG_DIR'] = previous
