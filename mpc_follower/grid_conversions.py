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
nav_msgs/OccupancyGrid <-> ``core.costmap.Grid``: a costmap's values, cell size and origin.

``occupancy_grid_to_grid`` reads a message (its values without a Python int per cell; a
malformed one raises ``ValueError`` naming what is wrong); ``grid_to_occupancy_grid`` builds
one (tests, tools). The origin's orientation is taken on the plane (its yaw).
"""

from __future__ import annotations

from array import array
from typing import Any

from nav_msgs.msg import OccupancyGrid
import numpy as np
from numpy.typing import ArrayLike

from mpc_follower.conversions import quaternion_to_yaw, to_time_msg, yaw_to_quaternion
from mpc_follower.core.costmap import check_grid_geometry, Grid


def grid_values(msg: OccupancyGrid) -> np.ndarray:
    """Return a grid's values as a flat int8 array, without an int per cell."""
    try:
        return np.frombuffer(msg.data, dtype=np.int8)
    except (TypeError, ValueError):   # a list (a message built in Python)
        return np.asarray(msg.data, dtype=np.int8).reshape(-1)


def occupancy_grid_to_grid(msg: OccupancyGrid) -> Grid:
    """Return the ``Grid`` of an OccupancyGrid message; ``ValueError`` if malformed."""
    info = msg.info
    values = grid_values(msg)
    p = info.origin.position
    origin = (float(p.x), float(p.y), quaternion_to_yaw(info.origin.orientation))
    width, height = int(info.width), int(info.height)
    check_grid_geometry(width, height, len(values), float(info.resolution), origin)
    return Grid(values.reshape(height, width), float(info.resolution), origin)


def grid_to_occupancy_grid(values: ArrayLike, resolution: float,
                           origin: tuple[float, float, float], frame_id: str,
                           stamp: Any = None) -> OccupancyGrid:
    """Return the OccupancyGrid of values (H, W) (rows along y), as Nav2 publishes one."""
    data = np.asarray(values, dtype=np.int8)
    msg = OccupancyGrid()
    msg.header.stamp = to_time_msg(stamp)
    msg.header.frame_id = frame_id
    msg.info.map_load_time = msg.header.stamp
    msg.info.resolution = float(resolution)
    msg.info.height, msg.info.width = (int(n) for n in data.shape)
    msg.info.origin.position.x = float(origin[0])
    msg.info.origin.position.y = float(origin[1])
    msg.info.origin.orientation = yaw_to_quaternion(float(origin[2]))
    cells = array('b')
    cells.frombytes(np.ascontiguousarray(data).tobytes())
    msg.data = cells
    return msg
