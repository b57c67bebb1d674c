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
Drive the controller with nav2_simple_commander's BasicNavigator, as a Nav2 user's script does.

Run by test/test_simple_commander.py in a process of its own, with the full nav2_msgs
(scripts/build_nav2_full.sh) first on PYTHONPATH and LD_LIBRARY_PATH, and
test/third_party/nav2_simple_commander (robot_navigator.py, unmodified) on PYTHONPATH.
Argument: a JSON object {"tasks": [...]}, each task {"points": [[x, y], ...], "frame": ...,
"cancel_below": m or null}, and "deadline" (s of wall time, the longest wait for a task).
For each task: ``followPath(path)``, then ``isTaskComplete()`` until it is, with
``getFeedback()`` read after every ``isTaskComplete()`` (and ``cancelTask()`` once its
``distance_to_goal`` is below ``cancel_below``). Prints one JSON line per task:
``getResult()``'s name, the goal status and error code, every distinct feedback
(distance_to_goal, speed) seen, and where nav2_msgs was imported from.
"""

import json
import sys
import time

import nav2_msgs
from nav2_simple_commander.robot_navigator import BasicNavigator
import numpy as np
import rclpy

from mpc_follower import conversions


def main() -> int:
    """Run the tasks of ``sys.argv[1]``; print a JSON line per task."""
    spec = json.loads(sys.argv[1])
    rclpy.init()
    navigator = BasicNavigator()
    try:
        for task in spec['tasks']:
            points = np.asarray(task['points'], dtype=float).reshape(-1, 2)
            path = conversions.array_to_path(points, task.get('frame', 'odom'))
            accepted = navigator.followPath(path)
            begun = time.monotonic()
            feedback, last = [], None
            cancelled = False
            while not navigator.isTaskComplete():
                fb = navigator.getFeedback()
                if fb is not None and fb is not last:
                    feedback.append([fb.distance_to_goal, fb.speed])
                    last = fb
                below = task.get('cancel_below')
                if not cancelled and below is not None and fb is not None and \
                        fb.distance_to_goal < below:
                    navigator.cancelTask()
                    cancelled = True
                if time.monotonic() - begun > spec['deadline']:
                    break
            outcome = navigator.result_future.result() if navigator.result_future else None
            print(json.dumps({
                'accepted': accepted, 'result': navigator.getResult().name,
                'status': outcome.status if outcome else None,
                'error_code': outcome.result.error_code if outcome else None,
                'feedback': feedback, 'nav2_msgs': nav2_msgs.__file__}), flush=True)
    finally:
        navigator.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
