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
Paths in other frames than odometry's, followed through TF, observed from outside over DDS.

The sim publishes odometry, ``odom -> base_link`` on ``/tf`` and ``/clock``; the controller
runs on simulated time with stamped commands. The chains are longer than one edge (a static
``world -> map`` on ``/tf_static``, a dynamic ``map -> odom``); times are the commands' stamps
(simulated) or the order of events.
"""

from __future__ import annotations

import math
import os

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.parameter import Parameter
from ros_helpers import domain_id_fixture, node_processes_fixture  # noqa: F401
from ros_helpers import TestNode
from stream_helpers import (acceleration_violations, commands, COMMANDS_QOS,
                            controller_params, diagnostics_of, distance_to_polyline,
                            first_index, is_moving, is_zero, LATCHED, sim_params, stamp_s,
                            TICK, WAIT)

from mpc_follower import conversions
from mpc_follower.core.paths import straight_line
from mpc_follower.core.transforms import Transform

tf2_msgs = pytest.importorskip('tf2_msgs.msg')
from mpc_follower.nodes.tf_listener import TF_QOS, TF_STATIC_QOS  # noqa: E402

WORLD_MAP = (0.5, -0.2, 0.1)          # static world -> map [x, y, yaw]
MAP_ODOM = (1.0, 0.5, 0.3)            # map -> odom before the correction
CORRECTION = (0.0, 0.05, math.radians(2.0))   # 5 cm, 2 degrees


def tf_message(parent: str, child: str, pose, stamp) -> object:
    """Return a TFMessage of one planar transform."""
    return tf2_msgs.TFMessage(transforms=[conversions.pose_to_transform(
        pose, stamp, parent, child)])


def world_pose(odom_pose, world_odom: Transform) -> np.ndarray:
    """Return an odometry pose in 'world'."""
    return world_odom.pose_2d(odom_pose)


def test_path_in_world_through_a_static_and_a_dynamic_edge_with_a_correction(
        domain_id, node_processes):
    """A chain world -> map (static) -> odom (path_publisher) is followed; a correction too."""
    node_processes.start('sim', params=sim_params())
    node_processes.start('path_publisher', params={
        'frame_id': 'map', 'publish_map_to_odom': True, 'map_to_odom': list(MAP_ODOM),
        'use_sim_time': True, 'correction_time': 9.0, 'correction': list(CORRECTION)},
        ros_args=['-r', 'path:=unused_path'])
    ctl = node_processes.start('controller', params=controller_params())
    with TestNode(domain_id) as probe:
        static_pub = probe.create_publisher(tf2_msgs.TFMessage, '/tf_static', TF_STATIC_QOS)
        static_pub.publish(tf_message('world', 'map', WORLD_MAP, 0.0))
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', COMMANDS_QOS)
        odom = probe.subscribe(Odometry, 'odom', COMMANDS_QOS)
        tf = probe.subscribe(tf2_msgs.TFMessage, '/tf', TF_QOS)
        predicted = probe.subscribe(Path, '/mpc_follower/predicted_path')
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        # The path: 8 m straight ahead of the robot, in 'world'.
        world_map = Transform.from_2d(*WORLD_MAP)
        start = world_pose((0.0, 0.0, 0.0), world_map * Transform.from_2d(*MAP_ODOM))
        line = straight_line(length=8.0, heading=float(start[2]), points=400,
                             start=(float(start[0]), float(start[1])))
        path_pub.publish(conversions.array_to_path(line, 'world'))
        assert probe.wait_for(lambda: any(is_moving(m) for m in cmds.messages), WAIT), \
            ctl.describe()
        assert probe.wait_for(lambda: predicted.last is not None, WAIT)
        assert predicted.last.header.frame_id == 'world'
        # Until the goal: zero after the run, with the correction on the way.
        first_move = first_index(cmds.messages, 0, is_moving)
        assert probe.wait_for(
            lambda: len(cmds) > first_move + 40 and all(
                is_zero(m) for m in cmds.messages[-10:]), 3 * WAIT), ctl.describe()
        probe.spin_for(0.3)

    # map -> odom as published, by stamp: the correction came while driving.
    edges = [(stamp_s(t), conversions.transform_msg_to_transform(t.transform))
             for m in tf.messages for t in m.transforms
             if t.header.frame_id == 'map' and t.child_frame_id == 'odom']
    assert edges, 'no map -> odom on /tf'
    stamps = np.array([s for s, _ in edges])
    changed = [i for i in range(1, len(edges))
               if not np.allclose(edges[i][1].translation, edges[i - 1][1].translation)]
    assert len(changed) == 1, f'{len(changed)} changes of map -> odom'
    t_corr = stamps[changed[0]]
    rows = commands(cmds)
    moving = rows[rows[:, 1] > 1e-3]
    assert moving[0, 0] < t_corr < moving[-1, 0], (moving[0, 0], t_corr, moving[-1, 0])

    # Tracking in 'world': from odometry and the map -> odom in force at its stamp.
    errors = []
    for msg in odom.messages:
        t = stamp_s(msg)
        i = int(np.searchsorted(stamps, t, side='right')) - 1
        if i < 0:
            continue
        p = world_pose(conversions.odometry_to_pose(msg), world_map * edges[i][1])
        errors.append((t, distance_to_polyline(p, line)))
    errors = np.array(errors)
    before = errors[(errors[:, 0] > t_corr - 3.0) & (errors[:, 0] < t_corr), 1]
    jump = errors[(errors[:, 0] >= t_corr) & (errors[:, 0] < t_corr + 0.5), 1]
    after = errors[errors[:, 0] > t_corr + 6.0, 1]
    print(f'[tf] cross-track in world: before {before.max():.4f} m, just after the '
          f'correction {jump.max():.4f} m, 6 s later {after.max():.4f} m')
    assert before.max() < 0.02
    assert jump.max() > 0.04          # the correction moved the robot's pose in 'world'
    assert after.size and after.max() < 0.02   # and the robot came back onto the path
    # No stop on the way, and every change within the acceleration bounds.
    on_the_way = rows[(rows[:, 0] >= moving[0, 0]) & (rows[:, 0] <= moving[-1, 0])]
    assert np.all(on_the_way[:, 1] > 0.0), 'a stop on the way'
    bad = acceleration_violations(rows)
    assert not bad, bad[:5]
    end = world_pose(conversions.odometry_to_pose(odom.messages[-1]), world_map * edges[-1][1])
    assert np.hypot(*(end[:2] - line[-1, :2])) < 0.15, end


def test_tf_error_stops_and_clears_with_a_drifting_map_to_odom(domain_id, node_processes):
    """A drifting map -> odom is followed; stale: zero and tf_error; back: the robot moves."""
    timeout = 2.0     # s: the probe publishes map -> odom; beside two hogs it lagged 1 s
    node_processes.start('sim', params=sim_params())
    ctl = node_processes.start('controller', params=controller_params(
        transform_timeout=timeout))
    with TestNode(domain_id, parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)]) as probe:
        tf_pub = probe.create_publisher(tf2_msgs.TFMessage, '/tf', TF_QOS)
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', COMMANDS_QOS)
        odom = probe.subscribe(Odometry, 'odom', COMMANDS_QOS)
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 50)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        publishing = [True]
        sent: list[float] = []

        def drift(t: float) -> tuple[float, float, float]:
            return (1.0 + 0.01 * t, 0.5, 0.3 + 0.005 * t)   # 1 cm/s, 0.3 deg/s

        def publish_tf() -> None:
            now = probe.node.get_clock().now()
            t = now.nanoseconds * 1e-9
            if publishing[0] and t > 0.0:
                tf_pub.publish(tf_message('map', 'odom', drift(t), now))
                sent.append(t)

        probe.node.create_timer(0.05, publish_tf)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        assert probe.wait_for(lambda: len(sent) > 5, WAIT), 'no /clock?'
        start = Transform.from_2d(*drift(sent[-1])).pose_2d((0.0, 0.0, 0.0))
        line = straight_line(length=12.0, heading=float(start[2]), points=600,
                             start=(float(start[0]), float(start[1])))
        path_pub.publish(conversions.array_to_path(line, 'map'))
        assert probe.wait_for(lambda: any(is_moving(m) for m in cmds.messages), WAIT), \
            ctl.describe()
        # Follow for 6 s of simulated time.
        t_move = stamp_s(cmds.messages[first_index(cmds.messages, 0, is_moving)])
        assert probe.wait_for(lambda: stamp_s(cmds.last) > t_move + 6.0, WAIT)
        bad = acceleration_violations(commands(cmds))
        assert not bad, bad[:5]
        errors = [distance_to_polyline(Transform.from_2d(*drift(stamp_s(m))).pose_2d(
            conversions.odometry_to_pose(m)), line)
            for m in odom.messages if stamp_s(m) > t_move + 3.0]
        print(f'[tf] cross-track in map, map -> odom drifting: {max(errors):.4f} m')
        assert errors and max(errors) < 0.02

        # map -> odom stops: moving until it is transform_timeout old, then zero.
        publishing[0] = False
        n_stop = len(cmds)
        assert probe.wait_for(lambda: first_index(cmds.messages, n_stop, is_zero) is not None,
                              WAIT), ctl.describe()
        t_last = sent[-1]
        i_zero = first_index(cmds.messages, n_stop, is_zero)
        t_zero = stamp_s(cmds.messages[i_zero])
        print(f'[tf] last map -> odom at {t_last:.3f} s, first zero at {t_zero:.3f} s '
              f'(transform_timeout {timeout} s)')
        assert t_zero > t_last + timeout - TICK - 1e-6
        assert all(is_moving(m) for m in cmds.messages[n_stop:i_zero]
                   if stamp_s(m) <= t_last + timeout - TICK)
        n_diag = len(diag)
        assert probe.wait_for(lambda: any(
            diagnostics_of(m)[2].get('status') == 'tf_error' for m in diag.messages[n_diag:]),
            WAIT)
        level, message, values = next(diagnostics_of(m) for m in diag.messages[n_diag:]
                                      if diagnostics_of(m)[2].get('status') == 'tf_error')
        assert level == 2 and 'stale' in message and "'map' -> 'odom'" in message, message
        assert 'stale' in values['tf_error']
        n_zero = len(cmds)
        assert probe.wait_for(lambda: len(cmds) > n_zero + 10, WAIT)
        assert all(is_zero(m) for m in cmds.messages[n_zero:])
        assert 'TF error' in ctl.output()

        # Back: the robot moves again, from zero within the acceleration bounds (the stop
        # itself is a stop, not bounded).
        publishing[0] = True
        n_back = len(cmds) - 1
        assert probe.wait_for(lambda: first_index(cmds.messages, n_back, is_moving)
                              is not None, WAIT), ctl.describe()
        assert probe.wait_for(lambda: len(cmds) > n_back + 20, WAIT)
        assert 'TF lookup succeeds again' in ctl.output()
        bad = acceleration_violations(commands(cmds)[n_back:])
        assert not bad, bad[:5]

        # A path in a frame TF does not know: zero, the lookup's message. The commands from
        # the diagnostics' tick on are read once they have come (DDS does not order topics).
        path_pub.publish(conversions.array_to_path(line, 'nowhere'))
        n_unknown = len(diag)

        def unknown() -> DiagnosticArray | None:
            return next((m for m in diag.messages[n_unknown:]
                         if "'nowhere' is unknown to TF" in diagnostics_of(m)[1]), None)
        assert probe.wait_for(lambda: unknown() is not None, WAIT), ctl.describe()
        t_unknown = stamp_s(unknown())
        assert probe.wait_for(lambda: stamp_s(cmds.last) >= t_unknown + 10 * TICK, WAIT)
        after = [m for m in cmds.messages if stamp_s(m) >= t_unknown]
        assert after and all(is_zero(m) for m in after), [m.twist for m in after[:3]]


def test_without_tf2_msgs_a_path_in_another_frame_is_refused_naming_it(
        domain_id, node_processes, tmp_path):
    """tf2_msgs not importable: a path in 'map' is refused, the message names tf2_msgs."""
    shadow = tmp_path / 'shadow' / 'tf2_msgs'
    shadow.mkdir(parents=True)
    (shadow / '__init__.py').write_text("raise ImportError('tf2_msgs hidden by the test')\n")
    env = {'PYTHONPATH': os.pathsep.join(
        [str(tmp_path / 'shadow')] + [p for p in [os.environ.get('PYTHONPATH')] if p])}
    node_processes.start('sim', params=sim_params(publish_tf=False))
    ctl = node_processes.start('controller', params=controller_params(), env=env)
    with TestNode(domain_id) as probe:
        diag = probe.subscribe(DiagnosticArray, '/diagnostics', 50)
        cmds = probe.subscribe(TwistStamped, 'cmd_vel', COMMANDS_QOS)
        path_pub = probe.create_publisher(Path, 'path', LATCHED)
        assert probe.wait_for_subscribers(path_pub, timeout=WAIT), ctl.describe()
        path_pub.publish(conversions.array_to_path(straight_line(length=5.0), 'map'))
        assert probe.wait_for(lambda: diag.last is not None and 'tf2_msgs' in
                              diagnostics_of(diag.last)[1], WAIT), ctl.describe()
        level, message, values = diagnostics_of(diag.last)
        assert level == 2 and 'path refused' in message and "'map'" in message, message
        assert all(is_zero(m) for m in cmds.messages)
        # A path in odometry's frame needs no TF: followed.
        path_pub.publish(conversions.array_to_path(straight_line(length=5.0), 'odom'))
        assert probe.wait_for(lambda: cmds.last is not None and is_moving(cmds.last), WAIT), \
            ctl.describe()
