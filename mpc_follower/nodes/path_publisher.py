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
Reference path publisher node (``path_publisher``, console script ``path_publisher``).

Publishes one nav_msgs/Path on ``path`` with reliable, transient-local QoS of depth 1, so a
subscriber that comes later (with transient-local durability) still receives it. The node
keeps running to serve it; ``republish_period`` > 0 also publishes it again periodically.

Where the points come from (parameters):

* ``file`` (default ''): when set, a path file, ``.csv`` or ``.yaml`` / ``.yml``, in the
  formats that ``FILE_FORMATS`` describes (``path_publisher --help`` prints it).
* otherwise ``shape`` (default 'sine'): a built-in path of ``core.paths.make_path`` (sine,
  figure_eight, square, straight_line, circle, cusp), with ``shape_params`` (default ''): a
  YAML/JSON mapping of that function's keyword arguments, e.g.
  ``-p shape_params:='{length: 6.0, amplitude: 0.5}'``. One string parameter covers every
  shape's own arguments without a parameter per argument.

Points without yaw are published with headings along the tangent; points with yaw (the cusp
path, files with a yaw column) keep theirs. ``offset_x``, ``offset_y``, ``offset_yaw`` move
the whole path rigidly: rotate by ``offset_yaw`` about the origin, then translate (yaws
rotate too). The path is in ``frame_id`` (default 'odom'). ``goal_yaw`` (rad, default NaN:
none) sets the last pose's orientation after the move: the controller's goal heading, which
the robot turns to in place at the goal (without it the last pose keeps its own heading,
the tangent or the file's yaw, which is the goal heading then).

A localization stand-in: with ``publish_map_to_odom`` the node also publishes the transform
``frame_id -> odom_frame_id`` (e.g. ``map -> odom``) on ``/tf`` at ``tf_rate`` Hz, stamped
now (a dynamic edge, as AMCL's), with the planar pose ``map_to_odom`` ``[x, y, yaw]``. Setting
``map_to_odom`` at run time moves it (a localization correction); so does ``correction``
``[dx, dy, dyaw]``, added once when the node's clock has run ``correction_time`` s since the
start (``correction_time`` <= 0: never).

``empty`` (default false) publishes an empty path (no poses, in ``frame_id``) instead: the
controller stops and forgets the path it follows, so that the same path published after it
is a new one (the controller ignores a path equal to the one it follows, also after the
goal: a path republished at a rate must not start the robot over). To drive a path again:
``path_publisher --ros-args -p empty:=true``, stop it once the controller logged 'received
an empty path', then publish the path again.

A bad file, shape or ``shape_params``, or a path the follower would refuse
(``core.reference.validate_path``: e.g. a circle of radius 0, all points coinciding) is
logged as an error naming the problem and the node exits with code 1.

This module holds the path files, the shapes and what ``--help`` says, and imports no
rclpy (nor the core, until a shape or a move needs it): the node (``PathPublisherNode``,
``PATH_QOS``) is ``path_publisher_node``, imported when the node starts (or one of those
names is asked of this module).
"""

from __future__ import annotations

import math
import sys
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from mpc_follower.nodes.runner import NodeInfo, run_node, Topic
from mpc_follower.path_files import (  # noqa: F401 (the node's names for them)
    build_shape, load_csv, load_path_file, load_yaml, PathFileError)

FloatArray = NDArray[np.float64]

PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ('shape', 'sine', 'built-in path: sine, figure_eight, square, straight_line, circle, cusp'),
    ('shape_params', '', 'YAML/JSON mapping of keyword arguments of the shape'),
    ('file', '', 'CSV or YAML path file (overrides shape; formats below)'),
    ('frame_id', 'odom', 'frame of the path'),
    ('offset_x', 0.0, 'translate the path by this x (m), after the rotation'),
    ('offset_y', 0.0, 'translate the path by this y (m), after the rotation'),
    ('offset_yaw', 0.0, 'rotate the path by this angle about the origin (rad)'),
    ('goal_yaw', math.nan, "the last pose's orientation, the goal heading (rad, in frame_id); "
                           'NaN: its own (the tangent or the yaw given)'),
    ('empty', False, 'publish an empty path instead (no poses): the controller stops and '
                     'forgets its path, so the same path published next is followed again'),
    ('republish_period', 0.0, 'publish again every this many seconds; 0 = once (latched)'),
    ('publish_map_to_odom', False, 'publish frame_id -> odom_frame_id on /tf (a localization '
                                   'stand-in; needs tf2_msgs)'),
    ('odom_frame_id', 'odom', 'child frame of the published transform'),
    ('map_to_odom', [0.0, 0.0, 0.0], 'the transform frame_id -> odom_frame_id as [x, y, yaw] '
                                     '(m, m, rad); settable at run time'),
    ('tf_rate', 20.0, 'transforms a second on /tf with publish_map_to_odom (Hz), > 0'),
    ('correction_time', 0.0, 'add correction to map_to_odom once this many seconds (node '
                             'clock) after the start; <= 0: never'),
    ('correction', [0.0, 0.0, 0.0], 'the correction [dx, dy, dyaw] (m, m, rad)'),
)


def planar_pose(value: Any, name: str) -> FloatArray:
    """Return ``value`` as a finite ``[x, y, yaw]``; a ValueError names the parameter."""
    a = np.asarray(value, dtype=float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f'{name}: must be 3 finite numbers [x, y, yaw], got {list(value)!r}')
    return a


def transform_points(points: ArrayLike, offset_x: float = 0.0, offset_y: float = 0.0,
                     offset_yaw: float = 0.0) -> FloatArray:
    """Rotate points by ``offset_yaw`` about the origin, then translate; yaw rotates too."""
    from mpc_follower.core.model import wrap_angle
    a = np.array(points, dtype=float)
    c, s = math.cos(offset_yaw), math.sin(offset_yaw)
    out = a.copy()
    out[:, 0] = c * a[:, 0] - s * a[:, 1] + offset_x
    out[:, 1] = s * a[:, 0] + c * a[:, 1] + offset_y
    if a.shape[1] == 3:
        out[:, 2] = wrap_angle(a[:, 2] + offset_yaw)
    return out


def with_goal_yaw(points: ArrayLike, goal_yaw: float) -> FloatArray:
    """
    Return ``points`` with the last one's yaw set to ``goal_yaw`` (rad); NaN: unchanged.

    Points without yaw get the tangent headings first. An infinite ``goal_yaw`` is a
    ValueError.
    """
    a = np.array(points, dtype=float)
    if math.isnan(goal_yaw):
        return a
    if not math.isfinite(goal_yaw):
        raise ValueError(f'goal_yaw: must be finite or NaN (none), got {goal_yaw!r}')
    from mpc_follower.core.model import wrap_angle
    if a.shape[1] == 2:
        from mpc_follower.conversions import tangent_headings
        a = np.column_stack([a, tangent_headings(a)])
    a[-1, 2] = wrap_angle(goal_yaw)
    return a


FILE_FORMATS = """\
path files (file:=PATH; the extension says which format):
  .csv          one point a line: x,y or x,y,yaw (m, m, rad), comma separated; lines
                starting with # and blank lines are skipped. A first row that is not
                numeric is a header: one naming x and y (and yaw) columns selects them by
                name, in any order, among other columns.
  .yaml, .yml   a list of [x, y], [x, y, yaw] or {x: .., y: .., yaw: ..} entries, or a
                mapping whose points (or poses) key holds such a list.
  Either every point has a yaw or none has (then the headings follow the tangent); values
  must be finite, at least 2 points.

  # path.csv                     # path.yaml
  x,y,yaw                        points:
  0.0,0.0,0.0                      - [0.0, 0.0]
  1.0,0.0,0.0                      - {x: 1.0, y: 0.0}
  2.0,0.5,0.46                     - [2.0, 0.5]

  path_publisher --ros-args -p file:=path.csv -p frame_id:=map
"""

INFO = NodeInfo(
    prog='path_publisher',
    summary='Publishes one reference path (a built-in shape or a CSV/YAML file), latched '
            '(reliable, transient local, depth 1), and keeps serving it; exits 1 on a bad '
            'file, shape or path.',
    topics=(Topic('out', 'path', 'nav_msgs/msg/Path', 'reliable, transient local, depth 1'),
            Topic('out', '/tf', 'tf2_msgs/msg/TFMessage',
                  'frame_id -> odom_frame_id with publish_map_to_odom')),
    parameters=PARAMETERS, epilog=FILE_FORMATS)


def _make_publisher() -> Any:
    """Build the node (rclpy is imported here); a bad parameter is a ValueError."""
    from rclpy.exceptions import ParameterException

    from mpc_follower.nodes.path_publisher_node import PathPublisherNode
    try:
        return PathPublisherNode()
    except ParameterException as exc:
        raise ValueError(str(exc)) from None


def __getattr__(name: str) -> Any:
    """Return the node's names (``PathPublisherNode``, ``PATH_QOS``) from its module."""
    if name in ('PathPublisherNode', 'PATH_QOS'):
        from mpc_follower.nodes import path_publisher_node
        return getattr(path_publisher_node, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


def main(args: list[str] | None = None) -> int:
    """Publish the path until SIGINT or SIGTERM (exit 0); a bad path or file exits 1."""
    return run_node(_make_publisher, args, info=INFO,
                    errors=(ValueError,),
                    error_prefix='cannot publish a path: ')


if __name__ == '__main__':
    sys.exit(main())
